"""A real-ground-truth benchmark: two objects scored against the shared real ContactDB maps
(`--contact-data real`), end to end through the CLI, the episode records and the tables."""

from __future__ import annotations

import json

import pytest

from contacthandover import assets
from contacthandover.benchmark.episodes import read_episodes
from contacthandover.cli import main as cli_main

OBJECTS = ("mouse", "stapler")


@pytest.mark.slow
@pytest.mark.sim
def test_real_map_benchmark_two_objects(tmp_path):
    try:
        real_dir = assets.real_contact_dir()
    except Exception as exc:  # pragma: no cover - only without the shared folder
        pytest.skip(f"no real maps here: {exc}")
    manifest = {
        m["object"]: m for m in json.loads((real_dir / "manifest.json").read_text())["maps"]
    }
    out = tmp_path / "run"
    args = [
        *("benchmark", "--out", str(out), "--objects", ",".join(OBJECTS), "--seeds", "0"),
        *("--methods", "ours,a2", "--contact-data", "real", "--workers", "1", "--no-progress"),
        "--pipeline.take.no-enabled",  # unchecked here, about half of each episode's time
    ]
    assert cli_main(args) == 0
    records = read_episodes(out / "episodes.jsonl")
    assert {(r["object"], r["method"]) for r in records} == {
        (o, m) for o in OBJECTS for m in ("ours", "a2")
    }
    for r in records:
        assert r["contact_source"] == "contactdb"
        assert r["take"] is None  # the flag reached the episodes
        assert not str(r["failure"] or "").startswith("error:"), r["failure"]
        gt = r["ground_truth_maps"]
        assert gt["maps"] == 1 and gt["text"] == "real ContactDB maps, one per object"
        (prov,) = gt["provenance"]
        assert prov["sha256"] == manifest[r["object"]]["sha256"] and prov["participant"] is None
        if r["failure"] is None:
            assert len(r["visibility_per_map"]) == 1  # one map: the median is that map's value
            assert r["visibility"] == pytest.approx(r["visibility_per_map"][0])
    table = (out / "table.md").read_text()
    assert "ground truth: **real ContactDB maps, one per object**" in table
    # the same objects resumed with the synthetic maps are refused (config differs), so a
    # run folder holds one source
    args_syn = [a for a in args if a not in ("--contact-data", "real")]
    assert cli_main(args_syn) == 2
