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
