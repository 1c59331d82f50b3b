"""The receiver's right arm as a planar chain (upper arm, forearm, hand) and its comfort cost.

**Plane.** The reaching motion lies in the vertical plane through the right shoulder spanned by
the person's ``forward_world`` and world +z. A point in it is ``(u, z)``: u metres forward of
the shoulder, z metres above it.

**Angles** (radians inside, degrees only in configs and reports):

- shoulder flexion ``theta_s``: the upper arm's angle from the downward vertical, positive
  forward (arm hanging = 0, pointing forward horizontally = 90 deg, straight up = 180 deg);
- elbow flexion ``theta_e``: the forearm's angle relative to the upper arm, straight arm = 0,
  positive bending the forearm forward/up; the forearm's angle from the downward vertical is
  ``theta_s + theta_e``. The wrist is neutral: the hand continues the forearm.

**Ranges of motion** (defaults): shoulder flexion 0..180 deg and elbow flexion 0..145 deg, the
normal active ranges of common clinical tables (e.g. the American Academy of Orthopaedic
Surgeons' values, shoulder flexion 180 deg, elbow flexion about 145-150 deg). Shoulder
extension (hand behind the body) is left out: it never helps a handover in front. The mid-range
angles are the paper's, shoulder 67.5 deg and elbow 62.5 deg; note that they are not the
midpoints of these ranges (67.5 is the midpoint of -45..180, i.e. flexion plus extension).

**Masses.** Segment masses come from `HumanModel` (Winter's fractions of body mass); centres of
mass lie on the segment at Winter's fractions from the proximal end: upper arm 0.436, forearm
0.430, hand 0.506. The object's mass sits at the hand centre (half the hand length from the
wrist, `HumanModel.hand_world`'s definition), which is also the handover point.

**Torques.** Static gravity torque at a joint = g * sum over the distal masses of mass times
its horizontal lever arm (u distance from the joint); ``f_torque`` = tau_s^2 + tau_e^2 and
``f_disp`` = (theta_mid_s - theta_s)^2 + (theta_mid_e - theta_e)^2 (rad^2), each divided by its
maximum over the candidates by the position search.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel

GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class ArmConfig:
    """Joint ranges and mid-range angles (degrees, each in -180..180, lower <= upper),
    Winter's centre-of-mass fractions (from the proximal end, in [0, 1]) and gravity (m/s^2,
    > 0)."""

    shoulder_range_deg: tuple[float, float] = (0.0, 180.0)
    elbow_range_deg: tuple[float, float] = (0.0, 145.0)
    shoulder_mid_deg: float = 67.5
    elbow_mid_deg: float = 62.5
    com_upper_arm: float = 0.436
    com_forearm: float = 0.430
    com_hand: float = 0.506
    gravity_m_s2: float = GRAVITY_M_S2

    def __post_init__(self) -> None:
        for name, mid in (
            ("shoulder_range_deg", "shoulder_mid_deg"),
            ("elbow_range_deg", "elbow_mid_deg"),
        ):
            bounds = getattr(self, name)
            if len(bounds) != 2 or not all(np.isfinite(v) and -180 <= v <= 180 for v in bounds):
                raise InputError(
                    f"ArmConfig.{name} must be (lower, upper), two angles in -180..180 deg, "
                    f"got {bounds}"
                )
            lo, hi = bounds
            if not lo <= hi:
                raise InputError(f"ArmConfig.{name} = {(lo, hi)}: lower bound above upper")
            v = getattr(self, mid)
            if not (np.isfinite(v) and -180 <= v <= 180):
                raise InputError(f"ArmConfig.{mid} must be an angle in -180..180 deg, got {v}")
        for name in ("com_upper_arm", "com_forearm", "com_hand"):
            if not 0 <= getattr(self, name) <= 1:
                raise InputError(
                    f"ArmConfig.{name} must be a fraction of the segment in [0, 1], got "
                    f"{getattr(self, name)}"
                )
        if not (np.isfinite(self.gravity_m_s2) and self.gravity_m_s2 > 0):
            raise InputError(
                f"ArmConfig.gravity_m_s2 must be a finite number > 0, got {self.gravity_m_s2}"
            )


@dataclass(frozen=True)
class PlanarArm:
    """The receiver's reaching arm in its plane: the segments (lengths in m, masses in kg) are
    the `HumanModel`'s own (``human``, the one definition of the arm), the plane sits at its
    shoulder and faces ``forward_world`` (3,) unit horizontal; ``waist_z_world``: the lower
    bound for handover candidates, world z (m)."""

    human: HumanModel
    forward_world: np.ndarray
    waist_z_world: float

    @property
    def shoulder_world(self) -> np.ndarray:
        return np.asarray(self.human.shoulder_world, dtype=float)

    @classmethod
    def from_human(cls, human: HumanModel, lap_clearance_m: float = 0.03) -> PlanarArm:
        """The arm of a `HumanModel`; the waist's world z is the floor (shoulder z minus shoulder
        height) plus the waist height. Seated (``lap_height_m`` set) the lower bound is the
        higher of the waist and the top of the thighs plus `lap_clearance_m`, so the object is
        not handed over inside the lap."""
        fwd = np.asarray(human.forward_world, dtype=float).copy()
        fwd[2] = 0.0
        norm = np.linalg.norm(fwd)
        if norm < 1e-9:
            raise InputError("human forward_world is vertical or zero; it must be horizontal")
        floor_z = float(human.shoulder_world[2]) - human.shoulder_height_m
        lengths = (human.upper_arm_m, human.forearm_m, human.hand_m)
        masses = (human.upper_arm_kg, human.forearm_kg, human.hand_kg)
        if min(lengths) <= 0 or min(masses) < 0:
            raise InputError(f"arm segment lengths {lengths} m / masses {masses} kg must be > 0")
        lower = human.waist_height_m
        if human.lap_height_m is not None:
            lower = max(lower, human.lap_height_m + lap_clearance_m)
        return cls(human, fwd / norm, float(floor_z + lower))

    def joint_points(self, theta_s: np.ndarray, theta_e: np.ndarray) -> dict[str, np.ndarray]:
        """Planar (u, z) positions relative to the shoulder, each (..., 2) metres: ``elbow``,
        ``wrist``, ``hand`` (hand centre = handover point) for angles in radians."""
        theta_s = np.asarray(theta_s, dtype=float)
        phi = theta_s + np.asarray(theta_e, dtype=float)
        a = np.stack([np.sin(theta_s), -np.cos(theta_s)], -1)  # upper arm direction
        b = np.stack([np.sin(phi), -np.cos(phi)], -1)  # forearm and hand direction
        elbow = self.human.upper_arm_m * a
        wrist = elbow + self.human.forearm_m * b
        return {"elbow": elbow, "wrist": wrist, "hand": wrist + 0.5 * self.human.hand_m * b}

    def to_world(self, uz: np.ndarray) -> np.ndarray:
        """(..., 2) planar points -> (..., 3) world points."""
        uz = np.asarray(uz, dtype=float)
        up = np.array([0.0, 0.0, 1.0])
        return self.shoulder_world + uz[..., :1] * self.forward_world + uz[..., 1:2] * up

    def gravity_torques(
        self,
        theta_s: np.ndarray,
        theta_e: np.ndarray,
        object_mass_kg: float = 0.0,
        config: ArmConfig = ArmConfig(),
    ) -> tuple[np.ndarray, np.ndarray]:
        """Static gravity torques (N m) at shoulder and elbow, each shaped like the angles.
        Positive: gravity pulls the arm down-forward of the joint (flexors must hold it)."""
        if object_mass_kg < 0 or not np.isfinite(object_mass_kg):
            raise InputError(f"object mass {object_mass_kg} kg must be a finite number >= 0")
        theta_s = np.asarray(theta_s, dtype=float)
        phi = theta_s + np.asarray(theta_e, dtype=float)
        su, fu = np.sin(theta_s), np.sin(phi)  # horizontal components of the unit segments
        h = self.human
        L1, L2, Lh = h.upper_arm_m, h.forearm_m, h.hand_m
        m1, m2, mh = h.upper_arm_kg, h.forearm_kg, h.hand_kg
        # horizontal lever arms from the elbow
        u_forearm = config.com_forearm * L2 * fu
        u_hand = (L2 + config.com_hand * Lh) * fu
        u_object = (L2 + 0.5 * Lh) * fu
        tau_e = (
            self.human.forearm_kg * u_forearm
            + self.human.hand_kg * u_hand
            + object_mass_kg * u_object
        )
        u_elbow = L1 * su
        tau_s = m1 * config.com_upper_arm * L1 * su + tau_e + (m2 + mh + object_mass_kg) * u_elbow
        g = config.gravity_m_s2
        return g * tau_s, g * tau_e


def raw_torque_cost(tau_s: np.ndarray, tau_e: np.ndarray) -> np.ndarray:
    """Sum of squared joint torques (N^2 m^2), before normalisation."""
    return np.asarray(tau_s) ** 2 + np.asarray(tau_e) ** 2


def raw_displacement_cost(
    theta_s: np.ndarray, theta_e: np.ndarray, config: ArmConfig = ArmConfig()
) -> np.ndarray:
    """Sum of squared deviations (rad^2) from the mid-range angles, before normalisation."""
    ds = np.deg2rad(config.shoulder_mid_deg) - np.asarray(theta_s, dtype=float)
    de = np.deg2rad(config.elbow_mid_deg) - np.asarray(theta_e, dtype=float)
    return ds**2 + de**2


def normalise_by_max(values: np.ndarray) -> np.ndarray:
    """values / max(values) (all-zero input stays zero)."""
    values = np.asarray(values, dtype=float)
    top = values.max() if values.size else 0.0
    return values / top if top > 0 else np.zeros_like(values)


def total_cost(f_torque: np.ndarray, f_disp: np.ndarray, alpha: float) -> np.ndarray:
    """f_total = (1 - alpha) f_torque + alpha f_disp."""
    return (1.0 - alpha) * np.asarray(f_torque) + alpha * np.asarray(f_disp)
