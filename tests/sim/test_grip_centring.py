"""Issue 28, drops in the delivery's arm motion: a grasp that the lift and carry accepted
lost the object in the arm motion (12 of 468 Table I episodes). Cause: both fingers pushed
with the same force, so the object slid along the closing axis, fingers and all, until a
finger stopped at a joint limit (0 or 0.05 m), where the grip let go under the motion's
accelerations. The fingers are now centred while holding (`hold_grip`).

The case: water_bottle seed 2, candidate 15 (dropped for ours+ in the take Table I run,
fingers at 0.050 / 0.021 m when the arm motion began). Replayed here from a fresh world it is
held, and centred (0.034 / 0.035 m), through the drive and an arm motion to a fixed handover
pose; without centring the drive ends with a finger at its 0.05 m limit (0.021 / 0.050), as
in the run (that fixed arm motion does not drop it, the run's ours+ motion did)."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.pipeline.grasp_cache import GRASP_STREAM
from contacthandover.sim import motion
from contacthandover.sim.config import GraspExecutionConfig, MotionConfig
from contacthandover.sim.fetch import FINGER_JOINTS, FINGER_MAX_M
from contacthandover.sim.grasp_execution import execute_ranked_grasps
from contacthandover.sim.world import HandoverWorld
from contacthandover.transforms import make_T

pytestmark = pytest.mark.sim

# the candidate's gripper_link pose in the world (4, 4) and width (m), from the run's grasps
T_WORLD_GRIPPER = np.array(
    [
        [-0.23693698644638062, 0.7532180547714233, -0.6136150198374644, 0.6308510035280604],
        [0.45266973972320557, -0.47325992584228516, -0.7557216014618309, 0.034741184095183925],
        [-0.859622597694397, -0.45682331919670105, -0.22882624017329078, 0.8627321013749294],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
WIDTH_M = 0.004063881933689117
SEED = 2


def _deliver(centring_n_per_m: float):
    """Grasp the candidate, drive to the receiver and move the gripper 0.65 m ahead of the
    base, 1.05 m high, approach axis towards the person; (execution, drive, delivery or
    None, finger joint positions (l, r) m after the drive or None)."""
    # the finger-sweep check (docs/grasps.md, "Fingers that land on the object") rejects this
    # candidate before physics; it stays off here, where the hold itself is the subject
    grasp = GraspExecutionConfig(grip_centring_n_per_m=centring_n_per_m, check_fingers=False)
    cfg = MotionConfig(grip=grasp)
    with HandoverWorld("water_bottle", seed=SEED) as world:
        ex = execute_ranked_grasps(
            world,
            T_WORLD_GRIPPER[None],
            np.array([WIDTH_M]),
            config=grasp,
            rng=np.random.default_rng([SEED, GRASP_STREAM]),
            max_attempts=1,
        )
        if not ex.success:
            return ex, None, None, None
        base = motion.delivery_base_pose(world, cfg.distance_to_human_m)
        moved = motion.drive_to_delivery(world, base, cfg)
        fingers = world.fetch.joint_positions(FINGER_JOINTS)
        if not moved.object_held:
            return ex, moved, None, fingers
        target = base @ make_T(np.eye(3), [0.65, 0.0, 1.05])
        return ex, moved, motion.move_gripper_to(world, target, cfg), fingers


@pytest.mark.slow
def test_dropped_grasp_is_held_through_the_delivery_or_rejected():
    ex, moved, delivered, fingers = _deliver(GraspExecutionConfig().grip_centring_n_per_m)
    if not ex.success:  # rejected at grasp time: with its physics outcome and reason
        attempt = ex.attempts[-1]
        assert attempt.stage == "physics" and attempt.outcome in ("slipped", "missed")
        assert attempt.reason
        return
    assert moved.object_held, moved.reason
    # centred: neither finger at a joint limit, the two within 5 mm of each other
    assert 1e-3 < fingers.min() and fingers.max() < FINGER_MAX_M - 1e-3, fingers
    assert abs(fingers[0] - fingers[1]) < 0.005, fingers
    assert delivered.failure_stage != "planning", delivered.failure
    assert delivered.object_held, delivered.failure


@pytest.mark.slow
def test_without_centring_the_fingers_wander_to_a_limit():
    """The cause, shown: the same grasp and drive with both fingers pushing alike."""
    ex, moved, _, fingers = _deliver(0.0)
    assert ex.success  # the lift and carry accepted it, as in the run
    assert fingers is not None
    at_limit = fingers.min() < 1e-3 or fingers.max() > FINGER_MAX_M - 1e-3
    assert at_limit or abs(fingers[0] - fingers[1]) > 0.01, fingers


def test_hold_grip_forces():
    """The centring term: the finger further out pushes harder, capped at half the force."""
    from contacthandover.sim.grasp_execution import hold_grip

    class FakeFetch:
        body, client = 0, 0
        joint_index = {n: i for i, n in enumerate(FINGER_JOINTS)}
        finger_joints = FINGER_JOINTS

        def __init__(self, q):
            self.q = np.array(q, float)
            self.calls = []

        def joint_positions(self, names):
            return self.q

        def command_fingers(self, finger_m, force_n):
            self.calls.append(("both", finger_m, force_n))

    from contacthandover.sim import recorded

    sent = {}

    def fake_array(body, joints, mode, targetPositions, forces, physicsClientId):
        sent["forces"] = list(forces)
        sent["targets"] = list(targetPositions)

    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(recorded, "setJointMotorControlArray", fake_array)
        hold_grip(FakeFetch([0.03, 0.02]), 100.0, 2000.0)  # l 1 cm further out
        assert sent["forces"] == pytest.approx([120.0, 80.0])
        assert sent["targets"] == [0.0, 0.0]
        hold_grip(FakeFetch([0.0, 0.05]), 100.0, 2000.0)  # capped
        assert sent["forces"] == pytest.approx([50.0, 150.0])
        hold_grip(FakeFetch([0.03, 0.02]), 100.0, 0.0)  # off: the grip force alone
        assert sent["forces"] == pytest.approx([100.0, 100.0])
    finally:
        mp.undo()
