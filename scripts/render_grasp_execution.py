"""Pictures of grasp execution.

Default: execute a hand-made top-down grasp on a few objects and render close-ups of the
gripper (after closing, after the lift, after the carry) into one contact sheet PNG per object.

    .venv/bin/python scripts/render_grasp_execution.py --objects mug,cup --out /tmp/grasp_png

``--pipeline``: prepare each (object, seed) as the benchmark does, execute each method's
ranked grasps and draw every failing attempt (and the success): the table, the object at rest,
the robot, and the gripper's boxes at the pre-grasp (blue) and grasp (green) poses, from the
side and from the front; physics attempts also at the approach and after closing / the lift.
One PNG per attempt, named ``<object>_s<seed>_<method>_<k>_<index>_<outcome>.png``.

    .venv/bin/python scripts/render_grasp_execution.py --pipeline --objects cup --seeds 5 \\
        --methods ours,a1 --out /tmp/grasp_png
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import pybullet as pb
from PIL import Image, ImageDraw

from contacthandover.sim.cameras import camera_looking_at
from contacthandover.sim.grasp_execution import (
    execute_ranked_grasps,
    pregrasp_pose,
    top_down_grasp,
)
from contacthandover.sim.scene import contact_sheet
from contacthandover.sim.world import HandoverWorld

RANK_KEYS = {"ours": "combined", "a1": "score"}  # rng streams as in grasp_success.py


def closeups(world, width: int = 320, height: int = 240, target=None) -> list[np.ndarray]:
    """Two views from 0.45 m of `target` (default: the gripper): from the side (+y) and
    from the front-left."""
    if target is None:
        target = world.fetch.T_world_gripper()[:3, 3] + np.array([0.0, 0.0, -0.03])
    out = []
    for offset in ([0.05, 0.45, 0.10], [0.40, -0.25, 0.15]):
        cam = camera_looking_at(target + np.array(offset), target, width, height, 50.0)
        out.append(world.render(cam).rgb[..., :3])
    return out


def ghost_gripper(world, T_world_gripper: np.ndarray, width_m: float, rgba) -> list[int]:
    """Visual-only bodies (no collision) for the palm and finger boxes at the pose."""
    from scipy.spatial.transform import Rotation

    from contacthandover.robot.gripper import pose_gripper_boxes

    ids = []
    for box in pose_gripper_boxes(T_world_gripper[None], np.array([width_m])).world_boxes(0):
        T, half = box
        vis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=list(half), rgbaColor=rgba, physicsClientId=world.client
        )
        ids.append(
            pb.createMultiBody(
                0.0,
                -1,
                vis,
                list(T[:3, 3]),
                list(Rotation.from_matrix(T[:3, :3]).as_quat()),
                physicsClientId=world.client,
            )
        )
    return ids


def _label(img: np.ndarray, text: str) -> np.ndarray:
    im = Image.fromarray(np.ascontiguousarray(img))
    ImageDraw.Draw(im).text((4, 4), text, fill=(0, 0, 0))
    return np.asarray(im)


def render_poses(world, T: np.ndarray, T_pre: np.ndarray, width_m: float) -> list[np.ndarray]:
    """Close-ups with the gripper boxes at the pre-grasp (blue) and grasp (green) poses."""
    ids = ghost_gripper(world, T_pre, width_m, [0.2, 0.3, 1.0, 0.6])
    ids += ghost_gripper(world, T, width_m, [0.1, 0.8, 0.2, 0.8])
    try:
        return closeups(world, target=T[:3, 3])
    finally:
        for i in ids:
            pb.removeBody(i, physicsClientId=world.client)


def _ik_view(world, T: np.ndarray, rng) -> list[np.ndarray]:
    """The robot at its best IK configuration for the grasp pose (failed IK: how close)."""
    fetch = world.fetch
    saved = fetch.save()
    fetch.solve_ik(T, rng, apply=True)
    try:
        return closeups(world, target=T[:3, 3])
    finally:
        fetch.restore(saved)


def render_method(prepared, method: str, out: Path, config, max_attempts: int) -> list[str]:
    """Execute `method`'s ranking from the prepared state, writing one PNG per attempt."""
    from contacthandover.sim.grasp_execution import GraspExecutionConfig

    world = prepared.world
    ranking = prepared.ranking(
        dataclasses.replace(prepared.config.rerank, rank_by=RANK_KEYS[method])
    )
    world.restore_state(prepared.state_id)
    world.fetch.hold_position()
    frames: dict[int, list[np.ndarray]] = {}

    def observe(phase: str, index: int) -> None:
        if phase in ("pregrasp", "approached", "closed", "lifted"):
            frames.setdefault(index, []).extend(
                _label(im, f"{phase}") for im in closeups(world)[:1]
            )

    cfg = config or GraspExecutionConfig()
    ex = execute_ranked_grasps(
        world,
        prepared.T_world_gripper,
        prepared.grasps.widths_m,
        ranking.order,
        config=cfg,
        rng=np.random.default_rng([prepared.seed, list(RANK_KEYS).index(method)]),
        max_attempts=max_attempts,
        observer=observe,
    )
    world.restore_state(prepared.state_id)
    world.fetch.hold_position()
    paths = []
    for k, a in enumerate(ex.attempts):
        T = pregrasp_pose(prepared.T_world_gripper[a.index], a.depth_shift_m)
        T_pre = pregrasp_pose(T, cfg.pregrasp_backoff_m)
        w = float(
            min(max(prepared.grasps.widths_m[a.index] + cfg.open_margin_m, cfg.min_open_m), 0.1)
        )
        images = [
            _label(im, f"{a.outcome}: {a.reason[:48]}") for im in render_poses(world, T, T_pre, w)
        ]
        if a.outcome in ("ik_failed", "collision"):
            images += [
                _label(im, "best IK at grasp")
                for im in _ik_view(world, T, np.random.default_rng(0))
            ]
        images += frames.get(a.index, [])
        name = f"{prepared.object_name}_s{prepared.seed}_{method}_{k}_{a.index}_{a.outcome}.png"
        Image.fromarray(contact_sheet(images, columns=2)).save(out / name)
        paths.append(str(out / name))
        print(f"  {method} #{k} grasp {a.index}: {a.outcome} ({a.reason}) -> {name}")
    return paths


def pipeline_main(args) -> None:
    from contacthandover import pipeline

    for name in args.objects.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            prepared = pipeline.prepare(name, seed)
            try:
                print(f"{name} seed {seed}: {len(prepared.grasps)} grasps")
                for method in args.methods.split(","):
                    render_method(prepared, method, args.out, None, args.max_attempts)
            finally:
                prepared.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", default="mug,cup,hammer,ycb:mustard_bottle")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--depth", type=float, default=0.02, help="pad centre below the top (m)")
    ap.add_argument("--out", type=Path, default=Path("/tmp/grasp_png"))
    ap.add_argument("--pipeline", action="store_true", help="the benchmark's ranked grasps")
    ap.add_argument("--seeds", default="5", help="--pipeline: comma list of seeds")
    ap.add_argument("--methods", default="ours,a1", help="--pipeline: ours and/or a1")
    ap.add_argument("--max-attempts", type=int, default=10)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.pipeline:
        pipeline_main(args)
        return
    for name in args.objects.split(","):
        with HandoverWorld(name, seed=args.seed) as world:
            images: list[np.ndarray] = []
            T, width = top_down_grasp(world, depth_m=args.depth)
            t0 = time.perf_counter()
            res = execute_ranked_grasps(
                world,
                T[None],
                np.array([width]),
                rng=np.random.default_rng(0),
                observer=lambda phase, i, w=world, im=images: im.extend(closeups(w)),
            )
            dt = time.perf_counter() - t0
            a = res.attempts[-1]
            print(f"{name}: success={res.success} {a.outcome} ({a.reason}) {dt:.1f} s")
            if images:
                path = args.out / f"grasp_{name.replace(':', '_')}_seed{args.seed}.png"
                Image.fromarray(contact_sheet(images, columns=2)).save(path)
                print("  ", path)


if __name__ == "__main__":
    main()
