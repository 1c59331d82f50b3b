"""ours+ delivery scoring on hand-built cases: predicted visibility against analytic answers,
reachability against the metric, a rod shown broadside, a gripper blocking one side, an open
container kept upright, the blade and clearance constraints, and a recorded failure."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from winter_receiver import winter_human

from contacthandover.delivery import constraints as cons
from contacthandover.delivery.delivery_pose import (
    DeliveryPoseConfig,
    DeliveryProblem,
    search_delivery_pose,
)
from contacthandover.delivery.orientation import choose_orientation, object_poses
from contacthandover.delivery.receiver_view import (
    build_held_scene,
    predict_scores,
    predicted_visible,
    reach_margins,
    voxel_surface_mesh,
)
from contacthandover.errors import InputError
from contacthandover.metrics import reachable_mask
from contacthandover.transforms import make_T

# body axis at the origin, facing -y (right = -x)
HUMAN = winter_human(base_xy=(0.0, 0.0), yaw_forward=(0.0, -1.0))
POINT = np.array([-0.22, -0.30, 0.95])  # in front of the right shoulder, waist height
BODY = cons.ReceiverBody(
    lo=np.array([[-0.2, -0.12, 0.0], [-0.1, -0.1, 1.45]]),
    hi=np.array([[0.2, 0.12, 1.45], [0.1, 0.1, 1.7]]),
    axis_xy=np.zeros(2),
)
VOXEL = 0.004
ALWAYS = lambda T: True  # noqa: E731  (an arm that reaches everything)


def _rot(x_axis, y_axis):
    x = np.asarray(x_axis, float)
    y = np.asarray(y_axis, float)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def cube_scene(T_obj_gripper, half=0.03, faces=("+y", "-y")):
    """A 6 cm cube (object frame centred) with contacts on the named faces, 1 mm inside."""
    mesh = trimesh.creation.box(extents=[2 * half] * 3)
    t = np.linspace(-0.8 * half, 0.8 * half, 7)
    a, b = (g.ravel() for g in np.meshgrid(t, t, indexing="ij"))
    pts, nrm, tags = [], [], []
    for f in faces:
        axis = "xyz".index(f[1])
        sign = 1.0 if f[0] == "+" else -1.0
        p = np.zeros((len(a), 3))
        u, v = [k for k in range(3) if k != axis]
        p[:, axis], p[:, u], p[:, v] = sign * (half - 0.001), a, b
        n = np.zeros_like(p)
        n[:, axis] = sign
        pts.append(p)
        nrm.append(n)
        tags += [f] * len(a)
    scene = build_held_scene(
        mesh, np.concatenate(pts), np.concatenate(nrm), T_obj_gripper, 0.06, VOXEL
    )
    return scene, np.array(tags)


# a gripper far from the cube along -x (out of every line of sight that matters)
T_FAR = make_T(_rot([0, 0, 1], [0, 1, 0]), [-0.5, 0.0, 0.0])


def test_visibility_of_a_cube_is_its_faces_towards_the_eye():
    scene, tags = cube_scene(T_FAR, faces=("+x", "-x", "+y", "-y", "+z", "-z"))
    T = make_T(np.eye(3), POINT)
    for eye_dir, seen_face in (([0, 1, 0], "+y"), ([0, 0, 1], "+z"), ([0, -1, 0], "-y")):
        eye = POINT + 0.6 * np.asarray(eye_dir, float)
        seen, _ = predicted_visible(scene, T[None], eye)
        # the scene subsamples evenly; tags follow the same subsample
        expected = tags[np.isin(np.arange(len(tags)), _kept(len(tags)))] == seen_face
        np.testing.assert_array_equal(seen[0], expected)


def _kept(n, k=300):
    return np.arange(n) if n <= k else np.unique(np.linspace(0, n - 1, k).round().astype(int))


def test_reachability_margins_match_the_metric():
    scene, _ = cube_scene(make_T(_rot([0, -1, 0], [1, 0, 0]), [0.0, 0.09, 0.0]))
    rng = np.random.default_rng(0)
    from contacthandover.delivery.orientation import orientation_candidates

    R = orientation_candidates(45.0)[rng.choice(208, 12, replace=False)]
    T = object_poses(R, POINT, np.zeros(3))
    m1, m2 = reach_margins(scene, T, HUMAN)
    for k in range(len(T)):
        p = scene.points_obj @ T[k, :3, :3].T + T[k, :3, 3]
        g = scene.gripper_points_obj @ T[k, :3, :3].T + T[k, :3, 3]
        ref = reachable_mask(p, HUMAN.shoulder_world, HUMAN.arm_length_m, np.zeros(2), g)
        np.testing.assert_array_equal((m1[k] > 0) & (m2[k] > 0), ref)


def test_gripper_that_blocks_one_side():
    # the palm sits against face +y (gripper approaching along -y_obj, fingertips at the
    # cube centre): +y is covered by the palm and by the closing volume; -y is free
    T_og = make_T(_rot([0, -1, 0], [1, 0, 0]), [0.0, 0.062, 0.0])
    scene, tags = cube_scene(T_og)
    tags = tags[_kept(len(tags))]
    T = make_T(np.eye(3), POINT)
    seen_plus, _ = predicted_visible(scene, T[None], POINT + [0.0, 0.6, 0.05])
    seen_minus, _ = predicted_visible(scene, T[None], POINT + [0.0, -0.6, 0.05])
    assert not seen_plus[0][tags == "+y"].any()
    assert seen_minus[0][tags == "-y"].mean() > 0.9
    problem = DeliveryProblem(
        scene, cons.PresentationRule(), POINT, np.zeros(3), HUMAN.eye_world, HUMAN, BODY
    )
    pose = search_delivery_pose(problem, T_og, ALWAYS)
    assert pose.success and pose.constraints_met
    # the free face (-y) turns towards the eye, the palm away from it
    n_free = pose.T_world_obj[:3, :3] @ [0.0, -1.0, 0.0]
    to_eye = HUMAN.eye_world - pose.T_world_obj[:3, 3]
    assert n_free @ to_eye / np.linalg.norm(to_eye) > 0.3
    assert pose.visibility > 0.4  # half the cluster (face -y) is the most one face shows
    s = predict_scores(scene, pose.T_world_obj[None], HUMAN.eye_world, HUMAN)
    assert s.reachability[0] >= 0.5  # the free face, counted with the 2 cm safety margin


def rod_scene():
    """A 24 cm rod (radius 1.5 cm) along the object's x; contacts wrap 300 deg around it
    along x in [-0.03, 0.11] (a hand around a barrel); the gripper holds the end x = -0.10
    from below."""
    mesh = trimesh.creation.cylinder(radius=0.015, height=0.24)
    mesh.apply_transform(make_T(_rot([0, 0, -1], [0, 1, 0]), None))  # cylinder z -> object x
    assert np.allclose(mesh.bounds[:, 0], [-0.12, 0.12], atol=1e-6)
    xs = np.linspace(-0.03, 0.11, 15)
    ang = np.deg2rad(np.linspace(-150, 150, 11))
    X, A = (g.ravel() for g in np.meshgrid(xs, ang, indexing="ij"))
    nrm = np.stack([np.zeros_like(A), np.sin(A), np.cos(A)], 1)
    pts = np.stack([X, 0.014 * np.sin(A), 0.014 * np.cos(A)], 1)
    T_og = make_T(_rot([0, 0, 1], [0, 1, 0]), [-0.10, 0.0, 0.0])
    return build_held_scene(mesh, pts, nrm, T_og, 0.03, VOXEL), pts, T_og


def test_rod_is_shown_broadside():
    scene, pts, T_og = rod_scene()
    problem = DeliveryProblem(
        scene, cons.PresentationRule(), POINT, np.zeros(3), HUMAN.eye_world, HUMAN, BODY
    )
    pose = search_delivery_pose(problem, T_og, ALWAYS)
    assert pose.success and pose.constraints_met
    axis = pose.T_world_obj[:3, :3] @ [1.0, 0.0, 0.0]
    view = HUMAN.eye_world - pose.T_world_obj[:3, 3]
    view /= np.linalg.norm(view)
    angle = np.rad2deg(np.arccos(abs(axis @ view)))
    assert angle > 60.0, f"rod axis {angle:.0f} deg from the line of sight: not broadside"
    assert pose.visibility > 0.5 and pose.reachability > 0.5 and pose.margin > 0
    # the paper's proxy (summed contact-to-eye distance) points the rod more end-on, and
    # end-on (the contact end towards the eye) the rod's tip hides its own barrel
    proxy = choose_orientation(POINT, T_og, pts, HUMAN.eye_world, ALWAYS)
    axis_p = proxy.T_world_obj[:3, :3] @ [1.0, 0.0, 0.0]
    assert np.rad2deg(np.arccos(abs(axis_p @ view))) < angle
    side = np.cross(view, [1.0, 0.0, 0.0])
    end_on = make_T(_rot(view, side / np.linalg.norm(side)), POINT)
    s = predict_scores(scene, end_on[None], HUMAN.eye_world, HUMAN)
    assert s.visibility[0] < 0.1 < pose.visibility - 0.3


def cup_scene():
    """An open cup (voxel shell, 8 cm wide, 9 cm tall, opening at +z) with contacts on its
    base, held at the rim from the side."""
    r = 24
    ijk = np.stack(np.meshgrid(*[np.arange(r)] * 3, indexing="ij"), -1)
    c = (r - 1) / 2
    rad = np.hypot(ijk[..., 0] - c, ijk[..., 1] - c)
    occ = (rad <= 10) & (ijk[..., 2] >= 1) & (ijk[..., 2] <= 22)
    occ &= ~((rad <= 8) & (ijk[..., 2] >= 3))  # hollow, open at the top
    T_obj_grid = make_T(np.eye(3), [-r * VOXEL / 2] * 3)
    mesh = voxel_surface_mesh(occ, T_obj_grid, VOXEL)
    t = np.linspace(-0.03, 0.03, 9)
    a, b = (g.ravel() for g in np.meshgrid(t, t, indexing="ij"))
    keep = np.hypot(a, b) < 0.035
    z0 = T_obj_grid[2, 3] + 1.5 * VOXEL
    pts = np.stack([a[keep], b[keep], np.full(keep.sum(), z0)], 1)
    nrm = np.tile([0.0, 0.0, -1.0], (len(pts), 1))
    T_og = make_T(_rot([-1, 0, 0], [0, 1, 0]), [0.07, 0.0, 0.03])  # palm outside the wall
    return build_held_scene(mesh, pts, nrm, T_og, 0.02, VOXEL), T_og


def test_open_container_stays_upright():
    scene, T_og = cup_scene()
    up = cons.PresentationRule(up=np.array([0.0, 0.0, 1.0]))
    free = DeliveryProblem(
        scene, cons.PresentationRule(), POINT, np.zeros(3), HUMAN.eye_world, HUMAN, BODY
    )
    ruled = DeliveryProblem(scene, up, POINT, np.zeros(3), HUMAN.eye_world, HUMAN, BODY)
    cfg = DeliveryPoseConfig()
    unconstrained = search_delivery_pose(free, T_og, ALWAYS, cfg)
    tilt_free = np.rad2deg(np.arccos(unconstrained.T_world_obj[2, 2]))
    assert tilt_free > 30.0  # showing the base means tipping the cup: the rule must bite
    pose = search_delivery_pose(ruled, T_og, ALWAYS, cfg)
    tilt = np.rad2deg(np.arccos(np.clip(pose.T_world_obj[2, 2], -1, 1)))
    assert pose.success and pose.constraints_met and tilt <= 25.0 + 1e-6  # 5 deg margin
    assert pose.constraints["upright"]["ok"] and pose.constraints["upright"]["limit"] == 25.0
    assert abs(pose.constraints["upright"]["value"] - tilt) < 1e-6


def test_blade_and_clearance_constraints():
    rule = cons.rule_for("knife")
    np.testing.assert_allclose(rule.tip, [0, 1, 0])
    assert cons.rule_for("mug").up is not None and cons.rule_for("apple").up is None
    pts = np.array([[0.0, 0.1, 0.0]])
    # blade +y_obj; object 0.3 m in front (-y) of the body: tip along -y points away (180 deg)
    away = make_T(_rot([-1, 0, 0], [0, -1, 0]), [0.0, -0.3, 1.0])
    at = make_T(np.eye(3), [0.0, -0.3, 1.0])
    T = np.stack([away, at])
    out = cons.evaluate(rule, T, pts, pts, BODY)
    np.testing.assert_allclose(out["blade_away"][1], [180.0, 0.0], atol=1e-9)
    np.testing.assert_array_equal(out["blade_away"][0], [True, False])
    # clearance: the object point 0.1 m along +y_obj from the pose origin
    # away: point at y = -0.4 -> 0.28 m from the torso box face at y = -0.12; at: y = -0.2
    np.testing.assert_allclose(out["object_clearance"][1], [0.28, 0.08], atol=1e-9)
    near = make_T(np.eye(3), [0.0, -0.25, 1.0])  # point at y = -0.15: 3 cm from the torso
    out = cons.evaluate(rule, near[None], pts, pts, BODY)
    assert not out["object_clearance"][0][0]
    rec = cons.record(out)
    assert set(rec) == {"blade_away", "object_clearance", "gripper_clearance"}
    assert rec["object_clearance"] == {"ok": False, "value": pytest.approx(0.03), "limit": 0.05}


def test_unreachable_everywhere_is_a_recorded_failure():
    scene, _, T_og = rod_scene()
    problem = DeliveryProblem(
        scene, cons.PresentationRule(), POINT, np.zeros(3), HUMAN.eye_world, HUMAN, BODY
    )
    calls = []
    pose = search_delivery_pose(
        problem,
        T_og,
        lambda T: calls.append(1) or False,
        DeliveryPoseConfig(max_ik_calls=208, widen_max_ik_calls=20),
    )
    assert not pose.success and pose.T_world_obj is None and "IK-feasible" in pose.failure
    assert len(calls) == pose.n_ik_calls == 228


def test_weights_make_the_fractions_weighted_means():
    mesh = trimesh.creation.box(extents=[0.06] * 3)
    pts = np.array([[0.0, 0.029, 0.0], [0.0, -0.029, 0.0]])
    nrm = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    T = make_T(np.eye(3), POINT)[None]
    eye = POINT + [0.0, 0.6, 0.0]  # sees the +y point only
    equal = build_held_scene(mesh, pts, nrm, T_FAR, 0.06, VOXEL)
    heavy = build_held_scene(mesh, pts, nrm, T_FAR, 0.06, VOXEL, weights=np.array([3.0, 1.0]))
    assert predict_scores(equal, T, eye, HUMAN).visibility[0] == pytest.approx(0.5)
    assert predict_scores(heavy, T, eye, HUMAN).visibility[0] == pytest.approx(0.75)
    with pytest.raises(InputError):
        build_held_scene(mesh, pts, nrm, T_FAR, 0.06, VOXEL, weights=np.zeros(2))
