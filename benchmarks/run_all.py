"""`make bench`: every speed and quality benchmark of the project, one after the other.

Each prints its own figures (medians over repeats); this runner prints a header per
benchmark and the wall time it took. ``--quick`` runs the cheap ones only (seconds each).
Long measurements (the full Table I benchmark, the 26-object perception table, the
contact-model quality table) run with their own commands, listed at the end.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

QUICK = [
    (
        "Contact-GraspNet inference (20k points)",
        ["benchmarks/bench_contact_graspnet.py", "--runs", "5", "--threads", "1"],
    ),
    (
        "Occlusion O(g), 300 grasps x 3000 points",
        ["benchmarks/bench_occlusion.py", "--grasps", "300", "--points", "3000"],
    ),
    ("Handover orientation search (fake 20 ms IK)", ["benchmarks/bench_orientation.py"]),
    ("Fetch IK on reachable and top-down poses", ["benchmarks/bench_ik.py", "--n", "100"]),
    ("Metrics: score_handover on 50 maps", ["benchmarks/metrics_speed.py"]),
    ("Benchmark machinery overhead", ["benchmarks/benchmark_overhead.py", "--repeats", "1"]),
]
FULL = [
    ("VoxNet training step and inference", ["benchmarks/voxnet_speed.py", "--reps", "3"]),
    ("Grasp execution and delivery motion", ["benchmarks/grasp_motion_speed.py"]),
    ("Full episodes: prepare + five methods", ["-m", "benchmarks.bench_episode"]),
    (
        "Perception: IoU / Chamfer over the objects + capture time",
        ["-m", "benchmarks.bench_perception", "--repeats", "3"],
    ),
    (
        "Contact cluster: scikit-learn's DBSCAN vs dbscan_labels (same clusters)",
        ["-m", "benchmarks.bench_cluster"],
    ),
    (
        "Sweep profile: 4 objects x 2 seeds x all methods, share of wall time per stage",
        ["-m", "benchmarks.profile_sweep", "--out", "runs/profile"],
    ),
]
LONG = """
Longer measurements (minutes to tens of minutes):
  contacthandover benchmark --objects all --seeds 0-4 --out runs/table1     # Table I
  .venv/bin/python scripts/grasp_success.py --objects all --seeds 0-4        # grasp success
  .venv/bin/python scripts/eval_contact_model.py                             # contact model
  .venv/bin/python scripts/contact_map_stats.py                              # synthetic maps
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the cheap benchmarks")
    args = parser.parse_args()
    failed = []
    for title, cmd in QUICK + ([] if args.quick else FULL):
        print(f"\n=== {title}\n$ python {' '.join(cmd)}", flush=True)
        t0 = time.perf_counter()
        code = subprocess.call([sys.executable, *cmd])
        print(f"--- {time.perf_counter() - t0:.1f} s, exit {code}", flush=True)
        if code:
            failed.append(title)
    print(LONG)
    if failed:
        print("failed: " + "; ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
