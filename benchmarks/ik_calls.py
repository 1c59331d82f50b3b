"""Every Fetch IK solve of one benchmark task, stored, so that two versions of the code can be
checked to compute the same thing (a speed change must not move an answer).

1. ``dump``: runs one (object, seed) task the way a benchmark worker does
   (`benchmark.tasks.run_task`, take reading off unless ``--take``), with `Fetch.solve_ik`
   wrapped: each call's target pose and result (joint bytes, errors, success, starts) and
   the episodes' records go to ``--out`` (a pickle); prints the task's wall time and the
   summed solve_ik time.
2. ``compare``: two such files, call by call: how many targets and joint solutions are equal
   to the bit, the largest difference of the recorded errors, and, per episode, the record
   fields that differ (timings and process details left out).

Usage: .venv/bin/python -m benchmarks.ik_calls dump --object apple --seed 0
    --methods oracle-orientation,ours --out runs/ik_before.pkl
    .venv/bin/python -m benchmarks.ik_calls compare runs/ik_before.pkl runs/ik_after.pkl
Run ``dump`` once per version (a worktree of the earlier commit on PYTHONPATH for "before").
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pickle
import tempfile
import time
from pathlib import Path

import numpy as np

_SKIPPED = ("timings", "second", "bench", "shared_with", "git", "wall", "pid")


def dump(obj: str, seed: int, methods: tuple[str, ...], out: Path, take: bool) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from contacthandover.benchmark.tasks import Task, run_task
    from contacthandover.config import PipelineConfig
    from contacthandover.sim import fetch

    calls, spent = [], [0.0]
    solve = fetch.Fetch.solve_ik

    def wrapped(self, T, rng, *args, **kwargs):
        t = time.perf_counter()
        r = solve(self, T, rng, *args, **kwargs)
        spent[0] += time.perf_counter() - t
        q = np.asarray(r.joint_positions)
        calls.append(
            (np.asarray(T).tobytes(), q.tobytes(), r.position_error_m, r.angle_error_rad)
            + (r.success, r.attempts)
        )
        return r

    fetch.Fetch.solve_ik = wrapped
    cfg = dataclasses.replace(PipelineConfig(), save_pictures=False)
    if not take:
        cfg = dataclasses.replace(cfg, take=dataclasses.replace(cfg.take, enabled=False))
    records: list[dict] = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        run_task("contacthandover.pipeline", Task(obj, seed, methods, tmp, cfg), records.append)
    print(
        f"{obj} s{seed} {','.join(methods)}: wall {time.perf_counter() - t0:.1f} s, "
        f"{len(calls)} solve_ik calls, {spent[0]:.1f} s in them"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as f:
        pickle.dump((calls, records), f)


def _flat(d, path: str = "") -> dict:
    if isinstance(d, dict):
        return {k: v for key, x in d.items() for k, v in _flat(x, f"{path}/{key}").items()}
    if isinstance(d, list):
        return {k: v for i, x in enumerate(d) for k, v in _flat(x, f"{path}[{i}]").items()}
    return {path: d}


def compare(a_path: Path, b_path: Path) -> None:
    with open(a_path, "rb") as f:
        a, ra = pickle.load(f)
    with open(b_path, "rb") as f:
        b, rb = pickle.load(f)
    pairs = list(zip(a, b, strict=False))
    print(f"calls: {len(a)} and {len(b)}")
    same = [sum(x[i] == y[i] for x, y in pairs) for i in (0, 1, 4, 5)]
    print(f"equal: targets {same[0]}, joint bytes {same[1]}, success {same[2]}, starts {same[3]}")
    for i, name in ((2, "position (m)"), (3, "angle (rad)")):
        worst = max((abs(x[i] - y[i]) for x, y in pairs), default=0.0)
        print(f"largest error difference, {name}: {worst:.3g}")
    for x, y in zip(ra, rb, strict=False):
        fx, fy = _flat(x), _flat(y)
        diff = sorted(
            k
            for k in set(fx) | set(fy)
            if fx.get(k) != fy.get(k) and not any(s in k for s in _SKIPPED) and not k.endswith("_s")
        )
        print(f"{x['method']}: {len(diff)} record fields differ {diff[:6]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump")
    d.add_argument("--object", default="apple")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--methods", default="oracle-orientation,ours")
    d.add_argument("--take", action="store_true", help="keep the take reading on")
    d.add_argument("--out", type=Path, default=Path("runs/ik_calls.pkl"))
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = ap.parse_args()
    if args.cmd == "dump":
        dump(args.object, args.seed, tuple(args.methods.split(",")), args.out, args.take)
    else:
        compare(args.a, args.b)


if __name__ == "__main__":
    main()
