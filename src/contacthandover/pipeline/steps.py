"""The steps of one episode, in order: the grasp phase (execute the ranked grasps, drive to
the receiver; each candidate and drive once per (object, seed): `grasp_cache`), the
handover position, the receiver's load, the orientation (one function per
``orientation.mode`` in `ORIENTATION_STEPS`), the delivery and the metrics. Each step reads
and extends the `Episode`; a step that cannot go on raises `EpisodeFailed` with the one-line
reason."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

import contacthandover.pipeline.grasp_cache as grasp_cache
import contacthandover.pipeline.receiver_steps as receiver_steps
from contacthandover.config import PipelineConfig
from contacthandover.delivery.orientation import (
    OrientationResult,
    choose_orientation,
    random_reachable_orientation,
    to_object_frame,
)
from contacthandover.delivery.position import handover_position, load_failure
from contacthandover.errors import ContactHandoverError
from contacthandover.grasping.rerank import RANK_BY, RerankResult
from contacthandover.pipeline.pictures import save_pictures
from contacthandover.pipeline.prepared import CarriedGrasp, Prepared, StageTimer, share_once
from contacthandover.pipeline.scoring import score_episode

if TYPE_CHECKING:
    from contacthandover.grasping.grasps import Grasps
    from contacthandover.human_model import HumanModel
    from contacthandover.sim.grasp_execution import GraspExecution
    from contacthandover.sim.motion import Delivery
    from contacthandover.sim.world import HandoverWorld


class EpisodeFailed(ContactHandoverError):
    """A step of the episode cannot go on; the message is the episode's ``failure``."""


@dataclass
class Episode:
    """The state one `run_method` call passes from step to step. ``fields`` collects the
    `EpisodeResult` fields as the steps produce them; the result is built once from it."""

    prepared: Prepared
    method: str
    config: PipelineConfig
    rng: np.random.Generator
    timer: StageTimer
    fields: dict[str, Any]
    ranking: RerankResult | None = None
    carried: CarriedGrasp | None = None
    human: HumanModel | None = None  # the receiver as posed in the world
    cluster_obj: np.ndarray | None = None  # the contact cluster in the object frame (K, 3)
    position: Any = None
    orientation: OrientationResult | None = None
    delivered: Delivery | None = None
    grasp_choice: dict | None = None  # the delivery-aware grasp choice's record
    take: Any = None  # the take step's (hand poses, executed participants, outcomes)

    @property
    def world(self) -> HandoverWorld:
        return self.prepared.world


def execute_grasp(
    prepared: Prepared, config: PipelineConfig | None = None, order: np.ndarray | None = None
) -> GraspExecution:
    """Execute the grasp candidates in the order of ``config.rerank`` (default: the prepared
    config; ``order`` overrides it) from the world's current state; the rng comes from the
    seed and the ranking (``rank_by``), so every caller of the same ranking executes the same
    grasps. Candidates the kinematic checks reject are recorded and skipped before any
    physics step (`sim.grasp_execution`)."""
    from contacthandover.sim.grasp_execution import execute_ranked_grasps

    config = config if config is not None else prepared.config
    return execute_ranked_grasps(
        prepared.world,
        prepared.T_world_gripper,
        prepared.grasps.widths_m,
        prepared.ranking(config.rerank, config.contacts).order if order is None else order,
        config=config.grasp,
        rng=np.random.default_rng([prepared.seed, RANK_BY.index(config.rerank.rank_by)]),
    )


def grasp_record(
    ranking: RerankResult, execution: GraspExecution, grasps: Grasps | None = None
) -> dict:
    """The JSON record of an executed grasp: S, O, C of the executed row (None if none),
    its index, success, every attempt (kinematic skips included, each with its ``stage``),
    the count of physics attempts, the failure summary, the execution's timings and, with
    `grasps`, the number of candidates and how they were selected (thresholds, passes,
    view: `grasping.grasps.select_candidates`)."""
    k = execution.executed_index
    attempts = execution.attempts_json()
    record = {
        "S": None if k is None else float(ranking.S[k]),
        "O": None if k is None else float(ranking.O[k]),
        "C": None if k is None else float(ranking.C[k]),
        "executed_index": k,
        "success": bool(execution.success),
        "attempts": attempts,
        "physics_attempts": sum(a.get("stage", "physics") == "physics" for a in attempts),
        "failure": execution.failure,
        "timings_s": dict(execution.timings_s),
    }
    if grasps is not None:
        record["candidates"] = len(grasps)
        record["selection"] = dict(grasps.selection)
    return record


def grasp_phase(ep: Episode) -> None:
    """Phase 1: execute the ranked grasps, then drive to the receiver. Each candidate is
    executed at most once per (object, seed) and each drive once per held candidate
    (`grasp_cache`); the episode then goes on in a fresh world made from the snapshot after
    the drive, so its record does not depend on the methods run before it."""
    prepared, cfg = ep.prepared, ep.config
    ep.ranking = prepared.ranking(cfg.rerank, cfg.contacts)
    if len(prepared.grasps) == 0:
        ep.fields["grasp"] = {
            "S": None,
            "O": None,
            "C": None,
            "success": False,
            "attempts": [],
            "candidates": 0,
            "selection": dict(prepared.grasps.selection),
        }
        raise EpisodeFailed(f"no grasp with S >= {cfg.grasp_filter.min_score}")
    if cfg.receiver_plan.grasp.delivery_aware:
        with ep.timer("grasp_choice"):
            ep.ranking, ep.grasp_choice = receiver_steps.delivery_ranking(ep)
    key = ("grasp phase", tuple(int(i) for i in ep.ranking.order), cfg.grasp, cfg.motion)
    carried = prepared.carried.get(key)
    if carried is None:
        with ep.timer("grasp_execution"):
            execution = grasp_cache.execute(prepared, cfg.grasp, ep.ranking.order)
        moved, state = None, None
        if execution.success:
            with ep.timer("base_motion"):
                moved, state = grasp_cache.drive(prepared, cfg, execution.executed_index)
        carried = CarriedGrasp(execution, moved, state, ep.method)
        prepared.carried[key] = carried
    ep.carried = carried
    ep.fields["grasp"] = {
        "ranking": cfg.rerank.rank_by,
        **grasp_record(ep.ranking, carried.execution, prepared.grasps),
        "shared_with": None if carried.first_method == ep.method else carried.first_method,
        **({"choice": ep.grasp_choice} if ep.grasp_choice is not None else {}),
    }
    if not carried.execution.success:
        raise EpisodeFailed(f"grasp failed: {carried.execution.failure}")
    with ep.timer("world"):
        prepared.use_world(carried.state_id)
    cluster = prepared.contact_cluster(cfg.contacts)
    ep.cluster_obj = to_object_frame(prepared.T_world_obj_rest, cluster.points_world)
    ep.human = ep.world.human_model()
    if not carried.moved.object_held:
        raise EpisodeFailed("object dropped while driving to the receiver")


def position_step(ep: Episode) -> None:
    """The ergonomic handover point (every method hands over there)."""
    with ep.timer("position"):
        ep.position = handover_position(ep.human, float(ep.world.obj.mass_kg), ep.config.position)
    ep.fields["handover"] = {"alpha": ep.config.position.alpha, **ep.position.to_json()}


def receiver_load_step(ep: Episode) -> None:
    """A load the receiver cannot hold at the handover point is a recorded failure."""
    too_heavy = load_failure(ep.position, ep.human)
    if too_heavy is not None:
        ep.fields["failure_stage"] = "receiver"
        raise EpisodeFailed(too_heavy)


def _orient_contacts(ep: Episode, reachable) -> OrientationResult:
    return choose_orientation(
        ep.position.position_world,
        ep.carried.execution.T_obj_gripper,
        ep.cluster_obj,
        ep.human.eye_world,
        reachable,
        ep.config.orientation,
    )


def _orient_random(ep: Episode, reachable) -> OrientationResult:
    return random_reachable_orientation(
        ep.position.position_world,
        ep.carried.execution.T_obj_gripper,
        reachable,
        ep.rng,
        ep.config.orientation,
        cluster_points_obj=ep.cluster_obj,
        eye_world=ep.human.eye_world,
    )


def _orient_oracle(ep: Episode, reachable) -> OrientationResult:
    """A ceiling: the reachable candidate the metric scores best (`oracle_steps`);
    candidates ordered by the majority map's eye distance (the cluster's without maps).
    ``reachable`` (the episode world's checker) is not used: the search asks a checker of
    its scratch world, in the same state."""
    from contacthandover.pipeline.oracle_contacts import majority_points_obj

    points = majority_points_obj(ep.prepared)
    if len(points) == 0:
        points = ep.cluster_obj
    args = (
        ep.position.position_world,
        ep.carried.execution.T_obj_gripper,
        points,
        ep.carried.moved.T_world_base,
    )
    out, shared_with = share_once(
        ep.prepared.variants,
        _oracle_key(ep, args),
        ep.method,
        lambda: _oracle_in_scratch_world(ep, args),
    )
    ep.fields["handover"]["orientation_oracle"] = {
        **out.to_json()["oracle"],
        "shared_with": shared_with,
    }
    return out.result


def _oracle_in_scratch_world(ep: Episode, args: tuple):
    """The orientation oracle run in a fresh world made from a snapshot of the episode's (its
    staging and IK resets would otherwise stay in the episode client's history, and the arm
    motion after them stepped centimetres apart from the same state reached without them):
    the episode world is only read, so an episode that reuses another's answer goes on
    exactly as one that computed it."""
    from contacthandover.pipeline.oracle_steps import oracle_orientation_in_world
    from contacthandover.sim import motion
    from contacthandover.sim.world import HandoverWorld

    prepared = ep.prepared
    episode_world = prepared.world
    scratch = HandoverWorld.from_snapshot(episode_world.snapshot())
    try:
        prepared.world = scratch
        reachable = motion.reachability_checker(scratch, args[3])
        return oracle_orientation_in_world(prepared, *args[:3], reachable, args[3], ep.config)
    finally:
        prepared.world = episode_world
        scratch.close()


def _oracle_key(ep: Episode, args: tuple) -> tuple:
    """What the orientation oracle's answer is a function of, within one task: the world's
    state (`HandoverWorld.state_digest`: the carried arm, base and object, which the
    reachability checker starts from), its array inputs (exact bytes), and the settings it
    reads (``orientation`` and ``visibility``; the ground truth is the task's). Methods whose
    carried states and inputs agree (``oracle`` and ``oracle-orientation`` after the same
    grasp) share one search: its answer is what each would compute (pure state)."""
    arrays = tuple(np.ascontiguousarray(a, np.float64).tobytes() for a in args)
    return (
        "orientation oracle",
        ep.world.state_digest(),
        arrays,
        repr(ep.config.orientation),
        repr(ep.config.visibility),
    )


# orientation.mode -> how the delivery orientation is chosen; None: keep the post-grasp pose
ORIENTATION_STEPS: dict[str, Callable[[Episode, Any], OrientationResult] | None] = {
    "contacts": _orient_contacts,
    "random": _orient_random,
    "keep": None,
    "receiver": receiver_steps.orient_for_receiver,
    "oracle": _orient_oracle,
}


def orientation_step(ep: Episode) -> None:
    """The delivery orientation of ``orientation.mode`` (none for "keep")."""
    from contacthandover.sim import motion

    mode = ep.config.orientation.mode
    choose = ORIENTATION_STEPS[mode]
    if choose is None:
        return
    reachable = motion.reachability_checker(ep.world, ep.carried.moved.T_world_base)
    with ep.timer("orientation"):
        ep.orientation = orientation = choose(ep, reachable)
    handover = ep.fields["handover"]
    handover["orientation"] = orientation.to_json()
    handover["orientation_candidates"] = int(sum(orientation.n_candidates.values()))
    handover["orientation_reachable"] = int(orientation.n_reachable_tested)
    if not orientation.success:
        raise EpisodeFailed(f"no reachable orientation: {orientation.failure}")


def delivery_step(ep: Episode) -> None:
    """Move the object to the handover pose (or keep the post-grasp pose) with physics on."""
    from contacthandover.sim import motion

    world = ep.world
    with ep.timer("arm_motion"):
        moved = ep.carried.moved
        if ep.orientation is None:
            delivered = motion.keep_post_grasp_pose(world, config=ep.config.motion, base=moved)
        else:
            delivered = motion.move_gripper_to(
                world,
                ep.orientation.T_world_gripper,
                config=ep.config.motion,
                base=moved,
                q_goal=receiver_steps.goal_configuration(ep)
                if ep.config.orientation.mode == "receiver"
                else None,
            )
            if ep.config.orientation.mode == "receiver" and ep.config.receiver_plan.correct_slip:
                delivered = receiver_steps.correct_slip(ep, delivered)
    ep.delivered = delivered
    ep.fields["constraints"] = receiver_steps.realised_constraints(ep)
    ep.fields["safety"] = delivered.safety
    ep.fields["plan"] = None if delivered.plan is None else delivered.plan.to_json()
    if delivered.failure_stage == "planning":
        ep.fields["failure_stage"] = "planning"
        raise EpisodeFailed(delivered.failure)
    ep.fields["handover"]["T_world_gripper"] = delivered.T_world_gripper.tolist()
    ep.fields["robot_T_world_base_at_handover"] = world.robot.T_world_base().tolist()
    ep.fields["T_world_obj_at_handover"] = delivered.T_world_obj.tolist()
    if not delivered.object_held:
        raise EpisodeFailed("object dropped during the arm motion")
    if not delivered.reached:
        raise EpisodeFailed(f"handover pose not reached: {delivered.failure}")
    if not delivered.safety["safe"]:
        ep.fields["failure_stage"] = "safety"
        raise EpisodeFailed("unsafe: the robot or the object touched the receiver")


def metrics_step(ep: Episode) -> None:
    """Visibility, reachability and success at the realised handover state; pictures."""
    with ep.timer("metrics"):
        scores = score_episode(
            ep.prepared, ep.delivered.T_world_obj, ep.delivered.T_world_gripper, ep.config
        )
    ep.fields.update(scores)
    if ep.prepared.out_dir is not None and ep.config.save_pictures:
        with ep.timer("pictures"):
            save_pictures(ep.prepared, ep.method, ep.delivered.T_world_obj)
