"""Grid comparison helpers and the ground-truth voxelization used to score perception."""

from __future__ import annotations

import numpy as np
import trimesh
from perception_scenes import box_solid, sphere_solid

from contacthandover.perception.grid import (
    iou,
    mesh_centres_inside,
    mesh_solid_in_grid,
    surface_chamfer_voxels,
)
from contacthandover.voxelgrid import frame_cube


def test_iou_and_chamfer_on_known_grids():
    a = np.zeros((16, 16, 16), bool)
    a[2:10, 2:10, 2:10] = True
    b = np.roll(a, 1, axis=0)
    assert iou(a, a) == 1.0
    assert iou(a, b) == 7 / 9  # 7 x 8 x 8 shared out of 9 x 8 x 8
    assert iou(np.zeros_like(a), np.zeros_like(a)) == 1.0
    assert surface_chamfer_voxels(a, a) == 0.0
    # Shifted by one voxel: every surface voxel has a neighbour at distance 0 or 1.
    d = surface_chamfer_voxels(a, b)
    assert 0.0 < d <= 1.0
    assert surface_chamfer_voxels(a, np.zeros_like(a)) == float("inf")


def test_mesh_voxelization_matches_the_analytic_shapes(sphere_mesh, box_mesh):
    frame = frame_cube(sphere_mesh.vertices)
    solid = mesh_solid_in_grid(sphere_mesh.vertices, sphere_mesh.faces, frame)
    assert iou(solid, sphere_solid(frame, np.zeros(3), 0.05)) > 0.97
    box = box_mesh.copy().apply_translation((0.3, -0.2, 0.8))
    frame = frame_cube(box.vertices)
    solid = mesh_solid_in_grid(box.vertices, box.faces, frame)
    truth = box_solid(frame, box.bounds[0], box.bounds[1])
    assert iou(solid, truth) > 0.97
    inside = mesh_centres_inside(box.vertices, box.faces, frame)
    assert inside.sum() < solid.sum() and np.all(solid[inside])


def test_open_mesh_still_fills(sphere_mesh):
    """A sphere with a small hole (non-watertight) is filled by winding numbers."""
    mesh = sphere_mesh.copy()
    mesh.update_faces(np.arange(len(mesh.faces)) > 3)
    assert not mesh.is_watertight
    frame = frame_cube(mesh.vertices)
    solid = mesh_solid_in_grid(mesh.vertices, mesh.faces, frame)
    assert iou(solid, sphere_solid(frame, np.zeros(3), 0.05)) > 0.95
    assert isinstance(mesh, trimesh.Trimesh)
