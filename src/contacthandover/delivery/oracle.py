"""The orientation oracle: of the reachable candidates, the one the metric scores best.

A ceiling of ours' orientation stage, not a method a robot could run (it reads the
ground-truth maps through ``score``). It searches the same candidates as
`contacthandover.delivery.orientation.choose_orientation` (the 45 deg set at the handover
point, then, only if none of those is reachable, the same widening levels with the same IK
budget), but instead of stopping at the reachable candidate nearest the eyes it scores
every reachable candidate with ``score(T_world_obj, T_world_gripper, ik_result) ->
CandidateScore``. The pipeline's ``score`` puts the robot in that state (the arm at the IK
solution, the object at the candidate pose, the fingers as grasped;
`contacthandover.sim.staging`), renders the eye view there and applies the metric to it
exactly as it scores the final state (the same function, with the candidate's object and
gripper poses). The best candidate is a successful one first, then the one with the larger
mean of median visibility and median reachability; ties go to the earlier candidate in the
eye-distance order of ``points_obj`` (so an oracle without a preference picks what ours
would).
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
from contacthandover.errors import ContactHandoverError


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
    reachability: Callable[[np.ndarray, np.ndarray], float] | None = None,
    quick_reachable: Callable[[np.ndarray], Any] | None = None,
) -> OracleOrientation:
    """The reachable candidate with the best ground-truth score (module docstring).

    Arguments as for `choose_orientation` (``points_obj`` (P, 3) object frame: the points
    whose eye distance orders the candidates, e.g. the majority map; may be empty), plus
    ``score``. Failure when no candidate of any level is reachable (recorded, as for ours).

    Two optional shortcuts leave the answer unchanged (tested against the exhaustive
    search). ``reachability(T_world_obj, T_world_gripper) -> float`` returns, without IK, the
    median reachability that ``score`` will report for that candidate (it checks this);
    it bounds the best key a candidate can reach, (r > 0.5, (1 + r) / 2), so a candidate
    whose bound is below the best found so far is never tested. ``quick_reachable`` is a
    cheaper test whose success implies ``reachable``'s with the same answer (the IK's first
    attempt without its restarts); a candidate it rejects gets the full test only if its
    bound can still beat the best.
    """
    t0 = time.perf_counter()
    config = config or OrientationConfig()
    cache = (
        reachable
        if isinstance(reachable, ReachabilityCache)
        else ReachabilityCache(reachable, config.pose_key_decimals)
    )
    quick = None
    if quick_reachable is not None:
        quick = (
            quick_reachable
            if isinstance(quick_reachable, ReachabilityCache)
            else ReachabilityCache(quick_reachable, config.pose_key_decimals)
        )
    point, T_og, pts, eye, anchor = _check_inputs(
        point_world, T_obj_gripper, points_obj, eye_world, anchor_obj
    )
    calls0, hits0 = cache.calls, cache.hits
    quick0 = quick.calls if quick is not None else 0
    n_cand: dict[str, int] = {}
    stats = {"tested": 0, "reachable": 0, "scored": 0, "success": 0, "score_s": 0.0}

    def evaluate(T_o, T_g, res, rank, best, r_pre):
        t1 = time.perf_counter()
        s = score(T_o, T_g, res)
        stats["score_s"] += time.perf_counter() - t1
        stats["scored"] += 1
        stats["success"] += bool(s.success)
        if r_pre is not None and abs(s.reachability - r_pre) > 1e-9:
            raise ContactHandoverError(
                f"orientation oracle: reachability bound {r_pre:.6f} != scored "
                f"{s.reachability:.6f}; the two must score the same state"
            )
        if best is None or (s.key, -rank) > (best[0].key, -best[2]):
            return (s, res, rank)
        return best

    for name, rotations, offsets in _levels(config):
        T_obj = np.concatenate([object_poses(rotations, point + o, anchor) for o in offsets])
        off = np.repeat(np.array(offsets), len(rotations), axis=0)
        n_cand[name] = len(T_obj)
        cost = eye_distance_cost(T_obj, pts, eye) if len(pts) else np.zeros(len(T_obj))
        eye_order = np.argsort(cost, kind="stable")
        rank = np.empty(len(T_obj), np.int64)
        rank[eye_order] = np.arange(len(T_obj))
        T_grip = T_obj @ T_og
        best = None
        if name == "grid":
            if reachability is not None:
                r = np.array([reachability(T_obj[i], T_grip[i]) for i in range(len(T_obj))])
            else:
                r = np.full(len(T_obj), np.nan)
            bounds = [
                (True, 1.0) if np.isnan(x) else (bool(x > 0.5), 0.5 * (1.0 + float(x))) for x in r
            ]
            order = sorted(range(len(T_obj)), key=lambda i: (bounds[i], -rank[i]), reverse=True)
            deferred = []
            for i in order:
                if best is not None and bounds[i] < best[0].key:
                    break
                if quick is not None:
                    ok, res = quick(T_grip[i])
                    if not ok:
                        deferred.append(i)
                        continue
                else:
                    ok, res = cache(T_grip[i])
                stats["tested"] += 1
                if ok:
                    stats["reachable"] += 1
                    r_pre = None if np.isnan(r[i]) else float(r[i])
                    best = evaluate(T_obj[i], T_grip[i], res, rank[i], best, r_pre)
            for i in deferred:
                if best is not None and bounds[i] < best[0].key:
                    break
                ok, res = cache(T_grip[i])
                stats["tested"] += 1
                if ok:
                    stats["reachable"] += 1
                    r_pre = None if np.isnan(r[i]) else float(r[i])
                    best = evaluate(T_obj[i], T_grip[i], res, rank[i], best, r_pre)
        else:
            # widening (rare): the same candidates ours would test, cheapest first, in budget
            calls_before = cache.calls
            for i in eye_order:
                if cache.calls - calls_before >= config.widen_max_ik_calls:
                    if not cache.known(T_grip[i]):
                        break
                ok, res = cache(T_grip[i])
                stats["tested"] += 1
                if ok:
                    stats["reachable"] += 1
                    best = evaluate(T_obj[i], T_grip[i], res, rank[i], best, None)
        if best is not None:
            s, res, k = best
            i = int(eye_order[k])
            result = OrientationResult(
                success=True,
                method="oracle",
                T_world_obj=T_obj[i],
                T_world_gripper=T_grip[i],
                cost_m=float(cost[i]) if len(pts) else None,
                level=name,
                offset_world=off[i],
                n_candidates=n_cand,
                n_tested=stats["tested"],
                n_reachable_tested=stats["reachable"],
                ik_calls=cache.calls - calls0 + (quick.calls - quick0 if quick else 0),
                cache_hits=cache.hits - hits0,
                seconds=time.perf_counter() - t0,
                failure=None,
                ik_result=res,
            )
            return OracleOrientation(result, s, stats["scored"], stats["success"], stats["score_s"])
    why = f"none of {stats['tested']} tested poses is reachable ({sum(n_cand.values())} candidates)"
    result = OrientationResult(
        success=False,
        method="oracle",
        T_world_obj=None,
        T_world_gripper=None,
        cost_m=None,
        level=None,
        offset_world=None,
        n_candidates=n_cand,
        n_tested=stats["tested"],
        n_reachable_tested=0,
        ik_calls=cache.calls - calls0 + (quick.calls - quick0 if quick else 0),
        cache_hits=cache.hits - hits0,
        seconds=time.perf_counter() - t0,
        failure=why,
    )
    return OracleOrientation(result, None, 0, 0, stats["score_s"])
