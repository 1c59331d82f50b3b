"""Grasp quality table (issue 7): grasp success after execution and mean occlusion O of the
executed grasp, `ours` (ranked by C) against `a1` (ranked by S), over objects x seeds.

Per (object, seed): `pipeline.prepare` (16-view TSDF -> VoxNet contacts -> DBSCAN cluster
C_pred; head-camera cloud -> Contact-GraspNet, contacts on the object, S >= 0.23; Panda->Fetch
poses; rankings by C and by S), then `execute_ranked_grasps` from the same saved world state
for each method.

    .venv/bin/python scripts/grasp_success.py --objects mug,apple --seeds 0 --out runs/grasp_success
    .venv/bin/python scripts/grasp_success.py --out runs/grasp_success   # 27 objects x 5 seeds

Rows are appended to OUT/episodes.jsonl (finished (object, seed) pairs are skipped on a rerun);
OUT/table.md and OUT/table.csv are rewritten from that file at the end.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import time
from pathlib import Path

import numpy as np

from contacthandover import assets
from contacthandover.errors import ContactHandoverError

log = logging.getLogger("grasp_success")


def run_pair(name: str, seed: int, max_attempts: int) -> list[dict]:
    """Both methods on one (object, seed), from `pipeline.prepare`'s shared state."""
    from contacthandover import pipeline
    from contacthandover.sim.grasp_execution import execute_ranked_grasps

    t0 = time.perf_counter()
    prepared = pipeline.prepare(name, seed)
    try:
        world = prepared.world
        base = {
            "object": name,
            "seed": seed,
            "contact_source": "voxnet cluster"
            + (f" (fallback {prepared.cluster.fallback})" if prepared.cluster.fallback else ""),
            "n_grasps": len(prepared.grasps),
            "cluster_size": len(prepared.cluster),
            "prepare_s": time.perf_counter() - t0,
        }
        rows = []
        if len(prepared.grasps) == 0:
            for method in ("ours", "a1"):
                rows.append(
                    {
                        **base,
                        "method": method,
                        "success": False,
                        "executed_index": None,
                        "O": None,
                        "S": None,
                        "attempts": [],
                        "failure": "no grasp on the object above the score threshold",
                    }
                )
            return rows
        for method, key in (("ours", "combined"), ("a1", "score")):
            ranking = prepared.ranking(dataclasses.replace(prepared.config.rerank, rank_by=key))
            world.restore_state(prepared.state_id)
            world.fetch.hold_position()
            t1 = time.perf_counter()
            ex = execute_ranked_grasps(
                world,
                prepared.T_world_gripper,
                prepared.grasps.widths_m,
                ranking.order,
                rng=np.random.default_rng([seed, len(rows)]),
                max_attempts=max_attempts,
            )
            k = ex.executed_index
            rows.append(
                {
                    **base,
                    "method": method,
                    "success": bool(ex.success),
                    "executed_index": k,
                    "O": None if k is None else float(ranking.O[k]),
                    "S": None if k is None else float(ranking.S[k]),
                    "O_first_ranked": float(ranking.O[ranking.order[0]]),
                    "attempts": ex.attempts_json(),
                    "failure": ex.failure,
                    "execution_s": time.perf_counter() - t1,
                }
            )
        return rows
    finally:
        prepared.close()


def write_table(out: Path) -> str:
    rows = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines() if x]
    lines = [
        "| method | episodes | grasp success | mean O executed (successful) | "
        "mean O first-ranked | mean attempts | no grasp / stage error | contact sources |",
        "|---|---|---|---|---|---|---|---|",
    ]
    csv = ["method,episodes,success_rate,mean_O_executed,mean_O_first_ranked,mean_attempts"]
    for method in ("ours", "a1"):
        r = [x for x in rows if x["method"] == method]
        if not r:
            continue
        succ = np.mean([x["success"] for x in r])
        o = [x["O"] for x in r if x["success"] and x["O"] is not None]
        o1 = [x["O_first_ranked"] for x in r if x.get("O_first_ranked") is not None]
        att = np.mean([sum(a["outcome"] != "skipped_table" for a in x["attempts"]) for x in r])
        src = sorted({str(x["contact_source"]) for x in r})
        n_none = sum(not x["attempts"] for x in r)
        mo = float(np.mean(o)) if o else float("nan")
        mo1 = float(np.mean(o1)) if o1 else float("nan")
        lines.append(
            f"| {method} | {len(r)} | {succ * 100:.1f} % | {mo:.3f} | {mo1:.3f} | "
            f"{att:.2f} | {n_none} | {', '.join(src)} |"
        )
        csv.append(f"{method},{len(r)},{succ:.4f},{mo:.4f},{mo1:.4f},{att:.3f}")
    pairs = sorted({(x["object"], x["seed"]) for x in rows})
    text = "\n".join(lines) + f"\n\n{len(pairs)} (object, seed) pairs.\n"
    (out / "table.md").write_text(text)
    (out / "table.csv").write_text("\n".join(csv) + "\n")
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default="", help="comma list (default: the benchmark objects)")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--max-attempts", type=int, default=10)
    ap.add_argument("--out", type=Path, default=Path("runs/grasp_success"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    objects = args.objects.split(",") if args.objects else list(assets.benchmark_objects())
    seeds = [int(s) for s in args.seeds.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "episodes.jsonl"
    done = set()
    if path.is_file():
        for line in path.read_text().splitlines():
            if line:
                r = json.loads(line)
                done.add((r["object"], r["seed"]))
    for seed in seeds:  # seed-major: an interrupted run still covers every object
        for name in objects:
            if (name, seed) in done:
                continue
            t0 = time.perf_counter()
            try:
                rows = run_pair(name, seed, args.max_attempts)
            except Exception as exc:  # noqa: BLE001 - record any stage's crash, go on
                if not isinstance(exc, ContactHandoverError):
                    log.exception("%s seed %d crashed", name, seed)
                why = f"{type(exc).__name__}: {exc}"
                rows = [
                    {
                        "object": name,
                        "seed": seed,
                        "method": m,
                        "success": False,
                        "executed_index": None,
                        "O": None,
                        "S": None,
                        "attempts": [],
                        "contact_source": None,
                        "failure": f"stage error: {why}",
                    }
                    for m in ("ours", "a1")
                ]
            with open(path, "a") as f:
                for r in rows:
                    f.write(json.dumps(r) + "\n")
            summary = ", ".join(
                f"{r['method']} {'ok' if r['success'] else 'FAIL'} O={r['O']} "
                f"({len(r['attempts'])} att)"
                for r in rows
            )
            print(f"{name} seed {seed}: {summary}  [{time.perf_counter() - t0:.0f} s]", flush=True)
    print(write_table(args.out))


if __name__ == "__main__":
    main()
