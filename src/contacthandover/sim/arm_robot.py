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
from scipy.spatial.transform import Rotation

from contacthandover.errors import AssetError, InputError
from contacthandover.robot.description import RobotDescription
from contacthandover.sim import recorded
from contacthandover.sim._pb import (
    get_pos_quat_world_link,
    get_T_world_link,
    link_distances,
    link_index,
)
from contacthandover.sim.base_path import turn_drive_turn
from contacthandover.transforms import make_T, quaternion_angle, rot_z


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
class PlanningLinks:
    """The robot's links as the motion planner (`sim.planning`) groups them, by name:
    ``chain`` from the link the first IK joint moves (the Fetch's torso) or the arm's root
    to the end-effector link, in kinematic order; ``holding``: the links that hold or carry
    the object (never checked against it); ``static``: the links that stay put while the
    arm moves; ``torso``: the links the first joint moves besides the arm (the Fetch's torso
    lift), empty for an arm whose first joint is its shoulder."""

    chain: tuple[str, ...]
    holding: tuple[str, ...]
    static: tuple[str, ...]
    torso: tuple[str, ...]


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

    # ---- what the stages read from the description ---------------------------------------
    @property
    def gripper_geometry(self):
        """The gripper's boxes (`robot.gripper.GripperGeometry`, ee-link frame), cached."""
        from contacthandover.robot.gripper import fetch_gripper_geometry, gripper_geometry
        from contacthandover.robot.robots import FETCH

        if self.description is FETCH:
            return fetch_gripper_geometry()
        return gripper_geometry(self.description)

    @property
    def finger_links(self) -> tuple[str, str]:
        """The two finger links, in the order of `finger_joints`."""
        g = self.description.gripper
        return tuple(g.finger_links[g.finger_joints.index(j)] for j in self.finger_joints)

    @property
    def gripper_links(self) -> tuple[str, str, str]:
        """The palm (the ee link) and the two finger links as the description lists them."""
        return (self.description.ee_link, *self.description.gripper.finger_links)

    @property
    def finger_max_m(self) -> float:
        """Each finger joint's open position (m)."""
        return float(self.description.gripper.finger_travel_m[1])

    @property
    def approach_column(self) -> tuple[int, float]:
        """(column k, sign s) of the ee frame's rotation that is the gripper's approach
        direction (``s * T_world_ee[:3, k]``), from the gripper boxes."""
        a = self.gripper_geometry.approach_axis
        k = int(np.argmax(np.abs(a)))
        return k, float(np.sign(a[k]))

    def approach_world(self, T_world_ee: np.ndarray) -> np.ndarray:
        """(..., 3) unit approach direction (world) of ee poses (..., 4, 4)."""
        k, s = self.approach_column
        T = np.asarray(T_world_ee, float)
        return T[..., :3, k] if s > 0 else -T[..., :3, k]

    @property
    def bodies(self) -> tuple[int, ...]:
        """The PyBullet bodies that make up the robot (the arm, and a pedestal if any)."""
        return (self.body,)

    def T_world_gripper(self) -> np.ndarray:
        """4x4 pose of the end-effector link (the gripper's palm) at the current state."""
        return self.T_world_ee()

    @property
    def grip_point_ee(self) -> np.ndarray:
        """(3,) m, ee frame: where a grasp's contact lands between the fingers (the
        Contact-GraspNet contact through `robot.gripper.T_grasp_ee`); what "near the
        gripper" is measured from."""
        from contacthandover.robot.gripper import T_grasp_ee

        depth = self.description.grasp_frame.contact_depth_m
        T = T_grasp_ee(self.description, geometry=self.gripper_geometry)
        return np.linalg.solve(T, np.array([0.0, 0.0, depth, 1.0]))[:3]

    def grip_point_world(self, T_world_ee: np.ndarray | None = None) -> np.ndarray:
        """(3,) world: `grip_point_ee` at the ee pose `T_world_ee` (default: the current one);
        the pose's origin itself where that point is the ee origin."""
        T = self.T_world_ee() if T_world_ee is None else np.asarray(T_world_ee, float)
        p = self.grip_point_ee
        if not p.any():
            return T[:3, 3].copy()
        return T[:3, :3] @ p + T[:3, 3]

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """(J,) uniform sample inside the IK joints' limits."""
        return rng.uniform(self.lower, self.upper)

    @property
    def planning_links(self) -> PlanningLinks:
        """The planner's link groups (`PlanningLinks`), derived from the joint tree: the
        chain from the arm's root (the parent of the first arm joint) to the ee link, the
        links from the last arm joint's child to the ee and the fingers hold the object,
        every other link not moved by the arm is static, no torso."""
        c, b = self.client, self.body
        names = {-1: pb.getBodyInfo(b, physicsClientId=c)[0].decode()}
        parent = {}
        for j in range(pb.getNumJoints(b, physicsClientId=c)):
            info = pb.getJointInfo(b, j, physicsClientId=c)
            names[j], parent[j] = info[12].decode(), int(info[16])
        chain = [self.ee_link]
        while chain[-1] != -1:
            chain.append(parent[chain[-1]])
        chain.reverse()  # root .. ee
        last_arm = self.joint_index[self.arm_joints[-1]]
        first_arm = self.joint_index[self.arm_joints[0]]
        start = chain.index(parent[first_arm])
        chain = chain[start:]
        holding = [names[j] for j in chain[chain.index(last_arm) :]] + list(self.finger_links)
        moved = set(chain[1:])
        for j in sorted(parent):  # everything below a moved link moves too
            if parent[j] in moved:
                moved.add(j)
        static = [names[j] for j in sorted(names) if j not in moved]
        return PlanningLinks(tuple(names[j] for j in chain), tuple(holding), tuple(static), ())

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

    def _pose_error(
        self, T_target: np.ndarray, quat_target_xyzw: np.ndarray | None = None
    ) -> tuple[float, float]:
        """(m, rad) from the end-effector link now to `T_target` (4x4, world), the angle from
        the link's quaternion and the target's (`quat_target_xyzw`, unit (x, y, z, w); default
        from `T_target`): the IK's inner loop measures it after every call."""
        pos, quat = get_pos_quat_world_link(self.body, self.ee_link, self.client)
        if quat_target_xyzw is None:
            quat_target_xyzw = Rotation.from_matrix(T_target[:3, :3]).as_quat()
        return (
            float(np.linalg.norm(np.asarray(pos) - T_target[:3, 3])),
            quaternion_angle(quat, quat_target_xyzw),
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
