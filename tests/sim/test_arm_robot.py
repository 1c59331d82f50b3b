"""`sim.arm_robot.ArmRobot` is the one base of the Fetch and the pedestal arm: both read their
names from their descriptions, record their motor commands (a world snapshot holds them),
share the gripper's open/close and the base path, and refuse what neither can do."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.errors import AssetError, InputError
from contacthandover.robot.robots import FETCH, PANDA

pb = pytest.importorskip("pybullet")
pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def robots(sim_assets):
    from contacthandover.sim.fetch import Fetch
    from contacthandover.sim.panda import PedestalArm

    c = pb.connect(pb.DIRECT)
    try:
        fetch = Fetch(c, FETCH.urdf_path())
        panda = PedestalArm(c)
        panda.set_base_pose(0.0, 2.0, 0.0)
        yield c, fetch, panda
    finally:
        pb.disconnect(c)


def test_both_robots_are_one_kind(robots):
    from contacthandover.sim.arm_robot import ArmRobot

    _, fetch, panda = robots
    for robot, d in ((fetch, FETCH), (panda, PANDA)):
        assert isinstance(robot, ArmRobot) and robot.description is d
        assert robot.arm_joints == d.arm.joints
        assert set(robot.finger_joints) == set(d.gripper.finger_joints)
        assert robot.ee_link == robot.joint_index[_joint_of_link(robot, d.ee_link)]
        np.testing.assert_array_equal(
            robot.T_world_ee(), robot.forward_kinematics(robot.joint_positions())
        )
    np.testing.assert_array_equal(fetch.T_world_gripper(), fetch.T_world_ee())


def _joint_of_link(robot, link: str) -> str:
    for name, j in robot.joint_index.items():
        if pb.getJointInfo(robot.body, j, physicsClientId=robot.client)[12].decode() == link:
            return name
    raise AssertionError(link)


def test_motor_commands_of_both_are_recorded(robots):
    from contacthandover.sim import recorded

    c, fetch, panda = robots
    fetch.hold_position()
    panda.hold_position()
    panda.command_gripper(0.03, force_n=7.0)
    motors = recorded.settings(c)[0]
    for robot in (fetch, panda):
        for name in (*robot.arm_joints, *robot.finger_joints):
            assert (robot.body, robot.joint_index[name]) in motors, name
    finger = motors[(panda.body, panda.joint_index[PANDA.gripper.finger_joints[0]])]
    assert finger["targetPosition"] == pytest.approx(0.015) and finger["force"] == 7.0
    assert finger["maxVelocity"] == 0.1


def test_gripper_units_and_limits(robots):
    _, fetch, panda = robots
    fetch.set_gripper_opening(0.03)  # the Fetch: per finger
    assert fetch.gripper_opening_m() == pytest.approx(0.06)
    fetch.set_gripper_opening(0.2)  # clamped to the travel
    assert fetch.gripper_opening_m() == pytest.approx(2 * FETCH.gripper.finger_travel_m[1])
    panda.set_gripper_opening(0.03)  # the Panda: the width between the fingers
    assert panda.gripper_opening_m() == pytest.approx(0.03)
    for robot in (fetch, panda):
        with pytest.raises(InputError, match="gripper force"):
            robot.command_gripper(0.0, 0.0)
        with pytest.raises(InputError, match="gripper force"):
            robot.command_fingers(0.0, float("nan"))


def test_base_path_is_shared(robots):
    _, fetch, panda = robots
    paths = []
    for robot in (fetch, panda):
        robot.set_base_pose(1.0, -1.0, 0.3)
        poses: list = []
        robot.drive_base_to(
            0.2, 0.5, -2.0, on_step=lambda r=robot, p=poses: p.append(r.base_pose_xy_yaw())
        )
        paths.append(np.array(poses))
    np.testing.assert_allclose(paths[0], paths[1], atol=1e-9)
    assert paths[0].shape[0] > 10
    np.testing.assert_allclose(paths[0][-1], (0.2, 0.5, -2.0), atol=1e-9)
    panda.set_base_pose(0.0, 2.0, 0.0)
    fetch.set_base_pose(0.0, 0.0, 0.0)


def test_wrong_finger_joints_are_refused(robots):
    from contacthandover.sim.arm_robot import ArmRobot

    c, fetch, _ = robots
    with pytest.raises(InputError, match="finger joints"):
        ArmRobot(c, fetch.body, FETCH, FETCH.urdf_path(), "", finger_joints=("a", "b"))
    with pytest.raises(AssetError, match="no joint 'nope'"):
        ArmRobot(c, fetch.body, FETCH, FETCH.urdf_path(), "the hint", extra_joints=("nope",))
