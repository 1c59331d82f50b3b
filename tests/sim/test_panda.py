"""The Panda on its pedestal in the Fetch's scene (`sim.panda`): it loads where its description
says, its URDF chain agrees with PyBullet, the IK reaches table and handover poses to 1 mm
(measured by PyBullet's forward kinematics), the joint limits hold, and the gripper closes
on a box on the table and lifts it."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.errors import InputError
from contacthandover.robot.robots import PANDA
from contacthandover.transforms import make_T

pb = pytest.importorskip("pybullet")
pytestmark = pytest.mark.sim

D = PANDA.grasp_frame.contact_depth_m


def ee_pose(p_grasp, approach, closing) -> np.ndarray:
    """``T_world_ee`` of panda_hand whose grasp point (the fingertip contact centre,
    ``contact_depth_m`` along the approach) is at `p_grasp`, fingers along `closing`."""
    a = np.asarray(approach, float) / np.linalg.norm(approach)
    y = np.asarray(closing, float) - np.dot(closing, a) * a
    y /= np.linalg.norm(y)
    return make_T(np.column_stack([np.cross(y, a), y, a]), np.asarray(p_grasp, float) - D * a)


@pytest.fixture(scope="module")
def scene():
    """The handover world without an object, the Fetch moved 3 m aside, the Panda at the
    Fetch's place (base origin 0.40 m before the table's near edge)."""
    from contacthandover import assets
    from contacthandover.errors import AssetError

    try:
        assets.assets_root()
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")
    from contacthandover.sim.panda import Panda
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld(None, seed=0) as world:
        world.fetch.set_base_pose(0.0, -3.0, 0.0)
        yield world, Panda(world.client, np.eye(4))


def _table_poses(top_m: float) -> list[np.ndarray]:
    out = []
    for x in (0.55, 0.65, 0.75):  # the table spans x 0.40-0.90, objects near 0.65
        for y in (-0.15, 0.15):
            out.append(ee_pose([x, y, top_m + 0.03], [0, 0, -1], [0, 1, 0]))  # top-down
        out.append(ee_pose([x, 0.0, top_m + 0.10], [0, 0, -1], [1, 1, 0]))
        out.append(ee_pose([x, 0.0, top_m + 0.05], [1, 0, 0], [0, 1, 0]))  # from the front
    return out


def _handover_poses() -> list[np.ndarray]:
    """Grasp points 0.55-0.70 m ahead of the base at 0.85-1.2 m: the Fetch's handover
    gripper positions lie at 0.84-1.0 m height, 0.44-0.94 m ahead of its base."""
    out = []
    for x, y, z in ((0.55, 0.0, 0.85), (0.7, 0.2, 1.0), (0.7, 0.0, 1.2), (0.55, 0.2, 1.2)):
        out.append(ee_pose([x, y, z], [1, 0, 0], [0, 0, 1]))  # presented horizontally
        out.append(ee_pose([x, y, z], [1, 0, -1], [0, 1, 0]))  # tilted down 45 degrees
    return out


def test_loads_on_its_pedestal(scene):
    world, panda = scene
    h = PANDA.base.pedestal_height_m
    lo, hi = pb.getAABB(panda.pedestal, -1, physicsClientId=world.client)
    assert lo[2] == pytest.approx(0.0, abs=1e-3) and hi[2] == pytest.approx(h, abs=1e-3)
    assert hi[0] < world.config.table_near_edge_m  # clear of the table
    np.testing.assert_allclose(panda.T_world_base(), np.eye(4), atol=1e-6)
    np.testing.assert_allclose(panda.joint_positions(), PANDA.home, atol=1e-9)
    assert panda.gripper_opening_m() == pytest.approx(PANDA.gripper.max_width_m, abs=1e-4)
    # the home pose keeps the hand above and in front of the pedestal, short of the table
    T = panda.T_world_ee()
    assert T[2, 3] > world.table_top_height_m + 0.2 and T[0, 3] < world.config.table_near_edge_m
    # the URDF chain (numpy) against PyBullet's forward kinematics, moved base included
    rng = np.random.default_rng(0)
    for pose in ((0.0, 0.0, 0.0), (0.5, -0.3, 1.1)):
        panda.set_base_pose(*pose)
        T_world_root = panda.T_world_base() @ panda.T_base_root
        for q in rng.uniform(panda.lower, panda.upper, (10, 7)):
            np.testing.assert_allclose(
                panda.forward_kinematics(q), T_world_root @ panda.chain.forward(q), atol=2e-6
            )
    panda.set_base_pose(0.0, 0.0, 0.0)


@pytest.mark.parametrize("where", ["table", "handover"])
def test_ik_reaches_table_and_handover_poses(scene, where):
    world, panda = scene
    poses = _table_poses(world.table_top_height_m) if where == "table" else _handover_poses()
    rng = np.random.default_rng(0)
    panda.set_arm_configuration(PANDA.home)
    before = panda.save()
    for T in poses:
        r = panda.solve_ik(T, rng)
        assert r.success, (T[:3, 3], r.position_error_m, r.angle_error_rad)
        assert r.position_error_m < 1e-3 and r.angle_error_rad < np.deg2rad(0.5)
        assert panda.limit_margin(r.joint_positions).min() >= 0.0
        # re-measured independently: set it and read the hand's pose back
        np.testing.assert_allclose(
            panda.forward_kinematics(r.joint_positions)[:3, 3], T[:3, 3], atol=1e-3
        )
    np.testing.assert_array_equal(panda.save().joint_positions, before.joint_positions)


def test_batch_ik_reaches_the_same_poses_at_once(scene):
    world, panda = scene
    far = ee_pose([2.0, 0.0, 1.0], [1, 0, 0], [0, 0, 1])
    T = np.array([*_table_poses(world.table_top_height_m), *_handover_poses(), far])
    panda.set_arm_configuration(PANDA.home)
    before = panda.joint_positions()
    r = panda.solve_ik_batch(T, np.random.default_rng(0))
    np.testing.assert_array_equal(panda.joint_positions(), before)  # state untouched
    assert r.success[:-1].all() and not r.success[-1]
    assert r.position_error_m[:-1].max() < 1e-3 and r.position_error_m[-1] > 0.5
    for q, T_target in zip(r.joint_positions[:-1], T[:-1], strict=True):  # PyBullet's FK
        np.testing.assert_allclose(panda.forward_kinematics(q)[:3, 3], T_target[:3, 3], atol=1e-3)
    assert (panda.limit_margin(r.joint_positions) >= 0).all()


def test_unreachable_pose_and_joint_limit_safety(scene):
    world, panda = scene
    panda.set_arm_configuration(PANDA.home)
    r = panda.solve_ik(ee_pose([2.0, 0.0, 1.0], [1, 0, 0], [0, 0, 1]), np.random.default_rng(0))
    assert not r.success and r.position_error_m > 0.5
    assert panda.limit_margin(r.joint_positions).min() >= 0.0
    np.testing.assert_allclose(panda.joint_positions(), PANDA.home, atol=1e-9)  # restored
    bad = np.array(PANDA.home)
    bad[3] = 0.3  # joint 4 must stay below -0.0698 rad
    with pytest.raises(InputError, match="outside the joint limits at panda_joint4"):
        panda.command_arm(bad)
    panda.set_arm_configuration(bad)  # a reset is clamped instead
    assert panda.joint_positions()[3] == pytest.approx(PANDA.arm.upper[3])
    assert panda.limit_margin().min() == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(InputError, match="finite 4x4"):
        panda.solve_ik(np.eye(3), np.random.default_rng(0))
    with pytest.raises(InputError, match="gripper force"):
        panda.command_gripper(0.02, force_n=-1.0)
    panda.set_arm_configuration(PANDA.home)


def test_gripper_closes_on_a_box_and_lifts_it(scene):
    world, panda = scene
    c = world.client
    half = np.array([0.025, 0.025, 0.03])  # 5 x 5 x 6 cm, 0.1 kg
    top = world.table_top_height_m
    centre = np.array([0.62, 0.02, top + half[2]])
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
    vis = pb.createVisualShape(
        pb.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=[0.9, 0.3, 0.2, 1], physicsClientId=c
    )
    box = pb.createMultiBody(0.1, col, vis, centre.tolist(), physicsClientId=c)
    try:
        for _ in range(60):
            pb.stepSimulation(physicsClientId=c)
        rng = np.random.default_rng(0)
        grasp = ee_pose(centre + [0, 0, 0.01], [0, 0, -1], [0, 1, 0])  # across its 5 cm
        above = grasp.copy()
        above[2, 3] += 0.10
        lifted = grasp.copy()
        lifted[2, 3] += 0.15
        panda.set_arm_configuration(PANDA.home)
        ik_above = panda.solve_ik(above, rng, apply=True)
        assert ik_above.success
        panda.set_gripper_opening(PANDA.gripper.max_width_m)
        panda.hold_position()
        ik_grasp = panda.solve_ik(grasp, rng, q_start=ik_above.joint_positions)
        assert ik_grasp.success
        panda.move_arm(ik_grasp.joint_positions)
        z0 = pb.getBasePositionAndOrientation(box, physicsClientId=c)[0][2]
        assert z0 == pytest.approx(centre[2], abs=2e-3)  # the descent did not knock it
        opening = panda.close_gripper()
        assert opening == pytest.approx(2 * half[1], abs=3e-3)  # stopped by the box
        fingers = panda.links_named(PANDA.gripper.finger_links)
        assert max(d for _, d in panda.closest_points(box, 0.05, fingers)) < 1e-3
        ik_lift = panda.solve_ik(lifted, rng, q_start=ik_grasp.joint_positions)
        assert ik_lift.success
        panda.command_gripper(0.0)  # keep squeezing while lifting
        panda.move_arm(ik_lift.joint_positions)
        z1 = pb.getBasePositionAndOrientation(box, physicsClientId=c)[0][2]
        assert z1 - z0 > 0.13  # lifted with the hand (0.15 m)
        assert panda.gripper_opening_m() == pytest.approx(2 * half[1], abs=3e-3)
        # control: opened, the box falls back on the table
        panda.open_gripper()
        for _ in range(240):
            pb.stepSimulation(physicsClientId=c)
        assert pb.getBasePositionAndOrientation(box, physicsClientId=c)[0][2] < z0 + 0.01
    finally:
        pb.removeBody(box, physicsClientId=c)
        panda.set_arm_configuration(PANDA.home)
        panda.hold_position()


def test_the_pedestal_arm_carries_a_robot_of_ones_own():
    """`PedestalArm` with a third description (two_link.urdf of tests/robot): PyBullet loads
    it on its pedestal, its pose agrees with the URDF chain, and the IK reaches a pose."""
    import importlib.util
    from pathlib import Path

    from contacthandover.sim.panda import PedestalArm

    here = Path(__file__).parents[1] / "robot" / "test_robot_checks.py"
    spec = importlib.util.spec_from_file_location("robot_checks_test", here)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    robot = module.two_link_robot(module.TWO_LINK_URDF)
    c = pb.connect(pb.DIRECT)
    try:
        arm = PedestalArm(c, make_T(t=[1.0, 2.0, 0.0]), description=robot)
        np.testing.assert_allclose(arm.joint_positions(), robot.home, atol=1e-12)
        T_world_root = arm.T_world_base() @ arm.T_base_root
        np.testing.assert_allclose(T_world_root[:3, 3], [1.0, 2.0, 0.5], atol=1e-6)
        for q in np.random.default_rng(0).uniform(arm.lower, arm.upper, (5, 2)):
            np.testing.assert_allclose(
                arm.forward_kinematics(q), T_world_root @ arm.chain.forward(q), atol=2e-6
            )
        target = arm.forward_kinematics([0.7, -1.1])
        r = arm.solve_ik(target, np.random.default_rng(1))
        assert r.success and r.position_error_m < 1e-3
        assert arm.gripper_opening_m() == pytest.approx(0.06)
    finally:
        pb.disconnect(c)


def test_lifts_the_mug_by_its_rim():
    """The mug (82 mm across, wider than the hand's 80 mm) taken top-down by its rim wall on
    the side facing the robot, fingers closing radially: lifted 0.15 m and held for 1 s."""
    import trimesh

    from contacthandover.sim.panda import Panda
    from contacthandover.sim.world import HandoverWorld
    from contacthandover.transforms import apply

    with HandoverWorld("mug", seed=0) as world:
        c = world.client
        world.fetch.set_base_pose(0.0, -3.0, 0.0)
        panda = Panda(c, np.eye(4))
        mesh = trimesh.load(str(world.obj.asset.mesh_path), force="mesh")
        v = apply(world.T_world_obj(), mesh.vertices)
        top = v[:, 2].max()
        ring = v[v[:, 2] > top - 0.004]
        centre = ring[:, :2].mean(0)
        toward_robot = np.array([-1.0, 0.0])
        across = np.abs((ring[:, :2] - centre) @ [0.0, 1.0]) < 0.005
        s = (ring[across, :2] - centre) @ toward_robot
        s = s[s > 0]  # the rim wall on the robot's side: inner and outer radius
        p = np.array([*(centre + 0.5 * (s.min() + s.max()) * toward_robot), top - 0.015])
        grasp = ee_pose(p, [0, 0, -1], [*toward_robot, 0.0])
        above, lifted = grasp.copy(), grasp.copy()
        above[2, 3] += 0.10
        lifted[2, 3] += 0.15
        rng = np.random.default_rng(0)
        ik_above = panda.solve_ik(above, rng, apply=True)
        panda.set_gripper_opening(0.04)
        panda.hold_position()
        ik_grasp = panda.solve_ik(grasp, rng, q_start=ik_above.joint_positions)
        assert ik_above.success and ik_grasp.success
        panda.move_arm(ik_grasp.joint_positions)
        body = world.obj.body
        z0 = pb.getBasePositionAndOrientation(body, physicsClientId=c)[0][2]
        opening = panda.close_gripper()
        assert 0.004 < opening < 0.02  # on the wall (its collision hulls are thicker)
        ik_lift = panda.solve_ik(lifted, rng, q_start=ik_grasp.joint_positions)
        assert ik_lift.success
        panda.command_gripper(0.0)
        panda.move_arm(ik_lift.joint_positions)
        for _ in range(240):
            pb.stepSimulation(physicsClientId=c)
        z1 = pb.getBasePositionAndOrientation(body, physicsClientId=c)[0][2]
        assert z1 - z0 > 0.13


def test_the_pedestal_drives_the_fetchs_path(scene):
    """`drive_base_to` follows the same turn-drive-turn waypoints as `Fetch.drive_base_to`
    (read back from the Fetch while it drives), pedestal and arm together."""
    world, panda = scene
    fetch_state = world.fetch.save()
    try:
        start, goal = (0.0, -3.0, 0.0), (-0.8, -2.2, 2.5)
        seen_fetch, seen_panda = [], []
        world.fetch.set_base_pose(*start)
        world.fetch.drive_base_to(
            *goal, on_step=lambda: seen_fetch.append(world.fetch.base_pose_xy_yaw())
        )
        panda.set_base_pose(*start)

        def on_step() -> None:
            seen_panda.append(panda.base_pose_xy_yaw())
            lo, hi = pb.getAABB(panda.pedestal, -1, physicsClientId=world.client)
            centre = 0.5 * (np.array(lo) + np.array(hi))
            np.testing.assert_allclose(centre[:2], seen_panda[-1][:2], atol=1e-6)

        panda.drive_base_to(*goal, on_step=on_step)
        assert len(seen_panda) == len(seen_fetch) > 20
        a, b = np.array(seen_panda), np.array(seen_fetch)
        np.testing.assert_allclose(a[:, :2], b[:, :2], atol=1e-6)
        dyaw = (a[:, 2] - b[:, 2] + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(dyaw, 0.0, atol=1e-6)
        np.testing.assert_allclose(panda.base_pose_xy_yaw(), goal, atol=1e-6)
    finally:
        world.fetch.restore(fetch_state)
        panda.set_base_pose(0.0, 0.0, 0.0)
