"""The planar path a robot base takes between two poses: turn towards the goal, drive straight,
turn to the goal heading, in small steps (metres, radians). Pure arithmetic; the robot
wrappers reset their base along it (`sim.panda.PedestalArm.drive_base_to`)."""

from __future__ import annotations

import numpy as np

from contacthandover.errors import InputError


def turn_drive_turn(
    start_xy_yaw: tuple[float, float, float],
    goal_xy_yaw: tuple[float, float, float],
    step_m: float = 0.05,
    step_rad: float = 0.1,
) -> list[tuple[float, float, float]]:
    """Waypoints (x m, y m, yaw rad) after the start, ending at the goal: turns of at most
    `step_rad` per waypoint (the shorter way round), straight steps of at most `step_m`. A
    goal within 1 micrometre of the start is only a turn."""
    if not (np.isfinite(step_m) and step_m > 0 and np.isfinite(step_rad) and step_rad > 0):
        raise InputError(f"base steps must be > 0, got {step_m} m and {step_rad} rad")
    x0, y0, yaw0 = (float(v) for v in start_xy_yaw)
    x1, y1, yaw1 = (float(v) for v in goal_xy_yaw)
    out: list[tuple[float, float, float]] = []

    def turn(x: float, y: float, a: float, b: float) -> float:
        d = (b - a + np.pi) % (2 * np.pi) - np.pi
        n = max(1, int(np.ceil(abs(d) / step_rad)))
        out.extend((x, y, a + d * k / n) for k in range(1, n + 1))
        return a + d

    yaw = yaw0
    dist = float(np.hypot(x1 - x0, y1 - y0))
    if dist > 1e-6:
        yaw = turn(x0, y0, yaw, float(np.arctan2(y1 - y0, x1 - x0)))
        n = max(1, int(np.ceil(dist / step_m)))
        out.extend((x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n, yaw) for k in range(1, n + 1))
    turn(x1, y1, yaw, yaw1)
    return out
