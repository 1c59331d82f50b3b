"""The receiver's body for the presentation constraints: link boxes (what the robot's plan
uses) and measured clearances (what the episode records).

- `body_boxes(world)`: the world axis-aligned box of every collision link of the receiver's
  figure, less PyBullet's AABB margin, as ``(lo, hi)`` (B, 3) arrays. The standing figure's
  links are near axis-aligned, so the union of the boxes is a close, conservative body.
- `clearances_m(world)`: the smallest distance (m) from the receiver's body to the held object
  and to the gripper (palm + fingers), from PyBullet's closest points on the real collision
  shapes (negative = penetration), searched up to ``max_m``.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from contacthandover.sim._pb import aabb
from contacthandover.sim.human import SPHERE_PROBE


def body_boxes(world) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi), each (B, 3) metres world: the receiver figure's collision-link boxes."""
    c, b = world.client, world.human.body
    links = [
        j
        for j in range(-1, pb.getNumJoints(b, physicsClientId=c))
        if pb.getCollisionShapeData(b, j, physicsClientId=c)
    ]
    # PyBullet pads every AABB by a margin: measured on a link whose shape is one sphere
    probe = world.human.link(SPHERE_PROBE)
    radius = pb.getCollisionShapeData(b, probe, physicsClientId=c)[0][3][0]
    p_lo, p_hi = aabb(b, probe, c)
    margin = max(0.0, float((np.asarray(p_hi) - np.asarray(p_lo))[0] / 2 - radius))
    lo, hi = [], []
    for j in links:
        a, z = aabb(b, j, c)
        lo.append(np.asarray(a, float) + margin)
        hi.append(np.asarray(z, float) - margin)
    lo, hi = np.array(lo), np.array(hi)
    return np.minimum(lo, hi), np.maximum(lo, hi)


def _min_distance(client: int, body_a: int, body_b: int, max_m: float, link_a: int | None = None):
    kw = {} if link_a is None else {"linkIndexA": link_a}
    pts = pb.getClosestPoints(body_a, body_b, max_m, physicsClientId=client, **kw)
    return min((p[8] for p in pts), default=np.inf)


def clearances_m(world, max_m: float = 1.0) -> dict[str, float]:
    """``{"object": m, "gripper": m}``: closest distances from the receiver's body to the held
    object and to the gripper links (inf beyond ``max_m``), current state, no stepping."""
    c, human = world.client, world.human.body
    pb.performCollisionDetection(physicsClientId=c)
    obj = _min_distance(c, world.obj.body, human, max_m)
    grip = min(
        _min_distance(c, world.robot.body, human, max_m, link)
        for link in world.robot.links_named(world.robot.gripper_links)
    )
    return {"object": float(obj), "gripper": float(grip)}


__all__ = ["body_boxes", "clearances_m"]
