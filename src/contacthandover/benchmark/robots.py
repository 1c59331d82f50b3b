"""The robot axis of the benchmark: which robots hand over in a run, and one table per robot.

``--robots fetch,panda`` names robots of `contacthandover.robot.robots` that the handover
pipeline drives (`PIPELINE_ROBOTS`); each robot is a complete benchmark run in its own folder
``DIR/robots/<name>/`` (its own episodes.jsonl, config.json and tables, resumable like any
run) whose pipeline config differs from the base only in ``robot``. The tables, one per
robot side by side, are the report's (`contacthandover.report.robots.robot_tables`), drawn
from the folders afterwards.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from contacthandover.errors import InputError


def parse_robots(text: str) -> list[str]:
    """``"fetch,panda"`` -> ``["fetch", "panda"]`` (duplicates dropped, order kept); a
    one-line `InputError` for an empty list, an unknown robot or one the pipeline does not
    drive."""
    from contacthandover.robot.robots import check_pipeline_robot

    names = [n.strip() for n in (text or "").split(",") if n.strip()]
    if not names:
        raise InputError("--robots is empty; use a comma list of robots, e.g. fetch,panda")
    for name in names:
        check_pipeline_robot(name)
    return list(dict.fromkeys(names))


def run_robot_axis(
    robots: list[str], objects, seeds, methods, *, out_dir: Path, config: Any, **kwargs
) -> list:
    """Run (or resume) the benchmark once per robot into ``out_dir/robots/<name>/`` (config:
    `config` with that robot); returns the runs' `BenchmarkSummary` list. ``kwargs`` go to
    `run_benchmark` (workers, executor, on_finish...)."""
    from contacthandover.benchmark import run_benchmark

    if config is None:
        raise InputError("--robots needs the default pipeline (a PipelineConfig to vary)")
    out_dir = Path(out_dir)
    return [
        run_benchmark(
            objects,
            seeds,
            methods,
            out_dir=out_dir / "robots" / name,
            config=dataclasses.replace(config, robot=name),
            **kwargs,
        )
        for name in robots
    ]
