"""The world side of the orientation oracle (``orientation.mode = "oracle"``, a ceiling that
reads the ground truth): of the reachable candidates of ours' set, the one the metric scores
best, each scored by `contacthandover.pipeline.scoring.score_view` (the function that scores
the final state) on the eye view rendered with the robot staged at that candidate
(`contacthandover.sim.staging`). The pipeline calls it on a scratch world made from a
snapshot of the episode's (`pipeline.steps`), so the staging leaves the episode world as it
was, and methods in the same carried state share one search."""

from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

from contacthandover.delivery.oracle import CandidateScore, OracleOrientation, oracle_orientation

log = logging.getLogger(__name__)


def oracle_orientation_in_world(
    prepared,
    point_world: np.ndarray,
    T_obj_gripper: np.ndarray,
    points_obj: np.ndarray,
    reachable,
    base_pose: np.ndarray,
    config,
) -> OracleOrientation:
    """The orientation oracle at the handover point from the current (carried) state.

    ``reachable``: the robot's reachability test from the delivery base pose ``base_pose``
    (the one ours' orientation search gets, `motion.reachability_checker`, created in this
    arm state); its first IK attempt alone
    (no restarts, the same start) is the quick test, whose success implies the full one's.
    Each reachable candidate is staged and scored by `contacthandover.pipeline.score_view`
    under ``config.orientation.oracle_reading``; the world is restored to the current state
    afterwards. ``points_obj`` (P, 3) order the candidates (eye distance) and break ties."""
    from contacthandover.metrics import contact_voxels, reachability_readings
    from contacthandover.pipeline.scoring import score_view
    from contacthandover.robot.gripper import pose_gripper_boxes
    from contacthandover.sim import motion
    from contacthandover.sim.staging import stage_held_object

    world = prepared.world
    reading = config.orientation.oracle_reading
    human = world.human_model()
    saved = world.save_state()
    quick = motion.reachability_checker(
        world, base_pose, dataclasses.replace(motion.DEFAULT_IK, restarts=0)
    )
    gt = prepared.ground_truth
    voxels = contact_voxels(gt.labels, gt.frame.resolution) if gt is not None else None
    width = world.robot.gripper_opening_m()
    t_render = [0.0]

    def score(T_world_obj, T_world_gripper, ik_result) -> CandidateScore:
        stage_held_object(world, ik_result.joint_positions, T_world_obj)
        t0 = time.perf_counter()
        view = world.render(world.eye_camera(target_world=T_world_obj[:3, 3]))
        t_render[0] += time.perf_counter() - t0
        s = score_view(prepared, view, T_world_obj, T_world_gripper, config, voxels)
        r = s["metric_readings"][reading]
        return CandidateScore(bool(r["success"]), float(r["visibility"]), float(r["reachability"]))

    bound = None
    if gt is not None:

        def bound(T_world_obj, T_world_gripper) -> float:
            points = pose_gripper_boxes(
                T_world_gripper[None], [width], world.robot.gripper_geometry
            ).surface_points(0)
            return reachability_readings(
                voxels,
                gt.frame,
                T_world_obj,
                human,
                points,
                world.robot.grip_point_world(T_world_gripper),
            )[reading]

    try:
        out = oracle_orientation(
            point_world,
            T_obj_gripper,
            points_obj,
            human.eye_world,
            reachable,
            score,
            config.orientation,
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
