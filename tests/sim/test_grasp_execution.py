"""Grasp execution in PyBullet: a hand-made top-down grasp lifts a real object; candidates that
hit the table, hold nothing between the fingers, run a finger into the object, are out of
reach or put a robot link into the table are skipped before any physics step; a negative
grasp-net width is clipped and executed; a Panda grasp converted to the Fetch frame lifts a
box; the separating-axis box test against exact and sampled answers; the teapot and the
cup are grasped from their Contact-GraspNet candidates at a benchmark pose."""

from __future__ import annotations

import contextlib
import dataclasses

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
    robot = world.robot
    out = []
    for link in robot.links_named(robot.description.gripper.finger_links):
        pts = pb.getContactPoints(
            robot.body, world.obj.body, linkIndexA=link, physicsClientId=world.client
        )
        out.append(len(pts) > 0)
    return out


def test_skip_table_empty_then_lift(grasp_world):
    """[inside the table, 3 m away, top-down over the mug]: skipped at the table, nothing
    between the fingers (both before physics), then a success."""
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
    outcomes = [(a.index, a.outcome, a.stage) for a in res.attempts]
    assert outcomes == [
        (0, "skipped_table", "kinematics"),
        (1, "empty", "kinematics"),
        (2, "success", "physics"),
    ], res.attempts
    assert res.success and res.executed_index == 2 and res.failure is None
    # independent checks on the simulator state
    lo, _ = world.object_aabb()
    assert lo[2] > world.table_top_height_m + 0.02
    assert lo[2] - lo0[2] > 0.10  # lifted by most of the 0.15 m
    assert all(_finger_contacts(world))
    T_wg = world.fetch.T_world_gripper()
    np.testing.assert_allclose(world.T_world_obj() @ res.T_obj_gripper, T_wg, atol=1e-6)
    assert "between the fingers" in res.attempts_json()[1]["reason"]


def _count_physics_steps(monkeypatch) -> list[int]:
    """Count every pb.stepSimulation call from here on (the world's and the gripper's)."""
    calls = [0]
    step = pb.stepSimulation

    def counted(*args, **kwargs):
        calls[0] += 1
        return step(*args, **kwargs)

    monkeypatch.setattr(pb, "stepSimulation", counted)
    return calls


def test_unreachable_candidate_is_skipped_before_any_physics_step(grasp_world, monkeypatch):
    """The robot 1.5 m further back: the top-down grasp of the mug is out of the arm's
    reach; it is rejected by the IK check (batch IK, no PyBullet IK, no physics step) and
    the robot and the mug are left as they were."""
    from contacthandover.sim.grasp_execution import execute_ranked_grasps, top_down_grasp

    world, state = grasp_world
    _reset(world, state)
    T_good, width = top_down_grasp(world, depth_m=0.035)
    T_base0 = world.fetch.T_world_base()
    world.fetch.set_base_pose(-1.5, 0.0, 0.0)
    q0, T_obj0 = world.fetch.joint_positions(), world.T_world_obj()
    calls = _count_physics_steps(monkeypatch)
    try:
        res = execute_ranked_grasps(world, T_good[None], np.array([width]))
    finally:
        world.fetch.set_T_world_base(T_base0)
    assert calls[0] == 0
    assert [(a.outcome, a.stage) for a in res.attempts] == [("ik_failed", "kinematics")]
    assert res.attempts[0].reason.startswith("no IK solution for the pre-grasp")
    assert not res.success and "1 ik_failed" in res.failure
    np.testing.assert_allclose(world.fetch.joint_positions(), q0, atol=1e-12)
    np.testing.assert_allclose(world.T_world_obj(), T_obj0, atol=1e-12)


def test_grasp_beside_the_object_is_skipped_before_physics(grasp_world, monkeypatch):
    """The top-down grasp moved 12 cm sideways, over the bare table top: nothing of the mug
    between the fingers at any back-off, decided without a physics step; a collision of a
    robot link is found the same way (the grasp lowered into the table with the check of
    the gripper boxes turned off)."""
    from contacthandover.sim.grasp_execution import (
        GraspExecutionConfig,
        execute_ranked_grasps,
        top_down_grasp,
    )

    world, state = grasp_world
    _reset(world, state)
    T_good, width = top_down_grasp(world, depth_m=0.035)
    T_side = T_good.copy()
    T_side[1, 3] += 0.12
    calls = _count_physics_steps(monkeypatch)
    res = execute_ranked_grasps(world, T_side[None], np.array([width]))
    assert calls[0] == 0
    assert [(a.outcome, a.stage) for a in res.attempts] == [("empty", "kinematics")]
    assert "between the fingers" in res.attempts[0].reason
    T_low = T_good.copy()
    T_low[2, 3] = world.table_top_height_m + 0.01  # fingertips 2 cm into the table top
    no_boxes = GraspExecutionConfig(table_margin_m=-1.0)  # the box test never hits
    res = execute_ranked_grasps(world, T_low[None], np.array([width]), config=no_boxes)
    assert calls[0] == 0
    assert [(a.outcome, a.stage) for a in res.attempts] == [("collision", "kinematics")]
    assert "touches the table" in res.attempts[0].reason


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
    # 3 m away: nothing of the mug between the fingers; checked before physics, so none of
    # them counts against max_attempts
    assert [a.outcome for a in res.attempts] == ["empty", "empty", "empty"]
    assert "3 empty" in res.failure
    np.testing.assert_allclose(world.T_world_obj(), T_obj0, atol=1e-9)  # world untouched
    np.testing.assert_allclose(world.fetch.joint_positions(), q0, atol=1e-9)
    empty = execute_ranked_grasps(world, np.zeros((0, 4, 4)), np.zeros(0))
    assert not empty.success and empty.attempts == () and "no grasp" in empty.failure
    with pytest.raises(InputError):
        execute_ranked_grasps(world, np.stack(far), np.full(2, 0.05))


@contextlib.contextmanager
def _box_object(world, half=(0.025, 0.06, 0.04), xy=(0.60, 0.20)):
    """A 0.2 kg box standing on the table in place of the world's object (its centre)."""
    from contacthandover.sim.objects import LoadedObject

    c = world.client
    half = np.asarray(half, float)
    centre = np.array([*xy, world.table_top_height_m + half[2] + 1e-3])
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
    body = pb.createMultiBody(0.2, col, vis, centre.tolist(), physicsClientId=c)
    saved_obj = world.obj
    world.obj = LoadedObject(body, saved_obj.asset, np.eye(4), 0.2)
    try:
        world.step(60)
        yield centre
    finally:
        pb.removeBody(body, physicsClientId=c)
        world.obj = saved_obj


def _panda_top_grasp(centre, half, width_m):
    """Fetch pose of a Contact-GraspNet style (Panda) top-down grasp of the box: contact on
    its -x face 1.5 cm below the top, closing along +x, approach down, signed width."""
    from contacthandover.grasping.contact_graspnet import grasp_poses
    from contacthandover.grasping.frames import panda_to_fetch

    contact = centre + np.array([-half[0], 0.0, half[2] - 0.015])
    T_panda = grasp_poses(
        contact[None], np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, -1.0]]), [width_m]
    )
    return panda_to_fetch(T_panda)


def test_converted_panda_grasp_lifts_a_box(grasp_world):
    """A Contact-GraspNet style (Panda) top-down grasp of a 5 cm box, converted to Fetch."""
    from contacthandover.sim.grasp_execution import execute_ranked_grasps

    world, state = grasp_world
    _reset(world, state)
    half = np.array([0.025, 0.06, 0.04])
    with _box_object(world, half) as centre:
        T_fetch = _panda_top_grasp(centre, half, 2 * half[0])
        # the Fetch closing axis is the Panda baseline, the approach the Panda approach
        np.testing.assert_allclose(T_fetch[0, :3, 1], [1, 0, 0], atol=1e-12)
        np.testing.assert_allclose(T_fetch[0, :3, 0], [0, 0, -1], atol=1e-12)
        res = execute_ranked_grasps(world, T_fetch, np.array([2 * half[0]]))
        assert res.success, res.attempts
        assert all(_finger_contacts(world))
        lo, _ = world.object_aabb()
        assert lo[2] > world.table_top_height_m + 0.05


def test_negative_width_is_clipped_and_executed(grasp_world):
    """A grasp-net width below zero (the network regresses a signed width; Contact-GraspNet
    clips it to the gripper's range) is read as a closed gripper, not an input error: the
    grasp of a 2 cm box executes, opened to the usual approach opening, and lifts it; the
    gripper boxes of a negative width are the closed ones; a NaN width is still an error."""
    from contacthandover.robot.gripper import pose_closing_volumes, pose_gripper_boxes
    from contacthandover.sim.grasp_execution import execute_ranked_grasps

    world, state = grasp_world
    _reset(world, state)
    half = np.array([0.01, 0.06, 0.04])
    with _box_object(world, half) as centre:
        T_fetch = _panda_top_grasp(centre, half, -0.004)
        res = execute_ranked_grasps(world, T_fetch, np.array([-0.004]))
        assert res.success, res.attempts
        assert all(_finger_contacts(world))
        assert world.object_aabb()[0][2] > world.table_top_height_m + 0.05
    for f in (pose_gripper_boxes, pose_closing_volumes):
        np.testing.assert_allclose(
            f(T_fetch, np.array([-0.004])).half_extents_m,
            f(T_fetch, np.array([0.0])).half_extents_m,
        )
    with pytest.raises(InputError):
        pose_gripper_boxes(T_fetch, np.array([np.nan]))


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


@pytest.mark.slow
@pytest.mark.parametrize(("name", "seed"), [("utah_teapot", 6), ("cup", 5)])
def test_teapot_and_cup_are_grasped_at_a_benchmark_pose(name, seed):
    """The object at a held-out benchmark seed where it failed before issue 28's physics
    fixes (teapot seed 6: the episode of `ours` lost after 10 slips and misses; cup seed 5:
    a miss on a grazed rim first), its Contact-GraspNet candidates in each method's order
    (ours: C, a1: S), as the benchmark executes them: held after the lift and the carry
    within 3 physics attempts, every attempt recorded, the candidates before it skipped only
    for a recorded reason."""
    pytest.importorskip("torch")  # the grasp net
    from contacthandover import pipeline
    from contacthandover.pipeline.steps import execute_grasp

    try:
        prepared = pipeline.prepare(name, seed)
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")
    try:
        assert len(prepared.grasps) > 0
        for rank_by in ("combined", "score"):
            config = dataclasses.replace(
                prepared.config, rerank=dataclasses.replace(prepared.config.rerank, rank_by=rank_by)
            )
            prepared.world.restore_state(prepared.state_id)
            prepared.world.fetch.hold_position()
            res = execute_grasp(prepared, config)
            assert res.success, (rank_by, res.attempts_json())
            order = list(prepared.ranking(config.rerank).order)
            assert [a.index for a in res.attempts] == order[: len(res.attempts)]
            for a in res.attempts[:-1]:
                assert a.outcome != "success" and a.reason
            assert res.attempts[-1].outcome == "success"
            assert sum(a.stage == "physics" for a in res.attempts) <= 3, res.attempts_json()
    finally:
        prepared.close()


@pytest.mark.slow
def test_fingertip_on_the_lid_is_lifted_off_before_closing():
    """The teapot at Table I's seed 1, candidates 11 and 5 (a lid-knob pinch and a handle
    grasp, ranked first by both methods): the approach stops with a fingertip on the lid or
    the body; closed there (``landing_retract_m`` 0) that finger is pinned and the teapot
    slips at the lift; lifted 5 mm off first (the default), both hold after lift and carry,
    the lift recorded in the attempt's reason."""
    pytest.importorskip("torch")  # the grasp net
    from contacthandover import pipeline
    from contacthandover.config import PipelineConfig
    from contacthandover.sim.grasp_execution import execute_ranked_grasps

    try:
        prepared = pipeline.prepare("utah_teapot", 1, PipelineConfig(save_pictures=False))
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")
    try:
        for index in (11, 5):
            got = {}
            for retract in (0.0, 0.005):
                prepared.world.restore_state(prepared.state_id)
                prepared.world.fetch.hold_position()
                config = dataclasses.replace(prepared.config.grasp, landing_retract_m=retract)
                res = execute_ranked_grasps(
                    prepared.world,
                    prepared.T_world_gripper,
                    prepared.grasps.widths_m,
                    order=[index],
                    config=config,
                )
                (attempt,) = res.attempts
                got[retract] = (attempt.outcome, attempt.reason)
            assert got[0.0][0] == "slipped", got
            assert "lifted" not in got[0.0][1]
            assert got[0.005][0] == "success", got
            assert "fingertip lifted 5 mm off the object" in got[0.005][1]
    finally:
        prepared.close()


def test_kinematic_plan_verdicts_do_not_depend_on_the_candidates_tabled(grasp_world):
    """A plan that runs the table test for one candidate only (as the benchmark's fresh
    world for one grasp does) gives every candidate the verdict of the plan that tests all
    of them at once: outcome, back-off, opening and the batch IK solution; a candidate
    outside `candidates` is tested when it is checked."""
    from contacthandover.sim.grasp_execution import GraspExecutionConfig, KinematicPlan

    world, state = grasp_world
    _reset(world, state)
    half = np.array([0.025, 0.06, 0.04])
    with _box_object(world, half) as centre:
        T_good = _panda_top_grasp(centre, half, 2 * half[0])[0]
        T_low = T_good.copy()
        T_low[2, 3] -= 0.06  # into the table: backed off or skipped
        T_edge = T_good.copy()
        T_edge[:3, 3] += 0.035 * T_edge[:3, 1]
        T_far = T_good.copy()
        T_far[:3, 3] += [0.0, 0.0, 0.3]  # above the box: nothing between the fingers
        T = np.stack([T_good, T_low, T_edge, T_far])
        w = np.array([0.05, 0.05, 0.02, 0.05])
        config, geometry = GraspExecutionConfig(), world.robot.gripper_geometry
        full = KinematicPlan(world, T, w, config, geometry, seed=3)
        for i in range(len(T)):
            one = KinematicPlan(world, T, w, config, geometry, seed=3, candidates=[i])
            late = KinematicPlan(world, T, w, config, geometry, seed=3, candidates=[])
            a = full.check(i, [i])
            for b in (one.check(i, [i]), late.check(i, [i])):
                assert (a.outcome, a.reason, a.shift_m, a.open_w) == (
                    b.outcome,
                    b.reason,
                    b.shift_m,
                    b.open_w,
                )
                for x, y in ((a.q_pre, b.q_pre), (a.q_grasp, b.q_grasp), (a.T, b.T)):
                    assert (x is None and y is None) or np.array_equal(x, y)
        assert {full.check(i, [i]).outcome for i in range(len(T))} >= {"", "empty"}
    _reset(world, state)


def test_finger_landing_on_the_object_is_rejected_before_physics(grasp_world, monkeypatch):
    """A 5 cm box: a top-down grasp through its centre (fingers beside it) is accepted and
    holds; the same grasp moved 3.5 cm along the closing axis with a 2 cm width (a pinch of
    the box's edge, as a grasp net proposes on a handle beside a body) holds part of the box
    between the fingers, but the inner finger comes down on the box's top at every back-off
    and opening: with the finger check on, rejected as ``collision`` without a physics step.
    Executed anyway (the check off, the default) without the landing retract, that finger
    stops on the top and the grasp does not hold; with it (the default) too."""
    from contacthandover.sim.grasp_execution import GraspExecutionConfig, execute_ranked_grasps

    world, state = grasp_world
    _reset(world, state)
    half = np.array([0.025, 0.06, 0.04])
    with _box_object(world, half) as centre:
        T_good = _panda_top_grasp(centre, half, 2 * half[0])
        T_edge = T_good.copy()
        T_edge[0, :3, 3] += 0.035 * T_edge[0, :3, 1]  # along the closing axis
        saved = pb.saveState(physicsClientId=world.client)
        calls = _count_physics_steps(monkeypatch)
        checked = GraspExecutionConfig(check_fingers=True)
        res = execute_ranked_grasps(world, T_edge, np.array([0.02]), config=checked)
        assert calls[0] == 0
        assert [(a.outcome, a.stage) for a in res.attempts] == [("collision", "kinematics")]
        assert "a finger runs into the object" in res.attempts[0].reason
        unchecked = GraspExecutionConfig(landing_retract_m=0.0)
        res = execute_ranked_grasps(world, T_edge, np.array([0.02]), config=unchecked)
        assert calls[0] > 0
        assert [a.stage for a in res.attempts] == ["physics"]
        assert not res.success, res.attempts
        pb.restoreState(saved, physicsClientId=world.client)
        world.fetch.hold_position()
        # the default lifts the fingertip off the top before closing, recorded; over the
        # flat top the lifted finger closes on nothing and the pinch still cannot hold
        res = execute_ranked_grasps(world, T_edge, np.array([0.02]))
        assert [a.stage for a in res.attempts] == ["physics"]
        assert "fingertip lifted 5 mm off the object" in res.attempts[0].reason
        assert not res.success, res.attempts
        pb.restoreState(saved, physicsClientId=world.client)
        world.fetch.hold_position()
        res = execute_ranked_grasps(world, T_good, np.array([2 * half[0]]))
        assert res.success, res.attempts
        assert all(_finger_contacts(world))
