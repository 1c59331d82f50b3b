"""``contacthandover plan``: a handover plan from a robot's RGB-D frames and the receiver's
tracked keypoints, without the simulator (`contacthandover.plan`)."""

from __future__ import annotations

from pathlib import Path

from contacthandover.commands._flags import Seed, output_folder, parse_seed
from contacthandover.config import PipelineConfig

NAME = "plan"
DEFAULT_PIPELINE = PipelineConfig()


def main(
    receiver_keypoints: Path,
    out: Path,
    frames: Path | None = None,
    cloud: Path | None = None,
    seed: Seed = "0",
    object_mass_kg: float | None = None,
    method: str = "ours",
    pipeline: PipelineConfig = DEFAULT_PIPELINE,
) -> int:
    """Plan a handover from frames and keypoints and write into OUT: plan.json (the chosen
    grasp and its S, O, C; the object's and the gripper's delivery poses; the handover
    point; the predicted visibility and reachability; timings), plan.npz (every ranked
    grasp: T_world_gripper, widths_m, S, O, C, order; the contact cluster) and config.json.

    Args:
        frames: frames.npz (or a folder holding one, as `perceive` writes it) or a folder
            of frame_<i>.json + frame_<i>_depth.png + frame_<i>_mask.png; depth in metres
            (npz) or with depth_scale_m (PNG); see README "Your robot's frames".
        cloud: instead of --frames, a fused point cloud: cloud.npz with points_world
            (N x 3 metres, world frame) and object_mask (N, bool; default all object).
        receiver_keypoints: JSON of the receiver's keypoints in the robot's world frame
            (metres): left_eye/right_eye (or eyes), left/right shoulder, elbow and wrist.
        out: output folder (created if missing).
        seed: integer seed of every random choice (fusion RANSAC, cloud, grasp net).
        object_mass_kg: the object's mass; default: the fused volume x the density of
            --pipeline.world.decomposition.density-kg-m3.
        method: ours (the cluster closest to the receiver's eyes) or ours+ (the pose of
            best predicted visibility and reachability, grasp chosen for it).
        pipeline: the stages' settings (tsdf, contacts, cluster, grasp net, rerank,
            position, orientation, receiver-plan view).
    """
    import json
    import logging

    from contacthandover import methods
    from contacthandover.config import write_config_json
    from contacthandover.errors import InputError
    from contacthandover.plan import load_cloud, load_frames, plan_handover
    from contacthandover.plan.receiver import (
        body_from_keypoints,
        read_keypoints,
        receiver_from_keypoints,
    )
    from contacthandover.storage import write_text_atomic

    seed_value = parse_seed(seed)
    from contacthandover.plan.planner import PLAN_METHODS

    if method not in PLAN_METHODS:
        raise InputError(f"--method {method}: use one of {', '.join(PLAN_METHODS)}")
    if object_mass_kg is not None and not object_mass_kg > 0:
        raise InputError(f"--object-mass-kg must be > 0, got {object_mass_kg}")
    if (frames is None) == (cloud is None):
        raise InputError("give one of --frames DIR and --cloud FILE.npz")
    from contacthandover.robot.robots import PLAN_ROBOTS, check_pipeline_robot

    # the plan's gripper and reach are the Fetch's
    check_pipeline_robot(pipeline.robot, PLAN_ROBOTS, "the simulator-free plan")
    # every input checked before OUT is made
    checked = load_frames(frames) if cloud is None else load_cloud(cloud)
    keypoints = read_keypoints(receiver_keypoints)
    receiver = receiver_from_keypoints(keypoints)
    # ours+ keeps the object and the gripper clear of the receiver's body (boxes round the
    # keypoints)
    body = body_from_keypoints(keypoints) if method == "ours+" else None
    out = output_folder(out)
    plan = plan_handover(
        checked,
        receiver,
        config=pipeline,
        object_mass_kg=object_mass_kg,
        seed=seed_value,
        method=method,
        receiver_body=body,
    )
    write_config_json(methods.method_config(method, pipeline), out / "config.json")
    plan.save_npz(out / "plan.npz")
    record = {
        "frames": None if frames is None else str(frames),
        "cloud": None if cloud is None else str(cloud),
        "receiver": receiver.to_json(),
        **plan.to_json(),
    }
    write_text_atomic(out / "plan.json", json.dumps(record, indent=1, default=_json) + "\n")
    logging.getLogger(__name__).info(
        "plan: grasp %s of %d, predicted visibility %s, reachability %s%s; %s",
        plan.chosen,
        len(plan.S),
        _pct(plan.predicted_visibility),
        _pct(plan.predicted_reachability),
        f" ({plan.failure})" if plan.failure else "",
        out / "plan.json",
    )
    return 0


def _json(value):
    import numpy as np

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"
