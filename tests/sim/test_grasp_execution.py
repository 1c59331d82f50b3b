"""Grasp execution in PyBullet: a hand-made top-down grasp lifts a real object; table-colliding
grasps are skipped, unreachable ones recorded as IK failures; a Panda grasp converted to the
Fetch frame lifts a box; the separating-axis box test against exact and sampled answers."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from contacthandover import assets
from contacthandover.errors import AssetError, InputError
from contacthandover.transforms import make_T, rot_z

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def grasp_world():
    """The ContactDB mug (seed 0) and the world state with the mug at rest."""
    try:
        assets.assets_root()
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld("mug", seed=0) as w:
        state = pb.saveState(physicsClientId=w.client)
        yield w, state


def _reset(world, state):
    pb.restoreState(state, physicsClientId=world.client)
    world.fetch.hold_position()


def _finger_contacts(world):
    from contacthandover.sim.grasp_execution import FINGER_LINKS

    out = []
    for link in world.fetch.links_named(FINGER_LINKS):
        pts = pb.getContactPoints(
            world.fetch.body, world.obj.body, linkIndexA=link, physicsClientId=world.client
        )
        out.append(len(pts) > 0)
    return out


def test_skip_table_ik_failure_then_lift(grasp_world):
    """[inside the table, 3 m away, top-down over the mug]: skipped, IK failure, success."""
    from contacthandover.sim.grasp_execution import execute_ranked_grasps, top_down_grasp

    world, state = grasp_world
    _reset(world, state)
    T_good, width = top_down_grasp(world, depth_m=0.035)
    T_table = T_good.copy()
    T_table[2, 3] = world.table_top_height_m - 0.02  # fingers and palm inside the table
    T_far = T_good.copy()
    T_far[:3, 3] = [3.0, 0.0, 1.0]
    lo0, _ = world.object_aabb()
    res = execute_ranked_grasps(
        world,
        np.stack([T_table, T_far, T_good]),
        np.array([width, width, width]),
        order=[0, 1, 2],
        rng=np.random.default_rng(0),
    )
    outcomes = [(a.index, a.outcome) for a in res.attempts]
    assert outcomes == [(0, "skipped_table"), (1, "ik_failed"), (2, "success")], res.attempts
    assert res.success and res.executed_index == 2 and res.failure is None
    # independent checks on the simulator state
    lo, _ = world.object_aabb()
    assert lo[2] > world.table_top_height_m + 0.02
    assert lo[2] - lo0[2] > 0.10  # lifted by most of the 0.15 m
    assert all(_finger_contacts(world))
    T_wg = world.fetch.T_world_gripper()
    np.testing.assert_allclose(world.T_world_obj() @ res.T_obj_gripper, T_wg, atol=1e-6)
    assert res.attempts_json()[1]["reason"].startswith("no IK solution")


def test_all_failing_and_empty_inputs_are_recorded(grasp_world):
    from contacthandover.sim.grasp_execution import execute_ranked_grasps

    world, state = grasp_world
    _reset(world, state)
    T_obj0 = world.T_world_obj()
    q0 = world.fetch.joint_positions()
    from contacthandover.sim.grasp_execution import GraspExecutionConfig, object_grip_state

    assert object_grip_state(world, GraspExecutionConfig())[:2] == (False, False)  # at rest
    far = [make_T(rot_z(a), [3.0 + a, 1.0, 1.0]) for a in (0.0, 0.5, 1.0)]
    res = execute_ranked_grasps(world, np.stack(far), np.full(3, 0.05), max_attempts=2)
    assert not res.success and res.executed_index is None and res.T_obj_gripper is None
    assert [a.outcome for a in res.attempts] == ["ik_failed", "ik_failed"]
    assert "2 ik_failed" in res.failure
    np.testing.assert_allclose(world.T_world_obj(), T_obj0, atol=1e-9)  # world untouched
    np.testing.assert_allclose(world.fetch.joint_positions(), q0, atol=1e-9)
    empty = execute_ranked_grasps(world, np.zeros((0, 4, 4)), np.zeros(0))
    assert not empty.success and empty.attempts == () and "no grasp" in empty.failure
    with pytest.raises(InputError):
        execute_ranked_grasps(world, np.stack(far), np.full(2, 0.05))


def test_converted_panda_grasp_lifts_a_box(grasp_world):
    """A Contact-GraspNet style (Panda) top-down grasp of a 5 cm box, converted to Fetch."""
    from contacthandover.grasping.contact_graspnet import grasp_poses
    from contacthandover.grasping.frames import panda_to_fetch
    from contacthandover.sim.grasp_execution import execute_ranked_grasps
    from contacthandover.sim.objects import LoadedObject

    world, state = grasp_world
    _reset(world, state)
    c = world.client
    half = np.array([0.025, 0.06, 0.04])
    centre = np.array([0.60, 0.20, world.table_top_height_m + half[2] + 1e-3])
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
    body = pb.createMultiBody(0.2, col, vis, centre.tolist(), physicsClientId=c)
    saved_obj = world.obj
    world.obj = LoadedObject(body, saved_obj.asset, np.eye(4), 0.2)
    try:
        world.step(60)
        # contact on the box's -x face, 1.5 cm below the top, closing along +x, approach down
        contact = centre + np.array([-half[0], 0.0, half[2] - 0.015])
        T_panda = grasp_poses(
            contact[None],
            np.array([[1.0, 0.0, 0.0]]),
            np.array([[0.0, 0.0, -1.0]]),
            np.array([2 * half[0]]),
        )
        T_fetch = panda_to_fetch(T_panda)
        # the Fetch closing axis is the Panda baseline, the approach the Panda approach
        np.testing.assert_allclose(T_fetch[0, :3, 1], [1, 0, 0], atol=1e-12)
        np.testing.assert_allclose(T_fetch[0, :3, 0], [0, 0, -1], atol=1e-12)
        res = execute_ranked_grasps(world, T_fetch, np.array([2 * half[0]]))
        assert res.success, res.attempts
        assert all(_finger_contacts(world))
        lo, _ = world.object_aabb()
        assert lo[2] > world.table_top_height_m + 0.05
    finally:
        pb.removeBody(body, physicsClientId=c)
        world.obj = saved_obj


def test_obb_overlap_exact_and_sampled():
    from contacthandover.sim.grasp_execution import obb_overlap

    rng = np.random.default_rng(1)
    for _ in range(200):  # axis-aligned: overlap iff the intervals overlap on every axis
        ca, cb = rng.uniform(-0.2, 0.2, (2, 3))
        ha, hb = rng.uniform(0.01, 0.1, (2, 3))
        exact = bool(np.all(np.abs(ca - cb) <= ha + hb))
        assert obb_overlap(ca, np.eye(3), ha, cb, np.eye(3), hb) == exact
    from scipy.spatial.transform import Rotation

    for _ in range(100):  # rotated: a shared sampled point means overlap; far apart means none
        ca, cb = rng.uniform(-0.1, 0.1, (2, 3))
        Ra, Rb = Rotation.random(2, random_state=rng).as_matrix()
        ha, hb = rng.uniform(0.02, 0.08, (2, 3))
        p = ca + (rng.uniform(-1, 1, (4000, 3)) * ha) @ Ra.T
        inside_b = np.all(np.abs((p - cb) @ Rb) <= hb, axis=1)
        if inside_b.any():
            assert obb_overlap(ca, Ra, ha, cb, Rb, hb)
        u = rng.normal(size=3)
        far = ca + u / np.linalg.norm(u) * (np.linalg.norm(ha) + np.linalg.norm(hb) + 1e-3)
        assert not obb_overlap(ca, Ra, ha, far, Rb, hb)  # beyond the circumscribed spheres
