"""The world: object pose per seed, resting on the table, ``T_world_obj`` against PyBullet's
bounding box, concavities kept, several worlds at once, bad input."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from contacthandover import assets
from contacthandover.errors import AssetError, InputError, UnknownObjectError
from contacthandover.sim import recorded
from contacthandover.sim._pb import body_aabb, load_urdf, set_T_world_base
from contacthandover.sim.fetch import FINGER_JOINTS as FINGERS
from contacthandover.sim.objects import convex_decomposition
from contacthandover.sim.world import HandoverWorld
from contacthandover.transforms import apply, make_T


def test_object_rests_on_the_table(world):
    p = world.placement
    assert p.settled and p.on_table
    lo, hi = world.object_aabb()
    assert lo[2] == pytest.approx(world.table_top_height_m, abs=0.006)
    v, w = pb.getBaseVelocity(world.obj.body, physicsClientId=world.client)
    assert np.linalg.norm(v) < 1e-2 and np.linalg.norm(w) < 0.1
    # stepping on does not move it
    T0 = world.T_world_obj()
    world.step(120)
    np.testing.assert_allclose(world.T_world_obj()[:3, 3], T0[:3, 3], atol=2e-3)


def test_pose_is_deterministic_per_seed(world):
    a = world.place_object(5)
    T5 = world.T_world_obj()
    world.place_object(6)
    T6 = world.T_world_obj()
    b = world.place_object(5)
    T5b = world.T_world_obj()
    assert a.yaw_rad == b.yaw_rad and np.all(a.offset_xy_m == b.offset_xy_m)
    np.testing.assert_allclose(T5b, T5, atol=1e-6)
    assert (
        np.linalg.norm(T5[:3, 3] - T6[:3, 3]) > 1e-3
        or abs(np.arctan2(T5[1, 0], T5[0, 0]) - np.arctan2(T6[1, 0], T6[0, 0])) > 1e-2
    )
    # the drawn values follow the documented rule
    rng = np.random.default_rng(5)
    assert a.yaw_rad == rng.uniform(-np.pi, np.pi)
    np.testing.assert_array_equal(a.offset_xy_m, rng.uniform(-0.04, 0.04, size=2))
    world.place_object(0)


def _mesh_vs_aabb(world, obj, tol):
    """Place the object at rotations that keep PyBullet's AABB tight (multiples of 90 deg)
    and compare with the mesh-file vertices mapped by T_world_obj."""
    mesh = trimesh.load(str(obj.asset.mesh_path), force="mesh")
    for euler in ([0, 0, 0], [90, 0, 90], [180, 90, 0]):
        R = Rotation.from_euler("xyz", euler, degrees=True).as_matrix()
        T_world_obj = make_T(R, [0.3, -1.0, 1.5])
        set_T_world_base(obj.body, T_world_obj @ np.linalg.inv(obj.T_link_mesh), world.client)
        np.testing.assert_allclose(obj.T_world_obj(world.client), T_world_obj, atol=1e-9)
        v = apply(T_world_obj, mesh.vertices)
        lo, hi = body_aabb(obj.body, world.client)
        np.testing.assert_allclose(lo, v.min(0), atol=tol)
        np.testing.assert_allclose(hi, v.max(0), atol=tol)


def test_T_world_obj_matches_pybullet_aabb_contactdb(world):
    # ContactDB: inertial frame at the centre of mass, not at the mesh origin
    com = pb.getDynamicsInfo(world.obj.body, -1, physicsClientId=world.client)[3]
    assert np.linalg.norm(com) > 1e-3
    try:
        _mesh_vs_aabb(world, world.obj, tol=0.006)  # hull slack + AABB margin
    finally:
        world.place_object(0)


def test_T_world_obj_matches_pybullet_aabb_ycb():
    with HandoverWorld("ycb:hammer", seed=3) as w:
        assert w.placement.settled and w.placement.on_table
        assert np.linalg.norm(w.obj.T_link_mesh[:3, 3]) > 0.01  # a real visual offset
        _mesh_vs_aabb(w, w.obj, tol=0.008)  # VHACD hulls are looser than the mesh


def test_hull_fidelity_on_a_cube():
    from contacthandover.sim.objects import hull_fidelity

    cube = trimesh.creation.box(extents=(1.0, 1.0, 1.0))  # faces at +-0.5
    pts = np.array(
        [[0.0, 0.0, 0.5], [0.5 + 0.002, 0.0, 0.0], [0.0, -0.5 - 0.004, 0.1], [0.0, 0.0, 0.52]]
    )  # on it, 2 mm out, 4 mm out, 2 cm out
    share, worst = hull_fidelity(pts, [cube], gap_m=0.003)
    assert share == pytest.approx(0.5) and worst == pytest.approx(0.02)
    assert hull_fidelity(pts, [cube, cube.copy().apply_translation([0, 0, 0.1])], 0.003)[0] == (
        pytest.approx(0.25)  # the second cube covers the point 2 cm above
    )
    assert hull_fidelity(pts, [], 0.003)[0] == 1.0


@pytest.mark.slow
def test_cup_keeps_its_rim():
    """The cup decimated to 2,000 faces lost its rim and most of one wall in CoACD's hulls
    (docs/grasps.md); the decomposition now tries larger decimations until the hulls cover
    its surface. Checked against trimesh's exact distances to the hulls."""
    asset = assets.resolve_object("cup")
    deco = convex_decomposition(asset.mesh_path)
    assert deco.outside_share <= 0.01
    mesh = trimesh.load(str(asset.mesh_path), force="mesh")
    pts = trimesh.sample.sample_surface(mesh, 400, seed=7)[0]
    depth = np.max(  # > 0 inside a hull
        [trimesh.proximity.signed_distance(trimesh.convex.convex_hull(h), pts) for h in deco.hulls],
        axis=0,
    )
    assert np.mean(depth < -0.003) <= 0.02
    assert np.mean(depth < -0.01) == 0.0


def test_mug_keeps_its_cavity():
    asset = assets.resolve_object("mug")
    deco = convex_decomposition(asset.mesh_path)
    assert len(deco.hulls) > 3
    c = pb.connect(pb.DIRECT)
    try:
        from contacthandover.sim.objects import load_object

        obj = load_object(asset, c)
        mesh = trimesh.load(str(asset.mesh_path), force="mesh")
        # a ray down the mug's axis (inside the opening, at +z in the mesh file) must reach
        # the floor of the cup, not stop at the rim as a single convex hull would
        lo, hi = mesh.bounds
        body_xy = np.array([0.0, 0.0])
        hits = mesh.ray.intersects_location([[*body_xy, hi[2] + 0.05]], [[0, 0, -1]])[0]
        bottom_inside = hits[:, 2].max()  # first surface the mesh itself shows from above
        res = pb.rayTest([*body_xy, hi[2] + 0.05], [*body_xy, lo[2] - 0.05], physicsClientId=c)[0]
        assert res[0] == obj.body
        assert res[3][2] == pytest.approx(bottom_inside, abs=0.015)
        assert res[3][2] < hi[2] - 0.05
    finally:
        pb.disconnect(c)


def test_worlds_coexist(world):
    with HandoverWorld(None) as other:
        assert other.client != world.client
        assert other.obj is None
        other.fetch.set_base_pose(1.0, 1.0, 0.0)
        assert world.fetch.T_world_base()[0, 3] == pytest.approx(0.0, abs=1e-9)
    # closing the other world leaves this one working
    assert world.T_world_obj().shape == (4, 4)


def test_bad_input(tmp_path):
    with pytest.raises(UnknownObjectError):
        HandoverWorld("hand")
    with pytest.raises(UnknownObjectError):
        HandoverWorld("not_an_object")
    with pytest.raises(InputError):
        HandoverWorld("hammer", seed="3")
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        "<robot><link name='a'><visual><geometry><mesh filename='nope.obj'/></geometry></visual>"
    )
    c = pb.connect(pb.DIRECT)
    try:
        with pytest.raises(AssetError, match="bad.urdf"):
            load_urdf(bad, c)
        with pytest.raises(AssetError, match="missing"):
            load_urdf(tmp_path / "absent.urdf", c)
    finally:
        pb.disconnect(c)
    junk = tmp_path / "junk.stl"
    junk.write_bytes(b"\x00" * 10)
    with pytest.raises(AssetError, match="junk.stl"):
        convex_decomposition(junk)


def _close_gripper_and_read(w: HandoverWorld, steps: int = 120) -> np.ndarray:
    """Fingers commanded closed (no velocity clamp given), arm stepped: the state after."""
    for j in w.fetch.links_named(("l_gripper_finger_link", "r_gripper_finger_link")):
        recorded.setJointMotorControl2(
            w.fetch.body,
            j,
            pb.POSITION_CONTROL,
            targetPosition=0.0,
            force=40.0,
            physicsClientId=w.client,
        )
    w.step(steps)
    return np.concatenate([w.fetch.joint_positions(), w.T_world_obj().ravel()])


def test_snapshot_replays_exactly_whatever_ran_before(world):
    """Fresh worlds from one snapshot step bit for bit alike, also after the source world
    ran other commands (a velocity clamp, other targets, physics steps), and the snapshot's
    motor commands come back (PyBullet's restoreState alone keeps the later ones)."""
    snap = world.snapshot()
    with HandoverWorld.from_snapshot(snap) as a:
        first = _close_gripper_and_read(a)
        a.fetch.command_gripper(0.02, 5.0)  # a clamp of 0.1 m/s and another target
        a.step(30)
        later = a.snapshot()
        later_q = _q(later)
        a.restore_state(snap)  # in place: the snapshot's commands (hold open) come back
        a.step(60)  # with the later target (0.02 m) still set, the fingers would close on it
        np.testing.assert_allclose(a.fetch.joint_positions(FINGERS), _q(snap), atol=1e-3)
        assert np.abs(a.fetch.joint_positions(FINGERS) - later_q).max() > 5e-3
    with HandoverWorld.from_snapshot(snap) as b:
        second = _close_gripper_and_read(b)
    np.testing.assert_array_equal(first, second)
    with HandoverWorld.from_snapshot(later) as c, HandoverWorld.from_snapshot(later) as d:
        np.testing.assert_allclose(c.fetch.joint_positions(FINGERS), later_q, atol=1e-12)
        c.step(60)
        d.step(60)
        np.testing.assert_array_equal(
            c.fetch.joint_positions(FINGERS), d.fetch.joint_positions(FINGERS)
        )
    assert snap.path.is_file()
    path = snap.path
    del snap
    import gc

    gc.collect()
    assert not path.exists()  # the snapshot's file goes with it


def _q(snap) -> np.ndarray:
    with HandoverWorld.from_snapshot(snap) as w:
        return w.fetch.joint_positions(FINGERS)


def test_snapshot_refuses_constraints(world):
    with HandoverWorld.from_snapshot(world.snapshot()) as w:
        pb.createConstraint(
            w.fetch.body,
            -1,
            w.obj.body,
            -1,
            pb.JOINT_FIXED,
            [0, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
            physicsClientId=w.client,
        )
        with pytest.raises(InputError, match="constraints"):
            w.snapshot()


def test_hidden_bodies_leave_the_views_as_moving_them_away_does(world):
    """`hidden` also makes the bodies transparent (the renderer skips them): the capture
    views are the same as with the bodies only moved away, and colours and poses return."""
    from contacthandover.sim.capture import capture_cameras

    c, bodies = world.client, [world.fetch.body, *world.human.bodies]
    cams = capture_cameras(world)[::5]
    colours = [pb.getVisualShapeData(b, physicsClientId=c) for b in bodies]
    poses = [pb.getBasePositionAndOrientation(b, physicsClientId=c) for b in bodies]
    with world.hidden(bodies):
        views = [world.render(cam) for cam in cams]
        assert all(
            s[7][3] == 0.0 for b in bodies for s in pb.getVisualShapeData(b, physicsClientId=c)
        )
    assert [pb.getVisualShapeData(b, physicsClientId=c) for b in bodies] == colours
    assert [pb.getBasePositionAndOrientation(b, physicsClientId=c) for b in bodies] == poses
    for k, b in enumerate(bodies):  # moved only, as `hidden` did before
        set_T_world_base(b, make_T(t=[100.0 + 10 * k, 0.0, -50.0]), c)
    try:
        moved = [world.render(cam) for cam in cams]
    finally:
        for b, (pos, quat) in zip(bodies, poses, strict=True):
            pb.resetBasePositionAndOrientation(b, pos, quat, physicsClientId=c)
    for a, m in zip(views, moved, strict=True):
        assert (a.segmentation == world.obj.body).sum() > 50
        np.testing.assert_array_equal(a.rgb, m.rgb)
        np.testing.assert_array_equal(a.depth_m, m.depth_m)
        np.testing.assert_array_equal(a.segmentation, m.segmentation)


@pytest.mark.parametrize("sorted_pairs", [True, False])
def test_sorted_pairs_are_set_and_carried_by_snapshots(sorted_pairs):
    """`WorldConfig.sorted_pairs` (default on) sorts Bullet's overlapping pairs once the
    object is placed; the setting is recorded, so a snapshot carries it into the fresh
    worlds the benchmark executes grasps in (docs/grasps.md, "One order of contacts")."""
    import dataclasses

    from contacthandover.sim.config import WorldConfig

    assert WorldConfig().sorted_pairs is True
    cfg = dataclasses.replace(WorldConfig(), sorted_pairs=sorted_pairs)
    with HandoverWorld("hammer", seed=0, config=cfg) as source:
        snap = source.snapshot()
        assert snap.engine.get("deterministicOverlappingPairs") == int(sorted_pairs)
        with HandoverWorld.from_snapshot(snap) as fresh:
            _, _, engine = recorded.settings(fresh.client)
            assert engine.get("deterministicOverlappingPairs") == snap.engine.get(
                "deterministicOverlappingPairs"
            )
    with pytest.raises(InputError, match="sorted_pairs"):
        WorldConfig(sorted_pairs=1)
