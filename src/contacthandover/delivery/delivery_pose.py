"""The delivery pose chosen for the receiver: the IK-feasible pose with the best predicted
success margin that satisfies the presentation constraints, refined continuously (ours+).

**Candidates.** The 45 deg orientation set of `delivery.orientation` (208 orientations, the
object's anchor at the ergonomic handover point). Every candidate is scored at once
(`receiver_view.predict_scores`: predicted visibility and reachability of the contact cluster,
their success margin, a soft score) and checked against the constraints
(`delivery.constraints`). The ranking key is ``margin + soft_weight * soft``.

**IK, lazily but exactly.** Candidates are handed to the robot's reachability test in ranking
order (constraint-satisfying ones first); the first ``refine_top`` IK-feasible ones are kept.
The first one is therefore the exact argmax over *every* IK-feasible candidate of the set
without an IK call for each of the 208, as long as it lies among the first ``max_ik_calls``
tried (default 80; a time budget: infeasible poses cost a full IK). When none is feasible the
finer 22.5 deg set is searched the same way (``widen_max_ik_calls`` new calls), and when no
feasible pose satisfies the constraints the best feasible violating one is taken and recorded
as such (``constraints_met`` False), never an unreachable pose.

**Refinement.** From each kept candidate, a bounded Powell search (scipy) over a rotation
vector (within ``refine_max_deg`` of the candidate) and a position offset of the anchor
(within ``refine_max_offset_m`` per world axis: the ergonomic band around the handover point)
maximises the same key, constraints as a penalty. The best refined pose is IK-checked and
kept when feasible, constraint-satisfying and better than its candidate.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from contacthandover.delivery import constraints as cons
from contacthandover.delivery.orientation import (
    ReachabilityCache,
    check_orientation_steps,
    object_poses,
    orientation_candidates,
)
from contacthandover.delivery.receiver_view import HeldScene, PredictedScores, predict_scores
from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DeliveryPoseConfig:
    """Search settings (see the module docstring): the candidate set (steps of 90 or 45 / k
    deg, k in 1..8), IK budgets, the refinement's size and bounds, the weight of the soft
    score in the ranking key, the constraint limits and the planning margins inside them
    (each >= 0 and leaving a limit in 0..180 deg; the predicted constraint record of a
    `DeliveryPose` shows the tightened planning limits)."""

    step_deg: float = 45.0
    widen_step_deg: float | None = 22.5
    max_ik_calls: int = 80
    widen_max_ik_calls: int = 40
    refine_top: int = 2
    refine_max_deg: float = 25.0
    refine_max_offset_m: float = 0.05
    refine_max_evals: int = 60
    soft_weight: float = 0.1
    constraints: cons.ConstraintConfig = field(default_factory=cons.ConstraintConfig)
    # planning margins: the plan keeps this far inside the limits, because the realised pose
    # differs from the planned one by the object's slip in the hand during the arm motion
    upright_margin_deg: float = 5.0
    blade_margin_deg: float = 10.0
    clearance_margin_m: float = 0.02

    def planning_constraints(self) -> cons.ConstraintConfig:
        """The limits the plan must meet: ``constraints`` tightened by the margins."""
        c = self.constraints
        return cons.ConstraintConfig(
            upright_max_deg=c.upright_max_deg - self.upright_margin_deg,
            blade_min_deg=c.blade_min_deg + self.blade_margin_deg,
            clearance_min_m=c.clearance_min_m + self.clearance_margin_m,
        )

    def __post_init__(self) -> None:
        check_orientation_steps("delivery pose", self.step_deg, self.widen_step_deg)
        for name, low in (
            ("max_ik_calls", 1),
            ("widen_max_ik_calls", 0),
            ("refine_top", 0),
            ("refine_max_evals", 1),
        ):
            if getattr(self, name) < low:
                raise InputError(
                    f"delivery pose {name} must be >= {low}, got {getattr(self, name)}"
                )
        for name in (
            "refine_max_offset_m",
            "soft_weight",
            "upright_margin_deg",
            "blade_margin_deg",
            "clearance_margin_m",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"delivery pose {name} must be a finite number >= 0, got {v}")
        if not 0 <= self.refine_max_deg <= 180:
            raise InputError(
                f"delivery pose refine_max_deg must be in 0..180 deg, got {self.refine_max_deg}"
            )
        c = self.constraints
        if self.upright_margin_deg > c.upright_max_deg:
            raise InputError(
                f"delivery pose upright_margin_deg {self.upright_margin_deg} is above the "
                f"limit upright_max_deg {c.upright_max_deg}"
            )
        if c.blade_min_deg + self.blade_margin_deg > 180:
            raise InputError(
                f"delivery pose blade_margin_deg {self.blade_margin_deg} takes blade_min_deg "
                f"{c.blade_min_deg} past 180 deg"
            )


@dataclass(frozen=True)
class DeliveryPose:
    """The chosen pose or a recorded failure: ``T_world_obj`` / ``T_world_gripper`` (4, 4),
    the predicted ``visibility`` / ``reachability`` / ``margin`` / ``key`` there, the predicted
    ``constraints`` record, ``constraints_met``, ``level`` ("grid", "finer_rotations"),
    ``refined`` (the continuous step improved it), IK calls, candidate counts, seconds."""

    success: bool
    T_world_obj: np.ndarray | None
    T_world_gripper: np.ndarray | None
    visibility: float | None
    reachability: float | None
    margin: float | None
    key: float | None
    constraints: dict
    constraints_met: bool
    level: str | None
    refined: bool
    n_candidates: dict
    n_ik_calls: int
    seconds: float
    failure: str | None
    ik_result: Any = field(default=None, repr=False, compare=False)

    @property
    def n_reachable_tested(self) -> int:
        """1 when a pose was found (the search stops at the feasible ones it keeps), else 0."""
        return int(self.success)

    def to_json(self) -> dict:
        def arr(a):
            return None if a is None else np.asarray(a).tolist()

        out = {k: v for k, v in self.__dict__.items() if k != "ik_result"}
        out["n_candidates"] = dict(self.n_candidates)
        out["T_world_obj"] = arr(self.T_world_obj)
        out["T_world_gripper"] = arr(self.T_world_gripper)
        return out


@dataclass(frozen=True)
class DeliveryProblem:
    """Everything fixed during one search: the held scene (object frame), the object's
    presentation rule, the handover point (3,), the anchor (3,, object frame), the eye (3,),
    the receiver and its body boxes."""

    scene: HeldScene
    rule: cons.PresentationRule
    point_world: np.ndarray
    anchor_obj: np.ndarray
    eye_world: np.ndarray
    human: HumanModel
    body: cons.ReceiverBody | None

    def evaluate(self, T_world_obj: np.ndarray, config: DeliveryPoseConfig):
        """(scores, constraints dict, ok (K,), key (K,)) of K poses."""
        s = predict_scores(self.scene, T_world_obj, self.eye_world, self.human)
        c = cons.evaluate(
            self.rule,
            T_world_obj,
            self.scene.object_points_obj,
            self.scene.clearance_points_obj,
            self.body,
            config.planning_constraints(),
        )
        ok = cons.all_ok(c, len(s.margin))
        return s, c, ok, s.margin + config.soft_weight * s.soft


def _pose(R0: np.ndarray, x: np.ndarray, problem: DeliveryProblem) -> np.ndarray:
    R = Rotation.from_rotvec(x[:3]).as_matrix() @ R0
    return object_poses(R[None], problem.point_world + x[3:], problem.anchor_obj)[0]


def _refine(
    T0: np.ndarray, problem: DeliveryProblem, config: DeliveryPoseConfig
) -> tuple[np.ndarray, float]:
    """Bounded Powell from `T0`; returns (best pose, its key with the penalty)."""
    R0 = T0[:3, :3]
    r, o = np.deg2rad(config.refine_max_deg), config.refine_max_offset_m
    # the anchor is where T0 puts it: offsets are relative to that position
    base = problem.point_world
    shift = T0[:3, 3] + R0 @ problem.anchor_obj - base

    def objective(x: np.ndarray) -> float:
        T = _pose(R0, np.concatenate([x[:3], x[3:] + shift]), problem)
        _, _, ok, key = problem.evaluate(T[None], config)
        return -(float(key[0]) - (0.0 if ok[0] else 10.0))

    bounds = [(-r, r)] * 3 + [(-o, o)] * 3
    res = minimize(
        objective,
        np.zeros(6),
        method="Powell",
        bounds=bounds,
        options={"maxfev": config.refine_max_evals, "xtol": 1e-3, "ftol": 1e-4},
    )
    x = np.asarray(res.x, float)
    return _pose(R0, np.concatenate([x[:3], x[3:] + shift]), problem), -float(res.fun)


@dataclass(frozen=True)
class _SearchRun:
    """The state shared by one delivery pose search: the problem, the grasp ``T_og`` (4, 4,
    gripper in the object frame), the IK cache, the settings, whether to refine, the
    candidate counts per level (filled as levels are reached), the cache's call count at
    the start and the start time (`time.perf_counter`, s)."""

    problem: DeliveryProblem
    T_og: np.ndarray
    cache: ReachabilityCache
    config: DeliveryPoseConfig
    refine: bool
    n_cand: dict[str, int]
    calls0: int
    t0: float


def _checked_grasp(T_obj_gripper: np.ndarray) -> np.ndarray:
    """The grasp as a float (4, 4) pose; `InputError` unless it is a finite 4x4."""
    T_og = np.asarray(T_obj_gripper, float)
    if T_og.shape != (4, 4) or not np.isfinite(T_og).all():
        raise InputError(f"T_obj_gripper must be a finite 4x4 pose, got {T_og.shape}")
    return T_og


def _search_levels(config: DeliveryPoseConfig) -> list[tuple[str, np.ndarray, int]]:
    """(name, rotations (K, 3, 3), IK call budget) of each level: the main set, then the
    finer one when ``widen_step_deg`` is finer."""
    levels = [("grid", orientation_candidates(config.step_deg), config.max_ik_calls)]
    if config.widen_step_deg is not None and config.widen_step_deg < config.step_deg:
        levels.append(
            (
                "finer_rotations",
                orientation_candidates(config.widen_step_deg),
                config.widen_max_ik_calls,
            )
        )
    return levels


def _feasible_candidates(
    run: _SearchRun,
    T_obj: np.ndarray,
    ok: np.ndarray,
    key: np.ndarray,
    budget: int,
    keep: int,
    has_fallback: bool,
) -> tuple[list[tuple[int, Any]], int | None, Any]:
    """IK-test the K candidates ``T_obj`` (K, 4, 4) world in ranking order (constraint-
    satisfying ones, ``ok`` (K,) bool, first, then by ``key`` (K,)) within ``budget`` new
    IK calls. Returns the first ``keep`` feasible satisfying ones as (index, IK answer), and
    the index and IK answer of the first feasible violating one, where the testing stops
    (None, None when none is met; with ``has_fallback`` a violating one is already known
    and the testing stops at the first violating candidate)."""
    cache, T_og = run.cache, run.T_og
    order = np.lexsort((-key, ~ok))  # constraint-satisfying first, then by key
    kept: list[tuple[int, Any]] = []
    spent0 = cache.calls
    for i in order:
        if cache.calls - spent0 >= budget and not cache.known(T_obj[i] @ T_og):
            break
        if not ok[i] and has_fallback:
            break  # a violating fallback is already known; the rest are worse
        feasible, res = cache(T_obj[i] @ T_og)
        if not feasible:
            continue
        if not ok[i]:
            return kept, i, res
        kept.append((int(i), res))
        if len(kept) >= keep:
            break
    return kept, None, None


def search_delivery_pose(
    problem: DeliveryProblem,
    T_obj_gripper: np.ndarray,
    reachable: ReachabilityCache | Callable[[np.ndarray], Any],
    config: DeliveryPoseConfig = DeliveryPoseConfig(),
    refine: bool = True,
) -> DeliveryPose:
    """The best IK-feasible delivery pose (module docstring). ``T_obj_gripper`` (4, 4) the
    grasp (the same one `problem.scene` was built with); ``reachable(T_world_gripper)`` the
    robot's IK test (bool or a result with ``.success``), wrapped in a cache if it is not one.
    With ``refine=False`` only the first feasible candidate is sought (the grasp choice's fast
    estimate)."""
    t0 = time.perf_counter()
    cache = reachable if isinstance(reachable, ReachabilityCache) else ReachabilityCache(reachable)
    calls0 = cache.calls
    T_og = _checked_grasp(T_obj_gripper)
    levels = _search_levels(config)
    n_cand: dict[str, int] = {}
    run = _SearchRun(problem, T_og, cache, config, refine, n_cand, calls0, t0)
    keep = 1 if not refine else max(1, config.refine_top)
    fallback = None  # best feasible pose violating a constraint: (T, scores, c, i, level, res)
    for level, rotations, budget in levels:
        T_obj = object_poses(rotations, problem.point_world, problem.anchor_obj)
        n_cand[level] = len(T_obj)
        scores, c, ok, key = problem.evaluate(T_obj, config)
        kept, i, res = _feasible_candidates(run, T_obj, ok, key, budget, keep, fallback is not None)
        if i is not None:
            fallback = (T_obj[i], scores, c, i, level, res)
        if kept:
            return _finish(run, T_obj, key, kept, level)
    if fallback is not None:
        return _fallback_pose(run, *fallback)
    return _failed_pose(run)


def _fallback_pose(
    run: _SearchRun,
    T: np.ndarray,
    scores: PredictedScores,
    c: dict,
    i: int,
    level: str,
    res: Any,
) -> DeliveryPose:
    """The best feasible pose violating a constraint, ``T`` (4, 4) world (candidate ``i`` of
    ``level``, its ``scores`` and constraint record ``c``, IK answer ``res``), recorded as
    such."""
    log.warning("no IK-feasible delivery pose meets the constraints; best violating one taken")
    return DeliveryPose(
        True,
        T,
        T @ run.T_og,
        float(scores.visibility[i]),
        float(scores.reachability[i]),
        float(scores.margin[i]),
        None,
        cons.record(c, i),
        False,
        level,
        False,
        run.n_cand,
        run.cache.calls - run.calls0,
        time.perf_counter() - run.t0,
        None,
        res,
    )


def _failed_pose(run: _SearchRun) -> DeliveryPose:
    """The recorded failure when no candidate of any level is IK-feasible."""
    n_total, n_ik = sum(run.n_cand.values()), run.cache.calls - run.calls0
    why = f"none of the {n_total} delivery candidates is IK-feasible ({n_ik} IK calls)"
    log.warning("delivery pose search failed: %s", why)
    return DeliveryPose(
        False,
        None,
        None,
        None,
        None,
        None,
        None,
        {},
        False,
        None,
        False,
        run.n_cand,
        run.cache.calls - run.calls0,
        time.perf_counter() - run.t0,
        why,
    )


def _finish(
    run: _SearchRun,
    T_obj: np.ndarray,
    key: np.ndarray,
    kept: list[tuple[int, Any]],
    level: str,
) -> DeliveryPose:
    """The pose of the first ``kept`` (index, IK answer) candidate of ``T_obj`` (K, 4, 4)
    world, or, with ``run.refine``, the best refined pose of the kept ones when it is
    feasible and beats it; its predicted scores and constraints re-evaluated."""
    problem, T_og, cache, config = run.problem, run.T_og, run.cache, run.config
    i, res = kept[0]
    best_T, best_key, refined = T_obj[i], float(key[i]), False
    if run.refine:
        tried = []
        for j, _ in kept:
            T_ref, k_ref = _refine(T_obj[j], problem, config)
            tried.append((k_ref, j, T_ref))
        for k_ref, _j, T_ref in sorted(tried, key=lambda t: -t[0]):
            if k_ref <= best_key + 1e-9:
                break
            feasible, r = cache(T_ref @ T_og)
            if feasible:
                best_T, best_key, refined, res = T_ref, k_ref, True, r
                break
    s, c_best, ok, k_best = problem.evaluate(best_T[None], config)
    return DeliveryPose(
        True,
        best_T,
        best_T @ T_og,
        float(s.visibility[0]),
        float(s.reachability[0]),
        float(s.margin[0]),
        float(k_best[0]),
        cons.record(c_best, 0),
        bool(ok[0]),
        level,
        refined,
        run.n_cand,
        cache.calls - run.calls0,
        time.perf_counter() - run.t0,
        None,
        res,
    )


__all__ = [
    "DeliveryPoseConfig",
    "DeliveryPose",
    "DeliveryProblem",
    "search_delivery_pose",
]
