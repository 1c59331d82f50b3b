"""What the take (the reading, `take_step`, and the grasp choice that predicts it,
`take_choice`) needs of one prepared (object, seed): the receiver's hand model and the
surface of the robot's object estimate."""

from __future__ import annotations

import numpy as np

from contacthandover.transforms import invert


def receiver_hand_model(world):
    """The MPL hand model scaled to the world's receiver (`sim.receiver_hand`)."""
    from contacthandover.assets import receiver_hand_mjcf
    from contacthandover.robot.hand import load_hand_model
    from contacthandover.sim.receiver_hand import receiver_hand_scale

    return load_hand_model(str(receiver_hand_mjcf()), receiver_hand_scale(world.human.config))


def estimate_surface_obj(prepared) -> tuple[np.ndarray, np.ndarray]:
    """(S, 3) surface samples and outward normals of the robot's object estimate (the fused
    grid), object frame, cached on the prepared (object, seed)."""
    from contacthandover.metrics import hand_surface as hs

    cache = prepared.receiver_cache
    if "estimate_surface_obj" not in cache:
        frame_obj = prepared.grid.frame.reframed(invert(prepared.T_world_obj_rest))
        cache["estimate_surface_obj"] = hs.surface_samples(prepared.grid.occupancy, frame_obj)
    return cache["estimate_surface_obj"]


__all__ = ["estimate_surface_obj", "receiver_hand_model"]
