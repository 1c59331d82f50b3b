"""4x4 homogeneous transforms and rotations.

Convention: ``T_a_b`` maps points in frame b into frame a, ``p_a = T_a_b @ p_b``.
Quaternions name their order; PyBullet uses ``quat_xyzw`` (as scipy does).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation


def make_T(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """4x4 float64 transform from a 3x3 rotation and a 3-vector translation."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (works on (..., 4, 4) stacks)."""
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Ti = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    Ti[..., :3, :3] = Rt
    Ti[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    Ti[..., 3, 3] = 1.0
    return Ti


def apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to (N, 3) points."""
    points = np.asarray(points, dtype=float)
    return points @ T[:3, :3].T + T[:3, 3]


def apply_rot(T: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate (N, 3) direction vectors by the rotation part of T."""
    return np.asarray(vectors, dtype=float) @ T[:3, :3].T


def T_from_pos_quat_xyzw(pos, quat_xyzw) -> np.ndarray:
    """4x4 transform from a position and an (x, y, z, w) quaternion (normalised first)."""
    return make_T(R_from_quat_xyzw(quat_xyzw), pos)


def R_from_quat_xyzw(quat_xyzw) -> np.ndarray:
    """3x3 rotation of one (x, y, z, w) quaternion, normalised first: scipy's
    ``Rotation.from_quat(q).as_matrix()`` to the bit (the same operations in the same
    order, checked on 200,000 random quaternions) at a fifth of its cost, for the poses read
    from PyBullet one at a time. A zero or non-finite quaternion goes to scipy, which
    refuses it."""
    if np.shape(quat_xyzw) != (4,):
        return Rotation.from_quat(np.asarray(quat_xyzw, dtype=float)).as_matrix()
    x, y, z, w = (float(v) for v in quat_xyzw)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (n > 0.0 and math.isfinite(n)):
        return Rotation.from_quat(np.asarray(quat_xyzw, dtype=float)).as_matrix()
    x, y, z, w = x / n, y / n, z / n, w / n
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return np.array(
        [
            [x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)],
            [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)],
            [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2],
        ]
    )


def pos_quat_xyzw_from_T(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and (x, y, z, w) quaternion of a 4x4 transform."""
    return T[:3, 3].copy(), Rotation.from_matrix(T[:3, :3]).as_quat()


def rot_z(yaw_rad: float) -> np.ndarray:
    """3x3 rotation about +z."""
    return Rotation.from_euler("z", yaw_rad).as_matrix()


def angle_between_rotations(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Geodesic angle (rad) between two rotation matrices."""
    return float(Rotation.from_matrix(R_a.T @ R_b).magnitude())


def quaternion_angle(quat_a_xyzw, quat_b_xyzw) -> float:
    """Geodesic angle (rad) between two rotations given as unit (x, y, z, w) quaternions:
    2 atan2(|v|, |w|) of the relative rotation conj(a) b (the same angle as
    `angle_between_rotations` of their matrices, without building them)."""
    xa, ya, za, wa = (float(v) for v in quat_a_xyzw)
    xb, yb, zb, wb = (float(v) for v in quat_b_xyzw)
    w = wa * wb + xa * xb + ya * yb + za * zb
    x = wa * xb - wb * xa - (ya * zb - za * yb)
    y = wa * yb - wb * ya - (za * xb - xa * zb)
    z = wa * zb - wb * za - (xa * yb - ya * xb)
    return 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_world_camera`` of an OpenCV camera (x right, y down, z forward) at `eye` looking at
    `target`. Falls back to another up vector when the view is parallel to `up`."""
    eye = np.asarray(eye, float)
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    up = np.asarray(up, float)
    if abs(np.dot(z, up)) > 0.999:
        up = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)  # right = forward x up (so y = z x x points down)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_T(np.stack([x, y, z], axis=1), eye)
