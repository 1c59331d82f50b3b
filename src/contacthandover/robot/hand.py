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
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from contacthandover import kernels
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


def _axis_terms(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The skew matrix K (3, 3) of the unit ``axis`` (3,) and K @ K: a hinge's constant
    terms of `_rotation`."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return K, K @ K


def _rotation(K: np.ndarray, KK: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) Rodrigues rotations by ``angle`` (...,) radians about the axis of the skew
    matrix ``K`` (``KK`` = K @ K, `_axis_terms`)."""
    angle = np.asarray(angle, float)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * KK


def _axis_angle_R(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations by ``angle`` (...,) radians about the unit ``axis`` (3,)."""
    return _rotation(*_axis_terms(axis), angle)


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

    @cached_property
    def _fk_terms(self) -> tuple:
        """Per link, what `forward_kinematics` needs besides the angles: (parent, joint
        index, T_parent_link, and for a hinge its skew matrix K of the unit axis, K @ K and
        its position), the terms of `_axis_angle_R` computed once."""
        terms = []
        for link in self.links:
            hinge = None
            if link.joint >= 0:
                j = self.joints[link.joint]
                hinge = (*_axis_terms(j.axis), np.asarray(j.pos_m, float))
            terms.append((link.parent, link.joint, np.asarray(link.T_parent_link, float), hinge))
        return tuple(terms)

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """(..., L, 4, 4) link poses in the hand frame for joint angles (..., J) radians
        (not clipped: clip first with `clip` to stay in range). Each hinge turns by
        `_axis_angle_R`'s rotation about its position."""
        q = np.asarray(q, float)
        if q.shape[-1] != len(self.joints):
            raise InputError(f"hand joint angles need {len(self.joints)} values, got {q.shape}")
        batch = q.shape[:-1]
        out = np.empty((*batch, len(self.links), 4, 4))
        J = np.zeros((*batch, 4, 4))
        J[..., 3, 3] = 1.0
        for i, (parent, joint, T_parent_link, hinge) in enumerate(self._fk_terms):
            if parent >= 0:
                T = out[..., parent, :, :] @ T_parent_link
            else:
                T = np.broadcast_to(T_parent_link, (*batch, 4, 4)).copy()
            if hinge is not None:
                K, KK, pos = hinge
                R = _rotation(K, KK, q[..., joint])
                J[..., :3, :3] = R
                J[..., :3, 3] = pos - np.einsum("...ij,j->...i", R, pos)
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


# ---------------------------------------------------------------------------------------------
# Surface samples, closing synergies, palm frame and hand length (pure numpy + trimesh).
#
# Everything below is derived from the model (its meshes, joint ranges and sites), not from
# numbers typed in: the closed poses are fractions of the joint ranges, the thumb's opposition
# angle and the pinch pose come from searches over forward kinematics. Joint angles are
# scale-free, so the synergies are computed once per MJCF file; lengths scale with the model.
# ---------------------------------------------------------------------------------------------

GRASP_KINDS = ("wrap", "pinch", "hook")
CHAIN_NAMES = ("thumb", "index", "middle", "ring", "pinky")
WRIST_FLEX_JOINT = "wrist_FLEX"
FINGERTIP_LINK = "middle3"
PALM_LINK = "palm"


@dataclass(frozen=True)
class HandSurface:
    """Sample points of the hand's collision meshes, each in its own link's frame.

    ``points_link`` (N, 3) float metres (scaled by the model's ``scale``), ``normals_link``
    (N, 3) unit outward normals (link frame), ``link`` (N,) int: the index into
    ``HandModel.links`` of each point's link. Points of one link are contiguous, links in
    model order. Read-only arrays (cached and shared)."""

    points_link: np.ndarray
    normals_link: np.ndarray
    link: np.ndarray

    def __len__(self) -> int:
        return len(self.link)


def _farthest_points(points: np.ndarray, n: int) -> np.ndarray:
    """Indices of ``n`` of the (M, 3) points picked by farthest-point selection (deterministic:
    starts from the point farthest from the centroid; `kernels.farthest_points`)."""
    points = np.ascontiguousarray(points, float)
    return kernels.farthest_points(points, points.mean(0), min(n, len(points)))


# farthest-point selection picks each link's samples among at most this many random ones
_MAX_CANDIDATES = 8192


@lru_cache(maxsize=16)
def _unit_surface(mesh_files: tuple, per_link: int) -> HandSurface:
    """`hand_surface_points` of the meshes at scale 1 (the selection does not depend on the
    scale, so every receiver's hand shares it)."""
    import trimesh

    meshes = {i: trimesh.load(f, force="mesh") for i, f in enumerate(mesh_files) if f is not None}
    if not meshes:
        raise AssetError("the MPL hand model has no link meshes to sample")
    ref_area = float(np.median([m.area for m in meshes.values()]))
    pts, nrm, idx = [], [], []
    for i, mesh in meshes.items():
        n = max(per_link // 2, int(round(per_link * mesh.area / ref_area)))
        dense, face = trimesh.sample.sample_surface(mesh, min(40 * n, _MAX_CANDIDATES), seed=i)
        keep = _farthest_points(np.asarray(dense), n)
        pts.append(np.asarray(dense)[keep])
        nrm.append(np.asarray(mesh.face_normals)[face[keep]])
        idx.append(np.full(len(keep), i, dtype=np.int64))
    return HandSurface(np.concatenate(pts), np.concatenate(nrm), np.concatenate(idx))


@lru_cache(maxsize=16)
def _surface_cached(mesh_files: tuple, scale: float, per_link: int) -> HandSurface:
    unit = _unit_surface(mesh_files, per_link)
    out = HandSurface(scale * unit.points_link, unit.normals_link.copy(), unit.link.copy())
    for a in (out.points_link, out.normals_link, out.link):
        a.setflags(write=False)
    return out


def hand_surface_points(model: HandModel, per_link: int = 24) -> HandSurface:
    """Evenly spread sample points of every link's collision mesh (the meshes the MJCF file
    names, vertices multiplied by ``model.scale``), in each link's own frame; cached per
    (mesh files, scale, per_link). ``per_link`` is the count on a link of median mesh area (a
    finger phalanx); other links get a count proportional to their area (the palm about 8x),
    at least ``per_link // 2``. Deterministic (seeded sampling, farthest-point selection)."""
    if per_link < 2:
        raise InputError(f"per_link must be >= 2, got {per_link}")
    files = tuple(str(link.mesh_file) if link.mesh_file else None for link in model.links)
    return _surface_cached(files, float(model.scale), int(per_link))


def points_at(
    model: HandModel, q: np.ndarray, surface: HandSurface | None = None, per_link: int = 24
) -> np.ndarray:
    """(..., N, 3) float metres: the surface samples (`hand_surface_points`) in the hand frame
    at joint angles ``q`` (..., 22) radians."""
    s = surface if surface is not None else hand_surface_points(model, per_link)
    T = model.forward_kinematics(q)[..., s.link, :, :]  # (..., N, 4, 4)
    return np.einsum("...nij,nj->...ni", T[..., :3, :3], s.points_link) + T[..., :3, 3]


def joint_chains(model: HandModel) -> np.ndarray:
    """(J,) int: the chain of each joint, an index into `CHAIN_NAMES` (by the joint name's
    prefix, ``thumb_`` ...), or -1 for the wrist joints."""
    out = np.full(len(model.joints), -1, dtype=np.int64)
    for j, name in enumerate(model.joint_names):
        prefix = name.split("_")[0]
        if prefix in CHAIN_NAMES:
            out[j] = CHAIN_NAMES.index(prefix)
    return out


def posture_joints(model: HandModel) -> np.ndarray:
    """(J,) bool: the hinges that set the hand's posture rather than close it (the wrist's
    and the fingers' abduction): an approaching hand holds them at their closing angles and
    closes only the others (flexion)."""
    return np.array([n.endswith("_ABD") or n.startswith("wrist") for n in model.joint_names])


def link_chains(model: HandModel) -> np.ndarray:
    """(L,) int: the chain moving each link (that of the nearest hinge on its path to the
    base), or -1 for links that move only with the wrist (forearm, wrist, palm, middle0)."""
    jc = joint_chains(model)
    out = np.full(len(model.links), -1, dtype=np.int64)
    for i, link in enumerate(model.links):
        if link.joint >= 0 and jc[link.joint] >= 0:
            out[i] = jc[link.joint]
        elif link.parent >= 0:
            out[i] = out[link.parent]
    return out


@dataclass(frozen=True)
class GraspSynergy:
    """One closing synergy: joint angles (22,) radians at closure 0 (``q_open``) and 1
    (``q_closed``), both within the joint ranges. Joint j moves linearly from open to closed
    while the closure t runs from ``t_start[j]`` to ``t_end[j]`` (22,) and rests outside that
    window (all of [0, 1] unless the kind stages its joints)."""

    kind: str
    q_open: np.ndarray
    q_closed: np.ndarray
    t_start: np.ndarray
    t_end: np.ndarray

    def q_at(self, t_joint: np.ndarray) -> np.ndarray:
        """(..., 22) joint angles at per-joint closures ``t_joint`` (..., 22) (or (..., 1))."""
        w = np.clip((np.asarray(t_joint, float) - self.t_start) / (self.t_end - self.t_start), 0, 1)
        return self.q_open + w * (self.q_closed - self.q_open)


def _q_of(model: HandModel, values: dict[str, float]) -> np.ndarray:
    q = np.zeros(len(model.joints))
    for name, v in values.items():
        q[model.joint_index(name)] = v
    return model.clip(q)


def _thumb_opposition(model: HandModel) -> float:
    """The thumb_ABD angle (rad) that points the straight thumb most squarely out of the palm
    (along the palm normal): a grid over its range, forward kinematics of the thumb tip."""
    j = model.joint_index("thumb_ABD")
    grid = np.linspace(model.lower[j], model.upper[j], 105)
    q = np.zeros((len(grid), len(model.joints)))
    q[:, j] = grid
    tip = model.site_points(q, ("thumb_distal",))[:, 0]
    base = model.forward_kinematics(q)[:, model.link_index("thumb0"), :3, 3]
    d = (tip - base) / np.linalg.norm(tip - base, axis=1, keepdims=True)
    n = palm_frame(model).normal_hand
    return float(grid[int(np.argmax(d @ n))])


PINCH_GAP_M = 0.004  # pads closer than this (at scale 1) count as meeting
WRAP_STAGES = ((0.0, 0.6), (0.4, 1.0))  # wrap: MCP and ABD lead, PIP and DIP follow
PINCH_OPEN_FRACTION = 0.6  # the pinch opens from 60 % of the way flat -> pinch (7.7 cm apart)


def _pinch_grid(model: HandModel, base: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, ...]:
    """Poses for the (M, 4) pinch parameters ``x`` = (index/middle MCP fraction, their PIP/DIP
    fraction, thumb ABD angle, thumb flexion fraction) on top of ``base`` (22,): joint angles
    (M, 22), the pad gap (M,) and the meeting point's depth in front of the palm (M,)."""
    hi = model.upper
    ja = model.joint_index("thumb_ABD")
    q = np.broadcast_to(base, (len(x), len(base))).copy()
    for c in ("index", "middle"):
        mcp, pip, dip = (model.joint_index(f"{c}_{k}") for k in ("MCP", "PIP", "DIP"))
        q[:, mcp] = x[:, 0] * hi[mcp]
        q[:, [pip, dip]] = x[:, 1:2] * hi[[pip, dip]]
    thumb = [model.joint_index(f"thumb_{k}") for k in ("MCP", "PIP", "DIP")]
    q[:, thumb] = x[:, 3:4] * hi[thumb]
    q[:, ja] = x[:, 2]
    pads = model.site_points(q, ("thumb_distal", "index_distal", "middle_distal"))
    mid = 0.5 * (pads[:, 1] + pads[:, 2])
    palm = palm_frame(model)
    depth = (0.5 * (mid + pads[:, 0]) - palm.point_hand) @ palm.normal_hand
    return q, np.linalg.norm(pads[:, 0] - mid, axis=1), depth


def _pinch_q(model: HandModel, curl: dict[str, float]) -> np.ndarray:
    """The pinch pose: the thumb pad (``thumb_distal`` site) meets the midpoint of the index
    and middle pads (gap under `PINCH_GAP_M`) as far in front of the palm as the joint ranges
    allow (a tip pinch, not a fist). Searched over index/middle MCP and PIP=DIP fractions of
    their ranges, thumb ABD and thumb flexion fraction: a 12^4 grid, then two finer grids around
    its best; ring and pinky stay as ``curl``. Falls back to the smallest gap if none meets."""
    ja = model.joint_index("thumb_ABD")
    lo = np.array([0.0, 0.0, model.lower[ja], 0.0])
    hi = np.array([1.0, 1.0, model.upper[ja], 1.0])
    base = _q_of(model, curl)
    centre, span = 0.5 * (lo + hi), 0.5 * (hi - lo)
    for n in (12, 7, 7):
        axes = [np.linspace(c - s, c + s, n) for c, s in zip(centre, span, strict=True)]
        x = np.clip(np.stack([a.ravel() for a in np.meshgrid(*axes)], axis=1), lo, hi)
        q, gap, depth = _pinch_grid(model, base, x)
        k = int(np.argmax(np.where(gap < PINCH_GAP_M, depth, -np.inf)))
        if not gap[k] < PINCH_GAP_M:
            k = int(np.argmin(gap))
        centre, span = x[k], span / (n - 1)
    return model.clip(q[k])


@lru_cache(maxsize=8)
def _synergies_cached(mjcf_path: str) -> dict[str, GraspSynergy]:
    model = load_hand_model(mjcf_path, 1.0)
    hi = model.upper
    fingers = ("index", "middle", "ring", "pinky")
    curled = {
        f"{c}_{k}": hi[model.joint_index(f"{c}_{k}")]
        for c in fingers
        for k in ("MCP", "PIP", "DIP")
    }
    hooked = {
        f"{c}_{k}": hi[model.joint_index(f"{c}_{k}")] for c in fingers for k in ("PIP", "DIP")
    }
    thumb_flex = {f"thumb_{k}": hi[model.joint_index(f"thumb_{k}")] for k in ("MCP", "PIP", "DIP")}
    flat = _q_of(model, {})
    wrap = _q_of(model, {**curled, **thumb_flex, "thumb_ABD": _thumb_opposition(model)})
    tucked = {k: v for k, v in curled.items() if k.startswith(("ring", "pinky"))}
    pinch = _pinch_q(model, tucked)
    pinch_open = flat + PINCH_OPEN_FRACTION * (pinch - flat)  # the tips' aperture
    for k in tucked:
        pinch_open[model.joint_index(k)] = pinch[model.joint_index(k)]
    ones, zeros = np.ones(len(flat)), np.zeros(len(flat))
    lead = np.array(  # the finger MCPs and every ABD (the thumb's opposition) lead a wrap
        [
            n.endswith("_ABD") or (n.endswith("_MCP") and not n.startswith("thumb_"))
            for n in model.joint_names
        ]
    )
    wrap_start = np.where(lead, 0.0, WRAP_STAGES[1][0])
    wrap_end = np.where(lead, WRAP_STAGES[0][1], 1.0)
    out = {
        "wrap": GraspSynergy("wrap", flat, wrap, wrap_start, wrap_end),
        "pinch": GraspSynergy("pinch", model.clip(pinch_open), pinch, zeros, ones),
        "hook": GraspSynergy("hook", flat, _q_of(model, hooked), zeros, ones),
    }
    for s in out.values():
        for a in (s.q_open, s.q_closed, s.t_start, s.t_end):
            a.setflags(write=False)
    return out


def grasp_synergy(model: HandModel, kind: str) -> GraspSynergy:
    """The closing synergy ``kind`` of the model's MJCF file (one of `GRASP_KINDS`):

    - ``wrap``: open flat (all joints 0); closed: the four fingers' MCP, PIP and DIP at their
      upper limits (a fist), fingers together (ABD 0), the thumb abducted to its opposition
      angle (the ABD pointing the straight thumb along the palm normal) and flexed to its limits;
      staged as in a power grasp: the MCP joints and the thumb's ABD move over closures
      0..0.6, the other joints over 0.4..1, so a finger's base reaches the object first;
    - ``pinch``: closed: the thumb pad meets the midpoint of the index and middle pads as far
      in front of the palm as the ranges allow (searched over them), ring and pinky curled;
      open: 60 % of the way from flat to that pose (pads 7.7 cm apart at scale 1), ring and
      pinky already curled;
    - ``hook``: open flat; closed: the four fingers' PIP and DIP at their upper limits, MCP
      straight, the thumb left out (flat).
    The wrist joints stay 0 in every synergy."""
    if kind not in GRASP_KINDS:
        raise InputError(f"unknown grasp kind {kind!r}; use one of {', '.join(GRASP_KINDS)}")
    if model.mjcf_path is None:
        raise InputError("grasp synergies need a hand model loaded from its MJCF file")
    return _synergies_cached(str(model.mjcf_path))[kind]


def grasp_q(model: HandModel, kind: str, t, per_chain: bool = False) -> np.ndarray:
    """Joint angles (..., 22) radians of synergy ``kind`` at closure ``t`` in [0, 1] (clipped;
    0 open, 1 closed). ``t`` has shape (...,), or (..., 5) with ``per_chain``: one closure per
    chain of `CHAIN_NAMES` (thumb, index, middle, ring, pinky), each moving its own joints."""
    s = grasp_synergy(model, kind)
    t = np.clip(np.asarray(t, float), 0.0, 1.0)
    if per_chain:
        if t.shape[-1:] != (len(CHAIN_NAMES),):
            raise InputError(f"per-chain closure needs (..., 5) values, got {t.shape}")
        jc = joint_chains(model)
        t_joint = np.where(jc >= 0, t[..., np.maximum(jc, 0)], 0.0)
    else:
        t_joint = t[..., None]
    return s.q_at(t_joint)


@dataclass(frozen=True)
class PalmFrame:
    """The palm in the hand frame (wrist joints at 0): ``point_hand`` (3,) metres, a point on
    the palm's inner surface; ``normal_hand`` (3,) unit, out of the palm (toward what it holds);
    ``T_hand_palm`` (4, 4): z = the normal, x toward the thumb side, y = z x x (toward the
    fingers), origin at ``point_hand``."""

    point_hand: np.ndarray
    normal_hand: np.ndarray
    T_hand_palm: np.ndarray


@lru_cache(maxsize=16)
def _palm_cached(mjcf_path: str, scale: float) -> PalmFrame:
    model = load_hand_model(mjcf_path, scale)
    q0 = np.zeros(len(model.joints))
    thumb, pinky, back = model.site_points(q0, ("palm_thumb", "palm_pinky", "palm_back"))
    front = 0.5 * (thumb + pinky)
    across = (thumb - pinky) / np.linalg.norm(thumb - pinky)
    n = front - back
    n = n - (n @ across) * across
    n /= np.linalg.norm(n)
    s = hand_surface_points(model, 48)
    palm = points_at(model, q0, s)[s.link == model.link_index(PALM_LINK)]
    rel = palm - front
    lateral = np.linalg.norm(rel - np.outer(rel @ n, n), axis=1)
    near = lateral < 0.015 * scale
    point = front + (float((rel[near] @ n).max()) if near.any() else 0.0) * n
    T = np.eye(4)
    T[:3, 0], T[:3, 2] = across, n
    T[:3, 1] = np.cross(n, across)
    T[:3, 3] = point
    return PalmFrame(point, n, T)


def palm_frame(model: HandModel) -> PalmFrame:
    """The palm frame (`PalmFrame`) from the palm sites: the normal runs from ``palm_back`` to
    the midpoint of ``palm_thumb`` and ``palm_pinky`` (made square to the thumb-pinky line),
    the point is that midpoint moved along the normal onto the palm mesh's outermost sample
    within 15 mm (scaled) of the normal line."""
    if model.mjcf_path is None:
        raise InputError("the palm frame needs a hand model loaded from its MJCF file")
    return _palm_cached(str(model.mjcf_path), float(model.scale))


def wrist_point(model: HandModel) -> np.ndarray:
    """(3,) metres, hand frame: the wrist's flexion joint centre (``wrist_FLEX``) at q = 0."""
    j = model.joint_index(WRIST_FLEX_JOINT)
    i = next(k for k, link in enumerate(model.links) if link.joint == j)
    T = model.forward_kinematics(np.zeros(len(model.joints)))[i]
    return T[:3, :3] @ model.joints[j].pos_m + T[:3, 3]


def hand_length_m(model: HandModel) -> float:
    """Wrist (`wrist_point`) to the middle fingertip (the farthest vertex of the ``middle3``
    mesh, scaled) with the hand flat (q = 0), metres."""
    import trimesh

    i = model.link_index(FINGERTIP_LINK)
    mesh_file = model.links[i].mesh_file
    if mesh_file is None:
        raise AssetError(f"the MPL hand's {FINGERTIP_LINK} link has no mesh")
    T = model.forward_kinematics(np.zeros(len(model.joints)))[i]
    v = model.scale * np.asarray(trimesh.load(mesh_file, force="mesh").vertices)
    v = v @ T[:3, :3].T + T[:3, 3]
    return float(np.linalg.norm(v - wrist_point(model), axis=1).max())


def hand_scale_for(mjcf_path: str, hand_m: float) -> float:
    """The model scale at which the hand's length (`hand_length_m`) equals ``hand_m`` metres
    (a receiver's wrist-to-fingertip length, `HumanModel.hand_m`)."""
    if not (np.isfinite(hand_m) and hand_m > 0):
        raise InputError(f"hand length must be a positive number of metres, got {hand_m}")
    return float(hand_m) / hand_length_m(load_hand_model(str(mjcf_path), 1.0))
