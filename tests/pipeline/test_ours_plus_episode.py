"""End to end: one ours+ episode on the mug (grasp chosen for the delivery, receiver-first
pose, constraints recorded) next to the paper's ours on the same prepared scene."""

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
    assert plus.reachability > ours.reachability  # the gripper no longer sits between
