"""Panda (Contact-GraspNet / ACRONYM) grasp frames to Fetch ``gripper_link`` poses.

Panda grasp frame: z = approach, x = closing (baseline), origin at the gripper base; the
fingertip contacts lie ``PANDA_DEPTH_M`` = 0.1034 m along z. Fetch ``gripper_link``: x = approach,
fingers close along y, origin between the fingers (`robot/gripper.py`). The rotation maps
Fetch x -> Panda z, Fetch y -> Panda x and Fetch z -> Panda y (a cyclic permutation, det +1).

Depth: the Panda contact point (0, 0, 0.1034) in the grasp frame is put at the Fetch finger
pads' mid-length along the approach axis (fraction ``pad_fraction`` = 0.5 from the pads' back
edge to their tips, read from the finger collision boxes of the URDF), so the surface the
Panda fingertips would touch sits between the Fetch finger pads. Pure numpy.
"""

from __future__ import annotations

import numpy as np

from contacthandover.errors import InputError
from contacthandover.robot.gripper import FetchGripperGeometry, fetch_gripper_geometry

PANDA_DEPTH_M = 0.1034  # Panda gripper base to the fingertip contact point, along z
R_PANDA_FETCH = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # columns: Fetch axes


def finger_pad_x_range_m(geometry: FetchGripperGeometry | None = None) -> tuple[float, float]:
    """(back, tip) of the finger pads along gripper_link x (m), from the finger boxes."""
    g = geometry or fetch_gripper_geometry()
    lo = max(
        f.origin_m[0] + f.box_link.T_frame_box[0, 3] - f.box_link.half_extents_m[0]
        for f in g.fingers
    )
    hi = min(
        f.origin_m[0] + f.box_link.T_frame_box[0, 3] + f.box_link.half_extents_m[0]
        for f in g.fingers
    )
    return float(lo), float(hi)


def T_panda_fetch(
    pad_fraction: float = 0.5, geometry: FetchGripperGeometry | None = None
) -> np.ndarray:
    """4x4 pose of Fetch ``gripper_link`` in the Panda grasp frame: the Panda contact point lies
    at `pad_fraction` (0 = pads' back edge, 1 = tips) of the Fetch pads along the approach."""
    if not 0.0 <= pad_fraction <= 1.0:
        raise InputError(f"pad_fraction must lie in [0, 1], got {pad_fraction}")
    lo, hi = finger_pad_x_range_m(geometry)
    x_contact_fetch = lo + pad_fraction * (hi - lo)
    T = np.eye(4)
    T[:3, :3] = R_PANDA_FETCH
    # gripper_link origin = contact point - x_contact along the approach (Panda z)
    T[:3, 3] = [0.0, 0.0, PANDA_DEPTH_M - x_contact_fetch]
    return T


def panda_to_fetch(
    T_world_panda: np.ndarray,
    pad_fraction: float = 0.5,
    geometry: FetchGripperGeometry | None = None,
) -> np.ndarray:
    """(M, 4, 4) Fetch ``gripper_link`` poses (world) for (M, 4, 4) Panda grasp frames."""
    T = np.asarray(T_world_panda, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise InputError(f"Panda grasp poses must be (M, 4, 4), got shape {T.shape}")
    return T @ T_panda_fetch(pad_fraction, geometry)
