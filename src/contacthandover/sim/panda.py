"""The Franka Panda on a pedestal: an `ArmRobot` (`sim.arm_robot`: joint state, gripper, base
pose, collision queries) with its loading, IK of ``panda_hand`` and joint-limit safety. Every
name and number comes from its description (`robot.robots.PANDA`), so `PedestalArm` carries
any arm described with a pedestal base (`Panda` is its alias).

The base is a static box (the pedestal, `BaseDescription.pedestal_size_m` x height) with the
arm's root link bolted on its top centre; both are moved together by resetting their pose,
as the Fetch's base is (``T_world_base``: the pedestal's footprint on the floor, x forward).

IK: damped least squares on the URDF's kinematic chain (`robot.kinematics`, numpy), from
several starts at once, every step clamped to the limits; the chosen solution is checked by
PyBullet's own forward kinematics of ``panda_hand``. (PyBullet's ``calculateInverseKinematics``,
called repeatedly with 4 random restarts as `sim.fetch` does, missed 14 of 63 table and
handover poses by 4-107 mm.)

Joint-limit safety: every configuration this module sets or commands is clamped to the
description's limits (Franka's soft limits, inside the URDF's hard ones), a commanded target
outside them is refused (`InputError`), and `limit_margin` reports how close the arm is.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
import pybullet as pb

from contacthandover.errors import AssetError, InputError
from contacthandover.robot.description import RobotDescription
from contacthandover.robot.kinematics import KinematicChain
from contacthandover.robot.robots import PANDA
from contacthandover.sim._pb import get_T_world_base, load_urdf, set_T_world_base
from contacthandover.sim.arm_robot import ArmRobot, BatchIkResult, IkResult
from contacthandover.sim.config import IkConfig

PEDESTAL_RGBA = (0.35, 0.35, 0.38, 1.0)
_DEFAULT_IK = IkConfig(tol_position_m=1e-3, converged_position_m=2e-4, converged_angle_rad=2e-3)


class PedestalArm(ArmRobot):
    """One arm on its pedestal in a PyBullet client, from its description (default: the
    Panda; any `RobotDescription` with a pedestal base and a parallel gripper)."""

    def __init__(
        self,
        client: int,
        T_world_base: np.ndarray | None = None,
        description: RobotDescription = PANDA,
    ):
        if description.base.kind != "pedestal":
            raise InputError(
                f"sim.panda builds a pedestal base; robot {description.name} has a "
                f"{description.base.kind} base"
            )
        d = description
        urdf_path = d.urdf_path()
        self.T_base_root = d.base.T_base_root()
        sx, sy = d.base.pedestal_size_m
        h = d.base.pedestal_height_m
        half = [sx / 2, sy / 2, h / 2]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
        vis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half, rgbaColor=PEDESTAL_RGBA, physicsClientId=client
        )
        self.pedestal = pb.createMultiBody(0, col, vis, [0, 0, h / 2], physicsClientId=client)
        body = load_urdf(urdf_path, client, useFixedBase=True, basePosition=[0, 0, h])
        super().__init__(client, body, d, urdf_path, f"is it the {d.name} URDF?")
        self.lower, self.upper = d.arm.lower_array, d.arm.upper_array
        for name, lo, hi in zip(self.arm_joints, self.lower, self.upper, strict=True):
            ulo, uhi = self.limits[name]
            if not ulo <= lo <= hi <= uhi:
                raise AssetError(
                    f"{name}: the description's limits [{lo}, {hi}] leave the URDF's [{ulo}, {uhi}]"
                )
        self._chain: KinematicChain | None = None
        if T_world_base is not None:
            self.set_T_world_base(T_world_base)
        self.set_joint_positions(self.arm_joints, d.home)
        self.set_gripper_opening(d.gripper.max_width_m)
        self.hold_position()

    @property
    def bodies(self) -> tuple[int, ...]:
        """The arm and its pedestal."""
        return (self.body, self.pedestal)

    # ---- joint state ---------------------------------------------------------------------
    def set_joint_positions(self, names: Sequence[str], values: Sequence[float]) -> None:
        """Reset joints to `values` (no physics, velocities zeroed); arm joints are clamped to
        the description's limits, fingers to their travel."""
        lo_f, hi_f = self.description.gripper.finger_travel_m
        for n, v in zip(names, values, strict=True):
            if n in self.arm_joints:
                k = self.arm_joints.index(n)
                v = np.clip(v, self.lower[k], self.upper[k])
            elif n in self.finger_joints:
                v = np.clip(v, lo_f, hi_f)
            super().set_joint_positions((n,), (v,))

    def set_arm_configuration(self, q_rad: Sequence[float]) -> None:
        """Reset the arm joints (J,) (clamped to the limits)."""
        self.set_joint_positions(self.arm_joints, q_rad)

    def limit_margin(self, q_rad: Sequence[float] | None = None) -> np.ndarray:
        """(J,) rad (m) from each arm joint to its nearer limit at `q_rad` (default: now); < 0 is
        outside."""
        q = self.joint_positions() if q_rad is None else np.asarray(q_rad, float)
        return self.description.arm.limit_margin(q)

    def hold_position(self, arm_force_n: float | None = None) -> None:
        """Position-control every arm and finger joint at its current value (the URDF's effort
        limit each, or `arm_force_n` for the arm joints)."""
        names = (*self.arm_joints, *self.finger_joints)
        forces = [
            arm_force_n if arm_force_n is not None and n in self.arm_joints else self.max_force[n]
            for n in names
        ]
        self.position_control(names, self.joint_positions(names), forces)

    def command_arm(self, q_rad: Sequence[float], arm_force_n: float | None = None) -> None:
        """Position-control the arm towards `q_rad` (J,); `InputError` if it leaves the
        limits (the safety rule: the simulator never asks for a configuration outside them)."""
        q = np.asarray(q_rad, float)
        margin = self.limit_margin(q)
        if q.shape != (len(self.arm_joints),) or not np.isfinite(q).all():
            raise InputError(f"an arm target needs {len(self.arm_joints)} finite angles, got {q}")
        if (margin < -1e-9).any():
            bad = [n for n, m in zip(self.arm_joints, margin, strict=True) if m < -1e-9]
            raise InputError(f"arm target outside the joint limits at {', '.join(bad)}")
        arm = self.arm_joints
        forces = [self.max_force[n] if arm_force_n is None else arm_force_n for n in arm]
        self.position_control(arm, [float(v) for v in q], forces)

    def move_arm(
        self,
        q_target_rad: Sequence[float],
        step_rad: float = 0.02,
        steps_per_waypoint: int = 4,
        settle_steps: int = 60,
        arm_force_n: float | None = None,
    ) -> np.ndarray:
        """Drive the arm to `q_target_rad` through joint-space waypoints at most `step_rad`
        apart, stepping the physics; returns the configuration reached."""
        q0 = self.joint_positions()
        q1 = np.asarray(q_target_rad, float)
        n = max(1, int(np.ceil(np.abs(q1 - q0).max() / step_rad)))
        for k in range(1, n + 1):
            self.command_arm(q0 + (q1 - q0) * k / n, arm_force_n)
            for _ in range(steps_per_waypoint):
                pb.stepSimulation(physicsClientId=self.client)
        for _ in range(settle_steps):
            pb.stepSimulation(physicsClientId=self.client)
        return self.joint_positions()

    # ---- kinematics ----------------------------------------------------------------------
    @property
    def chain(self) -> KinematicChain:
        """The arm's kinematic chain from the URDF (root link to the ee link), built once."""
        if self._chain is None:
            self._chain = KinematicChain.from_urdf(
                self.urdf_path, self.arm_joints, self.description.ee_link
            )
        return self._chain

    def solve_ik(
        self,
        T_world_ee_target: np.ndarray,
        rng: np.random.Generator,
        config: IkConfig = _DEFAULT_IK,
        q_start: Sequence[float] | None = None,
        apply: bool = False,
        random_seeds: int = 16,
    ) -> IkResult:
        """Arm joint positions (J,) putting the end-effector link at the target (4x4, world),
        inside the limits: damped least squares on the URDF's chain
        (`KinematicChain.solve_ik`) from the current configuration (or `q_start`), home, carry
        and `random_seeds` uniform samples inside the limits at once (with ``config.restarts``
        0, a waypoint's continuation, from `q_start` alone); the chosen solution is
        then set in PyBullet and its error measured there (``success``: within the config's
        tolerances). Pure state: the physics never steps and the joint state is restored
        unless `apply`. An unreachable pose returns the best configuration found with
        ``success=False``."""
        t0 = time.perf_counter()
        T_target = np.asarray(T_world_ee_target, float)
        if T_target.shape != (4, 4) or not np.isfinite(T_target).all():
            raise InputError(f"an IK target must be a finite 4x4 pose, got shape {T_target.shape}")
        d = self.description
        first = self.joint_positions() if q_start is None else np.asarray(q_start, float)
        if config.restarts == 0:  # a continuation (waypoints of a Cartesian line): from the
            # start only, as the Fetch's IK does; another seed's solution is another branch,
            # and a line's waypoint solved there jumps the arm (a 5 cm swing in 3 steps of an
            # approach, tests/sim/test_panda_grasp_execution.py)
            seeds = first[None]
        else:
            fixed = [first, np.array(d.home)]
            fixed += [np.array(d.carry)] if d.carry is not None else []
            seeds = np.vstack(
                [*fixed, rng.uniform(self.lower, self.upper, (random_seeds, self.lower.size))]
            )
        T_world_root = self.T_world_base() @ self.T_base_root
        q, e_p, e_r = self.chain.solve_ik(
            np.linalg.inv(T_world_root) @ T_target,
            seeds,
            self.lower,
            self.upper,
            tol_position_m=config.converged_position_m,
            tol_angle_rad=config.converged_angle_rad,
        )
        q_best = q[int(np.argmin(_choice_cost(q, e_p, e_r, first, config, self.lower, self.upper)))]
        saved = self.save()
        self.set_arm_configuration(q_best)
        e_pos, e_ang = self._pose_error(T_target)  # measured in PyBullet
        self.restore(saved)
        if apply:
            self.set_arm_configuration(q_best)
        success = bool(e_pos < config.tol_position_m and e_ang < config.tol_angle_rad)
        return IkResult(q_best, e_pos, e_ang, success, len(seeds), time.perf_counter() - t0)

    def solve_ik_batch(
        self,
        T_world_ee_targets: np.ndarray,
        rng: np.random.Generator | np.ndarray,
        config: IkConfig = _DEFAULT_IK,
        q_start: np.ndarray | None = None,
        random_seeds: int = 12,
    ) -> BatchIkResult:
        """IK for M end-effector targets (M, 4, 4, world) at once, each from the current
        configuration (or its row of `q_start` (M, J)), home, carry and `random_seeds` uniform
        samples drawn from `rng` (or, where `rng` is an array (M, R, J), those starts, as
        `Fetch.solve_ik_batch` takes them): the best start per target (converged, then within
        tolerance, each by the least joint travel). Errors are the URDF chain's (equal to
        PyBullet's forward kinematics to 2e-6 m, tests/sim/test_panda.py); the joint state is
        not touched."""
        T = np.asarray(T_world_ee_targets, float).reshape(-1, 4, 4)
        M, n_j = T.shape[0], self.lower.size
        d = self.description
        first = (
            np.broadcast_to(self.joint_positions(), (M, n_j))
            if q_start is None
            else np.asarray(q_start, float).reshape(M, n_j)
        )
        fixed = [np.array(d.home)] + ([np.array(d.carry)] if d.carry is not None else [])
        if isinstance(rng, np.random.Generator):
            starts = rng.uniform(self.lower, self.upper, (M, random_seeds, n_j))
        else:
            starts = np.asarray(rng, float).reshape(M, -1, n_j)
        seeds = np.concatenate(
            [
                first[:, None],
                np.broadcast_to(np.array(fixed), (M, len(fixed), n_j)),
                starts,
            ],
            axis=1,
        )
        T_root_world = np.linalg.inv(self.T_world_base() @ self.T_base_root)
        q, e_p, e_r = self.chain.solve_ik(
            T_root_world @ T,
            seeds,
            self.lower,
            self.upper,
            tol_position_m=config.converged_position_m,
            tol_angle_rad=config.converged_angle_rad,
        )
        pick = np.argmin(
            _choice_cost(q, e_p, e_r, first[:, None], config, self.lower, self.upper), axis=1
        )
        rows = np.arange(M)
        e_p, e_r = e_p[rows, pick], e_r[rows, pick]
        ok = (e_p < config.tol_position_m) & (e_r < config.tol_angle_rad)
        return BatchIkResult(q[rows, pick], e_p, e_r, ok)

    # ---- gripper -------------------------------------------------------------------------
    def set_gripper_opening(self, width_m: float) -> None:
        """Reset the fingers to an opening of `width_m` (clamped to the travel), no physics."""
        self.reset_fingers(width_m / 2)

    def command_gripper(self, width_m: float, force_n: float | None = None) -> None:
        """Position-control both fingers towards an opening of `width_m`, each with at most
        `force_n` (default: the description's finger force)."""
        self.command_fingers(width_m / 2, force_n)

    # ---- base ----------------------------------------------------------------------------
    def T_world_base(self) -> np.ndarray:
        """4x4 pose of the base frame: the pedestal's footprint centre on the floor."""
        return get_T_world_base(self.body, self.client) @ np.linalg.inv(self.T_base_root)

    def set_T_world_base(self, T_world_base: np.ndarray) -> None:
        T = np.asarray(T_world_base, float)
        set_T_world_base(self.body, T @ self.T_base_root, self.client)
        T_ped = T.copy()
        T_ped[:3, 3] = T[:3, 3] + T[:3, 2] * (self.description.base.pedestal_height_m / 2)
        set_T_world_base(self.pedestal, T_ped, self.client)

    # ---- camera --------------------------------------------------------------------------
    def camera(self, width: int = 320, height: int = 240):
        """The description's fixed camera as a pinhole (`PinholeCamera`) in the world."""
        from contacthandover.sim.cameras import camera_looking_at

        cam = self.description.camera
        T = self.T_world_base()
        eye = T[:3, :3] @ np.array(cam.position_base_m) + T[:3, 3]
        target = T[:3, :3] @ np.array(cam.target_base_m) + T[:3, 3]
        return camera_looking_at(eye, target, width, height, cam.fov_y_deg)


Panda = PedestalArm  # the Panda is its default description


LIMIT_CLEARANCE_RAD = 0.15  # a solution this near a joint limit is chosen only if no other is


def _choice_cost(q, e_p, e_r, q_first, config: IkConfig, lower=None, upper=None) -> np.ndarray:
    """Which IK start wins (smallest): converged first, then within tolerance, each by the
    least joint travel from `q_first`, a solution within `LIMIT_CLEARANCE_RAD` of a joint
    limit (`lower`, `upper` (J,)) after those clear of them (a Cartesian line followed from
    there would run into the limit and jump branches); the others by their error. Shapes
    (..., K)."""
    converged = (e_p < config.converged_position_m) & (e_r < config.converged_angle_rad)
    ok = (e_p < config.tol_position_m) & (e_r < config.tol_angle_rad)
    travel = np.abs(q - q_first).sum(-1)
    if lower is not None:
        margin = np.minimum(q - lower, upper - q).min(-1)
        travel = travel + np.where(margin < LIMIT_CLEARANCE_RAD, 50.0, 0.0)
    return np.where(converged, travel, np.where(ok, 100.0 + travel, 1e3 + e_p + 0.1 * e_r))
