"""Contact-GraspNet CPU inference time on a sample scene (20,000 points).

Prints, per run, wall-clock and process-CPU seconds of `ContactGraspNet.predict` with the
breakdown by stage, then the median of the runs. The machine may be shared: compare the
CPU-time column with the wall-clock one to see contention.

    .venv/bin/python benchmarks/bench_contact_graspnet.py --runs 5 --threads 2
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--scene", type=int, default=0, help="index of the sample scene")
    args = parser.parse_args()

    from contacthandover.grasping.contact_graspnet import (
        ContactGraspNet,
        ContactGraspNetConfig,
        sample_scene_paths,
    )

    path = sample_scene_paths()[args.scene]
    scene = np.load(path, allow_pickle=False)  # arr_0, arr_3 are plain arrays
    cloud = scene["arr_0"][0].astype(float) + scene["arr_3"]
    net = ContactGraspNet.from_pretrained(config=ContactGraspNetConfig(num_threads=args.threads))
    net.predict(cloud, np.random.default_rng(0))  # warm-up
    rows = []
    for run in range(args.runs):
        c0 = time.process_time()
        grasps = net.predict(cloud, np.random.default_rng(run))
        cpu = time.process_time() - c0
        rows.append(dict(net.last_timings_s, cpu=cpu))
        stages = " ".join(f"{k}={v:.3f}" for k, v in rows[-1].items())
        print(f"run {run}: {stages}  ({int((grasps.scores >= 0.23).sum())} grasps S>=0.23)")
    keys = list(rows[0])
    med = {k: statistics.median(r[k] for r in rows) for k in keys}
    print(
        f"{path.name}: {cloud.shape[0]} points, torch threads {args.threads} "
        f"(of {torch.get_num_threads()} default), {args.runs} runs"
    )
    print("median s: " + " ".join(f"{k}={v:.3f}" for k, v in med.items()))


if __name__ == "__main__":
    main()
