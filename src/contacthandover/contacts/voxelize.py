"""Mesh -> 64^3 solid voxel grid in the mesh frame, framed exactly like perception's grids.

The grid is framed by `contacthandover.voxelgrid.frame_cube` on the mesh *vertices* in the
mesh frame (the same rule perception applies to world points), so ``frame.T_frame_grid`` is
``T_obj_grid``: voxel (i, j, k) has its centre at ``T_obj_grid @ ((i, j, k) + 0.5) * size``.

Solid fill uses the generalized winding number of every voxel centre (libigl's fast winding
number), which is 1 inside and 0 outside a closed surface and degrades gracefully (about 0.5
across a hole) for the non-watertight meshes (bowl, pan, teapot, ...); a voxel is solid when
its winding number exceeds 0.5 or the surface passes through it (dense surface samples), so
thin parts thinner than a voxel are never lost. Surface voxels are `voxelgrid.surface_of`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import trimesh

from contacthandover.errors import InputError
from contacthandover.voxelgrid import RESOLUTION, GridFrame, frame_cube, surface_of

log = logging.getLogger(__name__)

WINDING_THRESHOLD = 0.5


@dataclass(frozen=True)
class VoxelizedMesh:
    """A solid voxelization: ``solid`` and ``surface`` (R, R, R) bool, ``frame`` (mesh frame)."""

    solid: np.ndarray
    surface: np.ndarray
    frame: GridFrame


def check_mesh(mesh: trimesh.Trimesh, name: str = "mesh") -> trimesh.Trimesh:
    """A cleaned copy of ``mesh`` (merged vertices, no degenerate faces); `InputError` if it is
    empty or not finite. Non-watertight meshes are accepted and logged (winding numbers fill
    them)."""
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        raise InputError(f"{name} is empty (no faces); give a triangle mesh with faces")
    if not np.all(np.isfinite(mesh.vertices)):
        raise InputError(f"{name} has non-finite vertex coordinates; repair the mesh file")
    mesh = mesh.copy()
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    if len(mesh.faces) == 0:
        raise InputError(f"{name} has only degenerate faces; give a triangle mesh with area")
    if not mesh.is_watertight:
        log.info("%s is not watertight: solid filled by generalized winding numbers", name)
    return mesh


def winding_numbers(
    mesh: trimesh.Trimesh, points: np.ndarray, max_edge_m: float | None = None
) -> np.ndarray:
    """(N,) generalized winding number of (N, 3) points w.r.t. the mesh (same frame); faces
    longer than ``max_edge_m`` are subdivided first (same surface, faster evaluation)."""
    import igl

    vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    if max_edge_m is not None:
        # Long triangles make the fast (tree) evaluation slow near them: split them first.
        vertices, faces = trimesh.remesh.subdivide_to_size(vertices, faces, max_edge=max_edge_m)
        vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        faces = np.ascontiguousarray(faces, dtype=np.int64)
    query = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    w = np.asarray(igl.fast_winding_number(vertices, faces, query))
    # Orientation-agnostic: a mesh with inward normals gives -1 inside.
    return np.abs(w)


def surface_samples(mesh: trimesh.Trimesh, spacing_m: float) -> np.ndarray:
    """(N, 3) points covering every face with at most ``spacing_m`` between neighbours
    (barycentric lattice per face, plus the vertices), mesh frame."""
    tris = mesh.triangles
    edge = np.linalg.norm(tris[:, [1, 2, 0]] - tris, axis=2).max(axis=1)
    n_sub = np.clip(np.ceil(edge / spacing_m).astype(int), 1, 64)
    out = [mesh.vertices]
    for n in np.unique(n_sub):
        sel = tris[n_sub == n]
        a, b = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = a + b <= n
        u = a[keep] / n
        v = b[keep] / n
        w = 1.0 - u - v
        pts = (
            w[None, :, None] * sel[:, None, 0]
            + u[None, :, None] * sel[:, None, 1]
            + v[None, :, None] * sel[:, None, 2]
        )
        out.append(pts.reshape(-1, 3))
    return np.concatenate(out)


def voxelize_mesh(
    mesh: trimesh.Trimesh, resolution: int = RESOLUTION, name: str = "mesh"
) -> VoxelizedMesh:
    """Solid and surface voxels of ``mesh`` on the `frame_cube` grid of its vertices.

    Returns `VoxelizedMesh` with (R, R, R) bool arrays and the `GridFrame` whose
    ``T_frame_grid`` is ``T_obj_grid`` (mesh frame <- grid), metres.
    """
    mesh = check_mesh(mesh, name)
    frame = frame_cube(mesh.vertices, resolution=resolution)
    centres = frame.centres().reshape(-1, 3)
    wn = winding_numbers(mesh, centres, max_edge_m=2 * frame.voxel_size_m)
    solid = (wn > WINDING_THRESHOLD).reshape((resolution,) * 3)
    hits = frame.points_to_indices(surface_samples(mesh, 0.5 * frame.voxel_size_m))
    # Samples are convex combinations of vertices, so they lie in the vertices' bounding box;
    # its faces sit exactly on voxel boundaries along the longest axis (the framing rule), so
    # clip to the box's voxel range instead of letting rounding spill into the padding.
    lo_local = (mesh.vertices.min(axis=0) - frame.T_frame_grid[:3, 3]) / frame.voxel_size_m
    hi_local = (mesh.vertices.max(axis=0) - frame.T_frame_grid[:3, 3]) / frame.voxel_size_m
    lo_idx = np.floor(lo_local + 1e-6).astype(np.int64)
    hi_idx = np.maximum(np.ceil(hi_local - 1e-6).astype(np.int64) - 1, lo_idx)
    hits = np.clip(hits, lo_idx, hi_idx)
    hits = hits[frame.inside(hits)]
    shell = np.zeros_like(solid)
    shell[hits[:, 0], hits[:, 1], hits[:, 2]] = True
    solid |= shell
    if not solid.any():
        raise InputError(f"{name} voxelizes to an empty grid; check the mesh units and faces")
    return VoxelizedMesh(solid, surface_of(solid), frame)
