"""Delivery motion with the object in hand: drive the base to the receiver, move the arm, settle.

What is physical and what is not (read this before trusting a number):

* **Base motion is kinematic.** The Fetch base is fixed in PyBullet (`Fetch` docstring) and is
  moved by `Fetch.drive_base_to`: a turn-drive-turn path of small resets (5 cm, 0.1 rad).
  Resetting the base teleports the gripper, which would leave the object behind, so after
  each base reset the object is teleported with the gripper, keeping its pose relative to
  ``gripper_link`` *as it was just before that reset*, and then ``steps_per_base_waypoint``
  physics steps run with the fingers squeezing. Any slip during those steps persists (the
  relative pose is re-read before every reset), so a weak grasp still loosens or drops; what
  is not modelled is the inertia of the base's acceleration. No constraint is created.
* **Arm motion is physical and planned.** The final motion (`move_gripper_to`) solves IK from
  the delivery base pose and, with ``planner="rrtconnect"`` (default), plans a collision-free
  path with the object attached (`contacthandover.sim.planning`: RRT-Connect, to a
  pre-handover pose `PlanningConfig.pre_handover_backoff_m` behind the handover pose along the
  gripper's approach axis, then to the handover pose), time-parameterises it and drives the
  torso + arm joints along it under position control (high force), fingers squeezing and
  kept centred (`grasp_execution.hold_grip`, also in the drive and every settle), then
  settles for ``settle_steps``. A goal in collision (e.g. inside the receiver) or no path
  is a recorded failure (``failure_stage = "planning"``), the arm not moved. With
  ``planner="interpolate"`` the arm follows the joint-space straight line unchecked (the
  behaviour before planning; kept to compare). The object's pose at the handover
  (``T_world_obj``) is read from the simulation afterwards.
* **Safety** (`SafetyMonitor`): during the base drive, the arm motion and the settling, the
  smallest distance between robot + object and the receiver's body (the receiving hand left
  out only while ``gripper_link`` is within `PlanningConfig.hand_exclusion_m` of the handover
  pose) and the PyBullet contact points with the receiver are recorded; ``Delivery.safety``.
* `ik_reachable` / `reachability_checker`: pure-state IK (no physics) from the delivery base
  pose, robot state restored afterwards; the checker caches answers by pose.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from contacthandover.errors import InputError
from contacthandover.sim._pb import set_T_world_base
from contacthandover.sim.arm_robot import IkResult
from contacthandover.sim.config import IkConfig, MotionConfig, PlanningConfig
from contacthandover.sim.grasp_execution import (
    command_arm,
    hold_grip,
    hold_steps,
    object_grip_state,
)
from contacthandover.sim.planning import (
    CLEARANCE_CAP_M,
    CollisionChecker,
    PlanResult,
    clearance_to_human,
    human_contacts_by_body,
    plan_arm_path,
    time_parameterise,
)
from contacthandover.transforms import angle_between_rotations, invert, make_T, rot_z

DEFAULT_IK = IkConfig()
_DEFAULT_MOTION = MotionConfig()  # the default of the functions below


class SafetyMonitor:
    """Smallest robot+object-to-receiver distance and contact counts over a motion (see the
    module docstring): ``robot_contacts`` (the robot's bodies), ``object_contacts`` (the
    object, held or dropped) and their sum ``contacts``; `goal` (3,) switches the hand
    exclusion on near it."""

    def __init__(
        self,
        world,
        config: MotionConfig = _DEFAULT_MOTION,
        min_clearance_m=None,
        robot_contacts: int = 0,
        object_contacts: int = 0,
    ):
        self.world, self.config = world, config
        self.goal: np.ndarray | None = None
        self.min_clearance_m = float("inf") if min_clearance_m is None else float(min_clearance_m)
        self.robot_contacts, self.object_contacts = int(robot_contacts), int(object_contacts)
        self.samples = 0

    @property
    def contacts(self) -> int:
        return self.robot_contacts + self.object_contacts

    def count_contacts(self) -> None:
        """Add the receiver's contact points after the last physics step."""
        n_robot, n_obj = human_contacts_by_body(self.world)
        self.robot_contacts += n_robot
        self.object_contacts += n_obj

    def hand_excluded(self) -> bool:
        if self.goal is None:
            return False
        p = self.world.robot.T_world_gripper()[:3, 3]
        return bool(np.linalg.norm(p - self.goal) < self.config.planning.hand_exclusion_m)

    def after_step(self, k: int) -> None:
        """Call after each physics step `k`: counts contacts; measures clearance every
        `MotionConfig.clearance_every_steps` steps."""
        self.count_contacts()
        if k % self.config.clearance_every_steps == 0:
            self.measure()

    def measure(self) -> None:
        """One clearance sample into the running minimum. The query looks no farther than
        that minimum (nothing beyond it can lower it; 0 once in contact, so that every
        penetration is still found): the minimum is the same as with the full 0.5 m query,
        at a third of the arm motion's query time."""
        self.samples += 1
        reach = max(0.0, min(CLEARANCE_CAP_M, self.min_clearance_m))
        d = clearance_to_human(self.world, self.hand_excluded(), reach)
        self.min_clearance_m = min(self.min_clearance_m, d)

    def step(self, n: int) -> None:
        for k in range(n):
            self.world.step(1)
            self.after_step(k)

    def hold(self, n: int) -> None:
        """`step` with the object held: the fingers squeeze, centred (`hold_grip`), before
        every step."""
        grip = dataclasses.replace(self.config.grip, grip_force_n=self.config.grip_force_n)
        hold_steps(self.world, n, grip, self.after_step)


@dataclass(frozen=True)
class BaseMotion:
    """Result of `drive_to_delivery`: base pose reached (4x4), whether the object is still in
    hand, waypoints driven, waypoints at which robot or object touched the table, seconds."""

    T_world_base: np.ndarray
    object_held: bool
    waypoints: int
    table_contacts: int
    seconds: float
    reason: str = ""
    min_clearance_m: float = float("inf")  # robot + object to the receiver's body, m
    human_contacts: int = 0  # PyBullet contact points with the receiver over the drive
    robot_contacts: int = 0  # ... of them the robot's (the rest: the object's)

    def to_json(self) -> dict:
        return {
            "T_world_base": self.T_world_base.tolist(),
            "object_held": self.object_held,
            "waypoints": self.waypoints,
            "table_contacts": self.table_contacts,
            "seconds": self.seconds,
            "reason": self.reason,
            "min_clearance_m": self.min_clearance_m,
            "human_contacts": self.human_contacts,
            "robot_contacts": self.robot_contacts,
        }


@dataclass(frozen=True)
class Delivery:
    """The state after the arm motion: realised ``T_world_gripper`` and ``T_world_obj`` (4x4,
    read from the simulation after settling), the target, the IK answer, the realised pose
    error, whether the object is still held and the target reached; ``failure`` None or why."""

    T_world_gripper: np.ndarray
    T_world_obj: np.ndarray
    T_world_gripper_target: np.ndarray | None
    ik: IkResult | None
    position_error_m: float
    angle_error_rad: float
    object_held: bool
    reached: bool
    failure: str | None
    timings_s: dict
    touches_human: bool = False  # robot or object in contact with the receiver's body
    failure_stage: str | None = None  # "planning" when the planner refused or found no path
    plan: PlanResult | None = None
    safety: dict | None = None  # see `safety_record`

    def to_json(self) -> dict:
        ik = None
        if self.ik is not None:
            ik = {
                "success": self.ik.success,
                "position_error_m": self.ik.position_error_m,
                "angle_error_rad": self.ik.angle_error_rad,
                "joint_positions": self.ik.joint_positions.tolist(),
            }
        tgt = self.T_world_gripper_target
        return {
            "T_world_gripper": self.T_world_gripper.tolist(),
            "T_world_obj": self.T_world_obj.tolist(),
            "T_world_gripper_target": None if tgt is None else tgt.tolist(),
            "ik": ik,
            "position_error_m": self.position_error_m,
            "angle_error_rad": self.angle_error_rad,
            "object_held": self.object_held,
            "reached": self.reached,
            "failure": self.failure,
            "timings_s": dict(self.timings_s),
            "touches_human": self.touches_human,
            "failure_stage": self.failure_stage,
            "plan": None if self.plan is None else self.plan.to_json(),
            "safety": self.safety,
        }


# ----------------------------------------------------------------------------- base
def delivery_base_pose(world, distance_m: float | None = None) -> np.ndarray:
    """4x4 ``T_world_base`` of the robot `distance_m` (default 1.2 m) in front of the receiver
    along their forward direction, facing them (base +x towards the person), on the floor."""
    d = MotionConfig().distance_to_human_m if distance_m is None else float(distance_m)
    human = world.human_model()
    fwd = np.asarray(human.forward_world, float).copy()
    fwd[2] = 0.0
    fwd /= np.linalg.norm(fwd)
    xy = human.T_world_base[:2, 3] + d * fwd[:2]
    yaw = float(np.arctan2(-fwd[1], -fwd[0]))
    return make_T(rot_z(yaw), [xy[0], xy[1], 0.0])


def _xy_yaw(T: np.ndarray) -> tuple[float, float, float]:
    return float(T[0, 3]), float(T[1, 3]), float(np.arctan2(T[1, 0], T[0, 0]))


def object_held(world, config: MotionConfig = _DEFAULT_MOTION) -> tuple[bool, str]:
    """Whether the object is between the fingers and near ``gripper_link`` (current state)."""
    _, between, why = object_grip_state(world, config.grip)
    centre = world.object_centre_world()
    dist = float(np.linalg.norm(centre - world.robot.grip_point_world()))
    near = dist < config.held_max_distance_m
    reasons = []
    if not between:
        reasons.append(why.split("; ")[-1])
    if not near:
        reasons.append(f"object centre {dist:.2f} m from the gripper")
    return bool(between and near), "; ".join(reasons)


def drive_to_delivery(
    world, T_world_base_target: np.ndarray | None = None, config: MotionConfig = _DEFAULT_MOTION
) -> BaseMotion:
    """Turn, drive and turn the base to `T_world_base_target` (default `delivery_base_pose`)
    carrying the grasped object (see the module docstring for what is simulated)."""
    t0 = time.perf_counter()
    fetch, obj = world.robot, world._require_object()
    T_target = (
        delivery_base_pose(world, config.distance_to_human_m)
        if T_world_base_target is None
        else np.asarray(T_world_base_target, float)
    )
    command_arm(fetch, fetch.joint_positions(fetch.arm_joints), config.arm_force_n)
    fetch.command_fingers(0.0, config.grip_force_n)
    T_link_mesh_inv = invert(obj.T_link_mesh)
    state = {"T_gripper_obj": invert(fetch.T_world_gripper()) @ world.T_world_obj()}
    counts = {"waypoints": 0, "table": 0}
    monitor = SafetyMonitor(world, config)

    def carry() -> None:
        T_world_obj = fetch.T_world_gripper() @ state["T_gripper_obj"]
        set_T_world_base(obj.body, T_world_obj @ T_link_mesh_inv, world.client)
        for _ in range(config.steps_per_base_waypoint):
            hold_grip(fetch, config.grip_force_n, config.grip.grip_centring_n_per_m)
            world.step(1)
            monitor.count_contacts()
        monitor.measure()
        state["T_gripper_obj"] = invert(fetch.T_world_gripper()) @ world.T_world_obj()
        counts["waypoints"] += 1
        if fetch.in_collision(world.table) or _touching(world, obj.body, world.table):
            counts["table"] += 1

    fetch.drive_base_to(*_xy_yaw(T_target), config.base_step_m, config.base_step_rad, carry)
    monitor.hold(config.settle_steps)
    held, why = object_held(world, config)
    return BaseMotion(
        fetch.T_world_base(),
        held,
        counts["waypoints"],
        counts["table"],
        time.perf_counter() - t0,
        why,
        monitor.min_clearance_m,
        monitor.contacts,
        monitor.robot_contacts,
    )


def _touching(world, body_a: int, body_b: int) -> bool:
    import pybullet as pb

    return bool(pb.getClosestPoints(body_a, body_b, 0.0, physicsClientId=world.client))


# ----------------------------------------------------------------------------- reachability
def ik_reachable(
    world,
    T_world_gripper: np.ndarray,
    T_world_base: np.ndarray,
    config: IkConfig = DEFAULT_IK,
    q_start: np.ndarray | None = None,
    seed: int = 0,
) -> IkResult:
    """IK for ``gripper_link`` at `T_world_gripper` (4x4, world) with the base at
    `T_world_base` (4x4), pure state (no physics), from `q_start` (default: the current
    torso + arm joints) with restarts seeded by `seed`; the robot's state is restored."""
    T = np.asarray(T_world_gripper, float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise InputError(f"T_world_gripper must be a finite 4x4 pose, got shape {T.shape}")
    fetch = world.robot
    saved = fetch.save()
    try:
        fetch.set_T_world_base(np.asarray(T_world_base, float))
        return fetch.solve_ik(T, np.random.default_rng(seed), config, q_start=q_start)
    finally:
        fetch.restore(saved)


def reachability_checker(
    world, T_world_base: np.ndarray, config: IkConfig = DEFAULT_IK
) -> Callable[[np.ndarray], IkResult]:
    """``reachable(T_world_gripper) -> IkResult`` from the delivery base pose, IK started from
    the arm configuration at the time of this call (so answers do not depend on call order),
    cached by the pose rounded to 1e-6."""
    q0 = world.robot.joint_positions()
    cache: dict[bytes, IkResult] = {}

    def reachable(T_world_gripper: np.ndarray) -> IkResult:
        key = np.round(np.asarray(T_world_gripper, float), 6).tobytes()
        if key not in cache:
            cache[key] = ik_reachable(world, T_world_gripper, T_world_base, config, q_start=q0)
        return cache[key]

    reachable.cache = cache  # type: ignore[attr-defined]
    return reachable


def collision_free_checker(
    world, config: MotionConfig = _DEFAULT_MOTION, ik: IkConfig | None = None
) -> Callable[[np.ndarray], IkResult]:
    """``reachable(T_world_gripper) -> IkResult`` like `reachability_checker` from the robot's
    current base pose, but a success only when the IK configuration -- or, as the arm motion
    does (`plan_to_handover`), one of ``goal_ik_tries - 1`` other IK solutions -- is free of
    collisions with the held object attached (`CollisionChecker` with the planner's margins
    and the hand exclusion at the pose: the receiver's body, the chair, the table, itself).
    The result's ``joint_positions`` is that collision-free configuration (hand it to
    `move_gripper_to` as ``q_goal``; for a pose that only the planner's lift fallback frees
    from the receiver's body, the raised configuration, which the motion ignores and finds
    again by raising the pose). ``reachable.rejected`` counts poses refused only for a
    collision, ``reachable.why`` the last reason. Pure state; the world is put back."""
    fetch = world.robot
    ik = config.ik if ik is None else ik
    plain = reachability_checker(world, fetch.T_world_base(), ik)
    checker = CollisionChecker(world, config.planning)
    tries_config = dataclasses.replace(config, ik=ik)
    cache: dict[bytes, IkResult] = {}
    held = world.obj.body if world.obj is not None else None
    # the checker's restore zeroes the held object's velocity: put it back as it was, so
    # that asking leaves the physics exactly where it was
    velocity = None if held is None else pb.getBaseVelocity(held, physicsClientId=world.client)

    def reachable(T_world_gripper: np.ndarray) -> IkResult:
        try:
            return _reachable(T_world_gripper)
        finally:
            if velocity is not None:
                pb.resetBaseVelocity(held, *velocity, physicsClientId=world.client)

    def _reachable(T_world_gripper: np.ndarray) -> IkResult:
        T = np.asarray(T_world_gripper, float)
        key = np.round(T, 6).tobytes()
        if key in cache:
            return cache[key]
        res = plain(T)
        if res.success:
            q, why = _free_configuration(world, checker, T, res.joint_positions, tries_config)
            if q is None:
                reachable.rejected += 1  # type: ignore[attr-defined]
                reachable.why = why  # type: ignore[attr-defined]
                res = dataclasses.replace(res, success=False)
            else:
                res = dataclasses.replace(res, joint_positions=np.asarray(q, float))
        cache[key] = res
        return res

    reachable.rejected = 0  # type: ignore[attr-defined]
    reachable.why = None  # type: ignore[attr-defined]
    reachable.cache = cache  # type: ignore[attr-defined]
    return reachable


def _free_configuration(
    world, checker: CollisionChecker, T: np.ndarray, q_ik: np.ndarray, config: MotionConfig
) -> tuple[np.ndarray | None, str | None]:
    """`collision_free_checker`'s answer for the reachable pose `T` (4x4 ``T_world_gripper``,
    world) with IK solution `q_ik` (8,): a collision-free configuration (8,) -- `q_ik` or one
    of ``goal_ik_tries - 1`` other IK solutions (rng seeded 0), else the lift fallback
    (`_lifted_goal`) when the receiver's body is in the way -- or None, and the first
    reason of the unraised pose (None: free). The robot's state and the checker's are put
    back."""
    fetch = world.robot
    checker.goal = T[:3, 3].copy()
    saved = fetch.save()
    try:
        q, why, _ = _collision_free_goal(
            world,
            checker,
            T,
            q_ik,
            config,
            np.random.default_rng(0),
            config.goal_ik_tries,
        )
    finally:
        fetch.restore(saved)
        checker.restore()
    if q is None and why == "the receiver's body":
        q = _lifted_goal(fetch, checker, T, q_ik, config)
    return q, why


def _lifted_goal(
    fetch, checker: CollisionChecker, T: np.ndarray, q_seed: np.ndarray, config: MotionConfig
) -> np.ndarray | None:
    """The planner's fallback (`plan_to_handover`): the pose `T` (4x4, world) raised in
    `lift_step_m` steps up to `max_lift_m`, one IK solution each (seeded at `q_seed` (8,),
    rng seeded 0); the first collision-free configuration (8,) (the motion then raises the
    pose the same way), else None. Leaves ``checker.goal`` at the last raised pose."""
    pc = config.planning
    if pc.lift_step_m <= 0:
        return None
    rng = np.random.default_rng(0)
    for lift in np.arange(pc.lift_step_m, pc.max_lift_m + 1e-9, pc.lift_step_m):
        T_up = T.copy()
        T_up[2, 3] += lift
        ik_up = fetch.solve_ik(T_up, rng, config.ik, q_start=q_seed)
        if not ik_up.success:
            continue
        checker.goal = T_up[:3, 3].copy()
        why = checker.why(ik_up.joint_positions)
        if why is None:
            return ik_up.joint_positions
        if why != "the receiver's body":
            return None
    return None


# ----------------------------------------------------------------------------- arm
def safety_record(monitor: SafetyMonitor, plan: PlanResult | None, planner: str) -> dict:
    """The episode's ``safety`` record: smallest clearance (m; None when never measured),
    contact points with the receiver (``contacts``; of them ``robot_contacts`` the robot's,
    ``object_contacts`` the object's, held or dropped), planner, planning seconds and joint
    path length, and ``safe`` (no contact and a non-negative clearance)."""
    d = monitor.min_clearance_m
    clearance = None if not np.isfinite(d) else float(d)
    return {
        "min_clearance_m": clearance,
        "contacts": int(monitor.contacts),
        "robot_contacts": int(monitor.robot_contacts),
        "object_contacts": int(monitor.object_contacts),
        "planner": planner,
        "planning_s": None if plan is None else float(plan.seconds),
        "path_length": None if plan is None else float(plan.length),
        "planning_success": None if plan is None else bool(plan.success),
        "clearance_samples": int(monitor.samples),
        "safe": bool(monitor.contacts == 0 and (clearance is None or clearance >= 0.0)),
    }


def merged_safety(first: dict | None, then: dict | None) -> dict | None:
    """One ``safety`` record for two motions in a row (a delivery and its correction): the
    smaller clearance, the summed contacts, planning seconds and path lengths, safe only if
    both were."""
    if first is None or then is None:
        return then if first is None else first

    def total(key):
        values = [r[key] for r in (first, then) if r.get(key) is not None]
        return float(sum(values)) if values else None

    clearances = [r["min_clearance_m"] for r in (first, then) if r["min_clearance_m"] is not None]
    planned = [r["planning_success"] for r in (first, then) if r["planning_success"] is not None]
    return {
        "min_clearance_m": min(clearances) if clearances else None,
        "contacts": int(first["contacts"]) + int(then["contacts"]),
        "robot_contacts": int(first.get("robot_contacts", 0)) + int(then.get("robot_contacts", 0)),
        "object_contacts": int(first.get("object_contacts", 0))
        + int(then.get("object_contacts", 0)),
        "planner": then["planner"],
        "planning_s": total("planning_s"),
        "path_length": total("path_length"),
        "planning_success": all(planned) if planned else None,
        "clearance_samples": int(first["clearance_samples"]) + int(then["clearance_samples"]),
        "safe": bool(first["safe"] and then["safe"]),
    }


def _settled_delivery(
    world,
    target,
    ik,
    t_start,
    timings,
    config,
    failure=None,
    monitor=None,
    plan=None,
    failure_stage=None,
) -> Delivery:
    fetch = world.robot
    T_g, T_o = fetch.T_world_gripper(), world.T_world_obj()
    held, why = object_held(world, config)
    if target is not None:
        e_pos = float(np.linalg.norm(T_g[:3, 3] - target[:3, 3]))
        e_ang = angle_between_rotations(T_g[:3, :3], target[:3, :3])
    else:
        e_pos = e_ang = 0.0
    reached = bool(failure is None and e_pos < config.reach_tol_m and e_ang < config.reach_tol_rad)
    if failure is None and not reached:
        failure = f"realised pose {e_pos * 100:.1f} cm, {np.rad2deg(e_ang):.1f} deg off the target"
    if failure is None and not held:
        failure = f"object not held: {why}"
    human = world.human.body
    touches = fetch.in_collision(human) or _touching(world, world.obj.body, human)
    monitor = monitor if monitor is not None else SafetyMonitor(world, config)
    monitor.measure()
    safety = safety_record(monitor, plan, config.planner)
    timings["total"] = time.perf_counter() - t_start
    return Delivery(
        T_g,
        T_o,
        target,
        ik,
        e_pos,
        e_ang,
        held,
        reached,
        failure,
        timings,
        touches,
        failure_stage,
        plan,
        safety,
    )


def _monitor_from(world, config: MotionConfig, base: BaseMotion | None) -> SafetyMonitor:
    if base is None:
        return SafetyMonitor(world, config)
    n_robot, n_obj = base.robot_contacts, base.human_contacts - base.robot_contacts
    return SafetyMonitor(world, config, base.min_clearance_m, n_robot, n_obj)


def _execute_path(world, path: np.ndarray, config: MotionConfig, monitor: SafetyMonitor) -> None:
    """Follow a (K, 8) joint path, time-parameterised at the physics step, physics on."""
    fetch = world.robot
    prismatic = world.robot.description.arm.prismatic
    targets = time_parameterise(path, world.config.timestep_s, config.planning, prismatic)
    for k, q in enumerate(targets[1:]):
        command_arm(fetch, q, config.arm_force_n)
        hold_grip(fetch, config.grip_force_n, config.grip.grip_centring_n_per_m)
        world.step(1)
        monitor.after_step(k)


def _collision_free_goal(world, checker, target, q_goal, config, rng, max_tries):
    """A collision-free IK configuration for `target` (the given one, else up to
    ``max_tries - 1`` other IK solutions); (q or None, why, tries)."""
    fetch = world.robot
    q = np.asarray(q_goal, float)
    why = checker.why(q)
    tries = 1
    while why is not None and tries < max_tries:
        res = fetch.solve_ik(target, rng, config.ik, q_start=fetch.random_configuration(rng))
        tries += 1
        if res.success and checker.why(res.joint_positions) is None:
            return res.joint_positions, None, tries
    return (q if why is None else None), why, tries


def plan_to_handover(
    world,
    target: np.ndarray,
    q_goal: np.ndarray,
    config: MotionConfig,
    rng: np.random.Generator,
) -> tuple[PlanResult, np.ndarray, np.ndarray]:
    """Plan from the current joints to the pre-handover configuration and on to the handover
    configuration `q_goal` (trying other IK solutions when it is in collision). Fallback,
    recorded as ``PlanResult.lifted_m``: when every solution puts the robot or the object
    into the receiver's body (a seated receiver's lap under a large object), the whole
    handover pose is raised in `PlanningConfig.lift_step_m` steps up to
    `PlanningConfig.max_lift_m`. Returns the plan (its path ends at the chosen goal), the goal
    configuration and the (possibly raised) ``T_world_gripper`` target."""
    fetch = world.robot
    t0 = time.perf_counter()
    q0 = fetch.joint_positions(fetch.arm_joints)
    target = np.asarray(target, float)
    q_seed = np.asarray(q_goal, float)
    q1, target, lifted, checker, why = _handover_goal(world, target, q_seed, config, rng)
    if q1 is None:
        failed = PlanResult.failed(config.planner, why, seconds=time.perf_counter() - t0)
        return failed, q_seed, target
    via = _pre_handover_via(world, target, q1, checker, config, rng)
    legs = [q1] if via is None else [via, q1]
    path, length, attempts, why = _plan_legs(world, q0, legs, checker, rng, config.planning)
    if path is None:
        failed = PlanResult.failed(
            config.planner,
            why,
            seconds=time.perf_counter() - t0,
            attempts=attempts,
            lifted_m=lifted,
        )
        return failed, q1, target
    plan = PlanResult(
        path, time.perf_counter() - t0, length, config.planner, attempts, None, lifted
    )
    return plan, q1, target


def _handover_goal(
    world, target: np.ndarray, q_seed: np.ndarray, config: MotionConfig, rng: np.random.Generator
) -> tuple[np.ndarray | None, np.ndarray, float, CollisionChecker | None, str | None]:
    """The collision-free handover configuration of `plan_to_handover`: the pose `target`
    (4x4 ``T_world_gripper``, world) with `goal_ik_tries` IK solutions from `q_seed` (8,),
    then, while only the receiver's body is in the way, raised by `PlanningConfig.lift_step_m`
    up to `max_lift_m` with one IK solution each. ``(q1 (8,), the chosen pose (4x4), its
    raise (m), the checker built for it, None)``, or ``(None, target, 0.0, None, why)``."""
    fetch = world.robot
    pc = config.planning
    lifts = np.arange(0.0, pc.max_lift_m + 1e-9, pc.lift_step_m) if pc.lift_step_m > 0 else [0.0]
    first_why, tries_total = None, 0
    for lift in lifts:
        T = target.copy()
        T[2, 3] += lift
        checker = CollisionChecker(world, pc, goal_position_world=T[:3, 3])
        if lift > 0:
            res = fetch.solve_ik(T, rng, config.ik, q_start=q_seed)
            if not res.success:
                continue
            q_try = res.joint_positions
        else:
            q_try = q_seed
        # the first pose gets `goal_ik_tries` IK solutions, a raised one the seeded solution
        tries_here = config.goal_ik_tries if lift == 0 else 1
        q1, why, tries = _collision_free_goal(world, checker, T, q_try, config, rng, tries_here)
        tries_total += tries
        first_why = first_why or why
        if q1 is not None:
            return q1, T, float(lift), checker, None
        if why != "the receiver's body":
            break  # only the receiver's body is avoided by raising the pose
    why = f"handover pose in collision with {first_why} ({tries_total} IK solutions tried)"
    return None, target, 0.0, None, why


def _pre_handover_via(
    world,
    target: np.ndarray,
    q1: np.ndarray,
    checker: CollisionChecker,
    config: MotionConfig,
    rng: np.random.Generator,
) -> np.ndarray | None:
    """The pre-handover configuration (8,): `target` (4x4, world) backed off
    `PlanningConfig.pre_handover_backoff_m` along the gripper's approach axis (its x), IK
    seeded at `q1` (8,); None when unreachable or in collision. The checker's state is put
    back."""
    T_pre = np.array(target, float)
    T_pre[:3, 3] -= config.planning.pre_handover_backoff_m * T_pre[:3, 0]
    pre = world.robot.solve_ik(T_pre, rng, config.ik, q_start=q1)
    via = None
    if pre.success and checker.why(pre.joint_positions) is None:
        via = pre.joint_positions
    checker.restore()
    return via


def _plan_legs(
    world,
    q0: np.ndarray,
    legs: list[np.ndarray],
    checker: CollisionChecker,
    rng: np.random.Generator,
    config: PlanningConfig,
) -> tuple[np.ndarray | None, float, int, str | None]:
    """RRT-Connect from `q0` (8,) through each configuration of `legs` (8,) in turn, every
    leg starting where the last ended: ``(path (K, 8), joint-space length, planner attempts,
    None)``, or ``(None, 0.0, attempts so far, why)`` at the first leg without a path."""
    path, start, attempts, length = [q0], q0, 0, 0.0
    for q in legs:
        res = plan_arm_path(world, q, checker, rng, config, "rrtconnect", q_start=start)
        attempts += res.attempts
        if not res.success:
            return None, 0.0, attempts, res.failure
        path.extend(res.path[1:])
        length += res.length
        start = q
    return np.array(path), length, attempts, None


def move_gripper_to(
    world,
    T_world_gripper: np.ndarray,
    config: MotionConfig = _DEFAULT_MOTION,
    rng: np.random.Generator | None = None,
    base: BaseMotion | None = None,
    q_goal: np.ndarray | None = None,
) -> Delivery:
    """Move ``gripper_link`` to `T_world_gripper` (4x4, world) from the current base pose,
    holding the object (physics on), and settle. An unreachable target or (planner
    ``rrtconnect``) a target in collision or without a path is a recorded failure
    (``reached=False``, the arm not moved), never an exception. `base`: the drive before it,
    whose clearance and contacts start the safety record. `q_goal`: an IK configuration
    (8,) for the target found before (`collision_free_checker`), the goal tried first."""
    t0 = time.perf_counter()
    fetch = world.robot
    target = np.asarray(T_world_gripper, float)
    if target.shape != (4, 4) or not np.isfinite(target).all():
        raise InputError(f"T_world_gripper must be a finite 4x4 pose, got shape {target.shape}")
    rng = rng if rng is not None else np.random.default_rng(0)
    timings: dict[str, float] = {}
    monitor = _monitor_from(world, config, base)
    q0 = fetch.joint_positions(fetch.arm_joints)
    ik = fetch.solve_ik(target, rng, config.ik, q_start=q0)
    timings["ik"] = time.perf_counter() - t0
    if not ik.success:
        command_arm(fetch, q0, config.arm_force_n)
        monitor.hold(config.settle_steps)
        why = (
            f"handover pose unreachable (IK error {ik.position_error_m * 100:.1f} cm, "
            f"{np.rad2deg(ik.angle_error_rad):.0f} deg)"
        )
        return _settled_delivery(
            world, target, ik, t0, timings, config, failure=why, monitor=monitor
        )
    q1 = ik.joint_positions
    if q_goal is not None:
        q_goal = np.asarray(q_goal, float)
        T_q = fetch.forward_kinematics(q_goal)
        if np.linalg.norm(T_q[:3, 3] - target[:3, 3]) <= config.ik.tol_position_m and (
            angle_between_rotations(T_q[:3, :3], target[:3, :3]) <= config.ik.tol_angle_rad
        ):
            q1 = q_goal
    plan = None
    if config.planner == "rrtconnect":
        t_plan = time.perf_counter()
        plan, q1, target = plan_to_handover(world, target, q1, config, rng)
        timings["planning"] = time.perf_counter() - t_plan
        if not plan.success:
            command_arm(fetch, q0, config.arm_force_n)
            monitor.hold(config.settle_steps)
            return _settled_delivery(
                world,
                target,
                ik,
                t0,
                timings,
                config,
                failure=f"planning: {plan.failure}",
                monitor=monitor,
                plan=plan,
                failure_stage="planning",
            )
        path = plan.path
    else:
        path = np.stack([q0, q1])
    t1 = time.perf_counter()
    monitor.goal = target[:3, 3].copy()
    if config.planner == "rrtconnect":
        _execute_path(world, path, config, monitor)
    else:
        n = max(1, int(np.ceil(np.max(np.abs(q1 - q0)) / config.joint_step_rad)))
        for k in range(1, n + 1):
            command_arm(fetch, q0 + (q1 - q0) * k / n, config.arm_force_n)
            monitor.hold(config.steps_per_arm_waypoint)
    monitor.hold(config.settle_steps)
    timings["physics"] = time.perf_counter() - t1
    return _settled_delivery(world, target, ik, t0, timings, config, monitor=monitor, plan=plan)


def keep_post_grasp_pose(
    world,
    T_world_base: np.ndarray | None = None,
    config: MotionConfig = _DEFAULT_MOTION,
    base: BaseMotion | None = None,
) -> Delivery:
    """Ablation A4: the arm keeps its post-grasp joint configuration (so the end effector keeps
    its pose relative to the base); drives to `T_world_base` first when given and the base is
    not there yet; then settles and reports like `move_gripper_to` (no target, no plan)."""
    t0 = time.perf_counter()
    fetch = world.robot
    timings: dict[str, float] = {}
    if T_world_base is not None:
        T = np.asarray(T_world_base, float)
        if np.linalg.norm(fetch.T_world_base()[:3, 3] - T[:3, 3]) > 1e-4 or (
            angle_between_rotations(fetch.T_world_base()[:3, :3], T[:3, :3]) > 1e-4
        ):
            base = drive_to_delivery(world, T, config)
            timings["base"] = base.seconds
    monitor = _monitor_from(world, config, base)
    command_arm(fetch, fetch.joint_positions(fetch.arm_joints), config.arm_force_n)
    monitor.hold(config.settle_steps)
    return _settled_delivery(world, None, None, t0, timings, config, monitor=monitor)
