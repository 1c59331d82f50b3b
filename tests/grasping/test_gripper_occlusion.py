"""Fetch gripper boxes from the URDF, the ray-box slab test and the occlusion fraction."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from contacthandover.errors import InputError
from contacthandover.grasping.rerank import RerankConfig, occlusion
from contacthandover.robot.gripper import (
    PosedBoxes,
    fetch_gripper_geometry,
    gripper_meshes_in_gripper,
    points_in_boxes,
    pose_closing_volumes,
    pose_gripper_boxes,
    rays_hit_boxes,
)
from contacthandover.transforms import make_T


def _grid(spacing=0.01, half=0.295):
    v = np.arange(-half, half + 1e-9, spacing)
    x, y = np.meshgrid(v, v, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)


def test_frame_axes_from_urdf():
    g = fetch_gripper_geometry()
    np.testing.assert_allclose(g.approach_axis, [1, 0, 0])
    np.testing.assert_allclose(g.closing_axis, [0, 1, 0])
    np.testing.assert_allclose(g.fingers[1].axis, [0, -1, 0])
    # fully open: 2 x 0.05 m travel minus the 0.6 mm overlap of the closed fingers
    assert g.max_width_m == pytest.approx(0.0994, abs=1e-4)
    assert g.inner_gap_m(g.finger_position_for_width(np.array([0.03])))[0] == pytest.approx(0.03)


@pytest.mark.parametrize("width", [0.0, 0.04, 0.09])
def test_boxes_enclose_collision_meshes(width):
    g = fetch_gripper_geometry()
    boxes = g.boxes_in_gripper(width)
    for box, mesh in zip(boxes, gripper_meshes_in_gripper(width), strict=True):
        local = (mesh.vertices - box.T_frame_box[:3, 3]) @ box.T_frame_box[:3, :3]
        assert (np.abs(local) <= box.half_extents_m + 1e-9).all()
        # tight: every face of the box is touched by the mesh
        np.testing.assert_allclose(np.abs(local).max(0), box.half_extents_m, atol=1e-9)
        assert mesh.volume / np.prod(2 * box.half_extents_m) > 0.85


def test_closing_volume_between_fingers():
    g = fetch_gripper_geometry()
    w = 0.05
    T = make_T(t=[1.0, 2.0, 3.0])[None]
    vol = pose_closing_volumes(T, [w], g)
    c = np.array([1.0, 2.0, 3.0])
    inside = c + np.array([[0.0, 0.024, 0.0], [0.02, -0.024, 0.01]])
    outside = c + np.array([[0.0, 0.026, 0.0], [-0.04, 0.0, 0.0], [0.0, 0.0, 0.02]])
    assert points_in_boxes(inside, vol).all()
    assert not points_in_boxes(outside, vol).any()
    # fingers touch the closing volume's y faces, palm does not overlap it
    fingers = pose_gripper_boxes(T, [w], g)
    assert not points_in_boxes(c + [[0.0, 0.0249, 0.0]], fingers).any()
    assert points_in_boxes(c + [[0.0, 0.0251, 0.0]], fingers).any()


def test_slab_against_trimesh_rays(rng):
    """Random oriented boxes and rays: the slab test agrees with trimesh's triangle ray test."""
    from scipy.spatial.transform import Rotation

    M, B, N = 4, 3, 400
    R = Rotation.random(M * B, random_state=1).as_matrix().reshape(M, B, 3, 3)
    c = rng.uniform(-0.1, 0.1, (M, B, 3))
    h = rng.uniform(0.01, 0.05, (M, B, 3))
    boxes = PosedBoxes(R, c, h)
    o = rng.uniform(-0.2, 0.2, (N, 3))
    d = rng.normal(size=(N, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    hit = rays_hit_boxes(o, d, boxes)
    for m in range(M):
        meshes = [
            trimesh.creation.box(extents=2 * h[m, b], transform=make_T(R[m, b], c[m, b]))
            for b in range(B)
        ]
        mesh = trimesh.util.concatenate(meshes)
        ref = mesh.ray.intersects_any(o, d)  # a ray from inside a box exits through a face
        assert (hit[m] == ref).mean() > 0.995  # rays grazing an edge may differ
    # chunking does not change the answer
    np.testing.assert_array_equal(rays_hit_boxes(o, d, boxes, chunk_pairs=1000), hit)


def test_hand_built_box_over_plane_exact_count():
    """One box [-.05,.05]^2 x [0.1,0.2] over a 1 cm grid on z=0."""
    boxes = PosedBoxes(
        np.eye(3)[None, None], np.array([[[0.0, 0.0, 0.15]]]), np.array([[[0.05, 0.05, 0.05]]])
    )
    p = _grid()
    up = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    # straight up: blocked iff |x|, |y| <= 0.05 -> grid values -0.045..0.045 = 10 x 10
    assert rays_hit_boxes(p, up, boxes).sum() == 100
    # tilted 45 deg toward +x: the ray is at x + [0.1, 0.2] over the box's height,
    # so blocked iff x in [-0.25, -0.05] (20 grid values) and |y| <= 0.05 (10 values)
    tilt = np.tile([1.0, 0.0, 1.0], (len(p), 1)) / np.sqrt(2)
    assert rays_hit_boxes(p, tilt, boxes).sum() == 200
    # pointing down, away from the box: nothing blocked; a ray length cut before the box too
    assert rays_hit_boxes(p, -up, boxes).sum() == 0
    assert rays_hit_boxes(p, up, boxes, max_distance_m=0.09).sum() == 0


def test_fetch_gripper_over_plane_exact_count():
    """The Fetch gripper approaching a plane from above (x_gripper = -z world), fingertips
    1 mm above the plane: a point is blocked iff its (y, z)_gripper lies in the footprint of the
    palm or a finger, which is counted here from the box extents alone."""
    g = fetch_gripper_geometry()
    width = 0.06
    boxes = g.boxes_in_gripper(width)
    tip_x = max(b.T_frame_box[0, 3] + b.half_extents_m[0] for b in boxes)
    # gripper axes in world: x_g -> -z, y_g -> +x, z_g -> -y (right-handed)
    R = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    T = make_T(R, [0.0, 0.0, tip_x + 0.001])
    p = _grid(spacing=0.007, half=0.1015)
    up = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    O, blocked = occlusion(p, up, T[None], [width], RerankConfig(), g)
    yg, zg = p[:, 0], -p[:, 1]
    expected = np.zeros(len(p), bool)
    for b in boxes:
        cy, cz = b.T_frame_box[1, 3], b.T_frame_box[2, 3]
        hy, hz = b.half_extents_m[1], b.half_extents_m[2]
        expected |= (np.abs(yg - cy) <= hy) & (np.abs(zg - cz) <= hz)
    assert 0 < expected.sum() < len(p)
    assert blocked[0].sum() == expected.sum()
    np.testing.assert_array_equal(blocked[0], expected)
    assert O[0] == pytest.approx(expected.mean())
    # lifted far out of the way along +z: nothing blocked (rays go up, gripper moved sideways)
    T_far = make_T(R, [1.0, 0.0, 0.2])
    assert occlusion(p, up, T_far[None], [width])[0][0] == 0.0


def test_occlusion_vectorised_matches_per_grasp(rng):
    from scipy.spatial.transform import Rotation

    M, N = 7, 200
    T = np.stack(
        [
            make_T(Rotation.random(random_state=i).as_matrix(), rng.uniform(-0.1, 0.1, 3))
            for i in range(M)
        ]
    )
    w = rng.uniform(0, 0.08, M)
    p = rng.uniform(-0.08, 0.08, (N, 3))
    n = rng.normal(size=(N, 3))
    O, blocked = occlusion(p, n, T, w)
    for m in range(M):
        Om, bm = occlusion(p, n, T[m : m + 1], w[m : m + 1])
        assert Om[0] == O[m]
        np.testing.assert_array_equal(bm[0], blocked[m])


def test_occlusion_bad_input():
    T = np.eye(4)[None]
    with pytest.raises(InputError):
        occlusion(np.zeros((3, 3)), np.zeros((3, 3)), T, [0.02])  # zero normals
    with pytest.raises(InputError):
        occlusion(np.zeros((3, 3)), np.ones((3, 3)), T, [0.02, 0.03])  # width count
    # a width below zero is a grasp net's reading, clipped at 0 (issue 28), not an error
    O_neg, _ = occlusion(np.zeros((3, 3)), np.ones((3, 3)), T, [-0.01])
    O_zero, _ = occlusion(np.zeros((3, 3)), np.ones((3, 3)), T, [0.0])
    assert O_neg.tolist() == O_zero.tolist()
    O, b = occlusion(np.zeros((0, 3)), np.zeros((0, 3)), T, [0.02])
    assert O.tolist() == [0.0] and b.shape == (1, 0)
