"""The receiver axis of the benchmark: which receivers a run meets, and one table per receiver
plus their mean.

``--receivers standing,seated,left-handed`` names presets (`RECEIVER_PRESETS`); each receiver
is a complete benchmark run in its own folder ``DIR/receivers/<name>/`` (its own
episodes.jsonl, config.json and tables, resumable like any run) whose pipeline config differs
from the base only in ``world.receiver``. ``--receivers random:N`` is a generalisation run:
seeds 0..N-1, seed s meeting the receiver drawn by `sample_receiver` from
``np.random.default_rng([s, RANDOM_RECEIVER_STREAM])`` (height, posture, hand and facing), in
folder ``random-s<s>``; its table pools them.

The tables (one per receiver and their mean) are the report's
(`contacthandover.report.receivers.receiver_tables`), drawn from the folders afterwards.
"""

from __future__ import annotations

import dataclasses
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
    (config: `config` with that receiver); returns the runs' `BenchmarkSummary` list.
    ``kwargs`` go to `run_benchmark` (workers, executor, on_finish...)."""
    from contacthandover.benchmark import run_benchmark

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
    return summaries
