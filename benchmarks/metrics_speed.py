"""Speed of `score_handover` on a realistic load: 50 participant maps of ~1500 contact
voxels each on a 64^3 grid, a 320x240 eye view (synthetic box render). Prints the median
over repeats. Usage: .venv/bin/python benchmarks/metrics_speed.py"""

from __future__ import annotations

import statistics
import time

import numpy as np

from contacthandover.camera_model import PinholeCamera, RGBDView, intrinsics_from_fov
from contacthandover.human_model import HumanModel
from contacthandover.metrics import HandoverScene, contact_voxels, score_handover
from contacthandover.transforms import look_at, make_T
from contacthandover.voxelgrid import frame_cube, surface_of


def main() -> None:
    rng = np.random.default_rng(0)
    half = np.array([0.08, 0.05, 0.04])
    grid = frame_cube(np.array([-half, half]))
    centres = grid.centres()
    surface = surface_of(np.all(np.abs(centres) <= half, axis=-1))
    idx = np.argwhere(surface)
    labels = np.zeros((50, 64, 64, 64), np.uint8)
    for p in range(50):
        centre = idx[rng.integers(len(idx))]
        near = idx[np.linalg.norm(idx - centre, axis=1) < 14]
        labels[p][tuple(near.T)] = 1
    T_world_obj = make_T(np.eye(3), [1.0, 0.0, 1.1])
    cam = PinholeCamera(
        intrinsics_from_fov(320, 240, 45.0),
        320,
        240,
        look_at(np.array([1.8, 0.1, 1.55]), T_world_obj[:3, 3]),
    )
    depth = np.full((240, 320), 0.9) + rng.normal(0, 1e-3, (240, 320))
    seg = np.full((240, 320), 3)
    view = RGBDView(np.zeros((240, 320, 3), np.uint8), depth, seg, cam)
    z3 = np.zeros(3)
    human = HumanModel(
        make_T(np.eye(3), [2.0, 0, 0]),
        1.7,
        70,
        np.array([2.0, -0.2, 1.4]),
        z3,
        z3,
        z3,
        z3,
        1.0,
        1.4,
        0.3,
        0.25,
        0.1,
        2,
        1.5,
        0.5,
        np.array([-1.0, 0, 0]),
        np.array([0, -1.0, 0]),
    )
    grip = rng.uniform([0.8, -0.1, 1.0], [0.9, 0.1, 1.2], (200, 3))
    boxes = [(make_T(np.eye(3), [0.9, 0, 1.1]), np.array([0.02, 0.04, 0.01]))]
    scene = HandoverScene(view, 3, human, grip, boxes)
    n_pts = int((labels == 1).sum())
    times, sparse = [], []
    voxels = contact_voxels(labels)
    for _ in range(7):
        t0 = time.perf_counter()
        score_handover(labels, grid, T_world_obj, scene)
        t1 = time.perf_counter()
        score_handover(voxels, grid, T_world_obj, scene)
        sparse.append(time.perf_counter() - t1)
        times.append(t1 - t0)
    print(
        f"score_handover: 50 maps, {n_pts} contact voxels in all, 320x240 view: median "
        f"{1000 * statistics.median(times):.1f} ms from dense labels, "
        f"{1000 * statistics.median(sparse):.1f} ms from precomputed ContactVoxels "
        f"(over {len(times)} runs)"
    )


if __name__ == "__main__":
    main()
