"""Overhead of the benchmark machinery per episode, with zero-cost fake episodes.

Runs the 26 x 5 x 5 grid shape (130 (object, seed) tasks x 5 methods = 650 episodes) of
the fake episode module (tests/benchmark/fake_episodes.py, sleeps set to 0) with each
executor, three times each, and prints the median wall time, the per-episode overhead and
the time to redraw the tables and plots. Usage:

    .venv/bin/python benchmarks/benchmark_overhead.py [--executors serial,local,ray]
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import tempfile
import time
from pathlib import Path

from contacthandover.benchmark import run_benchmark
from contacthandover.report.tables import write_report

FAKE = str(Path(__file__).resolve().parents[1] / "tests/benchmark/fake_episodes.py")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--executors", default="serial,local,ray")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    os.environ["FAKE_EPISODE_SLEEP_S"] = "0"
    os.environ["FAKE_PREPARE_SLEEP_S"] = "0"
    logging.basicConfig(level=logging.WARNING)
    # 6 fake objects x 22 seeds ~ the real grid's 130 tasks (26 objects x 5 seeds)
    objects, seeds = "all", "0-21"
    for executor in args.executors.split(","):
        if executor == "ray":
            try:
                import ray  # noqa: F401
            except ImportError:
                print("ray: not installed, skipped")
                continue
        walls, inner, report_s = [], [], []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                s = run_benchmark(
                    objects,
                    seeds,
                    "all",
                    out_dir=Path(tmp),
                    workers=args.workers,
                    executor=executor,
                    episode_module=FAKE,
                    progress=False,
                )
                walls.append(time.perf_counter() - t0)
                inner.append(s.wall_s)
                t1 = time.perf_counter()
                write_report(Path(tmp))
                report_s.append(time.perf_counter() - t1)
                n = s.written
        w, i = statistics.median(walls), statistics.median(inner)
        print(
            f"{executor:6s} {n} episodes: wall {w:.2f} s (incl. start-up), executor loop "
            f"{i:.2f} s -> {1000 * w / n:.2f} ms/episode overall, {1000 * i / n:.2f} ms in "
            f"the loop; report {statistics.median(report_s):.2f} s (median of "
            f"{args.repeats})"
        )


if __name__ == "__main__":
    main()
