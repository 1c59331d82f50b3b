"""The robots the project knows, one `RobotDescription` each, and `robot_description(name)`.

- **fetch**: the values the simulator and the grasp frames have always used (its URDF from
  the assets, ``torso_lift_joint`` + the 7 arm joints with the URDF's limits, continuous
  rolls limited to [-pi, pi], ``gripper_link``, the tucked arm with the torso down, the
  head camera with the PrimeSense's field of view, grasp contacts mid-pad).
- **panda**: pybullet_data's ``franka_panda/panda.urdf`` on a pedestal. Its hand is the
  gripper Contact-GraspNet was trained on: the grasp frame's origin is ``panda_hand``'s
  (the finger joints sit 0.0584 m along z in both), the grasp's closing x is the hand's
  finger axis y, so the transform is a quarter turn about z and nothing else. Arm limits
  are the URDF's ``safety_controller`` soft limits (Franka's published ones, inside the hard
  ``limit`` values); ``home`` is Franka's "ready" pose.
"""

from __future__ import annotations

import numpy as np

from contacthandover.errors import InputError
from contacthandover.robot.description import (
    ArmDescription,
    BaseDescription,
    CameraDescription,
    GraspFrameDescription,
    GripperDescription,
    RobotDescription,
    UrdfSource,
)

_PI = float(np.pi)

FETCH = RobotDescription(
    name="fetch",
    urdf=UrdfSource("asset", "fetch/robots/fetch_pybullet.urdf"),
    arm=ArmDescription(
        joints=(
            "torso_lift_joint",
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "upperarm_roll_joint",
            "elbow_flex_joint",
            "forearm_roll_joint",
            "wrist_flex_joint",
            "wrist_roll_joint",
        ),
        lower=(0.0, -1.6056, -1.221, -_PI, -2.251, -_PI, -2.16, -_PI),
        upper=(0.38615, 1.6056, 1.518, _PI, 2.251, _PI, 2.16, _PI),
        prismatic=(True, False, False, False, False, False, False, False),
    ),
    ee_link="gripper_link",
    gripper=GripperDescription(
        palm_link="gripper_link",
        finger_joints=("r_gripper_finger_joint", "l_gripper_finger_joint"),
        finger_links=("r_gripper_finger_link", "l_gripper_finger_link"),
        finger_travel_m=(0.0, 0.05),
        max_width_m=0.0994,
        finger_force_n=60.0,
    ),
    grasp_frame=GraspFrameDescription(
        R_grasp_ee=((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),
        contact_depth_m=0.1034,
        pad_fraction=0.5,
    ),
    # torso down, the usual tucked arm: clear of a table in front
    home=(0.0, 1.32, 1.40, -0.2, 1.72, 0.0, 1.66, 0.0),
    carry=None,
    base=BaseDescription("wheeled"),
    camera=CameraDescription(
        kind="head",
        fov_y_deg=float(np.rad2deg(2 * np.arctan(240 / 554.25))),  # the PrimeSense's
        link="head_camera_rgb_optical_frame",
        pan_joint="head_pan_joint",
        tilt_joint="head_tilt_joint",
    ),
)

PANDA_PEDESTAL_HEIGHT_M = 0.60

PANDA = RobotDescription(
    name="panda",
    urdf=UrdfSource("pybullet_data", "franka_panda/panda.urdf"),
    arm=ArmDescription(
        joints=tuple(f"panda_joint{k}" for k in range(1, 8)),
        lower=(-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
        upper=(2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
        prismatic=(False,) * 7,
    ),
    ee_link="panda_hand",
    gripper=GripperDescription(
        palm_link="panda_hand",
        finger_joints=("panda_finger_joint1", "panda_finger_joint2"),
        finger_links=("panda_leftfinger", "panda_rightfinger"),
        finger_travel_m=(0.0, 0.04),
        max_width_m=0.0797,
        finger_force_n=20.0,
    ),
    grasp_frame=GraspFrameDescription(
        # columns: the hand's x = -grasp y, y = grasp x (the fingers' axis), z = grasp z
        R_grasp_ee=((0.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
        contact_depth_m=0.1034,
        pad_fraction=None,
    ),
    home=(0.0, -_PI / 4, 0.0, -3 * _PI / 4, 0.0, _PI / 2, _PI / 4),
    carry=(0.0, -0.9, 0.0, -2.6, 0.0, 1.7, _PI / 4),
    base=BaseDescription(
        "pedestal", pedestal_height_m=PANDA_PEDESTAL_HEIGHT_M, pedestal_size_m=(0.30, 0.30)
    ),
    camera=CameraDescription(
        kind="fixed",
        fov_y_deg=float(np.rad2deg(2 * np.arctan(240 / 554.25))),
        position_base_m=(-0.10, 0.30, 1.35),
        target_base_m=(0.65, 0.0, 0.73),
    ),
)

ROBOTS: dict[str, RobotDescription] = {r.name: r for r in (FETCH, PANDA)}
# the robots the handover pipeline (grasp execution, motion, planning, delivery) drives
PIPELINE_ROBOTS = ("fetch", "panda")
# the robots the simulator-free plan (`contacthandover.plan`: its gripper and reach) models
PLAN_ROBOTS = ("fetch",)


def robot_description(name: str) -> RobotDescription:
    """The description of the robot called `name`; `InputError` naming the known ones."""
    try:
        return ROBOTS[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown robot {name!r}; use one of {', '.join(ROBOTS)}") from None


def check_pipeline_robot(
    name: str, drives: tuple[str, ...] = PIPELINE_ROBOTS, what: str = "the handover pipeline"
) -> str:
    """`name` if `what` (default the handover pipeline, `PIPELINE_ROBOTS`) drives that robot
    (one of `drives`); a one-line `InputError` otherwise (an unknown name, or a described
    robot it is not wired for yet)."""
    robot_description(name)
    if name not in drives:
        loader = "sim/panda.py" if ROBOTS[name].base.kind == "pedestal" else "sim/fetch.py"
        raise InputError(
            f"robot {name!r} is described and loads in {loader}, but {what} "
            f"drives only the {', '.join(drives)} so far"
        )
    return name
