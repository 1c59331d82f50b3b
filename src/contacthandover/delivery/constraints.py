"""Natural and safe presentation: the constraints a delivery pose must satisfy (issue 17).

- **upright** (open containers, `presentation.yaml`): the object's ``up`` axis stays within
  ``upright_max_deg`` of world +z. Value: the tilt in degrees.
- **blade_away** (knife, scissors): the angle between the blade's ``tip`` axis and the
  horizontal direction from the object's origin to the receiver's body axis exceeds
  ``blade_min_deg`` (the point never faces the body). Value: that angle in degrees.
- **object_clearance** / **gripper_clearance**: the object and the gripper stay at least
  ``clearance_min_m`` from the receiver's body. The body is a set of world-frame boxes
  (`ReceiverBody`, e.g. the figure's link bounding boxes); value: the smallest distance (m)
  from the object estimate's / gripper boxes' surface points to them.

Each evaluates vectorised over K candidate poses (`evaluate`), and an episode records
``{name: {"ok": bool, "value": float, "limit": float}}`` (`record`). Objects without a rule
get only the clearance constraints.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from contacthandover.errors import InputError

RULES_PATH = Path(__file__).with_name("presentation.yaml")


@dataclass(frozen=True)
class ConstraintConfig:
    """Limits: container tilt (deg, 0..180), blade-to-body angle (deg, 0..180), body
    clearance (m, >= 0)."""

    upright_max_deg: float = 30.0
    blade_min_deg: float = 90.0
    clearance_min_m: float = 0.05

    def __post_init__(self) -> None:
        for name in ("upright_max_deg", "blade_min_deg"):
            if not 0 <= getattr(self, name) <= 180:
                raise InputError(
                    f"ConstraintConfig.{name} must be an angle in 0..180 deg, got "
                    f"{getattr(self, name)}"
                )
        if not (np.isfinite(self.clearance_min_m) and self.clearance_min_m >= 0):
            raise InputError(
                f"ConstraintConfig.clearance_min_m must be a finite number >= 0 (m), got "
                f"{self.clearance_min_m}"
            )


@dataclass(frozen=True)
class ReceiverBody:
    """The receiver's body as B axis-aligned world boxes: ``lo`` and ``hi`` (B, 3) metres,
    plus the vertical body axis ``axis_xy`` (2,)."""

    lo: np.ndarray
    hi: np.ndarray
    axis_xy: np.ndarray

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if lo.ndim != 2 or lo.shape[1] != 3 or lo.shape != hi.shape or len(lo) == 0:
            raise InputError(
                f"receiver body boxes must be (B, 3) lo/hi, got {lo.shape}, {hi.shape}"
            )
        if np.any(hi < lo) or not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise InputError("receiver body boxes need finite lo <= hi")

    def near(self, centre_world: np.ndarray, radius_m: float) -> ReceiverBody | None:
        """The boxes within `radius_m` of `centre_world` (3,), None if there are none."""
        c = np.asarray(centre_world, float).reshape(3)
        d = np.linalg.norm(np.maximum(np.maximum(self.lo - c, c - self.hi), 0.0), axis=1)
        keep = d <= radius_m
        if not keep.any():
            return None
        return ReceiverBody(self.lo[keep], self.hi[keep], self.axis_xy)

    def distance(self, points_world: np.ndarray) -> np.ndarray:
        """(...,) distance (m) from points (..., 3) to the nearest box (0 inside one)."""
        p = np.asarray(points_world, float)
        best = np.full(p.shape[:-1], np.inf)
        for lo, hi in zip(self.lo, self.hi, strict=True):  # B is small: loop, stay in memory
            gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
            best = np.minimum(best, np.einsum("...i,...i->...", gap, gap))
        return np.sqrt(best)


@dataclass(frozen=True)
class PresentationRule:
    """The object's rule: ``up`` (3,) for an open container, ``tip`` (3,) for a blade."""

    up: np.ndarray | None = None
    tip: np.ndarray | None = None


@lru_cache(maxsize=4)
def _rules(path: str) -> dict:
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(f"unreadable presentation rules {path}: {exc}") from exc
    return data


def _unit(v, what: str) -> np.ndarray:
    a = np.asarray(v, float).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all() or np.linalg.norm(a) < 1e-9:
        raise InputError(f"presentation rule {what} must be a non-zero 3-vector, got {v}")
    return a / np.linalg.norm(a)


def rule_for(object_name: str, path: Path = RULES_PATH) -> PresentationRule:
    """The presentation rule of `object_name` from `presentation.yaml` (empty if none)."""
    data = _rules(str(path))
    up = (data.get("upright") or {}).get(object_name)
    tip = (data.get("blade") or {}).get(object_name)
    return PresentationRule(
        up=None if up is None else _unit(up["up"], f"{object_name}.up"),
        tip=None if tip is None else _unit(tip["tip"], f"{object_name}.tip"),
    )


def evaluate(
    rule: PresentationRule,
    T_world_obj: np.ndarray,
    object_points_obj: np.ndarray,
    gripper_points_obj: np.ndarray,
    body: ReceiverBody | None,
    config: ConstraintConfig = ConstraintConfig(),
) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """Per constraint name: ((K,) ok bool, (K,) value, limit) for K poses (K, 4, 4).
    ``object_points_obj`` / ``gripper_points_obj`` (N, 3) / (G, 3) object frame (the gripper
    rigidly held); without a `body` (or without points of a part) the clearance constraints
    are left out."""
    T = np.asarray(T_world_obj, float)
    if T.ndim == 2:
        T = T[None]
    R = T[:, :3, :3]
    out: dict[str, tuple[np.ndarray, np.ndarray, float]] = {}
    if rule.up is not None:
        up_world = R @ rule.up
        tilt = np.rad2deg(np.arccos(np.clip(up_world[:, 2], -1.0, 1.0)))
        out["upright"] = (tilt <= config.upright_max_deg, tilt, config.upright_max_deg)
    if rule.tip is not None:
        if body is None:
            raise InputError("the blade constraint needs the receiver's body axis")
        tip = (R @ rule.tip)[:, :2]
        to_body = np.asarray(body.axis_xy, float)[None] - T[:, :2, 3]
        cos = np.einsum("ki,ki->k", tip, to_body) / np.maximum(
            np.linalg.norm(tip, axis=1) * np.linalg.norm(to_body, axis=1), 1e-12
        )
        # a blade pointing straight up or down (no horizontal part) is perpendicular: 90 deg
        cos = np.where(np.linalg.norm(tip, axis=1) < 1e-9, 0.0, cos)
        angle = np.rad2deg(np.arccos(np.clip(cos, -1.0, 1.0)))
        out["blade_away"] = (angle > config.blade_min_deg, angle, config.blade_min_deg)
    if body is not None:
        for name, pts in (("object", object_points_obj), ("gripper", gripper_points_obj)):
            pts = np.asarray(pts, float).reshape(-1, 3)
            if len(pts) == 0:
                continue  # no points of that part: its clearance is measured elsewhere
            p = np.einsum("kij,nj->kni", R, pts) + T[:, None, :3, 3]
            # only boxes that some pose's points can come within twice the limit of matter;
            # the others are farther than that from every point, so they cannot decide it
            reach = float(np.linalg.norm(pts, axis=1).max()) + 2 * config.clearance_min_m
            centre = T[:, :3, 3].mean(0)
            spread = float(np.linalg.norm(T[:, :3, 3] - centre, axis=1).max())
            near = body.near(centre, reach + spread)
            if near is None:
                dist = np.full(len(T), 2 * config.clearance_min_m)  # a lower bound
            else:
                dist = near.distance(p).min(-1)
            out[f"{name}_clearance"] = (
                dist >= config.clearance_min_m,
                dist,
                config.clearance_min_m,
            )
    return out


def all_ok(evaluated: dict[str, tuple[np.ndarray, np.ndarray, float]], k: int) -> np.ndarray:
    """(k,) bool: every constraint holds (True where there are none)."""
    ok = np.ones(k, bool)
    for passed, _, _ in evaluated.values():
        ok &= np.asarray(passed, bool).reshape(-1)
    return ok


def record(evaluated: dict[str, tuple[np.ndarray, np.ndarray, float]], i: int = 0) -> dict:
    """The JSON record of candidate `i`: ``{name: {"ok", "value", "limit"}}``."""
    return {
        name: {"ok": bool(ok[i]), "value": float(value[i]), "limit": float(limit)}
        for name, (ok, value, limit) in evaluated.items()
    }


__all__ = [
    "ConstraintConfig",
    "ReceiverBody",
    "PresentationRule",
    "rule_for",
    "evaluate",
    "all_ok",
    "record",
]
