"""The GLB of the handover state against independent computations of where things are."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from report_folders import (
    HUMAN,
    T_WORLD_GRIPPER_HANDOVER,
    T_WORLD_OBJ_HANDOVER,
    T_WORLD_OBJ_REST,
    make_handover_folder,
)

from contacthandover.assets import resolve_object
from contacthandover.errors import InputError
from contacthandover.report.scene_export import T_YUP_ZUP, export_glb
from contacthandover.robot.gripper import fetch_gripper_geometry


def _world(scene: trimesh.Scene, name: str) -> np.ndarray:
    """(N, 3) vertices of node ``name`` in world Z-up metres (undoing the Y-up turn)."""
    T_node, geom_name = scene.graph[name]
    v = trimesh.transform_points(scene.geometry[geom_name].vertices, T_node)
    return trimesh.transform_points(v, np.linalg.inv(T_YUP_ZUP))


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    run = make_handover_folder(tmp_path_factory.mktemp("scene") / "mug")
    out = export_glb(run, "ours", run / "ours.glb")
    return run, out, trimesh.load(out.path, file_type="glb")


def test_object_at_its_handover_pose(exported):
    _, out, scene = exported
    mesh = trimesh.load(resolve_object("mug").mesh_path, force="mesh", process=False)
    expected = mesh.vertices @ T_WORLD_OBJ_HANDOVER[:3, :3].T + T_WORLD_OBJ_HANDOVER[:3, 3]
    got = _world(scene, "object")
    assert got.shape == expected.shape
    np.testing.assert_allclose(got, expected, atol=1e-5)
    assert out.layers["object"] == len(mesh.faces)


def test_gripper_boxes_at_the_handover_gripper_pose(exported):
    _, _, scene = exported
    got = _world(scene, "gripper")
    g = fetch_gripper_geometry()
    # the palm box's corners, placed by hand: T_world_gripper @ T_gripper_box @ corner
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    corners_box = signs * g.palm.half_extents_m
    T = T_WORLD_GRIPPER_HANDOVER @ g.palm.T_frame_box
    palm = corners_box @ T[:3, :3].T + T[:3, 3]
    d = np.linalg.norm(got[None] - palm[:, None], axis=-1).min(axis=1)
    assert d.max() < 1e-5  # every palm corner is a vertex of the exported gripper


def test_contacts_carried_to_the_handover_pose(exported):
    run, out, scene = exported
    with np.load(run / "cluster.npz") as c:
        rest = c["points_world"]
    # rest -> object frame -> handover pose, by inverting the rest pose explicitly
    carried = trimesh.transform_points(rest, T_WORLD_OBJ_HANDOVER @ np.linalg.inv(T_WORLD_OBJ_REST))
    predicted = _world(scene, "contacts_predicted")
    inside = _world(scene, "contacts_in_gripper")
    # the fixture puts the cluster's last point inside the closing volume at handover
    np.testing.assert_allclose(np.sort(predicted, 0), np.sort(carried[:-1], 0), atol=1e-5)
    assert np.min(np.linalg.norm(inside - carried[-1], axis=1)) < 1e-5
    assert out.layers["contacts_predicted"] == len(rest) - 1
    assert out.layers["contacts_ground_truth"] > 0  # the mug has (synthetic) maps


def test_receiver_markers(exported):
    _, _, scene = exported
    for name, key in (("eye", "eye_world"), ("shoulder", "shoulder_world")):
        centre = _world(scene, name).mean(axis=0)
        np.testing.assert_allclose(centre, HUMAN[key], atol=2e-3)
    assert {"receiver", "table", "robot_base", "handover_point"} <= set(scene.graph.nodes)


def test_failed_episode_has_no_scene(tmp_path):
    run = make_handover_folder(tmp_path / "mug")
    with pytest.raises(InputError, match="no handover state to show"):
        export_glb(run, "a4", tmp_path / "a4.glb")
    with pytest.raises(InputError, match="no result of method 'a2'"):
        export_glb(run, "a2", tmp_path / "a2.glb")
    r = json.loads((run / "result_ours.json").read_text())
    assert r["T_world_obj_at_handover"] is not None
