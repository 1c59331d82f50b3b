"""`report.compare`: two runs side by side, checked against counts and intervals by hand."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contacthandover.cli import main as cli_main
from contacthandover.errors import InputError
from contacthandover.report.compare import compare_folders, compare_runs, markdown


def _rec(obj, seed, method, strict, take=None, failure=None, x=0.0):
    T = np.eye(4)
    T[0, 3] = x
    readings = {"lenient": {"success": True, "visibility": 0.9, "reachability": 0.8}}
    if take is not None:
        readings["take"] = {"success": take, "graspable": 0.75}
    return {
        "object": obj,
        "seed": seed,
        "method": method,
        "success": strict,
        "visibility": 0.4,
        "reachability": 0.6,
        "failure": failure,
        "take_failure": None if take else "slipped",
        "metric_readings": readings,
        "T_world_obj_at_handover": None if failure else T.tolist(),
    }


def _run(flip_strict=(), flip_take=(), shift=()):
    out = []
    for s in range(4):
        for i, obj in enumerate(("mug", "pan", "knife")):
            strict = (i + s) % 2 == 0
            take = i != 2
            if (obj, s) in flip_strict:
                strict = not strict
            if (obj, s) in flip_take:
                take = not take
            out.append(_rec(obj, s, "ours", strict, take, x=1e-6 if (obj, s) in shift else 0.0))
    return out


def test_same_runs_no_flip_and_inside():
    cmp = compare_runs(_run(), _run())
    assert not cmp.flips
    assert [(r.reading, r.inside) for r in cmp.rows] == [
        ("strict", True),
        ("lenient", True),
        ("take", True),
    ]
    lenient = cmp.rows[1]  # every episode succeeds: the interval is the point 1
    assert (lenient.before_lo, lenient.before_hi) == pytest.approx((1.0, 1.0))
    assert cmp.same_pose == cmp.with_pose == 12


def test_flips_counted_and_interval_by_hand():
    before = _run()
    after = _run(flip_strict={("mug", 1), ("pan", 0)}, flip_take={("knife", 3)}, shift={("pan", 2)})
    cmp = compare_runs(before, after)
    strict = next(r for r in cmp.rows if r.reading == "strict")
    # before: seeds 0, 2 -> mug and knife succeed (2/3); seeds 1, 3 -> pan (1/3)
    seed_means = np.array([2, 1, 2, 1]) / 3
    half = 3.182446305284263 * seed_means.std(ddof=1) / 2  # t(0.975, 3)
    assert strict.before == pytest.approx(0.5)
    assert (strict.before_lo, strict.before_hi) == pytest.approx((0.5 - half, 0.5 + half))
    # mug s1 fail -> success, pan s0 fail -> success
    assert (strict.gained, strict.lost) == (2, 0)
    assert strict.after == pytest.approx(8 / 12)
    take = next(r for r in cmp.rows if r.reading == "take")
    assert (take.gained, take.lost) == (1, 0)
    assert {(f.key, f.reading) for f in cmp.flips} == {
        (("mug", 1, "ours"), "strict"),
        (("pan", 0, "ours"), "strict"),
        (("knife", 3, "ours"), "take"),
    }
    assert cmp.same_pose == 11  # pan s2 moved by 1 um
    text = markdown(cmp, "A", "B")
    assert "| knife | 3 | ours | take | fail | success | held, graspable 0.75 |" in text
    assert "11 of 12" in text
    # the take's outcomes per method: knife's 4 "slipped" before, one of them held after
    assert cmp.take_failures["ours"] == {"held": (8, 9), "slipped": (4, 3)}
    assert "| ours | held 8 -> 9, slipped 4 -> 3 |" in text


def test_unmatched_episodes_named_not_compared():
    before = _run()
    after = [r for r in _run() if r["object"] != "knife"] + [_rec("cup", 0, "ours", True)]
    cmp = compare_runs(before, after)
    assert len(cmp.only_before) == 4 and cmp.only_after == (("cup", 0, "ours"),)
    assert all(r.episodes == 8 for r in cmp.rows)
    assert "Only in after (not compared): 1: cup s0 ours." in markdown(cmp)


def test_failed_episode_counts_as_failure_and_reason_shown():
    before = _run()
    after = _run()
    after[0] = _rec("mug", 0, "ours", False, failure="grasp failed: missed")
    cmp = compare_runs(before, after)
    lost = [f for f in cmp.flips if f.key == ("mug", 0, "ours")]
    assert {f.reading for f in lost} == {"strict", "lenient", "take"}
    assert all(f.why_after == "grasp failed: missed" for f in lost)


def test_folders_and_cli(tmp_path, capsys):
    for name, recs in (("a", _run()), ("b", _run(flip_take={("mug", 0)}))):
        (tmp_path / name).mkdir()
        (tmp_path / name / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert len(compare_folders(tmp_path / "a", tmp_path / "b").flips) == 1
    out = tmp_path / "cmp.md"
    assert cli_main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out)]) == 0
    assert "## Flips (1)" in capsys.readouterr().out
    assert "## Flips (1)" in out.read_text()
    with pytest.raises(InputError, match="no episodes.jsonl"):
        compare_folders(tmp_path / "a", tmp_path / "missing")
    with pytest.raises(InputError, match="no episode"):
        compare_runs(_run(), [_rec("cup", 0, "ours", True)])
