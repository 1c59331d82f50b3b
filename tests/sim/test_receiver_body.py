"""The receiver's body boxes and the measured clearances (known answers: the figure's
landmarks lie in the boxes; an object put against the chest is at ~0 m, far away at > 1 m)."""

from __future__ import annotations

import numpy as np

from contacthandover.delivery.constraints import ReceiverBody
from contacthandover.sim._pb import set_T_world_base
from contacthandover.sim.receiver_body import body_boxes, clearances_m
from contacthandover.transforms import make_T


def test_boxes_hold_the_figure_and_clearances_are_measured(world):
    human = world.human_model()
    lo, hi = body_boxes(world)
    assert lo.shape == hi.shape and lo.shape[1] == 3 and np.all(hi >= lo)
    body = ReceiverBody(lo, hi, human.T_world_base[:2, 3])
    # the shoulder and the hip-height body axis are inside (or on) the body's boxes
    assert body.distance(human.shoulder_world[None])[0] < 0.02
    axis = np.array([*human.T_world_base[:2, 3], human.waist_height_m])
    assert body.distance(axis[None])[0] == 0.0
    assert abs(hi.max(0)[2] - human.height_m) < 0.03  # head top at the figure's height
    far = clearances_m(world)
    assert far["object"] > 1.0 and far["gripper"] > 1.0  # the robot is 2 m away at the table
    # the object moved to touch the chest: 0 (or a penetration) within a few mm
    obj = world.obj
    saved = world.save_state()
    chest = axis + [0, 0, 0.3]
    front = chest + 0.35 * np.asarray(human.forward_world, float)
    set_T_world_base(
        obj.body, make_T(np.eye(3), front) @ np.linalg.inv(obj.T_link_mesh), world.client
    )
    d_front = clearances_m(world)["object"]
    near = body.distance(front + np.zeros((1, 3)))[0]
    assert 0.0 < d_front < near + 0.01  # measured on the real shapes, at most the box distance
    set_T_world_base(
        obj.body, make_T(np.eye(3), chest) @ np.linalg.inv(obj.T_link_mesh), world.client
    )
    assert clearances_m(world)["object"] < 0.005
    world.restore_state(saved)
