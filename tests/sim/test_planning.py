"""The arm planner: around a box that the straight joint line hits, a handover pose inside
the receiver refused, the time parameterisation's limits, and the safety record."""

from __future__ import annotations

import time

import numpy as np
import pybullet as pb
import pytest

from contacthandover.errors import InputError
from contacthandover.sim.fetch import IK_JOINTS
from contacthandover.sim.planning import (
    CollisionChecker,
    PlanningConfig,
    densify,
    plan_arm_path,
    time_parameterise,
)
from contacthandover.transforms import make_T


@pytest.fixture(scope="module")
def empty_world():
    from contacthandover import assets
    from contacthandover.errors import AssetError

    try:
        assets.assets_root()
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld(None, seed=0) as w:
        yield w


def _ik(world, p, rng):
    # gripper pointing forward (+x), fingers horizontal
    res = world.fetch.solve_ik(make_T(np.eye(3), p), rng)
    assert res.success
    return res.joint_positions


def _box(world, centre, half):
    c = world.client
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
    return pb.createMultiBody(0, col, -1, list(centre), physicsClientId=c)


def test_planner_goes_around_a_box_that_the_straight_line_hits(empty_world):
    w = empty_world
    rng = np.random.default_rng(0)
    saved = w.fetch.save()
    try:
        q_a = _ik(w, [0.55, -0.45, 1.15], rng)
        q_b = _ik(w, [0.55, 0.45, 1.15], rng)
        # the gripper's position half-way along the straight joint line: a box there
        mid = w.fetch.forward_kinematics(0.5 * (q_a + q_b))[:3, 3]
        box = _box(w, mid, [0.06, 0.06, 0.06])
        w.fetch.set_joint_positions(IK_JOINTS, q_a)
        checker = CollisionChecker(w, attach_object=False)
        checker.add_obstacle("box", box)
        assert checker.why(q_a) is None and checker.why(q_b) is None
        line = plan_arm_path(w, q_b, checker, rng, planner="interpolate")
        assert not line.success and "collision" in line.failure
        # the box is what the line hits
        bad = checker.first_invalid(np.stack([q_a, q_b]), 0.02)
        assert bad is not None
        states = densify(np.stack([q_a, q_b]), 0.02)
        assert checker.why(states[bad]) == "the box"
        plan = plan_arm_path(w, q_b, checker, np.random.default_rng(1), planner="rrtconnect")
        assert plan.success, plan.failure
        np.testing.assert_allclose(plan.path[0], q_a)
        np.testing.assert_allclose(plan.path[-1], q_b)
        assert len(plan.path) >= 3  # not the straight line
        # the path is collision-free at a finer resolution than the planner's final check
        assert checker.first_invalid(plan.path, 0.005) is None
        # and it went around: the gripper never enters the box
        lo, hi = np.asarray(mid) - 0.06, np.asarray(mid) + 0.06
        for q in densify(plan.path, 0.01):
            p = w.fetch.forward_kinematics(q)[:3, 3]
            assert not np.all((p > lo) & (p < hi))
        assert plan.length > np.linalg.norm(q_b - q_a) - 1e-9
        # same seed, same path
        again = plan_arm_path(w, q_b, checker, np.random.default_rng(1), planner="rrtconnect")
        np.testing.assert_array_equal(again.path, plan.path)
        # ... on a busy CPU too: every check 1 ms slower, the same checks and the same path
        # (the budgets count checks, not seconds)
        fast, calls = checker.valid, [0]

        def counted(q, delay_s=0.0):
            calls[0] += 1
            time.sleep(delay_s)
            return fast(q)

        runs = []
        for delay_s in (0.0, 0.001):
            calls[0] = 0
            checker.valid = lambda q, d=delay_s: counted(q, d)
            try:
                p = plan_arm_path(
                    w, q_b, checker, np.random.default_rng(1), PlanningConfig(range_rad=0.1)
                )
            finally:
                checker.valid = fast
            runs.append((calls[0], p.path))
        assert runs[0][0] == runs[1][0]
        np.testing.assert_array_equal(runs[1][1], runs[0][1])
        pb.removeBody(box, physicsClientId=w.client)
    finally:
        w.fetch.restore(saved)


def test_a_handover_pose_inside_the_receiver_is_refused(empty_world):
    from contacthandover.sim import motion

    w = empty_world
    saved = w.fetch.save()
    try:
        hm = w.human_model()
        # the robot close to the person, facing them
        T_base = motion.delivery_base_pose(w, distance_m=0.85)
        w.fetch.set_T_world_base(T_base)
        chest = hm.T_world_base[:3, 3].copy()
        chest[:2] += 0.05 * hm.forward_world[:2]
        chest[2] = hm.shoulder_world[2] - 0.2
        target = make_T(T_base[:3, :3], chest)
        cfg = motion.MotionConfig()
        ik = w.fetch.solve_ik(target, np.random.default_rng(0))
        assert ik.success  # reachable: only the collision check refuses it
        q_before = w.fetch.joint_positions(IK_JOINTS)
        plan, _, _ = motion.plan_to_handover(
            w, target, ik.joint_positions, cfg, np.random.default_rng(0)
        )
        assert not plan.success and "receiver's body" in plan.failure
        np.testing.assert_allclose(w.fetch.joint_positions(IK_JOINTS), q_before)
    finally:
        w.fetch.restore(saved)


def test_the_receiving_hand_is_excluded_only_near_the_goal(empty_world):
    w = empty_world
    saved = w.fetch.save()
    try:
        checker_far = CollisionChecker(w, attach_object=False, goal_position_world=[9, 9, 9])
        hand = checker_far.hand
        assert hand and all(j in w.human.hand_links() for j in hand)
        gripper = w.fetch.T_world_gripper()[:3, 3]
        near = CollisionChecker(w, attach_object=False, goal_position_world=gripper + 0.01)
        far = CollisionChecker(w, attach_object=False, goal_position_world=gripper + 0.2)
        assert near.hand_excluded() and not far.hand_excluded()
    finally:
        w.fetch.restore(saved)


def test_time_parameterisation_respects_the_limits():
    cfg = PlanningConfig()
    path = np.array([np.zeros(8), np.r_[0.3, np.full(7, 1.0)], np.r_[0.1, np.full(7, -0.5)]])
    dt = 1 / 240
    traj = time_parameterise(path, dt, cfg)
    np.testing.assert_allclose(traj[0], path[0])
    np.testing.assert_allclose(traj[-1], path[-1], atol=1e-9)
    vel = np.diff(traj, axis=0) / dt
    assert np.abs(vel[:, 0]).max() <= cfg.max_torso_speed_m_s * 1.01
    assert np.abs(vel[:, 1:]).max() <= cfg.max_joint_speed_rad_s * 1.01
    acc = np.diff(vel, axis=0) / dt
    assert np.abs(acc[:, 1:]).max() <= cfg.max_joint_accel_rad_s2 * 1.05 + 1e-6 / dt
    # the waypoint in the middle is passed through at rest
    k = int(np.argmin(np.linalg.norm(traj - path[1], axis=1)))
    assert np.linalg.norm(traj[k] - path[1]) < 1e-9


def test_bad_planner_inputs(empty_world):
    with pytest.raises(InputError, match="planner"):
        plan_arm_path(empty_world, np.zeros(8), None, np.random.default_rng(0), planner="prm")
    with pytest.raises(InputError, match="max_checks"):
        PlanningConfig(max_checks=0)
    with pytest.raises(InputError, match="simplify_checks"):
        PlanningConfig(simplify_checks=-1)
    from contacthandover.sim.motion import MotionConfig

    with pytest.raises(InputError, match="rrtconnect"):
        MotionConfig(planner="straight")
