"""A receiver built from Winter's ratios (no simulator needed), shared by the delivery tests."""

from __future__ import annotations

import numpy as np

from contacthandover.human_model import HumanModel


def winter_human(
    height_m: float = 1.70,
    mass_kg: float = 70.0,
    seat_drop_m: float = 0.0,
    base_xy=(0.0, 2.0),
    yaw_forward=(0.0, -1.0),
) -> HumanModel:
    """A person of `height_m` standing at `base_xy` facing `yaw_forward` (horizontal); with
    `seat_drop_m` > 0 the whole upper body is lowered by that much (a seated person)."""
    H = height_m
    fwd = np.array([*yaw_forward, 0.0]) / np.linalg.norm(yaw_forward)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    base = np.array([*base_xy, 0.0])
    sh_z = 0.818 * H - seat_drop_m
    shoulder = base + 0.129 * H * right + [0, 0, sh_z]
    L1, L2, Lh = 0.186 * H, 0.146 * H, 0.108 * H
    return HumanModel(
        T_world_base=np.eye(4),
        height_m=H,
        mass_kg=mass_kg,
        shoulder_world=shoulder,
        elbow_world=shoulder - [0, 0, L1],
        wrist_world=shoulder - [0, 0, L1 + L2],
        hand_world=shoulder - [0, 0, L1 + L2 + Lh / 2],
        eye_world=base + [0, 0, 0.936 * H - seat_drop_m] + 0.05 * fwd,
        waist_height_m=0.530 * H - seat_drop_m,
        shoulder_height_m=sh_z,
        upper_arm_m=L1,
        forearm_m=L2,
        hand_m=Lh,
        upper_arm_kg=0.028 * mass_kg,
        forearm_kg=0.016 * mass_kg,
        hand_kg=0.006 * mass_kg,
        forward_world=fwd,
        right_world=right,
    )
