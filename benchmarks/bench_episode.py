"""Wall time of full episodes: `pipeline.prepare` once per (object, seed), then every method,
with the median of each stage over the episodes (the figures behind the benchmark's budget).

Usage: .venv/bin/python -m benchmarks.bench_episode [--objects mug,hammer] [--seeds 0]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="mug,hammer,apple")
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--methods", default="ours,a1,a2,a3,a4")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args()

    import torch

    from contacthandover import pipeline
    from contacthandover.runtime import setup_logging

    setup_logging("WARNING")
    torch.set_num_threads(args.threads)
    stages: dict[str, list[float]] = defaultdict(list)
    prepare_s, method_s = [], []
    outcomes = []
    for obj in args.objects.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            t0 = time.perf_counter()
            prepared = pipeline.prepare(obj, seed)
            prepare_s.append(time.perf_counter() - t0)
            for key, value in prepared.timings_s.items():
                stages[f"shared_{key}"].append(value)
            try:
                for method in args.methods.split(","):
                    t1 = time.perf_counter()
                    result = pipeline.run_method(prepared, method).to_json()
                    method_s.append(time.perf_counter() - t1)
                    for key, value in result["timings_s"].items():
                        if not key.startswith("shared_") and key != "total":
                            stages[key].append(value)
                    outcomes.append((obj, seed, method, result["success"], result["failure"]))
            finally:
                prepared.close()
    print(
        f"{len(prepare_s)} (object, seed) pairs, {len(method_s)} episodes, "
        f"{args.threads} torch thread(s)"
    )
    print(f"prepare: median {statistics.median(prepare_s):.2f} s")
    print(f"one method: median {statistics.median(method_s):.2f} s")
    print("stage medians (s):")
    for key, values in sorted(stages.items(), key=lambda kv: -statistics.median(kv[1])):
        print(f"  {key:28s} {statistics.median(values):7.3f}  (n={len(values)})")
    per_pair = statistics.median(prepare_s) + 5 * statistics.median(method_s)
    print(
        f"estimate for 26 objects x 5 seeds x 5 methods on 1 worker: {130 * per_pair / 60:.1f} min"
    )
    for row in outcomes:
        print("  ", *row)


if __name__ == "__main__":
    main()
