"""The benchmark's receiver axis: parsing --receivers, and one table per receiver plus
their mean (with safe %, planning success and contacts)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contacthandover.benchmark.receivers import parse_receivers
from contacthandover.errors import InputError
from contacthandover.human_model import RECEIVER_PRESETS
from contacthandover.report.receivers import receiver_tables, safety_rows


def test_parse_presets_and_random():
    runs = parse_receivers("standing,seated,left-handed,seated")
    assert [r.name for r in runs] == ["standing", "seated", "left-handed"]
    assert runs[1].receiver == RECEIVER_PRESETS["seated"] and runs[1].seeds is None
    rnd = parse_receivers("random:20")
    assert len(rnd) == 20 and [r.seeds for r in rnd[:2]] == [(0,), (1,)]
    assert rnd == parse_receivers("random:20")  # seeded: same receivers every time
    assert len({(r.receiver.height_m, r.receiver.posture, r.receiver.hand) for r in rnd}) > 10
    assert {r.receiver.posture for r in rnd} == {"standing", "seated"}
    for bad, word in (("sitting", "unknown receiver"), ("random:0", "random:N"), ("", "empty")):
        with pytest.raises(InputError, match=word):
            parse_receivers(bad)


def _episode(method, seed, success, safe=True, planned=True, contacts=0, obj="mug"):
    v = 0.8 if success else 0.2
    return {
        "object": obj,
        "seed": seed,
        "method": method,
        "visibility": v,
        "reachability": v,
        "success": success,
        "failure": None,
        "contact_source": "synthetic",
        "safety": {
            "min_clearance_m": 0.1 if safe else -0.01,
            "contacts": contacts,
            "planning_s": 0.2 if planned else None,
            "planning_success": planned,
            "safe": safe,
        },
    }


def test_safety_rows_count_what_they_say():
    recs = [
        _episode("ours", 0, True),
        _episode("ours", 1, False, safe=False, contacts=3),
        _episode("ours", 2, True, planned=False),
    ]
    row = safety_rows(recs)["ours"]
    assert row["safe"] == pytest.approx(2 / 3)
    assert row["planning_success"] == pytest.approx(2 / 3)
    assert row["contacts"] == 3 and row["min_clearance_m"] == pytest.approx(-0.01)
    assert row["planning_s_median"] == pytest.approx(0.2)
    assert row["planning_s_max"] == pytest.approx(0.2) and row["episodes_with_contact"] == 1


def test_one_table_per_receiver_and_their_mean(tmp_path):
    runs = parse_receivers("standing,seated")
    per = {"standing": [True, True, False, True], "seated": [False, True, False, False]}
    for run in runs:
        folder = tmp_path / "receivers" / run.name
        folder.mkdir(parents=True)
        lines = [json.dumps(_episode("ours", s, ok)) for s, ok in enumerate(per[run.name])]
        (folder / "episodes.jsonl").write_text("\n".join(lines) + "\n")
    data = receiver_tables(tmp_path, runs)
    assert set(data["tables"]) == {"standing", "seated"}
    s = {k: data["tables"][k]["rows"][0]["success"] for k in data["tables"]}
    assert s == {"standing": 0.75, "seated": 0.25}
    assert data["mean"]["ours"]["success"] == pytest.approx(np.mean([0.75, 0.25]))
    assert data["mean"]["ours"]["safe"] == 1.0
    md = (tmp_path / "receivers.md").read_text()
    assert "## standing" in md and "## seated" in md and "mean over the receivers" in md
    assert "safe %" in md


def test_small_benchmark_with_a_receiver_axis(tmp_path):
    """Two receivers x 1 object x 2 seeds x 2 methods through the real benchmark runner
    (serial, a fake episode module): each receiver in its own folder with its config, one
    table per receiver plus their mean."""
    from pathlib import Path

    from contacthandover.benchmark.episodes import read_episodes
    from contacthandover.benchmark.receivers import run_receiver_axis
    from contacthandover.config import PipelineConfig

    module = str(Path(__file__).with_name("receiver_episodes.py"))
    runs = parse_receivers("standing,seated")
    summaries = run_receiver_axis(
        runs,
        "obj_a",
        "0-1",
        "ours,a1",
        out_dir=tmp_path,
        config=PipelineConfig(),
        workers=1,
        executor="serial",
        episode_module=module,
        progress=False,
    )
    assert [s.written for s in summaries] == [4, 4]
    receiver_tables(tmp_path, runs)  # what the benchmark command draws after the runs
    for run in runs:
        recs = read_episodes(tmp_path / "receivers" / run.name / "episodes.jsonl")
        assert {r["receiver"]["preset"] for r in recs} == {run.name}
        cfg = json.loads((tmp_path / "receivers" / run.name / "config.json").read_text())
        assert cfg["world"]["receiver"]["posture"] == run.receiver.posture
    data = json.loads((tmp_path / "receivers.json").read_text())
    rows = {k: {r["method"]: r for r in v["rows"]} for k, v in data["tables"].items()}
    assert rows["standing"]["ours"]["success"] == 1.0 and rows["seated"]["ours"]["success"] == 0
    assert data["mean"]["ours"]["success"] == pytest.approx(0.5)
    assert data["mean"]["a1"]["reachability"] == pytest.approx(0.5)
    # resuming runs nothing new
    again = run_receiver_axis(
        runs,
        "obj_a",
        "0-1",
        "ours,a1",
        out_dir=tmp_path,
        config=PipelineConfig(),
        workers=1,
        executor="serial",
        episode_module=module,
        progress=False,
    )
    assert [s.written for s in again] == [0, 0]


def test_random_receivers_axis_meets_one_receiver_per_seed(tmp_path):
    from pathlib import Path

    from contacthandover.benchmark.episodes import read_episodes
    from contacthandover.benchmark.receivers import run_receiver_axis
    from contacthandover.config import PipelineConfig

    module = str(Path(__file__).with_name("receiver_episodes.py"))
    runs = parse_receivers("random:3")
    run_receiver_axis(
        runs,
        "obj_a",
        "0-9",
        "ours",
        out_dir=tmp_path,
        config=PipelineConfig(),
        workers=1,
        executor="serial",
        episode_module=module,
        progress=False,
    )
    receiver_tables(tmp_path, runs)
    seen = []
    for run in runs:
        recs = read_episodes(tmp_path / "receivers" / run.name / "episodes.jsonl")
        assert [r["seed"] for r in recs] == list(run.seeds)
        seen.append(recs[0]["receiver"]["parameters"])
    assert [p["height_m"] for p in seen] == [r.receiver.height_m for r in runs]
    data = json.loads((tmp_path / "receivers.json").read_text())
    assert list(data["tables"]) == ["random"]  # pooled
    assert data["tables"]["random"]["rows"][0]["episodes"] == 3


@pytest.mark.parametrize(
    "args,words",
    [
        (["handover", "--object", "mug", "--receiver", "sitting"], "unknown receiver preset"),
        (["handover", "--object", "mug", "--pipeline.world.receiver.height-m", "1.2"], "height"),
        (
            ["handover", "--object", "mug", "--pipeline.world.receiver.facing-deg", "180"],
            "facing away",
        ),
        (["handover", "--object", "mug", "--pipeline.motion.planner", "prm"], "planner"),
        (["benchmark", "--receivers", "random:0"], "random:N"),
        (["benchmark", "--receivers", "seated", "--receiver", "seated"], "exclude"),
    ],
)
def test_bad_receiver_flags_exit_2_with_one_line(tmp_path, capsys, args, words):
    from contacthandover.cli import main

    assert main([*args, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]
