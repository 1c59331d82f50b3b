"""Analytic scenes for the perception tests: meshes on a table rendered by ray casting from a
ring of known cameras, and exact (analytic) solid voxelizations of spheres and boxes."""

from __future__ import annotations

import numpy as np
import trimesh

from contacthandover.camera_model import PinholeCamera, intrinsics_from_fov
from contacthandover.perception.raycast import render_meshes
from contacthandover.transforms import look_at
from contacthandover.voxelgrid import GridFrame

OBJECT_ID = 7
TABLE_ID = 1


def ring_cameras(
    target: np.ndarray, width: int = 160, height: int = 120, fov_y_deg: float = 18.0
) -> list[PinholeCamera]:
    """16 cameras like the capture rings (8 low at 0.6 m, 5 cm up; 8 high at 0.3 m, 0.9 m up)
    around the origin, looking at `target`; small images with a narrow field of view keep
    the pixel size on the object near the real capture's."""
    cams = []
    for radius, height_m in ((0.6, 0.05), (0.3, 0.9)):
        for k in range(8):
            az = 2 * np.pi * k / 8 + 0.1
            eye = np.array([radius * np.cos(az), radius * np.sin(az), height_m])
            cams.append(
                PinholeCamera(
                    intrinsics_from_fov(width, height, fov_y_deg),
                    width,
                    height,
                    look_at(eye, target),
                )
            )
    return cams


def table_mesh() -> trimesh.Trimesh:
    """A 0.5 x 0.8 x 0.05 m table slab with its top at z = 0."""
    table = trimesh.creation.box(extents=(0.5, 0.8, 0.05))
    table.apply_translation((0.0, 0.0, -0.025))
    return table


def render_scene(obj: trimesh.Trimesh, with_table: bool = True, cams=None, extra=()):
    """Views of `obj` (world frame) on the table (optional) plus `extra` (id, mesh) bodies."""
    target = obj.bounds.mean(axis=0)
    cams = ring_cameras(target) if cams is None else cams
    meshes = [(OBJECT_ID, obj)] + ([(TABLE_ID, table_mesh())] if with_table else []) + list(extra)
    return [render_meshes(meshes, cam) for cam in cams]


def sphere_solid(frame: GridFrame, centre: np.ndarray, radius: float) -> np.ndarray:
    """Voxels whose cube meets the sphere (conservative, the training-grid convention)."""
    c = frame.centres()
    half = 0.5 * frame.voxel_size_m
    nearest = np.clip(np.asarray(centre), c - half, c + half)  # the cube's closest point
    return np.linalg.norm(nearest - centre, axis=-1) <= radius


def box_solid(frame: GridFrame, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Voxels whose cube overlaps the axis-aligned box [lo, hi] (world-aligned grid)."""
    c = frame.centres()
    half = 0.5 * frame.voxel_size_m
    return np.all((c + half > lo) & (c - half < hi), axis=-1)
