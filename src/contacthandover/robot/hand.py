"""The receiver's hand as a kinematic tree: the Modular Prosthetic Limb (MPL) hand read from its
MJCF file (``mpl_hand/MPL.xml``), scaled, with forward kinematics in numpy (no simulator).

Frames: the **hand frame** is the MJCF ``forearm`` body's frame (the body PyBullet's
``loadMJCF`` returns as the base link), before the file's own placement of it in its world
(``pos="0 -0.35 0.2"``, 180 degrees about z), which `HandModel` drops: the caller poses the
hand frame. In the hand frame the fingers point along -y and curl toward -z (the palm side
faces -z); the thumb lies on +x. Every length is scaled by ``scale`` (a human-sized hand is
the file's at 1.0: palm-to-fingertip about 0.19 m).

Joint ranges come from the file's ``range`` attributes (PyBullet's MJCF import drops them,
so the simulator's controller takes them from here). The file's commented-out ``middle0``
joint does not exist; `HandModel.joint_names` lists the 22 hinges in file order.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from contacthandover.errors import AssetError, InputError

MJCF_RELATIVE = "mpl_hand/MPL.xml"
BASE_BODY = "forearm"


def _floats(text: str | None, n: int, default: tuple[float, ...]) -> np.ndarray:
    if text is None:
        return np.array(default, float)
    vals = np.array([float(x) for x in text.split()], float)
    if vals.shape != (n,):
        raise AssetError(f"MPL hand MJCF: expected {n} numbers, got {text!r}")
    return vals


def _quat_wxyz_to_R(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a (possibly unnormalised) MuJoCo quaternion (w, x, y, z)."""
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _axis_angle_R(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations by ``angle`` (...,) radians about the unit ``axis`` (3,)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    angle = np.asarray(angle, float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


@dataclass(frozen=True)
class HandLink:
    """One body of the hand: its parent's index (-1 for the base), its pose in the parent at
    joint angle 0 (``T_parent_link``, scaled), its hinge (``joint``: index into the model's
    joints, or -1 for a rigid body), and its collision mesh file (or None)."""

    name: str
    parent: int
    T_parent_link: np.ndarray
    joint: int
    mesh_file: Path | None


@dataclass(frozen=True)
class HandJoint:
    """A hinge: name, unit axis and position in its link frame (scaled), range (rad)."""

    name: str
    axis: np.ndarray
    pos_m: np.ndarray
    lower: float
    upper: float


@dataclass(frozen=True)
class HandModel:
    """The MPL hand's tree at ``scale``: links in file order (a parent before its children),
    the 22 hinges, and the sites (``sites``: name -> (link index, position in the link,
    scaled))."""

    links: tuple[HandLink, ...]
    joints: tuple[HandJoint, ...]
    sites: dict[str, tuple[int, np.ndarray]] = field(default_factory=dict)
    scale: float = 1.0
    mjcf_path: Path | None = None

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    def link_index(self, name: str) -> int:
        for i, link in enumerate(self.links):
            if link.name == name:
                return i
        raise InputError(f"the MPL hand has no link {name!r}")

    def joint_index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise InputError(
                f"the MPL hand has no joint {name!r}; joints: {', '.join(self.joint_names)}"
            ) from None

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Joint angles (..., J) clipped to the file's ranges."""
        return np.clip(np.asarray(q, float), self.lower, self.upper)

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """(..., L, 4, 4) link poses in the hand frame for joint angles (..., J) radians
        (not clipped: clip first with `clip` to stay in range)."""
        q = np.asarray(q, float)
        if q.shape[-1] != len(self.joints):
            raise InputError(f"hand joint angles need {len(self.joints)} values, got {q.shape}")
        batch = q.shape[:-1]
        out = np.empty((*batch, len(self.links), 4, 4))
        for i, link in enumerate(self.links):
            T = np.broadcast_to(link.T_parent_link, (*batch, 4, 4)).copy()
            if link.parent >= 0:
                T = out[..., link.parent, :, :] @ T
            if link.joint >= 0:
                j = self.joints[link.joint]
                R = _axis_angle_R(j.axis, q[..., link.joint])
                J = np.broadcast_to(np.eye(4), (*batch, 4, 4)).copy()
                J[..., :3, :3] = R
                J[..., :3, 3] = j.pos_m - np.einsum("...ij,j->...i", R, j.pos_m)
                T = T @ J
            out[..., i, :, :] = T
        return out

    def site_points(self, q: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
        """(..., len(names), 3) positions of the named sites in the hand frame."""
        T = self.forward_kinematics(q)
        pts = []
        for n in names:
            if n not in self.sites:
                raise InputError(f"the MPL hand has no site {n!r}")
            k, p = self.sites[n]
            pts.append(np.einsum("...ij,j->...i", T[..., k, :3, :3], p) + T[..., k, :3, 3])
        return np.stack(pts, axis=-2)


def _parse_body(
    elem: ET.Element,
    parent: int,
    scale: float,
    mesh_files: dict[str, Path],
    links: list[HandLink],
    joints: list[HandJoint],
    sites: dict,
    is_base: bool,
) -> None:
    T = np.eye(4)
    if not is_base:  # the base's own placement in the file's world is dropped (module doc)
        T[:3, 3] = scale * _floats(elem.get("pos"), 3, (0.0, 0.0, 0.0))
        if elem.get("quat") is not None:
            T[:3, :3] = _quat_wxyz_to_R(_floats(elem.get("quat"), 4, (1, 0, 0, 0)))
        elif elem.get("axisangle") is not None:
            aa = _floats(elem.get("axisangle"), 4, (0, 0, 1, 0))
            T[:3, :3] = _axis_angle_R(aa[:3], aa[3])
    hinges = [j for j in elem.findall("joint") if j.get("type", "hinge") == "hinge"]
    if len(hinges) > 1:
        raise AssetError(f"MPL hand MJCF: body {elem.get('name')} has {len(hinges)} hinges")
    jidx = -1
    if hinges:
        j = hinges[0]
        lo, hi = _floats(j.get("range"), 2, (-np.pi, np.pi))
        jidx = len(joints)
        joints.append(
            HandJoint(
                j.get("name"),
                _floats(j.get("axis"), 3, (0, 0, 1))
                / np.linalg.norm(_floats(j.get("axis"), 3, (0, 0, 1))),
                scale * _floats(j.get("pos"), 3, (0, 0, 0)),
                float(lo),
                float(hi),
            )
        )
    mesh = next((g.get("mesh") for g in elem.findall("geom") if g.get("type") == "mesh"), None)
    index = len(links)
    links.append(HandLink(elem.get("name"), parent, T, jidx, mesh_files.get(mesh)))
    for s in elem.findall("site"):
        sites[s.get("name")] = (index, scale * _floats(s.get("pos"), 3, (0, 0, 0)))
    for child in elem.findall("body"):
        _parse_body(child, index, scale, mesh_files, links, joints, sites, False)


@lru_cache(maxsize=8)
def load_hand_model(mjcf_path: str, scale: float = 1.0) -> HandModel:
    """The hand of ``mjcf_path`` (the MPL file) at ``scale``; one-line `AssetError` when the
    file is missing or not the MPL hand."""
    path = Path(mjcf_path)
    if not path.is_file():
        raise AssetError(f"MPL hand not found at {path}; run `contacthandover assets --download`")
    if not (np.isfinite(scale) and 0.2 <= scale <= 5.0):
        raise InputError(f"hand scale {scale} is outside 0.2..5")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise AssetError(f"MPL hand file {path} is not valid XML: {exc}") from None
    meshdir = root.find("compiler").get("meshdir", "") if root.find("compiler") is not None else ""
    mesh_files = {
        m.get("name"): path.parent / meshdir / m.get("file")
        for m in root.iter("mesh")
        if m.get("file")
    }
    base = next((b for b in root.iter("body") if b.get("name") == BASE_BODY), None)
    if base is None:
        raise AssetError(f"{path} has no body {BASE_BODY!r}: not the MPL hand")
    links: list[HandLink] = []
    joints: list[HandJoint] = []
    sites: dict = {}
    _parse_body(base, -1, float(scale), mesh_files, links, joints, sites, True)
    return HandModel(tuple(links), tuple(joints), sites, float(scale), path)
