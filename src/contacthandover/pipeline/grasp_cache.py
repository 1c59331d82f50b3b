"""Each grasp candidate executed at most once per (object, seed).

Several methods try the same Contact-GraspNet candidates from the same pre-grasp world (ours,
A1, ours+, the oracles), each in its own order. A candidate's outcome depends only on the
candidate, the pre-grasp world and the grasp settings, so it is decided once and shared:

* **kinematic verdicts** (table, object, IK, collisions: no physics step) come from the
  task's home world, for the stretch of an order up to its next executable candidate
  (`sim.grasp_execution.execute_ranked_grasps` run there is stopped at that candidate's
  pre-grasp, before its physics matters); a verdict does not depend on the candidates
  checked before it (per-candidate random streams, pure-state checks);
* **physics**: an executable candidate runs alone in a fresh world made from the pre-grasp
  snapshot (`HandoverWorld.from_snapshot`), so it steps the same whichever method, order or
  earlier attempt led to it; a grasp that holds leaves its grasped world as a snapshot;
* **the drive** to the receiver from that grasped world, per motion setting (the task's
  own: in the grasp's world right after it; others: in a fresh world from the grasped
  snapshot), leaving the snapshot every episode of that grasp continues from.

The random stream of every call is ``[seed, GRASP_STREAM]``: the same for every method.
`execute` composes a method's execution (attempt log, success, realised grasp) from these
pieces as `execute_ranked_grasps` on the whole order would report it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from contacthandover.errors import ObserverStop

if TYPE_CHECKING:
    from contacthandover.config import PipelineConfig
    from contacthandover.grasping.grasps import Grasps
    from contacthandover.sim.config import GraspExecutionConfig
    from contacthandover.sim.grasp_execution import GraspAttempt, GraspExecution
    from contacthandover.sim.motion import BaseMotion
    from contacthandover.sim.world import HandoverWorld, WorldSnapshot


class Prepared(Protocol):
    """What the cache needs of a task's prepared state (`pipeline.prepared.Prepared`; named
    structurally here so that the cache and the state it lives in import one way only)."""

    config: PipelineConfig
    seed: int
    grasps: Grasps
    grasp_cache: GraspCache
    world: HandoverWorld
    home: HandoverWorld | None
    state_id: WorldSnapshot


GRASP_STREAM = 1009  # the grasp executions' random stream: default_rng([seed, GRASP_STREAM])
EXECUTABLE = "executable"  # a verdict: the kinematic checks pass (physics decides)


class _ScanStop(ObserverStop):
    """Raised at an executable candidate's pre-grasp to end a kinematic scan."""


@dataclass(frozen=True)
class CandidateOutcome:
    """One candidate executed alone from the pre-grasp snapshot: its `GraspExecution` (one
    attempt) and, when it held, the grasped world."""

    execution: GraspExecution
    grasped: WorldSnapshot | None


@dataclass
class GraspCache:
    """Per (object, seed): kinematic verdicts and physics outcomes per (grasp settings,
    candidate index), drives per (grasp settings, candidate, motion settings), and counts of
    executions and reuses."""

    verdicts: dict[tuple, GraspAttempt | str] = field(default_factory=dict)
    outcomes: dict[tuple, CandidateOutcome] = field(default_factory=dict)
    drives: dict[tuple, tuple[BaseMotion, WorldSnapshot]] = field(default_factory=dict)
    counts: dict[str, int] = field(
        default_factory=lambda: {"scans": 0, "executed": 0, "reused": 0, "drives": 0}
    )


def _rng(prepared: Prepared) -> np.random.Generator:
    return np.random.default_rng([prepared.seed, GRASP_STREAM])


def _scan(prepared: Prepared, grasp: GraspExecutionConfig, rest: list[int]) -> None:
    """Kinematic verdicts for `rest` (an order's unchecked tail) up to and including its
    first executable candidate, from the home world at the pre-grasp state."""
    from contacthandover.sim.grasp_execution import execute_ranked_grasps

    def stop(phase: str, index: int) -> None:
        if phase == "pregrasp":
            raise _ScanStop(f"candidate {index} passes the kinematic checks")

    home = prepared.home if prepared.home is not None else prepared.world
    home.restore_state(prepared.state_id)
    ex = execute_ranked_grasps(
        home,
        prepared.T_world_gripper,
        prepared.grasps.widths_m,
        rest,
        config=grasp,
        rng=_rng(prepared),
        max_attempts=1,
        observer=stop,
    )
    prepared.grasp_cache.counts["scans"] += 1
    for a in ex.attempts:
        key = (grasp, int(a.index))
        if a.stage == "kinematics":
            prepared.grasp_cache.verdicts.setdefault(key, a)
        else:
            prepared.grasp_cache.verdicts.setdefault(key, EXECUTABLE)
            break


def _execute_alone(prepared: Prepared, grasp: GraspExecutionConfig, index: int) -> CandidateOutcome:
    """Candidate `index` alone, in a fresh world made from the pre-grasp snapshot."""
    from contacthandover.sim.grasp_execution import execute_ranked_grasps
    from contacthandover.sim.world import HandoverWorld

    world = HandoverWorld.from_snapshot(prepared.state_id)
    try:
        ex = execute_ranked_grasps(
            world,
            prepared.T_world_gripper,
            prepared.grasps.widths_m,
            [int(index)],
            config=grasp,
            rng=_rng(prepared),
            max_attempts=1,
        )
        grasped = None
        if ex.success:
            grasped = world.snapshot()
            # the drive under the task's motion settings goes on in this world (one world
            # build less; the same for every method: it always happens right here)
            motion_cfg = prepared.config.motion
            key = (grasp, int(index), motion_cfg)
            if key not in prepared.grasp_cache.drives:
                prepared.grasp_cache.drives[key] = _drive_in(world, motion_cfg)
                prepared.grasp_cache.counts["drives"] += 1
    finally:
        world.close()
    prepared.grasp_cache.counts["executed"] += 1
    return CandidateOutcome(ex, grasped)


def _drive_in(world, motion_cfg) -> tuple[BaseMotion, WorldSnapshot]:
    from contacthandover.sim import motion

    target = motion.delivery_base_pose(world, motion_cfg.distance_to_human_m)
    moved = motion.drive_to_delivery(world, target, motion_cfg)
    return moved, world.snapshot()


def outcome(prepared: Prepared, grasp: GraspExecutionConfig, index: int) -> CandidateOutcome:
    """The physics outcome of candidate `index` (executed on first request, then reused)."""
    cache = prepared.grasp_cache
    key = (grasp, int(index))
    if key in cache.outcomes:
        cache.counts["reused"] += 1
    else:
        cache.outcomes[key] = _execute_alone(prepared, grasp, index)
    return cache.outcomes[key]


def execute(
    prepared: Prepared, grasp: GraspExecutionConfig, order: np.ndarray | list[int]
) -> GraspExecution:
    """The execution of the candidates in `order` until one holds or ``grasp.max_attempts``
    went to physics, each candidate's verdict and outcome shared across the task's methods
    (module doc). The world is not changed; the grasped state is
    ``outcome(prepared, grasp, executed_index).grasped``."""
    from contacthandover.sim.grasp_execution import GraspExecution, failure_summary

    t0 = time.perf_counter()
    order = [int(i) for i in np.asarray(order).reshape(-1)]
    n = len(prepared.grasps.widths_m)
    if any(i < 0 or i >= n for i in order):
        from contacthandover.errors import InputError

        raise InputError(f"grasp order indexes outside 0..{n - 1}")
    cache = prepared.grasp_cache
    attempts: list = []
    timings = {"checks": 0.0, "ik": 0.0, "physics": 0.0}
    tried = 0
    for pos, i in enumerate(order):
        if tried >= grasp.max_attempts:
            break
        if (grasp, i) not in cache.verdicts:
            _scan(prepared, grasp, order[pos:])
        verdict = cache.verdicts.get((grasp, i), EXECUTABLE)
        if verdict != EXECUTABLE:
            attempts.append(verdict)
            continue
        out = outcome(prepared, grasp, i)
        ex = out.execution
        for k in timings:
            timings[k] += float(ex.timings_s.get(k, 0.0))
        attempts.extend(ex.attempts)
        if any(a.stage != "kinematics" for a in ex.attempts):
            tried += 1
        if ex.success:
            timings["total"] = time.perf_counter() - t0
            return GraspExecution(
                True,
                i,
                tuple(attempts),
                ex.T_obj_gripper,
                ex.T_world_gripper,
                ex.T_world_obj,
                None,
                timings,
            )
    timings["total"] = time.perf_counter() - t0
    failure = failure_summary(order, attempts)
    return GraspExecution(False, None, tuple(attempts), None, None, None, failure, timings)


def drive(
    prepared: Prepared, config: PipelineConfig, index: int
) -> tuple[BaseMotion, WorldSnapshot]:
    """The drive to the receiver with candidate `index` held, under ``config.motion``:
    (`BaseMotion`, snapshot after it); once per (grasp settings, candidate, motion
    settings): under the task's motion settings in the grasp's own world right after the
    grasp, under others in a fresh world made from the grasped snapshot."""
    from contacthandover.sim.world import HandoverWorld

    cache = prepared.grasp_cache
    key = (config.grasp, int(index), config.motion)
    if key not in cache.drives:
        grasped = outcome(prepared, config.grasp, index).grasped
        if grasped is None:
            from contacthandover.errors import InputError

            raise InputError(f"grasp candidate {index} did not hold: nothing to drive")
        if key not in cache.drives:  # other motion settings than the task's
            world = HandoverWorld.from_snapshot(grasped)
            try:
                cache.drives[key] = _drive_in(world, config.motion)
            finally:
                world.close()
            cache.counts["drives"] += 1
    return cache.drives[key]
