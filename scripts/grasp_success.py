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


def run_pair(name: str, seed: int, max_attempts: int, grasps=(None,)) -> list[list[dict]]:
    """Both methods on one (object, seed), from `pipeline.prepare`'s shared state, once per
    `GraspExecutionConfig` of `grasps` (None: the prepared config's): one row list each."""
    from contacthandover import pipeline

    t0 = time.perf_counter()
    prepared = pipeline.prepare(name, seed)
    try:
        base = {
            "object": name,
            "seed": seed,
            "contact_source": "voxnet cluster"
            + (f" (fallback {prepared.cluster.fallback})" if prepared.cluster.fallback else ""),
            "n_grasps": len(prepared.grasps),
            "selection": dict(prepared.grasps.selection),
            "cluster_size": len(prepared.cluster),
            "prepare_s": time.perf_counter() - t0,
        }
        return [_run_methods(prepared, base, seed, max_attempts, g) for g in grasps]
    finally:
        prepared.close()


def _run_methods(prepared, base: dict, seed: int, max_attempts: int, grasp) -> list[dict]:
    """The rows of both methods on `prepared` under the grasp config `grasp`."""
    from contacthandover.sim.grasp_execution import execute_ranked_grasps

    world = prepared.world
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
            config=prepared.config.grasp if grasp is None else grasp,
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


def write_table(out: Path) -> str:
    rows = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines() if x]
    lines = [
        "| method | episodes | grasp success | mean O executed (successful) | "
        "mean O first-ranked | mean physics attempts | no grasp / stage error | contact sources |",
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
        att = np.mean([sum(a["outcome"] in PHYSICS for a in x["attempts"]) for x in r])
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
    text += "\n" + object_table(rows)
    (out / "table.md").write_text(text)
    (out / "table.csv").write_text("\n".join(csv) + "\n")
    return text


PHYSICS = ("success", "missed", "slipped")  # outcomes of an attempt with physics
# decided before any physics step (the code before issue 28 decided these without physics
# too, but counted ik_failed and collision as attempts)
SKIPS = ("ik_failed", "collision", "empty", "invalid", "skipped_table")


def _attempt_counts(rows: list[dict]) -> dict:
    """Counts over the rows' attempts: each outcome, the physics attempts, the episodes and
    the lost ones, and the per-episode medians of the execution time and of its physics."""
    out: dict = {"episodes": len(rows), "lost": sum(not r["success"] for r in rows)}
    for key in (*PHYSICS, *SKIPS):
        out[key] = sum(a["outcome"] == key for r in rows for a in r["attempts"])
    out["physics"] = sum(out[k] for k in PHYSICS)
    phys = [
        sum(a["seconds"] for a in r["attempts"] if a["outcome"] in PHYSICS)
        for r in rows
        if r["attempts"]
    ]
    ex = [r["execution_s"] for r in rows if r.get("execution_s") is not None]
    out["physics_s"] = float(np.median(phys)) if phys else float("nan")
    out["execution_s"] = float(np.median(ex)) if ex else float("nan")
    return out


def _pct(a: int, b: int) -> str:
    return f"{100 * a / b:.0f} %" if b else "-"


def object_table(rows: list[dict]) -> str:
    """Markdown: per object (both methods, all seeds) and overall: the physics attempts,
    how many held, the candidates skipped before physics (IK, collision with the object or
    of a robot link, nothing between the fingers, the table), misses, slips, physics
    attempts per episode, held per attempt also counting IK failures and collisions as
    attempts (the pre-issue-28 reading), lost episodes and the per-episode medians of the
    execution and physics seconds."""
    head = (
        "| object | episodes | attempts | held | held / attempt | misses | slips | "
        "IK-skipped | collision-skipped | empty-skipped | table skips | attempts / episode | "
        "held / (attempts + IK + collision) | lost | median execution s | median physics s |\n"
        + "|---" * 16
        + "|"
    )
    lines = [head]
    objects = sorted({r["object"] for r in rows})
    for name in [*objects, "all"]:
        r = rows if name == "all" else [x for x in rows if x["object"] == name]
        c = _attempt_counts(r)
        n = max(c["episodes"], 1)
        old = c["physics"] + c["ik_failed"] + c["collision"]
        label = f"**{name}**" if name == "all" else name
        lines.append(
            f"| {label} | {c['episodes']} | {c['physics']} | {c['success']} | "
            f"{_pct(c['success'], c['physics'])} | {c['missed']} | {c['slipped']} | "
            f"{c['ik_failed']} | {c['collision']} | {c['empty']} | {c['skipped_table']} | "
            f"{c['physics'] / n:.2f} | {_pct(c['success'], old)} | {c['lost']} | "
            f"{c['execution_s']:.1f} | {c['physics_s']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default="", help="comma list (default: the benchmark objects)")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--max-attempts", type=int, default=10)
    ap.add_argument("--out", type=Path, default=Path("runs/grasp_success"))
    ap.add_argument("--tables-only", action="store_true", help="rewrite OUT's tables, run none")
    ap.add_argument(
        "--grip-centring",
        default="",
        help="GraspExecutionConfig.grip_centring_n_per_m (N/m; 0: no finger centring); a "
        "comma list runs each from the same prepare, into OUT/centring_<value>",
    )
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    if args.tables_only:
        print(write_table(args.out))
        return
    objects = args.objects.split(",") if args.objects else list(assets.benchmark_objects())
    seeds = [int(s) for s in args.seeds.split(",")]
    grasps, outs = [None], [args.out]
    if args.grip_centring:
        from contacthandover.sim.config import GraspExecutionConfig

        values = [float(v) for v in args.grip_centring.split(",")]
        grasps = [GraspExecutionConfig(grip_centring_n_per_m=v) for v in values]
        if len(values) > 1:  # one prepare per (object, seed), each setting in its folder
            outs = [args.out / f"centring_{v:g}" for v in values]
    done = None
    for out in outs:
        out.mkdir(parents=True, exist_ok=True)
        pairs = set()
        if (out / "episodes.jsonl").is_file():
            for line in (out / "episodes.jsonl").read_text().splitlines():
                if line:
                    r = json.loads(line)
                    pairs.add((r["object"], r["seed"]))
        done = pairs if done is None else done & pairs
    for seed in seeds:  # seed-major: an interrupted run still covers every object
        for name in objects:
            if (name, seed) in done:
                continue
            t0 = time.perf_counter()
            try:
                results = run_pair(name, seed, args.max_attempts, grasps)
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
                results = [rows] * len(outs)
            for out, rows in zip(outs, results, strict=True):
                with open(out / "episodes.jsonl", "a") as f:
                    for r in rows:
                        f.write(json.dumps(r) + "\n")
                summary = ", ".join(
                    f"{r['method']} {'ok' if r['success'] else 'FAIL'} O={r['O']} "
                    f"({len(r['attempts'])} att)"
                    for r in rows
                )
                print(f"{name} seed {seed} [{out.name}]: {summary}", flush=True)
            print(f"  [{time.perf_counter() - t0:.0f} s]", flush=True)
    for out in outs:
        print(out)
        print(write_table(out))


if __name__ == "__main__":
    main()
