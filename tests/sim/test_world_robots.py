"""`HandoverWorld(robot=...)`: the world loads the Panda on its pedestal where the Fetch
stands; it closes its gripper on a box on the table, reaches table and handover-band poses
given as Contact-GraspNet grasps (`robot.gripper.T_grasp_ee`), its camera sees the table, and
a snapshot of the Panda's world replays exactly. The Fetch's world is the default and names
the same robot twice (``world.fetch is world.robot``)."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.errors import InputError
from contacthandover.robot.robots import FETCH, PANDA

pb = pytest.importorskip("pybullet")
pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def panda_world(sim_assets):
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld(None, seed=0, robot="panda") as world:
        yield world


def T_world_ee(p_contact, approach, closing) -> np.ndarray:
    """The Panda hand's pose for a Contact-GraspNet grasp whose contact point is `p_contact`
    (world), approaching along `approach`, closing along `closing`."""
    from contacthandover.robot.gripper import T_grasp_ee
    from contacthandover.transforms import make_T

    z = np.asarray(approach, float) / np.linalg.norm(approach)
    x = np.asarray(closing, float) - np.dot(closing, z) * z
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    d = PANDA.grasp_frame.contact_depth_m
    return make_T(R, np.asarray(p_contact, float) - d * z) @ T_grasp_ee(PANDA)


def test_the_world_loads_the_panda_where_the_fetch_stands(panda_world):
    from contacthandover.sim.panda import PedestalArm

    world = panda_world
    robot = world.robot
    assert isinstance(robot, PedestalArm) and robot.description is PANDA
    assert world.robot_description is PANDA
    np.testing.assert_allclose(world.T_world_robot_base, np.eye(4), atol=1e-9)
    lo, hi = pb.getAABB(robot.pedestal, -1, physicsClientId=world.client)
    assert hi[0] < world.config.table_near_edge_m and lo[2] == pytest.approx(0.0, abs=1e-3)
    np.testing.assert_allclose(robot.joint_positions(), PANDA.home, atol=1e-9)
    with pytest.raises(AttributeError, match="robot is the panda, not the Fetch"):
        _ = world.fetch
    view = world.head_camera_view(160, 120)  # the fixed camera looks at the table
    table = view.segmentation == world.table
    assert table[40:80, 50:110].mean() > 0.5


def test_the_default_world_is_the_fetchs(sim_assets):
    from contacthandover.sim.fetch import Fetch
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld(None, seed=0) as world:
        assert isinstance(world.fetch, Fetch) and world.robot is world.fetch
        assert world.robot_description is FETCH
        assert world.snapshot().robot is FETCH


def test_unknown_and_unloadable_robots_are_refused():
    import dataclasses

    from contacthandover.sim.world import HandoverWorld

    with pytest.raises(InputError, match="unknown robot 'ur5'"):
        HandoverWorld(None, robot="ur5")
    wheeled = dataclasses.replace(PANDA, name="rover", base=FETCH.base)
    with pytest.raises(InputError, match="wheeled robot only as the Fetch"):
        HandoverWorld(None, robot=wheeled)


def test_the_panda_closes_on_a_box_and_reaches_table_and_handover_poses(panda_world):
    world = panda_world
    panda, c = world.robot, world.client
    half = np.array([0.025, 0.025, 0.03])  # 5 x 5 x 6 cm, 0.1 kg
    centre = np.array([0.62, -0.03, world.table_top_height_m + half[2]])
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
    box = pb.createMultiBody(0.1, col, -1, centre.tolist(), physicsClientId=c)
    rng = np.random.default_rng(0)
    try:
        world.step(60)
        grasp = T_world_ee(centre + [0, 0, 0.01], [0, 0, -1], [0, 1, 0])  # across its 5 cm
        above = grasp.copy()
        above[2, 3] += 0.10
        r_above = panda.solve_ik(above, rng, apply=True)
        panda.hold_position()
        r_grasp = panda.solve_ik(grasp, rng, q_start=r_above.joint_positions)
        assert r_above.success and r_grasp.success, (r_above, r_grasp)
        panda.move_arm(r_grasp.joint_positions)
        np.testing.assert_allclose(panda.T_world_ee()[:3, 3], grasp[:3, 3], atol=3e-3)
        assert panda.close_gripper() == pytest.approx(2 * half[1], abs=3e-3)  # on the box
        fingers = panda.links_named(PANDA.gripper.finger_links)
        assert max(d for _, d in panda.closest_points(box, 0.05, fingers)) < 1e-3
        # the handover band: presented ahead of the pedestal at the Fetch's handover heights
        # (docs/robots.md: straight ahead, horizontal, 0.90-0.97 m high is out of reach)
        for p, approach, closing in (
            ((0.60, 0.0, 0.85), (1, 0, 0), (0, 0, 1)),
            ((0.65, 0.15, 1.05), (1, 0, -1), (0, 1, 0)),
        ):
            T = T_world_ee(p, approach, closing)
            r = panda.solve_ik(T, rng, q_start=r_grasp.joint_positions)
            assert r.success and panda.limit_margin(r.joint_positions).min() >= 0.0, p
            T_reached = panda.forward_kinematics(r.joint_positions)
            np.testing.assert_allclose(T_reached[:3, 3], T[:3, 3], atol=1e-3)
    finally:
        pb.removeBody(box, physicsClientId=c)
        panda.open_gripper()
        panda.set_arm_configuration(PANDA.home)
        panda.hold_position()


def test_a_snapshot_of_the_pandas_world_replays_exactly(panda_world):
    from contacthandover.sim.world import HandoverWorld

    world = panda_world
    panda = world.robot
    panda.command_gripper(0.02, force_n=5.0)  # a motor command the snapshot must carry
    snap = world.snapshot()
    assert snap.robot is PANDA
    runs = []
    for _ in range(2):
        with HandoverWorld.from_snapshot(snap) as replay:
            assert replay.robot_description is PANDA
            replay.step(120)
            runs.append(replay.robot.save().joint_positions)
    np.testing.assert_array_equal(runs[0], runs[1])
    fingers = [panda.joint_index[n] for n in PANDA.gripper.finger_joints]
    assert [runs[0][j] for j in fingers] == pytest.approx([0.01, 0.01], abs=2e-3)
    snap.discard()
    panda.set_gripper_opening(PANDA.gripper.max_width_m)
    panda.hold_position()
