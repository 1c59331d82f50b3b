"""`sim.receiver_hand.touching`: only contact points that touch count (PyBullet keeps manifold
points a little apart), on a real PyBullet pair and on hand-made tuples."""

from __future__ import annotations

import pybullet as pb

from contacthandover.sim import receiver_hand as rh


def _point(distance_m: float) -> tuple:
    return (0, 1, 2, -1, -1, (0, 0, 0), (0, 0, 0), (0, 0, 1), distance_m, 1.0)


def test_points_apart_do_not_touch():
    pts = [_point(-0.002), _point(0.0), _point(0.0004), _point(0.001), _point(0.015)]
    assert rh.touching(pts) == 3
    assert rh.touching(pts, 0.0) == 2
    assert rh.touching([]) == 0


def test_two_boxes_that_meet_in_pybullet_touch():
    """Two 2 cm cubes overlapping by 0.1 mm, one step: their contact counts. (The points a
    little apart that `touching` leaves out come from mesh pairs in contact processing: seen
    in the take of cell_phone seed 0 ours+, the hand's wrist and the Fetch's right finger at
    +0.99 mm, recorded as a robot contact before this rule.)"""
    c = pb.connect(pb.DIRECT)
    try:
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.01] * 3, physicsClientId=c)
        a = pb.createMultiBody(0, shape, basePosition=[0, 0, 0], physicsClientId=c)
        b = pb.createMultiBody(0.1, shape, basePosition=[0.0199, 0, 0], physicsClientId=c)
        pb.stepSimulation(physicsClientId=c)
        pts = pb.getContactPoints(a, b, physicsClientId=c)
        assert pts and rh.touching(pts) == len(pts)
    finally:
        pb.disconnect(c)
