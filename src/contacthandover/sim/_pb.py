"""Small PyBullet helpers shared by the sim modules: pose conversion and error mapping.

PyBullet's base "position and orientation" is the pose of the base's *inertial* frame; the
helpers here convert to and from the URDF link frame (``T_world_base``) using the local
inertial frame from ``getDynamicsInfo``.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import numpy as np
import pybullet as pb

from contacthandover.errors import AssetError
from contacthandover.transforms import T_from_pos_quat_xyzw, invert, pos_quat_xyzw_from_T


def T_link_inertial(body: int, link: int, client: int) -> np.ndarray:
    """4x4 pose of a link's inertial frame in its URDF link frame (base: ``link=-1``)."""
    info = pb.getDynamicsInfo(body, link, physicsClientId=client)
    return T_from_pos_quat_xyzw(info[3], info[4])


def get_T_world_base(body: int, client: int) -> np.ndarray:
    """4x4 pose of the base's URDF link frame in the world."""
    pos, quat_xyzw = pb.getBasePositionAndOrientation(body, physicsClientId=client)
    return T_from_pos_quat_xyzw(pos, quat_xyzw) @ invert(T_link_inertial(body, -1, client))


def set_T_world_base(body: int, T_world_base: np.ndarray, client: int) -> None:
    """Teleport a body so its base URDF link frame is at ``T_world_base``; zero its velocity."""
    T_world_inertial = np.asarray(T_world_base, float) @ T_link_inertial(body, -1, client)
    pos, quat_xyzw = pos_quat_xyzw_from_T(T_world_inertial)
    pb.resetBasePositionAndOrientation(body, pos, quat_xyzw, physicsClientId=client)
    pb.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=client)


def get_T_world_link(body: int, link: int, client: int) -> np.ndarray:
    """4x4 pose of a link's URDF frame in the world (forward kinematics of the current state)."""
    if link == -1:
        return get_T_world_base(body, client)
    return T_from_pos_quat_xyzw(*get_pos_quat_world_link(body, link, client))


def get_pos_quat_world_link(body: int, link: int, client: int) -> tuple:
    """Position (3,) and (x, y, z, w) quaternion of a link's URDF frame in the world, as
    PyBullet gives them (forward kinematics of the current state; the base: ``link=-1``)."""
    if link == -1:
        return pos_quat_xyzw_from_T(get_T_world_base(body, client))
    state = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    return state[4], state[5]


def link_distances(
    body: int, other: int, links, max_distance_m: float, client: int
) -> list[tuple[int, float]]:
    """(link index, signed distance m) of each of `body`'s `links` closer than
    `max_distance_m` to body `other` (negative = penetration), from the current state
    without stepping (one collision pass first)."""
    pb.performCollisionDetection(physicsClientId=client)
    out = []
    for link in links:
        pts = pb.getClosestPoints(
            body, other, max_distance_m, linkIndexA=link, physicsClientId=client
        )
        if pts:
            out.append((link, float(min(p[8] for p in pts))))
    return out


def link_index(body: int, name: str, client: int) -> int:
    """Index of the link called `name` (the base is -1); `AssetError` if absent."""
    base = pb.getBodyInfo(body, physicsClientId=client)[0].decode()
    if name == base:
        return -1
    for j in range(pb.getNumJoints(body, physicsClientId=client)):
        if pb.getJointInfo(body, j, physicsClientId=client)[12].decode() == name:
            return j
    raise AssetError(f"link '{name}' not found in body {body}; is the URDF the expected one?")


@contextlib.contextmanager
def quiet_stdout():
    """Silence the C-level stdout of PyBullet (its URDF importer warnings) inside the block."""
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real file descriptor (e.g. captured)
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def load_urdf(path: Path, client: int, **kwargs) -> int:
    """``loadURDF`` that raises `AssetError` naming the file when PyBullet cannot load it."""
    path = Path(path)
    if not path.is_file():
        raise AssetError(f"asset missing: {path}; run `contacthandover assets --check`")
    try:
        with quiet_stdout():
            return pb.loadURDF(str(path), physicsClientId=client, **kwargs)
    except pb.error as exc:
        raise AssetError(
            f"unreadable URDF {path} ({exc}); re-download it with `contacthandover assets "
            "--download`"
        ) from exc


def aabb(body: int, link: int, client: int) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned bounding box (min, max), each (3,) metres."""
    lo, hi = pb.getAABB(body, link, physicsClientId=client)
    return np.asarray(lo, float), np.asarray(hi, float)


def body_aabb(body: int, client: int) -> tuple[np.ndarray, np.ndarray]:
    """World AABB over all links of a body."""
    los, his = [], []
    for link in range(-1, pb.getNumJoints(body, physicsClientId=client)):
        lo, hi = aabb(body, link, client)
        los.append(lo)
        his.append(hi)
    return np.min(los, axis=0), np.max(his, axis=0)
