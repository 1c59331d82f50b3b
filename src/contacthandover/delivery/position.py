"""The ergonomic handover point: a grid search over the receiver's shoulder and elbow angles.

Shoulder and elbow flexion are swept over their ranges (`ArmConfig`) in ``step_deg`` steps;
a configuration is a candidate when its hand centre lies strictly below the shoulder and above
the waist (world z; seated, above the top of the thighs plus ``lap_clearance_m``). Over the
candidates, ``f_torque`` and ``f_disp`` are normalised by their maxima and
``f_total = (1 - alpha) f_torque + alpha f_disp``; the argmin's hand centre (world) is the
handover point. Everything comes from the `HumanModel`, so a taller, shorter or seated person
gets a different point. Conventions: `contacthandover.delivery.arm`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from contacthandover.delivery.arm import (
    ArmConfig,
    PlanarArm,
    normalise_by_max,
    raw_displacement_cost,
    raw_torque_cost,
    total_cost,
)
from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel

BOUNDARY_M = 1e-9


@dataclass(frozen=True)
class PositionConfig:
    """``alpha`` weighs displacement against torque (in [0, 1]; the paper does not give it;
    0.5); ``step_deg`` the grid step of both angles (0.1..90 deg); ``lap_clearance_m`` (>= 0,
    see below); ``arm`` the joint ranges and anthropometry."""

    alpha: float = 0.5
    step_deg: float = 5.0
    # seated: the hand centre (the handover point) at least this above the thighs, room for
    # half a held object (~7 cm), the 5 cm body clearance and a receiver's hand beneath it
    lap_clearance_m: float = 0.15
    arm: ArmConfig = field(default_factory=ArmConfig)

    def __post_init__(self) -> None:
        if not 0.0 <= self.alpha <= 1.0:
            raise InputError(f"handover alpha {self.alpha} must lie in [0, 1]")
        if not 0.1 <= self.step_deg <= 90:  # 0.1 deg: a 1,800 x 1,450 grid already
            raise InputError(f"handover grid step_deg {self.step_deg} deg must be in 0.1..90")
        if not (np.isfinite(self.lap_clearance_m) and self.lap_clearance_m >= 0):
            raise InputError(
                f"handover lap_clearance_m must be a finite number >= 0 (m), got "
                f"{self.lap_clearance_m}"
            )


@dataclass(frozen=True)
class CandidateGrid:
    """All grid configurations: ``shoulder_rad``/``elbow_rad`` (S, E) meshgrid ('ij'),
    ``hand_uz`` (S, E, 2) planar hand centres (m, shoulder-relative), ``valid`` (S, E) bool
    (below shoulder, above waist), torques (S, E) N m, and over the valid cells the normalised
    costs (NaN elsewhere)."""

    shoulder_rad: np.ndarray
    elbow_rad: np.ndarray
    hand_uz: np.ndarray
    valid: np.ndarray
    tau_shoulder: np.ndarray
    tau_elbow: np.ndarray
    f_torque: np.ndarray
    f_disp: np.ndarray
    f_total: np.ndarray


@dataclass(frozen=True)
class HandoverPosition:
    """The chosen handover point: ``position_world`` (3,) metres, the arm angles (deg), the
    costs there, the torques (N m), ``alpha``, the object mass used and the candidate count."""

    position_world: np.ndarray
    shoulder_deg: float
    elbow_deg: float
    f_torque: float
    f_disp: float
    f_total: float
    tau_shoulder_nm: float
    tau_elbow_nm: float
    alpha: float
    object_mass_kg: float
    n_candidates: int
    n_grid: int

    def to_json(self) -> dict:
        out = dict(self.__dict__)
        out["position_world"] = self.position_world.tolist()
        return out


def _angles(range_deg: tuple[float, float], step_deg: float) -> np.ndarray:
    lo, hi = range_deg
    n = int(np.floor((hi - lo) / step_deg + 1e-9)) + 1
    return np.deg2rad(lo + step_deg * np.arange(n))


def evaluate_grid(
    arm: PlanarArm, object_mass_kg: float = 0.0, config: PositionConfig = PositionConfig()
) -> CandidateGrid:
    """Costs of every shoulder x elbow grid configuration (vectorised)."""
    cfg = config.arm
    ts, te = np.meshgrid(
        _angles(cfg.shoulder_range_deg, config.step_deg),
        _angles(cfg.elbow_range_deg, config.step_deg),
        indexing="ij",
    )
    hand = arm.joint_points(ts, te)["hand"]
    hand_z_world = arm.shoulder_world[2] + hand[..., 1]
    # strictly below / above, with a 1 nm margin so that a hand level with the shoulder (e.g.
    # the arm horizontal) is excluded whatever the rounding
    valid = (hand[..., 1] < -BOUNDARY_M) & (hand_z_world > arm.waist_z_world + BOUNDARY_M)
    tau_s, tau_e = arm.gravity_torques(ts, te, object_mass_kg, cfg)
    nan = np.full(ts.shape, np.nan)
    f_t, f_d, f = nan.copy(), nan.copy(), nan.copy()
    if valid.any():
        f_t[valid] = normalise_by_max(raw_torque_cost(tau_s[valid], tau_e[valid]))
        f_d[valid] = normalise_by_max(raw_displacement_cost(ts[valid], te[valid], cfg))
        f[valid] = total_cost(f_t[valid], f_d[valid], config.alpha)
    return CandidateGrid(ts, te, hand, valid, tau_s, tau_e, f_t, f_d, f)


def handover_position(
    human: HumanModel, object_mass_kg: float = 0.0, config: PositionConfig = PositionConfig()
) -> HandoverPosition:
    """The argmin of f_total over the valid grid (first in shoulder-major grid order on ties).
    `InputError` if no configuration puts the hand between waist and shoulder (e.g. a waist
    given above the shoulder)."""
    arm = PlanarArm.from_human(human, config.lap_clearance_m)
    grid = evaluate_grid(arm, object_mass_kg, config)
    if not grid.valid.any():
        raise InputError(
            f"no arm configuration puts the hand between the waist (z={arm.waist_z_world:.2f} m) "
            f"and the shoulder (z={arm.shoulder_world[2]:.2f} m); check the human model"
        )
    flat = np.where(grid.valid, grid.f_total, np.inf).ravel()
    i, j = np.unravel_index(int(np.argmin(flat)), grid.valid.shape)
    return HandoverPosition(
        position_world=arm.to_world(grid.hand_uz[i, j]),
        shoulder_deg=round(float(np.rad2deg(grid.shoulder_rad[i, j])), 9),
        elbow_deg=round(float(np.rad2deg(grid.elbow_rad[i, j])), 9),
        f_torque=float(grid.f_torque[i, j]),
        f_disp=float(grid.f_disp[i, j]),
        f_total=float(grid.f_total[i, j]),
        tau_shoulder_nm=float(grid.tau_shoulder[i, j]),
        tau_elbow_nm=float(grid.tau_elbow[i, j]),
        alpha=config.alpha,
        object_mass_kg=float(object_mass_kg),
        n_candidates=int(grid.valid.sum()),
        n_grid=int(grid.valid.size),
    )


def load_failure(position: HandoverPosition, human: HumanModel) -> str | None:
    """Why the receiver cannot take the object at `position` (None: they can): the static
    shoulder torque there, object included, above the receiver's ``max_shoulder_torque_nm``."""
    if position.tau_shoulder_nm > human.max_shoulder_torque_nm:
        return (
            f"object too heavy for the receiver: {position.object_mass_kg:.2f} kg needs "
            f"{position.tau_shoulder_nm:.1f} N m at the {human.posture} receiver's shoulder "
            f"(limit {human.max_shoulder_torque_nm:.1f} N m)"
        )
    return None
