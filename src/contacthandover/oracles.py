"""The world side of the oracle methods (ceilings that read the ground truth).

``contacts.source = "ground_truth_majority"`` (`majority_cluster`): the ground-truth
majority map (voxels in at least half of the object's participant maps), carried to the
object's resting pose, goes through ours' own contact machinery in place of the predicted
contacts: the same DBSCAN clustering (largest cluster kept), the same re-ranking
C = λS − (1 − λ)O against that cluster, and the same orientation cost. Objects without maps
fall back to the predicted contacts, recorded as ``contacts_fallback``.

``orientation.mode = "oracle"`` (`oracle_orientation_in_world`): of the reachable
candidates of ours' set, the one the metric scores best, each scored by
`contacthandover.pipeline.score_view` (the function that scores the final state) on the eye
view rendered with the robot staged at that candidate (`contacthandover.sim.staging`).
"""

from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

from contacthandover.delivery.oracle import CandidateScore, OracleOrientation, oracle_orientation

log = logging.getLogger(__name__)


def majority_cluster(prepared):
    """ours' cluster stage run on the ground-truth majority map at the resting pose: a
    `ContactCluster` (world), or None for an object without maps."""
    from contacthandover.evaluation.oracle import MAJORITY_THRESHOLD, majority_surface_contacts
    from contacthandover.grasping.cluster import largest_contact_cluster

    gt = prepared.ground_truth
    if gt is None:
        return None
    mc = majority_surface_contacts(gt, prepared.T_world_obj_rest)
    config = dataclasses.replace(prepared.config.cluster, threshold=MAJORITY_THRESHOLD)
    return largest_contact_cluster(mc.points_world, mc.normals_world, mc.frequency, config)


def majority_points_world(prepared, T_world_obj: np.ndarray) -> np.ndarray:
    """(N, 3) world points of the majority map at ``T_world_obj`` (empty without maps)."""
    from contacthandover.evaluation.oracle import majority_surface_contacts

    gt = prepared.ground_truth
    if gt is None:
        return np.zeros((0, 3))
    return majority_surface_contacts(gt, T_world_obj).majority_points_world()


def oracle_orientation_in_world(
    prepared,
    point_world: np.ndarray,
    T_obj_gripper: np.ndarray,
    points_obj: np.ndarray,
    base_pose: np.ndarray,
    reading: str = "strict",
) -> OracleOrientation:
    """The orientation oracle at the handover point from the current (carried) state:
    reachability from ``base_pose`` with the robot's IK (a first-attempt IK as the quick
    test, which implies the full one), each reachable candidate staged and scored by
    `score_view` under ``reading``; the world is restored to the current state afterwards.
    ``points_obj`` (P, 3) order the candidates (eye distance) and break ties."""
    from contacthandover.evaluation.metrics import contact_voxels, reachability_readings
    from contacthandover.pipeline import score_view
    from contacthandover.robot.gripper import pose_gripper_boxes
    from contacthandover.sim import motion
    from contacthandover.sim.staging import stage_held_object

    world = prepared.world
    cfg = prepared.config
    human = world.human_model()
    saved = world.save_state()
    ik = motion.DEFAULT_IK  # the IK settings of ours' reachability test (run_method)
    full = motion.reachability_checker(world, base_pose, ik)
    quick = motion.reachability_checker(world, base_pose, dataclasses.replace(ik, restarts=0))
    gt = prepared.ground_truth
    voxels = contact_voxels(gt.labels, gt.frame.resolution) if gt is not None else None
    width = world.fetch.gripper_opening_m()
    t_render = [0.0]

    def score(T_world_obj, T_world_gripper, ik_result) -> CandidateScore:
        stage_held_object(world, ik_result.joint_positions, T_world_obj)
        t0 = time.perf_counter()
        view = world.render(world.eye_camera(target_world=T_world_obj[:3, 3]))
        t_render[0] += time.perf_counter() - t0
        s = score_view(prepared, view, T_world_obj, T_world_gripper, voxels)
        r = s["metric_readings"][reading]
        return CandidateScore(bool(r["success"]), float(r["visibility"]), float(r["reachability"]))

    bound = None
    if gt is not None:

        def bound(T_world_obj, T_world_gripper) -> float:
            points = pose_gripper_boxes(T_world_gripper[None], [width]).surface_points(0)
            return reachability_readings(
                voxels, gt.frame, T_world_obj, human, points, T_world_gripper[:3, 3]
            )[reading]

    try:
        out = oracle_orientation(
            point_world,
            T_obj_gripper,
            points_obj,
            human.eye_world,
            full,
            score,
            cfg.orientation,
            reachability=bound,
            quick_reachable=quick,
        )
    finally:
        world.restore_state(saved)
    log.info(
        "orientation oracle: %d scored (%d successes), %.1f s (render %.1f s)",
        out.n_scored,
        out.n_success,
        out.result.seconds,
        t_render[0],
    )
    return out
