"""Per-stage profile of a small benchmark sweep: where the wall time of Table I goes.

Runs every (object, seed) task in this process the way a benchmark worker does
(`contacthandover.benchmark.tasks.run_task` on the default pipeline: ``prepare`` with the
episode folder, every method, ``release``), one torch thread like a worker, and collects
each episode's ``timings_s``: the shared ``shared_*`` stages once per (object, seed), the
method stages per episode, plus the time no stage covers (``prepare (untimed)``: the
episode folder's arrays and contacts.png; ``episode (untimed)``: restore, records, files).
Every PyBullet call is timed too and charged to the innermost stage running
(`StageTimer.active`), named as the records name it: ``shared_<stage>`` while ``prepare``
runs (`Phase`: ``prepare`` and the episodes both have a ``world`` stage), ``<stage>`` in an
episode; outside every stage, to ``prepare (untimed)`` or ``episode (untimed)``. These are
the physics phases (stage x PyBullet function) of the second table and the "in PyBullet"
column (a stage's time inside PyBullet calls, at most 100 % of it).

Writes into ``--out``: ``profile.md`` (the tables), ``profile.png`` (bar charts),
``profile.json`` (every figure) and ``episodes.jsonl`` (the episode records, to compare
the numbers of two runs); prints the tables.

Usage: .venv/bin/python -m benchmarks.profile_sweep [--objects mug,apple] [--seeds 0]
    [--methods all] [--out runs/profile] [--pictures]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path

DEFAULTS = dict(objects="mug,apple,flashlight,scissors", seeds="0,3", methods="all")


# ---------------------------------------------------------------- PyBullet call timing


class Phase:
    """Whether ``prepare`` (the shared work of an (object, seed)) is running: wraps the
    pipeline's ``prepare`` (looked up on the module at call time by `run_task`)."""

    def __init__(self) -> None:
        self.preparing = False
        self._original = None

    def install(self) -> None:
        import contacthandover.pipeline as pipeline

        fn = self._original = pipeline.prepare

        @functools.wraps(fn)  # run_task reads its signature
        def prepare(*args, **kwargs):
            self.preparing = True
            try:
                return fn(*args, **kwargs)
            finally:
                self.preparing = False

        pipeline.prepare = prepare

    def uninstall(self) -> None:
        import contacthandover.pipeline as pipeline

        if self._original is not None:
            pipeline.prepare, self._original = self._original, None

    def stage(self, active: list[str]) -> str:
        """The profile's name of the innermost running stage (the records' names)."""
        if self.preparing:
            return f"shared_{active[-1]}" if active else "prepare (untimed)"
        return active[-1] if active else "episode (untimed)"


class PybulletTracer:
    """Wraps every function of the ``pybullet`` module (the sim modules call them as
    ``pb.<name>`` at call time) to add its wall time to ``(stage, name)``, the stage named
    by `Phase.stage`. A PyBullet call made inside another traced one (a wrapper that calls
    the module again) is counted once, in the outer call."""

    def __init__(self, phase: Phase | None = None) -> None:
        self.seconds: dict[tuple[str, str], float] = defaultdict(float)
        self.calls: dict[tuple[str, str], int] = defaultdict(int)
        self._originals: dict[str, object] = {}
        self.phase = phase or Phase()
        self._depth = 0

    def install(self) -> None:
        import pybullet as pb

        from contacthandover.pipeline.prepared import StageTimer

        active = StageTimer.active
        for name in dir(pb):
            fn = getattr(pb, name)
            if name.startswith("_") or not callable(fn) or isinstance(fn, type):
                continue
            self._originals[name] = fn
            setattr(pb, name, self._wrap(name, fn, active))

    def _wrap(self, name: str, fn, active: list[str]):
        seconds, calls, clock, stage = self.seconds, self.calls, time.perf_counter, self.phase.stage

        def traced(*args, **kwargs):
            if self._depth:
                return fn(*args, **kwargs)
            self._depth += 1
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                self._depth -= 1
                key = (stage(active), name)
                seconds[key] += clock() - t0
                calls[key] += 1

        return traced

    def uninstall(self) -> None:
        import pybullet as pb

        for name, fn in self._originals.items():
            setattr(pb, name, fn)
        self._originals.clear()


# (module, function, label): work outside every stage, timed as its own row (exclusive of
# the spans nested in it); the label says which untimed remainder it is carved out of
SPANS = (
    ("contacthandover.pipeline.run_folder", "write_shared", "prepare: episode folder files"),
    ("contacthandover.pipeline.pictures", "contacts_figure", "prepare: contacts.png"),
    ("contacthandover.pipeline.episode", "write_method", "episode: result and grasp files"),
)


class Spans:
    """Times the `SPANS` functions (exclusive of nested spans), each pushed on
    `StageTimer.active` while it runs so that its PyBullet calls are charged to it."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self._originals: list[tuple[object, str, object]] = []
        self._children: list[float] = []

    def install(self) -> None:
        import importlib

        from contacthandover.pipeline.prepared import StageTimer

        for module_name, attr, label in SPANS:
            module = importlib.import_module(module_name)
            fn = getattr(module, attr)
            self._originals.append((module, attr, fn))
            setattr(module, attr, self._wrap(label, fn, StageTimer.active))

    def _wrap(self, label: str, fn, active: list[str]):
        def timed(*args, **kwargs):
            active.append(label)
            self._children.append(0.0)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                self.seconds[label] += dt - self._children.pop()
                active.pop()
                if self._children:
                    self._children[-1] += dt

        return timed

    def uninstall(self) -> None:
        for module, attr, fn in self._originals:
            setattr(module, attr, fn)
        self._originals.clear()


class LoadSampler(threading.Thread):
    """The 1-minute load average every ``period_s`` while the sweep runs."""

    def __init__(self, period_s: float = 10.0) -> None:
        super().__init__(daemon=True)
        self.period_s, self.samples = period_s, [os.getloadavg()[0]]
        self._stop_event = threading.Event()

    def run(self) -> None:
        while not self._stop_event.wait(self.period_s):
            self.samples.append(os.getloadavg()[0])

    def stop(self) -> dict:
        self._stop_event.set()
        self.samples.append(os.getloadavg()[0])
        return {
            "start": self.samples[0],
            "mean": statistics.fmean(self.samples),
            "max": max(self.samples),
            "end": self.samples[-1],
        }


# ---------------------------------------------------------------- the sweep


@dataclass
class Profile:
    """What the sweep measured: stage -> seconds per call, per-method episode wall times."""

    stages: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    per_method: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    prepare_s: list[float] = field(default_factory=list)
    records: list[dict] = field(default_factory=list)
    wall_s: float = 0.0

    def add_task(self, records: list[dict], spans: dict[str, float]) -> None:
        """The records of one (object, seed): shared stages once, method stages each;
        ``spans``: the `Spans` seconds of this task, carved out of the untimed rows."""
        for label, seconds in spans.items():
            self.stages[label].append(seconds)
        span_prepare = sum(v for k, v in spans.items() if k.startswith("prepare: "))
        span_episode = sum(v for k, v in spans.items() if k.startswith("episode: "))
        shared = {
            k[len("shared_") :]: v
            for k, v in records[0].get("timings_s", {}).items()
            if k.startswith("shared_")
        }
        prepare_s = records[0]["bench"]["prepare_s"]
        self.prepare_s.append(prepare_s)
        for key, value in shared.items():
            self.stages[f"shared_{key}"].append(value)
        self.stages["prepare (untimed)"].append(prepare_s - sum(shared.values()) - span_prepare)
        for record in records:
            timings = record.get("timings_s", {})
            run_s = record["bench"]["run_s"]
            self.per_method[record["method"]].append(run_s)
            own = {k: v for k, v in timings.items() if not k.startswith("shared_")}
            own.pop("total", None)
            for key, value in own.items():
                self.stages[key].append(value)
            self.stages["episode (untimed)"].append(
                run_s - sum(own.values()) - span_episode / len(records)
            )
            self.records.append(record)


def run_sweep(objects, seeds, methods, config, out: Path, spans: Spans) -> Profile:
    """Every (object, seed) task in this process, as a worker runs it."""
    from contacthandover.benchmark.tasks import Task, episode_dir_name, run_task

    profile = Profile()
    t0 = time.perf_counter()
    for obj in objects:
        for seed in seeds:
            records: list[dict] = []
            folder = out / "episodes" / episode_dir_name(obj, seed)
            task = Task(obj, seed, tuple(methods), str(folder), config)
            before = dict(spans.seconds)
            t1 = time.perf_counter()
            run_task("contacthandover.pipeline", task, records.append)
            profile.add_task(records, {k: v - before.get(k, 0.0) for k, v in spans.seconds.items()})
            ok = sum(1 for r in records if r.get("failure") is None)
            print(
                f"  {obj} seed {seed}: {time.perf_counter() - t1:6.1f} s, "
                f"{ok}/{len(records)} delivered",
                flush=True,
            )
    profile.wall_s = time.perf_counter() - t0
    return profile


# ---------------------------------------------------------------- tables


def stage_rows(profile: Profile) -> list[dict]:
    """One row per stage (shared first, then the episode's, each by total time), plus the
    sweep's own overhead; shares of the sweep's wall time."""
    wall = profile.wall_s
    covered = sum(profile.prepare_s) + sum(sum(v) for v in profile.per_method.values())
    rows = [
        {
            "stage": name,
            "calls": len(values),
            "total_s": sum(values),
            "share": sum(values) / wall,
            "median_s": statistics.median(values),
        }
        for name, values in profile.stages.items()
        if values
    ]
    rows.sort(key=lambda r: (not r["stage"].startswith(("shared_", "prepare")), -r["total_s"]))
    rows.append(
        {
            "stage": "sweep overhead",
            "calls": 1,
            "total_s": wall - covered,
            "share": (wall - covered) / wall,
            "median_s": wall - covered,
        }
    )
    return rows


def physics_rows(profile: Profile, tracer: PybulletTracer, top: int = 25) -> list[dict]:
    """The ``top`` (stage, PyBullet function) pairs by time, with their share of the wall
    time and of their stage's time."""
    wall = profile.wall_s
    stage_total = {k: sum(v) for k, v in profile.stages.items()}
    rows = []
    for (stage, name), seconds in tracer.seconds.items():
        of_stage = stage_total.get(stage)
        rows.append(
            {
                "stage": stage,
                "function": name,
                "calls": tracer.calls[(stage, name)],
                "total_s": seconds,
                "share": seconds / wall,
                "share_of_stage": seconds / of_stage if of_stage else None,
            }
        )
    rows.sort(key=lambda r: -r["total_s"])
    return rows[:top]


def pybullet_share(tracer: PybulletTracer, profile: Profile) -> dict[str, float]:
    """Per stage, the share of its time spent inside PyBullet calls (the untimed rows: of
    their whole time, the `Spans` carved out of them included)."""
    inside: dict[str, float] = defaultdict(float)
    for (stage, _), seconds in tracer.seconds.items():
        inside[stage] += seconds
    totals = {name: sum(values) for name, values in profile.stages.items()}
    for untimed, prefix in (("prepare (untimed)", "prepare: "), ("episode (untimed)", "episode: ")):
        if untimed in totals:
            totals[untimed] += sum(v for k, v in totals.items() if k.startswith(prefix))
            for k in [k for k in inside if k.startswith(prefix)]:
                inside[untimed] += inside[k]
    return {
        name: inside[name] / total for name, total in totals.items() if total > 0 and name in inside
    }


def method_table(profile: Profile) -> list[str]:
    """Markdown lines: per method, its episodes' median wall time and the median time of each
    episode stage (0 where the episode skipped it or restored it from an earlier method)."""
    stages = [
        r["stage"]
        for r in stage_rows(profile)
        if not r["stage"].startswith(("shared_", "prepare", "sweep", "episode"))
        and r["total_s"] >= 0.001 * profile.wall_s
    ]
    lines = [
        "## Methods (median s per episode; 0: skipped, or shared with an earlier method)",
        "",
        "| method | episodes | median s | total s | " + " | ".join(stages) + " |",
        "|---|" + "---:|" * (3 + len(stages)),
    ]
    for method, values in profile.per_method.items():
        timings = [r.get("timings_s", {}) for r in profile.records if r["method"] == method]
        cells = [f"{statistics.median(t.get(st, 0.0) for t in timings):.2f}" for st in stages]
        lines.append(
            f"| {method} | {len(values)} | {statistics.median(values):.2f} | {sum(values):.1f} | "
            + " | ".join(cells)
            + " |"
        )
    return lines


def markdown(profile: Profile, tracer: PybulletTracer, header: dict) -> str:
    """profile.md: the run's settings, the stage table, the per-method table and the
    physics phases."""
    lines = [f"# Sweep profile ({header['objects']}; seeds {header['seeds']})", ""]
    lines += [f"- {k}: {v}" for k, v in header.items()]
    inside = pybullet_share(tracer, profile)
    lines += [
        "",
        "## Stages (share of the sweep's wall time)",
        "",
        "| stage | calls | total s | share of wall | median per call s | in PyBullet |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in stage_rows(profile):
        pb_share = inside.get(r["stage"])
        pb_text = f"{100 * pb_share:.0f} %" if pb_share is not None else ""
        lines.append(
            f"| {r['stage']} | {r['calls']} | {r['total_s']:.1f} | {100 * r['share']:.1f} % "
            f"| {r['median_s']:.3f} | {pb_text} |"
        )
    lines += ["", *method_table(profile)]
    lines += [
        "",
        "## Physics phases (stage x PyBullet function, the 25 largest)",
        "",
        "| stage | PyBullet function | calls | total s | share of wall | share of stage |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in physics_rows(profile, tracer):
        of_stage = "" if r["share_of_stage"] is None else f"{100 * r['share_of_stage']:.0f} %"
        lines.append(
            f"| {r['stage']} | {r['function']} | {r['calls']} | {r['total_s']:.1f} "
            f"| {100 * r['share']:.1f} % | {of_stage} |"
        )
    return "\n".join(lines) + "\n"


def bar_chart(profile: Profile, tracer: PybulletTracer, path: Path) -> None:
    """profile.png: the stages' and the physics phases' shares of the wall time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = [r for r in stage_rows(profile) if r["total_s"] > 0]
    phases = physics_rows(profile, tracer, top=15)
    fig, axes = plt.subplots(1, 2, figsize=(14, 0.32 * max(len(stages), len(phases)) + 1.5))
    for ax, rows, label, title in (
        (axes[0], stages, lambda r: r["stage"], "stages"),
        (axes[1], phases, lambda r: f"{r['stage']}: {r['function']}", "physics phases"),
    ):
        rows = rows[::-1]
        colours = [
            "tab:blue" if label(r).startswith(("shared_", "prepare")) else "tab:orange"
            for r in rows
        ]
        ax.barh([label(r) for r in rows], [100 * r["share"] for r in rows], color=colours)
        ax.set_xlabel("share of the sweep's wall time (%)")
        ax.set_title(f"{title} (blue: once per (object, seed))")
        ax.tick_params(axis="y", labelsize=8)
    fig.suptitle(f"sweep profile: {profile.wall_s:.0f} s wall, {len(profile.records)} episodes")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------- main


def _git_revision() -> str:
    try:
        rev = subprocess.check_output(["git", "rev-parse", "--short", "HEAD"], text=True).strip()
        dirty = subprocess.call(["git", "diff", "--quiet", "HEAD"]) != 0
        return rev + (" (uncommitted changes in the tree)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_outputs(out: Path, profile: Profile, tracer: PybulletTracer, header: dict) -> str:
    """profile.md/.png/.json and episodes.jsonl into ``out``; returns the markdown."""
    from contacthandover.benchmark.episodes import to_jsonable

    text = markdown(profile, tracer, header)
    (out / "profile.md").write_text(text)
    bar_chart(profile, tracer, out / "profile.png")
    data = {
        "header": header,
        "stages": stage_rows(profile),
        "stage_values_s": dict(profile.stages),
        "per_method_s": dict(profile.per_method),
        "prepare_s": profile.prepare_s,
        "wall_s": profile.wall_s,
        "physics": physics_rows(profile, tracer, top=10_000),
    }
    (out / "profile.json").write_text(json.dumps(to_jsonable(data), indent=1))
    with open(out / "episodes.jsonl", "w") as f:
        for record in profile.records:
            f.write(json.dumps(to_jsonable(record)) + "\n")
    return text


def load_outputs(out: Path) -> tuple[Profile, PybulletTracer, dict]:
    """The profile, PyBullet timings and header of an earlier run from its profile.json and
    episodes.jsonl (``--redraw``)."""
    data = json.loads((out / "profile.json").read_text())
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    profile = Profile(records=records, wall_s=float(data.get("wall_s", data["header"]["wall s"])))
    profile.stages.update({k: list(v) for k, v in data["stage_values_s"].items()})
    profile.per_method.update({k: list(v) for k, v in data["per_method_s"].items()})
    tasks = {(r["object"], r["seed"]): r["bench"]["prepare_s"] for r in records}
    profile.prepare_s = data.get("prepare_s") or list(tasks.values())
    tracer = PybulletTracer()
    for row in data["physics"]:
        tracer.seconds[(row["stage"], row["function"])] = row["total_s"]
        tracer.calls[(row["stage"], row["function"])] = row["calls"]
    return profile, tracer, data["header"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default=DEFAULTS["objects"])
    parser.add_argument("--seeds", default=DEFAULTS["seeds"], help="e.g. 0,3 or 0-4")
    parser.add_argument("--methods", default=DEFAULTS["methods"], help="'all' or a comma list")
    parser.add_argument("--out", type=Path, default=Path("runs/profile"))
    parser.add_argument("--pictures", action="store_true", help="draw the episode pictures")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (a worker: 1)")
    parser.add_argument(
        "--redraw", action="store_true", help="redraw --out's tables and chart from its files"
    )
    args = parser.parse_args(argv)
    if args.redraw:
        print(write_outputs(args.out, *load_outputs(args.out)))
        return 0

    import torch

    from contacthandover import methods as registry
    from contacthandover.benchmark.tasks import parse_seeds
    from contacthandover.config import PipelineConfig
    from contacthandover.runtime import setup_logging

    setup_logging("WARNING")
    torch.set_num_threads(args.threads)
    objects = [o.strip() for o in args.objects.split(",") if o.strip()]
    seeds, method_names = parse_seeds(args.seeds), registry.parse_methods(args.methods)
    config = replace(PipelineConfig(), save_pictures=args.pictures)
    args.out.mkdir(parents=True, exist_ok=True)
    header = {
        "objects": ",".join(objects),
        "seeds": ",".join(map(str, seeds)),
        "methods": ",".join(method_names),
        "pictures": args.pictures,
        "torch threads": args.threads,
        "cpus": os.cpu_count(),
        "git": _git_revision(),
        "python": sys.version.split()[0],
    }
    print(f"profiling {len(objects)} objects x {len(seeds)} seeds x {len(method_names)} methods")
    phase = Phase()
    tracer, spans, load = PybulletTracer(phase), Spans(), LoadSampler()
    tracer.install()
    spans.install()
    phase.install()
    load.start()
    try:
        profile = run_sweep(objects, seeds, method_names, config, args.out, spans)
    finally:
        phase.uninstall()
        spans.uninstall()
        tracer.uninstall()
        header["load average (1 min) start/mean/max/end"] = "/".join(
            f"{v:.2f}" for v in load.stop().values()
        )
    header["wall s"] = f"{profile.wall_s:.1f}"
    header["episodes"] = len(profile.records)
    print(write_outputs(args.out, profile, tracer, header))
    print(f"written: {args.out}/profile.md, profile.png, profile.json, episodes.jsonl")
    return 0


if __name__ == "__main__":
    sys.exit(main())
