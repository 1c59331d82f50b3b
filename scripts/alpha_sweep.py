"""Ours at several values of alpha (the handover point's torque/displacement weight), one
benchmark-style folder per value.

alpha only moves the handover point, so for every (object, seed) the world is prepared once
(perception, contacts, grasp prediction) and ours' grasp and drive are executed once (the
pipeline shares them between runs of the same grasp ranking); each alpha then delivers from
that same state (the first continues from it, the others restore it). The physics is not
exactly repeatable across a restore (two deliveries to the same target from the restored
state end a few degrees apart), so alphas that pick the same point still differ by that
noise. Each folder ``OUT/alpha_<a>`` gets ``episodes.jsonl`` (the records
`contacthandover.pipeline.run_method` returns, normalised as the benchmark stores them),
``run.json`` (argv, git revision, the alpha) and the benchmark's tables
(`contacthandover.report.tables.write_report`). Tasks run seed-major, so a run stopped
early leaves whole seeds; a rerun resumes (pairs present in every folder are skipped).

Equivalent to one ``contacthandover benchmark --methods ours --pipeline.position.alpha A``
per alpha, at a third of the preparation cost.

Usage: python scripts/alpha_sweep.py --out /work/runs/alpha --alphas 0.25,0.5,0.75
    [--objects all] [--seeds 0-4] [--workers 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

log = logging.getLogger("alpha_sweep")


def _folder(out: Path, alpha: float) -> Path:
    return out / f"alpha_{alpha:g}"


def run_pair(object_name: str, seed: int, alphas: tuple[float, ...]) -> dict[float, dict]:
    """ours at each alpha for one (object, seed): {alpha: normalised record}."""
    from contacthandover import pipeline
    from contacthandover.benchmark.episodes import failed_episode, normalise_episode
    from contacthandover.config import PipelineConfig

    base = PipelineConfig(save_pictures=False)
    t0 = time.perf_counter()
    try:
        prepared = pipeline.prepare(object_name, seed, base)
    except Exception as exc:  # a crashed preparation is an episode failure of every alpha
        reason = f"error: {type(exc).__name__}: {exc}".splitlines()[0]
        return {a: failed_episode(object_name, seed, "ours", reason) for a in alphas}
    prepare_s = time.perf_counter() - t0
    out = {}
    try:
        for alpha in alphas:
            prepared.config = dataclasses.replace(
                base, position=dataclasses.replace(base.position, alpha=alpha)
            )
            t1 = time.perf_counter()
            try:
                result = pipeline.run_method(prepared, "ours").to_json()
            except Exception as exc:
                result = {"failure": f"error: {type(exc).__name__}: {exc}".splitlines()[0]}
            record = normalise_episode(result, object_name, seed, "ours")
            record["bench"] = {
                "prepare_s": prepare_s,
                "run_s": time.perf_counter() - t1,
                "alpha": alpha,
            }
            out[alpha] = record
    finally:
        pipeline.release(prepared)
    return out


def _brief(record: dict) -> str:
    if record["failure"]:
        return "failed"
    lenient = (record.get("metric_readings") or {}).get("lenient") or {}
    return (
        f"{record['visibility']:.2f}/{record['reachability']:.2f} "
        f"(lenient {lenient.get('visibility', float('nan')):.2f}/"
        f"{lenient.get('reachability', float('nan')):.2f})"
    )


def _work(args):
    object_name, seed, alphas = args
    return object_name, seed, run_pair(object_name, seed, alphas)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--alphas", default="0.25,0.5,0.75")
    parser.add_argument("--objects", default="all")
    parser.add_argument("--seeds", default="0-4")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--commit", default=None, help="git revision of a code snapshot")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    for noisy in ("contacthandover",):
        logging.getLogger(noisy).setLevel(logging.ERROR)

    from contacthandover import assets
    from contacthandover.benchmark import git_revision, parse_seeds
    from contacthandover.benchmark.episodes import EpisodeWriter, episode_key, read_episodes
    from contacthandover.report.tables import write_report

    alphas = tuple(float(a) for a in args.alphas.split(","))
    objects = (
        assets.benchmark_objects()
        if args.objects == "all"
        else tuple(s.strip() for s in args.objects.split(",") if s.strip())
    )
    seeds = parse_seeds(args.seeds)
    folders = {a: _folder(args.out, a) for a in alphas}
    done = None
    for a, folder in folders.items():
        folder.mkdir(parents=True, exist_ok=True)
        keys = {episode_key(r)[:2] for r in read_episodes(folder / "episodes.jsonl")}
        done = keys if done is None else done & keys
        run = {
            "argv": sys.argv,
            "git": git_revision() if args.commit is None else {"commit": args.commit},
            "alpha": a,
            "objects": list(objects),
            "seeds": list(seeds),
            "methods": ["ours"],
            "start": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "note": "prepare and ours' grasp/drive shared across alphas (scripts/alpha_sweep.py)",
        }
        (folder / "run.json").write_text(json.dumps(run, indent=2) + "\n")
    tasks = [(o, s, alphas) for s in seeds for o in objects if (o, s) not in (done or set())]
    log.info("%d pairs to run, %d alphas, %d workers", len(tasks), len(alphas), args.workers)
    writers = {a: EpisodeWriter(folder / "episodes.jsonl") for a, folder in folders.items()}
    t0 = time.perf_counter()
    try:
        ctx = mp.get_context("spawn")
        with ctx.Pool(args.workers, maxtasksperchild=4) as pool:
            for k, (o, s, records) in enumerate(pool.imap_unordered(_work, tasks), 1):
                for a, record in records.items():
                    writers[a].write(record)
                line = ", ".join(f"a={a:g}: {_brief(r)}" for a, r in records.items())
                wall = time.perf_counter() - t0
                log.info("[%d/%d %.0f s] %s seed %d: %s", k, len(tasks), wall, o, s, line)
    finally:
        for w in writers.values():
            w.close()
    for folder in folders.values():
        write_report(folder)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main())
