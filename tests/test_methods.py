"""The methods registry: every method is a config variant that differs from its base only in
the fields its entry declares, and its description names each of them."""

from __future__ import annotations

import dataclasses
import json

import pytest

from contacthandover import methods
from contacthandover.config import PipelineConfig, config_diff
from contacthandover.errors import InputError


def _other_base() -> PipelineConfig:
    """A base far from the defaults: variants must build on it, not on fresh defaults."""
    base = PipelineConfig()
    return dataclasses.replace(
        base,
        position=dataclasses.replace(base.position, alpha=0.8),
        rerank=dataclasses.replace(base.rerank, lam=0.2),
        orientation=dataclasses.replace(base.orientation, step_deg=90.0),
    )


@pytest.mark.parametrize("name", list(methods.REGISTRY))
@pytest.mark.parametrize("base", [PipelineConfig(), _other_base()], ids=["default", "other"])
def test_method_differs_from_base_only_where_its_entry_says(name, base):
    entry = methods.get(name)
    cfg = entry.config(base)
    assert isinstance(cfg, PipelineConfig)
    changed = set(config_diff(cfg, base))
    assert changed <= set(entry.fields), f"{name} also changes {changed - set(entry.fields)}"
    if base == PipelineConfig():  # on the default base every declared field changes
        assert changed == set(entry.fields), f"{name} declares {entry.fields}, changes {changed}"
    for path in entry.fields:
        value = config_diff(entry.config(PipelineConfig()), PipelineConfig())[path]
        assert f"{path}={value}" in entry.description, (name, path, entry.description)
    assert entry.category in methods.CATEGORIES
    assert entry.description and "\n" not in entry.description


def test_table_one_methods_and_their_switches():
    base = PipelineConfig()
    switches = {
        name: (
            methods.method_config(name).rerank.rank_by,
            methods.method_config(name).orientation.mode,
        )
        for name in ("ours", "a1", "a2", "a3", "a4")
    }
    assert switches == {
        "ours": ("combined", "contacts"),
        "a1": ("score", "contacts"),
        "a2": ("combined", "random"),
        "a3": ("score", "random"),
        "a4": ("score", "keep"),
    }
    assert methods.method_config("ours", base) == base
    assert methods.names()[:5] == ("ours", "a1", "a2", "a3", "a4")  # their random streams
    assert [methods.stream_index(m) for m in ("ours", "a2", "a4")] == [0, 2, 4]


def test_table_one_rows_live_on_the_registry():
    """The paper's Table I (fractions) on ours and A1-A4; no other method has a row."""
    rows = {m: methods.get(m).paper for m in ("ours", "a1", "a2", "a3", "a4")}
    assert rows["ours"] == methods.PaperRow(0.717, 0.902, 0.685)
    assert rows["a4"] == methods.PaperRow(0.326, 0.0, 0.0)
    for row in rows.values():
        assert all(0.0 <= v <= 1.0 for v in dataclasses.astuple(row))
    assert [methods.paper_of(m).success for m in rows] == [0.685, 0.630, 0.511, 0.500, 0.0]
    others = [m for m in methods.names() if m not in rows]
    assert others and all(methods.get(m).paper is None for m in others)
    assert methods.paper_of("not-a-method") is None


def test_unknown_method_names_the_choices():
    with pytest.raises(InputError, match="unknown method 'ours9'; use one of ours, a1"):
        methods.get("ours9")
    with pytest.raises(InputError, match="unknown method 'x'"):
        methods.parse_methods("ours,x")
    assert methods.parse_methods("ablation") == ("a1", "a2", "a3", "a4")
    assert methods.parse_methods("a2,paper") == ("a2", "ours")
    assert methods.parse_methods("all") == methods.names()
    # "oracle" is a method and a category: the method wins; the category is "oracles"
    assert methods.parse_methods("ours,oracle") == ("ours", "oracle")
    assert methods.parse_methods("oracles") == methods.names("oracle")
    assert "oracle-contacts+" in methods.parse_methods("oracles")


def test_register_refuses_duplicates_and_bad_categories():
    with pytest.raises(InputError, match="registered twice"):
        methods.register("ours", "paper", "again")(lambda base: base)
    with pytest.raises(InputError, match="unknown category"):
        methods.register("zz", "baseline", "x")


def test_methods_command_json(capsys):
    from contacthandover.cli import main

    assert main(["methods", "--json"]) == 0
    records = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in records] == list(methods.REGISTRY)
    by = {r["name"]: r for r in records}
    assert by["ours"]["config"] == {}
    assert by["a4"]["config"] == {"rerank.rank_by": "score", "orientation.mode": "keep"}
    assert all(set(r) == {"name", "description", "category", "config"} for r in records)
    assert main(["methods"]) == 0
    text = capsys.readouterr().out
    assert "a2" in text and "orientation.mode=random" in text and "[ablation]" in text
