"""Fetch wrapper: FK, IK on reachable and unreachable poses, gripper, base, head camera,
collision queries."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.sim.fetch import FINGER_JOINTS, HEAD_JOINTS, IK_JOINTS
from contacthandover.transforms import angle_between_rotations, make_T


@pytest.fixture
def fetch(world):
    state = world.fetch.save()
    yield world.fetch
    world.fetch.restore(state)


def test_ik_recovers_fk_of_random_configurations(fetch):
    rng = np.random.default_rng(1)
    others = fetch.joint_positions((*HEAD_JOINTS, *FINGER_JOINTS, "r_wheel_joint"))
    before = fetch.joint_positions(IK_JOINTS)
    results = []
    for _ in range(20):
        q = fetch.random_configuration(rng)
        target = fetch.forward_kinematics(q)
        res = fetch.solve_ik(target, rng)
        results.append(res)
        assert np.all(res.joint_positions >= fetch.lower - 1e-9)
        assert np.all(res.joint_positions <= fetch.upper + 1e-9)
        # independent check of the reported error: FK of the returned joints
        T = fetch.forward_kinematics(res.joint_positions)
        assert np.linalg.norm(T[:3, 3] - target[:3, 3]) == pytest.approx(
            res.position_error_m, abs=1e-9
        )
        assert angle_between_rotations(T[:3, :3], target[:3, :3]) == pytest.approx(
            res.angle_error_rad, abs=1e-6
        )
    assert np.mean([r.success for r in results]) >= 0.9
    assert all(r.position_error_m < 0.01 for r in results if r.success)
    # pure state: nothing else moved and the joints are restored
    np.testing.assert_allclose(fetch.joint_positions(IK_JOINTS), before, atol=1e-12)
    np.testing.assert_allclose(
        fetch.joint_positions((*HEAD_JOINTS, *FINGER_JOINTS, "r_wheel_joint")), others
    )


def test_ik_apply_leaves_solution(fetch):
    rng = np.random.default_rng(2)
    target = fetch.forward_kinematics(fetch.random_configuration(rng))
    res = fetch.solve_ik(target, rng, apply=True)
    assert res.success
    np.testing.assert_allclose(fetch.T_world_gripper()[:3, 3], target[:3, 3], atol=0.01)


def test_ik_unreachable_reports_failure(fetch):
    rng = np.random.default_rng(3)
    far = make_T(t=fetch.T_world_base()[:3, 3] + [3.0, 0.0, 1.0])
    res = fetch.solve_ik(far, rng)
    assert not res.success
    assert res.position_error_m > 1.5
    assert np.all(res.joint_positions >= fetch.lower - 1e-9)
    # above the highest point the arm can reach (shoulder 1.17 m at full torso + ~1.1 m arm)
    high = fetch.T_world_base() @ make_T(t=[0.2, 0.0, 2.6])
    res = fetch.solve_ik(high, rng)
    assert not res.success and res.position_error_m > 0.2


def test_torso_lifts_gripper_vertically(fetch):
    q = np.zeros(len(IK_JOINTS))
    T0 = fetch.forward_kinematics(q)
    q[0] = 0.3
    T1 = fetch.forward_kinematics(q)
    np.testing.assert_allclose(T1[:3, 3] - T0[:3, 3], [0, 0, 0.3], atol=1e-6)
    np.testing.assert_allclose(T1[:3, :3], T0[:3, :3], atol=1e-9)


def test_base_motion_moves_the_gripper_rigidly(fetch):
    T_gripper_0 = fetch.T_world_gripper()
    T_base_0 = fetch.T_world_base()
    fetch.drive_base_to(-0.5, 0.3, np.pi)
    x, y, yaw = fetch.base_pose_xy_yaw()
    assert (x, y) == pytest.approx((-0.5, 0.3), abs=1e-6)
    assert np.cos(yaw - np.pi) == pytest.approx(1.0, abs=1e-9)
    assert fetch.T_world_base()[2, 3] == pytest.approx(0.0, abs=1e-9)
    T_move = fetch.T_world_base() @ np.linalg.inv(T_base_0)
    np.testing.assert_allclose(fetch.T_world_gripper(), T_move @ T_gripper_0, atol=1e-6)
    fetch.set_base_pose(0.0, 0.0, 0.0)
    np.testing.assert_allclose(fetch.T_world_base(), T_base_0, atol=1e-6)


def test_gripper_close_and_open_with_force(fetch):
    fetch.set_gripper_opening(0.05)
    assert fetch.gripper_opening_m() == pytest.approx(0.10)
    closed = fetch.close_gripper(force_n=40.0)
    assert closed < 0.005
    opened = fetch.open_gripper(force_n=40.0)
    assert opened > 0.09
    fetch.hold_position()


def test_head_camera_looks_at_point(world, fetch):
    target = world.table_top_centre_world() + [0.1, 0.1, 0.0]
    fetch.point_head(target)
    cam = fetch.head_camera(320, 240)
    uv, z = cam.project(target[None])
    assert z[0] > 0.3
    # aimed by the head joints (the RGB frame is 2 cm off the pan axis): near the centre
    assert np.linalg.norm(uv[0] - [160, 120]) < 25
    # optical axes: z forward, y down (opencv)
    assert cam.T_world_camera[2, 1] < 0


def test_collision_helper(world, fetch):
    assert not fetch.in_collision(world.table)
    assert all(d > 0 for _, d in fetch.closest_points(world.table, 0.5))
    x_table = world.config.table_centre_xy[0]
    fetch.set_base_pose(x_table - 0.3, 0.0, 0.0)  # base pushed into the table
    hits = fetch.closest_points(world.table, 0.0)
    assert hits and min(d for _, d in hits) < 0
    assert fetch.in_collision(world.table)
    fetch.set_base_pose(0.0, 0.0, 0.0)
    assert not fetch.in_collision(world.table)
