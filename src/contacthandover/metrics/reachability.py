"""Reachability of contact points: within arm's length of the receiver's shoulder and nearer
to the receiver's body axis than the gripper (strict: its nearest point; lenient: its
frame's origin). See `contacthandover.metrics` for the definitions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel
from contacthandover.metrics.base import check_points, check_reading, fraction


def reachable_mask(
    points_world: np.ndarray,
    shoulder_world: np.ndarray,
    arm_length_m: float,
    body_axis_xy: np.ndarray,
    gripper_points_world: np.ndarray,
) -> np.ndarray:
    """(N,) bool: which (N, 3) world contact points the receiver reaches first (strict).

    ``d1 = |p - shoulder_world| < arm_length_m`` and ``d2 < d2_gripper``, with d2 the
    horizontal (xy) distance from ``body_axis_xy`` (2,) and d2_gripper its minimum over the
    (M, 3) ``gripper_points_world``. Metres, world frame, z up.
    """
    checks = reach_checks(
        points_world, shoulder_world, arm_length_m, body_axis_xy, gripper_points_world
    )
    return checks.reached("strict")


@dataclass(frozen=True)
class ReachChecks:
    """The reachability criteria for (N,) contact points: ``within_arm`` (N,) bool
    (``d1 < l_arm``), ``d2_m`` (N,) horizontal distances to the body axis, and the two
    readings' gripper distances ``d2_gripper_strict_m`` (nearest gripper point) and
    ``d2_gripper_lenient_m`` (the gripper origin's, never below strict's)."""

    within_arm: np.ndarray
    d2_m: np.ndarray
    d2_gripper_strict_m: float
    d2_gripper_lenient_m: float

    def reached(self, reading: str = "strict") -> np.ndarray:
        """(N,) bool: reached first by the receiver under ``reading``."""
        check_reading(reading)
        limit = self.d2_gripper_strict_m if reading == "strict" else self.d2_gripper_lenient_m
        return self.within_arm & (self.d2_m < limit)

    def losses(self) -> dict[str, np.ndarray]:
        """(N,) bool per loss (strict), charged to the first criterion failed."""
        return {
            "reached": self.reached("strict"),
            "beyond_arm": ~self.within_arm,
            "behind_gripper": self.within_arm & ~(self.d2_m < self.d2_gripper_strict_m),
        }


def reach_checks(
    points_world: np.ndarray,
    shoulder_world: np.ndarray,
    arm_length_m: float,
    body_axis_xy: np.ndarray,
    gripper_points_world: np.ndarray,
    gripper_origin_world: np.ndarray | None = None,
) -> ReachChecks:
    """`ReachChecks` of the (N, 3) world points; arguments as for `reachable_mask`, plus
    ``gripper_origin_world`` (3,), the gripper frame's origin for the lenient reading
    (None: lenient uses the nearest gripper point too)."""
    points = check_points(points_world)
    grip = check_points(gripper_points_world, "gripper points")
    if len(grip) == 0:
        raise InputError("reachability needs at least one gripper point")
    if not arm_length_m > 0:
        raise InputError(f"arm_length_m must be > 0, got {arm_length_m}")
    shoulder = np.asarray(shoulder_world, float).reshape(3)
    axis = np.asarray(body_axis_xy, float).reshape(-1)[:2]
    d1 = np.linalg.norm(points - shoulder, axis=1)
    d2 = np.linalg.norm(points[:, :2] - axis, axis=1)
    strict = float(np.min(np.linalg.norm(grip[:, :2] - axis, axis=1)))
    lenient = strict
    if gripper_origin_world is not None:
        origin = check_points(np.reshape(gripper_origin_world, (1, 3)), "gripper origin")[0]
        lenient = max(strict, float(np.linalg.norm(origin[:2] - axis)))
    return ReachChecks(d1 < arm_length_m, d2, strict, lenient)


def reachability(
    points_world: np.ndarray, human: HumanModel, gripper_points_world: np.ndarray
) -> float:
    """Fraction in [0, 1] of the (N, 3) contact points the receiver reaches (see
    `reachable_mask`), from the human model's shoulder, arm length and base axis; N > 0."""
    mask = reachable_mask(
        points_world,
        human.shoulder_world,
        human.arm_length_m,
        np.asarray(human.T_world_base, float)[:2, 3],
        gripper_points_world,
    )
    return fraction(mask, "reachability")
