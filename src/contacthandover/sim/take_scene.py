"""What the receiver-hand search (`contacthandover.metrics.take`) needs of the simulated
world at handover, as world-frame `OrientedBox` lists: the robot's links other than its
gripper (whose exact boxes come from `robot.gripper`), and the receiver's body without the
reaching arm (shoulder to hand tip: the arm the hand belongs to moves with the hand).

The robot's links are oriented boxes: each collision mesh's bounding box in its own frame,
posed where the link is (tight around the Fetch's long links, which a world-aligned box
would swell across the object they hold). The figure's links are its capsules' and spheres'
bounding boxes, axis-aligned in the world, less PyBullet's AABB margin."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pybullet as pb

from contacthandover.robot.boxes import OrientedBox
from contacthandover.sim._pb import aabb
from contacthandover.transforms import T_from_pos_quat_xyzw

# the reaching arm of the figure, shoulder joint's child link to the hand tip (sim.human)
REACHING_ARM_LINKS = {
    "right": tuple(f"link{i}" for i in range(11, 18)) + ("end_effector_link",),
    "left": tuple(f"link{i}" for i in range(18, 25)),
}


def _link_names(client: int, body: int) -> dict[int, str]:
    return {
        j: pb.getJointInfo(body, j, physicsClientId=client)[12].decode()
        for j in range(pb.getNumJoints(body, physicsClientId=client))
    }


def _boxes(client: int, body: int, links: list[int], margin_m: float) -> list[OrientedBox]:
    out = []
    for j in links:
        lo, hi = (np.asarray(v, float) for v in aabb(body, j, client))
        lo, hi = lo + margin_m, hi - margin_m
        lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
        T = np.eye(4)
        T[:3, 3] = 0.5 * (lo + hi)
        out.append(OrientedBox(T, 0.5 * (hi - lo)))
    return out


def _with_shape(client: int, body: int, links) -> list[int]:
    return [j for j in links if pb.getCollisionShapeData(body, j, physicsClientId=client)]


@lru_cache(maxsize=64)
def _mesh_box(filename: str, scale: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), half extents (3,)) of a collision mesh's bounding box, its own frame."""
    import trimesh

    v = np.asarray(trimesh.load(filename, force="mesh").vertices, float) * np.asarray(scale)
    lo, hi = v.min(0), v.max(0)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def _shape_box(shape) -> tuple[np.ndarray, np.ndarray] | None:
    """A collision shape's (centre, half extents) in its collision frame, or None."""
    kind, dims = shape[2], shape[3]
    if kind == pb.GEOM_MESH:
        return _mesh_box(shape[4].decode(), tuple(float(x) for x in dims))
    if kind == pb.GEOM_BOX:
        return np.zeros(3), 0.5 * np.asarray(dims, float)
    if kind == pb.GEOM_SPHERE:
        return np.zeros(3), np.full(3, float(dims[0]))
    if kind in (pb.GEOM_CYLINDER, pb.GEOM_CAPSULE):  # dims: (length, radius, ...)
        r, h = (
            float(dims[1]),
            float(dims[0]) / 2 + (float(dims[1]) if kind == pb.GEOM_CAPSULE else 0),
        )
        return np.zeros(3), np.array([r, r, h])
    return None


def _T_world_inertial(client: int, body: int, link: int) -> np.ndarray:
    if link == -1:
        return T_from_pos_quat_xyzw(*pb.getBasePositionAndOrientation(body, physicsClientId=client))
    st = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    return T_from_pos_quat_xyzw(st[0], st[1])


def robot_link_boxes(world) -> list[OrientedBox]:
    """The robot's collision shapes except the gripper's (the gripper boxes already model
    those exactly), as oriented world boxes (each shape's bounding box in its collision
    frame, which PyBullet places relative to the link's inertial frame); a pedestal's too."""
    c, robot = world.client, world.robot
    out = []
    for b in robot.bodies:
        skip = robot.gripper_links if b == robot.body else ()
        names = _link_names(c, b)
        links = [-1] + [j for j, n in names.items() if n not in skip]
        out.extend(_link_boxes(c, b, links))
    return out


def _link_boxes(c: int, b: int, links: list[int]) -> list[OrientedBox]:
    """Oriented world boxes of the collision shapes of body `b`'s `links`."""
    out = []
    for j in links:
        for shape in pb.getCollisionShapeData(b, j, physicsClientId=c):
            box = _shape_box(shape)
            if box is None:
                continue
            T = _T_world_inertial(c, b, j) @ T_from_pos_quat_xyzw(shape[5], shape[6])
            centre, half = box
            T_box = T.copy()
            T_box[:3, 3] = T[:3, :3] @ centre + T[:3, 3]
            out.append(OrientedBox(T_box, half))
    return out


def receiver_body_boxes(world, side: str, margin_m: float = 0.0) -> list[OrientedBox]:
    """The receiver figure's collision links without its reaching arm (``side``), as world
    boxes; the chair, when seated, as one more box."""
    c, b = world.client, world.human.body
    arm = REACHING_ARM_LINKS[side]
    names = _link_names(c, b)
    keep = [-1] + [j for j, n in names.items() if n.split("---")[0] not in arm]
    boxes = _boxes(c, b, _with_shape(c, b, keep), margin_m)
    chair = getattr(world.human, "chair", None)
    if chair is not None:
        boxes += _boxes(c, chair, [-1], 0.0)
    return boxes
