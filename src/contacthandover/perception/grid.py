"""The fused object grid (`ObjectGrid`) and grid-comparison helpers used by tests and the
perception benchmark (IoU, surface Chamfer distance, ground-truth voxelization of a mesh).

Perception itself never reads a mesh: `mesh_solid_in_grid` exists only to score it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contacthandover.voxelgrid import GridFrame, surface_of


@dataclass(frozen=True)
class ObjectGrid:
    """A 64^3 voxel grid of one object fused from RGB-D views, world frame.

    ``occupancy`` (R, R, R) bool solid (surface band + filled interior); ``surface`` (R, R, R)
    bool, the occupied voxels with an empty 6-neighbour; ``frame`` places the grid in the world
    (``T_world_grid``, ``voxel_size_m``): voxel (i, j, k) has its centre at
    ``((i, j, k) + 0.5) * voxel_size_m`` in the grid frame. ``surface_ijk`` (M, 3) int are the
    surface voxels, ``points_world`` (M, 3) m their centres and ``normals_world`` (M, 3) unit
    outward normals. ``tsdf`` (R, R, R) float32 in [-1, 1] (truncated signed distance / the
    truncation, positive outside, NaN where no view observed it). ``views_used`` and
    ``views_skipped`` are indices into the input views (skipped: too few object pixels).
    ``support_plane`` is (4,) ``(n, d)`` with ``n . p + d = 0`` and ``n`` pointing to the
    object's side, or None when no supporting plane was found.
    """

    occupancy: np.ndarray
    surface: np.ndarray
    frame: GridFrame
    surface_ijk: np.ndarray
    points_world: np.ndarray
    normals_world: np.ndarray
    tsdf: np.ndarray
    views_used: tuple[int, ...]
    views_skipped: tuple[int, ...]
    support_plane: np.ndarray | None = None

    @property
    def T_world_grid(self) -> np.ndarray:
        """4x4 world <- grid."""
        return self.frame.T_frame_grid

    @property
    def voxel_size_m(self) -> float:
        return float(self.frame.voxel_size_m)

    @property
    def resolution(self) -> int:
        return int(self.frame.resolution)

    def indices_to_points(self, ijk: np.ndarray) -> np.ndarray:
        """(N, 3) int voxel indices -> (N, 3) voxel centres, world, metres."""
        return self.frame.indices_to_points(ijk)

    def points_to_indices(self, points_world: np.ndarray) -> np.ndarray:
        """(N, 3) world points (m) -> (N, 3) int voxel indices (may fall outside the grid)."""
        return self.frame.points_to_indices(points_world)

    def inside(self, ijk: np.ndarray) -> np.ndarray:
        """(N,) bool: which indices fall inside the grid."""
        return self.frame.inside(ijk)

    def save_npz(self, path: Path) -> None:
        """Write ``occupancy``, ``surface``, ``T_world_grid``, ``voxel_size_m`` and the surface
        points/normals (world) to an .npz file."""
        np.savez_compressed(
            path,
            occupancy=self.occupancy,
            surface=self.surface,
            T_world_grid=self.T_world_grid,
            voxel_size_m=np.float64(self.voxel_size_m),
            surface_ijk=self.surface_ijk,
            points_world=self.points_world,
            normals_world=self.normals_world,
            tsdf=self.tsdf,
        )


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two bool grids of equal shape (1.0 if both are empty)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else np.count_nonzero(a & b) / union


def surface_chamfer_voxels(solid_a: np.ndarray, solid_b: np.ndarray) -> float:
    """Symmetric surface Chamfer distance between two solid grids, in voxels: the mean of the
    two directed means of nearest-neighbour distances between their surface voxel centres
    (inf if one surface is empty)."""
    from scipy.spatial import cKDTree

    pa = np.argwhere(surface_of(solid_a)).astype(float)
    pb = np.argwhere(surface_of(solid_b)).astype(float)
    if len(pa) == 0 or len(pb) == 0:
        return float("inf")
    d_ab = cKDTree(pb).query(pa)[0]
    d_ba = cKDTree(pa).query(pb)[0]
    return 0.5 * float(d_ab.mean() + d_ba.mean())


def mesh_solid_in_grid(
    vertices_world: np.ndarray, faces: np.ndarray, frame: GridFrame
) -> np.ndarray:
    """Ground-truth solid voxelization of a world-frame triangle mesh in `frame`'s grid, by
    the training grids' convention (`contacthandover.contacts.voxelize`): a voxel is solid when
    the generalized winding number of its centre exceeds 0.5 or the surface passes through it
    (surface samples at most half a voxel apart). Returns (R, R, R) bool."""
    import trimesh

    from contacthandover.contacts.voxelize import (
        WINDING_THRESHOLD,
        check_mesh,
        surface_samples,
        winding_numbers,
    )

    r = frame.resolution
    mesh = check_mesh(
        trimesh.Trimesh(np.asarray(vertices_world, float), np.asarray(faces), process=False)
    )
    wn = winding_numbers(mesh, frame.centres().reshape(-1, 3), max_edge_m=2 * frame.voxel_size_m)
    solid = (wn > WINDING_THRESHOLD).reshape(r, r, r)
    ijk = frame.points_to_indices(surface_samples(mesh, 0.5 * frame.voxel_size_m))
    ijk = ijk[frame.inside(ijk)]
    solid[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
    return solid


def mesh_centres_inside(
    vertices_world: np.ndarray, faces: np.ndarray, frame: GridFrame
) -> np.ndarray:
    """Solid voxelization by voxel centres inside the mesh (ray-parity test; the mesh should be
    watertight). Returns (R, R, R) bool."""
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(vertices_world, float), np.asarray(faces), process=False)
    r = frame.resolution
    centres = frame.centres().reshape(-1, 3)
    lo, hi = mesh.bounds
    near = np.all((centres >= lo) & (centres <= hi), axis=1)
    inside = np.zeros(len(centres), bool)
    inside[near] = mesh.contains(centres[near])
    return inside.reshape(r, r, r)
