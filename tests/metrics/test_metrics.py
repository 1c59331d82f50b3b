"""Metrics against hand-built scenes with known answers.

The eye views are rendered here by exact ray casting of fronto-parallel rectangles and a
sphere (an independent little renderer), then posed in the world by an arbitrary camera
transform so the metrics' frame handling is exercised too.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from contacthandover import metrics as m
from contacthandover.camera_model import PinholeCamera, RGBDView, intrinsics_from_fov
from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel
from contacthandover.transforms import apply, look_at, make_T
from contacthandover.voxelgrid import GridFrame, frame_cube, surface_of

OBJ, ROBOT = 3, 1
W, H = 160, 120
VOXEL = 0.004
T_WORLD_CAM = look_at(np.array([0.3, -0.2, 1.55]), np.array([1.1, 0.1, 1.0]))


def camera() -> PinholeCamera:
    return PinholeCamera(intrinsics_from_fov(W, H, 45.0), W, H, T_WORLD_CAM)


def pixel_rays(cam: PinholeCamera) -> np.ndarray:
    """(H, W, 3) camera-frame ray directions with z = 1 through the pixel centres."""
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    x = (u - cam.K[0, 2]) / cam.K[0, 0]
    y = (v - cam.K[1, 2]) / cam.K[1, 1]
    return np.stack([x, y, np.ones_like(x)], axis=-1)


def render_rects(rects) -> RGBDView:
    """Rectangles facing the camera: (z_m, x_lo, x_hi, y_lo, y_hi, body) in camera frame;
    nearest hit wins (an exact z-buffer)."""
    cam = camera()
    rays = pixel_rays(cam)
    depth = np.full((H, W), np.inf)
    seg = np.full((H, W), -1, int)
    for z, x0, x1, y0, y1, body in rects:
        x, y = rays[..., 0] * z, rays[..., 1] * z
        hit = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1) & (z < depth)
        depth[hit] = z
        seg[hit] = body
    return RGBDView(np.zeros((H, W, 3), np.uint8), depth, seg, cam)


def patch_cam(z, x0, x1, y0, y1, step=VOXEL) -> np.ndarray:
    """Camera-frame voxel-centre grid on the plane z, half a voxel behind it."""
    xs = np.arange(x0 + step / 2, x1, step)
    ys = np.arange(y0 + step / 2, y1, step)
    x, y = np.meshgrid(xs, ys)
    return np.stack([x.ravel(), y.ravel(), np.full(x.size, z + step / 2)], axis=1)


def to_world(points_cam: np.ndarray) -> np.ndarray:
    return apply(T_WORLD_CAM, points_cam)


PLATE = (0.8, -0.1, 0.1, -0.08, 0.08, OBJ)  # the object's front face, 0.8 m away


def test_cluster_on_front_face_is_fully_visible():
    view = render_rects([PLATE])
    pts = to_world(patch_cam(0.8, -0.03, 0.03, -0.02, 0.02))
    assert m.visibility(pts, view, OBJ, VOXEL) == 1.0


def test_fully_hidden_cluster_behind_robot_link():
    view = render_rects([PLATE, (0.6, -0.05, 0.05, -0.04, 0.04, ROBOT)])
    pts = to_world(patch_cam(0.8, -0.03, 0.03, -0.02, 0.02))
    assert m.visibility(pts, view, OBJ, VOXEL) == 0.0


def test_cluster_behind_gripper_finger_half_hidden():
    # a finger covering x < 0 hides exactly the left half of a symmetric patch
    view = render_rects([PLATE, (0.7, -0.2, 0.0, -0.2, 0.2, ROBOT)])
    # columns at |x| >= 14 mm: farther from the finger's edge than the search window
    # (1 px = 5.5 mm at 0.8 m with this camera)
    xs = 0.014 + VOXEL * np.arange(5)
    x, y = np.meshgrid(np.concatenate([-xs, xs]), VOXEL * np.arange(-4, 5))
    pts_cam = np.stack([x.ravel(), y.ravel(), np.full(x.size, 0.8 + VOXEL / 2)], axis=1)
    expected = 0.5
    assert m.visibility(to_world(pts_cam), view, OBJ, VOXEL) == pytest.approx(expected)


def test_cluster_on_back_face_is_self_occluded():
    # the back face of a 5 cm thick object: rendered depth 0.8, points at 0.85
    view = render_rects([PLATE])
    pts = to_world(patch_cam(0.85 - VOXEL, -0.03, 0.03, -0.02, 0.02))
    assert m.visibility(pts, view, OBJ, VOXEL) == 0.0


def test_cluster_inside_gripper_closing_volume_is_not_visible():
    view = render_rects([PLATE])
    pts_cam = patch_cam(0.8, -0.03, 0.03, -0.02, 0.02)
    pts = to_world(pts_cam)
    # closing volume: box around the right half of the patch, posed in the world
    # (x from 2 to 32 mm: edges between the 4 mm grid's columns, at x = 0, 4, 8, ... mm)
    centre_cam = np.array([0.017, 0.0, 0.8])
    T_cam_box = make_T(np.eye(3), centre_cam)
    box = m.OrientedBox(T_WORLD_CAM @ T_cam_box, np.array([0.015, 0.03, 0.02]))
    seen = m.visible_mask(pts, view, OBJ, VOXEL, closing_boxes=[box])
    inside = (pts_cam[:, 0] > 0.002) & (pts_cam[:, 0] < 0.032)
    assert inside.any() and (~inside).any()
    np.testing.assert_array_equal(seen, ~inside)
    # the tuple form is accepted too
    seen_tuple = m.visible_mask(
        pts, view, OBJ, VOXEL, closing_boxes=[(box.T_frame_box, box.half_extents_m)]
    )
    np.testing.assert_array_equal(seen_tuple, seen)


def test_points_outside_image_or_behind_camera_are_not_visible():
    view = render_rects([PLATE])
    pts_cam = np.array([[5.0, 0.0, 0.8], [0.0, 0.0, -0.8], [0.0, 0.0, 0.8 + VOXEL / 2]])
    assert m.visible_mask(to_world(pts_cam), view, OBJ, VOXEL).tolist() == [False, False, True]


def test_sphere_visible_fraction_matches_spherical_cap():
    """Voxelised sphere surface seen from distance D: the visible cap is (1 - r/D)/2 of the
    area. Independent of the metric's code: exact ray-sphere depth, analytic fraction."""
    r, D = 0.06, 0.7
    cam = PinholeCamera(intrinsics_from_fov(320, 240, 30.0), 320, 240, T_WORLD_CAM)
    rays = np.stack(np.meshgrid(np.arange(320) + 0.5, np.arange(240) + 0.5), -1)
    d = np.concatenate([(rays - cam.K[:2, 2]) / np.diag(cam.K)[:2], np.ones((240, 320, 1))], -1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    c = np.array([0.0, 0.0, D])
    b = d @ c
    disc = b**2 - (c @ c - r**2)
    t = np.where(disc >= 0, b - np.sqrt(np.maximum(disc, 0)), np.inf)
    depth = t * d[..., 2]
    seg = np.where(np.isfinite(depth), OBJ, -1)
    view = RGBDView(np.zeros((240, 320, 3), np.uint8), depth, seg, cam)
    # voxelise the solid sphere in a grid framed by the package's rule, take the surface
    surf_pts = np.array([[r, 0, 0], [-r, 0, 0], [0, r, 0], [0, -r, 0], [0, 0, r], [0, 0, -r]])
    grid: GridFrame = frame_cube(surf_pts)
    centres = grid.centres()
    solid = np.linalg.norm(centres, axis=-1) <= r
    surface = surface_of(solid)
    labels = surface.astype(int)
    T_world_obj = T_WORLD_CAM @ make_T(np.eye(3), c)
    pts = m.contact_points_world(labels, grid, T_world_obj)
    assert len(pts) == surface.sum()
    frac = m.visibility(pts, view, OBJ, grid.voxel_size_m)
    assert frac == pytest.approx((1 - r / D) / 2, abs=0.04)


def human(shoulder=(2.0, 0.0, 1.4), base=(2.0, 0.0, 0.0)) -> HumanModel:
    T = make_T(np.eye(3), base)
    z3 = np.zeros(3)
    return HumanModel(
        T_world_base=T,
        height_m=1.7,
        mass_kg=70.0,
        shoulder_world=np.array(shoulder),
        elbow_world=z3,
        wrist_world=z3,
        hand_world=z3,
        eye_world=z3,
        waist_height_m=1.0,
        shoulder_height_m=1.4,
        upper_arm_m=0.3,
        forearm_m=0.25,
        hand_m=0.1,
        upper_arm_kg=2,
        forearm_kg=1.5,
        hand_kg=0.5,
        forward_world=np.array([-1.0, 0, 0]),
        right_world=np.array([0, 1.0, 0]),
    )  # arm length 0.6 m


def test_points_beyond_arms_length_are_not_reachable():
    h = human()
    grip = np.array([[1.0, 0.0, 1.2]])  # gripper 1 m from the body axis
    far = np.array([[2.0 - 0.7, 0.0, 1.4], [2.0, 0.65, 1.4]])  # 0.7 and 0.65 m from shoulder
    near = np.array([[2.0 - 0.5, 0.0, 1.4], [2.0 - 0.3, 0.2, 1.2]])
    assert m.reachability(far, h, grip) == 0.0
    assert m.reachability(near, h, grip) == 1.0


def test_points_behind_gripper_are_not_reachable():
    h = human()
    grip = np.array([[1.6, 0.0, 1.3], [1.58, 0.02, 1.3]])  # 0.4 m from the axis (nearest)
    front = np.array([[1.65, 0.0, 1.3]])  # 0.35 m from axis: between gripper and person
    behind = np.array([[1.55, 0.0, 1.3]])  # 0.45 m: the gripper is in the way
    assert m.reachable_mask(
        np.vstack([front, behind]), h.shoulder_world, h.arm_length_m, h.T_world_base[:2, 3], grip
    ).tolist() == [True, False]


def test_reachability_matches_brute_force(rng):
    h = human()
    pts = rng.uniform([1.0, -0.6, 0.8], [2.2, 0.6, 1.8], size=(500, 3))
    grip = rng.uniform([1.3, -0.2, 1.0], [1.7, 0.2, 1.4], size=(40, 3))
    d2g = min(np.hypot(g[0] - 2.0, g[1]) for g in grip)
    expected = [
        np.sqrt(sum((p[i] - h.shoulder_world[i]) ** 2 for i in range(3))) < 0.6
        and np.hypot(p[0] - 2.0, p[1]) < d2g
        for p in pts
    ]
    assert m.reachability(pts, h, grip) == pytest.approx(np.mean(expected))
    assert 0.05 < np.mean(expected) < 0.95  # the case is not trivial


def test_episode_scores_median_and_strict_threshold():
    s = m.episode_scores([0.2, 0.9, 0.6, 0.7], [1.0, 0.4, 0.8, 0.6])
    assert s.visibility == pytest.approx(0.65)
    assert s.reachability == pytest.approx(0.7)
    assert s.success
    assert not m.episode_scores([0.5], [0.9]).success  # "exceed 0.5": 0.5 fails
    with pytest.raises(InputError):
        m.episode_scores([0.5, 0.2], [0.9])
    with pytest.raises(InputError):
        m.episode_scores([1.5], [0.9])


def test_bad_inputs_raise_one_line_errors():
    view = render_rects([PLATE])
    with pytest.raises(InputError):
        m.visibility(np.zeros((0, 3)), view, OBJ, VOXEL)
    with pytest.raises(InputError):
        m.visibility(np.full((2, 3), np.nan), view, OBJ, VOXEL)
    with pytest.raises(InputError):
        m.reachability(np.zeros((2, 3)), human(), np.zeros((0, 3)))
    with pytest.raises(InputError):
        m.as_box("not a box")


def test_score_handover_over_participant_maps():
    """Three maps on one grid in front of the eye: one on the visible front face, one on
    the back face (self-occluded), one empty (skipped). The grid's voxel centres sit half
    a voxel behind the plate's front, at the camera-frame positions of `patch_cam`."""
    view = render_rects([PLATE])
    grid = GridFrame(make_T(np.eye(3), [-0.064, -0.064, 0.8]), VOXEL, 32)
    front = np.zeros((32, 32, 32), int)
    front[10:20, 12:18, 0] = 1  # k = 0: z = 0.8 + voxel/2
    back = np.zeros_like(front)
    back[10:20, 12:18, 12] = 1  # 5 cm behind the front face
    labels = np.stack([front, back, np.zeros_like(front)])
    eye = T_WORLD_CAM[:3, 3]
    grip = to_world(np.array([[0.0, 0.0, 0.95]]))  # on the optical axis, behind the object
    short = human(shoulder=eye, base=(eye[0], eye[1], 0.0))  # arm 0.6 m < 0.8 m away
    s = m.score_handover(labels, grid, T_WORLD_CAM, m.HandoverScene(view, OBJ, short, grip))
    assert s.visibility_per_map == (1.0, 0.0)
    assert s.reachability_per_map == (0.0, 0.0)
    assert s.visibility == pytest.approx(0.5) and not s.success
    long = dataclasses.replace(short, upper_arm_m=0.5, forearm_m=0.45)  # arm 1.0 m
    s = m.score_handover(labels, grid, T_WORLD_CAM, m.HandoverScene(view, OBJ, long, grip))
    assert s.reachability_per_map == (1.0, 1.0)  # nearer the person than the gripper
    far_grip = to_world(np.array([[0.0, 0.0, 0.7]]))  # gripper in front of the object
    far = m.HandoverScene(view, OBJ, long, far_grip)
    s = m.score_handover(labels, grid, T_WORLD_CAM, far)
    assert s.reachability_per_map == (0.0, 0.0)
    sparse = m.score_handover(m.contact_voxels(labels), grid, T_WORLD_CAM, far)
    assert sparse == s
    with pytest.raises(InputError, match="no contact voxels|has contact voxels"):
        m.score_handover(np.zeros_like(labels), grid, T_WORLD_CAM, far)


# ---- the two readings and the loss breakdown ------------------------------------------------


def test_lenient_visibility_drops_only_the_depth_test():
    """Back-face voxels inside the object's silhouette count under lenient, not strict;
    voxels behind a robot link or inside the closing volume stay hidden in both."""
    view = render_rects([PLATE, (0.6, -0.2, 0.0, -0.2, 0.2, ROBOT)])  # robot covers x < 0
    back = to_world(patch_cam(0.85 - VOXEL, 0.01, 0.05, -0.02, 0.02))  # x > 0, behind plate
    robot_hidden = to_world(patch_cam(0.8, -0.05, -0.01, -0.02, 0.02))  # x < 0
    pts = np.vstack([back, robot_hidden])
    checks = m.visibility_checks(pts, view, OBJ, VOXEL)
    n_back = len(back)
    assert not checks.seen("strict").any()
    np.testing.assert_array_equal(checks.seen("lenient"), np.arange(len(pts)) < n_back)
    # the closing volume still hides under lenient
    box = m.OrientedBox(T_WORLD_CAM @ make_T(np.eye(3), [0.03, 0.0, 0.85]), np.full(3, 0.05))
    checks = m.visibility_checks(pts, view, OBJ, VOXEL, closing_boxes=[box])
    assert not checks.seen("lenient")[:n_back].any()
    with pytest.raises(InputError, match="unknown metric reading"):
        checks.seen("generous")


def test_visibility_loss_charges_each_voxel_to_its_first_failed_criterion():
    view = render_rects([PLATE, (0.6, -0.2, -0.05, -0.2, 0.2, ROBOT)])  # robot covers x < -5 cm
    groups = {
        "seen": patch_cam(0.8, 0.0, 0.02, -0.02, 0.02),  # 5 x 10
        "outside_image": np.array([[5.0, 0.0, 0.8], [0.0, 0.0, -0.8]]),
        "robot_in_front": patch_cam(0.8, -0.09, -0.07, -0.02, 0.02),
        "self_occlusion": patch_cam(0.85 - VOXEL, 0.0, 0.02, 0.03, 0.05),
        "inside_gripper": patch_cam(0.8, 0.05, 0.07, -0.02, 0.02),
    }
    box = m.OrientedBox(
        T_WORLD_CAM @ make_T(np.eye(3), [0.06, 0.0, 0.8]), np.array([0.011, 0.03, 0.011])
    )
    pts = to_world(np.vstack(list(groups.values())))
    losses = m.visibility_checks(pts, view, OBJ, VOXEL, closing_boxes=[box]).losses()
    start = 0
    for name, g in groups.items():
        sl = slice(start, start + len(g))
        assert losses[name][sl].all(), name
        for other in set(groups) - {name}:
            assert not losses[other][sl].any(), (name, other)
        start += len(g)
    # the per-map shares of `score_readings` sum to 1 and match the group sizes
    grid = GridFrame(make_T(np.eye(3), [-0.064, -0.064, 0.8]), VOXEL, 32)
    labels = np.zeros((32, 32, 32), int)
    labels[16:21, 11:21, 0] = 1  # in front (seen): x in [0, 20) mm, y in [-20, 20) mm
    labels[16:21, 21:26, 12] = 1  # behind the plate: self-occluded
    eye = T_WORLD_CAM[:3, 3]
    scene = m.HandoverScene(view, OBJ, human(eye, (eye[0], eye[1], 0)), eye[None] + 1)
    r = m.score_readings(labels, grid, T_WORLD_CAM, scene)
    assert r.visibility_loss["seen"] == pytest.approx(50 / 75)
    assert r.visibility_loss["self_occlusion"] == pytest.approx(25 / 75)
    assert sum(r.visibility_loss.values()) == pytest.approx(1.0)
    assert r.strict.visibility == pytest.approx(50 / 75) and r.lenient.visibility == 1.0
    assert sum(r.reachability_loss.values()) == pytest.approx(1.0)


def test_lenient_reachability_measures_from_the_gripper_origin():
    h = human()
    grip = np.array([[1.6, 0.0, 1.3], [1.58, 0.02, 1.3]])  # nearest 0.4 m from the axis
    origin = np.array([1.5, 0.0, 1.3])  # 0.5 m from the axis
    pts = np.array([[1.65, 0.0, 1.3], [1.55, 0.0, 1.3], [1.45, 0.0, 1.3], [1.0, 0.0, 1.3]])
    c = m.reach_checks(pts, h.shoulder_world, h.arm_length_m, h.T_world_base[:2, 3], grip, origin)
    assert c.d2_gripper_strict_m == pytest.approx(0.4)
    assert c.d2_gripper_lenient_m == pytest.approx(0.5)
    assert c.reached("strict").tolist() == [True, False, False, False]
    assert c.reached("lenient").tolist() == [True, True, False, False]
    loss = c.losses()
    assert loss["beyond_arm"].tolist() == [False, False, False, True]  # 1.0 m from shoulder
    assert loss["behind_gripper"].tolist() == [False, True, True, False]
    # an origin nearer the person than every gripper point never makes lenient stricter
    c = m.reach_checks(
        pts, h.shoulder_world, h.arm_length_m, h.T_world_base[:2, 3], grip, [1.9, 0, 1.3]
    )
    assert c.d2_gripper_lenient_m == pytest.approx(0.4)


def test_lenient_is_at_least_strict_on_random_states(rng):
    """Random occluders, maps, gripper points and origins: every lenient per-map value and
    both medians are >= strict's, and the strict reading equals `score_handover`'s."""
    grid = GridFrame(make_T(np.eye(3), [-0.064, -0.064, 0.78]), VOXEL, 32)
    eye = T_WORLD_CAM[:3, 3]
    gaps = []
    for _ in range(8):
        rects = [PLATE] + [
            (
                rng.uniform(0.5, 0.9),
                *np.sort(rng.uniform(-0.1, 0.1, 2)),
                *np.sort(rng.uniform(-0.1, 0.1, 2)),
                int(rng.choice([OBJ, ROBOT])),
            )
            for _ in range(3)
        ]
        view = render_rects(rects)
        labels = (rng.random((4, 32, 32, 32)) < 0.01).astype(int)
        h = human(eye + rng.normal(0, 0.2, 3), (eye[0], eye[1], 0.0))
        grip = to_world(rng.uniform([-0.1, -0.1, 0.6], [0.1, 0.1, 1.0], size=(30, 3)))
        origin = to_world(rng.uniform([-0.1, -0.1, 0.6], [0.1, 0.1, 1.0], size=(1, 3)))[0]
        box = m.OrientedBox(
            T_WORLD_CAM @ make_T(np.eye(3), rng.uniform(-0.05, 0.05, 3) + [0, 0, 0.8]),
            rng.uniform(0.005, 0.03, 3),
        )
        scene = m.HandoverScene(view, OBJ, h, grip, [box])
        with_origin = dataclasses.replace(scene, gripper_origin_world=origin)
        r = m.score_readings(labels, grid, T_WORLD_CAM, with_origin)
        assert r.strict == m.score_handover(labels, grid, T_WORLD_CAM, scene)
        for a, b in (
            (r.lenient.visibility_per_map, r.strict.visibility_per_map),
            (r.lenient.reachability_per_map, r.strict.reachability_per_map),
        ):
            assert all(x >= y for x, y in zip(a, b, strict=True))
        assert r.lenient.visibility >= r.strict.visibility
        assert r.lenient.reachability >= r.strict.reachability
        assert r.lenient.success >= r.strict.success
        assert set(r.readings_json()) == {"strict", "lenient"}
        gaps.append(r.lenient.visibility - r.strict.visibility)
    assert max(gaps) > 0  # the readings do differ on these states


def test_majority_map_and_cluster_precision_match_brute_force(rng):
    labels = rng.choice([0, 1, 2], p=[0.5, 0.4, 0.1], size=(5, 8, 8, 8))
    maj = m.majority_map(labels)
    for i, j, k in np.ndindex(8, 8, 8):
        assert maj[i, j, k] == (sum(labels[p, i, j, k] == 1 for p in range(5)) >= 2.5)
    grid = GridFrame(make_T(np.eye(3), [0.0, 0.0, 0.0]), VOXEL, 8)
    maj_pts = grid.indices_to_points(np.argwhere(maj))
    cluster = rng.uniform(0, 8 * VOXEL, size=(200, 3))
    expected = np.mean([min(np.linalg.norm(c - q) for q in maj_pts) <= VOXEL for c in cluster])
    assert m.cluster_precision(cluster, maj_pts, VOXEL) == pytest.approx(expected)
    assert 0 < expected < 1
    assert m.cluster_precision(np.zeros((0, 3)), maj_pts, VOXEL) is None
    assert m.cluster_precision(cluster, np.zeros((0, 3)), VOXEL) == 0.0
    assert m.majority_map(labels[:1]).sum() == (labels[0] == 1).sum()


def test_reachability_readings_equal_score_readings(rng):
    view = render_rects([PLATE])
    grid = GridFrame(make_T(np.eye(3), [-0.064, -0.064, 0.78]), VOXEL, 32)
    labels = (rng.random((3, 32, 32, 32)) < 0.01).astype(int)
    eye = T_WORLD_CAM[:3, 3]
    h = dataclasses.replace(human(eye, (eye[0], eye[1], 0.0)), upper_arm_m=0.5, forearm_m=0.45)
    grip = to_world(np.array([[0.0, 0.0, 0.86], [0.02, 0.0, 0.9]]))
    origin = to_world(np.array([[0.0, 0.0, 0.95]]))[0]
    r = m.score_readings(
        labels, grid, T_WORLD_CAM, m.HandoverScene(view, OBJ, h, grip, gripper_origin_world=origin)
    )
    rr = m.reachability_readings(labels, grid, T_WORLD_CAM, h, grip, origin)
    assert rr == {"strict": r.strict.reachability, "lenient": r.lenient.reachability}
    assert 0 < rr["strict"] < rr["lenient"]
