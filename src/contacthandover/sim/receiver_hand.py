"""The receiver's hand in the simulator: the Modular Prosthetic Limb (MPL) hand of
``mpl_hand/MPL.xml`` loaded with ``pybullet.loadMJCF`` at the receiver's size and side,
mounted at the figure's wrist, moved by a fixed constraint (`ReceiverHand.move_base`) and its
22 hinges driven by force-limited position control (`ReceiverHand.command`), targets clipped
to the file's ranges (PyBullet's MJCF import drops them; `robot.hand` reads them).

**Scale.** PyBullet's MJCF importer reads the ``pos`` of bodies, joints, geoms and inertials
but not ``<mesh scale=...>`` (BulletMJCFImporter's mesh branch: "todo: parse mesh scale";
checked: a copy with ``scale="0.8 0.8 0.8"`` on every mesh loads meshes of the original
size, while its scaled body positions are honoured). So `hand_mjcf` writes a scaled copy:
every length of the file times ``scale`` (body, joint, inertial and site positions, geom and
site sizes), masses times scale^3, inertias times scale^5, and the 24 meshes the file uses
rewritten scaled next to it, under ``assets.cache_dir()/mpl_hand/<side>-s<scale>-<digest>/``
(never beside the shared file), keyed by side, scale and the source file's sha256. The loaded
hand's length is measured on the PyBullet body (ray casts) and must equal the request to 1 %.

**Hand length** (`mpl_hand_length_m`): from the anatomical wrist (the ``wrist_FLEX`` hinge,
origin of body ``wristz``; the ``wrist_PRO`` rotator before it belongs to the forearm) to the
tip of the middle finger, fingers straight (all joints 0), along the fingers' direction (hand
frame -y): 0.186 m at scale 1. A receiver's hand is scaled to ``hand_length_ratio * height_m``
of its `ReceiverConfig` (Winter: 0.108 of stature; `receiver_hand_scale`). The figure's own
capsule hand is shorter (its ``HumanModel.hand_m`` is about 0.108 m at 1.70 m), so it is not
the reference.

**Left hand.** The MPL is a right hand (in its frame the fingers point along -y, the palm faces
-z and the thumb lies on +x). A left hand is its mirror image, which no rotation of the right
hand gives (a rotated right hand keeps its thumb on the same side of its palm), so the copy
for ``side="left"`` is mirrored through the hand frame's y-z plane: positions x -> -x,
rotations (quaternion (w, x, y, z) -> (w, x, -y, -z)), hinge axes a -> (a_x, -a_y, -a_z) (so
a joint angle is the mirrored motion of the same angle on the right: same ranges, same
closing angles) and the meshes (x negated, faces reversed). The left hand frame is still a
right-handed frame; its link poses are ``M @ T_right(q) @ M`` with ``M = diag(-1, 1, 1, 1)``
and its thumb lies on -x. `ReceiverHand.model` is the `HandModel` of the loaded copy (either
side, scale applied), read by `robot.hand.load_hand_model` from the written file.

**Physics.** Three things the file's MuJoCo settings did and PyBullet does not: (1) the
ranges are also set as the joints' physical limits (``changeDynamics(jointLowerLimit=...)``;
without them a finger pressed on an object bends backwards past its range); (2) every link
gets ``ARMATURE_KGM2`` added to its principal inertias, standing in for the file's joint
``armature`` (with the links' own ~1e-7 kg m2 the solver let pressed fingers pass their
limits by 0.7 rad); (3) the constraint holds the palm, not the base (`ReceiverHand.move_base`).
The MJCF ``<contact><exclude>`` pairs are not read; PyBullet's default (no self-collision
within the hand) applies. The loaded hand is about 1 mm (0.5 %) longer than the file's
geometry: PyBullet's collision margin on the convex hulls, inside the 1 % check.

**While loaded** the figure's own hand on that side is hidden (alpha 0); its links and its
forearm's do not collide with the MPL body (mounted, the MPL's forearm piece and wrist overlap
the figure's forearm), nor its hand links with the bodies passed to
`ReceiverHand.exclude_figure_hand` (the object); `ReceiverHand.remove` undoes all of it.
Switching a collision pair off costs about 0.4 ms CPU and several ms of wall time on a busy
machine (``setCollisionFilterPair``), and the hand has 47 links against the figure's 6: so
with ``near_pairs_only`` the pairs are switched off only once their links' bounding boxes
come within ``FIGURE_PAIR_MARGIN_M`` (`ReceiverHand.separate_from_figure`, which the caller
repeats before the hand can move that far: the take does every 8 steps, about 1 cm of the
hand's or a finger's motion), 0 to 35 pairs in the take's delivered states instead of 282.
A pair whose boxes never come that close never reaches PyBullet's broadphase, so the
physics is the same as with every pair off, but for the order of PyBullet's internal
pair lists (see `benchmarks/take_physics.py`: one extra no-op pair call moves a take's drift
where it is on a knife's edge). `ReceiverHand.remove` switches the pairs it switched off back
on: PyBullet keeps a pair's setting after ``removeBody``, for the next body given the id.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path

import numpy as np
import pybullet as pb

from contacthandover import assets
from contacthandover.errors import AssetError, InputError
from contacthandover.human_model import HANDS, ReceiverConfig
from contacthandover.robot.hand import BASE_BODY, HandModel, load_hand_model
from contacthandover.sim._pb import (
    T_link_inertial,
    get_T_world_base,
    get_T_world_link,
    quiet_stdout,
    set_T_world_base,
)
from contacthandover.sim.human import HAND_LINKS
from contacthandover.transforms import apply, invert, make_T, pos_quat_xyzw_from_T

log = logging.getLogger(__name__)

WRIST_BODY = "wristz"  # origin: the wrist flexion hinge, the anatomical wrist
TIP_BODY = "middle3"  # distal phalanx of the middle finger
PALM_BODY = "palm"
WRIST_JOINTS = ("wrist_PRO", "wrist_UDEV", "wrist_FLEX")
N_HAND_JOINTS = 22  # the MPL's hinges (`robot.hand`)
SKIN_RGBA = (0.87, 0.71, 0.60, 1.0)
LENGTH_TOLERANCE = 0.01  # relative: loaded hand length vs request
# Added to every link's principal inertias, standing in for the file's joint armature
# (0.01, which PyBullet ignores): with the links' own 1e-7 kg m2 the solver lets a finger
# pressed on an object bend 0.7 rad past its limits; with 1e-4 about 0.005 rad.
ARMATURE_KGM2 = 1e-4
COPY_VERSION = 2  # bump when the written copy changes (2: with its manifest, copy.json)
_MIRROR = np.array([-1.0, 1.0, 1.0])
# the figure's forearm capsules (human.urdf: joint15 / joint22, elbow to wrist)
FOREARM_LINKS = {"right": "link15", "left": "link22"}
# `ReceiverHand.separate_from_figure`: a hand link and a figure hand or forearm link whose
# bounding boxes come this close get their collision pair switched off
FIGURE_PAIR_MARGIN_M = 0.05


# ----------------------------------------------------------------------------- the copy
def _vec(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.split()], float)


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _transform_element(el: ET.Element, s: float, mirror: bool) -> None:
    """Scale (and mirror) one MJCF element's attributes in place (see the module doc)."""
    m = _MIRROR if mirror else np.ones(3)
    tag = el.tag
    if tag in ("body", "inertial", "joint", "geom", "site") and el.get("pos"):
        el.set("pos", _fmt(s * m * _vec(el.get("pos"))))
    if mirror and el.get("quat") and tag in ("body", "inertial", "geom", "site"):
        w, x, y, z = _vec(el.get("quat"))
        el.set("quat", _fmt((w, x, -y, -z)))
    if mirror and el.get("axisangle") and tag in ("body", "geom", "site"):
        ax, ay, az, angle = _vec(el.get("axisangle"))
        el.set("axisangle", _fmt((ax, -ay, -az, angle)))
    if mirror and tag == "joint" and el.get("axis"):
        ax, ay, az = _vec(el.get("axis"))
        el.set("axis", _fmt((ax, -ay, -az)))
    if mirror and tag == "geom" and el.get("zaxis"):
        el.set("zaxis", _fmt(_MIRROR * _vec(el.get("zaxis"))))
    if tag in ("geom", "site") and el.get("size"):
        el.set("size", _fmt(s * _vec(el.get("size"))))
    if tag == "inertial":
        if el.get("mass"):
            el.set("mass", _fmt([s**3 * float(el.get("mass"))]))
        if el.get("diaginertia"):
            el.set("diaginertia", _fmt(s**5 * _vec(el.get("diaginertia"))))
    if tag == "body" and el.get("name") == BASE_BODY:
        # the file's own placement of the hand in its world is dropped: the hand frame is
        # the base frame, posed by the caller (as in `robot.hand`)
        el.set("pos", "0 0 0")
        el.attrib.pop("axisangle", None)
        el.attrib.pop("quat", None)


def _write_mesh(src: Path, dest: Path, s: float, mirror: bool) -> None:
    import trimesh

    mesh = trimesh.load(str(src), force="mesh", process=False)
    mesh.vertices = np.asarray(mesh.vertices) * (s * (_MIRROR if mirror else np.ones(3)))
    if mirror:
        mesh.faces = np.asarray(mesh.faces)[:, ::-1]
    dest.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(str(dest))


def _write_copy(src: Path, folder: Path, s: float, mirror: bool) -> None:
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    tree = ET.parse(src, parser)
    root = tree.getroot()
    compiler = root.find("compiler")
    meshdir = compiler.get("meshdir", "") if compiler is not None else ""
    for el in root.iter():
        if isinstance(el.tag, str):
            _transform_element(el, s, mirror)
    for mesh in root.iter("mesh"):
        if mesh.get("file"):
            name = mesh.get("file")
            _write_mesh(src.parent / meshdir / name, folder / meshdir / name, s, mirror)
    tree.write(folder / src.name, encoding="unicode")


def _source_digest(src: Path) -> str:
    return hashlib.sha256(src.read_bytes()).hexdigest()[:12]


COPY_MANIFEST = "copy.json"  # sha256 of every file of a written copy
_WHOLE_COPIES: set[Path] = set()  # copies checked whole in this process


def _copy_damage(folder: Path, mjcf_name: str) -> str | None:
    """Why the written copy in `folder` is not whole (its manifest missing or unreadable, a
    file of it missing or changed), or None when every file matches its manifest sha256."""
    from contacthandover.storage import one_line

    try:
        files = json.loads((folder / COPY_MANIFEST).read_text())["files"]
        if mjcf_name not in files:
            return f"{COPY_MANIFEST} does not list {mjcf_name}"
        for rel, digest in files.items():
            if not (folder / rel).is_file():
                return f"{rel} is missing"
            if assets.file_sha256(folder / rel) != digest:
                return f"{rel} does not match its sha256 in {COPY_MANIFEST}"
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        return f"{COPY_MANIFEST} unreadable ({type(exc).__name__}: {one_line(exc)[:120]})"
    return None


def hand_mjcf(scale: float, side: str = "right") -> Path:
    """Path of the MPL hand's MJCF at `scale` for `side` ("right" or "left": mirrored), a copy
    written once under the user cache (module doc). Scale 1 on the right is the shared file
    itself. `AssetError` (naming ``assets --download``) when the hand is missing. The copy is
    written whole or not at all (a folder renamed into place, its manifest of sha256s last)
    and checked against its manifest once per process: a damaged copy is rebuilt, with one
    warning line naming it."""
    side = _check_side(side)
    if not (np.isfinite(scale) and 0.2 <= scale <= 5.0):
        raise InputError(f"hand scale {scale} is outside 0.2..5")
    src = assets.receiver_hand_mjcf()
    s = round(float(scale), 5)
    if s == 1.0 and side == "right":
        return src
    key = f"{side}-s{s:.5f}-{_source_digest(src)}-v{COPY_VERSION}"
    folder = assets.cache_dir() / "mpl_hand" / key
    if folder in _WHOLE_COPIES and (folder / src.name).is_file():
        return folder / src.name
    if folder.exists():
        damage = _copy_damage(folder, src.name)
        if damage is None:
            _WHOLE_COPIES.add(folder)
            return folder / src.name
        from contacthandover.storage import warn_damaged

        warn_damaged(folder, damage)
        aside = Path(tempfile.mkdtemp(prefix=f".{key}-damaged-", dir=folder.parent))
        with contextlib.suppress(OSError):  # another process may have moved it first
            os.replace(folder, aside / "copy")
        shutil.rmtree(aside, ignore_errors=True)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=folder.parent))
    try:
        _write_copy(src, tmp, s, side == "left")
        files = sorted(p for p in tmp.rglob("*") if p.is_file())
        manifest = {"files": {p.relative_to(tmp).as_posix(): assets.file_sha256(p) for p in files}}
        (tmp / COPY_MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
        try:
            os.rename(tmp, folder)  # atomic; another process may have won the race
        except OSError:
            if not (folder / src.name).is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    log.info("wrote the %s MPL hand at scale %.5f to %s", side, s, folder)
    _WHOLE_COPIES.add(folder)
    return folder / src.name


def _check_side(side: str) -> str:
    if side not in HANDS:
        raise InputError(f"receiver hand side {side!r} unknown; use one of {', '.join(HANDS)}")
    return side


# ----------------------------------------------------------------------------- length
@lru_cache(maxsize=4)
def _length_of(mjcf_path: str) -> float:
    import trimesh

    model = load_hand_model(mjcf_path, 1.0)
    T = model.forward_kinematics(np.zeros(len(model.joints)))
    wrist = T[model.link_index(WRIST_BODY), :3, 3]
    tip = model.links[model.link_index(TIP_BODY)]
    mesh = trimesh.load(str(tip.mesh_file), force="mesh", process=False)
    tip_points = apply(T[model.link_index(TIP_BODY)], np.asarray(mesh.vertices))
    finger_dir = np.array([0.0, -1.0, 0.0])
    return float(np.max(tip_points @ finger_dir) - wrist @ finger_dir)


def mpl_hand_length_m() -> float:
    """The MPL hand's length at scale 1 (m): anatomical wrist to the middle fingertip along
    the straight fingers (module doc), from the file's kinematics and the fingertip mesh."""
    return _length_of(str(assets.receiver_hand_mjcf()))


def receiver_hand_length_m(receiver: ReceiverConfig) -> float:
    """The receiver's hand length (m): ``hand_length_ratio * height_m``."""
    return float(receiver.hand_length_ratio * receiver.height_m)


def receiver_hand_scale(receiver: ReceiverConfig) -> float:
    """The MPL scale that gives `receiver` its hand length (1.70 m x 0.108: 0.986)."""
    return receiver_hand_length_m(receiver) / mpl_hand_length_m()


def wrist_in_world(
    T_world_hand: np.ndarray, scale: float, side: str = "right", q: np.ndarray | None = None
) -> np.ndarray:
    """(3,) world point of the anatomical wrist of the hand (`scale`, `side`) at
    `T_world_hand` with joint angles `q` (22,) rad (default 0; only ``wrist_PRO`` and
    ``wrist_UDEV`` move it), without loading anything."""
    model = load_hand_model(str(hand_mjcf(scale, side)), 1.0)
    q = np.zeros(len(model.joints)) if q is None else model.clip(q)
    T = model.forward_kinematics(q)
    return apply(np.asarray(T_world_hand, float), T[model.link_index(WRIST_BODY), :3, 3][None])[0]


def figure_hand_links(human, side: str, forearm: bool = False) -> list[int]:
    """The figure's links of the `side` hand (and the sphere links attached to them); with
    `forearm`, also its forearm capsule and spheres (which the MPL's own forearm piece and
    wrist overlap when mounted)."""
    names = set(HAND_LINKS[side]) | ({FOREARM_LINKS[side]} if forearm else set())
    c, b = human.client, human.body
    out = []
    for j in range(pb.getNumJoints(b, physicsClientId=c)):
        child = pb.getJointInfo(b, j, physicsClientId=c)[12].decode()
        if child in names or child.split("---")[0] in names:
            out.append(j)
    return out


# ----------------------------------------------------------------------------- the body
def is_touch(distance_m: float, normal_force_n: float) -> bool:
    """Whether a PyBullet contact point is a touch: the bodies penetrate (signed distance
    below 0) or press on each other (normal force above 0). Points apart within the
    collision margin with no force are near misses."""
    return bool(distance_m < 0.0 or normal_force_n > 0.0)


class ReceiverHand:
    """The MPL hand loaded in a world's client (`load`); remove it with `remove`.

    Frames: ``T_world_hand`` is the pose of the hand frame (the MJCF ``forearm`` body, PyBullet's
    base link frame). Joint vectors are (22,) radians in `HandModel.joint_names` order."""

    def __init__(self, world, body: int, mjcf_path: Path, scale: float, side: str):
        self.world, self.client, self.body = world, world.client, body
        self.mjcf_path, self.scale, self.side = mjcf_path, float(scale), side
        self.model: HandModel = load_hand_model(str(mjcf_path), 1.0)
        c = self.client
        infos = [pb.getJointInfo(body, j, physicsClientId=c) for j in range(self.num_joints)]
        by_joint = {i[1].decode(): i[0] for i in infos}
        self.links = {i[12].decode(): i[0] for i in infos}
        missing = [n for n in self.model.joint_names if n not in by_joint]
        if missing:
            raise AssetError(f"{mjcf_path} loaded without joints {missing}: not the MPL hand")
        self.joint_ids = [by_joint[n] for n in self.model.joint_names]
        self.is_wrist = np.array([n in WRIST_JOINTS for n in self.model.joint_names])
        self.is_abduction = np.array([n.endswith("_ABD") for n in self.model.joint_names])
        T0 = self.model.forward_kinematics(np.zeros(len(self.joint_ids)))
        self.wrist_hand = T0[self.model.link_index(WRIST_BODY), :3, 3].copy()
        self.length_m = float("nan")
        self.constraint = -1
        self._palm_index = self.model.link_index(PALM_BODY)
        self._T_hand_palm = T0[self._palm_index].copy()  # at the commanded wrist angles
        self._wrist_key = np.zeros(len(self.joint_ids)).tobytes()  # wrist angles of it
        self._T_target = np.eye(4)  # where the hand frame was last sent
        self._figure_links: list[int] = []
        self._near_pairs_only = False
        self._pairs_off: set[tuple[int, int]] = set()  # (figure link, hand link) switched off
        self._figure_colours: dict[int, tuple] = {}
        self._excluded: list[int] = []

    # ---- loading ---------------------------------------------------------------------------
    @classmethod
    def load(
        cls,
        world,
        scale: float,
        side: str = "right",
        max_force_n: float = 500.0,
        armature_kgm2: float = ARMATURE_KGM2,
        *,
        near_pairs_only: bool = False,
    ) -> ReceiverHand:
        """The MPL hand at `scale` for `side` in `world`'s client, fingers straight, mounted at
        the figure's `side` wrist (`mount_pose`), held there by a fixed constraint of
        `max_force_n`; the figure's own `side` hand hidden and not colliding with it;
        `armature_kgm2` added to every link's principal inertias (`ARMATURE_KGM2`). With
        `near_pairs_only` no pair is off yet: the caller calls `separate_from_figure` before
        stepping and again before the hand can move the margin (module doc). `AssetError`
        when the hand is missing or the loaded length is off by over 1 %."""
        side = _check_side(side)
        path = hand_mjcf(scale, side)
        try:
            with quiet_stdout():
                bodies = pb.loadMJCF(str(path), physicsClientId=world.client)
        except pb.error as exc:
            raise AssetError(
                f"unreadable MPL hand {path} ({exc}); re-download it with "
                "`contacthandover assets --download`"
            ) from exc
        if len(bodies) != 1:
            for b in bodies:
                pb.removeBody(b, physicsClientId=world.client)
            raise AssetError(f"{path} loaded as {len(bodies)} bodies, expected the one MPL hand")
        hand = None
        try:
            hand = cls(world, bodies[0], path, round(float(scale), 5), side)
            hand._near_pairs_only = bool(near_pairs_only)
            hand._setup(max_force_n, armature_kgm2)
        except BaseException:
            if hand is not None:
                hand.remove()
            else:
                pb.removeBody(bodies[0], physicsClientId=world.client)
            raise
        return hand

    def _setup(self, max_force_n: float, armature_kgm2: float) -> None:
        c, b = self.client, self.body
        for link in range(-1, self.num_joints):
            pb.changeVisualShape(b, link, rgbaColor=SKIN_RGBA, physicsClientId=c)
            mass, _, inertia = pb.getDynamicsInfo(b, link, physicsClientId=c)[:3]
            if mass > 0 and armature_kgm2 > 0:
                I = (np.asarray(inertia, float) + armature_kgm2).tolist()
                pb.changeDynamics(b, link, localInertiaDiagonal=I, physicsClientId=c)
        for j, lo, hi in zip(self.joint_ids, self.model.lower, self.model.upper, strict=True):
            # the file's ranges as physical limits too (contacts would push joints past them)
            pb.changeDynamics(
                b, j, jointLowerLimit=float(lo), jointUpperLimit=float(hi), physicsClientId=c
            )
        self.length_m = self.measure_length_m()
        wanted = self.scale * mpl_hand_length_m()
        if abs(self.length_m - wanted) > LENGTH_TOLERANCE * wanted:
            raise AssetError(
                f"the loaded MPL hand measures {self.length_m:.4f} m, {wanted:.4f} m was asked "
                f"for (scale {self.scale}); delete {self.mjcf_path.parent} and retry"
            )
        T = self.mount_pose()
        self.teleport(T, np.zeros(len(self.joint_ids)))
        pos, quat = pos_quat_xyzw_from_T(T @ self._T_hand_palm)
        palm = self.link(PALM_BODY)
        p_in, q_in = pos_quat_xyzw_from_T(invert(T_link_inertial(b, palm, c)))
        self.constraint = pb.createConstraint(
            b,
            palm,
            -1,
            -1,
            pb.JOINT_FIXED,
            [0, 0, 0],
            parentFramePosition=p_in.tolist(),
            childFramePosition=pos.tolist(),
            parentFrameOrientation=q_in.tolist(),
            childFrameOrientation=quat.tolist(),
            physicsClientId=c,
        )
        self.move_base(T, max_force_n)
        self.command(np.zeros(len(self.joint_ids)))
        self._hide_figure_hand()

    @property
    def num_joints(self) -> int:
        return pb.getNumJoints(self.body, physicsClientId=self.client)

    # ---- poses -----------------------------------------------------------------------------
    def link(self, name: str) -> int:
        """PyBullet link index of the MJCF body `name` (the base ``forearm`` is -1)."""
        if name == BASE_BODY:
            return -1
        if name not in self.links:
            raise InputError(f"the MPL hand has no link {name!r}")
        return self.links[name]

    def T_world_hand(self) -> np.ndarray:
        return get_T_world_base(self.body, self.client)

    def T_world_palm(self) -> np.ndarray:
        return get_T_world_link(self.body, self.link(PALM_BODY), self.client)

    def wrist_world(self, T_world_hand: np.ndarray | None = None) -> np.ndarray:
        """(3,) world point of the anatomical wrist for the hand at `T_world_hand` (default:
        where it is now), at zero wrist angles (see `wrist_in_world`)."""
        T = self.T_world_hand() if T_world_hand is None else np.asarray(T_world_hand, float)
        return apply(T, self.wrist_hand[None])[0]

    def mount_pose(self) -> np.ndarray:
        """``T_world_hand`` with the hand on the figure's `side` forearm: the anatomical wrist
        at the figure's wrist, the fingers continuing the forearm (elbow to wrist), the palm
        facing the body's midline (anatomical neutral: the thumb forward)."""
        human = self.world.human
        marks = human.landmarks_world()
        elbow = np.asarray(marks[f"{self.side}_elbow"], float)
        wrist = np.asarray(marks[f"{self.side}_wrist"], float)
        right = human.model().right_world
        d = wrist - elbow
        d /= np.linalg.norm(d)
        medial = -right if self.side == "right" else right
        n = medial - (medial @ d) * d
        if np.linalg.norm(n) < 1e-6:  # forearm pointing left-right: palm down
            n = np.array([0.0, 0.0, -1.0]) - d[2] * d
        n /= np.linalg.norm(n)
        y, z = -d, -n
        R = np.stack([np.cross(y, z), y, z], axis=1)
        return make_T(R, wrist - R @ self.wrist_hand)

    def teleport(self, T_world_hand: np.ndarray, q: np.ndarray | None = None) -> None:
        """Reset the base to `T_world_hand` (and the joints to `q`, clipped, taken as the
        commanded wrist angles), zero velocity, no physics; the constraint follows."""
        set_T_world_base(self.body, T_world_hand, self.client)
        if q is not None:
            q = self.model.clip(q)
            for j, v in zip(self.joint_ids, q, strict=True):
                pb.resetJointState(self.body, j, float(v), 0.0, physicsClientId=self.client)
            self._set_wrist(q)
        if self.constraint >= 0:
            self.move_base(T_world_hand)

    def _set_wrist(self, q: np.ndarray) -> None:
        q_wrist = np.where(self.is_wrist, q, 0.0)
        key = q_wrist.tobytes()
        if key != self._wrist_key:  # the palm moves with the 3 wrist angles only
            self._T_hand_palm = self.model.forward_kinematics(q_wrist)[self._palm_index]
            self._wrist_key = key

    def move_base(self, T_world_hand: np.ndarray, max_force_n: float | None = None) -> None:
        """Move the constraint's target so that the hand frame goes to `T_world_hand` (the
        physics follows). The constraint holds the palm (where the hand frame puts it at the
        commanded wrist angles), not the base: held at the base, the load reaches the palm
        through the three wrist hinges and their light links, which PyBullet's solver lets
        yield (a 2 N m couple on the palm turned them by over 0.5 rad at the default 50
        solver iterations); held at the palm, the wrist hinges only carry the forearm piece."""
        self._T_target = np.asarray(T_world_hand, float).copy()
        T_world_palm = self._T_target @ self._T_hand_palm
        pos, quat = pos_quat_xyzw_from_T(T_world_palm)
        kw = {} if max_force_n is None else {"maxForce": float(max_force_n)}
        pb.changeConstraint(
            self.constraint,
            jointChildPivot=pos.tolist(),
            jointChildFrameOrientation=quat.tolist(),
            physicsClientId=self.client,
            **kw,
        )

    # ---- joints ----------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        c = self.client
        return np.array(
            [pb.getJointState(self.body, j, physicsClientId=c)[0] for j in self.joint_ids]
        )

    def command(
        self,
        q: np.ndarray,
        finger_torque_nm: float = 1.0,
        wrist_torque_nm: float = 10.0,
        max_speed_rad_s: float = 3.0,
    ) -> None:
        """Position-control the 22 hinges towards `q` clipped to the file's ranges, each with
        at most `finger_torque_nm` (the 3 wrist hinges: `wrist_torque_nm`)."""
        q = self.model.clip(np.asarray(q, float).reshape(len(self.joint_ids)))
        self._set_wrist(q)
        if self.constraint >= 0:
            self.move_base(self._T_target)  # the hand frame stays where it was sent
        for k, j in enumerate(self.joint_ids):
            pb.setJointMotorControl2(
                self.body,
                j,
                pb.POSITION_CONTROL,
                targetPosition=float(q[k]),
                force=float(wrist_torque_nm if self.is_wrist[k] else finger_torque_nm),
                maxVelocity=float(max_speed_rad_s),
                physicsClientId=self.client,
            )

    def set_friction(self, lateral: float, spinning: float) -> None:
        for link in range(-1, self.num_joints):
            pb.changeDynamics(
                self.body,
                link,
                lateralFriction=float(lateral),
                spinningFriction=float(spinning),
                frictionAnchor=1,
                physicsClientId=self.client,
            )

    # ---- measurement -----------------------------------------------------------------------
    def measure_length_m(self) -> float:
        """The loaded hand's length (m, module doc), measured on the PyBullet body: fingers
        straightened and the hand moved far from everything, a 9 x 9 grid of rays cast along
        the fingers onto the middle fingertip; the most distal hit minus the wrist hinge along
        the finger direction. The hand's pose and joints are restored (no physics)."""
        c, b = self.client, self.body
        T_saved, q_saved = self.T_world_hand(), self.joint_positions()
        T_far = make_T(t=[0.0, 0.0, 100.0])
        set_T_world_base(b, T_far, c)
        for j in self.joint_ids:
            pb.resetJointState(b, j, 0.0, 0.0, physicsClientId=c)
        try:
            d = -T_far[:3, 1]
            centre = get_T_world_link(b, self.link(TIP_BODY), c)[:3, 3]
            g = self.scale * np.linspace(-0.012, 0.012, 9)
            offsets = np.array([u * T_far[:3, 0] + v * T_far[:3, 2] for u in g for v in g])
            starts = centre + 0.08 * self.scale * d + offsets
            ends = centre - 0.02 * self.scale * d + offsets
            hits = pb.rayTestBatch(starts.tolist(), ends.tolist(), physicsClientId=c)
            tips = [np.asarray(h[3]) @ d for h in hits if h[0] == b]
            if not tips:
                raise AssetError(f"no ray hit the MPL hand's middle fingertip ({self.mjcf_path})")
            wrist = get_T_world_link(b, self.link(WRIST_BODY), c)[:3, 3]
            return float(max(tips) - wrist @ d)
        finally:
            set_T_world_base(b, T_saved, c)
            for j, v in zip(self.joint_ids, q_saved, strict=True):
                pb.resetJointState(b, j, float(v), 0.0, physicsClientId=c)

    # ---- the figure's own hand -------------------------------------------------------------
    def _hide_figure_hand(self) -> None:
        human, c = self.world.human, self.client
        self._figure_links = figure_hand_links(human, self.side, forearm=True)
        hand_links = figure_hand_links(human, self.side)
        for shape in pb.getVisualShapeData(human.body, physicsClientId=c):
            if shape[1] in hand_links and shape[1] not in self._figure_colours:
                self._figure_colours[shape[1]] = tuple(shape[7])
        for link, rgba in self._figure_colours.items():
            pb.changeVisualShape(human.body, link, rgbaColor=[*rgba[:3], 0.0], physicsClientId=c)
        if not self._near_pairs_only:  # else the caller separates before stepping
            self._set_figure_pairs(self.body, False, self._figure_links)
            links = range(-1, self.num_joints)
            self._pairs_off = {(lf, lb) for lf in self._figure_links for lb in links}

    def separate_from_figure(self, margin_m: float = FIGURE_PAIR_MARGIN_M) -> int:
        """Switch off the collision pairs between this hand's links and the figure's hand and
        forearm links whose axis-aligned boxes are within `margin_m` of each other now (no
        physics); returns how many were switched off by this call (module doc)."""
        c, b, hb = self.client, self.body, self.world.human.body
        if not self._figure_links:
            return 0
        fig = np.array([pb.getAABB(hb, lf, physicsClientId=c) for lf in self._figure_links])
        links = list(range(-1, self.num_joints))
        own = np.array([pb.getAABB(b, lb, physicsClientId=c) for lb in links])  # (L, 2, 3)
        near = np.all(
            (fig[None, :, 0] <= own[:, None, 1] + margin_m)
            & (own[:, None, 0] - margin_m <= fig[None, :, 1]),
            axis=-1,
        )  # (hand links, figure links)
        n = 0
        for i, k in zip(*np.nonzero(near), strict=True):
            pair = (self._figure_links[k], links[i])
            if pair not in self._pairs_off:
                pb.setCollisionFilterPair(hb, b, pair[0], pair[1], 0, physicsClientId=c)
                self._pairs_off.add(pair)
                n += 1
        return n

    def figure_pair_contacts(self) -> int:
        """Contact points (after the last step) between this hand and a figure hand or forearm
        link: 0 unless a pair was left on that should be off."""
        pts = pb.getContactPoints(self.body, self.world.human.body, physicsClientId=self.client)
        return sum(p[4] in self._figure_links for p in pts) if pts else 0

    def _set_figure_pairs(self, body: int, enable: bool, figure_links) -> None:
        c, human = self.client, self.world.human
        links = range(-1, pb.getNumJoints(body, physicsClientId=c))
        for lf in figure_links:
            for lb in links:
                pb.setCollisionFilterPair(human.body, body, lf, lb, int(enable), physicsClientId=c)

    def exclude_figure_hand(self, body: int) -> None:
        """The figure's (hidden) hand links stop colliding with `body` until `remove`."""
        if body not in self._excluded:
            self._set_figure_pairs(body, False, figure_hand_links(self.world.human, self.side))
            self._excluded.append(body)

    def closest_distance(self, body: int, within_m: float, skip_links=()) -> float | None:
        """Smallest signed distance (m) between this hand and `body`'s links other than
        `skip_links` if below `within_m`, else None (current state, no physics)."""
        pts = pb.getClosestPoints(self.body, body, within_m, physicsClientId=self.client)
        ds = [p[8] for p in pts if p[4] not in skip_links]
        return float(min(ds)) if ds else None

    def contacts(self, body: int) -> int:
        """Number of contact points between this hand and `body` after the last step."""
        return len(pb.getContactPoints(self.body, body, physicsClientId=self.client))

    def first_touch(self, body: int) -> tuple[str, int, float, float] | None:
        """The first contact point (after the last step) at which this hand touches `body`:
        (hand link name, `body` link index, signed distance m, normal force N); None when
        none does. A point touches when it penetrates (distance < 0) or pushes (normal
        force > 0): Bullet also reports points up to its collision margin apart (~2 mm)
        with no force, which are near, not touching."""
        for p in pb.getContactPoints(self.body, body, physicsClientId=self.client):
            if is_touch(p[8], p[9]):
                name = next((n for n, i in self.links.items() if i == p[3]), "base")
                return name, int(p[4]), float(p[8]), float(p[9])
        return None

    # ---- lifetime --------------------------------------------------------------------------
    def remove(self) -> None:
        """Remove the hand and its constraint; show the figure's hand again and restore its
        collisions (idempotent)."""
        if self.body < 0:
            return
        c, human = self.client, self.world.human
        hand_links = figure_hand_links(human, self.side)
        for body in self._excluded:
            with contextlib.suppress(pb.error):  # the body may be gone already
                self._set_figure_pairs(body, True, hand_links)
        with contextlib.suppress(pb.error):
            # the pairs switched off go back on: PyBullet keeps a pair's setting past
            # removeBody, for whatever body is loaded next under the same id
            for lf, lb in self._pairs_off:
                pb.setCollisionFilterPair(human.body, self.body, lf, lb, 1, physicsClientId=c)
            for link, rgba in self._figure_colours.items():
                pb.changeVisualShape(human.body, link, rgbaColor=list(rgba), physicsClientId=c)
            if self.constraint >= 0:
                pb.removeConstraint(self.constraint, physicsClientId=c)
        with contextlib.suppress(pb.error):
            pb.removeBody(self.body, physicsClientId=c)
        self.body, self.constraint = -1, -1
        self._excluded, self._figure_colours, self._pairs_off = [], {}, set()

    def __enter__(self) -> ReceiverHand:
        return self

    def __exit__(self, *exc) -> None:
        self.remove()
