"""Visibility on a real PyBullet TinyRenderer eye view (the renderer the benchmark uses):
the visible share of a box's surface voxels against the analytic share of its faces that
face the eye, and a robot-like occluder hiding a known half."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover import metrics as m
from contacthandover.transforms import make_T, rot_z
from contacthandover.voxelgrid import frame_cube, surface_of

pb = pytest.importorskip("pybullet")
cameras = pytest.importorskip("contacthandover.sim.cameras")

HALF = np.array([0.05, 0.03, 0.02])  # a 10 x 6 x 4 cm box


def add_box(client, half, T_world):
    from scipy.spatial.transform import Rotation

    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=client)
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=client)
    quat = Rotation.from_matrix(T_world[:3, :3]).as_quat()
    return pb.createMultiBody(
        0, col, vis, T_world[:3, 3].tolist(), quat.tolist(), physicsClientId=client
    )


def box_surface_points(T_world_obj):
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    grid = frame_cube(corners * HALF)
    centres = grid.centres()
    solid = np.all(np.abs(centres) <= HALF, axis=-1)
    labels = surface_of(solid).astype(int)
    return m.contact_points_world(labels, grid, T_world_obj), grid.voxel_size_m


def face_bands(points_world, T_world_obj, eye_world, voxel):
    """Per point: on a face the eye sees (within 1 voxel of it), and near one (within 2)."""
    local = (points_world - T_world_obj[:3, 3]) @ T_world_obj[:3, :3]
    eye_obj = (np.linalg.inv(T_world_obj) @ np.append(eye_world, 1.0))[:3]
    on = np.zeros(len(local), bool)
    near = np.zeros(len(local), bool)
    for axis in range(3):
        for sign in (-1, 1):
            if sign * eye_obj[axis] <= HALF[axis]:
                continue  # the eye is behind this face's plane: the face is hidden
            depth_in = HALF[axis] - sign * local[:, axis]
            on |= depth_in < voxel
            near |= depth_in < 2 * voxel
    return on, near


@pytest.mark.sim
@pytest.mark.parametrize("eye", [(0.7, 0.5, 1.7), (0.4, 0.3, 1.3), (0.3, -0.1, 1.6)])
def test_box_visibility_on_tiny_renderer_matches_visible_faces(eye):
    """Faces seen at up to ~75 degrees: the seen voxels are those on the faces the eye is
    in front of (a convex box hides nothing else), up to a voxel or two at the edges."""
    client = pb.connect(pb.DIRECT)
    try:
        T_world_obj = make_T(rot_z(0.4), [1.0, 0.2, 1.1])
        body = add_box(client, HALF, T_world_obj)
        eye = np.array(eye)
        cam = cameras.camera_looking_at(eye, T_world_obj[:3, 3], 320, 240, 45.0)
        rendered = cameras.render(client, cam)
        pts, voxel = box_surface_points(T_world_obj)
        seen = m.visible_mask(pts, rendered, body, voxel)
        on, near = face_bands(pts, T_world_obj, eye, voxel)
        assert 0.3 < on.mean() < 0.7
        assert not (seen & ~near).any(), "voxels of hidden faces counted as seen"
        assert (on & ~seen).sum() <= 0.05 * on.sum(), "voxels of visible faces missed"
        assert seen.mean() == pytest.approx(on.mean(), abs=0.03)

        # a thin plate (another body, like a robot link) 0.4 m in front of the eye covering
        # the left half of the image (camera x < 0): the points behind it become hidden
        T_plate = cam.T_world_camera @ make_T(np.eye(3), [-0.1, 0.0, 0.4])
        add_box(client, np.array([0.1, 0.2, 0.002]), T_plate)
        seen_after = m.visible_mask(pts, cameras.render(client, cam), body, voxel)
        uv, _ = cam.project(pts)
        left = uv[:, 0] < cam.K[0, 2] - 1
        right = uv[:, 0] > cam.K[0, 2] + 1
        assert seen[left].sum() > 100 and seen[right].sum() > 100
        assert not seen_after[left].any()
        np.testing.assert_array_equal(seen_after[right], seen[right])
    finally:
        pb.disconnect(client)
