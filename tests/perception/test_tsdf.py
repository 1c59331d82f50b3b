"""Fusion of ray-cast views of analytic shapes: IoU and surface distance against the exact
shapes, the framing rule, outward normals, the support plane and the bad-input cases."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from perception_scenes import OBJECT_ID, TABLE_ID, box_solid, render_scene, sphere_solid

from contacthandover.camera_model import RGBDView
from contacthandover.errors import InputError
from contacthandover.perception.grid import iou
from contacthandover.perception.tsdf import (
    TsdfConfig,
    _window_reduce,
    backproject_world,
    fit_support_plane,
    fuse_object,
)
from contacthandover.voxelgrid import frame_cube

CENTRE = np.array([0.01, -0.01, 0.05])
RADIUS = 0.05
BOX_LO, BOX_HI = np.array([-0.04, -0.03, 0.0]), np.array([0.06, 0.03, 0.04])


@pytest.fixture(scope="module")
def sphere_views() -> list[RGBDView]:
    return render_scene(trimesh.creation.icosphere(4, RADIUS).apply_translation(CENTRE))


@pytest.fixture(scope="module")
def sphere_grid(sphere_views):
    return fuse_object(sphere_views, OBJECT_ID)


@pytest.fixture(scope="module")
def box_views() -> list[RGBDView]:
    box = trimesh.creation.box(extents=BOX_HI - BOX_LO)
    return render_scene(box.apply_translation(0.5 * (BOX_LO + BOX_HI)))


def test_sphere_on_table_iou_and_surface_distance(sphere_grid):
    g = sphere_grid
    truth = sphere_solid(g.frame, CENTRE, RADIUS)
    assert iou(g.occupancy, truth) > 0.93
    # Surface voxel centres lie within a voxel of the sphere.
    dist = np.abs(np.linalg.norm(g.points_world - CENTRE, axis=1) - RADIUS) / g.voxel_size_m
    assert np.mean(dist) < 0.5 and np.percentile(dist, 99) < 1.2
    # The hidden underside is closed by the fitted table plane, not left open or extruded.
    assert g.support_plane is not None
    assert np.allclose(g.support_plane[:3], [0, 0, 1], atol=1e-3)
    assert abs(g.support_plane[3]) < 0.2 * g.voxel_size_m
    below = g.indices_to_points(np.argwhere(g.occupancy))[:, 2] < -g.voxel_size_m
    assert not below.any()


def test_box_on_table_iou(box_views):
    g = fuse_object(box_views, OBJECT_ID)
    assert iou(g.occupancy, box_solid(g.frame, BOX_LO, BOX_HI)) > 0.95
    assert g.views_used == tuple(range(16)) and g.views_skipped == ()


def test_framing_rule(box_views, sphere_grid):
    """The grid is `frame_cube` of the back-projected object pixels: centred on the visible
    box's bounding box, edge = largest extent x 64 / 58, world axes."""
    g = fuse_object(box_views, OBJECT_ID)
    pts = np.concatenate(
        [
            backproject_world(v, np.isfinite(v.depth_m) & (v.segmentation == OBJECT_ID))
            for v in box_views
        ]
    )
    expected = frame_cube(pts)
    assert np.allclose(g.T_world_grid, expected.T_frame_grid)
    assert g.voxel_size_m == pytest.approx(expected.voxel_size_m)
    assert np.allclose(g.T_world_grid[:3, :3], np.eye(3))
    # ... which for this box is its true bounding box (seen to a fraction of a pixel).
    extent = np.max(BOX_HI - BOX_LO)
    assert g.voxel_size_m * 58 == pytest.approx(extent, rel=0.02)
    centre = g.T_world_grid[:3, 3] + 32 * g.voxel_size_m
    assert np.allclose(centre, 0.5 * (BOX_LO + BOX_HI), atol=0.5 * g.voxel_size_m)
    # Index <-> point conversions are the grid frame's: voxel centres at (ijk + 0.5) * size.
    ijk = np.array([[0, 0, 0], [63, 10, 5]])
    p = g.indices_to_points(ijk)
    assert np.allclose(p, g.T_world_grid[:3, 3] + (ijk + 0.5) * g.voxel_size_m)
    assert np.array_equal(g.points_to_indices(p), ijk)


def test_normals_point_outward(sphere_grid):
    g = sphere_grid
    radial = g.points_world - CENTRE
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    cos = np.sum(g.normals_world * radial, axis=1)
    assert np.allclose(np.linalg.norm(g.normals_world, axis=1), 1.0)
    assert np.all(cos > 0.0)
    assert np.percentile(cos, 5) > 0.95 and np.median(cos) > 0.99


def test_corrupt_depth_pixels_are_ignored(sphere_views, sphere_grid, rng):
    """NaN, zero, negative and inf depth on the object (5 % of its pixels in every view)."""
    bad_views = []
    for v in sphere_views:
        depth = v.depth_m.copy()
        obj = np.flatnonzero(v.segmentation.ravel() == OBJECT_ID)
        pick = rng.choice(obj, size=len(obj) // 20, replace=False)
        depth.ravel()[pick] = rng.choice([np.nan, 0.0, -1.0, np.inf], size=len(pick))
        bad_views.append(dataclasses.replace(v, depth_m=depth))
    g = fuse_object(bad_views, OBJECT_ID)
    truth = sphere_solid(g.frame, CENTRE, RADIUS)
    assert iou(g.occupancy, truth) > iou(sphere_grid.occupancy, truth) - 0.02
    assert np.all(np.isfinite(g.points_world)) and np.all(np.isfinite(g.normals_world))


def test_views_without_the_object_are_skipped_and_counted(sphere_views, sphere_grid):
    blank = [2, 5, 11]
    views = list(sphere_views)
    for i in blank:  # a segmentation failure: the object's pixels labelled as background
        v = views[i]
        views[i] = dataclasses.replace(
            v, segmentation=np.where(v.segmentation == OBJECT_ID, -1, v.segmentation)
        )
    g = fuse_object(views, OBJECT_ID)
    assert g.views_skipped == tuple(blank)
    assert g.views_used == tuple(i for i in range(16) if i not in blank)
    # Skipped views do not carve the object away.
    assert iou(g.occupancy, sphere_solid(g.frame, CENTRE, RADIUS)) > 0.88


def test_no_view_with_the_object_is_a_clear_error(sphere_views):
    with pytest.raises(InputError, match="visible in none of the 16 views"):
        fuse_object(sphere_views, object_id=123)
    with pytest.raises(InputError, match="no views"):
        fuse_object([], OBJECT_ID)
    v = sphere_views[0]
    with pytest.raises(InputError, match="do not match"):
        fuse_object([dataclasses.replace(v, depth_m=v.depth_m[:-1])], OBJECT_ID)


def test_occluder_in_front_hides_but_does_not_carve():
    """A slab between some cameras and the object hides it there; the fused sphere stays."""
    sphere = trimesh.creation.icosphere(4, RADIUS).apply_translation(CENTRE)
    wall = trimesh.creation.box(extents=(0.01, 0.3, 0.3)).apply_translation((0.2, 0.0, 0.1))
    views = render_scene(sphere, extra=[(3, wall)])
    g = fuse_object(views, OBJECT_ID)
    assert len(g.views_used) >= 12
    assert iou(g.occupancy, sphere_solid(g.frame, CENTRE, RADIUS)) > 0.88


def test_floating_object_without_table_has_no_support_plane():
    sphere = trimesh.creation.icosphere(4, RADIUS).apply_translation(CENTRE + [0, 0, 0.02])
    g = fuse_object(render_scene(sphere, with_table=False), OBJECT_ID)
    assert g.support_plane is None
    assert iou(g.occupancy, sphere_solid(g.frame, CENTRE + [0, 0, 0.02], RADIUS)) > 0.85


def test_fit_support_plane_recovers_a_tilted_plane(rng):
    n_true = np.array([0.1, -0.2, 1.0]) / np.linalg.norm([0.1, -0.2, 1.0])
    xy = rng.uniform(-0.2, 0.2, size=(3000, 2))
    pts = np.c_[xy, (0.3 - n_true[0] * xy[:, 0] - n_true[1] * xy[:, 1]) / n_true[2]]
    pts = np.concatenate([pts, rng.uniform(-0.2, 0.4, size=(300, 3))])  # 10 % outliers
    obj = pts[:50] + 0.05 * n_true
    plane = fit_support_plane(pts, obj, 1e-3, 200, 200, rng)
    assert np.allclose(plane[:3], n_true, atol=1e-6)
    assert plane[3] == pytest.approx(-0.3, abs=1e-6)
    # A plane with the object on both sides is no support.
    assert fit_support_plane(pts, np.r_[obj, pts[:50] - 0.05 * n_true], 1e-3, 200, 200, rng) is None


def test_window_reduce_matches_brute_force(rng):
    img = rng.normal(size=(7, 9))
    for r in (1, 2):
        out = _window_reduce(img, r, np.inf, np.minimum)
        assert out.shape == (8, 10)
        padded = np.pad(img, r, constant_values=np.inf)
        for a in range(8):
            for b in range(10):  # rows a-r .. a+r-1 of the image = padded rows a .. a+2r-1
                assert out[a, b] == padded[a : a + 2 * r, b : b + 2 * r].min()


def test_fusion_is_deterministic(sphere_views, sphere_grid):
    g = fuse_object(sphere_views, OBJECT_ID, TsdfConfig())
    assert np.array_equal(g.occupancy, sphere_grid.occupancy)
    assert np.array_equal(g.normals_world, sphere_grid.normals_world)


def test_table_id_is_not_the_object(sphere_views):
    """Fusing the table's id frames a grid on the table, not on the sphere (sanity of the
    mask handling)."""
    g = fuse_object(sphere_views, TABLE_ID)
    assert g.voxel_size_m > 2 * fuse_object(sphere_views, OBJECT_ID).voxel_size_m
