"""Execute ranked grasps with the Fetch: pre-grasp, approach, close, lift, carry, check.

For each grasp in the given order (at most ``max_attempts`` tried):

1. **Table check (pure geometry):** the gripper boxes (`robot.gripper`, at the approach
   opening) at the grasp and the pre-grasp pose against the table box (separating-axis
   test). A colliding grasp is backed off along its approach (up to 2.5 cm, the contact
   staying between the pads; Fetch fingers are longer than the Panda's, so flat objects need
   it) and skipped, without counting as an attempt, if it still collides.
2. **IK (pure state):** arm + torso IK (`Fetch.solve_ik`) to the pre-grasp pose (backed off
   ``pregrasp_backoff_m`` along the approach axis, gripper_link +x) and to the grasp pose;
   then every robot link against the table at both configurations, and against the object at
   the pre-grasp (resetJointState + getClosestPoints).
3. **Physics:** the arm is *reset* to the pre-grasp configuration (no path planning from the
   tucked pose), the fingers opened; from there on everything is simulated: the approach
   along a straight Cartesian line (IK waypoints, joint position control at high force),
   closing the fingers under force-limited position control, a straight lift of ``lift_m``
   and a horizontal carry of ``carry_m`` towards the robot.
4. **Success** = after the lift AND after the carry (and a short hold) the object's lowest
   point is above the table top + ``off_table_m`` and it touches both fingers (or one finger
   while overlapping the closing volume).

A failed attempt restores the world (``pb.restoreState`` of the state at entry: object at
rest, robot as it was) before the next one. Every attempt is recorded with its index into the
given arrays, an outcome and a reason. On success the world is left with the object held.

Side effects on the world (idempotent): finger and object friction (`GraspExecutionConfig`)
and the solver iterations are raised, as a grasp under PyBullet's defaults slips.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from contacthandover.errors import InputError
from contacthandover.robot.gripper import (
    FetchGripperGeometry,
    fetch_gripper_geometry,
    pose_closing_volumes,
    pose_gripper_boxes,
)
from contacthandover.sim._pb import body_aabb
from contacthandover.sim.config import GraspExecutionConfig
from contacthandover.sim.fetch import FINGER_JOINTS, FINGER_MAX_M, IK_JOINTS
from contacthandover.transforms import apply, invert, make_T

log = logging.getLogger(__name__)

FINGER_LINKS = ("r_gripper_finger_link", "l_gripper_finger_link")
_DEFAULT_GRASP = GraspExecutionConfig()  # the default of the functions below


@dataclass(frozen=True)
class GraspAttempt:
    """One grasp tried (or skipped): ``index`` into the given arrays, ``outcome`` one of
    success / skipped_table / ik_failed / collision / missed / slipped / invalid, a reason."""

    index: int
    outcome: str
    reason: str
    seconds: float
    ik_position_error_m: float | None = None
    ik_angle_error_rad: float | None = None
    finger_opening_m: float | None = None
    depth_shift_m: float = 0.0  # how far the grasp was backed off to clear the table

    def to_json(self) -> dict:
        return {k: v for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class GraspExecution:
    """Result of `execute_ranked_grasps`. ``T_obj_gripper`` (4x4): the realised grasp, gripper
    pose in the object's mesh frame at the end (after lift and carry); ``T_world_gripper``
    and ``T_world_obj`` there too (None when no grasp succeeded)."""

    success: bool
    executed_index: int | None
    attempts: tuple[GraspAttempt, ...]
    T_obj_gripper: np.ndarray | None
    T_world_gripper: np.ndarray | None
    T_world_obj: np.ndarray | None
    failure: str | None
    timings_s: dict

    def attempts_json(self) -> list[dict]:
        return [a.to_json() for a in self.attempts]

    def to_json(self) -> dict:
        def arr(a):
            return None if a is None else np.asarray(a).tolist()

        return {
            "success": self.success,
            "executed_index": self.executed_index,
            "attempts": self.attempts_json(),
            "T_obj_gripper": arr(self.T_obj_gripper),
            "T_world_gripper": arr(self.T_world_gripper),
            "T_world_obj": arr(self.T_world_obj),
            "failure": self.failure,
            "timings_s": dict(self.timings_s),
        }


# ----------------------------------------------------------------------------- geometry
def obb_overlap(
    c_a: np.ndarray,
    R_a: np.ndarray,
    h_a: np.ndarray,
    c_b: np.ndarray,
    R_b: np.ndarray,
    h_b: np.ndarray,
    margin_m: float = 0.0,
) -> bool:
    """Whether two oriented boxes (centre (3,), axes as columns (3, 3), half extents (3,))
    come closer than `margin_m` (separating-axis test over the 15 axes; the margin inflates
    box a)."""
    axes = [R_a[:, i] for i in range(3)] + [R_b[:, i] for i in range(3)]
    for i in range(3):
        for j in range(3):
            c = np.cross(R_a[:, i], R_b[:, j])
            n = np.linalg.norm(c)
            if n > 1e-9:
                axes.append(c / n)
    d = c_b - c_a
    for ax in axes:
        ra = np.abs(R_a.T @ ax) @ (h_a + margin_m)
        rb = np.abs(R_b.T @ ax) @ h_b
        if abs(d @ ax) > ra + rb:
            return False
    return True


def gripper_hits_table(
    world,
    T_world_gripper: np.ndarray,
    width_m: float,
    margin_m: float,
    geometry: FetchGripperGeometry | None = None,
) -> bool:
    """Palm or finger box (opened to `width_m`) at the pose within `margin_m` of the table."""
    boxes = pose_gripper_boxes(T_world_gripper[None], np.array([width_m]), geometry)
    cfg = world.config
    half_t = np.array(
        [cfg.table_size_m[0] / 2, cfg.table_size_m[1] / 2, cfg.table_top_height_m / 2]
    )
    c_t = np.array([*cfg.table_centre_xy, cfg.table_top_height_m / 2])
    return any(
        obb_overlap(
            boxes.centre_world[0, b],
            boxes.R_world_box[0, b],
            boxes.half_extents_m[0, b],
            c_t,
            np.eye(3),
            half_t,
            margin_m,
        )
        for b in range(boxes.centre_world.shape[1])
    )


def _clear_of_table(world, T, open_w, config, geometry) -> tuple[np.ndarray, float, str]:
    """(pose, back-off m, "") for the first back-off along the approach at which neither the
    grasp nor its pre-grasp gripper boxes touch the table, or (T, 0, "grasp"/"pre-grasp")."""
    n = int(round(config.table_backoff_max_m / config.table_backoff_step_m))
    first = ""
    for k in range(n + 1):
        shift = k * config.table_backoff_step_m
        T_k = pregrasp_pose(T, shift)
        for name, P in (
            ("grasp", T_k),
            ("pre-grasp", pregrasp_pose(T_k, config.pregrasp_backoff_m)),
        ):
            if gripper_hits_table(world, P, open_w, config.table_margin_m, geometry):
                first = first or name
                break
        else:
            return T_k, shift, ""
    return T, 0.0, first


def pregrasp_pose(T_world_gripper: np.ndarray, backoff_m: float) -> np.ndarray:
    """The grasp pose moved back by `backoff_m` along its approach axis (gripper_link -x)."""
    T = np.array(T_world_gripper, dtype=float)
    T[:3, 3] -= backoff_m * T[:3, 0]
    return T


def top_down_grasp(
    world, depth_m: float = 0.02, clearance_m: float = 0.012
) -> tuple[np.ndarray, float]:
    """A hand-made top-down grasp of the world's object: ``(T_world_gripper (4, 4), width_m)``.

    Approach straight down (gripper_link +x = world -z), closing across the footprint's narrow
    principal axis through the object's centre of mass; the pads' centre `depth_m` below the
    object's top there, but the fingertips at least `clearance_m` above the table. The width
    is the object's extent along the closing axis within 3 cm of the grasp point."""
    import trimesh

    obj = world._require_object()
    mesh = trimesh.load(str(obj.asset.mesh_path), force="mesh")
    T_world_obj = world.T_world_obj()
    v = apply(T_world_obj, mesh.vertices)
    com = np.asarray(pb.getBasePositionAndOrientation(obj.body, physicsClientId=world.client)[0])
    xy = v[:, :2] - com[:2]
    w, vecs = np.linalg.eigh(np.cov(xy.T))
    minor, major = vecs[:, 0], vecs[:, 1]
    near = np.abs(xy @ major) < 0.03
    if near.sum() < 10:
        near = np.ones(len(v), bool)
    s = xy[near] @ minor
    centre_xy = com[:2] + 0.5 * (s.max() + s.min()) * minor
    width = float(s.max() - s.min())
    top = float(v[near, 2].max())
    g = fetch_gripper_geometry()
    tip_x = max(
        f.origin_m[0] + f.box_link.T_frame_box[0, 3] + f.box_link.half_extents_m[0]
        for f in g.fingers
    )
    z = max(top - depth_m, world.table_top_height_m + clearance_m + tip_x)
    y_axis = np.array([minor[0], minor[1], 0.0])
    y_axis /= np.linalg.norm(y_axis)
    x_axis = np.array([0.0, 0.0, -1.0])
    R = np.stack([x_axis, y_axis, np.cross(x_axis, y_axis)], axis=1)
    return make_T(R, [centre_xy[0], centre_xy[1], z]), width


# ----------------------------------------------------------------------------- physics
def _prepare_dynamics(world, config: GraspExecutionConfig) -> list[int]:
    c, fetch = world.client, world.fetch
    fingers = fetch.links_named(FINGER_LINKS)
    for link in fingers:
        pb.changeDynamics(
            fetch.body,
            link,
            lateralFriction=config.finger_lateral_friction,
            spinningFriction=config.finger_spinning_friction,
            frictionAnchor=1,
            physicsClientId=c,
        )
    pb.changeDynamics(
        world.obj.body,
        -1,
        lateralFriction=config.object_lateral_friction,
        spinningFriction=config.object_spinning_friction,
        physicsClientId=c,
    )
    pb.setPhysicsEngineParameter(numSolverIterations=config.solver_iterations, physicsClientId=c)
    return fingers


def command_arm(fetch, q_ik: np.ndarray, force_n: float) -> None:
    """Position-control the torso + arm joints towards `q_ik` (8,) with `force_n` each."""
    idx = [fetch.joint_index[n] for n in IK_JOINTS]
    pb.setJointMotorControlArray(
        fetch.body,
        idx,
        pb.POSITION_CONTROL,
        targetPositions=list(map(float, q_ik)),
        forces=[force_n] * len(idx),
        physicsClientId=fetch.client,
    )


def servo_cartesian(
    world,
    targets: Sequence[np.ndarray],
    grip_m: float,
    grip_force_n: float,
    config: GraspExecutionConfig,
    rng: np.random.Generator,
) -> float:
    """Follow gripper_link poses (world) with IK waypoints (seeded from the last solution)
    under joint position control, fingers held at `grip_m` with `grip_force_n`; then settle.
    Returns the worst waypoint IK position error (m)."""
    fetch = world.fetch
    q = fetch.joint_positions(IK_JOINTS)
    worst = 0.0
    for T in targets:
        res = fetch.solve_ik(T, rng, config.waypoint_ik, q_start=q)
        q = res.joint_positions
        worst = max(worst, res.position_error_m)
        command_arm(fetch, q, config.arm_force_n)
        fetch.command_gripper(grip_m, grip_force_n)
        world.step(config.steps_per_waypoint)
    world.step(config.settle_steps)
    return worst


def line_poses(T_from: np.ndarray, offset_world: np.ndarray, spacing_m: float) -> list:
    """Poses from `T_from` translated along `offset_world` (3,) in steps of ~`spacing_m`."""
    n = max(1, int(np.ceil(np.linalg.norm(offset_world) / spacing_m)))
    out = []
    for k in range(1, n + 1):
        T = np.array(T_from, dtype=float)
        T[:3, 3] += offset_world * k / n
        out.append(T)
    return out


def object_grip_state(
    world, config: GraspExecutionConfig, width_m: float | None = None
) -> tuple[bool, bool, str]:
    """(off_table, between_fingers, why-not) for the world's object, from the current state."""
    c, fetch, obj = world.client, world.fetch, world.obj
    lo, _ = body_aabb(obj.body, c)
    off = bool(lo[2] > world.table_top_height_m + config.off_table_m)
    pb.performCollisionDetection(physicsClientId=c)
    touching, near_points = [], []
    for link in fetch.links_named(FINGER_LINKS):
        pts = pb.getClosestPoints(fetch.body, obj.body, 0.05, linkIndexA=link, physicsClientId=c)
        touching.append(any(q[8] <= config.contact_distance_m for q in pts))
        near_points.extend(q[6] for q in pts)  # closest points on the object
    between = all(touching)
    if not between and any(touching) and near_points:
        # one finger touches: still between the fingers if the object's points closest to
        # the fingers lie in the closing volume
        from contacthandover.robot.gripper import points_in_boxes

        w = fetch.gripper_opening_m() if width_m is None else width_m
        box = pose_closing_volumes(fetch.T_world_gripper()[None], np.array([w]))
        between = bool(points_in_boxes(np.array(near_points), box).any())
    why = []
    if not off:
        why.append(f"lowest point {lo[2] - world.table_top_height_m:+.3f} m from the table top")
    if not between:
        why.append(f"finger contacts (r, l) = {tuple(touching)}")
    return off, between, "; ".join(why)


# ----------------------------------------------------------------------------- main loop
def execute_ranked_grasps(
    world,
    T_world_gripper: np.ndarray,
    widths_m: np.ndarray,
    order: Sequence[int] | None = None,
    config: GraspExecutionConfig = _DEFAULT_GRASP,
    rng: np.random.Generator | None = None,
    max_attempts: int | None = None,
    observer: Callable[[str, int], None] | None = None,
) -> GraspExecution:
    """Try the grasps ``T_world_gripper`` (M, 4, 4, Fetch gripper_link in world) with opening
    ``widths_m`` (M,) metres in `order` (indices, default 0..M-1) until one succeeds or
    ``max_attempts`` (argument, else ``config.max_attempts``) have been executed or failed IK.
    Never raises for unreachable or colliding grasps: see the module docstring. `observer`
    (optional) is called as ``observer(phase, index)`` at "pregrasp", "approached", "closed",
    "lifted" and "carried" (e.g. to render pictures)."""
    t0 = time.perf_counter()
    rng = rng if rng is not None else np.random.default_rng(0)
    limit = int(config.max_attempts if max_attempts is None else max_attempts)
    T_all, w_all, order = _grasp_arrays(world, T_world_gripper, widths_m, order)

    fetch, c = world.fetch, world.client
    _prepare_dynamics(world, config)
    geometry = fetch_gripper_geometry()
    attempts: list[GraspAttempt] = []
    timings = {"checks": 0.0, "ik": 0.0, "physics": 0.0}
    state = pb.saveState(physicsClientId=c)
    robot_state = fetch.save()
    tried = 0
    try:
        for index in order:
            if tried >= limit:
                break
            ta = time.perf_counter()

            def record(outcome, reason, _i=index, _t=ta, **kw):
                attempts.append(GraspAttempt(_i, outcome, reason, time.perf_counter() - _t, **kw))

            check = _check_grasp(
                world,
                T_all[index],
                float(w_all[index]),
                config,
                geometry,
                rng,
                timings,
                robot_state,
            )
            tried += check.counted
            if check.outcome:
                record(check.outcome, check.reason, **check.ik_kw)
                continue
            t1 = time.perf_counter()
            observe = (lambda phase, i=index: observer(phase, i)) if observer else None
            outcome, reason, opening = _execute_one(
                world, check.T, check.T_pre, check.q_pre, check.open_w, config, rng, observe
            )
            timings["physics"] += time.perf_counter() - t1
            record(outcome, reason, finger_opening_m=opening, **check.ik_kw)
            if outcome == "success":
                T_wg, T_wo = fetch.T_world_gripper(), world.T_world_obj()
                timings["total"] = time.perf_counter() - t0
                return GraspExecution(
                    True, index, tuple(attempts), invert(T_wo) @ T_wg, T_wg, T_wo, None, timings
                )
            log.info("grasp %d: %s (%s)", index, outcome, reason)
            pb.restoreState(state, physicsClientId=c)
            fetch.hold_position()
    finally:
        pb.removeState(state, physicsClientId=c)
    # nothing worked: leave the world as it was at entry
    fetch.restore(robot_state)
    fetch.hold_position()
    timings["total"] = time.perf_counter() - t0
    failure = _failure_summary(order, attempts)
    return GraspExecution(False, None, tuple(attempts), None, None, None, failure, timings)


def _grasp_arrays(
    world, T_world_gripper: np.ndarray, widths_m: np.ndarray, order: Sequence[int] | None
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """The checked inputs of `execute_ranked_grasps`: poses (M, 4, 4), widths (M,) metres and
    the order (indices into them; default 0..M-1). Raises `InputError` for mismatched
    arrays, an index out of range or a world without an object."""
    T_all = np.asarray(T_world_gripper, dtype=float).reshape(-1, 4, 4)
    w_all = np.asarray(widths_m, dtype=float).reshape(-1)
    if T_all.shape[0] != w_all.shape[0]:
        raise InputError(f"{T_all.shape[0]} grasp poses but {w_all.shape[0]} widths")
    order = list(range(len(w_all))) if order is None else [int(i) for i in order]
    if any(i < 0 or i >= len(w_all) for i in order):
        raise InputError(f"grasp order indexes outside 0..{len(w_all) - 1}")
    if world.obj is None:
        raise InputError("the world has no object to grasp; build it with an object name")
    return T_all, w_all, order


@dataclass(frozen=True)
class _CheckedGrasp:
    """What `_check_grasp` found for one grasp. ``outcome`` "" when it may be executed, else
    why not (invalid / skipped_table / ik_failed / collision) with ``reason``; ``counted``:
    whether it counts as an attempt (it got past the table check); ``ik_kw``: the IK fields
    of its `GraspAttempt`. To execute: ``T`` (4x4, world, backed off clear of the table),
    ``T_pre`` its pre-grasp pose, ``open_w`` the approach opening (m) and ``q_pre`` (8,) the
    pre-grasp configuration."""

    outcome: str
    reason: str = ""
    counted: bool = False
    ik_kw: dict = field(default_factory=dict)
    T: np.ndarray | None = None
    T_pre: np.ndarray | None = None
    open_w: float = 0.0
    q_pre: np.ndarray | None = None


def _check_grasp(
    world,
    T: np.ndarray,
    width: float,
    config: GraspExecutionConfig,
    geometry: FetchGripperGeometry,
    rng: np.random.Generator,
    timings: dict,
    robot_state,
) -> _CheckedGrasp:
    """The pure-state part of one attempt at the grasp `T` (4x4 ``T_world_gripper``, world)
    of opening `width` (m): finite input, the table check (with back-off), IK to the
    pre-grasp and the grasp, and the robot's links at both configurations. Adds its seconds
    to ``timings["checks"]`` and ``timings["ik"]``; after a collision the robot is put back
    to `robot_state`, otherwise it is left at the pre-grasp configuration."""
    if not (np.isfinite(T).all() and np.isfinite(width)):
        return _CheckedGrasp("invalid", "pose or width is not finite")
    open_w = float(min(max(width + config.open_margin_m, config.min_open_m), geometry.max_width_m))
    t1 = time.perf_counter()
    T, shift, where = _clear_of_table(world, T, open_w, config, geometry)
    timings["checks"] += time.perf_counter() - t1
    if where:
        return _CheckedGrasp(
            "skipped_table",
            f"gripper boxes hit the table at the {where} pose "
            f"(also when backed off by up to {config.table_backoff_max_m * 100:.1f} cm)",
        )
    T_pre = pregrasp_pose(T, config.pregrasp_backoff_m)
    t1 = time.perf_counter()
    T_pre, ik_pre, ik_g = _grasp_ik(world, T, T_pre, open_w, config, geometry, rng)
    timings["ik"] += time.perf_counter() - t1
    ik_kw = dict(
        depth_shift_m=shift,
        ik_position_error_m=max(ik_pre.position_error_m, ik_g.position_error_m),
        ik_angle_error_rad=max(ik_pre.angle_error_rad, ik_g.angle_error_rad),
    )
    if not (ik_pre.success and ik_g.success):
        return _CheckedGrasp("ik_failed", _ik_failure(ik_pre, ik_g), True, ik_kw)
    t1 = time.perf_counter()
    why = _configuration_collisions(
        world, ik_pre.joint_positions, ik_g.joint_positions, open_w, geometry
    )
    timings["checks"] += time.perf_counter() - t1
    if why:
        world.fetch.restore(robot_state)
        return _CheckedGrasp("collision", why, True, ik_kw)
    return _CheckedGrasp("", "", True, ik_kw, T, T_pre, open_w, ik_pre.joint_positions)


def _grasp_ik(world, T, T_pre, open_w, config, geometry, rng):
    """IK (`GraspExecutionConfig.ik`) to the pre-grasp `T_pre` (4x4, world) -- if out of
    reach, to the first of the shorter fallback back-offs whose gripper boxes (opened to
    `open_w` m) clear the table and that is reachable -- then to the grasp `T` (4x4) seeded
    at the pre-grasp solution: ``(T_pre used, pre-grasp IkResult, grasp IkResult)``."""
    fetch = world.fetch
    ik_pre = fetch.solve_ik(T_pre, rng, config.ik)
    for backoff in config.pregrasp_fallback_backoffs_m:
        if ik_pre.success:
            break
        # a shorter back-off when the far pre-grasp is out of reach (and clear)
        T_short = pregrasp_pose(T, backoff)
        if not gripper_hits_table(world, T_short, open_w, config.table_margin_m, geometry):
            ik_short = fetch.solve_ik(T_short, rng, config.ik)
            if ik_short.success:
                T_pre, ik_pre = T_short, ik_short
    ik_g = fetch.solve_ik(T, rng, config.ik, q_start=ik_pre.joint_positions)
    return T_pre, ik_pre, ik_g


def _ik_failure(ik_pre, ik_g) -> str:
    """The reason of an ``ik_failed`` attempt: the first pose (pre-grasp, then grasp) without
    an IK solution and its remaining error (cm, deg)."""
    bad = "pre-grasp" if not ik_pre.success else "grasp"
    r = ik_pre if not ik_pre.success else ik_g
    return (
        f"no IK solution for the {bad} pose (error "
        f"{r.position_error_m * 100:.1f} cm, {np.rad2deg(r.angle_error_rad):.0f} deg)"
    )


def _failure_summary(order: list[int], attempts: list[GraspAttempt]) -> str:
    """`GraspExecution.failure` when no grasp succeeded: no candidates, none tried, or the
    count of each outcome in the order first met."""
    if not order:
        return "no grasp candidates to execute"
    if not attempts:
        return "no grasp tried"
    counts: dict[str, int] = {}
    for a in attempts:
        counts[a.outcome] = counts.get(a.outcome, 0) + 1
    return "all tried grasps failed: " + ", ".join(f"{v} {k}" for k, v in counts.items())


def _configuration_collisions(world, q_pre, q_grasp, open_w, geometry) -> str:
    """Pure-state checks at the IK solutions; the robot is left at the pre-grasp."""
    fetch = world.fetch
    q_fingers = float(geometry.finger_position_for_width(np.array([open_w]))[0])
    fetch.set_joint_positions(FINGER_JOINTS, (q_fingers, q_fingers))
    fetch.set_joint_positions(IK_JOINTS, q_grasp)
    hits = fetch.closest_points(world.table, 0.0)
    if hits:
        return f"robot link {hits[0][0]} touches the table at the grasp configuration"
    fetch.set_joint_positions(IK_JOINTS, q_pre)
    hits = fetch.closest_points(world.table, 0.0)
    if hits:
        return f"robot link {hits[0][0]} touches the table at the pre-grasp configuration"
    hits = fetch.closest_points(world.obj.body, 0.0)
    if hits:
        return f"robot link {hits[0][0]} touches the object at the pre-grasp configuration"
    return ""


def _execute_one(
    world, T, T_pre, q_pre, open_w, config, rng, observe=None
) -> tuple[str, str, float]:
    """Physics part of one attempt, from the pre-grasp configuration (reset)."""
    fetch = world.fetch
    fetch.set_joint_positions(IK_JOINTS, q_pre)
    q_f = float(
        np.clip(
            fetch_gripper_geometry().finger_position_for_width(np.array([open_w]))[0],
            0.0,
            FINGER_MAX_M,
        )
    )
    fetch.set_joint_positions(FINGER_JOINTS, (q_f, q_f))
    fetch.hold_position()
    command_arm(fetch, q_pre, config.arm_force_n)
    world.step(10)
    if observe:
        observe("pregrasp")
    # approach
    err = servo_cartesian(
        world,
        line_poses(fetch.T_world_gripper(), T[:3, 3] - T_pre[:3, 3], config.waypoint_m),
        q_f,
        config.grip_force_n,
        config,
        rng,
    )
    reach = float(np.linalg.norm(fetch.T_world_gripper()[:3, 3] - T[:3, 3]))
    if reach > 0.02:
        return (
            "missed",
            f"gripper stopped {reach * 100:.1f} cm short of the grasp pose",
            float(fetch.gripper_opening_m()),
        )
    if observe:
        observe("approached")
    # close
    opening = fetch.close_gripper(config.grip_force_n, config.close_steps)
    if observe:
        observe("closed")
    if opening < 1e-3:
        return "missed", "fingers closed on nothing", opening
    # lift
    up = np.array([0.0, 0.0, config.lift_m])
    err = max(
        err,
        servo_cartesian(
            world,
            line_poses(fetch.T_world_gripper(), up, config.waypoint_m),
            0.0,
            config.grip_force_n,
            config,
            rng,
        ),
    )
    if observe:
        observe("lifted")
    off, between, why = object_grip_state(world, config)
    if not (off and between):
        return "slipped", f"after the lift: {why}", float(fetch.gripper_opening_m())
    # carry towards the robot base, horizontally
    T_now = fetch.T_world_gripper()
    d = fetch.T_world_base()[:3, 3] - T_now[:3, 3]
    d[2] = 0.0
    d = config.carry_m * d / max(np.linalg.norm(d), 1e-9)
    servo_cartesian(
        world, line_poses(T_now, d, config.waypoint_m), 0.0, config.grip_force_n, config, rng
    )
    world.step(config.settle_steps)
    if observe:
        observe("carried")
    off, between, why = object_grip_state(world, config)
    if not (off and between):
        return "slipped", f"after the carry: {why}", float(fetch.gripper_opening_m())
    return (
        "success",
        f"held after lift and carry (waypoint IK error <= {err * 100:.1f} cm)",
        float(fetch.gripper_opening_m()),
    )
