"""The two phases end to end: contact-guided grasping, then delivery, then the metrics.

`prepare(object, seed)` builds the world and runs everything the methods share (perception,
contact prediction, contact clustering, grasp prediction, occlusion); `run_method(prepared,
method)` restores the world to its state after preparation and runs one handover. This is the
episode module the benchmark calls (`contacthandover.evaluation.benchmark.EpisodeModule`).

Methods (the paper's Table I), each a `MethodSpec`:

=====  ======================  =========================================
name   grasp ranking           delivery orientation
=====  ======================  =========================================
ours   C = λ S − (1 − λ) O     contact cluster facing the receiver's eyes
a1     S                       contact cluster facing the receiver's eyes
a2     C                       random reachable orientation (seeded)
a3     S                       random reachable orientation (seeded)
a4     S                       none: the post-grasp pose relative to the base
=====  ======================  =========================================

All methods hand over at the ergonomic position (a4 only drives the base to the same place).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from contacthandover.contacts.voxnet import ContactModel
from contacthandover.delivery.orientation import (
    OrientationConfig,
    choose_orientation,
    random_reachable_orientation,
    to_object_frame,
)
from contacthandover.delivery.position import PositionConfig, handover_position
from contacthandover.errors import ContactHandoverError, InputError
from contacthandover.grasping.cluster import ClusterConfig, largest_contact_cluster
from contacthandover.grasping.grasps import contacts_on_mask
from contacthandover.grasping.rerank import RerankConfig, rank_from_scores, rerank_grasps
from contacthandover.perception.tsdf import TsdfConfig, fuse_object

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MethodSpec:
    """How a method ranks grasps (``"combined"`` C or ``"score"`` S) and orients the object
    (``"contacts"`` toward the eyes, ``"random"`` reachable, ``"keep"`` post-grasp pose)."""

    grasp_ranking: str
    orientation: str


RANKINGS = ("combined", "score")
METHODS: dict[str, MethodSpec] = {
    "ours": MethodSpec("combined", "contacts"),
    "a1": MethodSpec("score", "contacts"),
    "a2": MethodSpec("combined", "random"),
    "a3": MethodSpec("score", "random"),
    "a4": MethodSpec("score", "keep"),
}


CONTACT_DATA_ENV = "CONTACTHANDOVER_CONTACT_DATA"


def _env_path(name: str) -> Path | None:
    import os

    value = os.environ.get(name)
    return Path(value) if value else None


@dataclass(frozen=True)
class PipelineConfig:
    """Every stage's settings; the CLI shows them all."""

    min_grasp_score: float = 0.23
    contact_model: str = "all"  # shipped checkpoint: "all" or "heldout"
    contact_threshold: float | None = None  # None: the contact model card's calibrated one
    # folder of real ContactDB maps (default: $CONTACTHANDOVER_CONTACT_DATA); None: synthetic
    contact_data: Path | None = field(default_factory=lambda: _env_path(CONTACT_DATA_ENV))
    tsdf: TsdfConfig = field(default_factory=TsdfConfig)
    cluster: ClusterConfig = field(default_factory=ClusterConfig)
    rerank: RerankConfig = field(default_factory=RerankConfig)
    position: PositionConfig = field(default_factory=PositionConfig)
    orientation: OrientationConfig = field(default_factory=OrientationConfig)
    max_grasp_attempts: int = 10
    save_pictures: bool = True


def method_spec(method: str) -> MethodSpec:
    if method not in METHODS:
        raise InputError(f"unknown method '{method}'; use one of {', '.join(METHODS)}")
    return METHODS[method]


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


@dataclass
class Prepared:
    """What the methods of one (object, seed) share. Holds a live world (physics client)."""

    object_name: str
    seed: int
    config: PipelineConfig
    world: Any
    state_id: int
    capture_cameras: tuple  # the PinholeCameras whose views the fusion was handed
    grid: Any
    contact_prob: np.ndarray
    surface_contacts: Any
    cluster: Any
    grasps: Any  # Contact-GraspNet candidates with S >= min_grasp_score (Panda frames)
    T_world_gripper: np.ndarray  # the same grasps as Fetch gripper_link poses (M, 4, 4)
    rankings: dict[str, Any]  # "combined" / "score" -> RerankResult
    T_world_obj_rest: np.ndarray
    ground_truth: Any  # ContactMaps, or None without maps (YCB)
    contact_source: str
    timings_s: dict[str, float]
    out_dir: Path | None = None
    scene: dict = field(default_factory=dict)
    # grasp ranking -> (GraspExecution, BaseMotion, pybullet state id, first method)
    carried: dict[str, tuple] = field(default_factory=dict)

    def close(self) -> None:
        self.world.close()


_MODELS: dict[str, Any] = {}


def _contact_model(split: str) -> ContactModel:
    if split not in _MODELS:
        _MODELS[split] = ContactModel.from_pretrained(split)
    return _MODELS[split]


def _grasp_net():
    from contacthandover.grasping.contact_graspnet import ContactGraspNet

    if "cgn" not in _MODELS:
        _MODELS["cgn"] = ContactGraspNet.from_pretrained()
    return _MODELS["cgn"]


def _ground_truth(object_name: str, config: PipelineConfig):
    """The object's participant maps, or None for objects without maps (YCB tools)."""
    from contacthandover.contacts.maps import load_object_maps

    if object_name.startswith("ycb:"):
        return None
    return load_object_maps(object_name, contact_data=config.contact_data)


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
        world = HandoverWorld(object_name, seed)
    try:
        with timer("ground_truth"):
            gt = _ground_truth(object_name, config)
        with timer("capture"):
            capture = capture_views(world)
        with timer("fusion"):
            grid = fuse_object(capture.views, capture.object_id, config.tsdf, rng)
        with timer("contacts"):
            model = _contact_model(config.contact_model)
            prob = model.predict(grid)
            surface = model.surface_contacts(grid, prob, config.contact_threshold)
        with timer("cluster"):
            cluster_config = dataclasses.replace(config.cluster, threshold=surface.threshold)
            cluster = largest_contact_cluster(
                surface.points_world, surface.normals_world, surface.prob_points, cluster_config
            )
        with timer("cloud"):
            workspace = table_workspace(world.T_world_table, world.config.table_size_m)
            cloud = partial_cloud(head_camera_view(world), world.obj.body, rng, workspace)
        with timer("grasp_net"):
            predicted = _grasp_net().predict(cloud.points_world, rng)
            # the segment filter of Contact-GraspNet's inference: contacts on the object only
            on_object = contacts_on_mask(
                predicted.contact_points_world, cloud.points_world, cloud.object_mask
            )
            grasps = predicted.subset(np.nonzero(on_object)[0]).filter(config.min_grasp_score)
        with timer("rerank"):
            T_world_gripper = panda_to_fetch(grasps.T_world_grasp)
            combined = rerank_grasps(grasps, cluster, T_world_gripper, config.rerank)
            by_score = rank_from_scores(
                combined.S, combined.O, dataclasses.replace(config.rerank, rank_by="score")
            )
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
            rankings={"combined": combined, "score": by_score},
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


def _failed(result: dict, reason: str) -> dict:
    result.update(visibility=0.0, reachability=0.0, success=False, failure=reason)
    return result


def execute_grasp(prepared: Prepared, ranking_name: str):
    """Execute the grasp candidates in the order of ranking `ranking_name` ("combined" or
    "score") from the world's current state; the rng comes from the seed and the ranking, so
    every caller of the same ranking executes the same grasps. Returns the `GraspExecution`."""
    from contacthandover.sim.grasp_execution import execute_ranked_grasps

    return execute_ranked_grasps(
        prepared.world,
        prepared.T_world_gripper,
        prepared.grasps.widths_m,
        prepared.rankings[ranking_name].order,
        max_attempts=prepared.config.max_grasp_attempts,
        rng=np.random.default_rng([prepared.seed, RANKINGS.index(ranking_name)]),
    )


def grasp_record(ranking, execution) -> dict:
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


def run_method(prepared: Prepared, method: str) -> dict:
    """One handover with `method` from the shared state; returns the result.json dict."""
    from contacthandover.sim import motion

    spec = method_spec(method)
    cfg = prepared.config
    world = prepared.world
    timer = _Timer()
    t_start = time.perf_counter()
    world.restore_state(prepared.state_id)
    rng = np.random.default_rng([prepared.seed, list(METHODS).index(method)])
    ranking = prepared.rankings[spec.grasp_ranking]
    result: dict = {
        "object": prepared.object_name,
        "seed": prepared.seed,
        "method": method,
        "contact_source": prepared.contact_source,
        "grasp": None,
        "handover": None,
        "robot_T_world_base_at_handover": None,
        "T_world_obj_at_handover": None,
        "visibility": None,
        "reachability": None,
        "success": None,
        "failure": None,
        "cluster": prepared.cluster.to_json(),
    }
    try:
        # ---- phase 1: grasp ------------------------------------------------------------
        if len(prepared.grasps) == 0:
            result["grasp"] = {"S": None, "O": None, "C": None, "success": False, "attempts": []}
            return _failed(result, f"no grasp with S >= {cfg.min_grasp_score}")
        carried = prepared.carried.get(spec.grasp_ranking)
        if carried is None:
            # the grasp and the drive depend only on the grasp ranking: methods sharing a
            # ranking share this phase (its rng comes from the seed and the ranking)
            with timer("grasp_execution"):
                execution = execute_grasp(prepared, spec.grasp_ranking)
            moved = None
            if execution.success:
                with timer("base_motion"):
                    moved = motion.drive_to_delivery(world, motion.delivery_base_pose(world))
            state = world.save_state()
            carried = prepared.carried[spec.grasp_ranking] = (execution, moved, state, method)
        else:
            world.restore_state(carried[2])
        execution, moved, _, first_method = carried
        result["grasp"] = {
            "ranking": spec.grasp_ranking,
            **grasp_record(ranking, execution),
            "shared_with": None if first_method == method else first_method,
        }
        if not execution.success:
            return _failed(result, f"grasp failed: {execution.failure}")
        T_obj_gripper = execution.T_obj_gripper
        cluster_obj = to_object_frame(prepared.T_world_obj_rest, prepared.cluster.points_world)

        # ---- phase 2: delivery ---------------------------------------------------------
        human = world.human_model()
        base_pose = moved.T_world_base
        if not moved.object_held:
            return _failed(result, "object dropped while driving to the receiver")
        with timer("position"):
            position = handover_position(human, float(world.obj.mass_kg), cfg.position)
        handover: dict = {"alpha": cfg.position.alpha, **position.to_json()}
        result["handover"] = handover
        if spec.orientation == "keep":
            with timer("arm_motion"):
                delivered = motion.keep_post_grasp_pose(world)
            orientation = None
        else:
            reachable = motion.reachability_checker(world, base_pose)
            with timer("orientation"):
                if spec.orientation == "contacts":
                    orientation = choose_orientation(
                        position.position_world,
                        T_obj_gripper,
                        cluster_obj,
                        human.eye_world,
                        reachable,
                        cfg.orientation,
                    )
                else:
                    orientation = random_reachable_orientation(
                        position.position_world,
                        T_obj_gripper,
                        reachable,
                        rng,
                        cfg.orientation,
                        cluster_points_obj=cluster_obj,
                        eye_world=human.eye_world,
                    )
            handover["orientation"] = orientation.to_json()
            handover["orientation_candidates"] = int(sum(orientation.n_candidates.values()))
            handover["orientation_reachable"] = int(orientation.n_reachable_tested)
            if not orientation.success:
                return _failed(result, f"no reachable orientation: {orientation.failure}")
            with timer("arm_motion"):
                delivered = motion.move_gripper_to(world, orientation.T_world_gripper)
        handover["T_world_gripper"] = delivered.T_world_gripper.tolist()
        result["robot_T_world_base_at_handover"] = world.fetch.T_world_base().tolist()
        result["T_world_obj_at_handover"] = delivered.T_world_obj.tolist()
        if not delivered.object_held:
            return _failed(result, "object dropped during the arm motion")
        if not delivered.reached:
            return _failed(result, f"handover pose not reached: {delivered.failure}")

        # ---- metrics -------------------------------------------------------------------
        with timer("metrics"):
            scores = score_episode(prepared, delivered.T_world_obj, delivered.T_world_gripper)
        result.update(scores)
        if prepared.out_dir is not None and cfg.save_pictures:
            with timer("pictures"):
                save_pictures(prepared, method, delivered.T_world_obj)
        return result
    except ContactHandoverError as exc:
        log.warning("%s seed %d %s failed: %s", prepared.object_name, prepared.seed, method, exc)
        return _failed(result, str(exc))
    finally:
        timer.seconds["total"] = time.perf_counter() - t_start
        result["timings_s"] = {
            **{f"shared_{k}": v for k, v in prepared.timings_s.items()},
            **timer.seconds,
        }
        if prepared.out_dir is not None:
            from contacthandover.evaluation.episode import write_method

            write_method(prepared, method, result, prepared.out_dir)


def score_episode(prepared: Prepared, T_world_obj: np.ndarray, T_world_gripper: np.ndarray) -> dict:
    """Visibility, reachability and success at the realised handover state, against the
    ground-truth maps (or, without maps, the predicted contact cluster, labelled so)."""
    from contacthandover.evaluation.metrics import score_handover
    from contacthandover.robot.gripper import pose_closing_volumes, pose_gripper_boxes

    world = prepared.world
    human = world.human_model()
    view = world.render(world.eye_camera(target_world=T_world_obj[:3, 3]))
    width = world.fetch.gripper_opening_m()
    gripper_points = pose_gripper_boxes(T_world_gripper[None], [width]).surface_points(0)
    closing = pose_closing_volumes(T_world_gripper[None], [width]).world_boxes(0)
    gt = prepared.ground_truth
    if gt is not None:
        scores = score_handover(
            gt.labels, gt.frame, T_world_obj, view, world.obj.body, human, gripper_points, closing
        )
        return {**scores.to_json(), "scored_against": gt.contact_source}
    # no ground truth: the predicted cluster, carried from the rest pose to the handover pose
    from contacthandover.evaluation.metrics import episode_scores, reachability, visibility

    points_obj = to_object_frame(prepared.T_world_obj_rest, prepared.cluster.points_world)
    points_world = points_obj @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
    vis = visibility(points_world, view, world.obj.body, prepared.grid.voxel_size_m, closing)
    reach = reachability(points_world, human, gripper_points)
    return {**episode_scores([vis], [reach]).to_json(), "scored_against": "predicted_cluster"}


def _picture_contacts_world(prepared: Prepared, T_world_obj: np.ndarray) -> np.ndarray:
    """Contacts to draw at handover: the ground-truth majority-vote map (voxels marked by at
    least half of the participants), else the predicted cluster; world frame."""
    gt = prepared.ground_truth
    if gt is not None:
        from contacthandover.evaluation.pictures import ground_truth_frequency_world

        pts, freq = ground_truth_frequency_world(gt, T_world_obj)
        return pts[freq >= 0.5]
    points_obj = to_object_frame(prepared.T_world_obj_rest, prepared.cluster.points_world)
    return points_obj @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]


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
