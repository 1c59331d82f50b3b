"""A/B harness for the physics take (`sim.take.execute_take`): the same delivered states
taken by the code of a baseline commit ("before") and by the working tree ("after"), in one
process, alternating, with the outcome (held / failure) and the wall and CPU time per phase.

1. ``collect``: for every (object, method) at the seed, ``pipeline.prepare`` and
   ``pipeline.episode.run_method``; the take step's ``_execute`` is wrapped so that the state
   it starts from (`HandoverWorld.snapshot`: the delivered state) and the hand pose it
   executes are stored under ``--out``/cases (``<object>-<method>-<k>.pkl`` + ``.bullet``),
   with the pipeline's own outcome of that take.
2. ``compare``: ``--reps`` rounds of before / after (the order alternating per round and
   case; round r perturbs both alike by r no-op collision-pair calls, `_perturb`, which
   shows the outcomes on a knife's edge), every take in a world of its own rebuilt from the
   stored snapshot
   (`HandoverWorld.from_snapshot`); ``compare.json`` (every take) and ``compare.md``
   (the outcome table and the per-phase medians) under ``--out``. ``--profile after`` (or
   ``before``) adds one cProfile of that variant over all cases (``profile-<v>.txt``).

The "before" code is `sim.take` and `sim.receiver_hand` read from git at ``--baseline``
(module names rewritten so that both live in the process).

Usage: nice -n 10 .venv/bin/python -m benchmarks.take_physics collect [--objects mug,...]
    [--methods ours+,ours] [--seed 0] [--out runs/take_physics]
    nice -n 10 .venv/bin/python -m benchmarks.take_physics compare [--reps 1]
    [--baseline 5f1d1bc] [--profile after] [--out runs/take_physics]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pickle
import pstats
import shutil
import statistics
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

OBJECTS = (
    "mug,hammer,cell_phone,knife,toothbrush,pan,flashlight,utah_teapot,cup,toothpaste,"
    "banana,scissors"
)
BASELINE = "5f1d1bc"  # the commit before this work on the take's speed
PHASES = ("checks", "start", "approached", "closed", "released", "end", "total")


# ----------------------------------------------------------------------------- collect
def collect(args) -> None:
    import contacthandover.pipeline.take_step as take_step
    from contacthandover.pipeline.episode import run_method
    from contacthandover.pipeline.prepare import prepare

    cases = Path(args.out) / "cases"
    cases.mkdir(parents=True, exist_ok=True)
    original = take_step._execute
    current: dict = {}

    def wrapped(ep, pose, observer=None):
        world = ep.world
        k = current.setdefault("k", 0)
        current["k"] = k + 1
        name = f"{ep.prepared.object_name}-{ep.method}-{k}"
        snap = world.snapshot()
        shutil.copyfile(snap.path, cases / f"{name}.bullet")
        out = original(ep, pose, observer)
        record = dict(
            name=name,
            object=ep.prepared.object_name,
            method=ep.method,
            seed=ep.prepared.seed,
            motors=snap.motors,
            dynamics=snap.dynamics,
            engine=snap.engine,
            world_config=snap.config,
            placement=snap.placement,
            n_bodies=snap.n_bodies,
            T_world_hand=np.asarray(pose.T_world_hand, float),
            q=np.asarray(pose.q, float),
            physics=ep.config.take.physics,
            pipeline_held=out.held,
            pipeline_failure=out.failure,
            pipeline_timings=dict(out.timings_s),
        )
        (cases / f"{name}.pkl").write_bytes(pickle.dumps(record))
        print(
            f"{name}: held={out.held} failure={out.failure} "
            f"total={out.timings_s.get('total', 0):.2f}s",
            flush=True,
        )
        snap.discard()
        return out

    take_step._execute = wrapped
    for obj in args.objects.split(","):
        t = time.perf_counter()
        try:
            prepared = prepare(obj, args.seed)
        except Exception as exc:  # a preparation that fails is reported, not fatal
            print(f"{obj}: prepare failed ({type(exc).__name__}: {exc})", flush=True)
            continue
        try:
            for method in args.methods.split(","):
                current["k"] = 0
                res = run_method(prepared, method)
                tf = res.to_json().get("take_failure")
                print(f"{obj} {method}: take_failure={tf}", flush=True)
        finally:
            prepared.world.close()
        print(f"{obj}: {time.perf_counter() - t:.1f}s", flush=True)


# ----------------------------------------------------------------------------- compare
def _load_before(baseline: str):
    """`sim.receiver_hand` and `sim.take` as of `baseline`, as modules of their own."""
    mods = {}
    for short in ("receiver_hand", "take"):
        src = subprocess.run(
            ["git", "show", f"{baseline}:src/contacthandover/sim/{short}.py"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        src = src.replace("contacthandover.sim.receiver_hand", "benchmarks._before_receiver_hand")
        name = f"benchmarks._before_{short}"
        mod = types.ModuleType(name)
        mod.__file__ = f"<{baseline}:{short}.py>"
        sys.modules[name] = mod
        exec(compile(src, mod.__file__, "exec"), mod.__dict__)
        mods[short] = mod
    return mods["take"]


def _world(record: dict, cases: Path):
    from contacthandover.sim.world import HandoverWorld, WorldSnapshot

    snap = WorldSnapshot(
        cases / f"{record['name']}.bullet",
        record["motors"],
        record["dynamics"],
        record["engine"],
        record["object"],
        record["seed"],
        record["world_config"],
        record["placement"],
        record["n_bodies"],
    )
    return HandoverWorld.from_snapshot(snap)


def _perturb(world, r: int) -> None:
    """``r`` collision-pair calls that change nothing in the rules (figure link j vs the
    table: on, as it already is); they reorder PyBullet's broadphase, which is enough to
    move a take's outcome where it is on a knife's edge (measured: the hammer's drift 4.5 ->
    0.0014 mm for one such call)."""
    import pybullet as pb

    for j in range(r):
        pb.setCollisionFilterPair(
            world.human.body, world.table, j, -1, 1, physicsClientId=world.client
        )


def _run(take_mod, record, cases: Path, profiler=None, perturb: int = 0) -> dict:
    """One take of `record` by `take_mod` in a world of its own, rebuilt from the stored
    snapshot (a state restored in a used client does not replay exactly: its motor commands
    and contact history stay)."""
    world = _world(record, cases)
    _perturb(world, perturb)
    cpu, wall = time.process_time(), time.perf_counter()
    if profiler is not None:
        profiler.enable()
    try:
        out = take_mod.execute_take(
            world,
            record["T_world_hand"],
            record["q"],
            record["physics"],
            rng=np.random.default_rng([record["seed"], 23]),
        )
    finally:
        if profiler is not None:
            profiler.disable()
        world.close()
    return dict(
        held=bool(out.held),
        failure=out.failure,
        drift_mm=None if out.drift_m is None else 1000 * out.drift_m,
        drift_deg=out.drift_deg,
        settle_mm=None if out.settle_m is None else 1000 * out.settle_m,
        robot_contact=bool(out.robot_contact_before_release),
        person_contact=bool(out.person_contact),
        in_hand=out.in_hand,
        wall_s=time.perf_counter() - wall,
        cpu_s=time.process_time() - cpu,
        phases_s=dict(out.timings_s),
    )


def compare(args) -> None:
    from contacthandover.sim import take as after

    before = _load_before(args.baseline)
    variants = {"before": before, "after": after}
    out_dir = Path(args.out)
    cases = out_dir / "cases"
    records = [pickle.loads(p.read_bytes()) for p in sorted(cases.glob("*.pkl"))]
    if args.only:
        records = [r for r in records if any(s in r["name"] for s in args.only.split(","))]
    load = Path("/proc/loadavg").read_text().split()[:3]
    print(f"{len(records)} cases, load {' '.join(load)}", flush=True)
    rows = []
    profilers = {v: cProfile.Profile() for v in (args.profile or "").split(",") if v}
    for i, rec in enumerate(records):
        runs = {"before": [], "after": []}
        for r in range(args.reps):
            order = ("before", "after") if (i + r) % 2 == 0 else ("after", "before")
            for v in order:
                runs[v].append(_run(variants[v], rec, cases, perturb=r))
        for v, prof in profilers.items():
            _run(variants[v], rec, cases, prof)
        row = dict(
            name=rec["name"],
            pipeline_held=rec["pipeline_held"],
            pipeline_failure=rec["pipeline_failure"],
            runs=runs,
        )
        rows.append(row)
        b, a = runs["before"][0], runs["after"][0]
        print(
            f"{rec['name']:28s} before {str(b['held']):5s} {str(b['failure']):16s} "
            f"{b['wall_s']:5.2f}s | after {str(a['held']):5s} {str(a['failure']):16s} "
            f"{a['wall_s']:5.2f}s  drift {b['drift_mm']} -> {a['drift_mm']}",
            flush=True,
        )
    load_end = Path("/proc/loadavg").read_text().split()[:3]
    (out_dir / "compare.json").write_text(
        json.dumps(
            dict(load_start=load, load_end=load_end, baseline=args.baseline, rows=rows),
            indent=1,
            default=float,
        )
    )
    md = _table(rows, load, load_end, args)
    (out_dir / "compare.md").write_text(md)
    print(md)
    for v, prof in profilers.items():
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(40)
        (out_dir / f"profile-{v}.txt").write_text(s.getvalue())
        print(s.getvalue()[:6000])


def _fmt(x, spec=".1f") -> str:
    return "-" if x is None else format(x, spec)


def _table(rows, load, load_end, args) -> str:
    lines = [
        f"Take A/B: before = {args.baseline}, after = working tree; {args.reps} round(s), "
        f"alternating; load {' '.join(load)} -> {' '.join(load_end)}",
        "",
        "| case | pipeline | before: failure per round | after: failure per round "
        "| drift mm before / after (round 0) | wall s before / after | cpu s before / after |",
        "|---|---|---|---|---|---|---|",
    ]
    flips = 0
    for row in rows:
        b, a = row["runs"]["before"], row["runs"]["after"]
        fb = [x["failure"] or "held" for x in b]
        fa = [x["failure"] or "held" for x in a]
        same = sorted(fb) == sorted(fa)
        flips += not same
        mb = statistics.median(x["wall_s"] for x in b)
        ma = statistics.median(x["wall_s"] for x in a)
        cb = statistics.median(x["cpu_s"] for x in b)
        ca = statistics.median(x["cpu_s"] for x in a)
        lines.append(
            f"| {row['name']} | {row['pipeline_failure'] or 'held'} | {', '.join(fb)} | "
            f"{', '.join(fa)}{'' if same else ' **differs**'} | {_fmt(b[0]['drift_mm'])} / "
            f"{_fmt(a[0]['drift_mm'])} | {mb:.2f} / {ma:.2f} | {cb:.2f} / {ca:.2f} |"
        )
    lines += [
        "",
        f"cases whose outcomes over the rounds differ: {flips} of {len(rows)}",
        "",
        "| phase (median over takes, wall s) | before | after |",
        "|---|---|---|",
    ]
    for ph in PHASES:
        vals = {}
        for v in ("before", "after"):
            xs = [x["phases_s"][ph] for row in rows for x in row["runs"][v] if ph in x["phases_s"]]
            vals[v] = statistics.median(xs) if xs else None
        lines.append(f"| {ph} | {_fmt(vals['before'], '.3f')} | {_fmt(vals['after'], '.3f')} |")
    for key in ("wall_s", "cpu_s"):
        vals = [
            statistics.median(x[key] for row in rows for x in row["runs"][v])
            for v in ("before", "after")
        ]
        lines.append(f"| execute_take {key} | {vals[0]:.3f} | {vals[1]:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("mode", choices=("collect", "compare"))
    p.add_argument("--objects", default=OBJECTS)
    p.add_argument("--methods", default="ours+,ours")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/take_physics")
    p.add_argument(
        "--reps", type=int, default=1, help="rounds; round r adds r no-op pair calls (`_perturb`)"
    )
    p.add_argument("--baseline", default=BASELINE)
    p.add_argument("--profile", default="")
    p.add_argument("--only", default="", help="comma-separated substrings of case names")
    args = p.parse_args(argv)
    collect(args) if args.mode == "collect" else compare(args)


if __name__ == "__main__":
    main()
