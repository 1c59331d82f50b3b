"""What every robot arm in the simulator shares, whatever carries it (the Fetch's own mobile
base, `sim.fetch.Fetch`; a pedestal, `sim.panda.PedestalArm`): the joint table read from the
loaded URDF, joint resets and snapshots, the end-effector pose and forward kinematics, the
parallel gripper (reset, position control, open, close until the fingers stop), the planar
base pose and its turn-drive-turn path, and the collision queries.

The names come from the robot's description (`robot.description.RobotDescription`): the arm
joints the IK moves, the end-effector link and the two finger joints. A subclass loads the
body and says where its base frame is (`T_world_base`, `set_T_world_base`); joint motors are
set through `sim.recorded`, so a world snapshot holds them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb

from contacthandover.errors import AssetError, InputError
from contacthandover.robot.description import RobotDescription
from contacthandover.sim import recorded
from contacthandover.sim._pb import get_T_world_link, link_distances, link_index
from contacthandover.sim.base_path import turn_drive_turn
from contacthandover.transforms import angle_between_rotations, make_T, rot_z


@dataclass(frozen=True)
class IkResult:
    """`joint_positions` (J,) of the arm joints (m for prismatic ones, rad otherwise), the
    pose error of the end-effector link at that configuration and whether it meets the
    tolerances."""

    joint_positions: np.ndarray
    position_error_m: float
    angle_error_rad: float
    success: bool
    attempts: int
    seconds: float


@dataclass(frozen=True)
class BatchIkResult:
    """IK for M targets: ``joint_positions`` (M, J) of the arm joints, the pose errors (M,)
    m and rad of the end-effector link there, and ``success`` (M,) bool (within the
    `IkConfig` tolerances)."""

    joint_positions: np.ndarray
    position_error_m: np.ndarray
    angle_error_rad: np.ndarray
    success: np.ndarray


@dataclass(frozen=True)
class RobotState:
    """A snapshot of the base pose and every joint position (for `ArmRobot.restore`)."""

    T_world_base: np.ndarray
    joint_positions: tuple[float, ...]


class ArmRobot:
    """One loaded robot (`body` in `client`) described by `description`. Attributes:
    ``joint_index`` / ``limits`` (continuous joints at [-pi, pi]) / ``max_force`` (the URDF's
    effort) by joint name, ``movable`` (joint indices with a DoF, in PyBullet's order),
    ``arm_joints`` and ``finger_joints`` (names), ``ee_link`` (link index)."""

    def __init__(
        self,
        client: int,
        body: int,
        description: RobotDescription,
        urdf_path: Path,
        hint: str,
        extra_joints: Sequence[str] = (),
        finger_joints: tuple[str, str] | None = None,
    ):
        """`AssetError` (with `hint`) where the URDF lacks an arm or finger joint, one of
        `extra_joints` or the end-effector link. `finger_joints`: the description's two
        finger joints in the order this robot reads them (default: the description's)."""
        self.client = client
        self.body = body
        self.description = description
        self.urdf_path = Path(urdf_path)
        self.joint_index: dict[str, int] = {}
        self.limits: dict[str, tuple[float, float]] = {}
        self.max_force: dict[str, float] = {}
        self.movable: list[int] = []
        for j in range(pb.getNumJoints(body, physicsClientId=client)):
            info = pb.getJointInfo(body, j, physicsClientId=client)
            name = info[1].decode()
            self.joint_index[name] = j
            lo, hi = float(info[8]), float(info[9])
            if info[2] == pb.JOINT_REVOLUTE and hi < lo:  # continuous
                lo, hi = -np.pi, np.pi
            self.limits[name] = (lo, hi)
            self.max_force[name] = float(info[10])
            if info[2] != pb.JOINT_FIXED:
                self.movable.append(j)
        self.arm_joints = description.arm.joints
        self.finger_joints = finger_joints or description.gripper.finger_joints
        if set(self.finger_joints) != set(description.gripper.finger_joints):
            raise InputError(
                f"finger joints {self.finger_joints} are not robot {description.name}'s "
                f"{description.gripper.finger_joints}"
            )
        self.require_joints((*self.arm_joints, *self.finger_joints, *extra_joints), hint)
        self.ee_link = link_index(body, description.ee_link, client)

    def require_joints(self, names: Sequence[str], hint: str) -> None:
        """`AssetError` naming the first of `names` the loaded URDF lacks (and `hint`)."""
        for name in names:
            if name not in self.joint_index:
                raise AssetError(f"{self.urdf_path} has no joint {name!r}; {hint}")

    # ---- joint state ---------------------------------------------------------------------
    def joint_positions(self, names: Sequence[str] | None = None) -> np.ndarray:
        """Current positions (rad or m) of the named joints (default: the arm's)."""
        names = self.arm_joints if names is None else names
        return np.array(
            [
                pb.getJointState(self.body, self.joint_index[n], physicsClientId=self.client)[0]
                for n in names
            ]
        )

    def set_joint_positions(self, names: Sequence[str], values: Sequence[float]) -> None:
        """Reset joints to `values` (no physics; velocities zeroed)."""
        for n, v in zip(names, values, strict=True):
            pb.resetJointState(
                self.body, self.joint_index[n], float(v), 0.0, physicsClientId=self.client
            )

    def position_control(
        self,
        names: Sequence[str],
        targets: Sequence[float],
        forces: Sequence[float],
        max_velocity: float | None = None,
    ) -> None:
        """Position-control the named joints towards `targets`, each with at most its force
        (N or N m) and, if given, at most `max_velocity` (m/s or rad/s); recorded."""
        clamp = {} if max_velocity is None else {"maxVelocity": max_velocity}
        for n, q, f in zip(names, targets, forces, strict=True):
            recorded.setJointMotorControl2(
                self.body,
                self.joint_index[n],
                pb.POSITION_CONTROL,
                targetPosition=q,
                force=f,
                **clamp,
                physicsClientId=self.client,
            )

    def save(self) -> RobotState:
        """Snapshot of the base pose and all joint positions."""
        n = pb.getNumJoints(self.body, physicsClientId=self.client)
        q = tuple(pb.getJointState(self.body, j, physicsClientId=self.client)[0] for j in range(n))
        return RobotState(self.T_world_base(), q)

    def restore(self, state: RobotState) -> None:
        """Reset the base pose and the joints to a snapshot (no physics)."""
        self.set_T_world_base(state.T_world_base)
        for j, q in enumerate(state.joint_positions):
            pb.resetJointState(self.body, j, q, 0.0, physicsClientId=self.client)

    # ---- kinematics ----------------------------------------------------------------------
    def T_world_ee(self) -> np.ndarray:
        """4x4 pose of the end-effector link at the current joint state."""
        return get_T_world_link(self.body, self.ee_link, self.client)

    def forward_kinematics(self, q: Sequence[float]) -> np.ndarray:
        """``T_world_ee`` for arm positions `q` (J,); the joint state is restored."""
        saved = self.joint_positions(self.arm_joints)
        self.set_joint_positions(self.arm_joints, q)
        T = self.T_world_ee()
        self.set_joint_positions(self.arm_joints, saved)
        return T

    def _pose_error(self, T_target: np.ndarray) -> tuple[float, float]:
        """(m, rad) from the end-effector link now to `T_target` (4x4, world)."""
        T = self.T_world_ee()
        return (
            float(np.linalg.norm(T[:3, 3] - T_target[:3, 3])),
            angle_between_rotations(T[:3, :3], T_target[:3, :3]),
        )

    # ---- gripper -------------------------------------------------------------------------
    def gripper_opening_m(self) -> float:
        """The sum of both finger joints (m): the gap the fingers have opened."""
        return float(self.joint_positions(self.finger_joints).sum())

    def _finger_value(self, finger_m: float) -> float:
        lo, hi = self.description.gripper.finger_travel_m
        return float(np.clip(finger_m, lo, hi))

    def reset_fingers(self, finger_m: float) -> None:
        """Reset each finger joint to `finger_m` (clamped to the travel), no physics."""
        v = self._finger_value(finger_m)
        self.set_joint_positions(self.finger_joints, (v, v))

    def command_fingers(self, finger_m: float, force_n: float | None = None) -> None:
        """Position-control each finger joint towards `finger_m` (clamped to the travel) with
        at most `force_n` (default: the description's finger force) at 0.1 m/s."""
        force = self.description.gripper.finger_force_n if force_n is None else force_n
        if not (np.isfinite(force) and force > 0):
            raise InputError(f"gripper force must be a finite number > 0 N, got {force_n}")
        v = self._finger_value(finger_m)
        self.position_control(self.finger_joints, (v, v), (force, force), max_velocity=0.1)

    def open_gripper(self, force_n: float | None = None, steps: int = 120) -> float:
        """Open fully with `force_n` per finger, stepping the physics; returns the opening
        (m)."""
        self.command_fingers(self.description.gripper.finger_travel_m[1], force_n)
        for _ in range(steps):
            pb.stepSimulation(physicsClientId=self.client)
        return self.gripper_opening_m()

    def close_gripper(self, force_n: float | None = None, steps: int = 240) -> float:
        """Close with `force_n` per finger, stepping the physics until the fingers stop or
        `steps` pass; returns the final opening (m) (> 0 when something is held)."""
        self.command_fingers(0.0, force_n)
        last = self.gripper_opening_m()
        for i in range(steps):
            pb.stepSimulation(physicsClientId=self.client)
            if i % 20 == 19:
                now = self.gripper_opening_m()
                if abs(now - last) < 1e-5:
                    break
                last = now
        return self.gripper_opening_m()

    # ---- base ----------------------------------------------------------------------------
    def T_world_base(self) -> np.ndarray:
        """4x4 pose of the base frame (on the floor, x forward)."""
        raise NotImplementedError

    def set_T_world_base(self, T_world_base: np.ndarray) -> None:
        raise NotImplementedError

    def base_pose_xy_yaw(self) -> tuple[float, float, float]:
        T = self.T_world_base()
        return float(T[0, 3]), float(T[1, 3]), float(np.arctan2(T[1, 0], T[0, 0]))

    def set_base_pose(self, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Teleport the base to a planar pose (floor z = 0)."""
        self.set_T_world_base(make_T(rot_z(yaw_rad), [x_m, y_m, 0.0]))

    def drive_base_to(
        self,
        x_m: float,
        y_m: float,
        yaw_rad: float,
        step_m: float = 0.05,
        step_rad: float = 0.1,
        on_step=None,
    ) -> None:
        """Move the base to (x, y, yaw) by a turn-drive-turn path of small resets
        (`sim.base_path.turn_drive_turn`); calls ``on_step()`` after each reset (e.g. to
        render, step or check collisions)."""
        goal = (x_m, y_m, yaw_rad)
        for wx, wy, wyaw in turn_drive_turn(self.base_pose_xy_yaw(), goal, step_m, step_rad):
            self.set_base_pose(wx, wy, wyaw)
            if on_step is not None:
                on_step()

    # ---- collisions ----------------------------------------------------------------------
    def closest_points(
        self, body: int, max_distance_m: float = 0.0, links: Sequence[int] | None = None
    ) -> list[tuple[int, float]]:
        """(robot link index, signed distance m) pairs closer than `max_distance_m` to `body`
        (negative = penetration), from the current state without stepping."""
        links = links if links is not None else range(-1, len(self.joint_index))
        return link_distances(self.body, body, links, max_distance_m, self.client)

    def in_collision(
        self, body: int, margin_m: float = 0.0, links: Sequence[int] | None = None
    ) -> bool:
        """Whether any robot link is within `margin_m` of `body` (touching counts)."""
        return any(d <= margin_m for _, d in self.closest_points(body, margin_m, links))

    def links_named(self, names: Sequence[str]) -> list[int]:
        return [link_index(self.body, n, self.client) for n in names]
