"""The MPL hand's numpy kinematics (`robot.hand`) against PyBullet's own import of the same
MJCF file: every link frame at random joint angles, to 1e-6 m and 1e-6 in rotation."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from contacthandover.assets import asset_path
from contacthandover.errors import AssetError
from contacthandover.robot.hand import load_hand_model


def _pose(pos, quat_xyzw) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.array(p.getMatrixFromQuaternion(quat_xyzw)).reshape(3, 3)
    T[:3, 3] = pos
    return T


def test_forward_kinematics_matches_pybullet():
    path = asset_path("mpl_hand/MPL.xml")
    hand = load_hand_model(str(path), 1.0)
    assert len(hand.joints) == 22 and "middle0" not in hand.joint_names
    assert hand.joints[hand.joint_index("index_MCP")].lower == pytest.approx(-0.785)
    client = p.connect(p.DIRECT)
    try:
        body = p.loadMJCF(str(path), physicsClientId=client)[0]
        info = [p.getJointInfo(body, i, physicsClientId=client) for i in range(46)]
        joint_ids = {j[1].decode(): j[0] for j in info}
        link_ids = {j[12].decode(): j[0] for j in info}
        T_world_hand = _pose(*p.getBasePositionAndOrientation(body, physicsClientId=client))
        rng = np.random.default_rng(3)
        for _ in range(3):
            q = rng.uniform(hand.lower, hand.upper)
            for k, name in enumerate(hand.joint_names):
                p.resetJointState(body, joint_ids[name], q[k], physicsClientId=client)
            T = hand.forward_kinematics(q)
            for i, link in enumerate(hand.links[1:], start=1):
                st = p.getLinkState(
                    body, link_ids[link.name], computeForwardKinematics=True, physicsClientId=client
                )
                ref = _pose(st[4], st[5])
                mine = T_world_hand @ T[i]
                assert np.linalg.norm(mine[:3, 3] - ref[:3, 3]) < 1e-6, link.name
                assert np.abs(mine[:3, :3] - ref[:3, :3]).max() < 1e-6, link.name
    finally:
        p.disconnect(client)
    batch = hand.forward_kinematics(np.zeros((4, 2, 22)))
    assert batch.shape == (4, 2, len(hand.links), 4, 4)


def test_scale_scales_every_length_and_missing_file_is_one_line(tmp_path):
    path = str(asset_path("mpl_hand/MPL.xml"))
    one, half = load_hand_model(path, 1.0), load_hand_model(path, 0.5)
    q = np.full(22, 0.3)
    np.testing.assert_allclose(
        half.forward_kinematics(q)[:, :3, 3], 0.5 * one.forward_kinematics(q)[:, :3, 3]
    )
    with pytest.raises(AssetError, match="assets --download"):
        load_hand_model(str(tmp_path / "MPL.xml"))
