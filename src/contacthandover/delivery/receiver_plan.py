"""The receiver-first delivery plan (ours+), assembled from what the robot knows.

Glue between perception's outputs and the pure delivery scorers, so that the pipeline only
passes arrays and callables:

- `object_knowledge`: the fused object estimate as a mesh, the predicted contact cluster
  (points + normals) and the object's presentation rule, all in the object (mesh) frame, from
  the rest pose -- built once per (object, seed);
- `plan_delivery`: the delivery-pose search for one executed (or predicted) grasp;
- `choose_grasp`: the delivery-aware order of the re-ranked grasps (`grasp_choice`), each
  grasp's ``T_obj_gripper`` predicted from its pose relative to the object at rest;
- `realised_constraints`: the constraint record of the realised handover state, with the
  clearances measured by the simulator (exact geometry) when given.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from contacthandover.delivery import constraints as cons
from contacthandover.delivery.delivery_pose import (
    DeliveryPose,
    DeliveryPoseConfig,
    DeliveryProblem,
    search_delivery_pose,
)
from contacthandover.delivery.grasp_choice import (
    GraspChoice,
    GraspChoiceConfig,
    delivery_aware_order,
)
from contacthandover.delivery.orientation import ReachabilityCache, to_object_frame
from contacthandover.delivery.receiver_view import (
    ObjectRays,
    ViewConfig,
    build_held_scene,
    object_estimate_in_object_frame,
)
from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel
from contacthandover.transforms import invert


@dataclass(frozen=True)
class ReceiverPlanConfig:
    """ours+ settings: the predicted view, the pose search, the grasp choice, and whether to
    correct once for the object's slip in the hand (``correct_slip``)."""

    view: ViewConfig = field(default_factory=ViewConfig)
    pose: DeliveryPoseConfig = field(default_factory=DeliveryPoseConfig)
    grasp: GraspChoiceConfig = field(default_factory=GraspChoiceConfig)
    # after the arm motion, re-plan once from the realised in-hand pose when the object has
    # slipped in the hand far enough to break a constraint (the realised state is measured)
    correct_slip: bool = True
    # the pose search accepts a pose only with an arm configuration free of collisions (the
    # receiver's body, the chair, the table) with the object in hand, as the planner checks
    # it; a colliding one falls through to the next candidate instead of failing the plan
    collision_free_pose: bool = True


@dataclass(frozen=True)
class ObjectKnowledge:
    """The object as the robot knows it, object frame (``weights``: the cluster points'
    predicted contact probabilities): ``object_rays`` (the object estimate's
    shared ray caster, `receiver_view.ObjectRays`), the cluster
    ``points_obj`` / ``normals_obj`` (P, 3), ``voxel_size_m`` and the presentation ``rule``;
    ``gripper``: the boxes of the gripper that holds it (`robot.gripper.GripperGeometry`,
    None: the Fetch's)."""

    object_rays: ObjectRays
    points_obj: np.ndarray
    normals_obj: np.ndarray
    weights: np.ndarray
    voxel_size_m: float
    rule: cons.PresentationRule
    gripper: Any = None


@dataclass(frozen=True)
class Receiver:
    """Where and to whom: the handover ``point_world`` (3,), the object ``anchor_obj`` (3,)
    put there, the `HumanModel` (its eye and shoulder) and its `ReceiverBody`."""

    point_world: np.ndarray
    anchor_obj: np.ndarray
    human: HumanModel
    body: cons.ReceiverBody | None


def object_knowledge(
    object_name: str, grid, cluster, T_world_obj_rest: np.ndarray, gripper=None
) -> ObjectKnowledge:
    """`ObjectKnowledge` from the fused grid (`ObjectGrid`), the contact cluster
    (`ContactCluster`, world frame at rest), the rest pose ``T_world_obj_rest`` (4, 4) and
    the robot's gripper geometry (None: the Fetch's). `InputError` when the cluster is empty
    (nothing to show the receiver)."""
    pts = np.asarray(cluster.points_world, float).reshape(-1, 3)
    if len(pts) == 0:
        raise InputError("no predicted contact cluster: ours+ has nothing to show the receiver")
    T_obj_world = invert(np.asarray(T_world_obj_rest, float))
    normals = np.asarray(cluster.normals_world, float).reshape(-1, 3) @ T_obj_world[:3, :3].T
    return ObjectKnowledge(
        ObjectRays(object_estimate_in_object_frame(grid, T_world_obj_rest)),
        to_object_frame(T_world_obj_rest, pts),
        normals,
        np.asarray(cluster.probabilities, float).reshape(-1),
        float(grid.frame.voxel_size_m),
        cons.rule_for(object_name),
        gripper,
    )


def held_scene(
    knowledge: ObjectKnowledge, T_obj_gripper: np.ndarray, width_m: float, view: ViewConfig
):
    """The receiver-view scene (`receiver_view.build_held_scene`) of the estimated object held
    by grasp ``T_obj_gripper`` (4, 4) at opening ``width_m``."""
    return build_held_scene(
        knowledge.object_rays,
        knowledge.points_obj,
        knowledge.normals_obj,
        T_obj_gripper,
        width_m,
        knowledge.voxel_size_m,
        view,
        knowledge.weights,
        knowledge.gripper,
    )


def problem_for(
    knowledge: ObjectKnowledge,
    receiver: Receiver,
    T_obj_gripper: np.ndarray,
    width_m: float,
    config: ReceiverPlanConfig = ReceiverPlanConfig(),
) -> DeliveryProblem:
    """The `DeliveryProblem` of one grasp ``T_obj_gripper`` (4, 4) at opening ``width_m``."""
    return DeliveryProblem(
        held_scene(knowledge, T_obj_gripper, width_m, config.view),
        knowledge.rule,
        np.asarray(receiver.point_world, float),
        np.asarray(receiver.anchor_obj, float),
        np.asarray(receiver.human.eye_world, float),
        receiver.human,
        receiver.body,
    )


def plan_delivery(
    knowledge: ObjectKnowledge,
    receiver: Receiver,
    T_obj_gripper: np.ndarray,
    width_m: float,
    reachable: ReachabilityCache | Callable[[np.ndarray], Any],
    config: ReceiverPlanConfig = ReceiverPlanConfig(),
    refine: bool = True,
) -> DeliveryPose:
    """The delivery pose for the held grasp (see `delivery_pose.search_delivery_pose`)."""
    problem = problem_for(knowledge, receiver, T_obj_gripper, width_m, config)
    return search_delivery_pose(problem, T_obj_gripper, reachable, config.pose, refine=refine)


def delivery_value(pose: DeliveryPose) -> float | None:
    """A grasp's delivery value from its best pose: ``min(vis, reach)`` plus the soft score's
    share (the ranking key + 0.5), minus 1 when the constraints cannot be met; None when no
    pose is IK-feasible."""
    if not pose.success:
        return None
    key = pose.key if pose.key is not None else pose.margin
    return float(key) + 0.5 - (0.0 if pose.constraints_met else 1.0)


def choose_grasp(
    knowledge: ObjectKnowledge,
    receiver: Receiver,
    T_world_obj_rest: np.ndarray,
    T_world_gripper: np.ndarray,
    widths_m: np.ndarray,
    ranked_order,
    S: np.ndarray,
    reachable: ReachabilityCache | Callable[[np.ndarray], Any],
    config: ReceiverPlanConfig = ReceiverPlanConfig(),
    take_value: Callable[[DeliveryPose, float], tuple[float, dict]] | None = None,
) -> GraspChoice:
    """The delivery-aware execution order of the grasps ``T_world_gripper`` (M, 4, 4, at the
    rest pose) with openings ``widths_m`` (M,), from their re-ranked order and confidences S.
    ``take_value(pose, width_m) -> (value in [0, 1], record)``: the predicted take at a
    grasp's delivery pose, added ``config.grasp.weight_take`` times to its delivery value when
    ``config.grasp.take_aware`` (`InputError` when that is set and no ``take_value`` given)."""
    if config.grasp.take_aware and take_value is None:
        raise InputError("grasp choice take_aware needs a take_value (the predicted take)")
    T_obj_world = invert(np.asarray(T_world_obj_rest, float))
    T_all = np.asarray(T_world_gripper, float)
    widths = np.asarray(widths_m, float).reshape(-1)
    poses: dict[int, DeliveryPose] = {}

    screening = replace(
        config,
        pose=replace(config.pose, max_ik_calls=config.grasp.max_ik_calls, widen_step_deg=None),
    )

    def value(i: int) -> float | None:
        pose = plan_delivery(
            knowledge,
            receiver,
            T_obj_world @ T_all[i],
            float(widths[i]),
            reachable,
            screening,
            refine=False,
        )
        poses[i] = pose
        v = delivery_value(pose)
        if v is None or not config.grasp.take_aware:
            return v
        takes[i] = take_value(pose, float(widths[i]))
        return v + config.grasp.weight_take * float(takes[i][0])

    takes: dict[int, tuple[float, dict]] = {}
    choice = delivery_aware_order(ranked_order, S, value, config.grasp)
    for rec in choice.evaluated:
        p = poses.get(rec["index"])
        if p is not None:
            rec.update(visibility=p.visibility, reachability=p.reachability, ik_calls=p.n_ik_calls)
        if rec["index"] in takes:
            rec.update(take=takes[rec["index"]][0], take_pose=takes[rec["index"]][1])
    return choice


def realised_constraints(
    rule: cons.PresentationRule,
    T_world_obj: np.ndarray,
    body: cons.ReceiverBody | None,
    measured_clearance_m: dict[str, float] | None = None,
    config: cons.ConstraintConfig | None = None,
) -> dict:
    """``{name: {"ok", "value", "limit"}}`` of the realised handover: the orientation rules at
    the realised ``T_world_obj`` and, from ``measured_clearance_m`` (``{"object": m,
    "gripper": m}``, the simulator's closest distances to the receiver's body), the
    clearances."""
    config = config or cons.ConstraintConfig()
    empty = np.zeros((0, 3))
    out = cons.record(cons.evaluate(rule, T_world_obj, empty, empty, body, config))
    for part, dist in (measured_clearance_m or {}).items():
        out[f"{part}_clearance"] = {
            "ok": bool(dist >= config.clearance_min_m),
            "value": float(dist),
            "limit": float(config.clearance_min_m),
        }
    return out


__all__ = [
    "ReceiverPlanConfig",
    "ObjectKnowledge",
    "Receiver",
    "object_knowledge",
    "problem_for",
    "plan_delivery",
    "delivery_value",
    "choose_grasp",
    "realised_constraints",
]
