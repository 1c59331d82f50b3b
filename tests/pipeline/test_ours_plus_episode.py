"""End to end: one ours+ episode on the mug (grasp chosen for the delivery, receiver-first
pose, constraints recorded) next to the paper's ours on the same prepared scene, and ours+take
(the grasp choice that also scores the receiver's predicted take)."""

from __future__ import annotations

import dataclasses

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.sim]


def test_ours_plus_episode_on_the_mug():
    from contacthandover import pipeline
    from contacthandover.config import PipelineConfig

    config = dataclasses.replace(PipelineConfig(), save_pictures=False)
    prepared = pipeline.prepare("mug", 0, config)
    try:
        plus = pipeline.run_method(prepared, "ours+")
        ours = pipeline.run_method(prepared, "ours")
        take = pipeline.run_method(prepared, "ours+take")
    finally:
        prepared.close()
    assert plus.failure is None, plus.failure
    # every method records the constraints of its realised state: the mug is a container
    for result in (plus, ours):
        assert set(result.constraints) == {"upright", "object_clearance", "gripper_clearance"}
        for c in result.constraints.values():
            assert set(c) == {"ok", "value", "limit"}
    assert all(c["ok"] for c in plus.constraints.values()), plus.constraints
    choice = plus.grasp["choice"]
    assert len(choice["evaluated"]) == 8
    # execution follows the delivery-aware order (its first grasp is tried first)
    assert plus.grasp["attempts"][0]["index"] == choice["order_head"][0]
    pose = plus.handover["orientation"]
    assert pose["success"] and 0.0 <= pose["visibility"] <= 1.0
    assert plus.grasp["shared_with"] is None  # its own grasp phase, not ours'
    # the gripper no longer sits between the handle and the receiver: under the lenient
    # reading 0.78 against 0.13 (the strict one gives both about 0 on this mug: 0.007 / 0.0
    # before Bullet's pairs were sorted, 0.0 / 0.0 after, too near to compare)
    lenient = [r.metric_readings["lenient"]["reachability"] for r in (plus, ours)]
    assert lenient[0] > lenient[1] + 0.3, lenient

    # ours+take: the same top-k evaluated with the same delivery screening, each feasible
    # grasp's value raised by its predicted take (a share in [0, 1]); the order follows it
    plus_rec = {r["index"]: r for r in choice["evaluated"]}
    evaluated = take.grasp["choice"]["evaluated"]
    assert [r["index"] for r in evaluated] == [r["index"] for r in choice["evaluated"]]
    for r in evaluated:
        if r["value"] is None:
            assert "take" not in r
            continue
        assert 0.0 <= r["take"] <= 1.0 and r["take_pose"]["coverage"] >= r["take"]
        assert r["value"] == pytest.approx(plus_rec[r["index"]]["value"] + r["take"], abs=1e-9)
    best = max((r for r in evaluated if r["combined"] is not None), key=lambda r: r["combined"])
    assert take.grasp["choice"]["order_head"][0] == best["index"]
    assert take.grasp["attempts"][0]["index"] == best["index"]
    assert take.metric_readings["take"]["graspable"] is not None
