"""The receiver: load the human figure scaled to a height, pose it (standing, or seated on a
chair) and measure a `HumanModel` on the posed figure.

The figure (``human/human.urdf``) faces -y in its base frame (toes at -y), so its right is
-x. Its right arm is the chain ``joint11`` (shoulder, at ``link11``'s origin) ... ``joint14``
(elbow) ... ``joint16`` (wrist) ... ``end_effector_link`` (tip of the hand); the left arm is
``joint18`` (shoulder) ... ``joint21`` (elbow) ... ``joint23`` (wrist), whose hand tip (the URDF
has no left tip link) is the right tip mirrored in the base frame's x (the figure is symmetric
and both arms are posed alike). Hips: ``joint29`` (right), ``joint36`` (left); knees
``joint32``/``joint39``. Landmarks are the link-frame origins of these joints, measured on the
loaded *posed* figure; heights and the eye come from link bounding boxes (less PyBullet's AABB
margin).

Receivers (`ReceiverConfig`, presets in `RECEIVER_PRESETS`):

* height 1.50-1.95 m: the figure is scaled so that its *standing* stature is the height;
* posture ``standing`` (all joints at 0, arms hanging) or ``seated``: hips flexed 90 deg and
  knees 90 deg through the URDF's joints (thighs horizontal, shanks vertical), arms hanging
  20 deg out to the sides (clear of the chair), on a chair whose seat top is 0.45 m above the
  floor; the figure is lowered until the underside of its thighs rests on the seat. The
  shank length follows the stature, so the feet rest on the floor only near 1.70 m; the
  offset is recorded (``feet_above_floor_m``; the figure is a fixed body, it is not pushed);
* hand ``right`` or ``left``: the reaching arm, whose shoulder, elbow, wrist and hand are the
  model's arm landmarks, so the arm plane (and the handover point) lies on that side;
* position relative to the robot's start (base origin, facing +x): ``distance_m`` from the
  robot's base origin, ``bearing_deg`` (0 = straight behind the robot, counter-clockwise
  seen from above) and ``facing_deg`` (0 = facing the robot's start).

Definitions (stated once, used everywhere):

* height: floor to the top of the head, standing (bounding box of all links);
* waist: the hip-joint centre (``joint29``/``joint36``), Winter's "greater trochanter"
  landmark at 0.530 H standing;
* eye: half-way up the head link's bounding box, centred left-right, on the front face of
  the head's box (so a camera there is not inside the head mesh);
* hand centre: half-way from the wrist to the hand tip; hand length: wrist to tip;
* segment masses: Winter (2009), "Biomechanics and Motor Control of Human Movement", table
  4.1 — upper arm 0.028, forearm 0.016, hand 0.006 of the body mass (default 70 kg);
* load limit: the static shoulder torque a receiver accepts at the handover point,
  ``max_shoulder_torque_nm`` (default 20 N m, about half of the maximal isometric shoulder
  flexion torque of a weak adult, ~40 N m in hand-held dynamometry norms); a heavier load is
  a recorded failure of the episode, not an error.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb

from contacthandover.errors import InputError
from contacthandover.human_model import (  # noqa: F401 - re-exported: the receiver's config
    BEARING_RANGE_DEG,
    DISTANCE_RANGE_M,
    FACING_RANGE_DEG,
    HANDS,
    HEIGHT_RANGE_M,
    POSTURES,
    RECEIVER_PRESETS,
    WINTER_MASS_FRACTION,
    HumanModel,
    ReceiverConfig,
    receiver_preset,
    sample_receiver,
)
from contacthandover.sim import recorded
from contacthandover.sim._pb import aabb, get_T_world_link, link_index, load_urdf, set_T_world_base
from contacthandover.transforms import apply, apply_rot, make_T, rot_z

# Winter's length / landmark ratios (of height); the mass fractions: `WINTER_MASS_FRACTION`.
WINTER_LENGTH_RATIO = {"upper_arm": 0.186, "forearm": 0.146, "hand": 0.108}
WINTER_HEIGHT_RATIO = {
    "shoulder": 0.818,
    "elbow": 0.630,
    "wrist": 0.485,
    "eye": 0.936,
    "hip": 0.530,
}

RIGHT_SHOULDER, RIGHT_ELBOW, RIGHT_WRIST = "link11", "link14", "link16"
RIGHT_HAND_TIP, RIGHT_HIP, HEAD = "end_effector_link", "link29", "link10"
LEFT_SHOULDER, LEFT_ELBOW, LEFT_WRIST = "link18", "link21", "link23"
ARM_LINKS = {
    "right": (RIGHT_SHOULDER, RIGHT_ELBOW, RIGHT_WRIST),
    "left": (LEFT_SHOULDER, LEFT_ELBOW, LEFT_WRIST),
}
# links of the receiving hand (wrist onward): excluded from the robot's collision checks only
# over the last centimetres of a handover (`contacthandover.sim.planning`)
HAND_LINKS = {"right": ("link16", "link17", "end_effector_link"), "left": ("link23", "link24")}
THIGH_LINKS = ("link31", "link38")  # their capsules + end spheres: the seat contact
SEATED_ARM_ABDUCTION_RAD = 0.35  # seated arms hang 20 deg out, clear of the chair's sides
SEATED_JOINTS = {  # radians: hips flexed, knees flexed, arms a little abducted
    "joint29": -np.pi / 2,
    "joint36": -np.pi / 2,
    "joint32": np.pi / 2,
    "joint39": np.pi / 2,
    "joint11": SEATED_ARM_ABDUCTION_RAD,
    "joint18": -SEATED_ARM_ABDUCTION_RAD,
}
SPHERE_PROBE = "base_link---top-sphere"  # one sphere that never turns: the AABB margin
NOMINAL_SCALE = 0.979  # ~1.70 m; refined by measurement
FORWARD_BASE = np.array([0.0, -1.0, 0.0])  # the way the figure faces, in its base frame
RIGHT_BASE = np.array([-1.0, 0.0, 0.0])
MIRROR_X = np.diag([-1.0, 1.0, 1.0])

SEAT_HEIGHT_M = 0.45
DEFAULT_RECEIVER = ReceiverConfig()
CHAIR_SEAT_M = (0.45, 0.45)  # depth (along the person's forward), width
CHAIR_BACK_HEIGHT_M = 0.45  # above the seat
CHAIR_RGBA = (0.30, 0.33, 0.40, 1.0)


@dataclass(frozen=True)
class FigureMeasurements:
    """Landmarks in the figure's base frame (metres) with the base at height `base_z_m`;
    ``height_m`` is the standing stature; ``feet_above_floor_m`` the gap under the soles in
    the posture (0 standing; seated it depends on the shank length)."""

    scale: float
    base_z_m: float
    height_m: float
    points_base: dict  # name -> (3,) base frame
    feet_above_floor_m: float = 0.0
    lap_height_m: float | None = None  # seated: top of the thighs above the floor


_NOMINAL_HEIGHT_M: dict[Path, float] = {}


def _nominal_height_m(urdf_path: Path) -> float:
    """The standing stature (m) of the figure loaded at `NOMINAL_SCALE`, measured in a
    scratch client once per URDF (a world's client never holds a figure removed again)."""
    key = Path(urdf_path).resolve()
    if key not in _NOMINAL_HEIGHT_M:
        client = pb.connect(pb.DIRECT)
        try:
            figure = HumanFigure.__new__(HumanFigure)
            figure.client, figure.urdf_path, figure.config = client, key, DEFAULT_RECEIVER
            figure.body = figure._load(NOMINAL_SCALE)
            _NOMINAL_HEIGHT_M[key] = figure._measure(NOMINAL_SCALE).height_m
        finally:
            pb.disconnect(physicsClientId=client)
    return _NOMINAL_HEIGHT_M[key]


class HumanFigure:
    """The loaded, posed figure in a client at the receiver's planar pose (and its chair)."""

    def __init__(
        self,
        client: int,
        urdf_path: Path,
        config: ReceiverConfig = DEFAULT_RECEIVER,
        x_m: float | None = None,
        y_m: float | None = None,
        facing_yaw_rad: float | None = None,
    ):
        """Pose from `config` (`ReceiverConfig.T_world_base_xy_yaw`) unless `x_m`, `y_m`,
        `facing_yaw_rad` (world yaw of the direction the person faces, 0 = +x) are given."""
        if not isinstance(config, ReceiverConfig):
            raise InputError(f"receiver config must be a ReceiverConfig, got {type(config)}")
        self.client, self.urdf_path, self.config = client, Path(urdf_path), config
        cx, cy, cyaw = config.T_world_base_xy_yaw()
        x_m = cx if x_m is None else x_m
        y_m = cy if y_m is None else y_m
        facing_yaw_rad = cyaw if facing_yaw_rad is None else facing_yaw_rad
        # Standing height at the nominal scale (measured once per process, in a client of its
        # own), rescaled to the requested height; load, pose, measure.
        scale = NOMINAL_SCALE * config.height_m / _nominal_height_m(self.urdf_path)
        self.body = self._load(scale)
        standing = self._measure(scale)
        self.joint_targets = SEATED_JOINTS if config.posture == "seated" else {}
        self._pose(self.joint_targets)
        self.measurements = self._measure(scale, stature_m=standing.height_m)
        # The figure's forward is -y in its base frame: base yaw = facing yaw + pi/2.
        self.T_world_base = make_T(
            rot_z(facing_yaw_rad + np.pi / 2), [x_m, y_m, self.measurements.base_z_m]
        )
        set_T_world_base(self.body, self.T_world_base, client)
        self._hold_joints()
        self.chair = self._make_chair() if config.posture == "seated" else None

    def _load(self, scale: float) -> int:
        body = load_urdf(self.urdf_path, self.client, useFixedBase=True, globalScaling=scale)
        set_T_world_base(body, np.eye(4), self.client)
        return body

    def _joint_index(self, name: str) -> int:
        for j in range(pb.getNumJoints(self.body, physicsClientId=self.client)):
            if pb.getJointInfo(self.body, j, physicsClientId=self.client)[1].decode() == name:
                return j
        raise InputError(f"human URDF has no joint {name!r}; is it the assets' human.urdf?")

    def _pose(self, targets: dict[str, float]) -> None:
        for name, q in targets.items():
            pb.resetJointState(
                self.body, self._joint_index(name), float(q), 0.0, physicsClientId=self.client
            )

    def is_static(self) -> bool:
        """True when the fixed-base figure has no mass anywhere (the shipped URDF): PyBullet
        then never moves its links, whatever acts on them."""
        c, b = self.client, self.body
        return all(
            pb.getDynamicsInfo(b, j, physicsClientId=c)[0] == 0.0
            for j in range(-1, pb.getNumJoints(b, physicsClientId=c))
        )

    def _hold_joints(self) -> None:
        """Hold the posture. A static figure needs no motors: its joints' default velocity
        motors are switched off (force 0), which halves the cost of a physics step (41
        motor rows less for the solver, measured 4.5 -> 2.1 ms per step with the Fetch and a
        mug) and moves no link. A figure with mass is held by stiff position motors."""
        c, b = self.client, self.body
        movable = [
            j
            for j in range(pb.getNumJoints(b, physicsClientId=c))
            if pb.getJointInfo(b, j, physicsClientId=c)[2] != pb.JOINT_FIXED
        ]
        if self.is_static():
            if movable:
                recorded.setJointMotorControlArray(
                    b, movable, pb.VELOCITY_CONTROL, forces=[0.0] * len(movable), physicsClientId=c
                )
            return
        names = {self._joint_index(n): q for n, q in self.joint_targets.items()}
        for j in range(pb.getNumJoints(self.body, physicsClientId=self.client)):
            if pb.getJointInfo(self.body, j, physicsClientId=self.client)[2] != pb.JOINT_FIXED:
                recorded.setJointMotorControl2(
                    self.body,
                    j,
                    pb.POSITION_CONTROL,
                    targetPosition=float(names.get(j, 0.0)),
                    force=1e4,
                    physicsClientId=self.client,
                )

    def link(self, name: str) -> int:
        return link_index(self.body, name, self.client)

    def links_with_shapes(self) -> list[int]:
        c, b = self.client, self.body
        return [
            j
            for j in range(-1, pb.getNumJoints(b, physicsClientId=c))
            if pb.getCollisionShapeData(b, j, physicsClientId=c)
        ]

    def hand_links(self) -> list[int]:
        """Link indices of the receiving hand and the sphere links attached to them."""
        names = set(HAND_LINKS[self.config.hand])
        out = []
        for j in range(pb.getNumJoints(self.body, physicsClientId=self.client)):
            child = pb.getJointInfo(self.body, j, physicsClientId=self.client)[12].decode()
            if child in names or child.split("---")[0] in names:
                out.append(j)
        return out

    def _margin(self) -> float:
        c, b = self.client, self.body
        probe = self.link(SPHERE_PROBE)
        radius = pb.getCollisionShapeData(b, probe, physicsClientId=c)[0][3][0]
        lo, hi = aabb(b, probe, c)
        return float((hi - lo)[0] / 2 - radius)

    def _measure(self, scale: float, stature_m: float | None = None) -> FigureMeasurements:
        """Measure with the base frame at the world origin (so world = base frame), in the
        current posture; `stature_m`: the standing height measured before posing."""
        c, b = self.client, self.body
        margin = self._margin()
        boxes = [aabb(b, j, c) for j in self.links_with_shapes()]
        lowest = min(lo[2] for lo, _ in boxes) + margin
        top = max(hi[2] for _, hi in boxes) - margin
        head_lo, head_hi = aabb(b, self.link(HEAD), c)
        head_lo, head_hi = head_lo + margin, head_hi - margin
        names = [
            ("right_shoulder", RIGHT_SHOULDER),
            ("right_elbow", RIGHT_ELBOW),
            ("right_wrist", RIGHT_WRIST),
            ("right_hand_tip", RIGHT_HAND_TIP),
            ("left_shoulder", LEFT_SHOULDER),
            ("left_elbow", LEFT_ELBOW),
            ("left_wrist", LEFT_WRIST),
            ("hip", RIGHT_HIP),
        ]
        origin = {k: get_T_world_link(b, self.link(n), c)[:3, 3] for k, n in names}
        origin["left_hand_tip"] = origin["left_wrist"] + MIRROR_X @ (
            origin["right_hand_tip"] - origin["right_wrist"]
        )
        head_centre = 0.5 * (head_lo + head_hi)
        # front face of the head box along the facing direction (-y): its min y
        eye = np.array([head_centre[0], head_lo[1], head_centre[2]])
        points = {
            **origin,
            "eye": eye,
            "head_top": np.array([*head_centre[:2], head_hi[2]]),
            "head_bottom": np.array([*head_centre[:2], head_lo[2]]),
        }
        if self.config.posture == "seated" and stature_m is not None:
            # thighs' underside on the seat; the soles wherever the shanks put them. The
            # thighs are measured on their end spheres (exact, unlike a turned mesh's AABB).
            spheres = [
                j
                for j in self.links_with_shapes()
                if self._link_name(j).split("---")[0] in THIGH_LINKS and "---" in self._link_name(j)
            ]
            z_r = [
                (
                    get_T_world_link(b, j, c)[2, 3],
                    pb.getCollisionShapeData(b, j, physicsClientId=c)[0][3][0],
                )
                for j in spheres
            ]
            under = min(z - r for z, r in z_r)
            lap = max(z + r for z, r in z_r)
            base_z = SEAT_HEIGHT_M - under
            feet = float(lowest + base_z)
            return FigureMeasurements(
                scale, float(base_z), float(stature_m), points, feet, float(lap + base_z)
            )
        # The base sits at -lowest above the floor when the feet touch z = 0.
        height = float(top - lowest) if stature_m is None else float(stature_m)
        return FigureMeasurements(scale, float(-lowest), height, points, 0.0)

    def _link_name(self, j: int) -> str:
        if j == -1:
            return pb.getBodyInfo(self.body, physicsClientId=self.client)[0].decode()
        return pb.getJointInfo(self.body, j, physicsClientId=self.client)[12].decode()

    def _make_chair(self) -> int:
        """A static chair under the thighs: a solid seat block from the floor to 0.45 m and a
        backrest behind the pelvis, both in the receiver's frame."""
        c, T = self.client, self.T_world_base
        pts = self.measurements.points_base
        fwd = FORWARD_BASE
        hip = pts["hip"]
        depth, width = CHAIR_SEAT_M
        # the seat's back edge a little behind the hip joint, extending forward under the thighs
        back_y = hip[1] + 0.12  # base-frame y grows backwards (forward is -y)
        seat_centre = np.array([0.0, back_y - depth / 2, 0.0])
        half_seat = [width / 2, depth / 2, SEAT_HEIGHT_M / 2]
        half_back = [width / 2, 0.03, CHAIR_BACK_HEIGHT_M / 2]
        floor_z = -self.measurements.base_z_m  # base frame
        seat_pos = seat_centre + np.array([0, 0, floor_z + SEAT_HEIGHT_M / 2])
        back_pos = np.array([0.0, back_y + 0.03, floor_z + SEAT_HEIGHT_M + CHAIR_BACK_HEIGHT_M / 2])
        del fwd
        shapes, visuals, positions = [], [], []
        for half, pos in ((half_seat, seat_pos), (half_back, back_pos)):
            shapes.append(pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c))
            visuals.append(
                pb.createVisualShape(
                    pb.GEOM_BOX, halfExtents=half, rgbaColor=CHAIR_RGBA, physicsClientId=c
                )
            )
            positions.append(apply(T, pos[None])[0])
        R = T[:3, :3]
        from contacthandover.transforms import pos_quat_xyzw_from_T

        _, quat = pos_quat_xyzw_from_T(make_T(R, [0, 0, 0]))
        return pb.createMultiBody(
            0,
            shapes[0],
            visuals[0],
            positions[0].tolist(),
            quat,
            linkMasses=[0],
            linkCollisionShapeIndices=[shapes[1]],
            linkVisualShapeIndices=[visuals[1]],
            linkPositions=[(R.T @ (positions[1] - positions[0])).tolist()],
            linkOrientations=[[0, 0, 0, 1]],
            linkInertialFramePositions=[[0, 0, 0]],
            linkInertialFrameOrientations=[[0, 0, 0, 1]],
            linkParentIndices=[0],
            linkJointTypes=[pb.JOINT_FIXED],
            linkJointAxis=[[0, 0, 1]],
            physicsClientId=c,
        )

    @property
    def bodies(self) -> list[int]:
        """The figure and, seated, its chair (for hiding and obstacle lists)."""
        return [self.body] + ([self.chair] if self.chair is not None else [])

    def landmarks_world(self) -> dict[str, list[float]]:
        """Named landmarks of the posed figure, world frame (for scene.json)."""
        m, T = self.measurements, self.T_world_base
        return {k: apply(T, v[None])[0].tolist() for k, v in m.points_base.items()}

    def model(self) -> HumanModel:
        """The `HumanModel` of the figure where it stands (or sits) now (world frame); the arm
        landmarks are the reaching hand's."""
        m, T = self.measurements, self.T_world_base
        p = {k: apply(T, v[None])[0] for k, v in m.points_base.items()}
        side = self.config.hand
        mass = self.config.mass_kg
        forward = apply_rot(T, FORWARD_BASE[None])[0]
        right = apply_rot(T, RIGHT_BASE[None])[0]
        floor_z = 0.0 if self.config.posture == "seated" else T[2, 3] - m.base_z_m
        sh, el, wr, tip = (p[f"{side}_{k}"] for k in ("shoulder", "elbow", "wrist", "hand_tip"))
        return HumanModel.from_landmarks(
            shoulder_world=sh,
            elbow_world=el,
            wrist_world=wr,
            hand_tip_world=tip,
            waist_z_m=float(p["hip"][2]),
            floor_z_m=floor_z,
            mass_kg=mass,
            T_world_base=T.copy(),
            height_m=m.height_m,
            eye_world=p["eye"],
            forward_world=forward,
            right_world=right,
            hand=side,
            posture=self.config.posture,
            max_shoulder_torque_nm=self.config.max_shoulder_torque_nm,
            lap_height_m=m.lap_height_m,
        )

    def record(self) -> dict:
        """The receiver as scene.json and result.json record it."""
        return {
            "preset": self.config.preset,
            "parameters": self.config.to_json(),
            "T_world_base": self.T_world_base.tolist(),
            "landmarks_world": self.landmarks_world(),
            "feet_above_floor_m": self.measurements.feet_above_floor_m,
            "lap_height_m": self.measurements.lap_height_m,
            "seat_height_m": SEAT_HEIGHT_M if self.chair is not None else None,
        }

    def winter_comparison(self) -> dict[str, tuple[float, float]]:
        """Landmark heights and segment lengths, measured vs Winter's ratios (metres);
        meaningful for the standing posture."""
        m = self.measurements
        H = m.height_m
        z = {k: float(v[2] + m.base_z_m) for k, v in m.points_base.items()}
        hm = self.model()
        side = self.config.hand
        keys = {
            "shoulder": f"{side}_shoulder",
            "elbow": f"{side}_elbow",
            "wrist": f"{side}_wrist",
            "eye": "eye",
            "hip": "hip",
        }
        out = {k: (z[n], WINTER_HEIGHT_RATIO[k] * H) for k, n in keys.items()}
        out.update(
            {
                "upper_arm": (hm.upper_arm_m, WINTER_LENGTH_RATIO["upper_arm"] * H),
                "forearm": (hm.forearm_m, WINTER_LENGTH_RATIO["forearm"] * H),
                "hand": (hm.hand_m, WINTER_LENGTH_RATIO["hand"] * H),
            }
        )
        return out
