"""Failure attribution on hand-built episode records, one failing each way."""

from __future__ import annotations

import pytest

from contacthandover.errors import InputError
from contacthandover.metrics import attribution as a

GRASP_OK = {"S": 0.5, "O": 0.1, "C": 0.2, "success": True, "attempts": [{"outcome": "held"}]}
ORIENT_OK = {"success": True, "level": "grid"}


def delivered(strict=(0.7, 0.8), lenient=None, orientation=ORIENT_OK, **kw) -> dict:
    lenient = lenient or strict
    readings = {
        name: {"visibility": v, "reachability": r, "success": v > 0.5 and r > 0.5}
        for name, (v, r) in (("strict", strict), ("lenient", lenient))
    }
    handover = {"alpha": 0.5}
    if orientation is not None:
        handover["orientation"] = orientation
    return {
        "object": "mug",
        "seed": 0,
        "method": "ours",
        "grasp": GRASP_OK,
        "handover": handover,
        "visibility": strict[0],
        "reachability": strict[1],
        "success": readings["strict"]["success"],
        "failure": None,
        "metric_readings": readings,
        **kw,
    }


def failed(reason: str, **fields) -> dict:
    base = {"object": "mug", "seed": 0, "method": "ours", "grasp": None, "handover": None}
    return {**base, **fields, "failure": reason, "visibility": 0.0, "reachability": 0.0}


CASES = {
    "grasp_prediction": failed(
        "no grasp with S >= 0.23",
        grasp={"S": None, "O": None, "C": None, "success": False, "attempts": []},
    ),
    "grasp_execution": failed(
        "grasp failed: slipped",
        grasp={"S": 0.4, "success": False, "attempts": [{"outcome": "slipped"}] * 3},
    ),
    "transport": failed("object dropped while driving to the receiver", grasp=GRASP_OK),
    "orientation": failed(
        "no reachable orientation: none of 508 tested poses is reachable",
        grasp=GRASP_OK,
        handover={"alpha": 0.5, "orientation": {"success": False, "failure": "none"}},
    ),
    "receiver": failed(
        "the receiver cannot hold 3.1 kg there",
        grasp=GRASP_OK,
        handover={"alpha": 0.5},
        failure_stage="receiver",
    ),
    "planning": failed(
        "no collision-free path",
        grasp=GRASP_OK,
        handover={"alpha": 0.5, "orientation": ORIENT_OK},
        failure_stage="planning",
    ),
    "safety": failed(
        "unsafe: the robot or the object touched the receiver",
        grasp=GRASP_OK,
        handover={"alpha": 0.5, "orientation": ORIENT_OK},
        failure_stage="safety",
    ),
    "arm_motion": failed(
        "handover pose not reached: 3 cm off",
        grasp=GRASP_OK,
        handover={"alpha": 0.5, "orientation": ORIENT_OK},
    ),
    "visibility": delivered(strict=(0.3, 0.9)),
    "reachability": delivered(strict=(0.9, 0.5)),
    "both_metrics": delivered(strict=(0.5, 0.2)),
    "none": delivered(strict=(0.51, 0.6)),
}


@pytest.mark.parametrize("stage", a.STAGES)
def test_each_failure_maps_to_its_stage(stage):
    assert a.failure_stage(CASES[stage]) == stage


def test_other_shapes_of_the_same_failures():
    # an episode that never got a grasp record (the shared stages crashed)
    assert a.failure_stage(failed("error: InputError: bad mesh")) == "grasp_prediction"
    # a4 keeps the post-grasp pose (no orientation search): a drop on the way is arm motion
    keep = failed("object dropped during the arm motion", grasp=GRASP_OK, handover={"alpha": 0.5})
    assert a.failure_stage(keep) == "arm_motion"
    assert a.failure_stage(delivered(orientation=None)) == "none"
    # a record without metric_readings (older runs): strict from the top-level keys
    old = delivered(strict=(0.2, 0.9))
    del old["metric_readings"]
    assert a.failure_stage(old) == "visibility"
    with pytest.raises(InputError, match="no 'lenient' metric reading"):
        a.failure_stage(old, "lenient")
    with pytest.raises(InputError, match="unknown metric reading"):
        a.failure_stage(old, "loose")


def test_readings_attribute_the_metric_stages_separately():
    r = delivered(strict=(0.3, 0.4), lenient=(0.8, 0.6))
    assert a.failure_stage(r, "strict") == "both_metrics"
    assert a.failure_stage(r, "lenient") == "none"
    # pipeline failures are the same under both readings
    assert a.failure_stage(CASES["transport"], "lenient") == "transport"


def test_attribution_counts_and_percentages_sum_to_100():
    records = [dict(CASES[s], method="ours") for s in a.STAGES]
    records += [dict(CASES["visibility"], method="ours")] * 2  # 14 episodes: 1/14 does not round
    records += [dict(CASES["none"], method="oracle")] * 2 + [
        dict(CASES["orientation"], method="oracle")
    ]
    rows = a.attribution_rows(records, methods=["ours", "oracle"])
    assert [(r["method"], r["reading"]) for r in rows] == [
        ("ours", "strict"),
        ("ours", "lenient"),
        ("oracle", "strict"),
        ("oracle", "lenient"),
    ]
    ours = rows[0]
    assert ours["episodes"] == 14 and ours["visibility"] == 3 and ours["none"] == 1
    assert sum(ours[s] for s in a.STAGES) == 14
    for r in rows:
        assert sum(r[f"{s}_pct"] for s in a.STAGES) == pytest.approx(100.0, abs=1e-9)
    assert rows[2]["none_pct"] == pytest.approx(66.7) and rows[2]["orientation_pct"] == 33.3
    line = a.summary_line(records, "ours")
    assert line.startswith("ours attribution (strict, 14 episodes): grasp_prediction 1 (7.")
    assert "visibility 3 (21.4 %)" in line  # 1/14 = 7.14: largest remainder keeps the sum 100
    assert a.summary_line(records, "a1") == "ours attribution (strict): no episodes".replace(
        "ours", "a1"
    )


def test_percentages_by_largest_remainder():
    assert a._percentages([1, 1, 1]) == [33.4, 33.3, 33.3]
    assert sum(a._percentages([3, 7, 1, 5, 9, 2, 2])) == pytest.approx(100.0)
    assert a._percentages([0, 0]) == [0.0, 0.0]


def _lost_grasp(*outcomes, candidates=None, failure="grasp failed: ...") -> dict:
    attempts = [
        {
            "outcome": o,
            "stage": "physics" if o in ("success", "missed", "slipped") else "kinematics",
        }
        for o in outcomes
    ]
    grasp = {"S": None, "success": False, "attempts": attempts}
    if candidates is not None:
        grasp["candidates"] = candidates
    return failed(failure, grasp=grasp)


def test_grasp_losses_split_by_cause():
    cause = a.grasp_loss_cause
    assert cause(CASES["grasp_prediction"]) == "no_candidate"
    assert cause(failed("error: prepare: InputError: bad mesh")) == "error"  # no grasp record
    # physics attempts decide: the most frequent of missed / slipped, a tie to the last one
    assert cause(_lost_grasp("ik_failed", "missed", "slipped", "slipped")) == "slipped"
    assert cause(_lost_grasp("missed", "ik_failed", "ik_failed", "slipped", "missed")) == "missed"
    assert cause(_lost_grasp("slipped", "missed")) == "missed"
    # no candidate reached physics: the most frequent kinematic reason
    assert cause(_lost_grasp("ik_failed", "ik_failed", "empty")) == "unreachable"
    assert cause(_lost_grasp("empty", "skipped_table", "empty")) == "empty"
    assert cause(_lost_grasp("skipped_table")) == "table"
    assert cause(_lost_grasp("collision", "ik_failed", "collision")) == "collision"
    # an attempt that raised is recorded in the log, and the loss is an error
    assert cause(_lost_grasp("slipped", "error")) == "error"
    # candidates but no attempt log (the execution raised before recording): execution error
    crashed = _lost_grasp(candidates=12, failure="grasp execution error: ...")
    assert a.failure_stage(crashed) == "grasp_execution" and cause(crashed) == "error"
    # not a grasp loss
    assert cause(CASES["transport"]) is None and cause(CASES["none"]) is None


def test_grasp_loss_rows_count_each_cause_per_method():
    records = [
        dict(_lost_grasp("missed"), method="ours"),
        dict(_lost_grasp("ik_failed"), method="ours"),
        dict(CASES["none"], method="ours"),
        dict(CASES["grasp_prediction"], method="a1"),
        dict(_lost_grasp("slipped", "slipped"), method="a1"),
    ]
    rows = a.grasp_loss_rows(records, methods=["a1"])
    assert [r["method"] for r in rows] == ["a1", "ours"]
    a1, ours = rows
    assert a1["episodes"] == 2 and a1["grasp_losses"] == 2
    assert a1["no_candidate"] == 1 and a1["slipped"] == 1
    assert ours["episodes"] == 3 and ours["grasp_losses"] == 2
    assert ours["missed"] == 1 and ours["unreachable"] == 1
    for r in rows:
        assert sum(r[c] for c in a.GRASP_LOSS_CAUSES) == r["grasp_losses"]
