"""Wall and CPU time of grasp execution (per attempt, by part) and of the delivery motion,
medians over repeats from the same saved state, with a hand-made top-down grasp.

    .venv/bin/python benchmarks/grasp_motion_speed.py --objects mug,ycb:mustard_bottle
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pybullet as pb

from contacthandover.sim import motion
from contacthandover.sim.grasp_execution import execute_ranked_grasps, top_down_grasp
from contacthandover.sim.world import HandoverWorld
from contacthandover.transforms import make_T


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", default="mug,ycb:mustard_bottle,apple")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    for name in args.objects.split(","):
        rows: dict[str, list[float]] = {}
        with HandoverWorld(name, seed=0) as world:
            state = pb.saveState(physicsClientId=world.client)
            for _ in range(args.repeats):
                pb.restoreState(state, physicsClientId=world.client)
                world.fetch.hold_position()
                T, width = top_down_grasp(world, depth_m=0.035)
                w0, c0 = time.perf_counter(), time.process_time()
                g = execute_ranked_grasps(world, T[None], np.array([width]))
                rows.setdefault("grasp wall", []).append(time.perf_counter() - w0)
                rows.setdefault("grasp cpu", []).append(time.process_time() - c0)
                for k in ("ik", "physics", "checks"):
                    rows.setdefault(f"  grasp {k} wall", []).append(g.timings_s[k])
                if not g.success:
                    print(f"{name}: grasp failed ({g.failure}); skipping the delivery")
                    continue
                base = motion.delivery_base_pose(world)
                w0, c0 = time.perf_counter(), time.process_time()
                moved = motion.drive_to_delivery(world, base)
                rows.setdefault("drive wall", []).append(time.perf_counter() - w0)
                rows.setdefault("drive cpu", []).append(time.process_time() - c0)
                w0, c0 = time.perf_counter(), time.process_time()
                d = motion.move_gripper_to(world, base @ make_T(t=[0.65, 0.0, 1.05]))
                rows.setdefault("arm wall", []).append(time.perf_counter() - w0)
                rows.setdefault("arm cpu", []).append(time.process_time() - c0)
                reach = motion.reachability_checker(world, base)
                w0 = time.perf_counter()
                reach(base @ make_T(t=[0.6, 0.1, 1.0]))
                rows.setdefault("reachability IK wall", []).append(time.perf_counter() - w0)
                ok = moved.object_held and d.object_held and d.reached
                rows.setdefault("delivered ok", []).append(float(ok))
        print(f"{name} ({args.repeats} repeats, medians):")
        for k, v in rows.items():
            print(f"  {k:24s} {np.median(v):7.3f}")


if __name__ == "__main__":
    main()
