"""Delivery motion: after a real grasp the robot drives to 1.2 m in front of the receiver and
moves the object to a reachable pose (object still held, within a few cm of the target); an
unreachable target is a recorded failure; the IK reachability check is pure state."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from contacthandover.transforms import make_T

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def grasped(grasped_mug):
    """The mug world after a successful top-down grasp, its saved state and the grasp."""
    return grasped_mug


def _reset(world, state):
    pb.restoreState(state, physicsClientId=world.client)
    world.fetch.hold_position()
    world.fetch.command_gripper(0.0, 100.0)


def _target(T_world_base):
    """Gripper 0.65 m ahead of the base, 1.05 m high, approach axis along the base's +x."""
    return T_world_base @ make_T(np.eye(3), [0.65, 0.0, 1.05])


def test_delivery_base_pose_faces_the_human(grasped):
    from contacthandover.sim.motion import delivery_base_pose

    world, _, _ = grasped
    human = world.human_model()
    T = delivery_base_pose(world)
    d = human.T_world_base[:2, 3] - T[:2, 3]
    assert np.linalg.norm(d) == pytest.approx(1.2, abs=1e-9)
    assert T[:2, 0] @ d / np.linalg.norm(d) == pytest.approx(1.0, abs=1e-9)  # base +x at them
    assert T[2, 3] == 0.0 and np.allclose(T[:3, 2], [0, 0, 1])


def test_deliver_holding_the_object(grasped):
    from contacthandover.sim.motion import delivery_base_pose, drive_to_delivery, move_gripper_to

    world, state, grasp = grasped
    _reset(world, state)
    base = delivery_base_pose(world)
    moved = drive_to_delivery(world, base)
    assert moved.object_held, moved.reason
    np.testing.assert_allclose(world.fetch.T_world_base(), base, atol=1e-6)
    target = _target(base)
    d = move_gripper_to(world, target)
    assert d.reached and d.object_held and d.failure is None, d.failure
    assert not d.touches_human
    # independent reading of the simulator: gripper at the target, object where the grasp
    # (its pose relative to the gripper after the carry) puts it
    T_g = world.fetch.T_world_gripper()
    assert np.linalg.norm(T_g[:3, 3] - target[:3, 3]) < 0.02
    expected_obj = target @ np.linalg.inv(grasp.T_obj_gripper)
    assert np.linalg.norm(world.T_world_obj()[:3, 3] - expected_obj[:3, 3]) < 0.03
    np.testing.assert_allclose(d.T_world_obj, world.T_world_obj(), atol=1e-9)
    lo, _ = world.object_aabb()
    assert lo[2] > 0.5  # in the air, not on the floor
    # an unreachable target: recorded, arm not moved, object still held
    T_before = world.fetch.T_world_gripper()
    far = _target(base) @ make_T(t=[2.0, 0.0, 0.0])
    bad = move_gripper_to(world, far)
    assert not bad.reached and "unreachable" in bad.failure and bad.object_held
    assert np.linalg.norm(world.fetch.T_world_gripper()[:3, 3] - T_before[:3, 3]) < 0.01


def test_keep_post_grasp_pose(grasped):
    from contacthandover.sim.motion import delivery_base_pose, keep_post_grasp_pose

    world, state, _ = grasped
    _reset(world, state)
    fetch = world.fetch
    T_base_gripper0 = np.linalg.inv(fetch.T_world_base()) @ fetch.T_world_gripper()
    base = delivery_base_pose(world)
    d = keep_post_grasp_pose(world, base)
    assert d.object_held and d.failure is None, d.failure
    T_base_gripper = np.linalg.inv(fetch.T_world_base()) @ d.T_world_gripper
    assert np.linalg.norm(T_base_gripper[:3, 3] - T_base_gripper0[:3, 3]) < 0.01
    np.testing.assert_allclose(fetch.T_world_base(), base, atol=1e-6)


def test_ik_reachable_is_pure_state_and_cached(grasped):
    from contacthandover.sim.motion import delivery_base_pose, ik_reachable, reachability_checker

    world, state, _ = grasped
    _reset(world, state)
    fetch = world.fetch
    before = fetch.save()
    T_obj = world.T_world_obj()
    base = delivery_base_pose(world)
    ok = ik_reachable(world, _target(base), base)
    bad = ik_reachable(world, _target(base) @ make_T(t=[2.0, 0.0, 0.0]), base)
    assert ok.success and not bad.success
    after = fetch.save()
    np.testing.assert_allclose(after.T_world_base, before.T_world_base, atol=1e-12)
    np.testing.assert_allclose(after.joint_positions, before.joint_positions, atol=1e-12)
    np.testing.assert_allclose(world.T_world_obj(), T_obj, atol=1e-12)
    # the solution, applied at the delivery base, really puts the gripper at the target
    fetch.set_T_world_base(base)
    T_fk = fetch.forward_kinematics(ok.joint_positions)
    fetch.restore(before)
    assert np.linalg.norm(T_fk[:3, 3] - _target(base)[:3, 3]) < 0.01
    reachable = reachability_checker(world, base)
    r1 = reachable(_target(base))
    r2 = reachable(_target(base).copy())
    assert r1 is r2 and len(reachable.cache) == 1 and r1.success


def test_safety_monitor_tells_the_object_from_the_robot(grasped):
    """An object dropped onto the receiver's foot counts as the object's contact, not the
    robot's; the record keeps both and their sum."""
    from contacthandover.sim.motion import SafetyMonitor, safety_record

    world, state, _ = grasped
    _reset(world, state)
    lo, hi = pb.getAABB(world.human.body, physicsClientId=world.client)
    centre = 0.5 * (np.asarray(lo) + np.asarray(hi))
    # release the mug just above the receiver's lowest point (the feet), in front of the body
    pb.resetBasePositionAndOrientation(
        world.obj.body,
        [centre[0], centre[1], lo[2] + 0.25],
        [0, 0, 0, 1],
        physicsClientId=world.client,
    )
    monitor = SafetyMonitor(world)
    for k in range(240):
        world.step(1)
        monitor.after_step(k)
    record = safety_record(monitor, None, "rrtconnect")
    assert record["robot_contacts"] == 0 and record["object_contacts"] > 0
    assert record["contacts"] == record["object_contacts"] and not record["safe"]
    _reset(world, state)


def test_safety_monitor_minimum_equals_the_full_query(grasped):
    """The monitor's query looks no farther than its running minimum; with the object moved
    from 0.6 m beside the receiver's torso into it and back out (far, near, inside, out), its
    minimum after each sample is the minimum of the full 0.5 m query's values, to the bit."""
    from contacthandover.sim.motion import SafetyMonitor
    from contacthandover.sim.planning import clearance_to_human

    world, state, _ = grasped
    _reset(world, state)
    c = world.client
    lo, hi = (np.asarray(v) for v in pb.getAABB(world.human.body, physicsClientId=c))
    centre = 0.5 * (lo + hi)
    monitor, full, seen = SafetyMonitor(world), float("inf"), []
    for dx in [*np.linspace(0.6, 0.0, 25), *np.linspace(0.0, 0.3, 10)]:
        p = [hi[0] + dx - 0.5 * (hi[0] - lo[0]), centre[1], centre[2] + 0.25]
        pb.resetBasePositionAndOrientation(world.obj.body, p, [0, 0, 0, 1], physicsClientId=c)
        seen.append(clearance_to_human(world, False))
        full = min(full, seen[-1])
        monitor.measure()
        assert monitor.min_clearance_m == full
    assert seen[0] > 0.05 and min(seen) < 0.0 and seen[-1] > min(seen)
    _reset(world, state)


def test_merged_safety_covers_both_motions():
    from contacthandover.sim.motion import merged_safety

    first = {
        "min_clearance_m": 0.04,
        "contacts": 0,
        "planner": "rrtconnect",
        "planning_s": 0.3,
        "path_length": 1.2,
        "planning_success": True,
        "clearance_samples": 10,
        "safe": True,
    }
    then = dict(
        first,
        min_clearance_m=0.07,
        contacts=2,
        planning_s=0.1,
        path_length=0.4,
        clearance_samples=5,
        safe=False,
    )
    merged = merged_safety(first, dict(then, robot_contacts=0, object_contacts=2))
    assert merged["robot_contacts"] == 0 and merged["object_contacts"] == 2
    merged = merged_safety(first, then)
    assert merged["min_clearance_m"] == 0.04
    assert merged["contacts"] == 2 and merged["clearance_samples"] == 15
    assert abs(merged["planning_s"] - 0.4) < 1e-12 and abs(merged["path_length"] - 1.6) < 1e-12
    assert merged["safe"] is False
    assert merged_safety(None, then) is then and merged_safety(first, None) is first
