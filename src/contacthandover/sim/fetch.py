"""The Fetch robot (`robot.robots.FETCH`, every name and the home pose read from it): an
`ArmRobot` (joint state, forward kinematics of ``gripper_link``, the gripper, base motion,
collision queries) with an inverse kinematics over the arm and torso and the head camera.

The base is fixed in the physics (``useFixedBase``) and moved by resetting its pose, which is
how the handover turns the robot around. The IK moves only `IK_JOINTS` (torso lift + the
7 arm joints); wheels, head and fingers keep their values and every joint stays inside its
limits (continuous roll joints are limited to [-pi, pi]).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pybullet as pb

from contacthandover.camera_model import PinholeCamera, intrinsics_from_fov
from contacthandover.robot.kinematics import KinematicChain, pose_errors
from contacthandover.robot.robots import FETCH
from contacthandover.sim._pb import get_T_world_base, get_T_world_link, link_index, load_urdf
from contacthandover.sim._pb import set_T_world_base as _set_T_world_base
from contacthandover.sim.arm_robot import ArmRobot, BatchIkResult, IkResult, PlanningLinks
from contacthandover.sim.config import IkConfig
from contacthandover.transforms import make_T, rot_z

_ROBOT = FETCH
IK_JOINTS = _ROBOT.arm.joints  # torso lift + the 7 arm joints
TORSO_JOINT = IK_JOINTS[0]
ARM_JOINTS = IK_JOINTS[1:]
# (left, right): the order `sim.planning` and the grasp execution read the fingers in
FINGER_JOINTS = (_ROBOT.gripper.finger_joints[1], _ROBOT.gripper.finger_joints[0])
HEAD_JOINTS = (_ROBOT.camera.pan_joint, _ROBOT.camera.tilt_joint)
GRIPPER_LINK = _ROBOT.ee_link
HEAD_CAMERA_LINK = _ROBOT.camera.link
FINGER_MAX_M = _ROBOT.gripper.finger_travel_m[1]
# The usual Fetch "tucked" arm (radians), torso down: clear of a table in front.
TUCKED_ARM = _ROBOT.home[1:]
# the palm and the fingers: (right, left) as the description lists them
GRIPPER_LINKS = (GRIPPER_LINK, *_ROBOT.gripper.finger_links)
# The Fetch's links as the motion planner (`sim.planning`) groups them: those that hold or
# carry the object (never checked against it), the moving chain from the torso to the palm,
# the fingers, the links that stay put while the arm moves, and the torso's (moved by its lift)
FINGER_LINKS = (_ROBOT.gripper.finger_links[1], _ROBOT.gripper.finger_links[0])  # (left, right)
HOLDING_LINKS = (GRIPPER_LINK, *FINGER_LINKS, "wrist_roll_link")
ARM_CHAIN = (
    "torso_lift_link",
    "shoulder_pan_link",
    "shoulder_lift_link",
    "upperarm_roll_link",
    "elbow_flex_link",
    "forearm_roll_link",
    "wrist_flex_link",
    "wrist_roll_link",
    GRIPPER_LINK,
)
STATIC_LINKS = (
    "base_link",
    "r_wheel_link",
    "l_wheel_link",
    "head_pan_link",
    "head_tilt_link",
    "bellows_link",
    "bellows_link2",
    "estop_link",
    "laser_link",
    "torso_fixed_link",
)
TORSO_LINKS = ("torso_lift_link", "head_pan_link", "head_tilt_link", "bellows_link")
_DEFAULT_IK = IkConfig()  # the default of the functions below
log = logging.getLogger(__name__)


class BatchIk:
    """Numpy kinematics of the `IK_JOINTS` chain (torso lift + 7 arm joints) in the
    ``base_link`` frame (`robot.kinematics.KinematicChain` from the URDF: forward kinematics
    and the Jacobian) and a damped least-squares IK with random restarts, vectorised over
    many targets (the grasp candidates' reachability in one call). Pure arithmetic: no
    PyBullet state is touched; the arm is treated as unobstructed (collisions are checked
    elsewhere)."""

    def __init__(self, urdf_path: Path, lower: np.ndarray, upper: np.ndarray):
        self.chain = KinematicChain.from_urdf(urdf_path, IK_JOINTS, GRIPPER_LINK)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint frames (..., 8, 4, 4) after each joint's origin (before its motion) and the
        ``gripper_link`` pose (..., 4, 4), base_link frame, for configurations (..., 8)."""
        return self.chain.frames(q)

    def forward(self, q: np.ndarray) -> np.ndarray:
        """``T_base_gripper`` (..., 4, 4) for configurations (..., 8)."""
        return self.chain.forward(q)

    def _step(self, q, T_target, damping, max_step):
        """One damped least-squares step for each row: new q and the errors (m, rad)."""
        J, T = self.chain.jacobian(q)
        e_p, e_r = pose_errors(T_target, T)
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
        dp, dr = pose_errors(T_rep, self.forward(q))
        e_p, e_r = np.linalg.norm(dp, axis=1), np.linalg.norm(dr, axis=1)
        ok = (e_p < config.tol_position_m) & (e_r < config.tol_angle_rad)
        cost = (e_p + 0.1 * e_r).reshape(M, K) + np.where(ok, 0.0, 1e3).reshape(M, K)
        best = np.argmin(cost, axis=1)
        pick = np.arange(M) * K + best
        return BatchIkResult(q[pick], e_p[pick], e_r[pick], ok[pick])


class Fetch(ArmRobot):
    """One loaded Fetch in a PyBullet client (`ArmRobot` with the `FETCH` description; the
    end-effector link is ``gripper_link``)."""

    def __init__(self, client: int, urdf_path: Path, T_world_base: np.ndarray | None = None):
        self._batch_ik: BatchIk | None = None
        body = load_urdf(_fast_visuals(Path(urdf_path)), client, useFixedBase=True)
        hint = "is it the Fetch URDF of the assets?"
        super().__init__(client, body, _ROBOT, urdf_path, hint, HEAD_JOINTS, FINGER_JOINTS)
        self.gripper_link = self.ee_link
        self.head_camera_link = link_index(self.body, HEAD_CAMERA_LINK, client)
        self._ik_slots = [self.movable.index(self.joint_index[n]) for n in IK_JOINTS]
        self.lower = np.array([self.limits[n][0] for n in IK_JOINTS])
        self.upper = np.array([self.limits[n][1] for n in IK_JOINTS])
        if T_world_base is not None:
            self.set_T_world_base(T_world_base)
        self.set_joint_positions(ARM_JOINTS, TUCKED_ARM)
        self.set_joint_positions((TORSO_JOINT,), (_ROBOT.home[0],))
        self.set_gripper_opening(FINGER_MAX_M)
        self.hold_position()

    @property
    def grip_point_ee(self) -> np.ndarray:
        """The origin of ``gripper_link``: it lies between the finger pads (1 mm from their
        centre), and the Fetch's records measure "near the gripper" from it."""
        return np.zeros(3)

    @property
    def planning_links(self) -> PlanningLinks:
        """The Fetch's link groups for the planner (this module's constants)."""
        return PlanningLinks(ARM_CHAIN, HOLDING_LINKS, STATIC_LINKS, TORSO_LINKS)

    # ---- joint state ---------------------------------------------------------------------
    def set_arm_configuration(self, arm_rad: Sequence[float], torso_m: float | None = None) -> None:
        """Reset the 7 arm joints (and the torso if given), clamped to their limits."""
        arm = np.clip(np.asarray(arm_rad, float), self.lower[1:], self.upper[1:])
        self.set_joint_positions(ARM_JOINTS, arm)
        if torso_m is not None:
            self.set_joint_positions((TORSO_JOINT,), (np.clip(torso_m, *self.limits[TORSO_JOINT]),))

    def hold_position(self) -> None:
        """Position-control every movable joint at its current value (so stepping the physics
        does not let the arm sag), each with its URDF effort (at least 10)."""
        names = [n for n, j in self.joint_index.items() if j in self.movable]
        targets = [
            pb.getJointState(self.body, self.joint_index[n], physicsClientId=self.client)[0]
            for n in names
        ]
        self.position_control(names, targets, [max(self.max_force[n], 10.0) for n in names])

    # ---- kinematics ----------------------------------------------------------------------
    def T_world_gripper(self) -> np.ndarray:
        """4x4 pose of ``gripper_link`` at the current joint state (`T_world_ee`)."""
        return self.T_world_ee()

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """(8,) uniform sample inside the IK joints' limits."""
        return rng.uniform(self.lower, self.upper)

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
        limits = dict(
            lowerLimits=lower.tolist(),
            upperLimits=upper.tolist(),
            jointRanges=(upper - lower).tolist(),
            jointDamping=damping.tolist(),
        )
        best = (np.inf, np.inf, self.joint_positions(IK_JOINTS))
        attempts = 0
        start = np.asarray(q_start, float) if q_start is not None else best[2]
        rest = current.copy()  # the rest pose: the frozen joints, then the IK joints as set
        for attempt in range(config.restarts + 1):
            attempts = attempt + 1
            q = start if attempt == 0 else self.random_configuration(rng)
            q = np.clip(q, self.lower, self.upper)
            self.set_joint_positions(IK_JOINTS, q)
            for _ in range(config.calls):
                rest[self._ik_slots] = q
                sol = pb.calculateInverseKinematics(
                    self.body,
                    self.gripper_link,
                    pos,
                    quat_xyzw,
                    restPoses=rest.tolist(),
                    maxNumIterations=config.iterations_per_call,
                    residualThreshold=1e-5,
                    physicsClientId=self.client,
                    **limits,
                )
                q = np.clip(np.asarray(sol)[self._ik_slots], self.lower, self.upper)
                self.set_joint_positions(IK_JOINTS, q)
                e_pos, e_ang = self._pose_error(T_target, quat_xyzw)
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
    def set_gripper_opening(self, finger_m: float) -> None:
        """Reset each finger joint to `finger_m` (0..0.05 m), no physics."""
        self.reset_fingers(finger_m)

    def command_gripper(self, finger_m: float, force_n: float = 60.0) -> None:
        """Position-control both fingers towards `finger_m` each with at most `force_n`."""
        self.command_fingers(finger_m, force_n)

    def open_gripper(self, force_n: float = 60.0, steps: int = 120) -> float:
        """Open the fingers with `force_n`, stepping the physics; returns the opening (m)."""
        return super().open_gripper(force_n, steps)

    def close_gripper(self, force_n: float = 60.0, steps: int = 240) -> float:
        """Close the fingers with `force_n` (each), stepping the physics until they stop or
        `steps` pass; returns the final opening (m) (> 0 when something is held)."""
        return super().close_gripper(force_n, steps)

    # ---- base ----------------------------------------------------------------------------
    def T_world_base(self) -> np.ndarray:
        """4x4 pose of ``base_link`` (z = 0 on the floor)."""
        return get_T_world_base(self.body, self.client)

    def set_T_world_base(self, T_world_base: np.ndarray) -> None:
        _set_T_world_base(self.body, T_world_base, self.client)

    # ---- head camera ---------------------------------------------------------------------
    def point_head(self, target_world: np.ndarray) -> None:
        """Pan and tilt the head (reset, within limits) so the camera looks at the target."""
        T_pan = get_T_world_link(self.body, self.joint_index[HEAD_JOINTS[0]], self.client)
        pan_now = self.joint_positions(HEAD_JOINTS[:1])[0]
        T_body = T_pan @ make_T(rot_z(-pan_now))  # pan-joint frame at zero pan
        d = np.linalg.inv(T_body) @ np.append(np.asarray(target_world, float), 1.0)
        pan = float(np.clip(np.arctan2(d[1], d[0]), *self.limits[HEAD_JOINTS[0]]))
        self.set_joint_positions(HEAD_JOINTS[:1], (pan,))
        T_tilt = get_T_world_link(self.body, self.joint_index[HEAD_JOINTS[1]], self.client)
        tilt_now = self.joint_positions(HEAD_JOINTS[1:])[0]
        d = np.linalg.inv(T_tilt) @ np.append(np.asarray(target_world, float), 1.0)
        # positive tilt looks down (rotation about +y)
        tilt = float(
            np.clip(
                tilt_now + np.arctan2(-d[2], np.hypot(d[0], d[1])), *self.limits[HEAD_JOINTS[1]]
            )
        )
        self.set_joint_positions(HEAD_JOINTS[1:], (tilt,))

    def T_world_head_camera(self) -> np.ndarray:
        """4x4 pose of the head RGB optical frame (ROS optical axes = opencv axes)."""
        return get_T_world_link(self.body, self.head_camera_link, self.client)

    def head_camera(
        self, width: int = 320, height: int = 240, fov_y_deg: float | None = None
    ) -> PinholeCamera:
        """The head camera as a pinhole (default: the PrimeSense's field of view)."""
        fov = _ROBOT.camera.fov_y_deg if fov_y_deg is None else fov_y_deg
        return PinholeCamera(
            intrinsics_from_fov(width, height, fov), width, height, self.T_world_head_camera()
        )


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
