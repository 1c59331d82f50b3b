"""The receiver's body as later stages need it: landmarks and segment parameters, world frame.

Filled by `contacthandover.sim.human` from the loaded figure (lengths and landmark heights
are measured on the figure; segment masses come from an anthropometric table) and read by
delivery and evaluation, which never touch the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HumanModel:
    """All points are (3,) float metres in the world frame; z up.

    ``T_world_base``: the figure's base pose; ``forward_world``: unit horizontal vector the
    person faces; ``right_world``: unit horizontal vector to the person's right. The arm
    landmarks and lengths are those of the reaching arm (``hand``); heights are above the
    floor in the current posture.
    """

    T_world_base: np.ndarray
    height_m: float
    mass_kg: float
    shoulder_world: np.ndarray  # the reaching arm's (``hand``) shoulder joint centre
    elbow_world: np.ndarray  # its elbow
    wrist_world: np.ndarray  # its wrist
    hand_world: np.ndarray  # its hand centre (grip point)
    eye_world: np.ndarray  # mid-point between the eyes, half-way up the head
    waist_height_m: float
    shoulder_height_m: float
    upper_arm_m: float
    forearm_m: float
    hand_m: float
    upper_arm_kg: float
    forearm_kg: float
    hand_kg: float
    forward_world: np.ndarray
    right_world: np.ndarray
    hand: str = "right"  # the reaching hand: "right" or "left"
    posture: str = "standing"  # "standing" or "seated"
    max_shoulder_torque_nm: float = 20.0  # the static shoulder torque the receiver accepts
    lap_height_m: float | None = None  # seated: top of the thighs above the floor; else None

    @property
    def arm_length_m(self) -> float:
        """Shoulder to hand centre with the arm straight (upper arm + forearm + half hand)."""
        return self.upper_arm_m + self.forearm_m + 0.5 * self.hand_m

    def to_json(self) -> dict:
        out = {}
        for key, value in self.__dict__.items():
            out[key] = value.tolist() if isinstance(value, np.ndarray) else value
        out["arm_length_m"] = self.arm_length_m
        return out
