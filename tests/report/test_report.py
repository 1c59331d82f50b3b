"""Tables from a tiny hand-written episodes.jsonl against a hand computation."""

from __future__ import annotations

import csv
import json
import math

import pytest

from contacthandover.cli import main as cli_main
from contacthandover.report.tables import write_report

T_975_DF2 = 4.302652729911275  # two-sided 95 % t quantile, 2 degrees of freedom


def ep(obj, seed, method, v, r, failure=None, source="contactdb", total=1.0):
    return {
        "object": obj,
        "seed": seed,
        "method": method,
        "visibility": v,
        "reachability": r,
        "success": v > 0.5 and r > 0.5 and failure is None,
        "failure": failure,
        "contact_source": source,
        "timings_s": {"total": total},
        "bench": {"prepare_s": 2.0, "run_s": total},
    }


EPISODES = [
    ep("o1", 0, "ours", 0.4, 0.9, total=1.0),
    ep("o2", 0, "ours", 0.6, 0.8, total=2.0),
    ep("o1", 1, "ours", 0.7, 0.6, total=3.0),
    ep("o2", 1, "ours", 0.5, 0.7, total=4.0),
    ep("o1", 2, "ours", 0.8, 0.9, total=5.0),
    # failed: reported numbers must be replaced by 0 by the store, so write them as 0.9 and
    # check the table is computed from the normalised values
    {**ep("o2", 2, "ours", 0.9, 0.9, failure="dropped object", total=6.0), "success": False},
    ep("o1", 0, "a1", 0.3, 0.2, source=None),
]


@pytest.fixture
def run_dir(tmp_path):
    lines = []
    for e in EPISODES:
        e = dict(e)
        if e["failure"] is not None:  # what normalise_episode stores
            e.update(visibility=0.0, reachability=0.0, success=False)
        lines.append(json.dumps(e))
    # plus a truncated last line, as a kill leaves it
    (tmp_path / "episodes.jsonl").write_text("\n".join(lines) + "\n" + lines[0][:30])
    return tmp_path


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_table_matches_hand_computation(run_dir):
    paths = write_report(run_dir)
    rows = {r["method"]: r for r in read_csv(paths["table.csv"])}
    ours = rows["ours"]
    # visibility: seed means 0.5, 0.6, 0.4 -> mean 0.5, sd 0.1
    half = T_975_DF2 * 0.1 / math.sqrt(3)
    assert float(ours["visibility"]) == pytest.approx(0.5)
    assert float(ours["visibility_lo"]) == pytest.approx(0.5 - half)
    assert float(ours["visibility_hi"]) == pytest.approx(0.5 + half)
    # reachability: seed means 0.85, 0.65, 0.45 -> mean 0.65, sd 0.2; upper bound clipped
    half = T_975_DF2 * 0.2 / math.sqrt(3)
    assert float(ours["reachability"]) == pytest.approx(0.65)
    assert float(ours["reachability_lo"]) == pytest.approx(0.65 - half)
    assert float(ours["reachability_hi"]) == 1.0
    # success: o2/0, o1/1, o1/2 succeed; 0.5 is not > 0.5 -> seed means 0.5, 0.5, 0.5
    assert float(ours["success"]) == pytest.approx(0.5)
    assert float(ours["success_lo"]) == pytest.approx(0.5)
    assert float(ours["success_hi"]) == pytest.approx(0.5)
    assert (ours["episodes"], ours["failures"], ours["seeds"], ours["objects"]) == (
        "6",
        "1",
        "3",
        "2",
    )
    assert ours["contact_source"] == "contactdb"
    assert float(ours["paper_success"]) == pytest.approx(0.685)
    a1 = rows["a1"]
    assert float(a1["visibility"]) == pytest.approx(0.3)
    assert a1["visibility_lo"] == "" and a1["visibility_hi"] == ""  # one seed: no interval
    assert a1["contact_source"] == "unknown"

    per_obj = {(r["object"], r["method"]): r for r in read_csv(paths["per_object.csv"])}
    assert float(per_obj[("o1", "ours")]["visibility"]) == pytest.approx((0.4 + 0.7 + 0.8) / 3)
    assert float(per_obj[("o2", "ours")]["success"]) == pytest.approx(1 / 3)
    assert per_obj[("o2", "ours")]["failure_reasons"] == "dropped object (x1)"

    md = paths["table.md"].read_text()
    assert "| ours | 50.0 [" in md and "| 71.7 |" in md
    assert "| total | 3.000 | 7 |" in md  # median of 1, 2, 3, 4, 5, 6, 1
    assert "| benchmark: prepare (per object+seed) | 2.000 | 6 |" in md  # 6 (object, seed) pairs
    assert "| dropped object | 1 |" in md
    assert "Ordering by success: this run ours > a1; paper ours > a1 (same)." in md
    assert "a1 -50.0 (paper -5.5)" in md
    for name in ("methods.png", "success_heatmap.png"):
        assert paths[name].stat().st_size > 5000


def test_paper_figures_come_from_the_registry(run_dir, monkeypatch):
    """Change a1's Table I row on the registry: the csv, the markdown and the comparison
    follow it."""
    import dataclasses

    from contacthandover import methods

    a1 = methods.get("a1")
    row = methods.PaperRow(0.25, 0.5, 0.75)
    monkeypatch.setitem(methods.REGISTRY, "a1", dataclasses.replace(a1, paper=row))
    paths = write_report(run_dir)
    rows = {r["method"]: r for r in read_csv(paths["table.csv"])}
    assert [float(rows["a1"][f"paper_{m}"]) for m in ("visibility", "reachability")] == [0.25, 0.5]
    md = paths["table.md"].read_text()
    assert "paper a1 > ours." in md and "a1 -50.0 (paper +6.5)" in md


def test_rows_never_mix_ground_truth_sources(tmp_path, capsys):
    lines = [ep("o1", 0, "ours", 0.4, 0.9), ep("o2", 0, "ours", 0.6, 0.8, source="synthetic")]
    (tmp_path / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in lines))
    assert cli_main(["table", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "mix ground-truth sources (contactdb, synthetic)" in err and "\n" not in err
    # one source, one map per object: the table says so
    one = {"source": "contactdb", "maps": 1}
    lines = [{**e, "contact_source": "contactdb", "ground_truth_maps": one} for e in lines]
    (tmp_path / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in lines))
    paths = write_report(tmp_path)
    assert "ground truth: **real ContactDB maps, one per object**" in paths["table.md"].read_text()


def test_table_command_redraws_and_reports_errors(run_dir, tmp_path, capsys):
    assert cli_main(["table", str(run_dir)]) == 0
    assert "| ours |" in capsys.readouterr().out
    assert cli_main(["table", str(tmp_path / "nowhere")]) == 2
    assert "does not exist" in capsys.readouterr().err


def with_readings(e, lenient):
    v, r = lenient
    readings = {
        "strict": {k: e[k] for k in ("visibility", "reachability", "success")},
        "lenient": {"visibility": v, "reachability": r, "success": v > 0.5 and r > 0.5},
    }
    return {
        **e,
        "metric_readings": None if e["failure"] else readings,
        "grasp": {"success": e["failure"] is None, "attempts": [{}]},
        "handover": None if e["failure"] else {"orientation": {"success": True}},
    }


def test_both_readings_ceilings_and_attribution(tmp_path):
    episodes = [
        with_readings(ep("o1", 0, "ours", 0.4, 0.9), (0.8, 0.9)),
        with_readings(ep("o2", 0, "ours", 0.6, 0.3), (0.9, 0.7)),
        with_readings(ep("o1", 0, "oracle", 0.7, 0.9), (0.9, 1.0)),
        {
            **with_readings(
                ep("o2", 0, "oracle", 0.0, 0.0, failure="dropped while driving"), (0, 0)
            ),
            "grasp": {"success": True, "attempts": [{}]},
        },
    ]
    (tmp_path / "episodes.jsonl").write_text("\n".join(json.dumps(e) for e in episodes) + "\n")
    paths = write_report(tmp_path)
    rows = {r["method"]: r for r in read_csv(paths["table.csv"])}
    assert float(rows["ours"]["success"]) == 0.0
    assert float(rows["ours"]["lenient_success"]) == 1.0
    assert float(rows["ours"]["lenient_visibility"]) == pytest.approx(0.85)
    assert float(rows["oracle"]["lenient_success"]) == pytest.approx(0.5)
    md = paths["table.md"].read_text()
    assert "| ours | 50.0 | 85.0 | 71.7 |" in md
    assert "**Ceilings**" in md and "| oracle (oracle: ceiling) | 35.0 | 45.0 |" in md
    attribution = {(r["method"], r["reading"]): r for r in read_csv(paths["attribution_csv"])}
    assert attribution[("ours", "strict")]["visibility"] == "1"
    assert attribution[("ours", "strict")]["reachability"] == "1"
    assert attribution[("ours", "lenient")]["none_pct"] == "100.0"
    assert attribution[("oracle", "strict")]["transport_pct"] == "50.0"
    assert "oracle (oracle ceiling)" in paths["attribution_md"].read_text()
    assert paths["attribution.png"].stat().st_size > 5000
