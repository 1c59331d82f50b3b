"""What every reading of the metric shares: the readings' names, the success threshold and
the checks of the inputs (points, readings, fractions)."""

from __future__ import annotations

import numpy as np

from contacthandover.errors import InputError

SUCCESS_THRESHOLD = 0.5


READINGS = ("strict", "lenient")


def check_reading(reading: str) -> None:
    if reading not in READINGS:
        raise InputError(f"unknown metric reading '{reading}'; use one of {', '.join(READINGS)}")


def check_points(points_world: np.ndarray, what: str = "contact points") -> np.ndarray:
    points = np.asarray(points_world, float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"{what} must have shape (N, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise InputError(f"{what} contain NaN or inf")
    return points


def fraction(mask: np.ndarray, what: str) -> float:
    if mask.size == 0:
        raise InputError(f"{what} of a participant map with no contact voxels is undefined")
    return float(np.mean(mask))
