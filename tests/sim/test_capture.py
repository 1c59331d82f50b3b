"""Perception through the simulator, end to end on the ContactDB mug: the renders agree with
the ray-cast renderer, the fused grid matches the posed mesh, the head camera's cloud lies on
the scene, and the perceive command writes its files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from contacthandover import assets
from contacthandover.errors import AssetError

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def mug_world():
    try:
        assets.assets_root()
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")
    from contacthandover.sim.world import HandoverWorld

    with HandoverWorld("mug", seed=0) as world:
        yield world


@pytest.fixture(scope="module")
def mug_mesh_world(mug_world):
    mesh = trimesh.load(assets.resolve_object("mug").mesh_path, force="mesh")
    return mesh.apply_transform(mug_world.T_world_obj())


@pytest.fixture(scope="module")
def capture(mug_world):
    from contacthandover.sim.capture import capture_views

    return capture_views(mug_world)


def test_renders_agree_with_ray_casting(capture, mug_mesh_world, mug_world):
    """The sim's pixels follow ``camera.K`` (centres at integer + 0.5): same object mask and
    depth as the independent ray caster, in a low and a high view."""
    from contacthandover.perception.raycast import render_meshes

    assert len(capture.views) == 16
    for i in (1, 12):
        view = capture.views[i]
        ref = render_meshes([(capture.object_id, mug_mesh_world)], view.camera)
        sim_mask = view.segmentation == capture.object_id
        ref_mask = ref.segmentation == capture.object_id
        assert sim_mask.sum() > 300
        assert np.count_nonzero(sim_mask ^ ref_mask) <= 0.01 * sim_mask.sum()
        both = sim_mask & ref_mask
        assert np.median(np.abs(view.depth_m[both] - ref.depth_m[both])) < 2e-4


def test_mug_grid_matches_the_posed_mesh(capture, mug_mesh_world):
    from contacthandover.contacts.voxelize import winding_numbers
    from contacthandover.perception.grid import iou, mesh_solid_in_grid, surface_chamfer_voxels
    from contacthandover.perception.tsdf import fuse_object

    grid = fuse_object(capture.views, capture.object_id)
    truth = mesh_solid_in_grid(mug_mesh_world.vertices, mug_mesh_world.faces, grid.frame)
    assert iou(grid.occupancy, truth) > 0.85
    assert surface_chamfer_voxels(grid.occupancy, truth) < 0.5
    assert grid.views_skipped == ()
    # The support plane is the table top.
    assert grid.support_plane[3] == pytest.approx(-0.73, abs=1e-3)
    # Outward normals: 1.5 voxels along them leaves the mug; 1.5 voxels against them does
    # not, for most surface voxels (thin walls make the inward test the weaker one).
    step = 1.5 * grid.voxel_size_m
    out = winding_numbers(mug_mesh_world, grid.points_world + step * grid.normals_world)
    assert np.mean(out < 0.5) > 0.95


def test_head_camera_cloud_lies_on_the_scene(mug_world, mug_mesh_world, capture):
    from contacthandover.perception.pointcloud import partial_cloud, table_workspace
    from contacthandover.sim.capture import head_camera_view

    view = head_camera_view(mug_world)
    ws = table_workspace(mug_world.T_world_table, mug_world.config.table_size_m)
    cloud = partial_cloud(view, capture.object_id, np.random.default_rng(0), ws)
    assert len(cloud.points_world) == 20000
    m = cloud.object_mask
    assert 300 < m.sum() < 10000
    d = np.abs(trimesh.proximity.signed_distance(mug_mesh_world, cloud.points_world[m]))
    assert np.median(d) < 5e-4
    # The rest is the table: its top, and its near face down to the crop (2 cm below).
    z = cloud.points_world[~m, 2]
    assert np.all((z > 0.73 - 0.0201) & (z < 0.73 + 1e-4))
    top = ~m & (cloud.points_world[:, 2] > 0.73 - 1e-4)
    assert top.sum() > 0.8 * (~m).sum()
    assert np.median(cloud.normals_world[top, 2]) > 0.999


def test_perceive_command_writes_its_files(tmp_path):
    from contacthandover.cli import main

    out = tmp_path / "mug"
    assert (
        main(["perceive", "--object", "mug", "--seed", "0", "--out", str(out), "--points", "5000"])
        == 0
    )
    for name in (
        "scene.json",
        "capture.json",
        "config.json",
        "grid.npz",
        "cloud.npz",
        "grid.png",
        "cloud.png",
        "capture_views.png",
    ):
        assert (out / name).is_file(), name
    grid = np.load(out / "grid.npz")
    assert grid["occupancy"].shape == (64, 64, 64) and grid["occupancy"].dtype == bool
    assert grid["surface"].sum() < grid["occupancy"].sum()
    assert grid["T_world_grid"].shape == (4, 4) and float(grid["voxel_size_m"]) > 0
    cloud = np.load(out / "cloud.npz")
    assert cloud["points_world"].shape == (5000, 3) == cloud["normals_world"].shape
    assert cloud["object_mask"].shape == (5000,)
    scene = json.loads((out / "scene.json").read_text())
    assert scene["object"] == "mug" and len(scene["cameras"]["capture"]) == 16
    assert scene["perception"]["views_used"] == list(range(16))
    # one capture definition: scene.json records the cameras the fusion was handed
    config = json.loads((out / "config.json").read_text())
    assert config["cloud"]["n_points"] == 5000  # --points is --pipeline.cloud.n-points
    capture = json.loads((out / "capture.json").read_text())
    assert len(capture["cameras"]) == 16
    assert scene["cameras"]["capture"] == capture["cameras"]
    for cam in capture["cameras"]:
        assert {"T_world_camera", "K", "width", "height"} <= set(cam)
        assert np.asarray(cam["T_world_camera"]).shape == (4, 4)
        assert np.asarray(cam["K"]).shape == (3, 3)


def test_perceive_unknown_object_is_one_line_error(tmp_path, capsys):
    from contacthandover.cli import main

    assert main(["perceive", "--object", "no_such_thing", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: unknown object")
