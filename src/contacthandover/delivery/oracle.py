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


def _as_cache(
    reachable: ReachabilityCache | Callable[[np.ndarray], Any], config: OrientationConfig
) -> ReachabilityCache:
    """``reachable`` itself when it is a `ReachabilityCache`, else a new cache around it."""
    return (
        reachable
        if isinstance(reachable, ReachabilityCache)
        else ReachabilityCache(reachable, config.pose_key_decimals)
    )


@dataclass(frozen=True)
class _LevelCandidates:
    """The candidates of one widening level, K of them: ``T_obj`` / ``T_grip`` (K, 4, 4)
    world object and gripper poses, ``off`` (K, 3) world position offsets (m), ``cost``
    (K,) summed cluster-to-eye distance (m; zeros without cluster points), ``eye_order``
    (K,) candidate indices by cost (stable), ``rank`` (K,) each candidate's place in it."""

    name: str
    T_obj: np.ndarray
    T_grip: np.ndarray
    off: np.ndarray
    cost: np.ndarray
    eye_order: np.ndarray
    rank: np.ndarray


def _level_candidates(
    name: str,
    rotations: np.ndarray,
    offsets: list[np.ndarray],
    point: np.ndarray,
    anchor: np.ndarray,
    pts: np.ndarray,
    eye: np.ndarray,
    T_og: np.ndarray,
) -> _LevelCandidates:
    """Poses and eye-distance order of a level: ``rotations`` (R, 3, 3) at each of the
    ``offsets`` (3,) world (m) from the handover ``point`` (3,) world, ``anchor`` (3,) object
    frame at the point, ``pts`` (P, 3) object frame, ``eye`` (3,) world, ``T_og`` (4, 4) the
    grasp in the object frame; K = R x len(offsets), offset-major."""
    T_obj = np.concatenate([object_poses(rotations, point + o, anchor) for o in offsets])
    off = np.repeat(np.array(offsets), len(rotations), axis=0)
    cost = eye_distance_cost(T_obj, pts, eye) if len(pts) else np.zeros(len(T_obj))
    eye_order = np.argsort(cost, kind="stable")
    rank = np.empty(len(T_obj), np.int64)
    rank[eye_order] = np.arange(len(T_obj))
    T_grip = T_obj @ T_og
    return _LevelCandidates(name, T_obj, T_grip, off, cost, eye_order, rank)


# the best candidate so far: (its score, its reachability answer, its eye-distance rank)
_Best = tuple[CandidateScore, Any, int] | None


@dataclass(frozen=True)
class _OracleSearch:
    """The state shared by one oracle search: the reachability caches (``quick`` optional),
    the metric ``score``, the optional IK-free ``reachability`` bound, the settings, the
    running counts ``stats`` (tested, reachable, scored, success, score_s: seconds spent in
    ``score``) and the cache counters at the start (for the IK call / hit counts)."""

    cache: ReachabilityCache
    quick: ReachabilityCache | None
    score: Callable[[np.ndarray, np.ndarray, Any], CandidateScore]
    reachability: Callable[[np.ndarray, np.ndarray], float] | None
    config: OrientationConfig
    stats: dict
    t0: float
    calls0: int
    hits0: int
    quick0: int

    def ik_calls(self) -> int:
        """New IK calls of both caches since the search began."""
        quick = self.quick
        return self.cache.calls - self.calls0 + (quick.calls - self.quick0 if quick else 0)


def _evaluate(
    search: _OracleSearch,
    T_o: np.ndarray,
    T_g: np.ndarray,
    res: Any,
    rank: int,
    best: _Best,
    r_pre: float | None,
) -> _Best:
    """Score one reachable candidate (``T_o`` / ``T_g`` (4, 4) world object / gripper poses,
    ``res`` its IK answer) and return the better of it and ``best``: the larger key, ties
    to the lower eye-distance ``rank``. ``r_pre``: the reachability bound computed for it
    (None: none), which must equal the scored one."""
    stats = search.stats
    t1 = time.perf_counter()
    s = search.score(T_o, T_g, res)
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


def _tested(
    search: _OracleSearch,
    lc: _LevelCandidates,
    i: int,
    ok: bool,
    res: Any,
    r_pre: float | None,
    best: _Best,
) -> _Best:
    """Count candidate ``i`` as tested and, when reachable (``ok``), score it against
    ``best``."""
    search.stats["tested"] += 1
    if ok:
        search.stats["reachable"] += 1
        best = _evaluate(search, lc.T_obj[i], lc.T_grip[i], res, lc.rank[i], best, r_pre)
    return best


def _grid_bounds(
    search: _OracleSearch, lc: _LevelCandidates
) -> tuple[np.ndarray, list[tuple[bool, float]]]:
    """(K,) predicted median reachability of each grid candidate (NaN without a
    ``reachability`` shortcut) and the best key each can reach, (r > 0.5, (1 + r) / 2)
    ((True, 1.0) when unknown)."""
    n = len(lc.T_obj)
    if search.reachability is not None:
        r = np.array([search.reachability(lc.T_obj[i], lc.T_grip[i]) for i in range(n)])
    else:
        r = np.full(n, np.nan)
    bounds = [(True, 1.0) if np.isnan(x) else (bool(x > 0.5), 0.5 * (1.0 + float(x))) for x in r]
    return r, bounds


def _search_grid(search: _OracleSearch, lc: _LevelCandidates) -> _Best:
    """The best reachable candidate of the grid level: candidates by bound (ties by eye
    distance), each while its bound can still beat the best; those the quick test rejects
    get the full test afterwards, in the same order."""
    r, bounds = _grid_bounds(search, lc)
    order = sorted(range(len(lc.T_obj)), key=lambda i: (bounds[i], -lc.rank[i]), reverse=True)
    best: _Best = None
    deferred = []
    for i in order:
        if best is not None and bounds[i] < best[0].key:
            break
        if search.quick is not None:
            ok, res = search.quick(lc.T_grip[i])
            if not ok:
                deferred.append(i)
                continue
        else:
            ok, res = search.cache(lc.T_grip[i])
        best = _tested(search, lc, i, ok, res, None if np.isnan(r[i]) else float(r[i]), best)
    for i in deferred:
        if best is not None and bounds[i] < best[0].key:
            break
        ok, res = search.cache(lc.T_grip[i])
        best = _tested(search, lc, i, ok, res, None if np.isnan(r[i]) else float(r[i]), best)
    return best


def _search_widening(search: _OracleSearch, lc: _LevelCandidates) -> _Best:
    """The best reachable candidate of a widening level (rare): the candidates ours would
    test, cheapest first, within ``widen_max_ik_calls`` new IK calls."""
    cache = search.cache
    best: _Best = None
    calls_before = cache.calls
    for i in lc.eye_order:
        if cache.calls - calls_before >= search.config.widen_max_ik_calls:
            if not cache.known(lc.T_grip[i]):
                break
        ok, res = cache(lc.T_grip[i])
        best = _tested(search, lc, i, ok, res, None, best)
    return best


def _oracle_success(
    search: _OracleSearch,
    lc: _LevelCandidates,
    best: tuple[CandidateScore, Any, int],
    has_points: bool,
    n_cand: dict[str, int],
) -> OracleOrientation:
    """The `OracleOrientation` of the ``best`` candidate of level ``lc``."""
    stats = search.stats
    s, res, k = best
    i = int(lc.eye_order[k])
    result = OrientationResult(
        success=True,
        method="oracle",
        T_world_obj=lc.T_obj[i],
        T_world_gripper=lc.T_grip[i],
        cost_m=float(lc.cost[i]) if has_points else None,
        level=lc.name,
        offset_world=lc.off[i],
        n_candidates=n_cand,
        n_tested=stats["tested"],
        n_reachable_tested=stats["reachable"],
        ik_calls=search.ik_calls(),
        cache_hits=search.cache.hits - search.hits0,
        seconds=time.perf_counter() - search.t0,
        failure=None,
        ik_result=res,
    )
    return OracleOrientation(result, s, stats["scored"], stats["success"], stats["score_s"])


def _oracle_failure(search: _OracleSearch, n_cand: dict[str, int]) -> OracleOrientation:
    """The recorded failure when no candidate of any level is reachable."""
    stats = search.stats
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
        ik_calls=search.ik_calls(),
        cache_hits=search.cache.hits - search.hits0,
        seconds=time.perf_counter() - search.t0,
        failure=why,
    )
    return OracleOrientation(result, None, 0, 0, stats["score_s"])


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
    cache = _as_cache(reachable, config)
    quick = None if quick_reachable is None else _as_cache(quick_reachable, config)
    point, T_og, pts, eye, anchor = _check_inputs(
        point_world, T_obj_gripper, points_obj, eye_world, anchor_obj
    )
    search = _OracleSearch(
        cache=cache,
        quick=quick,
        score=score,
        reachability=reachability,
        config=config,
        stats={"tested": 0, "reachable": 0, "scored": 0, "success": 0, "score_s": 0.0},
        t0=t0,
        calls0=cache.calls,
        hits0=cache.hits,
        quick0=quick.calls if quick is not None else 0,
    )
    n_cand: dict[str, int] = {}
    for name, rotations, offsets in _levels(config):
        lc = _level_candidates(name, rotations, offsets, point, anchor, pts, eye, T_og)
        n_cand[name] = len(lc.T_obj)
        best = _search_grid(search, lc) if name == "grid" else _search_widening(search, lc)
        if best is not None:
            return _oracle_success(search, lc, best, bool(len(pts)), n_cand)
    return _oracle_failure(search, n_cand)
