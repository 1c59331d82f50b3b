"""Voxel grids with a pose: the one framing rule shared by perception and the contact data.

A grid is an array of shape (R, R, R) plus ``T_world_grid`` (4x4) and ``voxel_size_m``.
Voxel (i, j, k) has its centre at ``((i, j, k) + 0.5) * voxel_size_m`` in the grid frame; the
grid frame's origin is the outer corner of voxel (0, 0, 0) and its axes are parallel to the
frame the grid was framed in (world for perception, the mesh frame for training data).

**Framing rule** (`frame_cube`): the cube is centred on the axis-aligned bounding box of the
object's points; its edge is the largest bounding-box extent times
``RESOLUTION / (RESOLUTION - 2 * PAD_VOXELS)``, so the object spans the grid along its longest
axis with exactly ``PAD_VOXELS`` empty voxels on either side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contacthandover.errors import InputError
from contacthandover.transforms import apply

RESOLUTION = 64
PAD_VOXELS = 3


@dataclass(frozen=True)
class GridFrame:
    """Where a cubic grid sits: ``T_frame_grid`` (4x4, frame <- grid) and the voxel size (m)."""

    T_frame_grid: np.ndarray
    voxel_size_m: float
    resolution: int = RESOLUTION

    def centres(self) -> np.ndarray:
        """(R, R, R, 3) voxel centres in the parent frame, metres."""
        r = np.arange(self.resolution)
        ijk = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
        return self.indices_to_points(ijk).reshape(
            self.resolution, self.resolution, self.resolution, 3
        )

    def indices_to_points(self, ijk: np.ndarray) -> np.ndarray:
        """(N, 3) int voxel indices -> (N, 3) voxel centres in the parent frame, metres."""
        local = (np.asarray(ijk, dtype=float) + 0.5) * self.voxel_size_m
        return apply(self.T_frame_grid, local)

    def points_to_indices(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points in the parent frame -> (N, 3) int indices (may lie outside the grid)."""
        p = np.asarray(points, dtype=float) - self.T_frame_grid[:3, 3]
        local = p @ self.T_frame_grid[:3, :3]
        return np.floor(local / self.voxel_size_m).astype(np.int64)

    def inside(self, ijk: np.ndarray) -> np.ndarray:
        """(N,) bool: which indices fall inside the grid."""
        ijk = np.asarray(ijk)
        return np.all((ijk >= 0) & (ijk < self.resolution), axis=-1)

    def reframed(self, T_new_frame: np.ndarray) -> GridFrame:
        """The same grid expressed in another parent frame (``T_new_frame`` maps frame->new)."""
        return GridFrame(T_new_frame @ self.T_frame_grid, self.voxel_size_m, self.resolution)


def frame_cube(
    points: np.ndarray, resolution: int = RESOLUTION, pad_voxels: int = PAD_VOXELS
) -> GridFrame:
    """Frame a cube grid around (N, 3) points (metres) by the module's framing rule.

    The grid axes are those of the points' frame; the returned ``T_frame_grid`` is a pure
    translation to the cube's corner.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    points = points[np.all(np.isfinite(points), axis=1)]
    if len(points) == 0:
        raise InputError("cannot frame a voxel grid around zero points")
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = float(np.max(hi - lo))
    if extent <= 0:
        raise InputError("cannot frame a voxel grid around points with zero extent")
    edge = extent * resolution / (resolution - 2 * pad_voxels)
    centre = 0.5 * (lo + hi)
    T = np.eye(4)
    T[:3, 3] = centre - 0.5 * edge
    return GridFrame(T, edge / resolution, resolution)


def surface_of(solid: np.ndarray) -> np.ndarray:
    """Surface voxels of a solid grid: occupied voxels with an empty 6-neighbour (or on the
    border of the array)."""
    solid = np.asarray(solid, dtype=bool)
    padded = np.pad(solid, 1, constant_values=False)
    interior = padded[1:-1, 1:-1, 1:-1].copy()
    for axis in range(3):
        for shift in (-1, 1):
            interior &= np.roll(padded, shift, axis=axis)[1:-1, 1:-1, 1:-1]
    return solid & ~interior


# grid symmetries: exact for a z-up, world-aligned grid


def rot_flip(a: np.ndarray, k: int, flip: bool) -> np.ndarray:
    """``a`` (R, R, R, ...) turned by ``k`` quarter turns about the grid's z axis (axes 0, 1)
    and, with ``flip``, mirrored along x: exact symmetries of a z-up, world-aligned grid."""
    out = np.rot90(a, k, axes=(0, 1))
    if flip:
        out = out[::-1]
    return np.ascontiguousarray(out)


def unrot_flip(a: np.ndarray, k: int, flip: bool) -> np.ndarray:
    """The inverse of `rot_flip`."""
    out = a[::-1] if flip else a
    return np.ascontiguousarray(np.rot90(out, -k, axes=(0, 1)))
