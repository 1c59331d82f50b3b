"""Panda (Contact-GraspNet / ACRONYM) grasp frames to Fetch ``gripper_link`` poses.

Panda grasp frame: z = approach, x = closing (baseline), origin at the gripper base; the
fingertip contacts lie ``PANDA_DEPTH_M`` = 0.1034 m along z. Fetch ``gripper_link``: x = approach,
fingers close along y, origin between the fingers (`robot/gripper.py`). The rotation maps
Fetch x -> Panda z, Fetch y -> Panda x and Fetch z -> Panda y (a cyclic permutation, det +1).

Depth: the Panda contact point (0, 0, 0.1034) in the grasp frame is put at the Fetch finger
pads' mid-length along the approach axis (fraction ``pad_fraction`` = 0.5 from the pads' back
edge to their tips, read from the finger collision boxes of the URDF), so the surface the
Panda fingertips would touch sits between the Fetch finger pads. Pure numpy.

All these numbers (rotation, contact depth, pad fraction) are the Fetch's robot description
(`robot.robots.FETCH.grasp_frame`); `robot.gripper.T_grasp_ee` does the arithmetic for any
robot.
"""

from __future__ import annotations

import numpy as np

from contacthandover.errors import InputError
from contacthandover.robot.description import RobotDescription
from contacthandover.robot.gripper import GripperGeometry, T_grasp_ee, fetch_gripper_geometry
from contacthandover.robot.robots import FETCH

PANDA_DEPTH_M = FETCH.grasp_frame.contact_depth_m  # gripper base to the fingertip contact, on z
R_PANDA_FETCH = FETCH.grasp_frame.R_grasp_ee_array  # columns: Fetch axes in the grasp frame
FETCH_PAD_FRACTION = FETCH.grasp_frame.pad_fraction


def finger_pad_x_range_m(geometry: GripperGeometry | None = None) -> tuple[float, float]:
    """(back, tip) of the finger pads along gripper_link x (m), from the finger boxes."""
    g = geometry or fetch_gripper_geometry()
    return g.pad_range_m()


def T_panda_fetch(
    pad_fraction: float = FETCH_PAD_FRACTION, geometry: GripperGeometry | None = None
) -> np.ndarray:
    """4x4 pose of Fetch ``gripper_link`` in the Panda grasp frame: the Panda contact point lies
    at `pad_fraction` (0 = pads' back edge, 1 = tips) of the Fetch pads along the approach."""
    if not 0.0 <= pad_fraction <= 1.0:
        raise InputError(f"pad_fraction must lie in [0, 1], got {pad_fraction}")
    return T_grasp_ee(FETCH, pad_fraction, geometry or fetch_gripper_geometry())


def panda_to_fetch(
    T_world_panda: np.ndarray,
    pad_fraction: float = FETCH_PAD_FRACTION,
    geometry: GripperGeometry | None = None,
) -> np.ndarray:
    """(M, 4, 4) Fetch ``gripper_link`` poses (world) for (M, 4, 4) Panda grasp frames."""
    T = np.asarray(T_world_panda, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise InputError(f"Panda grasp poses must be (M, 4, 4), got shape {T.shape}")
    return T @ T_panda_fetch(pad_fraction, geometry)


def grasps_to_ee(T_world_grasp: np.ndarray, robot: RobotDescription = FETCH) -> np.ndarray:
    """(M, 4, 4) poses (world) of `robot`'s end-effector link for (M, 4, 4) Contact-GraspNet
    grasp frames (`robot.gripper.T_grasp_ee`; the Fetch's is `panda_to_fetch`)."""
    if robot == FETCH:
        return panda_to_fetch(T_world_grasp)
    T = np.asarray(T_world_grasp, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise InputError(f"grasp poses must be (M, 4, 4), got shape {T.shape}")
    return T @ T_grasp_ee(robot)
