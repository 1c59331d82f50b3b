"""`plan_handover`: a robot's frames and the receiver's keypoints in, a `HandoverPlan` out;
no simulator is imported.

It composes the pipeline's own stages in the simulated pipeline's order: TSDF fusion of the
fused frames (`perception.tsdf.fuse_object`), the contact model and the largest DBSCAN
cluster (`pipeline.prepare._predict_contacts`), Contact-GraspNet on the grasp frame's
cloud with its threshold fallbacks (`grasping.grasps.select_candidates`), the Fetch gripper
poses and C = lam S - (1 - lam) O re-ranking with the given gripper's geometry
(`grasping.rerank.rerank_grasps`, as `pipeline.prepare._rank_grasps` calls it), the
ergonomic handover point (`delivery.position.handover_position`), and the delivery pose
of the method's orientation stage, the one the simulated pipeline's orientation step calls
(`deliver`): ``ours`` (``orientation.mode`` "contacts") brings the cluster closest to the
eyes (`delivery.orientation.choose_orientation`); ``ours+`` ("receiver", with the
delivery-aware grasp choice) searches the pose of best predicted visibility and
reachability under the presentation constraints (`delivery.receiver_plan.choose_grasp`,
`plan_delivery`). The predicted visibility / reachability of the cluster at the chosen
pose come from ours+' ray casting on the fused estimate (`predicted_shares`).

Frames. The object frame is ``T_world_obj_rest`` when the robot knows one (a pose
estimator's, or the simulator's mesh frame): the delivery candidates are rotations of that
frame and its origin goes to the handover point, as in the simulated pipeline. Without one
the object frame is the world frame at capture (``T_world_obj_rest`` = identity) and the
fused object's bounding-box centre (``record["anchor_obj"]``) goes to the handover point.
``T_world_obj_delivery`` is the object frame's pose at the handover. The grasp is the one
planned (no slip) unless the robot measured the grasp it holds (`HeldGrasp`): then the
delivery is planned for that grasp, as the simulated pipeline plans it for the executed
one. Reachability of the delivery poses is the robot's own: pass
``reachable(T_world_gripper) -> bool`` (its IK); without one every pose counts as reachable
and the plan says ``reachability_checked`` False.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from contacthandover.config import PipelineConfig
from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel
from contacthandover.plan.cloud import FusedCloud, cloud_grid, grasp_points
from contacthandover.plan.frames import OBJECT_ID, Frames, rgbd_views

PLAN_METHODS = ("ours", "ours+")  # the methods whose stages need no physics


@dataclass(frozen=True)
class HeldGrasp:
    """The grasp as the robot holds it after closing: ``index`` into the plan's M candidates,
    ``T_obj_gripper`` (4, 4) the gripper in the object frame (measured, e.g. by perceiving
    the object in the hand), ``width_m`` the opening (None: the candidate's)."""

    index: int
    T_obj_gripper: np.ndarray
    width_m: float | None = None

    def check(self, n_grasps: int) -> int:
        """The index, or `InputError` (one line) for a bad index or pose."""
        if not 0 <= int(self.index) < n_grasps:
            raise InputError(f"held grasp index {self.index} is not among the {n_grasps} grasps")
        _pose(self.T_obj_gripper, "held T_obj_gripper")
        return int(self.index)


def _pose(T, what: str) -> np.ndarray:
    """`T` as a (4, 4) rigid pose, or `InputError` naming `what`."""
    T = np.asarray(T, float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise InputError(f"{what} must be a finite 4x4 pose")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise InputError(f"{what}'s rotation is not a rotation matrix")
    return T


@dataclass(frozen=True)
class HandoverPlan:
    """What a real arm executes, world frame, metres.

    ``T_world_gripper`` (M, 4, 4) every candidate as a Fetch gripper_link pose, ``widths_m``
    (M,) its opening, ``S``, ``O``, ``C`` (M,) its scores and ``order`` (M,) the ranking (best
    first); ``chosen`` the index (into the M rows) of the grasp the plan delivers with (the
    first in ``order``, ours+: in the delivery-aware order, that has a reachable delivery
    pose; the held grasp's with `HeldGrasp`); ``T_world_gripper_grasp`` (4, 4) that grasp
    as planned; ``T_world_obj_delivery`` (4, 4) the object frame's delivery pose (module
    docstring: the given ``T_world_obj_rest`` frame, else the world frame at capture) and
    ``T_world_gripper_delivery`` (4, 4) the gripper's; ``handover_point_world`` (3,);
    ``predicted_visibility`` / ``predicted_reachability`` the shares of the cluster predicted
    seen / reached by the receiver there; ``cluster_points_world`` / ``cluster_normals_world``
    (K, 3) the contact cluster at rest; ``timings_s`` per stage; ``record`` details."""

    T_world_gripper: np.ndarray
    widths_m: np.ndarray
    S: np.ndarray
    O: np.ndarray  # noqa: E741 - the paper's name
    C: np.ndarray
    order: np.ndarray
    chosen: int | None
    T_world_gripper_grasp: np.ndarray | None
    T_world_obj_delivery: np.ndarray | None
    T_world_gripper_delivery: np.ndarray | None
    handover_point_world: np.ndarray | None
    predicted_visibility: float | None
    predicted_reachability: float | None
    cluster_points_world: np.ndarray
    cluster_normals_world: np.ndarray
    reachability_checked: bool
    failure: str | None
    timings_s: dict = field(default_factory=dict)
    record: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """Everything but the (M, 4, 4) and (K, 3) arrays (`save_npz` writes those)."""

        def arr(a):
            return None if a is None else np.asarray(a).tolist()

        return {
            "n_grasps": int(len(self.S)),
            "order": arr(self.order[:20]),
            "chosen": self.chosen,
            "chosen_scores": None
            if self.chosen is None
            else {k: float(getattr(self, k)[self.chosen]) for k in ("S", "O", "C")},
            "T_world_gripper_grasp": arr(self.T_world_gripper_grasp),
            "T_world_obj_delivery": arr(self.T_world_obj_delivery),
            "T_world_gripper_delivery": arr(self.T_world_gripper_delivery),
            "handover_point_world": arr(self.handover_point_world),
            "predicted_visibility": self.predicted_visibility,
            "predicted_reachability": self.predicted_reachability,
            "cluster_points": int(len(self.cluster_points_world)),
            "reachability_checked": self.reachability_checked,
            "failure": self.failure,
            "timings_s": self.timings_s,
            **self.record,
        }

    def save_npz(self, path) -> None:
        np.savez_compressed(
            path,
            T_world_gripper=self.T_world_gripper,
            widths_m=self.widths_m,
            S=self.S,
            O=self.O,
            C=self.C,
            order=self.order,
            cluster_points_world=self.cluster_points_world,
            cluster_normals_world=self.cluster_normals_world,
        )


def _mass_kg(grid, config: PipelineConfig) -> float:
    """The fused estimate's volume x the density of `sim.config.DecompositionConfig`, in its
    mass range (the simulator's rule for a decomposed mesh)."""
    d = config.world.decomposition
    volume = float(grid.occupancy.sum()) * grid.voxel_size_m**3
    return float(np.clip(volume * d.density_kg_m3, d.min_mass_kg, d.max_mass_kg))


def deliver(mode: str, knowledge, target, T_obj_gripper, width_m: float, reachable, config):
    """The delivery pose of one grasp ``T_obj_gripper`` (4, 4, object frame) at opening
    ``width_m`` for the `delivery.receiver_plan.Receiver` ``target``, as the simulated
    pipeline's orientation step chooses it: ``mode`` "contacts" (ours:
    `choose_orientation` of the cluster, its anchor at the handover point) or "receiver"
    (ours+: `receiver_plan.plan_delivery`). An `OrientationResult` or a `DeliveryPose`."""
    from contacthandover.delivery.orientation import choose_orientation
    from contacthandover.delivery.receiver_plan import plan_delivery

    if mode == "contacts":
        return choose_orientation(
            target.point_world,
            T_obj_gripper,
            knowledge.points_obj,
            target.human.eye_world,
            reachable,
            config.orientation,
            target.anchor_obj,
        )
    return plan_delivery(knowledge, target, T_obj_gripper, width_m, reachable, config.receiver_plan)


def predicted_shares(delivery, knowledge, T_obj_gripper, width_m: float, human, config):
    """(visibility, reachability): the shares of the cluster's weight the receiver is
    predicted to see and reach at the delivery pose (ours+' ray casting on the estimate)."""
    from contacthandover.delivery.receiver_plan import held_scene
    from contacthandover.delivery.receiver_view import predict_scores

    scene = held_scene(knowledge, T_obj_gripper, width_m, config.receiver_plan.view)
    scores = predict_scores(scene, delivery.T_world_obj[None], human.eye_world, human)
    return float(scores.visibility[0]), float(scores.reachability[0])


def plan_handover(
    frames: Frames | FusedCloud,
    receiver: HumanModel,
    gripper=None,
    config: PipelineConfig | None = None,
    reachable: Callable[[np.ndarray], bool] | None = None,
    object_mass_kg: float | None = None,
    seed: int = 0,
    max_grasps_tried: int = 10,
    method: str = "ours",
    T_world_obj_rest: np.ndarray | None = None,
    held: HeldGrasp | None = None,
    receiver_body=None,
    object_name: str | None = None,
    choice_reachable: Callable[[np.ndarray], bool] | None = None,
) -> HandoverPlan:
    """Plan one handover from checked `frames` (`plan.frames.load_frames` /
    `check_frames`), or a fused point cloud (`plan.cloud.load_cloud` / `check_cloud`),
    for the `receiver` (`plan.receiver.receiver_from_keypoints`).
    ``gripper``: a `robot.gripper.FetchGripperGeometry` (default the Fetch's, from its
    URDF): the boxes the occlusion O is computed against; ``reachable``: the robot's
    reachability test of a gripper pose (4, 4) world; ``object_mass_kg`` overrides the
    estimate; ``method`` "ours" or "ours+" (its settings from `contacthandover.methods`
    applied to ``config``); ``T_world_obj_rest`` the object's frame at capture if known
    (module docstring); ``held`` the grasp the robot holds (`HeldGrasp`: the delivery is
    planned for it alone); ``receiver_body`` a `delivery.constraints.ReceiverBody` (the
    receiver's boxes for ours+' clearance constraint; None: not checked);
    ``object_name`` a shipped object's name for ours+' presentation rule (its mesh frame,
    so with ``T_world_obj_rest``); ``choice_reachable`` the reachability test of ours+'
    grasp choice (e.g. a cheaper screening IK; default ``reachable``). Same seed, same
    plan."""
    from contacthandover import methods
    from contacthandover.delivery.position import handover_position
    from contacthandover.delivery.receiver_plan import Receiver, choose_grasp, object_knowledge
    from contacthandover.grasping.frames import panda_to_fetch
    from contacthandover.grasping.grasps import contacts_on_mask, select_candidates
    from contacthandover.grasping.rerank import rerank_grasps
    from contacthandover.perception.pointcloud import WorkspaceBox, partial_cloud
    from contacthandover.perception.tsdf import fuse_object
    from contacthandover.pipeline.prepare import _predict_contacts
    from contacthandover.pipeline.prepared import StageTimer, grasp_net
    from contacthandover.robot.gripper import fetch_gripper_geometry
    from contacthandover.transforms import invert

    if method not in PLAN_METHODS:
        raise InputError(f"plan method '{method}': use one of {', '.join(PLAN_METHODS)}")
    config = methods.method_config(method, config or PipelineConfig())
    mode = config.orientation.mode
    gripper = gripper or fetch_gripper_geometry()
    if not isinstance(receiver, HumanModel):
        raise InputError("receiver must be a HumanModel (plan.receiver.receiver_from_keypoints)")
    rng = np.random.default_rng(seed)
    timer = StageTimer()
    if isinstance(frames, FusedCloud):
        with timer("grid"):
            grid = cloud_grid(frames, config.tsdf)
        prob, surface, cluster = _predict_contacts(grid, config, timer)
        with timer("cloud"):
            points_world, object_mask = grasp_points(frames, rng, config.cloud.n_points)
    else:
        views = rgbd_views(frames.frames)
        with timer("fusion"):
            grid = fuse_object(views, OBJECT_ID, config.tsdf, rng)
        prob, surface, cluster = _predict_contacts(grid, config, timer)
        workspace = None
        if frames.workspace_lo_world is not None:
            workspace = WorkspaceBox(frames.workspace_lo_world, frames.workspace_hi_world)
        with timer("cloud"):
            grasp_view = rgbd_views([frames.grasp])[0]
            cloud = partial_cloud(grasp_view, OBJECT_ID, rng, workspace, config.cloud)
        points_world, object_mask = cloud.points_world, cloud.object_mask

    def one_pass():
        predicted = grasp_net(config.grasp_net).predict(points_world, rng)
        on_object = contacts_on_mask(predicted.contact_points_world, points_world, object_mask)
        return predicted.subset(np.nonzero(on_object)[0])

    with timer("grasp_net"):
        grasps = select_candidates(one_pass, config.grasp_filter.min_score)
    with timer("rerank"):
        T_world_gripper = panda_to_fetch(grasps.T_world_grasp)
        ranking = rerank_grasps(grasps, cluster, T_world_gripper, config.rerank, gripper)
    mass = _mass_kg(grid, config) if object_mass_kg is None else float(object_mass_kg)
    with timer("position"):
        position = handover_position(receiver, mass, config.position)
    known_frame = T_world_obj_rest is not None
    T_rest = np.eye(4) if not known_frame else _pose(T_world_obj_rest, "T_world_obj_rest")
    pts = np.asarray(grid.points_world, float)
    # the point put at the handover point: the frame's origin when the object's frame is
    # known (as the simulated pipeline puts its mesh frame's), else the fused box centre
    anchor_obj = np.zeros(3) if known_frame else 0.5 * (pts.min(0) + pts.max(0))
    record = {
        "method": method,
        "object_mass_kg": mass,
        "grasp_selection": dict(grasps.selection),
        "cluster": {"points": int(len(cluster.points_world)), "fallback": cluster.fallback},
        "grid": {"voxel_size_m": grid.voxel_size_m, "views_used": list(grid.views_used)},
        "handover": position.to_json(),
        "orientation_method": "min_eye_distance" if mode == "contacts" else "receiver",
        "object_frame": "given" if known_frame else "world axes at capture",
        "T_world_obj_rest": T_rest.tolist(),
        "anchor_obj": anchor_obj.tolist(),
        "held": None if held is None else {"index": held.index},
    }
    check = reachable if reachable is not None else (lambda T: True)
    failure = None if len(grasps) else f"no grasp with S >= {config.grasp_filter.min_score}"
    found = None
    if len(grasps):
        knowledge = object_knowledge(object_name or "", grid, cluster, T_rest)
        target = Receiver(position.position_world, anchor_obj, receiver, receiver_body)
        order = [int(i) for i in ranking.order]
        if held is not None:
            order = [held.check(len(grasps))]
        elif mode == "receiver" and config.receiver_plan.grasp.delivery_aware:
            with timer("grasp_choice"):
                choice = choose_grasp(
                    knowledge,
                    target,
                    T_rest,
                    T_world_gripper,
                    grasps.widths_m,
                    ranking.order,
                    ranking.S,
                    check if choice_reachable is None else choice_reachable,
                    config.receiver_plan,
                )
            order = [int(i) for i in choice.order]
            record["grasp_choice"] = choice.to_json()
        with timer("orientation"):
            for i in order[:max_grasps_tried]:
                if held is not None:
                    T_obj_gripper = held.T_obj_gripper
                    width = held.width_m if held.width_m is not None else grasps.widths_m[i]
                else:  # the grasp as planned, in the object frame
                    T_obj_gripper = invert(T_rest) @ T_world_gripper[i]
                    width = grasps.widths_m[i]
                result = deliver(
                    mode, knowledge, target, T_obj_gripper, float(width), check, config
                )
                if result.success:
                    found = (i, result, T_obj_gripper, float(width))
                    break
                failure = f"no reachable orientation: {result.failure}"
    chosen = delivery = None
    visibility = reachability = None
    if found is not None:
        failure = None
        chosen, delivery, T_obj_gripper, width = found
        record["orientation"] = delivery.to_json()
        with timer("predicted_scores"):
            visibility, reachability = predicted_shares(
                delivery, knowledge, T_obj_gripper, width, receiver, config
            )
    return HandoverPlan(
        T_world_gripper=T_world_gripper,
        widths_m=np.asarray(grasps.widths_m, float),
        S=ranking.S,
        O=ranking.O,
        C=ranking.C,
        order=np.asarray(ranking.order, int),
        chosen=chosen,
        T_world_gripper_grasp=None if chosen is None else T_world_gripper[chosen],
        T_world_obj_delivery=None if delivery is None else delivery.T_world_obj,
        T_world_gripper_delivery=None if delivery is None else delivery.T_world_gripper,
        handover_point_world=np.asarray(position.position_world, float),
        predicted_visibility=visibility,
        predicted_reachability=reachability,
        cluster_points_world=np.asarray(cluster.points_world, float),
        cluster_normals_world=np.asarray(cluster.normals_world, float),
        reachability_checked=reachable is not None,
        failure=failure,
        timings_s=dict(timer.seconds),
        record={
            **record,
            "gripper": type(gripper).__name__,
            "config_rerank": dataclasses.asdict(config.rerank),
        },
    )
