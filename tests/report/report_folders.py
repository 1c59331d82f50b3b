"""Run folders in the real layout (episode.py / benchmark.py) with real values, built without the
pipeline, for the report's tests: scene.json as `contacthandover scene` writes it (the parts the
report reads), result_<method>.json with the delivery issue's fields, contacts.npz,
cluster.npz, grasps_<method>.npz and PNG pictures drawn with PIL."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from contacthandover.benchmark import episode_dir_name
from contacthandover.robot.gripper import pose_closing_volumes
from contacthandover.transforms import make_T

HUMAN = {
    "T_world_base": [[0.0, -1.0, 0.0, -2.0], [1.0, 0.0, 0.0, 0.0], [0, 0, 1, 1.222], [0, 0, 0, 1]],
    "height_m": 1.7,
    "shoulder_world": [-2.0, -0.175, 1.36],
    "elbow_world": [-2.0, -0.175, 1.087],
    "wrist_world": [-2.0, -0.175, 0.803],
    "hand_world": [-2.0, -0.175, 0.749],
    "eye_world": [-1.873, 0.001, 1.584],
    "waist_height_m": 0.91,
    "shoulder_height_m": 1.36,
}
_C = float(np.sqrt(0.5))
T_WORLD_OBJ_REST = make_T(np.eye(3), [0.63, -0.04, 0.78])
T_WORLD_OBJ_HANDOVER = make_T(
    np.array([[1.0, 0, 0], [0, _C, _C], [0, -_C, _C]]), [-1.71, -0.18, 0.92]
)


def _rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


# gripper_link x axis (approach) pointing along world -x, toward the receiver
T_WORLD_GRIPPER_HANDOVER = make_T(_rot_y(np.pi), [-1.60, -0.18, 0.93])


def picture(path: Path, seed: int, label: str, size=(320, 240)) -> Path:
    """A PNG with a gradient and a few shapes (not blank), like the sim renders."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0 : size[1], 0 : size[0]]
    base = np.stack([x * 255 // size[0], y * 255 // size[1], np.full_like(x, 180)], -1)
    img = Image.fromarray(base.astype(np.uint8))
    draw = ImageDraw.Draw(img)
    for _ in range(4):
        x0, y0 = rng.integers(0, size[0] - 40), rng.integers(0, size[1] - 40)
        draw.ellipse(
            [x0, y0, x0 + 40, y0 + 30], fill=tuple(int(v) for v in rng.integers(0, 255, 3))
        )
    draw.text((8, 8), label, fill=(0, 0, 0))
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)
    return path


def cylinder_points(n: int = 600, radius_m: float = 0.04, height_m: float = 0.1) -> np.ndarray:
    """(n, 3) points on a cylinder's side, object frame, metres."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    z = np.tile(np.linspace(0, height_m, 20), n // 20 + 1)[:n]
    return np.stack([radius_m * np.cos(t), radius_m * np.sin(t), z], -1)


def result_record(
    object_name: str,
    seed: int,
    method: str,
    visibility: float,
    reachability: float,
    failure: str | None = None,
    contact_source: str = "synthetic",
) -> dict:
    """A result.json dict with the fields the pipeline writes."""
    attempts = [
        {"index": 3, "outcome": "skipped_table", "reason": "gripper boxes hit the table"},
        {"index": 1, "outcome": "success", "reason": "held", "finger_opening_m": 0.017},
    ]
    rec = {
        "object": object_name,
        "seed": seed,
        "method": method,
        "contact_source": contact_source,
        "grasp": {
            "ranking": "score" if method in ("a1", "a3", "a4") else "combined",
            "S": 0.95,
            "O": 0.1,
            "C": 0.425,
            "executed_index": 1,
            "success": True,
            "attempts": attempts,
        },
        "handover": {
            "alpha": 0.5,
            "position_world": [-1.707, -0.175, 0.918],
            "shoulder_deg": 0.0,
            "elbow_deg": 60.0,
            "f_torque": 0.14,
            "f_disp": 0.23,
            "f_total": 0.19,
            "orientation": {"success": True, "method": "min_eye_distance"},
            "orientation_candidates": 208,
            "orientation_reachable": 12,
            "T_world_gripper": T_WORLD_GRIPPER_HANDOVER.tolist(),
        },
        "robot_T_world_base_at_handover": make_T(np.diag([-1.0, -1.0, 1.0]), [-0.8, 0, 0]).tolist(),
        "T_world_obj_at_handover": T_WORLD_OBJ_HANDOVER.tolist(),
        "visibility": visibility,
        "reachability": reachability,
        "success": bool(visibility > 0.5 and reachability > 0.5),
        "failure": failure,
        "scored_against": "predicted_cluster" if contact_source == "predicted" else contact_source,
        "timings_s": {"shared_grasp_net": 10.2, "grasp_execution": 4.2, "total": 9.5},
    }
    if failure is not None:
        rec.update(visibility=0.0, reachability=0.0, success=False)
        rec["handover"]["T_world_gripper"] = None
        rec["T_world_obj_at_handover"] = None
    return rec


def write_episode_folder(folder: Path, object_name: str, seed: int, results: list[dict]) -> Path:
    """scene.json, contacts.npz, cluster.npz, contacts.png and each method's files."""
    folder.mkdir(parents=True, exist_ok=True)
    scene = {
        "version": 1,
        "object": object_name,
        "seed": seed,
        "T_world_obj": T_WORLD_OBJ_REST.tolist(),
        "table": {
            "top_height_m": 0.73,
            "T_world_table": make_T(np.eye(3), [0.65, 0, 0.73]).tolist(),
            "size_m": [0.5, 0.8],
        },
        "human": HUMAN,
    }
    (folder / "scene.json").write_text(json.dumps(scene))
    pts_obj = cylinder_points()
    pts_rest = pts_obj + T_WORLD_OBJ_REST[:3, 3]
    prob = np.clip(pts_obj[:, 2] / 0.1, 0, 1)
    np.savez_compressed(
        folder / "contacts.npz",
        points_world=pts_rest,
        normals_world=np.c_[pts_obj[:, :2] / 0.04, np.zeros(len(pts_obj))],
        prob_points=prob,
    )
    # the cluster: the top ring, plus one point that lands inside the gripper's closing
    # volume at the handover pose (so the 3D view has a contact of each kind)
    top = np.flatnonzero(prob > 0.9)[:20]
    closing = pose_closing_volumes(T_WORLD_GRIPPER_HANDOVER[None], [0.017]).world_boxes(0)
    T_world_closing, _ = closing[0]  # a (pose, half extents) box
    inside_obj = np.linalg.inv(T_WORLD_OBJ_HANDOVER) @ np.r_[T_world_closing[:3, 3], 1.0]
    cluster_rest = np.r_[pts_rest[top], (T_WORLD_OBJ_REST @ inside_obj)[None, :3]]
    np.savez_compressed(
        folder / "cluster.npz",
        points_world=cluster_rest,
        normals_world=np.zeros_like(cluster_rest),
        probabilities=np.full(len(cluster_rest), 0.9),
        indices=np.r_[top, 0],
    )
    picture(folder / "contacts.png", seed, f"{object_name} contacts", size=(600, 240))
    for k, r in enumerate(results):
        m = r["method"]
        T = np.repeat(np.eye(4)[None], 4, axis=0)
        T[:, :3, 3] = T_WORLD_OBJ_REST[:3, 3] + [0.0, 0.0, 0.15]
        T[:, :3, :3] = _rot_y(np.pi / 2)  # approach downward
        np.savez_compressed(
            folder / f"grasps_{m}.npz",
            S=np.array([0.5, 0.95, 0.4, 0.3]),
            O=np.array([0.3, 0.1, 0.0, 0.5]),
            C=np.array([0.1, 0.425, 0.2, -0.1]),
            T_world_grasp=T,
            T_world_gripper=T,
            widths_m=np.full(4, 0.05),
            rank=np.array([1, 0, 2, 3]),
        )
        (folder / f"result_{m}.json").write_text(json.dumps(r))
        if r["failure"] is None:
            for j, name in enumerate(("third_person", "eye_view", "eye_contacts")):
                picture(folder / f"{m}_{name}.png", 10 * k + j, f"{m} {name}")
    return folder


def make_handover_folder(folder: Path, object_name: str = "mug", seed: int = 0) -> Path:
    """A `handover` folder with ours (a success) and a4 (a failure), plus result.json."""
    results = [
        result_record(object_name, seed, "ours", 0.82, 0.91),
        result_record(
            object_name, seed, "a4", 0.0, 0.0, failure="object dropped during the arm motion"
        ),
    ]
    write_episode_folder(folder, object_name, seed, results)
    (folder / "result.json").write_text(json.dumps(results[0]))
    return folder


def make_benchmark_folder(
    folder: Path, objects=("mug", "ycb:hammer"), seeds=(0,), methods=("ours", "a1", "a4")
) -> list[dict]:
    """A `benchmark` folder: episodes.jsonl, run.json and an episode folder per (object,
    seed); ``ycb:`` objects are scored against the predicted cluster. Returns the records."""
    from contacthandover.report.tables import write_report

    folder.mkdir(parents=True, exist_ok=True)
    records = []
    rng = np.random.default_rng(0)
    for obj in objects:
        source = "predicted" if obj.startswith("ycb:") else "synthetic"
        for seed in seeds:
            recs = []
            for m in methods:
                failure = (
                    "no reachable orientation: none of 208" if m == "a4" and seed == 1 else None
                )
                vis, reach = (float(v) for v in rng.uniform(0.2, 1.0, 2).round(3))
                recs.append(result_record(obj, seed, m, vis, reach, failure, source))
            write_episode_folder(folder / "episodes" / episode_dir_name(obj, seed), obj, seed, recs)
            records += recs
    with open(folder / "episodes.jsonl", "w") as f:
        for r in records:
            f.write(json.dumps(r) + "\n")
    (folder / "run.json").write_text(
        json.dumps({"runs": [{"status": "complete", "wall_s": 95.0, "git": {"commit": "abc123"}}]})
    )
    write_report(folder)
    return records
