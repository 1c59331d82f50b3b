"""Partial point cloud: back-projection, depth-image normals against the analytic sphere and
table, the workspace crop, sub-sampling and bad depth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from perception_scenes import OBJECT_ID, TABLE_ID, table_mesh

from contacthandover.camera_model import PinholeCamera, intrinsics_from_fov
from contacthandover.errors import InputError
from contacthandover.perception.pointcloud import (
    CloudConfig,
    WorkspaceBox,
    partial_cloud,
    table_workspace,
)
from contacthandover.perception.raycast import render_meshes
from contacthandover.transforms import look_at, make_T

CENTRE = np.array([0.02, 0.01, 0.05])
RADIUS = 0.05
FLOOR_ID = 2


@pytest.fixture(scope="module")
def head_view():
    """A head-camera-like view: 1 m from the table, 45 deg down, floor 0.7 m below the top."""
    cam = PinholeCamera(
        intrinsics_from_fov(240, 180, 45.0),
        240,
        180,
        look_at(np.array([-0.7, 0.0, 0.7]), np.zeros(3)),
    )
    sphere = trimesh.creation.icosphere(4, RADIUS).apply_translation(CENTRE)
    floor = trimesh.creation.box(extents=(4, 4, 0.01)).apply_translation((0, 0, -0.705))
    return render_meshes([(OBJECT_ID, sphere), (TABLE_ID, table_mesh()), (FLOOR_ID, floor)], cam)


WORKSPACE = table_workspace(make_T(), (0.5, 0.8))


def test_points_and_normals_match_the_analytic_scene(head_view, rng):
    cloud = partial_cloud(head_view, OBJECT_ID, rng, WORKSPACE, CloudConfig(n_points=5000))
    p, n, m = cloud.points_world, cloud.normals_world, cloud.object_mask
    assert p.shape == n.shape == (5000, 3) and m.shape == (5000,)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    # Object points lie on the sphere; the rest on the table's top (z = 0) or, within the
    # crop's 2 cm below the top, on its near face (x = -0.25 m).
    r = np.linalg.norm(p[m] - CENTRE, axis=1)
    assert np.allclose(r, RADIUS, atol=2e-4)
    top = ~m & (np.abs(p[:, 2]) < 1e-6)
    front = ~m & ~top
    assert top.sum() > 0.8 * (~m).sum()
    assert np.allclose(p[front, 0], -0.25, atol=1e-6) and np.all(p[front, 2] > -0.0201)
    # Normals: radial on the sphere, +z on the top, -x on the near face.
    cos_sphere = np.sum(n[m] * (p[m] - CENTRE) / r[:, None], axis=1)
    assert np.median(cos_sphere) > 0.995 and np.percentile(cos_sphere, 5) > 0.95
    assert np.median(n[top, 2]) > 0.9999 and np.percentile(n[top, 2], 2) > 0.99
    assert np.median(-n[front, 0]) > 0.98  # a 2 cm strip: its top row meets the crease
    to_camera = cloud.camera.T_world_camera[:3, 3] - p
    assert np.all(np.sum(n * to_camera, axis=1) > 0)


def test_workspace_crop_removes_the_floor(head_view, rng):
    full = partial_cloud(head_view, OBJECT_ID, rng, None, CloudConfig(n_points=10**6))
    assert np.any(full.points_world[:, 2] < -0.6)  # the floor is in the image
    cropped = partial_cloud(head_view, OBJECT_ID, rng, WORKSPACE, CloudConfig(n_points=10**6))
    assert cropped.points_world[:, 2].min() > -0.03
    assert WORKSPACE.contains(cropped.points_world).all()
    # All points kept when there are fewer than asked (recorded in n_before_subsampling).
    assert len(cropped.points_world) == cropped.n_before_subsampling
    seg = head_view.segmentation
    assert cropped.object_mask.sum() == pytest.approx((seg == OBJECT_ID).sum(), rel=0.05)


def test_subsampling_is_seeded(head_view):
    a = partial_cloud(
        head_view, OBJECT_ID, np.random.default_rng(1), WORKSPACE, CloudConfig(n_points=3000)
    )
    b = partial_cloud(
        head_view, OBJECT_ID, np.random.default_rng(1), WORKSPACE, CloudConfig(n_points=3000)
    )
    c = partial_cloud(
        head_view, OBJECT_ID, np.random.default_rng(2), WORKSPACE, CloudConfig(n_points=3000)
    )
    assert np.array_equal(a.points_world, b.points_world)
    assert not np.array_equal(a.points_world, c.points_world)
    assert len(np.unique(a.pixels_vu, axis=0)) == 3000  # no pixel twice
    # Uniform: the object's share of the cloud is its share of the valid pixels.
    share = a.object_mask.mean()
    assert share == pytest.approx(a.object_mask.sum() / 3000)
    full = partial_cloud(
        head_view, OBJECT_ID, np.random.default_rng(1), WORKSPACE, CloudConfig(n_points=10**6)
    )
    assert share == pytest.approx(full.object_mask.mean(), abs=0.03)


def test_bad_depth_is_ignored(head_view, rng):
    depth = head_view.depth_m.copy()
    pick = rng.choice(depth.size, size=depth.size // 10, replace=False)
    depth.ravel()[pick] = rng.choice([np.nan, 0.0, -2.0, np.inf], size=len(pick))
    cloud = partial_cloud(
        dataclasses.replace(head_view, depth_m=depth),
        OBJECT_ID,
        rng,
        WORKSPACE,
        CloudConfig(n_points=10**6),
    )
    assert np.all(np.isfinite(cloud.points_world)) and np.all(np.isfinite(cloud.normals_world))
    v, u = cloud.pixels_vu.T
    assert np.all(np.isfinite(depth[v, u]) & (depth[v, u] > 0))
    m = cloud.object_mask
    assert np.allclose(np.linalg.norm(cloud.points_world[m] - CENTRE, axis=1), RADIUS, atol=2e-4)


def test_empty_workspace_is_a_clear_error(head_view, rng):
    far = WorkspaceBox(np.array([5.0, 5.0, 5.0]), np.array([6.0, 6.0, 6.0]))
    with pytest.raises(InputError, match="valid depth points in the workspace"):
        partial_cloud(head_view, OBJECT_ID, rng, far)
    with pytest.raises(InputError, match="does not match"):
        partial_cloud(dataclasses.replace(head_view, depth_m=head_view.depth_m[1:]), OBJECT_ID, rng)
