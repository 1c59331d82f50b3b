"""The Panda -> Fetch ``gripper_link`` conversion of Contact-GraspNet grasps (`grasping.frames`),
checked against the Fetch URDF and finger meshes (parsed here, no physics) and in PyBullet:
a converted grasp on a box puts the box between the Fetch fingers."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
import trimesh

from contacthandover import assets
from contacthandover.errors import AssetError
from contacthandover.grasping.contact_graspnet import PANDA_DEPTH_M, grasp_poses
from contacthandover.grasping.frames import T_panda_fetch, panda_to_fetch

URDF = "fetch/robots/fetch_pybullet.urdf"


def _urdf_path():
    try:
        return assets.asset_path(URDF)
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")


def _finger_boxes_at(q_m: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Axis-aligned bounds (lo, hi) of each finger's collision mesh in gripper_link at joint
    position q, read from the URDF joints (origin, axis) and the STL vertices."""
    path = _urdf_path()
    root = ET.parse(path).getroot()
    out = {}
    for side in ("l", "r"):
        joint = root.find(f"joint[@name='{side}_gripper_finger_joint']")
        assert joint.find("parent").get("link") == "gripper_link"
        assert joint.find("origin").get("rpy") in (None, "0 0 0")
        origin = np.array(joint.find("origin").get("xyz").split(), float)
        axis = np.array(joint.find("axis").get("xyz").split(), float)
        link = root.find(f"link[@name='{side}_gripper_finger_link']")
        col = link.find("collision")
        mesh_file = col.find("geometry/mesh").get("filename")
        col_origin = np.array(col.find("origin").get("xyz").split(), float)
        verts = trimesh.load(path.parent / mesh_file, force="mesh").vertices
        pts = verts + col_origin + origin + q_m * axis
        out[side] = (pts.min(0), pts.max(0))
    return out


def test_fetch_frame_matches_urdf_finger_geometry():
    T = T_panda_fetch()
    R = T[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    # Fetch approach x = Panda approach z; Fetch closing y = Panda closing x (up to sign)
    assert np.allclose(R[:, 0], [0, 0, 1])
    assert np.isclose(abs(R[0, 1]), 1.0)
    q = 0.03
    boxes = _finger_boxes_at(q)
    (l_lo, l_hi), (r_lo, r_hi) = boxes["l"], boxes["r"]
    # the fingers close along y: inner pad faces at -q and +q
    assert l_hi[1] == pytest.approx(-q, abs=1e-3) and r_lo[1] == pytest.approx(q, abs=1e-3)
    pad_x = (max(l_lo[0], r_lo[0]), min(l_hi[0], r_hi[0]))
    pad_z = (max(l_lo[2], r_lo[2]), min(l_hi[2], r_hi[2]))
    # the Panda grasp centre (0, 0, 0.1034) lands mid-pad, between the fingers
    centre_fetch = np.linalg.inv(T) @ np.array([0, 0, PANDA_DEPTH_M, 1.0])
    assert centre_fetch[0] == pytest.approx(0.5 * (pad_x[0] + pad_x[1]), abs=1e-3)
    assert abs(centre_fetch[1]) < 1e-9 and pad_z[0] < centre_fetch[2] < pad_z[1]
    # a predicted grasp (signed width w): its contact lies on a pad face when q = |w| / 2
    rng = np.random.default_rng(0)
    w = rng.uniform(-0.08, 0.08, 20)
    rot = trimesh.transformations.random_rotation_matrix
    Rs = np.stack([rot(rng.random(3))[:3, :3] for _ in range(20)])
    contacts = rng.normal(size=(20, 3))
    T_world_panda = grasp_poses(contacts, Rs[:, :, 0], Rs[:, :, 2], w)
    T_world_fetch = panda_to_fetch(T_world_panda)
    local = np.einsum("mji,mj->mi", T_world_fetch[:, :3, :3], contacts - T_world_fetch[:, :3, 3])
    assert np.allclose(np.abs(local[:, 1]), np.abs(w) / 2)
    assert np.allclose(local[:, 0], centre_fetch[0]) and np.allclose(local[:, 2], 0.0)


@pytest.mark.sim
def test_converted_grasp_holds_box_between_fetch_fingers():
    pb = pytest.importorskip("pybullet")
    _urdf_path()
    from contacthandover.sim.world import HandoverWorld

    half = np.array([0.02, 0.025, 0.05])  # box 4 x 5 x 10 cm, grasped across its 5 cm
    with HandoverWorld(None, seed=0) as world:
        c, fetch = world.client, world.fetch
        centre = np.array([0.55, 0.05, world.table_top_height_m + half[2]])
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
        box = pb.createMultiBody(0, shape, -1, centre.tolist(), physicsClientId=c)
        fingers = fetch.links_named(["l_gripper_finger_link", "r_gripper_finger_link"])
        palm = fetch.links_named(["gripper_link"])
        # a top-down Panda grasp, as Contact-GraspNet would give it: approach -z, closing y,
        # contact on the box's -y face, grasp centre 2.5 cm below the top
        b, a, width = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0]), 2 * half[1]
        contact = centre + [0, -half[1], half[2] - 0.025]
        T_world_panda = grasp_poses(contact[None], b[None], a[None], np.array([width]))

        def close_at(T_world_fetch: np.ndarray) -> tuple[float, float, float]:
            state = fetch.save()
            try:
                fetch.set_gripper_opening(0.05)
                ik = fetch.solve_ik(T_world_fetch, np.random.default_rng(0), apply=True)
                assert ik.success, ik
                fetch.set_gripper_opening(width / 2 + 0.01)
                assert not fetch.in_collision(box, 0.0)  # opened around it, touching nothing
                fetch.hold_position()
                opening = fetch.close_gripper(force_n=40.0)
                d_fingers = max(d for _, d in fetch.closest_points(box, 1.0, fingers))
                d_palm = min(d for _, d in fetch.closest_points(box, 1.0, palm))
                return opening, d_fingers, d_palm
            finally:
                fetch.restore(state)

        T_world_fetch = panda_to_fetch(T_world_panda)[0]
        opening, d_fingers, d_palm = close_at(T_world_fetch)
        assert opening == pytest.approx(width, abs=0.005)  # stopped by the box
        assert d_fingers < 1e-3  # both fingers touch it
        assert d_palm > 0.0  # the palm does not
        # control: 8 cm short along the approach the fingers close on air
        T_short = T_world_fetch.copy()
        T_short[:3, 3] -= 0.08 * T_world_fetch[:3, 0]
        assert close_at(T_short)[0] < 0.01
