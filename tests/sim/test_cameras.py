"""Rendering agrees with the pinhole model: known points land on the expected pixel and
depth; the capture rings and the eye camera are where they should be."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from contacthandover.camera_model import PinholeCamera
from contacthandover.sim.cameras import linearise_depth, render
from contacthandover.transforms import look_at


@pytest.fixture
def client():
    c = pb.connect(pb.DIRECT)
    yield c
    pb.disconnect(c)


def _sphere(client, centre, radius=0.02):
    col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=radius, physicsClientId=client)
    vis = pb.createVisualShape(
        pb.GEOM_SPHERE, radius=radius, rgbaColor=[1, 0, 0, 1], physicsClientId=client
    )
    return pb.createMultiBody(0, col, vis, list(centre), physicsClientId=client)


def _camera(width=320, height=240):
    # deliberately asymmetric intrinsics: fx != fy, principal point off centre
    K = np.array([[330.0, 0.0, 150.0], [0.0, 310.0, 131.0], [0.0, 0.0, 1.0]])
    T = look_at(np.array([0.4, -0.7, 0.9]), np.array([0.05, 0.1, 0.2]))
    return PinholeCamera(K, width, height, T)


def test_sphere_centre_lands_on_projected_pixel(client):
    cam = _camera()
    centres = [np.array([0.05, 0.1, 0.2]), np.array([0.25, 0.2, 0.1]), np.array([-0.15, 0.0, 0.35])]
    ids = [_sphere(client, c) for c in centres]
    view = render(client, cam)
    for body, c in zip(ids, centres, strict=True):
        mask = view.segmentation == body
        assert mask.sum() > 10
        v, u = np.nonzero(mask)
        uv_seen = np.array([u.mean() + 0.5, v.mean() + 0.5])  # pixel centres at +0.5
        uv_expected, z = cam.project(c[None])
        assert np.linalg.norm(uv_seen - uv_expected[0]) < 0.25  # sub-pixel agreement
        # depth at the sphere's centre pixel is its front surface, ~ z - r
        iu, iv = np.floor(uv_expected[0]).astype(int)
        assert view.depth_m[iv, iu] == pytest.approx(z[0] - 0.02, abs=0.003)
    assert np.all(view.segmentation[~np.isin(view.segmentation, ids)] == -1)
    assert np.all(np.isinf(view.depth_m[view.segmentation == -1]))
    assert view.rgb.dtype == np.uint8 and view.rgb.shape == (240, 320, 3)


def test_depth_is_z_not_range(client):
    # a wall facing the camera at distance d: every pixel has depth d (range grows off-axis)
    d = 1.3
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[2, 2, 0.01], physicsClientId=client)
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[2, 2, 0.01], physicsClientId=client)
    pb.createMultiBody(0, col, vis, [0, 0, -0.01], physicsClientId=client)
    K = np.array([[150.0, 0, 80.0], [0, 150.0, 60.0], [0, 0, 1]])
    T = look_at(np.array([0.0, 0.0, d]), np.array([0.0, 0.0, 0.0]))
    cam = PinholeCamera(K, 160, 120, T)
    view = render(client, cam)
    np.testing.assert_allclose(view.depth_m, d, atol=2e-3)
    pts = cam.backproject(view.depth_m)
    np.testing.assert_allclose(pts[:, 2], 0.0, atol=2e-3)


def test_linearise_depth_inverts_the_projection():
    n, f = 0.02, 10.0
    z = np.array([0.05, 0.5, 1.0, 5.0])
    z_ndc = ((f + n) / (f - n) * z - 2 * f * n / (f - n)) / z  # OpenGL, z_eye = -z
    np.testing.assert_allclose(linearise_depth((z_ndc + 1) / 2, n, f), z, rtol=1e-9)
    assert np.isinf(linearise_depth(np.array([1.0]), n, f)[0])


def test_capture_rings(world):
    from contacthandover.sim.capture import CaptureSetup, capture_cameras, capture_views

    setup = CaptureSetup()
    cams = capture_cameras(world, setup)
    assert len(cams) == 16
    centre = world.table_top_centre_world()
    target = centre + np.array([0.0, 0.0, setup.aim_height_m])
    rings = {}
    for cam in cams:
        p = cam.T_world_camera[:3, 3]
        dz = round(p[2] - world.table_top_height_m, 6)
        rings.setdefault(dz, set()).add(round(float(np.hypot(*(p[:2] - centre[:2]))), 6))
        uv, z = cam.project(target[None])
        np.testing.assert_allclose(uv[0], [cam.width / 2, cam.height / 2], atol=1e-6)
    assert rings == {0.05: {0.6}, 0.9: {0.3}}
    capture = capture_views(world, setup)
    assert [c.to_json() for c in capture.cameras] == [c.to_json() for c in cams]
    for v in capture.views:  # the object is seen by every view, and the robot is hidden
        assert (v.segmentation == world.obj.body).sum() > 50
        assert not (v.segmentation == world.fetch.body).any()
    # hiding restored the robot
    assert world.fetch.T_world_base()[2, 3] == pytest.approx(0.0, abs=1e-9)


def test_save_and_restore_state(world):
    T0 = world.T_world_obj()
    state = world.save_state()
    from contacthandover.sim._pb import set_T_world_base

    moved = T0.copy()
    moved[2, 3] += 0.3
    set_T_world_base(world.obj.body, moved @ np.linalg.inv(world.obj.T_link_mesh), world.client)
    assert world.T_world_obj()[2, 3] == pytest.approx(T0[2, 3] + 0.3, abs=1e-6)
    world.restore_state(state)
    np.testing.assert_allclose(world.T_world_obj(), T0, atol=1e-9)


def test_eye_camera(world):
    hm = world.human_model()
    target = world.table_top_centre_world()
    cam = world.eye_camera(target)
    np.testing.assert_allclose(cam.T_world_camera[:3, 3], hm.eye_world)
    uv, z = cam.project(target[None])
    np.testing.assert_allclose(uv[0], [cam.width / 2, cam.height / 2], atol=1e-6)
    view = world.render(cam)
    # nothing of the person's own head in front of the eye
    assert not (view.segmentation == world.human.body).any()
    # the robot stands between the person and the table
    assert (view.segmentation == world.fetch.body).sum() > 0.05 * view.segmentation.size
