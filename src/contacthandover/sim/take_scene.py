"""What the receiver-hand search (`contacthandover.metrics.take`) needs of the simulated
world at handover, as world-frame `OrientedBox` lists: the robot's links other than its
gripper (whose exact boxes come from `robot.gripper`), and the receiver's body without the
reaching arm (shoulder to hand tip: the arm the hand belongs to moves with the hand).

Both are link bounding boxes (axis-aligned in the world, less PyBullet's AABB margin): a
conservative stand-in for the links' shapes, used only to keep the hand out of the robot's
arm and the person's own body."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from contacthandover.robot.boxes import OrientedBox
from contacthandover.sim._pb import aabb

# the Fetch links the gripper boxes already model exactly
GRIPPER_LINK_NAMES = ("gripper_link", "r_gripper_finger_link", "l_gripper_finger_link")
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


def robot_link_boxes(world, margin_m: float = 0.0) -> list[OrientedBox]:
    """The robot's collision links except the gripper's, as world boxes (base included)."""
    c, b = world.client, world.fetch.body
    names = _link_names(c, b)
    links = [-1] + [j for j, n in names.items() if n not in GRIPPER_LINK_NAMES]
    return _boxes(c, b, _with_shape(c, b, links), margin_m)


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
