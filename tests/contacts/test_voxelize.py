"""Voxelization against analytic shapes and perception's framing rule."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from contacthandover.contacts.voxelize import voxelize_mesh
from contacthandover.errors import InputError
from contacthandover.voxelgrid import frame_cube


def exposed_faces(solid: np.ndarray) -> int:
    """Number of voxel faces between a solid voxel and an empty one (independent of
    `surface_of`)."""
    padded = np.pad(solid, 1)
    n = 0
    for axis in range(3):
        n += int(np.abs(np.diff(padded.astype(np.int8), axis=axis)).sum())
    return n


def test_framing_is_frame_cube_of_the_vertices(box_mesh):
    vox = voxelize_mesh(box_mesh)
    ref = frame_cube(box_mesh.vertices)
    np.testing.assert_array_equal(vox.frame.T_frame_grid, ref.T_frame_grid)
    assert vox.frame.voxel_size_m == ref.voxel_size_m
    # Moving the mesh moves the grid with it (the rule perception applies to world points).
    T = np.eye(4)
    T[:3, 3] = [0.3, -0.2, 0.75]
    moved = voxelize_mesh(box_mesh.copy().apply_transform(T))
    np.testing.assert_allclose(moved.frame.T_frame_grid, T @ vox.frame.T_frame_grid, atol=1e-12)
    # Same voxels, up to floating-point ties of faces lying exactly on voxel boundaries.
    assert (moved.solid != vox.solid).sum() <= 0.01 * vox.solid.sum()


def test_box_volume_and_surface(box_mesh):
    vox = voxelize_mesh(box_mesh)
    p = vox.frame.voxel_size_m
    ext = np.array([0.10, 0.06, 0.04])
    # Every voxel whose centre is inside is solid, nothing farther than a voxel from the box.
    centres = vox.frame.centres()
    inside = np.all(np.abs(centres) < ext / 2, axis=-1)
    near = np.all(np.abs(centres) < ext / 2 + p, axis=-1)
    assert np.all(vox.solid[inside])
    assert not np.any(vox.solid & ~near)
    # Volume between the analytic box and the box grown by one voxel on every side (the
    # surface voxels the faces cross are solid, so the grid over-covers by < 1 voxel).
    volume = vox.solid.sum() * p**3
    assert np.prod(ext) * 0.99 < volume < np.prod(ext + 2 * p)
    # An axis-aligned box of n_x * n_y * n_z voxels exposes exactly 2(n_x n_y + ...) faces,
    # and its surface voxels are the box minus its interior.
    n = np.array([vox.solid.any(axis=tuple(b for b in range(3) if b != a)).sum() for a in range(3)])
    assert vox.solid.sum() == np.prod(n)
    assert exposed_faces(vox.solid) == 2 * (n[0] * n[1] + n[1] * n[2] + n[0] * n[2])
    assert vox.surface.sum() == np.prod(n) - np.prod(n - 2)
    assert np.all(np.abs(n * p - ext) <= 2 * p)


def test_sphere_volume_and_surface(sphere_mesh):
    vox = voxelize_mesh(sphere_mesh)
    p = vox.frame.voxel_size_m
    centres = vox.frame.centres()
    inside = np.linalg.norm(centres, axis=-1) < 0.05 - p  # safely inside the facets
    assert np.all(vox.solid[inside])
    assert not np.any(vox.solid & (np.linalg.norm(centres, axis=-1) > 0.05 + p))
    # Voxels with the centre inside the mesh estimate its volume without bias (~1 %).
    inside_mesh = sphere_mesh.contains(centres.reshape(-1, 3)).reshape(vox.solid.shape)
    assert inside_mesh.sum() * p**3 == pytest.approx(sphere_mesh.volume, rel=0.02)
    assert np.all(vox.solid[inside_mesh])
    # The solid adds the voxels the surface crosses: at most one voxel layer (area x pitch).
    extra = vox.solid.sum() * p**3 - sphere_mesh.volume
    assert 0 < extra < sphere_mesh.area * p
    # Exposed faces of a digitised sphere: area x mean L1 norm of the normal (3/2) / p^2, at
    # the effective radius of the digitised solid.
    r_eff = (3 * vox.solid.sum() * p**3 / (4 * np.pi)) ** (1 / 3)
    assert exposed_faces(vox.solid) == pytest.approx(1.5 * 4 * np.pi * r_eff**2 / p**2, rel=0.05)
    # Surface voxels: the one-voxel shell, between the shell volume bounds.
    shell = 4 * np.pi * r_eff**2 * p / p**3
    assert 0.8 * shell < vox.surface.sum() < 1.6 * shell


def test_open_mesh_is_filled_by_winding_numbers(box_mesh):
    # A box with one 10 x 6 cm face removed (2 triangles) still voxelizes solid: at most the
    # voxel layer along the missing face is lost (winding number -> 0.5 there), where a flood
    # fill would lose the whole interior.
    closed = voxelize_mesh(box_mesh)
    areas = box_mesh.area_faces
    keep = np.argsort(areas)[:-2]  # drop the two largest triangles: one 10 x 6 cm face
    open_box = box_mesh.copy()
    open_box.update_faces(np.sort(keep))
    assert not open_box.is_watertight
    opened = voxelize_mesh(open_box)
    p = closed.frame.voxel_size_m
    one_layer = 0.10 * 0.06 / p**2
    assert not np.any(opened.solid & ~closed.solid)
    assert (closed.solid & ~opened.solid).sum() < 1.2 * one_layer
    assert opened.solid.sum() > 0.9 * closed.solid.sum()


def test_empty_mesh_is_an_error():
    with pytest.raises(InputError, match="empty"):
        voxelize_mesh(trimesh.Trimesh(vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), int)))
