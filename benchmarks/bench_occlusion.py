"""Median time of the occlusion O(g) for M grasps x N contact points (Fetch gripper boxes).

.venv/bin/python benchmarks/bench_occlusion.py --grasps 300 --points 3000
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial.transform import Rotation

from contacthandover.grasping.rerank import occlusion
from contacthandover.robot.gripper import fetch_gripper_geometry
from contacthandover.transforms import make_T


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--grasps", type=int, default=300)
    ap.add_argument("--points", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    R = Rotation.random(args.grasps, random_state=0).as_matrix()
    T = np.stack([make_T(r, rng.uniform(-0.1, 0.1, 3)) for r in R])
    w = rng.uniform(0.0, 0.08, args.grasps)
    p = rng.uniform(-0.08, 0.08, (args.points, 3))
    n = rng.normal(size=(args.points, 3))
    fetch_gripper_geometry()  # parse the URDF once, outside the timing
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        O, _ = occlusion(p, n, T, w)
        times.append(time.perf_counter() - t0)
    print(
        f"occlusion {args.grasps} grasps x {args.points} points: median "
        f"{np.median(times):.3f} s (min {min(times):.3f}, max {max(times):.3f}, "
        f"{args.repeats} runs); mean O = {O.mean():.3f}"
    )


if __name__ == "__main__":
    main()
