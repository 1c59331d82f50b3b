"""The pipeline's receiver-first steps (``orientation.mode="receiver"`` and
``receiver_plan.grasp.delivery_aware``; the `ours+` method): where the pure scorers of
`contacthandover.delivery` meet the world, kept out of `pipeline.py` so that its steps stay
small. Each function takes the pipeline's `Episode` and reads only config switches.

- `delivery_ranking`: the re-ranked grasps re-ordered by the delivery each of the top-k
  allows (IK from the delivery base pose, pure state, no physics), as a `RerankResult` with
  the new order, plus the choice's JSON record;
- `orient_for_receiver`: the delivery pose of the executed grasp (an `ORIENTATION_STEPS`
  entry); with ``receiver_plan.collision_free_pose`` a candidate counts as reachable only
  with an arm configuration free of collisions (`motion.collision_free_checker`: the
  planner's own checks and margins), which the arm motion then takes as its goal
  (`goal_configuration`);
- `correct_slip`: after the arm motion, when the object has slipped in the hand so far that a
  constraint breaks, re-plan once from the realised in-hand pose (the same collision-free
  pose test and planner checks as the first plan) and move again -- only when the new pose
  is predicted to break fewer constraints than the realised state does; the state before is
  restored if the second motion loses or misses, its contacts with the receiver (if any)
  kept in the safety record;
- `realised_constraints`: the presentation constraints at the realised handover state
  (every method), clearances measured by the simulator.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np


def knowledge(prepared, contacts=None) -> Any:
    """The object as the robot knows it (object-estimate rays, the contact cluster that
    ``contacts`` asks for (`Prepared.contact_cluster`; None: the prepared one), the
    presentation rule), once per prepared (object, seed) and cluster."""
    from contacthandover.delivery.receiver_plan import object_knowledge

    cache = prepared.receiver_cache
    key = ("knowledge", prepared.contacts_key(contacts))
    if key not in cache:
        cache[key] = object_knowledge(
            prepared.object_name,
            prepared.grid,
            prepared.contact_cluster(contacts),
            prepared.T_world_obj_rest,
            prepared.world.robot.gripper_geometry,
        )
    return cache[key]


def _body(world):
    from contacthandover.delivery.constraints import ReceiverBody
    from contacthandover.sim.receiver_body import body_boxes

    human = world.human_model()
    lo, hi = body_boxes(world)
    return human, ReceiverBody(lo, hi, np.asarray(human.T_world_base, float)[:2, 3])


def _receiver(world, position_world: np.ndarray):
    from contacthandover.delivery.receiver_plan import Receiver

    human, body = _body(world)
    return Receiver(np.asarray(position_world, float), np.zeros(3), human, body)


def delivery_ranking(ep) -> tuple[Any, dict]:
    """(RerankResult with the delivery-aware order, the choice record) for the episode."""
    from contacthandover.delivery.position import handover_position
    from contacthandover.delivery.receiver_plan import choose_grasp
    from contacthandover.pipeline.take_choice import take_value_function
    from contacthandover.sim import motion

    prepared, cfg, world = ep.prepared, ep.config, ep.world
    key = ("grasp_choice", cfg.rerank, cfg.receiver_plan, cfg.position, cfg.motion)
    key += (prepared.contacts_key(cfg.contacts),)
    if cfg.receiver_plan.grasp.take_aware:
        key += (cfg.take.search,)
    if key in prepared.receiver_cache:
        return prepared.receiver_cache[key]
    ranking = prepared.ranking(cfg.rerank, cfg.contacts)
    position = handover_position(world.human_model(), float(world.obj.mass_kg), cfg.position)
    choice_cfg = cfg.receiver_plan.grasp
    screening = dataclasses.replace(
        cfg.motion.ik, restarts=choice_cfg.ik_restarts, calls=choice_cfg.ik_calls
    )
    base = motion.delivery_base_pose(world, cfg.motion.distance_to_human_m)
    reachable = motion.reachability_checker(world, base, screening)
    choice = choose_grasp(
        knowledge(prepared, cfg.contacts),
        _receiver(world, position.position_world),
        prepared.T_world_obj_rest,
        prepared.T_world_gripper,
        prepared.grasps.widths_m,
        ranking.order,
        ranking.S,
        reachable,
        cfg.receiver_plan,
        take_value_function(ep) if cfg.receiver_plan.grasp.take_aware else None,
    )
    order = np.asarray(choice.order, int)
    rank = np.empty(len(order), int)
    rank[order] = np.arange(len(order))
    out = (dataclasses.replace(ranking, order=order, rank=rank), choice.to_json())
    prepared.receiver_cache[key] = out
    return out


def _pose_reachable(ep, reachable, ik):
    """The pose search's reachability test: collision-aware when configured (see the module
    docstring), else `reachable` as given."""
    from contacthandover.sim import motion

    if not ep.config.receiver_plan.collision_free_pose:
        return reachable
    return motion.collision_free_checker(ep.world, ep.config.motion, ik)


def goal_configuration(ep):
    """The collision-free arm configuration the pose search found for the chosen pose (the
    arm motion's goal), or None."""
    pose = ep.orientation
    res = getattr(pose, "ik_result", None)
    if not ep.config.receiver_plan.collision_free_pose or res is None:
        return None
    return getattr(res, "joint_positions", None)


def orient_for_receiver(ep, reachable):
    """The receiver-first delivery pose of the executed grasp (`DeliveryPose`)."""
    from contacthandover.delivery.receiver_plan import plan_delivery
    from contacthandover.sim import motion

    world = ep.world
    reachable = _pose_reachable(ep, reachable, motion.DEFAULT_IK)
    pose = plan_delivery(
        knowledge(ep.prepared, ep.config.contacts),
        _receiver(world, ep.position.position_world),
        ep.carried.execution.T_obj_gripper,
        world.robot.gripper_opening_m(),
        reachable,
        ep.config.receiver_plan,
    )
    rejected = getattr(reachable, "rejected", None)
    if rejected is not None:
        ep.fields["handover"]["orientation_collisions"] = {
            "rejected": int(rejected),
            "last": reachable.why,
        }
    return pose


def _violations(record: dict) -> int:
    return sum(not c["ok"] for c in record.values())


def correct_slip(ep, delivered):
    """The delivery after at most one slip correction (see the module docstring); records
    ``handover.slip_correction``."""
    from contacthandover.delivery.receiver_plan import plan_delivery
    from contacthandover.sim import motion
    from contacthandover.transforms import invert

    if not (delivered.object_held and delivered.reached):
        return delivered
    world = ep.world
    before = _record(ep, delivered.T_world_obj)
    if all(c["ok"] for c in before.values()):
        return delivered
    T_obj_gripper = invert(delivered.T_world_obj) @ delivered.T_world_gripper
    plain = motion.reachability_checker(world, world.robot.T_world_base(), ep.config.motion.ik)
    reachable = _pose_reachable(ep, plain, ep.config.motion.ik)
    pose = plan_delivery(
        knowledge(ep.prepared, ep.config.contacts),
        _receiver(world, ep.position.position_world),
        T_obj_gripper,
        world.robot.gripper_opening_m(),
        reachable,
        ep.config.receiver_plan,
    )
    note = {"violated": [k for k, c in before.items() if not c["ok"]], "replanned": pose.success}
    ep.fields["handover"]["slip_correction"] = note
    if not pose.success:
        return delivered
    # move again only for a predicted improvement: a pose that breaks as many constraints as
    # the realised state (e.g. no pose meets the clearance at this handover point) would
    # only trade one violation for another, at the price of a second motion near the body
    predicted = _violations(pose.constraints)
    note["predicted_violations"] = predicted
    if predicted >= _violations(before):
        note["skipped"] = "the re-planned pose breaks as many constraints as the realised one"
        return delivered
    saved = world.save_state()
    q_goal = None
    if ep.config.receiver_plan.collision_free_pose and pose.ik_result is not None:
        q_goal = pose.ik_result.joint_positions
    again = motion.move_gripper_to(
        world, pose.T_world_gripper, config=ep.config.motion, q_goal=q_goal
    )
    note["plan"] = None if again.plan is None else again.plan.to_json()
    note["kept"] = bool(again.object_held and again.reached)
    if not note["kept"]:
        touched = again.safety is not None and not again.safety["safe"]
        world.restore_state(saved)
        if touched:  # what happened in the second motion is not undone by the restore
            merged = motion.merged_safety(delivered.safety, again.safety)
            return dataclasses.replace(delivered, safety=merged)
        return delivered
    note["orientation"] = pose.to_json()
    ep.orientation = pose
    # the safety record covers both motions: the first delivery and this correction
    return dataclasses.replace(again, safety=motion.merged_safety(delivered.safety, again.safety))


def _record(ep, T_world_obj) -> dict:
    from contacthandover.delivery.constraints import rule_for
    from contacthandover.delivery.receiver_plan import realised_constraints as record
    from contacthandover.sim.receiver_body import clearances_m

    world = ep.world
    _, body = _body(world)
    return record(
        rule_for(ep.prepared.object_name),
        T_world_obj,
        body,
        clearances_m(world),
        ep.config.receiver_plan.pose.constraints,
    )


def realised_constraints(ep) -> dict:
    """``{name: {"ok", "value", "limit"}}`` at the realised handover state: the object's
    presentation rule at its realised pose, the clearances measured by the simulator."""
    return _record(ep, ep.delivered.T_world_obj)


__all__ = [
    "delivery_ranking",
    "orient_for_receiver",
    "correct_slip",
    "realised_constraints",
    "knowledge",
]
