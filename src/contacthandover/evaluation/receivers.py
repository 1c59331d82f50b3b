"""The receiver axis of the benchmark: which receivers a run meets, and one table per receiver
plus their mean.

``--receivers standing,seated,left-handed`` names presets (`RECEIVER_PRESETS`); each receiver
is a complete benchmark run in its own folder ``DIR/receivers/<name>/`` (its own
episodes.jsonl, config.json and tables, resumable like any run) whose pipeline config differs
from the base only in ``world.receiver``. ``--receivers random:N`` is a generalisation run:
seeds 0..N-1, seed s meeting the receiver drawn by `sample_receiver` from
``np.random.default_rng([s, RANDOM_RECEIVER_STREAM])`` (height, posture, hand and facing), in
folder ``random-s<s>``; its table pools them.

`receiver_tables` reads the folders back and writes ``DIR/receivers.md`` and
``DIR/receivers.json``: per receiver the method rows of Table I (success, visibility,
reachability, safe %), then the mean over the receivers of each method's rates.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contacthandover.errors import InputError
from contacthandover.human_model import RECEIVER_PRESETS, ReceiverConfig, sample_receiver

RANDOM_RECEIVER_STREAM = 18


@dataclass(frozen=True)
class ReceiverRun:
    """One receiver of the axis: its folder name, its config and the seeds it meets (None:
    the run's seeds)."""

    name: str
    receiver: ReceiverConfig
    seeds: tuple[int, ...] | None = None
    group: str | None = None  # "random" for a generalisation run's receivers


def parse_receivers(text: str) -> list[ReceiverRun]:
    """``"standing,seated"`` -> preset runs; ``"random:N"`` -> N sampled receivers, one per
    seed 0..N-1. One-line `InputError` naming the presets for anything else."""
    text = (text or "").strip()
    if text.startswith("random:"):
        count = text.split(":", 1)[1]
        if not count.isdigit() or int(count) < 1:
            raise InputError(f"--receivers {text!r}: use random:N with N >= 1, e.g. random:20")
        runs = []
        for s in range(int(count)):
            rx = sample_receiver(np.random.default_rng([s, RANDOM_RECEIVER_STREAM]))
            runs.append(ReceiverRun(f"random-s{s}", rx, (s,), "random"))
        return runs
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise InputError(
            f"--receivers is empty; use a comma list of {', '.join(RECEIVER_PRESETS)} or random:N"
        )
    unknown = [n for n in names if n not in RECEIVER_PRESETS]
    if unknown:
        raise InputError(
            f"unknown receiver preset {unknown[0]!r}; use {', '.join(RECEIVER_PRESETS)} or random:N"
        )
    return [ReceiverRun(n, RECEIVER_PRESETS[n]) for n in dict.fromkeys(names)]


def with_receiver(config: Any, receiver: ReceiverConfig) -> Any:
    """`config` (a PipelineConfig) with ``world.receiver`` replaced."""
    return dataclasses.replace(config, world=dataclasses.replace(config.world, receiver=receiver))


def _rate(values: list[bool]) -> float | None:
    return float(np.mean(values)) if values else None


def safety_rows(records: list[dict]) -> dict[str, dict]:
    """Per method: episodes, safe share (episodes with a safety record whose ``safe`` holds,
    over the episodes with a record), planning success (over episodes that planned), median,
    90th percentile and largest planning seconds, total contacts, episodes with a contact,
    smallest clearance."""
    out: dict[str, dict] = {}
    for method in dict.fromkeys(r["method"] for r in records):
        rs = [r for r in records if r["method"] == method]
        safety = [r.get("safety") for r in rs if r.get("safety")]
        planned = [s for s in safety if s.get("planning_success") is not None]
        planning_s = [s["planning_s"] for s in planned if s.get("planning_s") is not None]
        clearances = [s["min_clearance_m"] for s in safety if s.get("min_clearance_m") is not None]
        out[method] = {
            "episodes": len(rs),
            "safe": _rate([bool(s.get("safe")) for s in safety]),
            "planning_success": _rate([bool(s["planning_success"]) for s in planned]),
            "planning_s_median": float(np.median(planning_s)) if planning_s else None,
            "planning_s_p90": float(np.percentile(planning_s, 90)) if planning_s else None,
            "planning_s_max": float(max(planning_s)) if planning_s else None,
            "contacts": int(sum(int(s.get("contacts") or 0) for s in safety)),
            "episodes_with_contact": sum(1 for s in safety if int(s.get("contacts") or 0) > 0),
            "min_clearance_m": float(min(clearances)) if clearances else None,
        }
    return out


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f}"


def receiver_tables(out_dir: Path, runs: list[ReceiverRun]) -> dict:
    """Write ``receivers.md`` / ``receivers.json`` into `out_dir` from the receivers' folders
    (``out_dir/receivers/<name>/episodes.jsonl``); returns the JSON."""
    from contacthandover.evaluation.episodes import read_episodes
    from contacthandover.evaluation.report import method_rows

    out_dir = Path(out_dir)
    groups: dict[str, list[dict]] = {}
    for run in runs:
        path = out_dir / "receivers" / run.name / "episodes.jsonl"
        records = read_episodes(path) if path.is_file() else []
        groups.setdefault(run.group or run.name, []).extend(records)
    tables: dict[str, dict] = {}
    for name, records in groups.items():
        rows = method_rows(records) if records else []
        tables[name] = {"rows": rows, "safety": safety_rows(records)}
    methods = list(dict.fromkeys(r["method"] for t in tables.values() for r in t["rows"]))
    mean = {}
    for m in methods:
        per = [
            next(r for r in t["rows"] if r["method"] == m)
            for t in tables.values()
            if any(r["method"] == m for r in t["rows"])
        ]
        safe = [
            t["safety"][m]["safe"]
            for t in tables.values()
            if m in t["safety"] and t["safety"][m]["safe"] is not None
        ]
        mean[m] = {
            k: float(np.mean([p[k] for p in per]))
            for k in ("success", "visibility", "reachability")
            if all(p.get(k) is not None for p in per)
        }
        mean[m]["safe"] = float(np.mean(safe)) if safe else None
        mean[m]["receivers"] = len(per)
    lines = ["# Table I per receiver", ""]
    for name, t in tables.items():
        lines += [
            f"## {name}",
            "",
            "| method | n | success % | visibility % | reachability % "
            "| safe % | planning ok % | planning s (median) | contacts |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in t["rows"]:
            s = t["safety"].get(r["method"], {})
            ps = s.get("planning_s_median")
            lines.append(
                f"| {r['method']} | {r.get('episodes', '')} | {_pct(r.get('success'))} | "
                f"{_pct(r.get('visibility'))} | {_pct(r.get('reachability'))} | "
                f"{_pct(s.get('safe'))} | {_pct(s.get('planning_success'))} | "
                f"{'–' if ps is None else f'{ps:.3f}'} | {s.get('contacts', 0)} |"
            )
        lines.append("")
    lines += [
        "## mean over the receivers",
        "",
        "| method | receivers | success % | visibility % | reachability % | safe % |",
        "|---|---|---|---|---|---|",
    ]
    for m, v in mean.items():
        lines.append(
            f"| {m} | {v['receivers']} | {_pct(v.get('success'))} | {_pct(v.get('visibility'))} "
            f"| {_pct(v.get('reachability'))} | {_pct(v.get('safe'))} |"
        )
    data = {
        "receivers": [
            {"name": r.name, "group": r.group, "seeds": r.seeds, "receiver": r.receiver.to_json()}
            for r in runs
        ],
        "tables": {k: {"rows": v["rows"], "safety": v["safety"]} for k, v in tables.items()},
        "mean": mean,
    }
    (out_dir / "receivers.md").write_text("\n".join(lines) + "\n")
    (out_dir / "receivers.json").write_text(json.dumps(data, indent=1, default=float))
    return data


def run_receiver_axis(
    runs: list[ReceiverRun],
    objects,
    seeds,
    methods,
    *,
    out_dir: Path,
    config: Any,
    **kwargs,
) -> list:
    """Run (or resume) the benchmark once per receiver into ``out_dir/receivers/<name>/``
    (config: `config` with that receiver), then write the per-receiver tables; returns the
    runs' `BenchmarkSummary` list. ``kwargs`` go to `run_benchmark` (workers, executor...)."""
    from contacthandover.evaluation.benchmark import run_benchmark

    if config is None:
        raise InputError("--receivers needs the default pipeline (a PipelineConfig to vary)")
    out_dir = Path(out_dir)
    summaries = []
    for run in runs:
        summaries.append(
            run_benchmark(
                objects,
                run.seeds if run.seeds is not None else seeds,
                methods,
                out_dir=out_dir / "receivers" / run.name,
                config=with_receiver(config, run.receiver),
                **kwargs,
            )
        )
    receiver_tables(out_dir, runs)
    return summaries
