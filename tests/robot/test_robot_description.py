"""The robot descriptions (`robot.robots`): the Fetch entry equals the values the simulator, the
gripper boxes and the grasp frames use; the Panda entry equals its URDF; bad records and
unknown names give one-line errors."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import trimesh

from contacthandover import assets
from contacthandover.errors import AssetError, InputError
from contacthandover.robot.description import (
    ArmDescription,
    BaseDescription,
    CameraDescription,
    GraspFrameDescription,
    GripperDescription,
    UrdfSource,
)
from contacthandover.robot.robots import FETCH, PANDA, ROBOTS, robot_description


def _need_assets():
    try:
        assets.assets_root()
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")


def _joints(path) -> dict[str, ET.Element]:
    return {j.get("name"): j for j in ET.parse(path).getroot().findall("joint")}


def test_fetch_entry_equals_the_simulator_constants():
    pytest.importorskip("pybullet")
    from contacthandover.sim import fetch as sim_fetch
    from contacthandover.sim.cameras import FETCH_HEAD_FOV_Y_DEG

    assert FETCH.arm.joints == sim_fetch.IK_JOINTS
    assert FETCH.arm.joints[0] == sim_fetch.TORSO_JOINT and FETCH.arm.prismatic[0]
    assert FETCH.arm.joints[1:] == sim_fetch.ARM_JOINTS and not any(FETCH.arm.prismatic[1:])
    assert FETCH.ee_link == sim_fetch.GRIPPER_LINK
    assert set(FETCH.gripper.finger_joints) == set(sim_fetch.FINGER_JOINTS)
    assert FETCH.gripper.finger_travel_m == (0.0, sim_fetch.FINGER_MAX_M)
    assert FETCH.home == (0.0, *sim_fetch.TUCKED_ARM)  # torso down, tucked: Fetch.__init__
    assert FETCH.camera.link == sim_fetch.HEAD_CAMERA_LINK
    assert (FETCH.camera.pan_joint, FETCH.camera.tilt_joint) == sim_fetch.HEAD_JOINTS
    assert FETCH.camera.fov_y_deg == FETCH_HEAD_FOV_Y_DEG


@pytest.mark.sim
def test_fetch_entry_equals_the_loaded_robot():
    """Limits as `sim.fetch.Fetch` reads them from PyBullet (continuous joints at +-pi), the
    fingers' effort, the links, and the home configuration the robot loads in."""
    pb = pytest.importorskip("pybullet")
    _need_assets()
    from contacthandover.sim.fetch import Fetch

    c = pb.connect(pb.DIRECT)
    try:
        fetch = Fetch(c, FETCH.urdf_path())
        np.testing.assert_array_equal(fetch.lower, FETCH.arm.lower)
        np.testing.assert_array_equal(fetch.upper, FETCH.arm.upper)
        for name in FETCH.gripper.finger_joints:
            assert fetch.max_force[name] == FETCH.gripper.finger_force_n
            assert fetch.limits[name] == FETCH.gripper.finger_travel_m
        np.testing.assert_allclose(fetch.joint_positions(FETCH.arm.joints), FETCH.home, atol=1e-12)
    finally:
        pb.disconnect(c)


def test_fetch_gripper_and_grasp_frame_equal_the_old_constants():
    """The numbers `robot.gripper` and `grasping.frames` were written with."""
    _need_assets()
    from contacthandover.grasping.frames import PANDA_DEPTH_M, R_PANDA_FETCH, T_panda_fetch
    from contacthandover.robot.gripper import FINGER_JOINTS, PALM_LINK, URDF_RELATIVE
    from contacthandover.robot.gripper import fetch_gripper_geometry as geometry

    assert URDF_RELATIVE == "fetch/robots/fetch_pybullet.urdf" == FETCH.urdf.relative_path
    assert PALM_LINK == "gripper_link" == FETCH.gripper.palm_link
    assert FINGER_JOINTS == ("r_gripper_finger_joint", "l_gripper_finger_joint")
    assert PANDA_DEPTH_M == 0.1034
    np.testing.assert_array_equal(R_PANDA_FETCH, [[0, 1, 0], [0, 0, 1], [1, 0, 0]])
    g = geometry()
    assert g.max_width_m == pytest.approx(FETCH.gripper.max_width_m, abs=1e-4)
    # the pads' middle: gripper_link origin 0.1034 - x_mid along the grasp's z
    lo, hi = g.pad_range_m()
    T = T_panda_fetch()
    assert T[2, 3] == pytest.approx(0.1034 - 0.5 * (lo + hi), abs=1e-15)
    np.testing.assert_array_equal(T[:2, 3], 0.0)


def _panda_finger_faces(width_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Collision-mesh vertices of the two Panda fingers in panda_hand at opening `width_m`,
    placed by the URDF's joints (origin, axis) and collision origins; no project code."""
    from scipy.spatial.transform import Rotation

    path = PANDA.urdf_path()
    root = ET.parse(path).getroot()
    links = {ln.get("name"): ln for ln in root.findall("link")}
    out = []
    for jname in PANDA.gripper.finger_joints:
        j = _joints(path)[jname]
        origin = np.array(j.find("origin").get("xyz").split(), float)
        axis = np.array(j.find("axis").get("xyz").split(), float)
        col = links[j.find("child").get("link")].find("collision")
        mesh = col.find("geometry/mesh").get("filename").replace("package://", "")
        v = trimesh.load(path.parent / mesh, force="mesh").vertices
        o = col.find("origin")
        if o is not None:
            R = Rotation.from_euler("xyz", np.array(o.get("rpy").split(), float)).as_matrix()
            v = v @ R.T + np.array(o.get("xyz").split(), float)
        out.append(v + origin + (width_m / 2) * axis)
    return out[0], out[1]


def test_panda_entry_equals_its_urdf():
    path = PANDA.urdf_path()
    assert path.name == "panda.urdf" and path.parent.name == "franka_panda"
    joints = _joints(path)
    for name, lo, hi in zip(PANDA.arm.joints, PANDA.arm.lower, PANDA.arm.upper, strict=True):
        sc, lim = joints[name].find("safety_controller"), joints[name].find("limit")
        assert (lo, hi) == (float(sc.get("soft_lower_limit")), float(sc.get("soft_upper_limit")))
        assert float(lim.get("lower")) < lo < hi < float(lim.get("upper"))  # inside the hard ones
    # the IK chain ends at the end-effector link, through link8 and the fixed hand joint
    child = {j.find("parent").get("link"): j for j in joints.values()}
    assert joints[PANDA.arm.joints[-1]].find("child").get("link") == "panda_link7"
    assert child["panda_link8"].find("child").get("link") == PANDA.ee_link
    for name, link, sign in zip(
        PANDA.gripper.finger_joints, PANDA.gripper.finger_links, (1, -1), strict=True
    ):
        j = joints[name]
        assert j.get("type") == "prismatic" and j.find("parent").get("link") == PANDA.ee_link
        assert j.find("child").get("link") == link
        np.testing.assert_array_equal(
            np.array(j.find("axis").get("xyz").split(), float), [0, sign, 0]
        )
        lim = j.find("limit")
        assert (float(lim.get("lower")), float(lim.get("upper"))) == PANDA.gripper.finger_travel_m
        assert float(lim.get("effort")) == PANDA.gripper.finger_force_n
    assert PANDA.arm.limit_margin(np.array(PANDA.home)).min() > 0.05
    assert PANDA.arm.limit_margin(np.array(PANDA.carry)).min() > 0.05


@pytest.mark.parametrize("width_m", [0.02, 0.05, 0.079])
def test_panda_grasp_contacts_land_on_its_finger_pads(width_m):
    """A Contact-GraspNet grasp (contact at (-w/2, 0, 0.1034) and its partner at +w/2 in the
    grasp frame) lies on the inner faces of the Panda fingers opened to w, at a height the
    pads cover: the hand is the network's gripper, so the transform is a pure rotation."""
    from contacthandover.robot.gripper import T_grasp_ee, gripper_geometry

    T = T_grasp_ee(PANDA)
    np.testing.assert_array_equal(T[:3, 3], 0.0)
    T_ee_grasp = np.linalg.inv(T)
    d = PANDA.grasp_frame.contact_depth_m
    c_ee = [(T_ee_grasp @ [s * width_m / 2, 0.0, d, 1.0])[:3] for s in (-1.0, 1.0)]
    fa, fb = _panda_finger_faces(width_m)
    for c in c_ee:
        finger = fa if c[1] > 0 else fb
        inner = finger[:, 1].min() if c[1] > 0 else finger[:, 1].max()
        assert abs(c[1]) == pytest.approx(width_m / 2)
        assert c[1] == pytest.approx(inner, abs=2e-4)  # on the inner face (mesh at +-0.1 mm)
        assert finger[:, 2].min() < c[2] < finger[:, 2].max()
        assert finger[:, 0].min() < c[0] < finger[:, 0].max()
    g = gripper_geometry(PANDA)
    assert g.max_width_m == pytest.approx(PANDA.gripper.max_width_m, abs=1e-4)
    np.testing.assert_array_equal(g.approach_axis, [0, 0, 1])
    np.testing.assert_array_equal(g.closing_axis, [0, 1, 0])


def test_panda_boxes_enclose_its_meshes_and_the_closing_volume_clears_the_palm():
    from contacthandover.robot.gripper import gripper_geometry, gripper_meshes_in_gripper

    g = gripper_geometry(PANDA)
    for w in (0.0, 0.04, 0.08):
        boxes = g.boxes_in_gripper(w)
        for box, mesh in zip(boxes, gripper_meshes_in_gripper(w, PANDA), strict=True):
            local = (mesh.vertices - box.T_frame_box[:3, 3]) @ box.T_frame_box[:3, :3]
            assert (np.abs(local) <= box.half_extents_m + 1e-9).all()
            np.testing.assert_allclose(np.abs(local).max(0), box.half_extents_m, atol=1e-9)
        vol = g.closing_box_in_gripper(w)
        palm_top = g.palm.T_frame_box[2, 3] + g.palm.half_extents_m[2]
        assert vol.T_frame_box[2, 3] - vol.half_extents_m[2] == pytest.approx(palm_top)
        assert vol.T_frame_box[2, 3] + vol.half_extents_m[2] == pytest.approx(g.pad_range_m()[1])


def test_registry_and_bad_records():
    assert set(ROBOTS) == {"fetch", "panda"} and robot_description("panda") is PANDA
    with pytest.raises(InputError, match="unknown robot 'ur5'; use one of fetch, panda"):
        robot_description("ur5")
    with pytest.raises(InputError, match="URDF source"):
        UrdfSource("web", "x.urdf")
    with pytest.raises(AssetError, match="pybullet_data has no"):
        UrdfSource("pybullet_data", "no/such.urdf").path()
    with pytest.raises(InputError, match="lower > upper"):
        ArmDescription(("a",), (1.0,), (0.0,), (False,))
    with pytest.raises(InputError, match="one lower and upper"):
        ArmDescription(("a", "b"), (0.0,), (1.0,), (False,))
    with pytest.raises(InputError, match="finger travel"):
        GripperDescription("p", ("a", "b"), ("la", "lb"), (0.05, 0.0), 0.1, 10.0)
    with pytest.raises(InputError, match="rotation"):
        GraspFrameDescription(((1.0, 0, 0), (0, 1.0, 0), (0, 0, -1.0)))
    with pytest.raises(InputError, match="base kind"):
        BaseDescription("hover")
    with pytest.raises(InputError, match="pedestal base needs"):
        BaseDescription("pedestal")
    with pytest.raises(InputError, match="head camera needs"):
        CameraDescription("head", 45.0)
    with pytest.raises(InputError, match="outside the joint limits"):
        dataclasses.replace(PANDA, home=(0.0,) * 7)  # joint 4 must stay below -0.0698
    with pytest.raises(InputError, match="7 arm joints"):
        dataclasses.replace(PANDA, carry=(0.0,) * 3)
    np.testing.assert_array_equal(PANDA.base.T_base_root()[:3, 3], [0, 0, 0.60])
    np.testing.assert_array_equal(FETCH.base.T_base_root(), np.eye(4))
