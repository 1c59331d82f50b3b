"""The two phases end to end: contact-guided grasping, then delivery, then the metrics.

`prepare(object, seed, config)` builds the world and runs everything the methods share
(perception, contact prediction, contact clustering, grasp prediction, occlusion);
`run_method(prepared, method)` restores the world to its state after preparation and runs
one handover with the method's config. This is the episode module the benchmark calls
(`contacthandover.evaluation.benchmark.EpisodeModule`).

A method is a config variant (`contacthandover.methods`): this module reads only config
switches (``rerank.rank_by``, ``orientation.mode``, ...), never a method's name. An episode
is a sequence of small steps (`_grasp_phase`, `_position_step`, `_orientation_step`,
`_delivery_step`, `_metrics_step`); a step that cannot go on raises `EpisodeFailed` with the
one-line reason. A new orientation mode is one entry in `ORIENTATION_STEPS`.

Methods that share the grasp phase's settings (``rerank``, ``grasp``, ``motion``) share the
executed grasp and the drive to the receiver (restored from a saved state); their results
say which method they share with.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from contacthandover import methods, receiver_steps
from contacthandover.config import PipelineConfig, config_sha256
from contacthandover.contacts.voxnet import ContactModel
from contacthandover.delivery.orientation import (
    OrientationResult,
    choose_orientation,
    random_reachable_orientation,
    to_object_frame,
)
from contacthandover.delivery.position import handover_position, load_failure
from contacthandover.errors import ContactHandoverError
from contacthandover.evaluation.attribution import failure_stage
from contacthandover.evaluation.result import EpisodeResult
from contacthandover.grasping.cluster import largest_contact_cluster
from contacthandover.grasping.grasps import contacts_on_mask
from contacthandover.grasping.rerank import (
    RANK_BY,
    RerankConfig,
    RerankResult,
    rank_from_scores,
    rerank_grasps,
)
from contacthandover.perception.tsdf import fuse_object
from contacthandover.transforms import apply

if TYPE_CHECKING:
    from contacthandover.camera_model import PinholeCamera
    from contacthandover.contacts.maps import ContactMaps
    from contacthandover.contacts.voxnet import SurfaceContacts
    from contacthandover.grasping.cluster import ContactCluster
    from contacthandover.grasping.contact_graspnet import ContactGraspNet
    from contacthandover.grasping.grasps import Grasps
    from contacthandover.human_model import HumanModel
    from contacthandover.perception.grid import ObjectGrid
    from contacthandover.sim.grasp_execution import GraspExecution
    from contacthandover.sim.motion import BaseMotion, Delivery
    from contacthandover.sim.world import HandoverWorld

log = logging.getLogger(__name__)

__all__ = ["PipelineConfig", "Prepared", "prepare", "release", "run_method", "EpisodeFailed"]


class _Timer:
    """Accumulates wall time per named stage."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def __call__(self, name: str):
        timer = self

        class _Span:
            def __enter__(self):
                self.t0 = time.perf_counter()

            def __exit__(self, *exc):
                timer.seconds[name] = timer.seconds.get(name, 0.0) + time.perf_counter() - self.t0

        return _Span()


@dataclass(frozen=True)
class CarriedGrasp:
    """The grasp phase of one grasp-phase setting, shared by the methods that have it: the
    execution, the drive to the receiver (None when the grasp failed), the saved physics
    state after it, and the first method that ran it."""

    execution: GraspExecution
    moved: BaseMotion | None
    state_id: int
    first_method: str


@dataclass
class Prepared:
    """What the methods of one (object, seed) share. Holds a live world (physics client)."""

    object_name: str
    seed: int
    config: PipelineConfig
    world: HandoverWorld
    state_id: int
    capture_cameras: tuple[PinholeCamera, ...]  # the cameras whose views the fusion was handed
    grid: ObjectGrid
    contact_prob: np.ndarray
    surface_contacts: SurfaceContacts
    cluster: ContactCluster
    grasps: Grasps  # Contact-GraspNet candidates with S >= min_score (Panda frames)
    T_world_gripper: np.ndarray  # the same grasps as Fetch gripper_link poses (M, 4, 4)
    rankings: dict[RerankConfig, RerankResult]  # by the rerank settings that produced them
    T_world_obj_rest: np.ndarray
    ground_truth: ContactMaps | None  # None without maps (YCB)
    contact_source: str
    timings_s: dict[str, float]
    out_dir: Path | None = None
    carried: dict[tuple, CarriedGrasp] = field(default_factory=dict)
    receiver_cache: dict = field(default_factory=dict)  # receiver-first steps' lazy state
    # contacts.source "ground_truth_majority": its cluster and rankings (`contact_cluster`)
    oracle: dict = field(default_factory=dict)

    def close(self) -> None:
        self.world.close()

    def contact_cluster(self, source: str = "predicted") -> ContactCluster:
        """The contact cluster of ``contacts.source``: the predicted one, or ours' cluster
        stage run on the ground-truth majority map (`contacthandover.oracles`; the predicted
        one for an object without maps, recorded by `cluster_record`)."""
        if source == "predicted":
            return self.cluster
        if "cluster" not in self.oracle:
            from contacthandover.oracles import majority_cluster

            self.oracle["cluster"] = majority_cluster(self)
        return self.oracle["cluster"] if self.oracle["cluster"] is not None else self.cluster

    def cluster_record(self, source: str = "predicted") -> dict:
        """The cluster's JSON record with its ``source`` and ``cluster_precision`` (share of
        its points within one voxel of the majority map; None without maps)."""
        from contacthandover.oracles import cluster_precision_of

        cluster = self.contact_cluster(source)
        used = source if cluster is not self.cluster else "predicted"
        key = ("precision", used)
        if key not in self.oracle:
            self.oracle[key] = cluster_precision_of(self, cluster)
        record = {**cluster.to_json(), "source": used}
        if used != source:
            record["source_fallback"] = f"no ground-truth maps for {self.object_name}"
        return {"cluster": record, "cluster_precision": self.oracle[key]}

    def ranking(self, rerank: RerankConfig, source: str = "predicted") -> RerankResult:
        """The grasp ranking under ``rerank`` (cached; the occlusion O is reused when only
        ``lam`` or ``rank_by`` differ from a ranking already computed) against the contact
        cluster of ``source``."""
        if source != "predicted" and self.contact_cluster(source) is not self.cluster:
            key = ("ranking", rerank)
            if key not in self.oracle:
                cluster = self.contact_cluster(source)
                self.oracle[key] = rerank_grasps(self.grasps, cluster, self.T_world_gripper, rerank)
            return self.oracle[key]
        if rerank not in self.rankings:
            same_rays = next(
                (
                    r
                    for cfg, r in self.rankings.items()
                    if (cfg.ray_max_m, cfg.ray_start_offset_m)
                    == (rerank.ray_max_m, rerank.ray_start_offset_m)
                ),
                None,
            )
            if same_rays is not None:
                res = rank_from_scores(same_rays.S, same_rays.O, rerank)
                if not same_rays.occlusion_defined:
                    res = dataclasses.replace(res, occlusion_defined=False)
            else:
                res = rerank_grasps(self.grasps, self.cluster, self.T_world_gripper, rerank)
            self.rankings[rerank] = res
        return self.rankings[rerank]


_MODELS: dict[Any, Any] = {}


def _contact_model(split: str) -> ContactModel:
    if ("contacts", split) not in _MODELS:
        _MODELS[("contacts", split)] = ContactModel.from_pretrained(split)
    return _MODELS[("contacts", split)]


def artifacts(config: PipelineConfig) -> dict[str, dict]:
    """The files besides the config whose content shapes the numbers: the contact model's
    checkpoint, by name and sha256. The benchmark records them in ``artifacts.json`` and
    refuses to resume a folder whose episodes came from other files under the same names."""
    import hashlib

    from contacthandover.contacts.voxnet import checkpoint_path

    path = checkpoint_path(config.contacts.model)
    digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
    return {"contact_model": {"name": config.contacts.model, "sha256": digest}}


def _grasp_net(config) -> ContactGraspNet:
    from contacthandover.grasping.contact_graspnet import ContactGraspNet

    if ("cgn", config) not in _MODELS:
        _MODELS[("cgn", config)] = ContactGraspNet.from_pretrained(config=config)
    return _MODELS[("cgn", config)]


def _ground_truth(object_name: str, config: PipelineConfig) -> ContactMaps | None:
    """The object's participant maps, or None for objects without maps (YCB tools)."""
    from contacthandover.contacts.maps import load_object_maps

    if object_name.startswith("ycb:"):
        return None
    return load_object_maps(object_name, contact_data=config.contacts.data)


def prepare(
    object_name: str, seed: int, config: PipelineConfig | None = None, out_dir: Path | None = None
) -> Prepared:
    """Build the world for (object, seed) and run the shared stages; see the module doc."""
    from contacthandover.grasping.frames import panda_to_fetch
    from contacthandover.perception.pointcloud import partial_cloud, table_workspace
    from contacthandover.sim.capture import capture_views, head_camera_view
    from contacthandover.sim.world import HandoverWorld

    config = config or PipelineConfig()
    timer = _Timer()
    rng = np.random.default_rng(seed)
    with timer("world"):
        world = HandoverWorld(object_name, seed, config=config.world)
    try:
        with timer("ground_truth"):
            gt = _ground_truth(object_name, config)
        with timer("capture"):
            capture = capture_views(world, config.capture)
        with timer("fusion"):
            grid = fuse_object(capture.views, capture.object_id, config.tsdf, rng)
        with timer("contacts"):
            model = _contact_model(config.contacts.model)
            prob = model.predict(grid)
            surface = model.surface_contacts(grid, prob, config.contacts.threshold)
        with timer("cluster"):
            cluster = largest_contact_cluster(
                surface.points_world,
                surface.normals_world,
                surface.prob_points,
                config.cluster,
                default_threshold=surface.threshold,
            )
        with timer("cloud"):
            workspace = table_workspace(world.T_world_table, world.config.table_size_m)
            head = head_camera_view(world)
            cloud = partial_cloud(head, world.obj.body, rng, workspace, config.cloud)
        with timer("grasp_net"):
            predicted = _grasp_net(config.grasp_net).predict(cloud.points_world, rng)
            # the segment filter of Contact-GraspNet's inference: contacts on the object only
            on_object = contacts_on_mask(
                predicted.contact_points_world, cloud.points_world, cloud.object_mask
            )
            grasps = predicted.subset(np.nonzero(on_object)[0]).filter(
                config.grasp_filter.min_score
            )
        with timer("rerank"):
            T_world_gripper = panda_to_fetch(grasps.T_world_grasp)
            first = rerank_grasps(grasps, cluster, T_world_gripper, config.rerank)
            rankings = {config.rerank: first}
            for rank_by in RANK_BY:  # both orders from the one occlusion computation
                other = dataclasses.replace(config.rerank, rank_by=rank_by)
                if other not in rankings:
                    res = rank_from_scores(first.S, first.O, other)
                    if not first.occlusion_defined:
                        res = dataclasses.replace(res, occlusion_defined=False)
                    rankings[other] = res
        state_id = world.save_state()
        prepared = Prepared(
            object_name=object_name,
            seed=int(seed),
            config=config,
            world=world,
            state_id=state_id,
            capture_cameras=capture.cameras,
            grid=grid,
            contact_prob=prob,
            surface_contacts=surface,
            cluster=cluster,
            grasps=grasps,
            T_world_gripper=T_world_gripper,
            rankings=rankings,
            T_world_obj_rest=world.T_world_obj(),
            ground_truth=gt,
            contact_source=gt.contact_source if gt is not None else "predicted",
            timings_s=timer.seconds,
            out_dir=Path(out_dir) if out_dir else None,
        )
        if prepared.out_dir is not None:
            from contacthandover.evaluation.episode import write_shared

            write_shared(prepared, prepared.out_dir)
    except BaseException:
        world.close()
        raise
    return prepared


def release(prepared: Prepared) -> None:
    """Free the physics client of `prepared` (the benchmark calls this after the methods)."""
    prepared.close()


def execute_grasp(
    prepared: Prepared, config: PipelineConfig | None = None, order: np.ndarray | None = None
) -> GraspExecution:
    """Execute the grasp candidates in the order of ``config.rerank`` (default: the prepared
    config; ``order`` overrides it) from the world's current state; the rng comes from the
    seed and the ranking (``rank_by``), so every caller of the same ranking executes the same
    grasps."""
    from contacthandover.sim.grasp_execution import execute_ranked_grasps

    config = config if config is not None else prepared.config
    return execute_ranked_grasps(
        prepared.world,
        prepared.T_world_gripper,
        prepared.grasps.widths_m,
        prepared.ranking(config.rerank).order if order is None else order,
        config=config.grasp,
        rng=np.random.default_rng([prepared.seed, RANK_BY.index(config.rerank.rank_by)]),
    )


def grasp_record(ranking: RerankResult, execution: GraspExecution) -> dict:
    """The JSON record of an executed grasp: S, O, C of the executed row (None if none),
    its index, success and every attempt."""
    k = execution.executed_index
    return {
        "S": None if k is None else float(ranking.S[k]),
        "O": None if k is None else float(ranking.O[k]),
        "C": None if k is None else float(ranking.C[k]),
        "executed_index": k,
        "success": bool(execution.success),
        "attempts": execution.attempts_json(),
    }


# ---------------------------------------------------------------- one episode, step by step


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
    timer: _Timer
    fields: dict[str, Any]
    ranking: RerankResult | None = None
    carried: CarriedGrasp | None = None
    human: HumanModel | None = None  # the receiver as posed in the world
    cluster_obj: np.ndarray | None = None  # the contact cluster in the object frame (K, 3)
    position: Any = None
    orientation: OrientationResult | None = None
    delivered: Delivery | None = None
    grasp_choice: dict | None = None  # the delivery-aware grasp choice's record

    @property
    def world(self) -> HandoverWorld:
        return self.prepared.world


def _grasp_phase_key(cfg: PipelineConfig) -> tuple:
    """What the grasp and the drive depend on: methods with equal keys share them."""
    choice = cfg.receiver_plan.grasp
    return (
        cfg.rerank,
        cfg.grasp,
        cfg.motion,
        choice if choice.delivery_aware else None,
        cfg.contacts.source,
    )


def _grasp_phase(ep: Episode) -> None:
    """Phase 1: execute the ranked grasps, then drive to the receiver (or restore both from
    an earlier method with the same grasp-phase settings)."""
    from contacthandover.sim import motion

    prepared, cfg = ep.prepared, ep.config
    ep.ranking = prepared.ranking(cfg.rerank, cfg.contacts.source)
    if len(prepared.grasps) == 0:
        ep.fields["grasp"] = {"S": None, "O": None, "C": None, "success": False, "attempts": []}
        raise EpisodeFailed(f"no grasp with S >= {cfg.grasp_filter.min_score}")
    if cfg.receiver_plan.grasp.delivery_aware:
        with ep.timer("grasp_choice"):
            ep.ranking, ep.grasp_choice = receiver_steps.delivery_ranking(ep)
    key = _grasp_phase_key(cfg)
    carried = prepared.carried.get(key)
    if carried is None and ep.grasp_choice is not None:
        carried = receiver_steps.same_execution(prepared, key, ep.ranking.order)
    if carried is None:
        with ep.timer("grasp_execution"):
            execution = execute_grasp(prepared, cfg, ep.ranking.order)
        moved = None
        if execution.success:
            with ep.timer("base_motion"):
                target = motion.delivery_base_pose(ep.world, cfg.motion.distance_to_human_m)
                moved = motion.drive_to_delivery(ep.world, target, cfg.motion)
        carried = CarriedGrasp(execution, moved, ep.world.save_state(), ep.method)
        prepared.carried[key] = carried
    else:
        ep.world.restore_state(carried.state_id)
    ep.carried = carried
    ep.fields["grasp"] = {
        "ranking": cfg.rerank.rank_by,
        **grasp_record(ep.ranking, carried.execution),
        "shared_with": None if carried.first_method == ep.method else carried.first_method,
        **({"choice": ep.grasp_choice} if ep.grasp_choice is not None else {}),
    }
    if not carried.execution.success:
        raise EpisodeFailed(f"grasp failed: {carried.execution.failure}")
    cluster = prepared.contact_cluster(cfg.contacts.source)
    ep.cluster_obj = to_object_frame(prepared.T_world_obj_rest, cluster.points_world)
    ep.human = ep.world.human_model()
    if not carried.moved.object_held:
        raise EpisodeFailed("object dropped while driving to the receiver")


def _position_step(ep: Episode) -> None:
    """The ergonomic handover point (every method hands over there)."""
    with ep.timer("position"):
        ep.position = handover_position(ep.human, float(ep.world.obj.mass_kg), ep.config.position)
    ep.fields["handover"] = {"alpha": ep.config.position.alpha, **ep.position.to_json()}


def _receiver_load_step(ep: Episode) -> None:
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
    """A ceiling: the reachable candidate the metric scores best (`contacthandover.oracles`);
    candidates ordered by the majority map's eye distance (the cluster's without maps)."""
    from contacthandover.oracles import majority_points_obj, oracle_orientation_in_world

    points = majority_points_obj(ep.prepared)
    if len(points) == 0:
        points = ep.cluster_obj
    out = oracle_orientation_in_world(
        ep.prepared,
        ep.position.position_world,
        ep.carried.execution.T_obj_gripper,
        points,
        reachable,
        ep.carried.moved.T_world_base,
        ep.config,
    )
    ep.fields["handover"]["orientation_oracle"] = out.to_json()["oracle"]
    return out.result


# orientation.mode -> how the delivery orientation is chosen; None: keep the post-grasp pose
ORIENTATION_STEPS: dict[str, Callable[[Episode, Any], OrientationResult] | None] = {
    "contacts": _orient_contacts,
    "random": _orient_random,
    "keep": None,
    "receiver": receiver_steps.orient_for_receiver,
    "oracle": _orient_oracle,
}


def _orientation_step(ep: Episode) -> None:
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


def _delivery_step(ep: Episode) -> None:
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
    ep.fields["robot_T_world_base_at_handover"] = world.fetch.T_world_base().tolist()
    ep.fields["T_world_obj_at_handover"] = delivered.T_world_obj.tolist()
    if not delivered.object_held:
        raise EpisodeFailed("object dropped during the arm motion")
    if not delivered.reached:
        raise EpisodeFailed(f"handover pose not reached: {delivered.failure}")
    if not delivered.safety["safe"]:
        ep.fields["failure_stage"] = "safety"
        raise EpisodeFailed("unsafe: the robot or the object touched the receiver")


def _metrics_step(ep: Episode) -> None:
    """Visibility, reachability and success at the realised handover state; pictures."""
    with ep.timer("metrics"):
        scores = score_episode(
            ep.prepared, ep.delivered.T_world_obj, ep.delivered.T_world_gripper, ep.config
        )
    ep.fields.update(scores)
    if ep.prepared.out_dir is not None and ep.config.save_pictures:
        with ep.timer("pictures"):
            save_pictures(ep.prepared, ep.method, ep.delivered.T_world_obj)


# the steps of one episode, in order; each may raise EpisodeFailed
EPISODE_STEPS: tuple[Callable[[Episode], None], ...] = (
    _grasp_phase,
    _position_step,
    _receiver_load_step,
    _orientation_step,
    _delivery_step,
    _metrics_step,
)


def run_method(prepared: Prepared, method: str) -> EpisodeResult:
    """One handover with `method` (its config: the registry's variant of the prepared
    config) from the shared state; returns the episode result (``.to_json()``: result.json)."""
    entry = methods.get(method)
    cfg = entry.config(prepared.config)
    t_start = time.perf_counter()
    prepared.world.restore_state(prepared.state_id)
    ep = Episode(
        prepared=prepared,
        method=method,
        config=cfg,
        rng=np.random.default_rng([prepared.seed, methods.stream_index(method)]),
        timer=_Timer(),
        fields={
            "object": prepared.object_name,
            "seed": prepared.seed,
            "method": method,
            "contact_source": prepared.contact_source,
            **prepared.cluster_record(cfg.contacts.source),
            "config_sha256": config_sha256(cfg),
            "receiver": prepared.world.human.record(),
            "ground_truth_maps": (
                prepared.ground_truth.ground_truth_record()
                if prepared.ground_truth is not None
                else None
            ),
        },
    )
    try:
        for step in EPISODE_STEPS:
            step(ep)
    except ContactHandoverError as exc:
        if not isinstance(exc, EpisodeFailed):
            name, seed = prepared.object_name, prepared.seed
            log.warning("%s seed %d %s failed: %s", name, seed, method, exc)
        ep.fields.update(visibility=0.0, reachability=0.0, success=False, failure=str(exc))
    ep.timer.seconds["total"] = time.perf_counter() - t_start
    ep.fields["timings_s"] = {
        **{f"shared_{k}": v for k, v in prepared.timings_s.items()},
        **ep.timer.seconds,
    }
    ep.fields["failure_stage"] = failure_stage(ep.fields)
    result = EpisodeResult(**ep.fields)
    if prepared.out_dir is not None:
        from contacthandover.evaluation.episode import write_method

        write_method(prepared, method, result, prepared.out_dir, ep.ranking)
    return result


def score_episode(
    prepared: Prepared,
    T_world_obj: np.ndarray,
    T_world_gripper: np.ndarray,
    config: PipelineConfig | None = None,
) -> dict:
    """Visibility, reachability and success at the realised handover state, against the
    ground-truth maps (or, without maps, the predicted contact cluster, labelled so): the
    strict reading at the top level, both readings in ``metric_readings`` and the loss
    breakdown (`score_view` on the eye view rendered now); ``config.visibility`` (default:
    the prepared config's) holds the tolerances."""
    world = prepared.world
    view = world.render(world.eye_camera(target_world=T_world_obj[:3, 3]))
    return score_view(prepared, view, T_world_obj, T_world_gripper, config)


def score_view(
    prepared: Prepared,
    view,
    T_world_obj: np.ndarray,
    T_world_gripper: np.ndarray,
    config: PipelineConfig | None = None,
    contact_voxels=None,
) -> dict:
    """The metric on an eye ``view`` of a state with the object at ``T_world_obj`` and the
    gripper at ``T_world_gripper`` (4, 4, world), the fingers as they are now: the strict
    scores at the top level (``visibility``, ``reachability``, ``success``, per map),
    ``metric_readings`` {"strict", "lenient"}, ``visibility_loss``, ``reachability_loss``,
    ``scored_against``. ``contact_voxels``: the ground truth's `ContactVoxels` when the
    caller scores many states. The final state and the orientation oracle's candidates are
    scored by this one function."""
    from contacthandover.evaluation.metrics import readings_of_points, score_readings
    from contacthandover.robot.gripper import pose_closing_volumes, pose_gripper_boxes

    vis_config = (config if config is not None else prepared.config).visibility
    world = prepared.world
    human = world.human_model()
    width = world.fetch.gripper_opening_m()
    T_world_gripper = np.asarray(T_world_gripper, float)
    gripper_points = pose_gripper_boxes(T_world_gripper[None], [width]).surface_points(0)
    closing = pose_closing_volumes(T_world_gripper[None], [width]).world_boxes(0)
    gt = prepared.ground_truth
    if gt is not None:
        readings = score_readings(
            gt.labels if contact_voxels is None else contact_voxels,
            gt.frame,
            T_world_obj,
            view,
            world.obj.body,
            human,
            gripper_points,
            closing,
            vis_config,
            gripper_origin_world=T_world_gripper[:3, 3],
        )
        against = gt.contact_source
    else:
        # no ground truth: the predicted cluster, carried from the rest pose to the handover
        points_obj = to_object_frame(prepared.T_world_obj_rest, prepared.cluster.points_world)
        readings = readings_of_points(
            apply(T_world_obj, points_obj),
            np.zeros(0, np.int64),
            view,
            world.obj.body,
            prepared.grid.voxel_size_m,
            human,
            gripper_points,
            closing,
            vis_config,
            gripper_origin_world=T_world_gripper[:3, 3],
        )
        against = "predicted_cluster"
    return {
        **readings.strict.to_json(),
        "metric_readings": readings.readings_json(),
        "visibility_loss": readings.visibility_loss,
        "reachability_loss": readings.reachability_loss,
        "scored_against": against,
    }


def _picture_contacts_world(prepared: Prepared, T_world_obj: np.ndarray) -> np.ndarray:
    """Contacts to draw at handover: the ground-truth majority-vote map (voxels marked by at
    least half of the participants), else the predicted cluster; world frame."""
    gt = prepared.ground_truth
    if gt is not None:
        from contacthandover.evaluation.pictures import ground_truth_frequency_world

        pts, freq = ground_truth_frequency_world(gt, T_world_obj)
        return pts[freq >= 0.5]
    points_obj = to_object_frame(prepared.T_world_obj_rest, prepared.cluster.points_world)
    return apply(T_world_obj, points_obj)


def save_pictures(prepared: Prepared, method: str, T_world_obj: np.ndarray) -> dict[str, str]:
    """PNGs of the current (handover) state: third-person view, receiver-eye view, and the
    eye view with the contacts drawn green (seen), red (hidden), blue (inside the gripper)."""
    from PIL import Image

    from contacthandover.evaluation.metrics import inside_any_box, visible_mask
    from contacthandover.evaluation.pictures import eye_contacts_image
    from contacthandover.robot.gripper import pose_closing_volumes
    from contacthandover.sim.scene import third_person_camera

    world = prepared.world
    out = prepared.out_dir
    out.mkdir(parents=True, exist_ok=True)
    eye = world.render(world.eye_camera(target_world=T_world_obj[:3, 3], width=640, height=480))
    third = world.render(third_person_camera(world))
    points = _picture_contacts_world(prepared, T_world_obj)
    T_g = world.fetch.T_world_gripper()
    closing = pose_closing_volumes(T_g[None], [world.fetch.gripper_opening_m()]).world_boxes(0)
    voxel = (
        prepared.ground_truth.frame.voxel_size_m
        if prepared.ground_truth is not None
        else prepared.grid.voxel_size_m
    )
    seen = visible_mask(points, eye, world.obj.body, voxel, closing)
    in_gripper = inside_any_box(points, closing) if len(points) else np.zeros(0, bool)
    images = {
        "third_person": third.rgb,
        "eye_view": eye.rgb,
        "eye_contacts": eye_contacts_image(eye, points, seen, in_gripper, radius_px=2),
    }
    paths = {}
    for name, rgb in images.items():
        path = out / f"{method}_{name}.png"
        Image.fromarray(np.asarray(rgb)[..., :3]).save(path)
        paths[name] = str(path)
    return paths
