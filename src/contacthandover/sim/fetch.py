"""The Fetch robot: joint state, forward kinematics of ``gripper_link``, an inverse kinematics
over the arm and torso, the gripper, base motion, the head camera and collision queries.

The base is fixed in the physics (``useFixedBase``) and moved by resetting its pose, which is
how the handover turns the robot around. The IK moves only `IK_JOINTS` (torso lift + the
7 arm joints); wheels, head and fingers keep their values and every joint stays inside its
limits (continuous roll joints are limited to [-pi, pi]).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb

from contacthandover.camera_model import PinholeCamera, intrinsics_from_fov
from contacthandover.sim import recorded
from contacthandover.sim._pb import (
    get_T_world_base,
    get_T_world_link,
    link_distances,
    link_index,
    load_urdf,
    set_T_world_base,
)
from contacthandover.sim.base_path import turn_drive_turn
from contacthandover.sim.config import IkConfig
from contacthandover.transforms import angle_between_rotations, make_T, rot_z

ARM_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "upperarm_roll_joint",
    "elbow_flex_joint",
    "forearm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
)
TORSO_JOINT = "torso_lift_joint"
IK_JOINTS = (TORSO_JOINT, *ARM_JOINTS)
FINGER_JOINTS = ("l_gripper_finger_joint", "r_gripper_finger_joint")
HEAD_JOINTS = ("head_pan_joint", "head_tilt_joint")
GRIPPER_LINK = "gripper_link"
HEAD_CAMERA_LINK = "head_camera_rgb_optical_frame"
FINGER_MAX_M = 0.05
# The usual Fetch "tucked" arm (radians), torso down: clear of a table in front.
TUCKED_ARM = (1.32, 1.40, -0.2, 1.72, 0.0, 1.66, 0.0)
_DEFAULT_IK = IkConfig()  # the default of the functions below
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class IkResult:
    """`joint_positions` (8,) for `IK_JOINTS` (m for the torso, rad for the arm), the pose
    error of ``gripper_link`` at that configuration and whether it meets the tolerances."""

    joint_positions: np.ndarray
    position_error_m: float
    angle_error_rad: float
    success: bool
    attempts: int
    seconds: float


@dataclass(frozen=True)
class RobotState:
    """A snapshot of the base pose and every joint position (for `Fetch.restore`)."""

    T_world_base: np.ndarray
    joint_positions: tuple[float, ...]


@dataclass(frozen=True)
class BatchIkResult:
    """`BatchIk.solve` for M targets: ``joint_positions`` (M, 8) for `IK_JOINTS`, the pose
    errors (M,) m and rad of ``gripper_link`` there, and ``success`` (M,) bool (within the
    `IkConfig` tolerances)."""

    joint_positions: np.ndarray
    position_error_m: np.ndarray
    angle_error_rad: np.ndarray
    success: np.ndarray


def _axis_rotations(axes: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations about the unit `axes` (J, 3) by the angles `q` (..., J)."""
    k = np.zeros((*axes.shape[:-1], 3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -axes[..., 2], axes[..., 1], -axes[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    s, c = np.sin(q)[..., None, None], np.cos(q)[..., None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _rotvec(R: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors of the rotations (..., 3, 3) (the log map)."""
    from scipy.spatial.transform import Rotation

    flat = R.reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_rotvec().reshape(*R.shape[:-2], 3)


class BatchIk:
    """Numpy kinematics of the `IK_JOINTS` chain (torso lift + 7 arm joints) from the URDF's
    joint origins and axes, in the ``base_link`` frame: forward kinematics and a damped
    least-squares IK with random restarts, vectorised over many targets (the grasp
    candidates' reachability in one call). Pure arithmetic: no PyBullet state is touched;
    the arm is treated as unobstructed (collisions are checked elsewhere)."""

    def __init__(self, urdf_path: Path, lower: np.ndarray, upper: np.ndarray):
        import xml.etree.ElementTree as ET

        from scipy.spatial.transform import Rotation

        joints = {j.get("name"): j for j in ET.parse(urdf_path).getroot().findall("joint")}
        origins, axes = [], []
        for name in (*IK_JOINTS, "gripper_axis"):
            j = joints.get(name)
            if j is None:
                raise_missing(urdf_path, name)
            o = j.find("origin")
            T = np.eye(4)
            if o is not None:
                T[:3, 3] = [float(v) for v in o.get("xyz", "0 0 0").split()]
                rpy = [float(v) for v in o.get("rpy", "0 0 0").split()]
                T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
            origins.append(T)
            ax = j.find("axis")
            axes.append([float(v) for v in (ax.get("xyz") if ax is not None else "1 0 0").split()])
        self.T_parent_joint = np.array(origins)  # (9, 4, 4): 8 joints + the fixed gripper_axis
        self.axes = np.array(axes[:-1]) / np.linalg.norm(axes[:-1], axis=1, keepdims=True)
        self.prismatic = np.array([n == TORSO_JOINT for n in IK_JOINTS])
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint frames (..., 8, 4, 4) after each joint's origin (before its motion) and the
        ``gripper_link`` pose (..., 4, 4), base_link frame, for configurations (..., 8)."""
        q = np.asarray(q, float)
        R = _axis_rotations(self.axes, np.where(self.prismatic, 0.0, q))
        T = np.broadcast_to(np.eye(4), (*q.shape[:-1], 4, 4)).copy()
        joint_frames = []
        for k in range(len(IK_JOINTS)):
            T = T @ self.T_parent_joint[k]
            joint_frames.append(T)
            M = np.broadcast_to(np.eye(4), T.shape).copy()
            if self.prismatic[k]:
                M[..., :3, 3] = self.axes[k] * q[..., k : k + 1]
            else:
                M[..., :3, :3] = R[..., k, :, :]
            T = T @ M
        return np.stack(joint_frames, axis=-3), T @ self.T_parent_joint[-1]

    def forward(self, q: np.ndarray) -> np.ndarray:
        """``T_base_gripper`` (..., 4, 4) for configurations (..., 8)."""
        return self.frames(q)[1]

    def _step(self, q, T_target, damping, max_step):
        """One damped least-squares step for each row: new q and the errors (m, rad)."""
        frames, T = self.frames(q)
        e_p = T_target[:, :3, 3] - T[:, :3, 3]
        e_r = _rotvec(T_target[:, :3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2))
        a = np.einsum("bkij,kj->bki", frames[..., :3, :3], self.axes)  # joint axes (B, 8, 3)
        r = T[:, None, :3, 3] - frames[..., :3, 3]
        J = np.zeros((q.shape[0], 6, len(IK_JOINTS)))
        lin = np.where(self.prismatic[None, :, None], a, np.cross(a, r))
        J[:, :3], J[:, 3:] = (
            np.swapaxes(lin, 1, 2),
            np.swapaxes(np.where(self.prismatic[None, :, None], 0.0, a), 1, 2),
        )
        w = 0.3  # metres per radian: the orientation rows' weight
        J[:, 3:] *= w
        e = np.concatenate([e_p, w * e_r], axis=1)
        A = J @ np.swapaxes(J, 1, 2) + damping**2 * np.eye(6)
        dq = np.einsum("bji,bj->bi", J, np.linalg.solve(A, e[..., None])[..., 0])
        scale = np.minimum(1.0, max_step / np.maximum(np.abs(dq).max(1), 1e-12))
        q_new = np.clip(q + dq * scale[:, None], self.lower, self.upper)
        return q_new, np.linalg.norm(e_p, axis=1), np.linalg.norm(e_r, axis=1)

    def solve(
        self,
        T_base_target: np.ndarray,
        q_seeds: np.ndarray,
        config: IkConfig = _DEFAULT_IK,
        iterations: int = 120,
    ) -> BatchIkResult:
        """IK for M targets ``T_base_target`` (M, 4, 4, base_link frame) from the seeds
        ``q_seeds`` (M, K, 8) (each target tries K starts at once): the best start's result
        per target (converged first, then the smallest error)."""
        T_t = np.asarray(T_base_target, float)
        M, K = T_t.shape[0], q_seeds.shape[1]
        q = np.clip(np.asarray(q_seeds, float).reshape(M * K, -1), self.lower, self.upper)
        T_rep = np.repeat(T_t, K, axis=0)
        e_p = np.full(M * K, np.inf)
        e_r = np.full(M * K, np.inf)
        active = np.ones(M * K, bool)
        for _ in range(iterations):
            idx = np.nonzero(active)[0]
            if idx.size == 0:
                break
            q_new, e_p[idx], e_r[idx] = self._step(q[idx], T_rep[idx], 0.02, 0.25)
            done = (e_p[idx] < config.converged_position_m) & (
                e_r[idx] < config.converged_angle_rad
            )
            q[idx[~done]] = q_new[~done]
            # a target is solved once one of its starts converged: stop all of its starts
            solved = np.zeros(M, bool)
            solved[idx[done] // K] = True
            active &= ~np.repeat(solved, K)
        # errors at the final q of every row (rows still active moved after their last error)
        T = self.forward(q)
        e_p = np.linalg.norm(T_rep[:, :3, 3] - T[:, :3, 3], axis=1)
        e_r = np.linalg.norm(_rotvec(T_rep[:, :3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2)), axis=1)
        ok = (e_p < config.tol_position_m) & (e_r < config.tol_angle_rad)
        cost = (e_p + 0.1 * e_r).reshape(M, K) + np.where(ok, 0.0, 1e3).reshape(M, K)
        best = np.argmin(cost, axis=1)
        pick = np.arange(M) * K + best
        return BatchIkResult(q[pick], e_p[pick], e_r[pick], ok[pick])


class Fetch:
    """Wrapper around one loaded Fetch in a PyBullet client."""

    def __init__(self, client: int, urdf_path: Path, T_world_base: np.ndarray | None = None):
        self.client = client
        self.urdf_path = Path(urdf_path)
        self._batch_ik: BatchIk | None = None
        self.body = load_urdf(_fast_visuals(self.urdf_path), client, useFixedBase=True)
        n = pb.getNumJoints(self.body, physicsClientId=client)
        self.joint_index: dict[str, int] = {}
        self.limits: dict[str, tuple[float, float]] = {}
        self.max_force: dict[str, float] = {}
        self.movable: list[int] = []  # joint indices with a DoF, in PyBullet's IK order
        for j in range(n):
            info = pb.getJointInfo(self.body, j, physicsClientId=client)
            name = info[1].decode()
            self.joint_index[name] = j
            lo, hi = float(info[8]), float(info[9])
            if info[2] == pb.JOINT_REVOLUTE and hi < lo:  # continuous
                lo, hi = -np.pi, np.pi
            self.limits[name] = (lo, hi)
            self.max_force[name] = float(info[10])
            if info[2] != pb.JOINT_FIXED:
                self.movable.append(j)
        for name in (*IK_JOINTS, *FINGER_JOINTS, *HEAD_JOINTS):
            if name not in self.joint_index:
                raise_missing(urdf_path, name)
        self.gripper_link = link_index(self.body, GRIPPER_LINK, client)
        self.head_camera_link = link_index(self.body, HEAD_CAMERA_LINK, client)
        self._ik_slots = [self.movable.index(self.joint_index[n]) for n in IK_JOINTS]
        self.lower = np.array([self.limits[n][0] for n in IK_JOINTS])
        self.upper = np.array([self.limits[n][1] for n in IK_JOINTS])
        if T_world_base is not None:
            self.set_T_world_base(T_world_base)
        self.set_joint_positions(ARM_JOINTS, TUCKED_ARM)
        self.set_joint_positions((TORSO_JOINT,), (0.0,))
        self.set_gripper_opening(FINGER_MAX_M)
        self.hold_position()

    # ---- joint state ---------------------------------------------------------------------
    def joint_positions(self, names: Sequence[str] = IK_JOINTS) -> np.ndarray:
        """Current positions (rad or m) of the named joints."""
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

    def set_arm_configuration(self, arm_rad: Sequence[float], torso_m: float | None = None) -> None:
        """Reset the 7 arm joints (and the torso if given), clamped to their limits."""
        arm = np.clip(np.asarray(arm_rad, float), self.lower[1:], self.upper[1:])
        self.set_joint_positions(ARM_JOINTS, arm)
        if torso_m is not None:
            self.set_joint_positions((TORSO_JOINT,), (np.clip(torso_m, *self.limits[TORSO_JOINT]),))

    def hold_position(self) -> None:
        """Position-control every movable joint at its current value (so stepping the physics
        does not let the arm sag)."""
        for j in self.movable:
            q = pb.getJointState(self.body, j, physicsClientId=self.client)[0]
            name = pb.getJointInfo(self.body, j, physicsClientId=self.client)[1].decode()
            recorded.setJointMotorControl2(
                self.body,
                j,
                pb.POSITION_CONTROL,
                targetPosition=q,
                force=max(self.max_force[name], 10.0),
                physicsClientId=self.client,
            )

    def save(self) -> RobotState:
        """Snapshot of base pose and all joint positions."""
        n = pb.getNumJoints(self.body, physicsClientId=self.client)
        q = tuple(pb.getJointState(self.body, j, physicsClientId=self.client)[0] for j in range(n))
        return RobotState(self.T_world_base(), q)

    def restore(self, state: RobotState) -> None:
        """Reset base pose and joints to a snapshot (no physics)."""
        self.set_T_world_base(state.T_world_base)
        for j, q in enumerate(state.joint_positions):
            pb.resetJointState(self.body, j, q, 0.0, physicsClientId=self.client)

    # ---- kinematics ----------------------------------------------------------------------
    def T_world_gripper(self) -> np.ndarray:
        """4x4 pose of ``gripper_link`` at the current joint state."""
        return get_T_world_link(self.body, self.gripper_link, self.client)

    def forward_kinematics(self, q_ik: Sequence[float]) -> np.ndarray:
        """``T_world_gripper`` for `IK_JOINTS` positions `q_ik` (8,); the state is restored."""
        saved = self.joint_positions(IK_JOINTS)
        self.set_joint_positions(IK_JOINTS, q_ik)
        T = self.T_world_gripper()
        self.set_joint_positions(IK_JOINTS, saved)
        return T

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """(8,) uniform sample inside the IK joints' limits."""
        return rng.uniform(self.lower, self.upper)

    def _pose_error(self, T_target: np.ndarray) -> tuple[float, float]:
        T = self.T_world_gripper()
        return (
            float(np.linalg.norm(T[:3, 3] - T_target[:3, 3])),
            angle_between_rotations(T[:3, :3], T_target[:3, :3]),
        )

    def solve_ik(
        self,
        T_world_gripper_target: np.ndarray,
        rng: np.random.Generator,
        config: IkConfig = _DEFAULT_IK,
        q_start: Sequence[float] | None = None,
        apply: bool = False,
    ) -> IkResult:
        """Joint positions of `IK_JOINTS` putting ``gripper_link`` at the target (4x4, world).

        Pure state: joints are reset, the physics is never stepped; the robot's joint state is
        restored afterwards unless `apply` (then the best solution is left set). Never raises
        on an unreachable pose: it returns the best configuration found with
        ``success=False``.
        """
        from scipy.spatial.transform import Rotation

        t0 = time.perf_counter()
        T_target = np.asarray(T_world_gripper_target, float)
        pos = T_target[:3, 3].tolist()
        quat_xyzw = Rotation.from_matrix(T_target[:3, :3]).as_quat().tolist()
        saved = self.save()
        current = np.array(
            [pb.getJointState(self.body, j, physicsClientId=self.client)[0] for j in self.movable]
        )
        # Frozen joints get their current value as both limits and a high damping.
        lower, upper = current - 1e-4, current + 1e-4
        damping = np.full(len(self.movable), config.frozen_damping)
        lower[self._ik_slots], upper[self._ik_slots] = self.lower, self.upper
        damping[self._ik_slots] = config.ik_damping
        ranges = upper - lower
        best = (np.inf, np.inf, self.joint_positions(IK_JOINTS))
        attempts = 0
        start = np.asarray(q_start, float) if q_start is not None else best[2]
        for attempt in range(config.restarts + 1):
            attempts = attempt + 1
            q = start if attempt == 0 else self.random_configuration(rng)
            self.set_joint_positions(IK_JOINTS, np.clip(q, self.lower, self.upper))
            for _ in range(config.calls):
                rest = current.copy()
                rest[self._ik_slots] = self.joint_positions(IK_JOINTS)
                sol = pb.calculateInverseKinematics(
                    self.body,
                    self.gripper_link,
                    pos,
                    quat_xyzw,
                    lowerLimits=lower.tolist(),
                    upperLimits=upper.tolist(),
                    jointRanges=ranges.tolist(),
                    restPoses=rest.tolist(),
                    jointDamping=damping.tolist(),
                    maxNumIterations=config.iterations_per_call,
                    residualThreshold=1e-5,
                    physicsClientId=self.client,
                )
                q = np.clip(np.asarray(sol)[self._ik_slots], self.lower, self.upper)
                self.set_joint_positions(IK_JOINTS, q)
                e_pos, e_ang = self._pose_error(T_target)
                if e_pos + 0.1 * e_ang < best[0] + 0.1 * best[1]:
                    best = (e_pos, e_ang, q.copy())
                if e_pos < config.converged_position_m and e_ang < config.converged_angle_rad:
                    break
            if best[0] < config.tol_position_m and best[1] < config.tol_angle_rad:
                break
        e_pos, e_ang, q_best = best
        self.restore(saved)
        if apply:
            self.set_joint_positions(IK_JOINTS, q_best)
        ok = bool(e_pos < config.tol_position_m and e_ang < config.tol_angle_rad)
        return IkResult(q_best, float(e_pos), float(e_ang), ok, attempts, time.perf_counter() - t0)

    @property
    def batch_ik(self) -> BatchIk:
        """The vectorised kinematics of this robot's IK chain (`BatchIk`, built once)."""
        if self._batch_ik is None:
            self._batch_ik = BatchIk(self.urdf_path, self.lower, self.upper)
        return self._batch_ik

    def solve_ik_batch(
        self,
        T_world_gripper_targets: np.ndarray,
        random_starts: np.ndarray,
        config: IkConfig = _DEFAULT_IK,
        q_start: np.ndarray | None = None,
    ) -> BatchIkResult:
        """IK for M ``gripper_link`` targets (M, 4, 4, world) at once (`BatchIk`), each from
        the current configuration (or its row of `q_start` (M, 8)), the tucked arm and its
        rows of `random_starts` (M, R, 8). Pure arithmetic: the joint state is not touched."""
        T = np.asarray(T_world_gripper_targets, float).reshape(-1, 4, 4)
        M = T.shape[0]
        T_base = np.linalg.inv(self.T_world_base())
        first = (
            np.broadcast_to(self.joint_positions(IK_JOINTS), (M, 8))
            if q_start is None
            else np.asarray(q_start, float).reshape(M, 8)
        )
        tucked = np.broadcast_to(np.array([0.2, *TUCKED_ARM]), (M, 8))
        starts = np.asarray(random_starts, float).reshape(M, -1, 8)
        seeds = np.concatenate([first[:, None], tucked[:, None], starts], axis=1)
        return self.batch_ik.solve(T_base @ T, seeds, config)

    # ---- gripper -------------------------------------------------------------------------
    def gripper_opening_m(self) -> float:
        """Distance between the finger pads (m): the sum of both finger joints."""
        return float(self.joint_positions(FINGER_JOINTS).sum())

    def set_gripper_opening(self, finger_m: float) -> None:
        """Reset each finger joint to `finger_m` (0..0.05 m), no physics."""
        v = float(np.clip(finger_m, 0.0, FINGER_MAX_M))
        self.set_joint_positions(FINGER_JOINTS, (v, v))

    def command_gripper(self, finger_m: float, force_n: float = 60.0) -> None:
        """Position-control both fingers towards `finger_m` each with at most `force_n`."""
        v = float(np.clip(finger_m, 0.0, FINGER_MAX_M))
        for n in FINGER_JOINTS:
            recorded.setJointMotorControl2(
                self.body,
                self.joint_index[n],
                pb.POSITION_CONTROL,
                targetPosition=v,
                force=force_n,
                maxVelocity=0.1,
                physicsClientId=self.client,
            )

    def open_gripper(self, force_n: float = 60.0, steps: int = 120) -> float:
        """Open the fingers with `force_n`, stepping the physics; returns the opening (m)."""
        self.command_gripper(FINGER_MAX_M, force_n)
        for _ in range(steps):
            pb.stepSimulation(physicsClientId=self.client)
        return self.gripper_opening_m()

    def close_gripper(self, force_n: float = 60.0, steps: int = 240) -> float:
        """Close the fingers with `force_n` (each), stepping the physics until they stop or
        `steps` pass; returns the final opening (m) (> 0 when something is held)."""
        self.command_gripper(0.0, force_n)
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
        """4x4 pose of ``base_link`` (z = 0 on the floor)."""
        return get_T_world_base(self.body, self.client)

    def set_T_world_base(self, T_world_base: np.ndarray) -> None:
        set_T_world_base(self.body, T_world_base, self.client)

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
        render or check collisions)."""
        goal = (x_m, y_m, yaw_rad)
        for wx, wy, wyaw in turn_drive_turn(self.base_pose_xy_yaw(), goal, step_m, step_rad):
            self.set_base_pose(wx, wy, wyaw)
            if on_step is not None:
                on_step()

    # ---- head camera ---------------------------------------------------------------------
    def point_head(self, target_world: np.ndarray) -> None:
        """Pan and tilt the head (reset, within limits) so the camera looks at the target."""
        T_pan = get_T_world_link(self.body, self.joint_index["head_pan_joint"], self.client)
        pan_now = self.joint_positions(("head_pan_joint",))[0]
        T_body = T_pan @ make_T(rot_z(-pan_now))  # pan-joint frame at zero pan
        d = np.linalg.inv(T_body) @ np.append(np.asarray(target_world, float), 1.0)
        pan = float(np.clip(np.arctan2(d[1], d[0]), *self.limits["head_pan_joint"]))
        self.set_joint_positions(("head_pan_joint",), (pan,))
        T_tilt = get_T_world_link(self.body, self.joint_index["head_tilt_joint"], self.client)
        tilt_now = self.joint_positions(("head_tilt_joint",))[0]
        d = np.linalg.inv(T_tilt) @ np.append(np.asarray(target_world, float), 1.0)
        # positive tilt looks down (rotation about +y)
        tilt = float(
            np.clip(
                tilt_now + np.arctan2(-d[2], np.hypot(d[0], d[1])), *self.limits["head_tilt_joint"]
            )
        )
        self.set_joint_positions(("head_tilt_joint",), (tilt,))

    def T_world_head_camera(self) -> np.ndarray:
        """4x4 pose of the head RGB optical frame (ROS optical axes = opencv axes)."""
        return get_T_world_link(self.body, self.head_camera_link, self.client)

    def head_camera(
        self, width: int = 320, height: int = 240, fov_y_deg: float | None = None
    ) -> PinholeCamera:
        """The head camera as a pinhole (default: the PrimeSense's field of view)."""
        from contacthandover.sim.cameras import FETCH_HEAD_FOV_Y_DEG

        fov = FETCH_HEAD_FOV_Y_DEG if fov_y_deg is None else fov_y_deg
        return PinholeCamera(
            intrinsics_from_fov(width, height, fov), width, height, self.T_world_head_camera()
        )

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


def _fast_visuals(urdf_path: Path) -> Path:
    """The URDF with its COLLADA visuals as OBJ (`visual_cache`: the same renders, a third of
    the load time), or the URDF itself where the cache folder cannot be written (logged)."""
    from contacthandover import assets
    from contacthandover.sim.visual_cache import urdf_with_obj_visuals

    try:
        return urdf_with_obj_visuals(urdf_path, assets.cache_dir())
    except OSError as exc:
        log.warning("loading %s with its COLLADA visuals (cache not written: %s)", urdf_path, exc)
        return urdf_path


def raise_missing(urdf_path: Path, joint: str) -> None:
    from contacthandover.errors import AssetError

    raise AssetError(f"{urdf_path} has no joint '{joint}'; is it the Fetch URDF of the assets?")
