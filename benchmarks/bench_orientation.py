"""Time of the handover orientation search with a fake IK that sleeps 20 ms a call.

    .venv/bin/python benchmarks/bench_orientation.py

Fake reachability: the Fetch (base at the origin, facing +y toward the receiver) reaches a
gripper pose iff the approach axis (gripper x) points away from the robot (y component above
a threshold) and the gripper is between 0.6 and 1.3 m high. The threshold sets how many of the
208 candidates are reachable; the search order (cheapest first, stop at the first reachable)
decides the number of IK calls.
"""

from __future__ import annotations

import logging
import statistics
import time

import numpy as np

from contacthandover.delivery.orientation import (
    OrientationConfig,
    choose_orientation,
    object_poses,
    orientation_candidates,
    random_reachable_orientation,
)
from contacthandover.transforms import make_T

POINT = np.array([0.0, 1.65, 0.95])
EYE = np.array([0.0, 2.0, 1.55])
CLUSTER_OBJ = np.random.default_rng(0).normal([0.0, 0.08, 0.0], 0.01, (300, 3))
T_OBJ_GRIPPER = make_T(np.eye(3), [-0.10, 0.0, 0.0])


def fake_ik(threshold: float, sleep_s: float = 0.02):
    def reachable(T):
        time.sleep(sleep_s)
        return bool(T[1, 0] > threshold and 0.6 < T[2, 3] < 1.3)

    return reachable


def main() -> None:
    logging.basicConfig(level=logging.ERROR)
    for threshold in (-2.0, 0.0, 0.5, 0.9, 2.0):
        times, calls, reach = [], [], None
        for _ in range(3):
            t0 = time.perf_counter()
            res = choose_orientation(POINT, T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, fake_ik(threshold))
            times.append(time.perf_counter() - t0)
            calls.append(res.ik_calls)
        T_obj = object_poses(orientation_candidates(), POINT, np.zeros(3))
        n_reach = sum(fake_ik(threshold, 0.0)(T @ T_OBJ_GRIPPER) for T in T_obj)
        reach = res.level if res.success else res.failure
        print(
            f"threshold {threshold:+.1f}: median {statistics.median(times):.3f} s, "
            f"{calls[0]} IK calls, result: {reach}  ({n_reach} of the 208 "
            "grid poses reachable)"
        )
    t0 = time.perf_counter()
    res = random_reachable_orientation(POINT, T_OBJ_GRIPPER, fake_ik(0.5), np.random.default_rng(0))
    print(
        f"random reachable (threshold 0.5): {time.perf_counter() - t0:.3f} s, "
        f"{res.ik_calls} IK calls"
    )
    t0 = time.perf_counter()
    res = choose_orientation(
        POINT, T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, fake_ik(0.0, 0.0), OrientationConfig()
    )
    print(f"search overhead without IK cost: {time.perf_counter() - t0:.4f} s")


if __name__ == "__main__":
    main()
