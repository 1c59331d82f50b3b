"""`run_method(prepared, method)`: one handover with a method's config, from the state
`prepare` saved, step by step (`EPISODE_STEPS`), into one `EpisodeResult`."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from contacthandover import methods
from contacthandover.config import config_sha256, write_config_json
from contacthandover.errors import ContactHandoverError
from contacthandover.metrics.attribution import failure_stage
from contacthandover.pipeline.prepared import Prepared, StageTimer
from contacthandover.pipeline.result import EpisodeResult
from contacthandover.pipeline.run_folder import write_json, write_method
from contacthandover.pipeline.steps import (
    Episode,
    EpisodeFailed,
    delivery_step,
    grasp_phase,
    metrics_step,
    orientation_step,
    position_step,
    receiver_load_step,
)
from contacthandover.pipeline.take_step import take_step

log = logging.getLogger(__name__)

# the steps of one episode, in order; each may raise EpisodeFailed
EPISODE_STEPS: tuple[Callable[[Episode], None], ...] = (
    grasp_phase,
    position_step,
    receiver_load_step,
    orientation_step,
    delivery_step,
    metrics_step,
    take_step,
)


def run_method(prepared: Prepared, method: str) -> EpisodeResult:
    """One handover with `method` (its config: the registry's variant of the prepared
    config) from the shared state; returns the episode result (``.to_json()``: result.json)."""
    entry = methods.get(method)
    cfg = entry.config(prepared.config)
    t_start = time.perf_counter()
    prepared.world.restore_state(prepared.state_id)
    ep = Episode(
        prepared=prepared,
        method=method,
        config=cfg,
        rng=np.random.default_rng([prepared.seed, methods.stream_index(method)]),
        timer=StageTimer(),
        fields={
            "object": prepared.object_name,
            "seed": prepared.seed,
            "method": method,
            "contact_source": prepared.contact_source,
            "robot": cfg.robot,
            **prepared.cluster_record(cfg.contacts),
            "config_sha256": config_sha256(cfg),
            "receiver": prepared.world.human.record(),
            "ground_truth_maps": (
                prepared.ground_truth.ground_truth_record()
                if prepared.ground_truth is not None
                else None
            ),
        },
    )
    try:
        for step in EPISODE_STEPS:
            step(ep)
    except ContactHandoverError as exc:
        if not isinstance(exc, EpisodeFailed):
            name, seed = prepared.object_name, prepared.seed
            log.warning("%s seed %d %s failed: %s", name, seed, method, exc)
        ep.fields.update(visibility=0.0, reachability=0.0, success=False, failure=str(exc))
    ep.timer.seconds["total"] = time.perf_counter() - t_start
    ep.fields["timings_s"] = {
        **{f"shared_{k}": v for k, v in prepared.timings_s.items()},
        **ep.timer.seconds,
    }
    ep.fields["failure_stage"] = failure_stage(ep.fields)
    result = EpisodeResult(**ep.fields)
    if prepared.out_dir is not None:
        write_method(prepared, method, result, prepared.out_dir, ep.ranking)
    return result


def write_episode(prepared, method: str, out_dir: Path):
    """Run `method` on `prepared` (prepared with ``out_dir``), also write result.json and
    config.json (the method's fully resolved config); returns the `EpisodeResult`."""
    result = run_method(prepared, method)
    write_json(Path(out_dir) / "result.json", result.to_json())
    write_config_json(methods.method_config(method, prepared.config), Path(out_dir) / "config.json")
    return result
