"""Panda -> Fetch grasp frames: contacts land between the Fetch finger pads."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contacthandover import assets
from contacthandover.errors import AssetError, InputError


@pytest.fixture(scope="module")
def geometry():
    try:
        assets.assets_root()
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")
    from contacthandover.robot.gripper import fetch_gripper_geometry

    return fetch_gripper_geometry()


def test_contacts_between_pads(geometry):
    from contacthandover.grasping.contact_graspnet import grasp_poses
    from contacthandover.grasping.frames import finger_pad_x_range_m, panda_to_fetch
    from contacthandover.robot.gripper import points_in_boxes, pose_closing_volumes
    from contacthandover.transforms import invert

    rng = np.random.default_rng(0)
    M = 50
    R = Rotation.random(M, random_state=rng).as_matrix()
    baseline, approach = R[:, :, 0], R[:, :, 1]
    contacts = rng.uniform(-0.5, 0.5, (M, 3))
    width = rng.uniform(0.01, 0.08, M)
    T_panda = grasp_poses(contacts, baseline, approach, width)
    T_fetch = panda_to_fetch(T_panda)
    lo, hi = finger_pad_x_range_m(geometry)
    assert lo < hi and lo < 0.0 < hi  # pads straddle the gripper_link origin
    for m in range(M):
        T_gw = invert(T_fetch[m])
        c1 = T_gw[:3, :3] @ contacts[m] + T_gw[:3, 3]
        c2 = T_gw[:3, :3] @ (contacts[m] + width[m] * baseline[m]) + T_gw[:3, 3]
        np.testing.assert_allclose(c1, [(lo + hi) / 2, -width[m] / 2, 0.0], atol=1e-9)
        np.testing.assert_allclose(c2, [(lo + hi) / 2, width[m] / 2, 0.0], atol=1e-9)
        # Fetch axes: x = Panda approach, y = Panda baseline
        np.testing.assert_allclose(T_fetch[m, :3, 0], approach[m], atol=1e-12)
        np.testing.assert_allclose(T_fetch[m, :3, 1], baseline[m], atol=1e-12)
    # both contacts (pulled 1 mm inwards) inside the closing volume opened 1 cm wider
    inner = 0.001 * baseline
    box = pose_closing_volumes(T_fetch, width + 0.01)
    for pts in (contacts + inner, contacts + (width[:, None] - 0.001) * baseline):
        assert np.diag(points_in_boxes(pts, box)).all()


def test_bad_inputs(geometry):
    from contacthandover.grasping.frames import T_panda_fetch, panda_to_fetch

    with pytest.raises(InputError):
        panda_to_fetch(np.eye(4))
    with pytest.raises(InputError):
        T_panda_fetch(pad_fraction=1.5)
    assert np.isclose(np.linalg.det(T_panda_fetch()[:3, :3]), 1.0)
