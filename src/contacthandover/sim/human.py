"""The standing receiver: load the human figure scaled to a height and measure a
`HumanModel` on it.

The figure (``human/human.urdf``) faces -y in its base frame (toes at -y), so its right is
-x. Its right arm is the chain ``joint11`` (shoulder, at ``link11``'s origin) ... ``joint14``
(elbow) ... ``joint16`` (wrist) ... ``end_effector_link`` (tip of the hand); the right hip is
``joint29``. Landmarks are the link-frame origins of these joints, measured on the loaded
figure; heights and the eye come from link bounding boxes (less PyBullet's AABB margin).

Definitions (stated once, used everywhere):

* height: floor to the top of the head (bounding box of all links);
* waist height: the hip-joint centre (``joint29``), Winter's "greater trochanter" landmark
  at 0.530 H;
* eye: half-way up the head link's bounding box, centred left-right, on the front face of
  the head's box (so a camera there is not inside the head mesh);
* hand centre: half-way from the wrist to the hand tip; hand length: wrist to tip;
* segment masses: Winter (2009), "Biomechanics and Motor Control of Human Movement", table
  4.1 — upper arm 0.028, forearm 0.016, hand 0.006 of the body mass (default 70 kg).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb

from contacthandover.human_model import HumanModel
from contacthandover.sim._pb import aabb, get_T_world_link, link_index, load_urdf, set_T_world_base
from contacthandover.transforms import apply, apply_rot, make_T, rot_z

# Winter's segment mass fractions (of body mass) and length / landmark ratios (of height).
WINTER_MASS_FRACTION = {"upper_arm": 0.028, "forearm": 0.016, "hand": 0.006}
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
SPHERE_PROBE = "link17"  # a link whose collision shape is one sphere: measures the AABB margin
NOMINAL_SCALE = 0.979  # ~1.70 m; refined by measurement
FORWARD_BASE = np.array([0.0, -1.0, 0.0])  # the way the figure faces, in its base frame
RIGHT_BASE = np.array([-1.0, 0.0, 0.0])


@dataclass(frozen=True)
class HumanConfig:
    """The receiver's stature, body mass and where it stands relative to the robot."""

    height_m: float = 1.70
    mass_kg: float = 70.0
    distance_behind_robot_m: float = 2.0


@dataclass(frozen=True)
class FigureMeasurements:
    """Landmarks in the figure's base frame (metres) with the base at height `base_z_m`."""

    scale: float
    base_z_m: float
    height_m: float
    points_base: dict  # name -> (3,) base frame


class HumanFigure:
    """The loaded figure in a client, standing on the floor (z = 0) at a planar pose."""

    def __init__(
        self,
        client: int,
        urdf_path: Path,
        config: HumanConfig = HumanConfig(),
        x_m: float = 0.0,
        y_m: float = 0.0,
        facing_yaw_rad: float = 0.0,
    ):
        """`facing_yaw_rad`: world yaw of the direction the person faces (0 = +x)."""
        if not 0.5 <= config.height_m <= 2.5:
            from contacthandover.errors import InputError

            raise InputError(f"human height {config.height_m} m is outside 0.5..2.5 m")
        self.client, self.urdf_path, self.config = client, Path(urdf_path), config
        # Measure at the nominal scale, rescale to the requested height, measure again.
        self.body = self._load(NOMINAL_SCALE)
        first = self._measure(NOMINAL_SCALE)
        pb.removeBody(self.body, physicsClientId=client)
        scale = NOMINAL_SCALE * config.height_m / first.height_m
        self.body = self._load(scale)
        self.measurements = self._measure(scale)
        # The figure's forward is -y in its base frame: base yaw = facing yaw + pi/2.
        self.T_world_base = make_T(
            rot_z(facing_yaw_rad + np.pi / 2), [x_m, y_m, self.measurements.base_z_m]
        )
        set_T_world_base(self.body, self.T_world_base, client)
        self._hold_joints()

    def _load(self, scale: float) -> int:
        body = load_urdf(self.urdf_path, self.client, useFixedBase=True, globalScaling=scale)
        set_T_world_base(body, np.eye(4), self.client)
        return body

    def _hold_joints(self) -> None:
        for j in range(pb.getNumJoints(self.body, physicsClientId=self.client)):
            if pb.getJointInfo(self.body, j, physicsClientId=self.client)[2] != pb.JOINT_FIXED:
                pb.setJointMotorControl2(
                    self.body,
                    j,
                    pb.POSITION_CONTROL,
                    targetPosition=0.0,
                    force=1e4,
                    physicsClientId=self.client,
                )

    def link(self, name: str) -> int:
        return link_index(self.body, name, self.client)

    def _measure(self, scale: float) -> FigureMeasurements:
        """Measure with the base frame at the world origin (so world = base frame)."""
        c, b = self.client, self.body
        probe = self.link(SPHERE_PROBE)
        radius = pb.getCollisionShapeData(b, probe, physicsClientId=c)[0][3][0]
        lo, hi = aabb(b, probe, c)
        margin = float((hi - lo)[0] / 2 - radius)
        links = [
            j
            for j in range(-1, pb.getNumJoints(b, physicsClientId=c))
            if pb.getCollisionShapeData(b, j, physicsClientId=c)
        ]
        boxes = [aabb(b, j, c) for j in links]
        floor = min(lo[2] for lo, _ in boxes) + margin
        top = max(hi[2] for _, hi in boxes) - margin
        head_lo, head_hi = aabb(b, self.link(HEAD), c)
        head_lo, head_hi = head_lo + margin, head_hi - margin
        origin = {
            k: get_T_world_link(b, self.link(n), c)[:3, 3]
            for k, n in (
                ("shoulder", RIGHT_SHOULDER),
                ("elbow", RIGHT_ELBOW),
                ("wrist", RIGHT_WRIST),
                ("hand_tip", RIGHT_HAND_TIP),
                ("hip", RIGHT_HIP),
            )
        }
        head_centre = 0.5 * (head_lo + head_hi)
        # front face of the head box along the facing direction (-y): its min y
        eye = np.array([head_centre[0], head_lo[1], head_centre[2]])
        points = {
            **origin,
            "eye": eye,
            "head_top": np.array([*head_centre[:2], head_hi[2]]),
            "head_bottom": np.array([*head_centre[:2], head_lo[2]]),
        }
        # The base sits at -floor above the floor when the feet touch z = 0.
        return FigureMeasurements(scale, float(-floor), float(top - floor), points)

    def model(self) -> HumanModel:
        """The `HumanModel` of the figure where it stands now (world frame)."""
        m, T = self.measurements, self.T_world_base
        p = {k: apply(T, v[None])[0] for k, v in m.points_base.items()}
        mass = self.config.mass_kg
        forward = apply_rot(T, FORWARD_BASE[None])[0]
        right = apply_rot(T, RIGHT_BASE[None])[0]
        floor_z = T[2, 3] - m.base_z_m
        return HumanModel(
            T_world_base=T.copy(),
            height_m=m.height_m,
            mass_kg=mass,
            shoulder_world=p["shoulder"],
            elbow_world=p["elbow"],
            wrist_world=p["wrist"],
            hand_world=0.5 * (p["wrist"] + p["hand_tip"]),
            eye_world=p["eye"],
            waist_height_m=float(p["hip"][2] - floor_z),
            shoulder_height_m=float(p["shoulder"][2] - floor_z),
            upper_arm_m=float(np.linalg.norm(p["shoulder"] - p["elbow"])),
            forearm_m=float(np.linalg.norm(p["elbow"] - p["wrist"])),
            hand_m=float(np.linalg.norm(p["wrist"] - p["hand_tip"])),
            upper_arm_kg=WINTER_MASS_FRACTION["upper_arm"] * mass,
            forearm_kg=WINTER_MASS_FRACTION["forearm"] * mass,
            hand_kg=WINTER_MASS_FRACTION["hand"] * mass,
            forward_world=forward,
            right_world=right,
        )

    def winter_comparison(self) -> dict[str, tuple[float, float]]:
        """Landmark heights and segment lengths, measured vs Winter's ratios (metres)."""
        m = self.measurements
        H = m.height_m
        z = {k: float(v[2] + m.base_z_m) for k, v in m.points_base.items()}
        hm = self.model()
        out = {
            k: (z[k], WINTER_HEIGHT_RATIO[k] * H)
            for k in ("shoulder", "elbow", "wrist", "eye", "hip")
        }
        out.update(
            {
                "upper_arm": (hm.upper_arm_m, WINTER_LENGTH_RATIO["upper_arm"] * H),
                "forearm": (hm.forearm_m, WINTER_LENGTH_RATIO["forearm"] * H),
                "hand": (hm.hand_m, WINTER_LENGTH_RATIO["hand"] * H),
            }
        )
        return out
