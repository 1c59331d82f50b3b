"""Put the robot and the held object in a candidate handover state without physics.

The orientation oracle scores each reachable candidate as the metric scores a final state:
it needs the scene the receiver would see there, the arm at the candidate's IK solution and
the object at the candidate pose, the fingers as they are. `stage_held_object` resets
exactly that (no stepping), so an eye view rendered afterwards shows that state. The
caller saves and restores the world state around it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from contacthandover.errors import InputError
from contacthandover.sim._pb import set_T_world_base
from contacthandover.transforms import invert


def stage_held_object(world, q_ik: Sequence[float], T_world_obj: np.ndarray) -> np.ndarray:
    """Reset the robot's IK joints (the Fetch's torso and arm) to ``q_ik`` (J,) and the
    object's mesh frame to ``T_world_obj`` (4, 4, world); no physics. Returns the ee pose the
    arm then has (4, 4, world; within the IK tolerance of the candidate's)."""
    joints = world.robot.arm_joints
    q = np.asarray(q_ik, float).reshape(-1)
    T = np.asarray(T_world_obj, float)
    if q.shape != (len(joints),) or T.shape != (4, 4):
        raise InputError(
            f"staging needs {len(joints)} joint positions and a 4x4 T_world_obj, got "
            f"{q.shape} and {T.shape}"
        )
    if not (np.isfinite(q).all() and np.isfinite(T).all()):
        raise InputError("staging input contains NaN/inf")
    world.robot.set_joint_positions(joints, q)
    obj = world.obj
    set_T_world_base(obj.body, T @ invert(obj.T_link_mesh), world.client)
    return world.robot.T_world_gripper()
