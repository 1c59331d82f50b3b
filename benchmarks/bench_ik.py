"""Fetch IK benchmark: success rate and time per solve on (a) FK of random joint
configurations (reachable by construction) and (b) top-down grasp poses over the table.
Usage: python benchmarks/bench_ik.py [--n 200] [--seed 0]"""

from __future__ import annotations

import argparse

import numpy as np

from contacthandover.sim.world import HandoverWorld
from contacthandover.transforms import make_T, rot_z


def _report(label: str, results) -> None:
    ms = np.array([r.seconds for r in results]) * 1e3
    ok = np.array([r.success for r in results])
    pos = np.array([r.position_error_m for r in results])
    ang = np.rad2deg([r.angle_error_rad for r in results])
    print(
        f"{label}: success {ok.mean():.1%} of {len(results)}; time per solve median "
        f"{np.median(ms):.1f} ms, p90 {np.percentile(ms, 90):.1f} ms; position error median "
        f"{np.median(pos) * 1e3:.2f} mm; angle error median {np.median(ang):.3f} deg"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    with HandoverWorld(None) as world:
        fetch = world.fetch
        targets = [fetch.forward_kinematics(fetch.random_configuration(rng)) for _ in range(args.n)]
        _report("random reachable poses", [fetch.solve_ik(T, rng) for T in targets])
        # gripper_link's +x is the approach axis: point it down over the table
        R_down = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
        centre = world.table_top_centre_world()
        grasps = []
        for _ in range(args.n // 2):
            p = centre + [rng.uniform(-0.1, 0.1), rng.uniform(-0.15, 0.15), rng.uniform(0.15, 0.30)]
            grasps.append(make_T(rot_z(rng.uniform(-np.pi, np.pi)) @ R_down, p))
        _report("top-down poses over the table", [fetch.solve_ik(T, rng) for T in grasps])


if __name__ == "__main__":
    main()
