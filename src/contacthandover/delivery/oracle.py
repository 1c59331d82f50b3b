"""The orientation oracle: of the reachable candidates, the one the metric scores best.

A ceiling of ours' orientation stage, not a method a robot could run (it reads the
ground-truth maps through ``score``). It searches the same candidates as
`contacthandover.delivery.orientation.choose_orientation` — the 45 deg set at the handover
point, then, only if none of those is reachable, the same widening levels with the same IK
budget — but instead of stopping at the reachable candidate nearest the eyes it tests
**every** candidate of a level for reachability and scores each reachable one with
``score(T_world_obj, T_world_gripper, ik_result) -> CandidateScore``; the pipeline's
``score`` puts the robot and the object in that state and applies the metric exactly as it
scores the final state. The best candidate is the successful one first, then the one with
the larger mean of median visibility and median reachability; ties go to the earlier
candidate (the eye-distance order of ``points_obj``, so an oracle without a preference
picks what ours would).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from contacthandover.delivery.orientation import (
    OrientationConfig,
    OrientationResult,
    ReachabilityCache,
    _check_inputs,
    _levels,
    eye_distance_cost,
    object_poses,
)


@dataclass(frozen=True)
class CandidateScore:
    """The metric at one candidate state: ``success``, median ``visibility`` and median
    ``reachability`` (one reading)."""

    success: bool
    visibility: float
    reachability: float

    @property
    def key(self) -> tuple[bool, float]:
        """What the oracle maximises: success first, then the mean of the two medians."""
        return (bool(self.success), 0.5 * (self.visibility + self.reachability))

    def to_json(self) -> dict:
        return {
            "success": self.success,
            "visibility": self.visibility,
            "reachability": self.reachability,
        }


@dataclass(frozen=True)
class OracleOrientation:
    """``result``: the chosen orientation as an `OrientationResult` (method "oracle");
    ``best``: its `CandidateScore` (None on failure); ``n_scored``: candidates scored;
    ``n_success``: how many of them the metric calls a success; ``score_seconds``."""

    result: OrientationResult
    best: CandidateScore | None
    n_scored: int
    n_success: int
    score_seconds: float

    def to_json(self) -> dict:
        return {
            **self.result.to_json(),
            "oracle": {
                "best": None if self.best is None else self.best.to_json(),
                "n_scored": self.n_scored,
                "n_success": self.n_success,
                "score_seconds": self.score_seconds,
            },
        }


def oracle_orientation(
    point_world: np.ndarray,
    T_obj_gripper: np.ndarray,
    points_obj: np.ndarray,
    eye_world: np.ndarray,
    reachable: ReachabilityCache | Callable[[np.ndarray], Any],
    score: Callable[[np.ndarray, np.ndarray, Any], CandidateScore],
    config: OrientationConfig | None = None,
    anchor_obj: np.ndarray | None = None,
) -> OracleOrientation:
    """The reachable candidate with the best ground-truth score (module docstring).

    Arguments as for `choose_orientation` (``points_obj`` (P, 3) object frame: the points
    whose eye distance orders the candidates, e.g. the majority map; may be empty), plus
    ``score``. Failure when no candidate of any level is reachable (recorded, as for ours).
    """
    t0 = time.perf_counter()
    config = config or OrientationConfig()
    cache = (
        reachable
        if isinstance(reachable, ReachabilityCache)
        else ReachabilityCache(reachable, config.pose_key_decimals)
    )
    point, T_og, pts, eye, anchor = _check_inputs(
        point_world, T_obj_gripper, points_obj, eye_world, anchor_obj
    )
    calls0, hits0 = cache.calls, cache.hits
    n_cand: dict[str, int] = {}
    tested = reachable_tested = n_scored = n_success = 0
    score_s = 0.0
    for name, rotations, offsets in _levels(config):
        T_obj = np.concatenate([object_poses(rotations, point + o, anchor) for o in offsets])
        off = np.repeat(np.array(offsets), len(rotations), axis=0)
        n_cand[name] = len(T_obj)
        cost = eye_distance_cost(T_obj, pts, eye) if len(pts) else np.zeros(len(T_obj))
        order = np.argsort(cost, kind="stable")
        T_grip = T_obj @ T_og
        calls_before = cache.calls
        best: tuple | None = None
        for i in order:
            if name != "grid" and cache.calls - calls_before >= config.widen_max_ik_calls:
                if not cache.known(T_grip[i]):
                    break
            ok, res = cache(T_grip[i])
            tested += 1
            if not ok:
                continue
            reachable_tested += 1
            t1 = time.perf_counter()
            s = score(T_obj[i], T_grip[i], res)
            score_s += time.perf_counter() - t1
            n_scored += 1
            n_success += bool(s.success)
            if best is None or s.key > best[0].key:
                best = (s, i, res)
        if best is not None:
            s, i, res = best
            result = OrientationResult(
                success=True,
                method="oracle",
                T_world_obj=T_obj[i],
                T_world_gripper=T_grip[i],
                cost_m=float(cost[i]) if len(pts) else None,
                level=name,
                offset_world=off[i],
                n_candidates=n_cand,
                n_tested=tested,
                n_reachable_tested=reachable_tested,
                ik_calls=cache.calls - calls0,
                cache_hits=cache.hits - hits0,
                seconds=time.perf_counter() - t0,
                failure=None,
                ik_result=res,
            )
            return OracleOrientation(result, s, n_scored, n_success, score_s)
    why = f"none of {tested} tested poses is reachable ({sum(n_cand.values())} candidates)"
    result = OrientationResult(
        success=False,
        method="oracle",
        T_world_obj=None,
        T_world_gripper=None,
        cost_m=None,
        level=None,
        offset_world=None,
        n_candidates=n_cand,
        n_tested=tested,
        n_reachable_tested=0,
        ik_calls=cache.calls - calls0,
        cache_hits=cache.hits - hits0,
        seconds=time.perf_counter() - t0,
        failure=why,
    )
    return OracleOrientation(result, None, 0, 0, score_s)
