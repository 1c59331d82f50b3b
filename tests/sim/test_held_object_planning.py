"""Planning with the object in hand near the receiver (issue 18): the fingers and the object
are checked at both ends of the slide they can make in the hand, and the collision-aware
reachability test refuses a pose whose arm configurations all touch the receiver."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from contacthandover.transforms import make_T

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def grasped(grasped_mug):
    """The mug world after a successful top-down grasp, and its saved state."""
    world, state, _ = grasped_mug
    return world, state


def _reset(world, state):
    pb.restoreState(state, physicsClientId=world.client)
    world.fetch.hold_position()


def _box(world, centre, half):
    c = world.client
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
    return pb.createMultiBody(0, col, -1, list(centre), physicsClientId=c)


def _finger_state(world):
    from contacthandover.sim.fetch import FINGER_JOINTS

    return world.fetch.joint_positions(FINGER_JOINTS)


def test_the_fingers_are_checked_at_both_ends_of_their_slide(grasped):
    """A box beside the hand along the fingers' slide axis: clear of the 2 cm margin as the
    fingers and the object are now, inside it once the pair slides to that end."""
    from contacthandover.sim.fetch import FINGER_JOINTS, FINGER_MAX_M, IK_JOINTS
    from contacthandover.sim.planning import CollisionChecker, PlanningConfig

    world, state = grasped
    _reset(world, state)
    fetch, c = world.fetch, world.client
    ql, qr = _finger_state(world)
    checker = CollisionChecker(world)
    want = [e for e in (min(FINGER_MAX_M - ql, qr), -min(ql, FINGER_MAX_M - qr)) if abs(e) > 1e-3]
    np.testing.assert_allclose(sorted(checker.slides), sorted(want), atol=1e-9)
    s = max(checker.slides, key=abs)
    assert abs(s) > 0.005
    # the direction the pair moves for that end, measured on the robot's left finger
    l_idx = fetch.joint_index[FINGER_JOINTS[0]]
    p0 = np.asarray(pb.getLinkState(fetch.body, l_idx, physicsClientId=c)[4])
    pb.resetJointState(fetch.body, l_idx, ql + s, physicsClientId=c)
    d = np.asarray(pb.getLinkState(fetch.body, l_idx, physicsClientId=c)[4]) - p0
    pb.resetJointState(fetch.body, l_idx, ql, physicsClientId=c)
    d /= np.linalg.norm(d)
    # a box that way, moved until the nearest of the fingers and the object is 2 cm + half
    # the slide from it: clear of the 2 cm margin now, inside it at the end of the slide
    gap = 0.02 + abs(s) / 2
    fingers = fetch.links_named(("l_gripper_finger_link", "r_gripper_finger_link"))
    sliding = [(world.obj.body, {})] + [(fetch.body, {"linkIndexA": j}) for j in fingers]
    # ahead of the palm, level with the finger tips (the palm is wider than the fingers)
    centre = p0 + 0.15 * d + 0.05 * fetch.T_world_gripper()[:3, 0]
    box = _box(world, centre, [0.05, 0.05, 0.05])
    try:
        for _ in range(4):
            dist = min(
                p[8]
                for body, link in sliding
                for p in pb.getClosestPoints(body, box, 1.0, physicsClientId=c, **link)
            )
            centre = centre - (dist - gap) * d
            pb.resetBasePositionAndOrientation(box, centre, [0, 0, 0, 1], physicsClientId=c)
        q = fetch.joint_positions(IK_JOINTS)
        obj_before = world.T_world_obj()
        for slide, expect in ((False, None), (True, "the receiver's body")):
            checker = CollisionChecker(world, PlanningConfig(finger_slide=slide))
            checker.human_body = box  # the box stands for the receiver's body
            checker.hand = set()
            assert checker.why(q) == expect
            # the fingers and the object are put back where they were
            np.testing.assert_allclose(_finger_state(world), [ql, qr], atol=1e-9)
            np.testing.assert_allclose(world.T_world_obj(), obj_before, atol=1e-9)
        # without the object attached, nothing slides
        assert CollisionChecker(world, attach_object=False).slides == []
    finally:
        pb.removeBody(box, physicsClientId=c)
        _reset(world, state)


def test_collision_free_checker_refuses_a_pose_in_the_receiver(grasped):
    """Next to the receiver, a reachable pose at the chest is refused (counted), the carrying
    pose is accepted with a collision-free configuration."""
    from contacthandover.sim import motion
    from contacthandover.sim._pb import get_T_world_base, set_T_world_base
    from contacthandover.sim.planning import CollisionChecker

    world, state = grasped
    _reset(world, state)
    fetch = world.fetch
    saved = fetch.save()
    try:
        # the robot close to the person, facing them, the object carried along
        c, body = world.client, world.obj.body
        T_go = np.linalg.inv(fetch.T_world_gripper()) @ get_T_world_base(body, c)
        T_base = motion.delivery_base_pose(world, distance_m=0.85)
        fetch.set_T_world_base(T_base)
        set_T_world_base(body, fetch.T_world_gripper() @ T_go, c)
        hm = world.human_model()
        chest = hm.T_world_base[:3, 3].copy()
        chest[:2] += 0.05 * hm.forward_world[:2]
        chest[2] = hm.shoulder_world[2] - 0.2
        inside = make_T(T_base[:3, :3], chest)
        free = fetch.T_world_gripper()  # where the arm carries the object: clear of all
        plain = motion.reachability_checker(world, T_base)
        assert plain(inside).success and plain(free).success
        reachable = motion.collision_free_checker(world)
        assert not reachable(inside).success
        assert reachable.rejected == 1 and reachable.why == "the receiver's body"
        ok = reachable(free)
        assert ok.success and reachable.rejected == 1, reachable.why
        assert (
            CollisionChecker(world, goal_position_world=free[:3, 3]).why(ok.joint_positions) is None
        )
        assert reachable(free) is ok  # cached
    finally:
        fetch.restore(saved)
        _reset(world, state)
