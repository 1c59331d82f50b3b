"""A third robot is one record plus its URDF: a two-link arm with a parallel gripper, written
here, passes the description checks (`robot.checks`), its chain's forward kinematics equal
the planar two-link formula, its IK reaches a pose, its gripper boxes come from its box
collisions; broken records are named. The Fetch and the Panda pass the same checks."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from contacthandover import assets
from contacthandover.errors import AssetError, InputError
from contacthandover.robot.checks import check_robot, description_problems
from contacthandover.robot.description import (
    ArmDescription,
    BaseDescription,
    CameraDescription,
    GraspFrameDescription,
    GripperDescription,
    RobotDescription,
    UrdfSource,
)
from contacthandover.robot.robots import FETCH, PANDA

L1, L2, Z0 = 0.30, 0.25, 0.10  # link lengths and shoulder height (m) of two_link.urdf

TWO_LINK_URDF = Path(__file__).with_name("two_link.urdf")  # written for these tests


def two_link_robot(urdf_path) -> RobotDescription:
    return RobotDescription(
        name="two_link",
        urdf=UrdfSource("file", str(urdf_path)),
        arm=ArmDescription(("shoulder", "elbow"), (-2.4, -2.4), (2.4, 2.4), (False, False)),
        ee_link="palm",
        gripper=GripperDescription(
            "palm",
            ("finger_a_joint", "finger_b_joint"),
            ("finger_a", "finger_b"),
            (0.0, 0.03),
            0.06,
            15.0,
        ),  # fmt: skip
        grasp_frame=GraspFrameDescription(
            ((0.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)), pad_fraction=0.5
        ),
        home=(0.0, 0.5),
        carry=None,
        base=BaseDescription("pedestal", 0.5, (0.2, 0.2)),
        camera=CameraDescription("fixed", 45.0, position_base_m=(0, 0, 1), target_base_m=(1, 0, 0)),
    )


@pytest.fixture
def robot() -> RobotDescription:
    return two_link_robot(TWO_LINK_URDF)


def test_a_third_robot_passes_the_checks(robot):
    from contacthandover.robot.gripper import T_grasp_ee, gripper_geometry
    from contacthandover.robot.kinematics import KinematicChain

    assert description_problems(robot) == []
    check_robot(robot)
    chain = KinematicChain.from_urdf(robot.urdf_path(), robot.arm.joints, robot.ee_link)
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.arm.lower, robot.arm.upper, (20, 2))
    T = chain.forward(q)
    s = q.sum(1)
    expected = np.stack(
        [L1 * np.cos(q[:, 0]) + L2 * np.cos(s), L1 * np.sin(q[:, 0]) + L2 * np.sin(s), 0 * s + Z0],
        1,
    )
    np.testing.assert_allclose(T[:, :3, 3], expected, atol=1e-12)
    # the palm's z (the approach) points along the forearm, its y (closing) stays vertical-free
    np.testing.assert_allclose(T[:, :3, 2], np.stack([np.cos(s), np.sin(s), 0 * s], 1), atol=1e-12)
    # IK back to a reachable pose from random starts, inside the limits
    q_goal = np.array([0.7, -1.1])
    qs, e_p, e_r = chain.solve_ik(
        chain.forward(q_goal), rng.uniform(-2.4, 2.4, (8, 2)), robot.arm.lower_array,
        robot.arm.upper_array,
    )  # fmt: skip
    best = int(np.argmin(e_p + e_r))
    assert e_p[best] < 1e-4 and e_r[best] < 1e-3
    np.testing.assert_allclose(chain.forward(qs[best]), chain.forward(q_goal), atol=2e-4)
    # gripper from the box collisions: closing along +y, approach +z, 2 x 0.03 m of travel
    g = gripper_geometry(robot)
    np.testing.assert_array_equal(g.approach_axis, [0, 0, 1])
    np.testing.assert_array_equal(g.closing_axis, [0, 1, 0])
    assert g.max_width_m == pytest.approx(0.06, abs=1e-12)
    assert g.pad_range_m() == pytest.approx((0.05, 0.09))
    # a grasp's contact (0.1034 along its z) lands mid-pad, at 0.07 along the palm's z
    np.testing.assert_allclose(T_grasp_ee(robot)[:3, 3], [0, 0, 0.1034 - 0.07], atol=1e-12)


def test_broken_records_are_named(robot):
    wrong_joint = dataclasses.replace(
        robot, arm=dataclasses.replace(robot.arm, joints=("shoulder", "wrist"))
    )
    problems = description_problems(wrong_joint)
    assert any("the description names shoulder, wrist" in p for p in problems)
    assert "arm joint wrist is not in the URDF" in problems
    too_wide = dataclasses.replace(
        robot, arm=dataclasses.replace(robot.arm, lower=(-3.0, -2.4), upper=(3.0, 2.4))
    )
    assert description_problems(too_wide) == [
        "arm joint shoulder: limits [-3.0, 3.0] leave the URDF's [-2.5, 2.5]"
    ]
    swapped = dataclasses.replace(
        robot,
        gripper=dataclasses.replace(robot.gripper, finger_links=("finger_b", "finger_a")),
    )
    assert len(description_problems(swapped)) == 2
    wider = dataclasses.replace(robot, gripper=dataclasses.replace(robot.gripper, max_width_m=0.08))
    assert description_problems(wider) == [
        "gripper opens to 0.0600 m between the finger boxes, described 0.08 m"
    ]
    deep = dataclasses.replace(
        robot, grasp_frame=dataclasses.replace(robot.grasp_frame, pad_fraction=None)
    )  # the contact 0.1034 along the palm's z is beyond the 0.09 m fingertips
    assert any("outside the closing volume" in p for p in description_problems(deep))
    with pytest.raises(InputError, match="robot two_link disagrees with its URDF: gripper opens"):
        check_robot(wider)
    with pytest.raises(AssetError, match="robot URDF missing"):
        check_robot(dataclasses.replace(robot, urdf=UrdfSource("file", "/no/such.urdf")))
    with pytest.raises(InputError, match="palm link 'fore' must be the end-effector link"):
        dataclasses.replace(robot, gripper=dataclasses.replace(robot.gripper, palm_link="fore"))


@pytest.mark.parametrize("described", [FETCH, PANDA], ids=["fetch", "panda"])
def test_fetch_and_panda_pass_the_checks(described):
    if described.urdf.source == "asset":
        try:
            assets.assets_root()
        except AssetError as exc:
            pytest.skip(f"assets not available: {exc}")
    assert description_problems(described) == []
