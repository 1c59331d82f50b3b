"""The receiver-first steps' small decisions (issue 18), on hand-built records: the arm
motion's goal is the collision-free configuration of the chosen pose, and a slip correction
is worth a second motion only when it is predicted to break fewer constraints."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from contacthandover.delivery.receiver_plan import ReceiverPlanConfig
from contacthandover.pipeline import receiver_steps


def _ep(collision_free: bool, ik_result):
    plan = ReceiverPlanConfig(collision_free_pose=collision_free)
    return SimpleNamespace(
        config=SimpleNamespace(receiver_plan=plan),
        orientation=SimpleNamespace(ik_result=ik_result),
    )


def test_the_goal_configuration_is_the_pose_searchs():
    q = np.arange(8.0)
    found = SimpleNamespace(joint_positions=q)
    assert receiver_steps.goal_configuration(_ep(True, found)) is q
    assert receiver_steps.goal_configuration(_ep(False, found)) is None
    assert receiver_steps.goal_configuration(_ep(True, None)) is None


def test_violations_count_the_broken_constraints():
    def rec(*oks):
        return {f"c{i}": {"ok": ok, "value": 0.0, "limit": 0.0} for i, ok in enumerate(oks)}

    assert receiver_steps._violations(rec(True, True)) == 0
    assert receiver_steps._violations(rec(False, True, False)) == 2
    assert receiver_steps._violations({}) == 0
