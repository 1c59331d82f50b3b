"""``contacthandover methods``: the methods registry (name, category, description, and the
config fields where each method differs from the base)."""

from __future__ import annotations

NAME = "methods"


def main(json: bool = False) -> int:
    """Print the registered methods: name, category, one-line description and the settings
    where each differs from the base config. Oracles are ceilings that read the ground truth,
    not runnable methods.

    Args:
        json: print a JSON list of {"name", "description", "category", "config"} instead
            (config: the dotted fields where the method differs from the base, with values).
    """
    import json as json_mod

    from contacthandover import methods

    records = [m.to_json() for m in methods.REGISTRY.values()]
    if json:
        print(json_mod.dumps(records, indent=1))
        return 0
    width = max(len(r["name"]) for r in records)
    for r in records:
        changes = ", ".join(f"{k}={v}" for k, v in r["config"].items()) or "(the base config)"
        print(f"{r['name']:{width}s}  [{r['category']}]  {r['description']}")
        print(f"{'':{width}s}  config: {changes}")
    return 0
