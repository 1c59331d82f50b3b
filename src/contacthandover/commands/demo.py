"""``contacthandover demo``: one full handover with pictures, numbers and a report."""

from __future__ import annotations

from pathlib import Path

NAME = "demo"


def main(
    out: Path = Path("runs/demo"), object: str = "mug", seed: int = 0, method: str = "ours"
) -> int:
    """Run one full handover (grasp, delivery, metrics) and write its pictures, numbers and
    HTML report into OUT; prints where they are.

    Args:
        out: output folder (created if missing).
        object: object to hand over (a ContactDB `use` object or ycb:<name>).
        seed: integer seed of the object's pose and of every random choice.
        method: a registered method (`contacthandover methods`).
    """
    import json

    from contacthandover.commands import handover

    handover.main(object=object, out=out, seed=str(seed), method=method)
    result = json.loads((Path(out) / "result.json").read_text())
    print(
        f"handover of {object} (seed {seed}, method {method}, contacts {result['contact_source']}):"
    )
    for key in ("visibility", "reachability", "success", "failure"):
        print(f"  {key}: {result[key]}")
    timings = result["timings_s"]
    shared = sum(v for k, v in timings.items() if k.startswith("shared_"))
    print(
        f"  time: {timings.get('total', float('nan')):.1f} s for the method, "
        f"{shared:.1f} s for the shared stages"
    )
    print(f"pictures and numbers: {Path(out).resolve()}")
    try:
        from contacthandover.evaluation.html_report import build_report
    except ImportError:
        return 0
    index = build_report(Path(out))
    print(f"report: {index.resolve()}")
    return 0
