"""A robot's parallel gripper as oriented boxes in its palm link frame, for ray and volume
tests, and the transform from a Contact-GraspNet grasp to the robot's end-effector.

Which links and joints make the gripper comes from the robot's description
(`robot.robots`: the palm link and the two finger joints); the boxes come from the URDF's
collision meshes (`gripper_geometry(robot)`). The default robot is the Fetch.

For the Fetch, geometry comes from the robot's own files: the collision meshes
``gripper_link.STL`` (the palm) and ``l/r_gripper_finger_link.STL``, placed by the finger
joints and collision origins of ``fetch/robots/fetch_pybullet.urdf``. Frame facts read from that
URDF (and checked in the tests):

- **x** is the approach axis: the palm lies at x < 0 (its mesh spans x in [-0.154, -0.032] m),
  the fingers span x in [-0.029, 0.031] m, so the fingertips point along +x;
- **y** is the closing axis: ``r_gripper_finger_joint`` slides along +y, ``l_gripper_finger_joint``
  along -y (each 0 to 0.05 m), symmetric about y = 0;
- **z** completes the right-handed frame (the fingers are 0.026 m thick along z).

The ``gripper_link`` origin lies between the fingers, on the closing axis. Each part is the
axis-aligned bounding box of its collision mesh in its own link frame (the palm mesh is convex
and fills 90 % of its box, each finger 99 %). The closing volume is the box between the inner
finger faces over the fingers' x and z extents.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from contacthandover.errors import AssetError, InputError
from contacthandover.robot.boxes import OrientedBox
from contacthandover.robot.description import RobotDescription
from contacthandover.robot.robots import FETCH
from contacthandover.transforms import apply

# the Fetch's, kept for the callers that name them
URDF_RELATIVE = FETCH.urdf.relative_path
PALM_LINK = FETCH.gripper.palm_link
FINGER_JOINTS = FETCH.gripper.finger_joints
PART_NAMES = ("palm", "r_finger", "l_finger")  # palm, the finger opening along +closing, the other


@dataclass(frozen=True)
class FingerSpec:
    """One prismatic finger: its box in the finger link frame, where the link sits on the palm at
    joint position 0 (``origin_m``, gripper_link frame), and the unit joint axis (gripper_link)."""

    box_link: OrientedBox
    origin_m: np.ndarray
    axis: np.ndarray
    lower_m: float
    upper_m: float


@dataclass(frozen=True)
class GripperGeometry:
    """Palm box (palm link frame, e.g. the Fetch's gripper_link) and the two fingers, from the
    URDF and collision meshes (`gripper_geometry`)."""

    palm: OrientedBox
    fingers: tuple[FingerSpec, FingerSpec]  # (right, left)

    @property
    def approach_axis(self) -> np.ndarray:
        """The gripper_link axis (signed unit basis vector) closest to the direction from the
        palm box centre to the finger box centres (derived, not assumed)."""
        finger_c = np.mean([f.origin_m + f.box_link.T_frame_box[:3, 3] for f in self.fingers], 0)
        v = finger_c - self.palm.T_frame_box[:3, 3]
        k = int(np.argmax(np.abs(v)))
        out = np.zeros(3)
        out[k] = np.sign(v[k])
        return out

    @property
    def closing_axis(self) -> np.ndarray:
        """Unit vector (gripper_link) along which the right finger opens."""
        return self.fingers[0].axis.copy()

    def finger_position_for_width(self, width_m: np.ndarray) -> np.ndarray:
        """Joint position (m, each finger) giving an inner-face gap of `width_m`, clamped to the
        joint limits. (M,) -> (M,)."""
        width_m = np.asarray(width_m, dtype=float)
        gap0 = self.inner_gap_m(np.zeros(1))[0]
        q = 0.5 * (width_m - gap0)
        return np.clip(q, self.fingers[0].lower_m, self.fingers[0].upper_m)

    def inner_gap_m(self, q_m: np.ndarray) -> np.ndarray:
        """Distance (m) between the inner finger faces at joint position `q_m` (M,)."""
        q_m = np.asarray(q_m, dtype=float)
        faces = []
        for f in self.fingers:
            c = f.origin_m + f.box_link.T_frame_box[:3, 3]
            half = np.abs(f.box_link.T_frame_box[:3, :3] @ f.box_link.half_extents_m)
            # inner face: the box side facing the centre, along the finger's own axis
            faces.append(np.dot(c, f.axis) - np.dot(half, np.abs(f.axis)))
        return faces[0] + faces[1] + 2.0 * q_m

    @property
    def max_width_m(self) -> float:
        return float(self.inner_gap_m(np.array([self.fingers[0].upper_m]))[0])

    def boxes_in_gripper(self, width_m: float) -> list[OrientedBox]:
        """Palm, right and left finger boxes in the gripper_link frame at opening `width_m`."""
        T, half = self.box_frames(np.array([width_m]))
        return [OrientedBox(T[0, b], half[b]) for b in range(len(PART_NAMES))]

    def box_frames(self, widths_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``T_gripper_box`` (M, 3, 4, 4) and half extents (3, 3) of the palm, right and left
        finger boxes (order `PART_NAMES`) at openings `widths_m` (M,) metres: the palm fixed,
        each finger box moved along its axis by the finger position of that width."""
        q = self.finger_position_for_width(np.asarray(widths_m, float).reshape(-1))
        T = np.empty((len(q), 1 + len(self.fingers), 4, 4))
        T[:, 0] = self.palm.T_frame_box
        for k, f in enumerate(self.fingers, start=1):
            T[:, k] = f.box_link.T_frame_box
            T[:, k, :3, 3] = (f.box_link.T_frame_box[:3, 3] + f.origin_m) + q[:, None] * f.axis
        half = np.stack(
            [self.palm.half_extents_m] + [f.box_link.half_extents_m for f in self.fingers]
        )
        return T, np.asarray(half, float)

    def closing_box_in_gripper(self, width_m: float) -> OrientedBox:
        """The box between the inner finger faces (gripper_link frame) at opening `width_m`."""
        q = float(self.finger_position_for_width(np.array([width_m]))[0])
        gap = float(self.inner_gap_m(np.array([q]))[0])
        fr = self.boxes_in_gripper(width_m)[1]
        c = fr.T_frame_box[:3, 3].copy()
        c = c - np.dot(c, self.closing_axis) * self.closing_axis  # centre on the closing axis
        half = fr.half_extents_m.copy()
        k = int(np.argmax(np.abs(fr.T_frame_box[:3, :3].T @ self.closing_axis)))
        half[k] = 0.5 * max(gap, 0.0)
        # a palm reaching past the fingers' back edge (the Panda hand's finger guides) is cut
        # off: the volume starts at the palm's front face along the approach
        a = self.approach_axis
        palm_front = float(
            np.dot(self.palm.T_frame_box[:3, 3], a)
            + np.abs(self.palm.T_frame_box[:3, :3] @ self.palm.half_extents_m) @ np.abs(a)
        )
        j = int(np.argmax(np.abs(fr.T_frame_box[:3, :3].T @ a)))
        back = float(np.dot(c, a) - half[j])
        if palm_front > back:
            cut = min(palm_front - back, 2.0 * half[j])
            half[j] -= 0.5 * cut
            c = c + 0.5 * cut * a
        T = fr.T_frame_box.copy()
        T[:3, 3] = c
        return OrientedBox(T, half)

    def pad_range_m(self) -> tuple[float, float]:
        """(back, tip) of the finger pads along the approach axis (m, palm link frame): the
        span both finger boxes cover."""
        a = self.approach_axis
        spans = []
        for f in self.fingers:
            c = float(np.dot(f.origin_m + f.box_link.T_frame_box[:3, 3], a))
            h = float(
                np.abs(f.box_link.T_frame_box[:3, :3] @ f.box_link.half_extents_m) @ np.abs(a)
            )
            spans.append((c - h, c + h))
        return max(s[0] for s in spans), min(s[1] for s in spans)


FetchGripperGeometry = GripperGeometry  # the name its first callers use


def _floats(text: str | None, n: int = 3) -> np.ndarray:
    if text is None:
        return np.zeros(n)
    return np.array([float(v) for v in text.split()])


def _origin_T(elem: ET.Element | None) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    if elem is None:
        return T
    T[:3, 3] = _floats(elem.get("xyz"))
    T[:3, :3] = Rotation.from_euler("xyz", _floats(elem.get("rpy"))).as_matrix()
    return T


def _collision_vertices(link: ET.Element, urdf_dir) -> np.ndarray:
    """(N, 3) points spanning a link's collision geometry in its own frame: a mesh's vertices
    or a box's, cylinder's (axis z) or sphere's bounding corners."""
    import trimesh

    col = link.find("collision")
    geom = col.find("geometry") if col is not None else None
    if geom is None or len(geom) == 0:
        raise AssetError(f"link {link.get('name')} has no collision geometry")
    shape = geom[0]
    if shape.tag == "mesh":
        path = (urdf_dir / _mesh_file(shape.get("filename"))).resolve()
        if not path.is_file():
            raise AssetError(f"asset missing: {path} (collision mesh of {link.get('name')})")
        scale = _floats(shape.get("scale")) if shape.get("scale") else np.ones(3)
        return np.asarray(trimesh.load(path, force="mesh").vertices, float) * scale
    if shape.tag == "box":
        half = 0.5 * _floats(shape.get("size"))
    elif shape.tag == "cylinder":
        r = float(shape.get("radius"))
        half = np.array([r, r, 0.5 * float(shape.get("length"))])
    elif shape.tag == "sphere":
        half = np.full(3, float(shape.get("radius")))
    else:
        raise AssetError(f"link {link.get('name')}: collision <{shape.tag}> is not supported")
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return corners * half


def _mesh_box(link: ET.Element, urdf_dir) -> OrientedBox:
    """AABB of a link's collision geometry, in the link frame (collision origin applied)."""
    col = link.find("collision")
    T_link_col = _origin_T(col.find("origin") if col is not None else None)
    v = np.asarray(apply(T_link_col, _collision_vertices(link, urdf_dir)), dtype=float)
    lo, hi = v.min(0), v.max(0)
    T = np.eye(4)
    T[:3, 3] = 0.5 * (lo + hi)
    return OrientedBox(T, np.asarray(0.5 * (hi - lo), dtype=float))


def _mesh_file(filename: str) -> str:
    """A URDF mesh filename relative to the URDF's folder (``package://`` dropped)."""
    return filename[len("package://") :] if filename.startswith("package://") else filename


@lru_cache(maxsize=4)
def gripper_geometry(
    robot: RobotDescription = FETCH, urdf_path: str | None = None
) -> GripperGeometry:
    """Parse the robot's URDF (default: its description's, `RobotDescription.urdf_path`) and
    fit boxes to its gripper's collision meshes (palm link and the two finger joints of
    `RobotDescription.gripper`). Cached."""
    from pathlib import Path

    path = Path(urdf_path) if urdf_path else robot.urdf_path()
    palm_link, finger_joints = robot.gripper.palm_link, robot.gripper.finger_joints
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise AssetError(f"unreadable URDF {path}: {exc}") from exc
    links = {ln.get("name"): ln for ln in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    if palm_link not in links:
        raise AssetError(f"{path}: no link {palm_link}; is this the {robot.name} URDF?")
    palm = _mesh_box(links[palm_link], path.parent)
    fingers = []
    for name in finger_joints:
        j = joints.get(name)
        if j is None or j.find("parent").get("link") != palm_link:
            raise AssetError(f"{path}: joint {name} missing or not attached to {palm_link}")
        T_palm_link = _origin_T(j.find("origin"))
        if not np.allclose(T_palm_link[:3, :3], np.eye(3)):
            raise AssetError(f"{path}: joint {name} has a rotated origin, not supported")
        axis = _floats(j.find("axis").get("xyz"))
        axis = axis / np.linalg.norm(axis)
        lim = j.find("limit")
        box = _mesh_box(links[j.find("child").get("link")], path.parent)
        fingers.append(
            FingerSpec(
                box, T_palm_link[:3, 3], axis, float(lim.get("lower")), float(lim.get("upper"))
            )
        )
    return GripperGeometry(palm, (fingers[0], fingers[1]))


@lru_cache(maxsize=2)  # its own cache: hashing the description costs 10 us a call
def fetch_gripper_geometry(urdf_path: str | None = None) -> GripperGeometry:
    """`gripper_geometry` of the Fetch (default: the asset ``fetch/robots/fetch_pybullet.urdf``)."""
    return gripper_geometry(FETCH, urdf_path)


def robot_gripper_geometry(robot_name: str | None) -> GripperGeometry:
    """The gripper boxes of the robot called `robot_name` (a record's ``robot``; None, as in
    records written before robots were recorded: the Fetch's)."""
    from contacthandover.robot.robots import robot_description

    if robot_name is None or robot_name == FETCH.name:
        return fetch_gripper_geometry()
    return gripper_geometry(robot_description(robot_name))


def T_grasp_ee(
    robot: RobotDescription = FETCH,
    pad_fraction: float | None = None,
    geometry: GripperGeometry | None = None,
) -> np.ndarray:
    """4x4 pose of the robot's end-effector link in a Contact-GraspNet grasp frame.

    Rotation: the description's ``R_grasp_ee``. Translation: with a pad fraction (the
    argument, else the description's), the grasp's contact point (``contact_depth_m`` along
    its z) lands at that fraction of the finger pads along the approach (0 = back edge,
    1 = tips; the pads from the gripper boxes, `GripperGeometry.pad_range_m`); with none, the
    end-effector origin is the grasp origin."""
    frame = robot.grasp_frame
    fraction = frame.pad_fraction if pad_fraction is None else pad_fraction
    T = np.eye(4)
    T[:3, :3] = frame.R_grasp_ee_array
    if fraction is None:
        return T
    if not 0.0 <= fraction <= 1.0:
        raise InputError(f"pad_fraction must lie in [0, 1], got {fraction}")
    g = geometry or gripper_geometry(robot)
    lo, hi = g.pad_range_m()
    contact_along_ee = lo + fraction * (hi - lo)
    # ee origin = contact point - contact_along_ee along the approach (in grasp coordinates)
    a_grasp = T[:3, :3] @ g.approach_axis
    T[:3, 3] = frame.contact_depth_m * np.array([0.0, 0.0, 1.0]) - contact_along_ee * a_grasp
    return T


@dataclass(frozen=True)
class PosedBoxes:
    """B boxes for each of M grasps, world frame: ``R_world_box`` (M, B, 3, 3), ``centre_world``
    (M, B, 3) metres, ``half_extents_m`` (M, B, 3)."""

    R_world_box: np.ndarray
    centre_world: np.ndarray
    half_extents_m: np.ndarray

    def world_boxes(self, m: int = 0) -> list[OrientedBox]:
        """Grasp `m`'s boxes, posed in the world."""
        out = []
        for b in range(self.R_world_box.shape[1]):
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = self.R_world_box[m, b], self.centre_world[m, b]
            out.append(OrientedBox(T, self.half_extents_m[m, b].copy()))
        return out

    def surface_points(self, m: int = 0, per_edge: int = 6) -> np.ndarray:
        """(B * 6 * per_edge^2, 3) points on the faces of grasp `m`'s boxes, world metres."""
        t = np.linspace(-1.0, 1.0, per_edge)
        a, b = np.meshgrid(t, t, indexing="ij")
        a, b = a.ravel(), b.ravel()
        faces = []
        for axis in range(3):
            u, v = [k for k in range(3) if k != axis]
            for sign in (-1.0, 1.0):
                f = np.zeros((a.size, 3))
                f[:, axis], f[:, u], f[:, v] = sign, a, b
                faces.append(f)
        unit = np.concatenate(faces)  # on the surface of the cube [-1, 1]^3
        pts = [
            (unit * self.half_extents_m[m, k]) @ self.R_world_box[m, k].T + self.centre_world[m, k]
            for k in range(self.R_world_box.shape[1])
        ]
        return np.concatenate(pts)


def _check_poses(T_world_gripper: np.ndarray, widths_m: np.ndarray) -> tuple[np.ndarray, ...]:
    """(poses (M, 4, 4), widths (M,) metres clipped below at 0). A width below zero is a
    reading, not a mistake: a grasp net's width regressed below zero (Contact-GraspNet clips
    its widths to the gripper's range) or a closed finger pushed a hair past its joint
    limit under contact; both mean a closed gripper. The upper end is clamped to the finger
    range where the boxes are built. Shapes that do not match, NaN or inf: `InputError`."""
    T = np.asarray(T_world_gripper, dtype=float)
    w = np.asarray(widths_m, dtype=float).reshape(-1)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or T.shape[0] != w.shape[0]:
        raise InputError(
            f"poses must be (M, 4, 4) with M widths; got {T.shape} and {w.shape} widths"
        )
    if not (np.isfinite(T).all() and np.isfinite(w).all()):
        raise InputError("grasp poses or widths contain NaN/inf; drop those grasps first")
    return T, np.maximum(w, 0.0)


def _pose_boxes(T: np.ndarray, T_box: np.ndarray, half: np.ndarray) -> PosedBoxes:
    """Boxes ``T_box`` (M, B, 4, 4, gripper frame) with half extents (M, B, 3) posed by the
    grasps ``T`` (M, 4, 4, world)."""
    T_world_box = np.einsum("mij,mbjk->mbik", T, T_box)
    return PosedBoxes(T_world_box[..., :3, :3], T_world_box[..., :3, 3], half)


def pose_gripper_boxes(
    T_world_gripper: np.ndarray, widths_m: np.ndarray, geometry: GripperGeometry | None = None
) -> PosedBoxes:
    """Palm + two finger boxes (B = 3, order `PART_NAMES`) for M Fetch gripper poses
    ``T_world_gripper`` (M, 4, 4, gripper_link in world) opened to ``widths_m`` (M,) metres
    (clamped to the finger range)."""
    T, w = _check_poses(T_world_gripper, widths_m)
    g = geometry or fetch_gripper_geometry()
    T_box, half = g.box_frames(w)
    return _pose_boxes(T, T_box, np.array(np.broadcast_to(half, (len(w), *half.shape))))


def pose_closing_volumes(
    T_world_gripper: np.ndarray, widths_m: np.ndarray, geometry: GripperGeometry | None = None
) -> PosedBoxes:
    """The between-the-fingers box (B = 1) for M gripper poses and widths, world frame."""
    T, w = _check_poses(T_world_gripper, widths_m)
    g = geometry or fetch_gripper_geometry()
    boxes = [g.closing_box_in_gripper(float(wi)) for wi in w]
    T_box = np.array([b.T_frame_box for b in boxes]).reshape(len(w), 1, 4, 4)
    half = np.array([b.half_extents_m for b in boxes]).reshape(len(w), 1, 3)
    return _pose_boxes(T, T_box, half)


def points_in_boxes(points_world: np.ndarray, boxes: PosedBoxes) -> np.ndarray:
    """(M, N) bool: point n lies inside (or on) any of grasp m's boxes."""
    p = np.asarray(points_world, dtype=float).reshape(-1, 3)
    d = p[None, None] - boxes.centre_world[:, :, None, :]  # (M, B, N, 3)
    local = np.einsum("mbji,mbnj->mbni", boxes.R_world_box, d)
    inside = (np.abs(local) <= boxes.half_extents_m[:, :, None, :] + 1e-12).all(-1)
    return inside.any(1)


def gripper_meshes_in_gripper(width_m: float, robot: RobotDescription = FETCH):
    """The actual collision meshes (trimesh) of palm and fingers in the palm link frame at
    opening `width_m`, for pictures and for checking the boxes."""
    import trimesh

    g = gripper_geometry(robot)
    path = robot.urdf_path()
    root = ET.parse(path).getroot()
    links = {ln.get("name"): ln for ln in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    q = float(g.finger_position_for_width(np.array([width_m]))[0])
    out = []
    palm = robot.gripper.palm_link
    names = [palm] + [joints[j].find("child").get("link") for j in robot.gripper.finger_joints]
    for i, name in enumerate(names):
        col = links[name].find("collision")
        mesh_file = _mesh_file(col.find("geometry/mesh").get("filename"))
        mesh = trimesh.load(path.parent / mesh_file, force="mesh")
        T = _origin_T(col.find("origin"))
        if i > 0:
            f = g.fingers[i - 1]
            T[:3, 3] += f.origin_m + q * f.axis
        out.append(mesh.copy().apply_transform(T))
    return out


def rays_hit_boxes(
    origins_world: np.ndarray,
    directions_world: np.ndarray,
    boxes: PosedBoxes,
    max_distance_m: float = np.inf,
    chunk_pairs: int = 120_000,
) -> np.ndarray:
    """(M, N) bool: the ray from origin n along direction n hits any box of grasp m within
    ``max_distance_m`` metres (directions are normalised here; an infinite limit means 1 km).

    Slab test in each box's frame. A ray starting inside a box counts as a hit (the point is
    covered). A direction component below 1e-12 is replaced by +-1e-12, so a ray parallel to a
    slab outside it meets that slab only beyond 1 km for any gap over 1 nm, i.e. never. Work is
    chunked over grasps so that M_chunk * B * N stays near `chunk_pairs`.
    """
    o = np.asarray(origins_world, dtype=float).reshape(-1, 3)
    d = np.asarray(directions_world, dtype=float).reshape(-1, 3)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    M, B = boxes.centre_world.shape[:2]
    N = o.shape[0]
    out = np.zeros((M, N), dtype=bool)
    if M == 0 or N == 0:
        return out
    t_max = min(float(max_distance_m), 1e3)
    # The boxes of one grasp usually share its rotation (the Fetch parts are axis-aligned in
    # gripper_link): then origins and directions are rotated once per grasp, not per box.
    shared = np.allclose(boxes.R_world_box, boxes.R_world_box[:, :1], atol=1e-12)
    groups = 1 if shared else B
    R_all = boxes.R_world_box[:, :groups].reshape(M * groups, 3, 3)
    c_loc = np.einsum("mbji,mbj->mbi", boxes.R_world_box, boxes.centre_world)  # R^T c
    h = boxes.half_extents_m
    step = max(1, chunk_pairs // max(1, B * N))
    for s in range(0, M, step):
        e = min(M, s + step)
        R = R_all[s * groups : e * groups]  # (K, 3, 3)
        o_rot = np.matmul(o[None], R).reshape(e - s, groups, N, 3)  # R^T o
        inv = 1.0 / _nonzero(np.matmul(d[None], R)).reshape(e - s, groups, N, 3)
        abs_inv = np.abs(inv)
        hit = np.zeros((e - s, N), dtype=bool)
        for b in range(B):
            g = 0 if shared else b
            mid = (c_loc[s:e, b, None, :] - o_rot[:, g]) * inv[:, g]  # slab mid-plane crossing
            half = h[s:e, b, None, :] * abs_inv[:, g]
            t_enter = (mid - half).max(-1)  # (m, N)
            t_exit = (mid + half).min(-1)
            hit |= (t_enter <= t_exit) & (t_exit >= 0.0) & (t_enter <= t_max)
        out[s:e] = hit
    return out


def _nonzero(x: np.ndarray, tiny: float = 1e-12) -> np.ndarray:
    return np.where(np.abs(x) < tiny, np.copysign(tiny, x), x)
