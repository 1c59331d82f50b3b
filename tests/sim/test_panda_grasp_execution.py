"""The Panda through the pipeline's grasp executor (`sim.grasp_execution`, the one the Fetch
uses): a Contact-GraspNet top-down grasp of a box, converted by the Panda's own grasp-to-hand
transform, closes on the box and lifts it. (The pre-grasp configuration must keep clear of
the joint limits: from one 0.07 rad below the shoulder's limit the approach's IK jumped to
another branch and the hand swung away, 21.9 cm short.)"""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def panda_world(sim_assets):
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld("mug", seed=0, robot="panda") as w:
        yield w, pb.saveState(physicsClientId=w.client)


def _finger_contacts(world) -> list[bool]:
    robot = world.robot
    return [
        bool(
            pb.getContactPoints(
                robot.body, world.obj.body, linkIndexA=j, physicsClientId=world.client
            )
        )
        for j in robot.links_named(robot.description.gripper.finger_links)
    ]


def test_panda_closes_on_a_box_from_a_contact_graspnet_grasp(panda_world):
    from contacthandover.grasping.contact_graspnet import grasp_poses
    from contacthandover.grasping.frames import grasps_to_ee
    from contacthandover.robot.robots import PANDA
    from contacthandover.sim.grasp_execution import execute_ranked_grasps
    from contacthandover.sim.objects import LoadedObject

    world, state = panda_world
    pb.restoreState(state, physicsClientId=world.client)
    c, half = world.client, np.array([0.025, 0.06, 0.04])
    centre = np.array([0.60, 0.20, world.table_top_height_m + half[2] + 1e-3])
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
    body = pb.createMultiBody(0.2, col, -1, centre.tolist(), physicsClientId=c)
    saved = world.obj
    world.obj = LoadedObject(body, saved.asset, np.eye(4), 0.2)
    pb.resetBasePositionAndOrientation(saved.body, [2.0, 2.0, 0.1], [0, 0, 0, 1], physicsClientId=c)
    try:
        world.step(60)
        contact = centre + np.array([-half[0], 0.0, half[2] - 0.015])
        T_grasp = grasp_poses(
            contact[None], np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, -1.0]]), [0.05]
        )
        T_hand = grasps_to_ee(T_grasp, PANDA)
        # the Panda's hand is Contact-GraspNet's gripper: the same origin and approach (z)
        np.testing.assert_allclose(T_hand[0, :3, 3], T_grasp[0, :3, 3], atol=1e-12)
        np.testing.assert_allclose(T_hand[0, :3, 2], [0, 0, -1], atol=1e-12)
        res = execute_ranked_grasps(world, T_hand, np.array([0.05]), rng=np.random.default_rng(0))
        assert res.success, res.attempts
        assert all(_finger_contacts(world))
        lo, _ = world.object_aabb()
        assert lo[2] > world.table_top_height_m + 0.05  # lifted
        width = world.robot.gripper_opening_m()
        assert 0.04 < width < 0.06  # the fingers stopped on the 5 cm box
    finally:
        pb.removeBody(body, physicsClientId=c)
        world.obj = saved
        pb.restoreState(state, physicsClientId=c)
