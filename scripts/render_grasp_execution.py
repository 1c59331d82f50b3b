"""Execute a hand-made top-down grasp on a few objects and render close-ups of the gripper
(after closing, after the lift, after the carry) into one contact sheet PNG per object.

    .venv/bin/python scripts/render_grasp_execution.py --objects mug,cup --out /tmp/grasp_png
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from PIL import Image

from contacthandover.sim.cameras import camera_looking_at
from contacthandover.sim.grasp_execution import execute_ranked_grasps, top_down_grasp
from contacthandover.sim.scene import contact_sheet
from contacthandover.sim.world import HandoverWorld


def closeups(world, width: int = 320, height: int = 240) -> list[np.ndarray]:
    """Two views of the gripper from 0.45 m: from the side (+y) and from the front-left."""
    target = world.fetch.T_world_gripper()[:3, 3] + np.array([0.0, 0.0, -0.03])
    out = []
    for offset in ([0.05, 0.45, 0.10], [0.40, -0.25, 0.15]):
        cam = camera_looking_at(target + np.array(offset), target, width, height, 50.0)
        out.append(world.render(cam).rgb)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", default="mug,cup,hammer,ycb:mustard_bottle")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--depth", type=float, default=0.02, help="pad centre below the top (m)")
    ap.add_argument("--out", type=Path, default=Path("/tmp/grasp_png"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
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
