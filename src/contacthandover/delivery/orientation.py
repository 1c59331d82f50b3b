"""The handover orientation: turn the grasped object so its contact cluster faces the receiver.

**Candidates.** An orientation is "where the object's x axis points" times "the roll about that
axis". At 45 deg granularity the directions are the 26 points of the 3 x 3 x 3 cube surface
{-1, 0, 1}^3 minus the centre (normalised: 6 faces, 12 edges, 8 corners, neighbours 35-45 deg
apart) and the rolls are 8 steps of 45 deg: R = Rot(d, roll) @ Align(x -> d), with Align the
shortest rotation (180 deg about z for d = -x). Rotations that coincide to 1e-6 are removed;
at 45 deg none do, which gives **208** orientations. The finer 22.5 deg set uses the
{-2..2}^3 cube surface (98 directions) x 16 rolls = 1568, of which 1360 are new.

**Placement.** The object's anchor point (default its frame origin; the pipeline passes the
mesh centre) sits at the handover point, as in the paper: the receiver's hand goes to the
object there. Placing the cluster centre there instead would make the eye-distance cost flat
to first order (the sum of distances of points spread around a fixed centre to a far point
does not change when they rotate about it), and placing the fingertips there would shift the
object by the grasp depth, differently for every grasp. The gripper follows from the fixed
grasp: ``T_world_gripper = T_world_obj_target @ T_obj_gripper``.

**Choice.** The cost of an orientation is the summed distance (m) from the contact cluster's
points (object frame, moved with the object) to the receiver's eyes. Candidates are sorted by
cost and handed to the robot's reachability test (``reachable(T_world_gripper)`` -> bool or a
result with ``.success``) in that order; the first reachable one is the argmin over the
reachable candidates, with as few IK calls as possible. Results are cached by pose.

**Widening**, recorded in ``level``: "grid" (45 deg at the point), then "finer_rotations"
(the new 22.5 deg orientations at the point), then "position_offsets" (the 45 deg set at the
point moved ``offset_m`` along +-x, +-y, +-z world). The 45 deg grid is tested in full (208
calls at most); each widening level gets at most ``widen_max_ik_calls`` new IK calls, its
cheapest candidates first (the offset level takes its six positions in turn, each in its own
cost order) (default 150: at most 508 calls, ~10 s at 20 ms a call, when nothing
is reachable). If nothing is, the result is a recorded failure, never an unreachable pose.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Literal, get_args

import numpy as np

from contacthandover.errors import InputError
from contacthandover.transforms import apply, invert

log = logging.getLogger(__name__)

LEVELS = ("grid", "finer_rotations", "position_offsets")


OrientationMode = Literal["contacts", "random", "keep", "receiver", "oracle"]
ORIENTATION_MODES: tuple[str, ...] = get_args(OrientationMode)


@dataclass(frozen=True)
class OrientationConfig:
    """``step_deg``: granularity of the main set (90, or 45 / k deg for an integer k);
    ``widen_step_deg``: of the finer set (None: no finer level); ``offset_m``: position offsets
    of the last level (0: none); ``widen_max_ik_calls``: budget of new IK calls of each
    widening level, tried cheapest first (the 45 deg grid is always tested in full);
    ``pose_key_decimals``: rounding of the pose cache key (metres and matrix entries);
    ``mode``: how the delivery orientation is chosen: "contacts" (the contact cluster closest
    to the receiver's eyes, `choose_orientation`), "random" (a seeded random reachable one,
    `random_reachable_orientation`), "keep" (none: the post-grasp pose relative to the base),
    "receiver" (the best predicted visibility and reachability for the receiver under the
    presentation constraints, `contacthandover.delivery.delivery_pose`; ours+),
    "oracle" (a ceiling: the reachable candidate the metric scores best under
    ``oracle_reading``, `contacthandover.delivery.oracle`)."""

    mode: OrientationMode = "contacts"
    step_deg: float = 45.0
    widen_step_deg: float | None = 22.5
    offset_m: float = 0.05
    widen_max_ik_calls: int = 150
    pose_key_decimals: int = 6
    oracle_reading: Literal["strict", "lenient"] = "strict"

    def __post_init__(self) -> None:
        check_orientation_steps("orientation", self.step_deg, self.widen_step_deg)
        if not (np.isfinite(self.offset_m) and self.offset_m >= 0):
            raise InputError(
                f"orientation offset_m must be a finite number >= 0, got {self.offset_m}"
            )
        if self.widen_max_ik_calls < 0:
            raise InputError(
                f"orientation widen_max_ik_calls must be >= 0, got {self.widen_max_ik_calls}"
            )
        if not 0 <= self.pose_key_decimals <= 15:
            raise InputError(
                f"orientation pose_key_decimals must be 0..15, got {self.pose_key_decimals}"
            )
        if self.mode not in ORIENTATION_MODES:
            raise InputError(
                f"unknown orientation mode '{self.mode}'; use one of {', '.join(ORIENTATION_MODES)}"
            )
        if self.oracle_reading not in ("strict", "lenient"):
            raise InputError(
                f"unknown orientation oracle_reading {self.oracle_reading!r}; use strict or lenient"
            )


MIN_STEP_DEG = 45.0 / 8  # finer sets grow as (45 / step)^3: 24,576 orientations here


def check_orientation_steps(owner: str, step_deg: float, widen_step_deg: float | None) -> None:
    """`InputError` naming the field unless ``step_deg`` and ``widen_step_deg`` (None: no
    finer level) are 90 or 45 / k deg for an integer k in 1..8."""
    for name, s in (("step_deg", step_deg), ("widen_step_deg", widen_step_deg)):
        if s is not None and not (s >= MIN_STEP_DEG - 1e-9 and _is_divisor_of_90(s)):
            raise InputError(
                f"{owner} {name} {s} deg must be 90 or 45 / k deg for an integer k in 1..8"
            )


def _is_divisor_of_90(step: float) -> bool:
    """90 deg, or 45 / k deg for an integer k >= 1."""
    if abs(step - 90.0) < 1e-9:
        return True
    k = 45.0 / step if step > 0 else 0.0
    return k >= 1 and abs(k - round(k)) < 1e-9


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def _align_x(d: np.ndarray) -> np.ndarray:
    """Shortest rotation taking +x to the unit vector d (180 deg about z when d = -x)."""
    x = np.array([1.0, 0.0, 0.0])
    c = float(np.dot(x, d))
    if c < -1 + 1e-12:
        return _axis_angle(np.array([0.0, 0.0, 1.0]), np.pi)
    axis = np.cross(x, d)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return np.eye(3)
    return _axis_angle(axis, np.arctan2(s, c))


def cube_directions(k: int) -> np.ndarray:
    """Unit directions through the surface points of the cube {-k..k}^3, (N, 3)."""
    v = np.arange(-k, k + 1)
    g = np.stack(np.meshgrid(v, v, v, indexing="ij"), -1).reshape(-1, 3)
    g = g[np.abs(g).max(1) == k].astype(float)
    return g / np.linalg.norm(g, axis=1, keepdims=True)


def _rotation_key(R: np.ndarray) -> bytes:
    return (np.round(R, 6) + 0.0).tobytes()  # + 0.0 turns -0.0 into 0.0


def orientation_candidates(step_deg: float = 45.0) -> np.ndarray:
    """Object orientations ``R_world_obj`` (K, 3, 3) at `step_deg` granularity, duplicates
    removed (module docstring): 208 at 45 deg, 1568 at 22.5 deg, 24 at 90 deg."""
    return _candidates(float(step_deg)).copy()


@lru_cache(maxsize=8)
def _candidates(step_deg: float) -> np.ndarray:
    if not _is_divisor_of_90(step_deg):
        raise InputError(f"orientation step {step_deg} deg must be 90 or 45 / k, k integer")
    if abs(step_deg - 90.0) < 1e-9:
        dirs = np.concatenate([np.eye(3), -np.eye(3)])  # the 6 face directions
    else:
        dirs = cube_directions(int(round(45.0 / step_deg)))
    rolls = np.deg2rad(step_deg) * np.arange(int(round(360.0 / step_deg)))
    out, seen = [], set()
    for d in dirs:
        A = _align_x(d)
        for r in rolls:
            R = _axis_angle(d, r) @ A
            key = _rotation_key(R)
            if key not in seen:
                seen.add(key)
                out.append(R)
    return np.array(out)


def _is_success(result: Any) -> bool:
    if hasattr(result, "success"):
        return bool(result.success)
    return bool(result)


class ReachabilityCache:
    """Wraps ``reachable(T_world_gripper) -> bool | result with .success`` and remembers each
    answer by the pose rounded to ``decimals``. Share one per robot base pose and grasp."""

    def __init__(self, reachable: Callable[[np.ndarray], Any], decimals: int = 6):
        self.reachable = reachable
        self.decimals = decimals
        self.results: dict[bytes, Any] = {}
        self.calls = 0
        self.hits = 0
        self.seconds = 0.0

    def key(self, T_world_gripper: np.ndarray) -> bytes:
        return (np.round(np.asarray(T_world_gripper, float), self.decimals) + 0.0).tobytes()

    def known(self, T_world_gripper: np.ndarray) -> bool:
        return self.key(T_world_gripper) in self.results

    def __call__(self, T_world_gripper: np.ndarray) -> tuple[bool, Any]:
        key = self.key(T_world_gripper)
        if key in self.results:
            self.hits += 1
        else:
            t0 = time.perf_counter()
            self.results[key] = self.reachable(np.array(T_world_gripper, dtype=float))
            self.seconds += time.perf_counter() - t0
            self.calls += 1
        res = self.results[key]
        return _is_success(res), res


@dataclass(frozen=True)
class OrientationResult:
    """The chosen object pose at handover, or a recorded failure.

    ``T_world_obj``/``T_world_gripper`` (4, 4) or None; ``cost_m`` summed cluster-to-eye
    distance (m, None without cluster points); ``level`` the widening level that succeeded;
    ``offset_world`` the position offset used (3,); ``n_candidates`` per level (levels reached
    only); ``n_tested``/``n_reachable_tested`` poses handed to the reachability test and how many
    passed (the search stops at the first reachable one); ``ik_calls`` new calls,
    ``cache_hits``; ``failure`` None or why; ``ik_result`` the reachability answer for the
    chosen pose (not serialised)."""

    success: bool
    method: str
    T_world_obj: np.ndarray | None
    T_world_gripper: np.ndarray | None
    cost_m: float | None
    level: str | None
    offset_world: np.ndarray | None
    n_candidates: dict[str, int]
    n_tested: int
    n_reachable_tested: int
    ik_calls: int
    cache_hits: int
    seconds: float
    failure: str | None
    ik_result: Any = field(default=None, repr=False, compare=False)

    def to_json(self) -> dict:
        def arr(a):
            return None if a is None else np.asarray(a).tolist()

        return {
            "success": self.success,
            "method": self.method,
            "T_world_obj": arr(self.T_world_obj),
            "T_world_gripper": arr(self.T_world_gripper),
            "cost_m": self.cost_m,
            "level": self.level,
            "offset_world": arr(self.offset_world),
            "n_candidates": dict(self.n_candidates),
            "n_tested": self.n_tested,
            "n_reachable_tested": self.n_reachable_tested,
            "ik_calls": self.ik_calls,
            "cache_hits": self.cache_hits,
            "seconds": self.seconds,
            "failure": self.failure,
        }


def object_poses(
    R_world_obj: np.ndarray, point_world: np.ndarray, anchor_obj: np.ndarray
) -> np.ndarray:
    """(K, 4, 4) object poses with orientation R (K, 3, 3) and `anchor_obj` at `point_world`."""
    K = R_world_obj.shape[0]
    T = np.tile(np.eye(4), (K, 1, 1))
    T[:, :3, :3] = R_world_obj
    T[:, :3, 3] = point_world - R_world_obj @ anchor_obj
    return T


def eye_distance_cost(
    T_world_obj: np.ndarray, points_obj: np.ndarray, eye_world: np.ndarray
) -> np.ndarray:
    """(K,) summed distance (m) from the points (P, 3, object frame) posed by each of the K
    object poses (K, 4, 4) to `eye_world` (3,)."""
    p = np.einsum("kij,pj->kpi", T_world_obj[:, :3, :3], points_obj) + T_world_obj[:, None, :3, 3]
    return np.linalg.norm(p - eye_world, axis=-1).sum(-1)


def _check_inputs(point, T_obj_gripper, points_obj, eye, anchor):
    point = np.asarray(point, dtype=float).reshape(-1)
    T = np.asarray(T_obj_gripper, dtype=float)
    pts = np.asarray(points_obj, dtype=float).reshape(-1, 3)
    eye = np.asarray(eye, dtype=float).reshape(-1)
    anchor = np.zeros(3) if anchor is None else np.asarray(anchor, dtype=float).reshape(-1)
    if point.shape != (3,) or eye.shape != (3,) or anchor.shape != (3,) or T.shape != (4, 4):
        raise InputError(
            "orientation search needs a (3,) handover point, eye and anchor and a (4, 4) "
            f"T_obj_gripper; got {point.shape}, {eye.shape}, {anchor.shape}, {T.shape}"
        )
    if not all(np.isfinite(a).all() for a in (point, T, pts, eye, anchor)):
        raise InputError("orientation search input contains NaN/inf")
    return point, T, pts, eye, anchor


def _levels(config: OrientationConfig):
    """Yields (name, rotations (K, 3, 3), offsets list of (3,)) per widening level, lazily."""
    main = orientation_candidates(config.step_deg)
    yield "grid", main, [np.zeros(3)]
    if config.widen_step_deg is not None and config.widen_step_deg < config.step_deg:
        seen = {_rotation_key(R) for R in main}
        fine = [
            R for R in orientation_candidates(config.widen_step_deg) if _rotation_key(R) not in seen
        ]
        if fine:
            yield "finer_rotations", np.array(fine), [np.zeros(3)]
    if config.offset_m > 0:
        offs = [s * config.offset_m * e for e in np.eye(3) for s in (1.0, -1.0)]
        yield "position_offsets", main, offs


def _level_order(
    method: str,
    cost: np.ndarray | None,
    n_rotations: int,
    n_offsets: int,
    rng: np.random.Generator | None,
) -> np.ndarray:
    """(K,) the order in which a level's K = n_rotations x n_offsets candidates (offset-major)
    are tested: a permutation from ``rng`` for "random", else by ``cost`` (K,) m (stable;
    each offset in its own cost order, interleaved, when there are several), or as listed
    when there is no cost."""
    n = n_rotations * n_offsets
    if method == "random":
        return rng.permutation(n)
    if cost is None:
        return np.arange(n)  # no contact points: every orientation costs the same
    if n_offsets > 1:
        # interleave the offsets, each in its own cost order, so that a limited budget
        # tries every moved position with its best orientations first
        per = [
            k * n_rotations
            + np.argsort(cost[k * n_rotations : (k + 1) * n_rotations], kind="stable")
            for k in range(n_offsets)
        ]
        return np.stack(per, 1).reshape(-1)
    return np.argsort(cost, kind="stable")


def _first_reachable(
    name: str,
    T_grip: np.ndarray,
    order: np.ndarray,
    cache: ReachabilityCache,
    config: OrientationConfig,
) -> tuple[int | None, Any, int, bool]:
    """Test the gripper poses ``T_grip`` (K, 4, 4) world in ``order`` until one is reachable;
    a widening level stops when its ``widen_max_ik_calls`` new IK calls are spent. Returns
    (the reachable candidate's index or None, its reachability answer, poses tested,
    whether the budget stopped the level)."""
    tested = 0
    calls_before = cache.calls
    for i in order:
        spent = cache.calls - calls_before
        if name != "grid" and spent >= config.widen_max_ik_calls:
            if not cache.known(T_grip[i]):
                return None, None, tested, True
        ok, res = cache(T_grip[i])
        tested += 1
        if ok:
            return i, res, tested, False
    return None, None, tested, False


@dataclass(frozen=True)
class _SearchRecord:
    """What every result of one search records: the method, the candidate counts per level
    (filled as levels are reached), the cache and its counters at the start, the start time."""

    method: str
    n_candidates: dict[str, int]
    cache: ReachabilityCache
    calls0: int
    hits0: int
    t0: float

    def finish(self, tested: int, reachable_tested: int, **kw) -> OrientationResult:
        """The `OrientationResult` with these counts and the pose fields ``kw``."""
        return OrientationResult(
            method=self.method,
            n_candidates=self.n_candidates,
            n_tested=tested,
            n_reachable_tested=reachable_tested,
            ik_calls=self.cache.calls - self.calls0,
            cache_hits=self.cache.hits - self.hits0,
            seconds=time.perf_counter() - self.t0,
            **kw,
        )


def _failure_reason(
    tested: int, n_cand: dict[str, int], budget_hit: list[str], config: OrientationConfig
) -> str:
    """Why no pose was found: how many were tested of how many candidates, and the levels
    whose IK budget ran out."""
    total = sum(n_cand.values())
    why = f"none of {tested} tested poses is reachable ({total} candidates in {', '.join(n_cand)}"
    why += (
        f"; IK budget of {config.widen_max_ik_calls} spent in {', '.join(budget_hit)})"
        if (budget_hit)
        else ")"
    )
    return why


def _search(
    method: str,
    point_world: np.ndarray,
    T_obj_gripper: np.ndarray,
    points_obj: np.ndarray,
    eye_world: np.ndarray,
    cache: ReachabilityCache,
    config: OrientationConfig,
    anchor_obj: np.ndarray | None,
    rng: np.random.Generator | None,
) -> OrientationResult:
    """The search shared by `choose_orientation` and `random_reachable_orientation`: the
    levels in turn, each's candidates ordered (`_level_order`) and tested until one is
    reachable (`_first_reachable`); a recorded failure when none is."""
    t0 = time.perf_counter()
    point, T_og, pts, eye, anchor = _check_inputs(
        point_world, T_obj_gripper, points_obj, eye_world, anchor_obj
    )
    n_cand: dict[str, int] = {}
    record = _SearchRecord(method, n_cand, cache, cache.calls, cache.hits, t0)
    tested = 0
    budget_hit: list[str] = []
    for name, rotations, offsets in _levels(config):
        T_obj = np.concatenate([object_poses(rotations, point + o, anchor) for o in offsets])
        off = np.repeat(np.array(offsets), len(rotations), axis=0)
        n_cand[name] = len(T_obj)
        cost = eye_distance_cost(T_obj, pts, eye) if len(pts) else None
        order = _level_order(method, cost, len(rotations), len(offsets), rng)
        T_grip = T_obj @ T_og
        i, res, n_tested, hit = _first_reachable(name, T_grip, order, cache, config)
        tested += n_tested
        if hit:
            budget_hit.append(name)
        if i is not None:
            if name != "grid":
                log.warning("handover orientation found only after widening: %s", name)
            return record.finish(
                tested,
                1,
                success=True,
                T_world_obj=T_obj[i],
                T_world_gripper=T_grip[i],
                cost_m=None if cost is None else float(cost[i]),
                level=name,
                offset_world=off[i],
                failure=None,
                ik_result=res,
            )
    why = _failure_reason(tested, n_cand, budget_hit, config)
    log.warning("handover orientation failed: %s", why)
    return record.finish(
        tested,
        0,
        success=False,
        T_world_obj=None,
        T_world_gripper=None,
        cost_m=None,
        level=None,
        offset_world=None,
        failure=why,
    )


def choose_orientation(
    point_world: np.ndarray,
    T_obj_gripper: np.ndarray,
    cluster_points_obj: np.ndarray,
    eye_world: np.ndarray,
    reachable: ReachabilityCache | Callable[[np.ndarray], Any],
    config: OrientationConfig = OrientationConfig(),
    anchor_obj: np.ndarray | None = None,
) -> OrientationResult:
    """The reachable orientation minimising the summed cluster-to-eye distance.

    ``point_world`` (3,) handover point; ``T_obj_gripper`` (4, 4) the executed grasp (gripper in
    the object frame); ``cluster_points_obj`` (P, 3) contact cluster in the object frame;
    ``eye_world`` (3,); ``reachable`` a callable or a shared `ReachabilityCache`;
    ``anchor_obj`` (3,) the object point put at the handover point (default: origin)."""
    cache = (
        reachable
        if isinstance(reachable, ReachabilityCache)
        else ReachabilityCache(reachable, config.pose_key_decimals)
    )
    return _search(
        "min_eye_distance",
        point_world,
        T_obj_gripper,
        cluster_points_obj,
        eye_world,
        cache,
        config,
        anchor_obj,
        None,
    )


def random_reachable_orientation(
    point_world: np.ndarray,
    T_obj_gripper: np.ndarray,
    reachable: ReachabilityCache | Callable[[np.ndarray], Any],
    rng: np.random.Generator,
    config: OrientationConfig = OrientationConfig(),
    anchor_obj: np.ndarray | None = None,
    cluster_points_obj: np.ndarray | None = None,
    eye_world: np.ndarray | None = None,
) -> OrientationResult:
    """A uniformly random reachable orientation (ablations A2/A3): the candidates of each level
    in a random order from `rng`, the first reachable one. The cost is reported when the
    cluster and eye are given."""
    cache = (
        reachable
        if isinstance(reachable, ReachabilityCache)
        else ReachabilityCache(reachable, config.pose_key_decimals)
    )
    pts = np.zeros((0, 3)) if cluster_points_obj is None else cluster_points_obj
    eye = np.zeros(3) if eye_world is None else eye_world
    return _search("random", point_world, T_obj_gripper, pts, eye, cache, config, anchor_obj, rng)


def grasp_in_object(T_world_obj: np.ndarray, T_world_gripper: np.ndarray) -> np.ndarray:
    """``T_obj_gripper`` of an executed grasp from the object and gripper poses (4, 4)."""
    return invert(np.asarray(T_world_obj, float)) @ np.asarray(T_world_gripper, float)


def to_object_frame(T_world_obj: np.ndarray, points_world: np.ndarray) -> np.ndarray:
    """(P, 3) world points into the object frame."""
    T = invert(np.asarray(T_world_obj, float))
    return apply(T, np.asarray(points_world, float).reshape(-1, 3))


__all__ = [
    "OrientationConfig",
    "OrientationResult",
    "ReachabilityCache",
    "choose_orientation",
    "random_reachable_orientation",
    "orientation_candidates",
    "object_poses",
    "eye_distance_cost",
    "grasp_in_object",
    "to_object_frame",
]
