"""Collision-free arm motion with the held object attached: OMPL RRT-Connect in the joint
space of the robot's IK joints (`ArmRobot.arm_joints`: the Fetch's torso lift and 7 arm
joints, the Panda's 7), collision-checked in PyBullet; the link groups from
`ArmRobot.planning_links`.

**What a state is checked against** (`CollisionChecker.valid`): the joints are reset (no
physics), the held object is placed at its grasp (the pose relative to ``gripper_link`` when
the checker is built), then PyBullet's closest-point queries must find nothing within the
margins between

* the robot and the object vs the obstacles: the table, the floor (moving links only: the
  wheels stand on it), the receiver's chair when seated, a pedestal arm's pedestal
  (`PlanningConfig.obstacle_margin_m`);
* the robot and the object vs the receiver's body (`PlanningConfig.human_margin_m`), every
  link with a shape *except* the receiving hand (wrist onward) while ``gripper_link`` is
  within `PlanningConfig.hand_exclusion_m` of the handover pose's position: that hand is what
  takes the object, so only over the last few centimetres may the object come near it;
* the robot against itself: every pair of links that are not neighbours in the kinematic
  chain (parent-child or one link apart) and are apart at the start state (pairs touching at
  the start are the URDF's overlapping convex hulls, e.g. the shoulder inside the torso);
* the object vs the robot, except the gripper and fingers holding it and the wrist;
* with the object attached (`PlanningConfig.finger_slide`), the fingers and the object once
  more against the receiver's body at both ends of the slide the pair can make along the
  closing axis: the two finger joints are driven independently, so under the grip force the
  fingers and the object between them shift in the hand as one (the opening stays, each
  finger within its travel) -- a finger at its stop with the object off-centre can
  move centimetres during the motion, towards the receiver (a seated lap).

**Planning** (`plan_arm_path`): RRT-Connect from the current configuration to the goal within
`PlanningConfig.max_checks` state validity checks, OMPL's path simplification (shortcutting +
B-spline smoothing inside the valid set) within `PlanningConfig.simplify_checks` more
(budgets in checks, not seconds: the same seed gives the same path on a busy or a quiet
CPU), then the simplified path is re-checked densely (every `PlanningConfig.check_step_rad`
of the largest joint change): a path that fails that check is thrown away and the planner
tries again (up to `PlanningConfig.attempts` times), so a returned path never passes through
something at that resolution. A goal state in collision is refused before planning ("inside
the receiver's body", "in the table", ...). The random seed of OMPL is set from the caller's
rng before every attempt (same seed, same path).

**Time parameterisation** (`time_parameterise`): the piecewise-linear joint path is followed
segment by segment with a rest-to-rest trapezoidal velocity profile whose speed and
acceleration limits (`PlanningConfig`) bind on the slowest joint; samples at the physics time
step become position-control targets (`contacthandover.sim.motion`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from contacthandover.errors import InputError
from contacthandover.sim._pb import T_link_inertial, get_T_world_link
from contacthandover.sim.config import PLANNERS, PlanningConfig
from contacthandover.transforms import invert, pos_quat_xyzw_from_T

log = logging.getLogger(__name__)
_DEFAULT_PLANNING = PlanningConfig()  # the default of the functions below


@dataclass(frozen=True)
class PlanResult:
    """`path` (K, 8) joint waypoints for the IK joints from start to goal (None on failure),
    planning seconds, joint-space path length (rad, torso metres counted as radians), the
    planner's name, the attempts used, and why it failed."""

    path: np.ndarray | None
    seconds: float
    length: float
    planner: str
    attempts: int
    failure: str | None = None
    lifted_m: float = 0.0  # how far the handover pose was raised to clear the receiver

    @classmethod
    def failed(
        cls,
        planner: str,
        failure: str,
        seconds: float = 0.0,
        attempts: int = 0,
        lifted_m: float = 0.0,
    ) -> PlanResult:
        """A failed plan: no path, length 0, `failure` saying why, after `seconds` of
        planning and `attempts` planner attempts (`lifted_m`: the handover pose's raise, m)."""
        return cls(None, seconds, 0.0, planner, attempts, failure, lifted_m)

    @property
    def success(self) -> bool:
        return self.path is not None

    def to_json(self) -> dict:
        return {
            "success": self.success,
            "planner": self.planner,
            "seconds": self.seconds,
            "path_length": self.length,
            "waypoints": 0 if self.path is None else int(len(self.path)),
            "attempts": self.attempts,
            "failure": self.failure,
            "lifted_m": self.lifted_m,
        }


def path_length(path: np.ndarray) -> float:
    """Sum of the Euclidean joint-space lengths of the segments of a (K, 8) path."""
    path = np.asarray(path, float)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """(K, D) path -> states no more than `step` apart in the largest coordinate change."""
    path = np.asarray(path, float)
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        out.extend(a + (b - a) * k / n for k in range(1, n + 1))
    return np.array(out)


class CollisionChecker:
    """State validity for the arm with the object attached (see the module docstring).

    `goal_position_world`: (3,) where ``gripper_link`` ends (the hand exclusion is measured
    from it; None: the hand is never excluded). The robot's joint state and the object's pose
    at construction are restored by `restore`.
    """

    def __init__(
        self,
        world,
        config: PlanningConfig = _DEFAULT_PLANNING,
        goal_position_world: np.ndarray | None = None,
        attach_object: bool = True,
    ):
        self.world, self.config = world, config
        fetch = world.robot
        groups = fetch.planning_links
        self._chain, self._fingers_named = groups.chain, fetch.finger_links
        self._static_named = groups.static
        self._finger_max_m = fetch.finger_max_m
        self.client, self.robot = world.client, fetch.body
        self.obj = world.obj.body if (attach_object and world.obj is not None) else None
        self.goal = None if goal_position_world is None else np.asarray(goal_position_world, float)
        self._saved_robot = fetch.save()
        self._saved_obj = (
            pb.getBasePositionAndOrientation(self.obj, physicsClientId=self.client)
            if self.obj is not None
            else None
        )
        self.idx = [fetch.joint_index[n] for n in fetch.arm_joints]
        link = fetch.links_named
        self.gripper = fetch.ee_link
        if self.obj is not None:
            T_world_gripper = get_T_world_link(self.robot, self.gripper, self.client)
            from contacthandover.sim._pb import get_T_world_base

            self.T_gripper_objbase = invert(T_world_gripper) @ get_T_world_base(
                self.obj, self.client
            )
            self._T_base_inertial = T_link_inertial(self.obj, -1, self.client)
        fingers = self._fingers_named
        self.holding = set(link(groups.holding))
        self.moving = set(link(groups.chain[1:] + fingers))
        human = world.human
        self.human_body = human.body
        self.hand = set(human.hand_links())
        self.obstacles = [("table", world.table)]
        # the robot's other bodies (a pedestal arm's pedestal): static while the arm moves
        self.obstacles += [("robot's pedestal", b) for b in fetch.bodies[1:]]
        if getattr(human, "chair", None) is not None:
            self.obstacles.append(("chair", human.chair))
        self.floor = world.floor
        self.extra: list[tuple[str, int]] = []
        shaped = {
            j
            for j in range(-1, pb.getNumJoints(self.robot, physicsClientId=self.client))
            if pb.getCollisionShapeData(self.robot, j, physicsClientId=self.client)
        }
        self._moving_shaped = sorted(self.moving & shaped)
        self.self_pairs = self._self_pairs()
        torso = set(link(groups.torso))
        self._torso_links = sorted(torso & shaped)
        self._static_robot_boxes = {
            j: np.concatenate(pb.getAABB(self.robot, j, physicsClientId=self.client))
            for j in sorted(shaped - self.moving - torso)
        }
        self._box_order = sorted(shaped)
        pos = {j: k for k, j in enumerate(self._box_order)}
        self._pair_idx = (
            np.array([pos[a] for a, _ in self.self_pairs], int),
            np.array([pos[b] for _, b in self.self_pairs], int),
        )
        self._not_holding = np.array([j not in self.holding for j in self._box_order], bool)
        self._targets = None
        self.checks = 0
        self._fingers = [fetch.joint_index[n] for n in fetch.finger_joints]
        self._finger_links = sorted(set(link(fingers)) & shaped)
        self.slides = self._slides() if (self.obj is not None and config.finger_slide) else []

    # ---- setup ---------------------------------------------------------------------------
    def _self_pairs(self) -> list[tuple[int, int]]:
        link = self.world.robot.links_named
        arm_chain, fingers = self._chain, self._fingers_named
        chain = link(arm_chain)
        order = {j: k for k, j in enumerate(chain)}
        for f in link(fingers):
            order[f] = len(chain)  # the fingers are children of gripper_link
        arm = link(arm_chain[2:] + fingers)  # from shoulder_lift on
        static = [*link(self._static_named)]
        pairs = [(a, s) for a in arm for s in static]
        pairs += [
            (a, b)
            for i, a in enumerate(arm)
            for b in arm[i + 1 :]
            if abs(order[a] - order[b]) > 2 and not (a in link(fingers) and b in link(fingers))
        ]
        has_shape = {
            j
            for j in {x for p in pairs for x in p}
            if pb.getCollisionShapeData(self.robot, j, physicsClientId=self.client)
        }
        pairs = [p for p in pairs if p[0] in has_shape and p[1] in has_shape]
        # pairs touching at the start: overlapping hulls of the URDF, not a collision to avoid
        return [p for p in pairs if not self._pair_touch(*p, 0.0)]

    def _pair_touch(self, a: int, b: int, margin: float) -> bool:
        return bool(
            pb.getClosestPoints(
                self.robot,
                self.robot,
                margin,
                linkIndexA=a,
                linkIndexB=b,
                physicsClientId=self.client,
            )
        )

    def _slides(self) -> list[float]:
        """The two ends (m, along the left finger's opening axis; 0 ends left out) of the slide
        the finger pair can make with the opening kept: left ``ql + s``, right ``qr - s``."""
        ql, qr = (
            pb.getJointState(self.robot, j, physicsClientId=self.client)[0] for j in self._fingers
        )
        top = self._finger_max_m
        ends = (min(top - ql, qr), -min(ql, top - qr))
        return [float(s) for s in ends if abs(s) > 1e-3]

    def _slid_collision(self, movers, boxes) -> bool:
        """Whether the fingers or the object come within the human margin of the receiver's
        body at an end of their slide (current arm state; put back afterwards)."""
        c, r, o = self.client, self.robot, self.obj
        reach = max(abs(s) for s in self.slides) + self.config.human_margin_m
        human = np.array([b == self.human_body for _, b, _ in self._targets], bool)
        if self.hand_excluded():
            human &= ~self._is_hand
        rows = [i for i, (b, j) in enumerate(movers) if b == o or j in self._finger_links]
        lo, hi = boxes[rows, None, :3], boxes[rows, None, 3:]
        near = (
            np.all(
                (lo - reach <= self._target_boxes[None, :, 3:])
                & (hi + reach >= self._target_boxes[None, :, :3]),
                axis=2,
            )
            & human[None, :]
        )
        if not near.any():
            return False
        q = [pb.getJointState(r, j, physicsClientId=c)[0] for j in self._fingers]
        obj_pose = pb.getBasePositionAndOrientation(o, physicsClientId=c)
        p_left = np.asarray(pb.getLinkState(r, self._fingers[0], physicsClientId=c)[4])
        try:
            for s in self.slides:
                pb.resetJointState(r, self._fingers[0], q[0] + s, physicsClientId=c)
                pb.resetJointState(r, self._fingers[1], q[1] - s, physicsClientId=c)
                shift = np.asarray(pb.getLinkState(r, self._fingers[0], physicsClientId=c)[4])
                shift -= p_left
                pb.resetBasePositionAndOrientation(
                    o, np.asarray(obj_pose[0]) + shift, obj_pose[1], physicsClientId=c
                )
                for i, k in zip(*np.nonzero(near), strict=True):
                    body, link = movers[rows[i]]
                    _, tb, tl = self._targets[k]
                    kw = {} if body == o else {"linkIndexA": link}
                    if pb.getClosestPoints(
                        body, tb, self.config.human_margin_m, linkIndexB=tl, physicsClientId=c, **kw
                    ):
                        return True
            return False
        finally:
            pb.resetJointState(r, self._fingers[0], q[0], physicsClientId=c)
            pb.resetJointState(r, self._fingers[1], q[1], physicsClientId=c)
            pb.resetBasePositionAndOrientation(o, *obj_pose, physicsClientId=c)

    def add_obstacle(self, name: str, body: int) -> None:
        """An extra (static) body the arm and object must keep `obstacle_margin_m` from."""
        self.extra.append((name, body))
        self._targets = None

    # ---- state ---------------------------------------------------------------------------
    def set_state(self, q: np.ndarray) -> None:
        pb.resetJointStatesMultiDof(
            self.robot, self.idx, [[float(v)] for v in q], physicsClientId=self.client
        )
        if self.obj is not None:
            T = get_T_world_link(self.robot, self.gripper, self.client) @ self.T_gripper_objbase
            pos, quat = pos_quat_xyzw_from_T(T @ self._T_base_inertial)
            pb.resetBasePositionAndOrientation(self.obj, pos, quat, physicsClientId=self.client)

    def restore(self) -> None:
        self.world.robot.restore(self._saved_robot)
        if self._saved_obj is not None:
            pb.resetBasePositionAndOrientation(
                self.obj, *self._saved_obj, physicsClientId=self.client
            )
            pb.resetBaseVelocity(self.obj, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def hand_excluded(self) -> bool:
        if self.goal is None:
            return False
        p = get_T_world_link(self.robot, self.gripper, self.client)[:3, 3]
        return bool(np.linalg.norm(p - self.goal) < self.config.hand_exclusion_m)

    def _static_boxes(self) -> None:
        """AABBs (K, 6) of everything that does not move while the arm moves."""
        c = self.client
        targets: list[tuple[str, int, int]] = []  # (what, body, link)
        for j in range(-1, pb.getNumJoints(self.human_body, physicsClientId=c)):
            if pb.getCollisionShapeData(self.human_body, j, physicsClientId=c):
                targets.append(("the receiver's body", self.human_body, j))
        for name, body in (*self.obstacles, *self.extra):
            for j in range(-1, pb.getNumJoints(body, physicsClientId=c)):
                if pb.getCollisionShapeData(body, j, physicsClientId=c):
                    targets.append((f"the {name}", body, j))
        self._targets = targets
        self._target_boxes = np.array(
            [np.concatenate(pb.getAABB(b, j, physicsClientId=c)) for _, b, j in targets]
        ).reshape(-1, 6)
        self._is_hand = np.array(
            [b == self.human_body and j in self.hand for _, b, j in targets], bool
        )
        self._margins = np.array(
            [
                self.config.human_margin_m
                if b == self.human_body
                else self.config.obstacle_margin_m
                for _, b, _ in targets
            ]
        )

    def collision(self) -> str | None:
        """What the current state collides with (None: valid). Broad phase on link AABBs
        (numpy), narrow phase with PyBullet's closest points for the overlapping pairs."""
        if getattr(self, "_targets", None) is None:
            self._static_boxes()
        cfg, c, r, o = self.config, self.client, self.robot, self.obj
        movers = [(r, a) for a in self._moving_shaped] + ([(o, -1)] if o is not None else [])
        boxes = np.array([np.concatenate(pb.getAABB(b, j, physicsClientId=c)) for b, j in movers])
        lo, hi = boxes[:, None, :3], boxes[:, None, 3:]
        m = self._margins[None, :, None]
        overlap = np.all(
            (lo - m <= self._target_boxes[None, :, 3:])
            & (hi + m >= self._target_boxes[None, :, :3]),
            axis=2,
        )
        if self.hand_excluded():
            overlap[:, self._is_hand] = False
        for i, k in zip(*np.nonzero(overlap), strict=True):
            body, link = movers[i]
            what, tb, tl = self._targets[k]
            if pb.getClosestPoints(
                body, tb, float(self._margins[k]), linkIndexA=link, linkIndexB=tl, physicsClientId=c
            ):
                return what
        if self.slides and self._slid_collision(movers, boxes):
            return "the receiver's body"
        # the floor: moving links and the object whose box dips to the floor
        for i in np.nonzero(boxes[:, 2] < cfg.obstacle_margin_m)[0]:
            body, link = movers[i]
            if pb.getClosestPoints(
                body, self.floor, cfg.obstacle_margin_m, linkIndexA=link, physicsClientId=c
            ):
                return "the floor"
        # the robot itself and the object against the robot
        robot_boxes = dict(self._static_robot_boxes)
        robot_boxes.update({j: boxes[i] for i, (body, j) in enumerate(movers) if body == r})
        for j in self._torso_links:
            robot_boxes[j] = np.concatenate(pb.getAABB(r, j, physicsClientId=c))
        B = np.array([robot_boxes[j] for j in self._box_order])
        pa, pb_ = self._pair_idx
        hit = np.all(B[pa, :3] <= B[pb_, 3:], axis=1) & np.all(B[pa, 3:] >= B[pb_, :3], axis=1)
        for k in np.nonzero(hit)[0]:
            if self._pair_touch(*self.self_pairs[k], 0.0):
                return "the robot itself"
        if o is not None:
            O = boxes[-1]
            hit = np.all(O[:3] <= B[:, 3:], axis=1) & np.all(O[3:] >= B[:, :3], axis=1)
            for k in np.nonzero(hit & self._not_holding)[0]:
                if pb.getClosestPoints(
                    o, r, 0.0, linkIndexB=int(self._box_order[k]), physicsClientId=c
                ):
                    return "the robot itself (object)"
        return None

    def valid(self, q: np.ndarray) -> bool:
        self.checks += 1
        self.set_state(q)
        return self.collision() is None

    def why(self, q: np.ndarray) -> str | None:
        """What state `q` collides with (None: valid); the state at construction is put
        back afterwards (`valid` leaves `q` set, for speed)."""
        self.set_state(q)
        try:
            return self.collision()
        finally:
            self.restore()

    def first_invalid(self, path: np.ndarray, step: float) -> int | None:
        """Index of the first invalid state of the densified `path` (None: all valid); the
        state at construction is put back afterwards."""
        try:
            for k, q in enumerate(densify(path, step)):
                if not self.valid(q):
                    return k
            return None
        finally:
            self.restore()


def _ompl():
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as exc:  # pragma: no cover - the wheel is a dependency
        raise InputError(
            "motion planner 'rrtconnect' needs the ompl wheel (pip install 'ompl>=2,<3'); "
            "or use --pipeline.motion.planner interpolate"
        ) from exc
    ou.setLogLevel(ou.LOG_NONE)
    return ob, og, ou


def plan_arm_path(
    world,
    q_goal: np.ndarray,
    checker: CollisionChecker,
    rng: np.random.Generator,
    config: PlanningConfig = _DEFAULT_PLANNING,
    planner: str = "rrtconnect",
    q_start: np.ndarray | None = None,
) -> PlanResult:
    """A collision-free (K, 8) joint path from `q_start` (default: the current joints) to
    `q_goal` (8,), or a failure saying why. ``planner="interpolate"`` returns the straight
    joint-space line if it is collision-free (and fails otherwise). The world's state is
    restored afterwards."""
    if planner not in PLANNERS:
        raise InputError(f"unknown motion planner {planner!r}; use one of {', '.join(PLANNERS)}")
    t0 = time.perf_counter()
    fetch = world.robot
    q0 = fetch.joint_positions(fetch.arm_joints) if q_start is None else np.asarray(q_start, float)
    q1 = np.asarray(q_goal, float)
    lo, hi = fetch.lower, fetch.upper
    n_joints = len(fetch.arm_joints)
    try:
        if q1.shape != (n_joints,) or not np.isfinite(q1).all():
            raise InputError(f"q_goal must be a finite ({n_joints},) vector")
        refused = _refused_endpoints(checker, q0, q1, lo, hi)
        if refused is not None:
            return PlanResult.failed(planner, refused, seconds=time.perf_counter() - t0)
        line = np.stack([q0, q1])
        if checker.first_invalid(line, config.check_step_rad) is None:
            return PlanResult(line, time.perf_counter() - t0, path_length(line), planner, 0)
        if planner == "interpolate":
            return PlanResult.failed(
                planner,
                "the straight joint path is in collision",
                seconds=time.perf_counter() - t0,
            )
        ob, og, ou = _ompl()
        failure = "no path found"
        for attempt in range(1, config.attempts + 1):
            ou.RNG.setSeed(int(rng.integers(1, 2**31 - 1)))
            path, why = _rrt_connect_attempt(ob, og, checker, q0, q1, lo, hi, config)
            if path is None:
                failure = why
                continue
            return PlanResult(path, time.perf_counter() - t0, path_length(path), planner, attempt)
        return PlanResult.failed(
            planner, failure, seconds=time.perf_counter() - t0, attempts=config.attempts
        )
    finally:
        checker.restore()


def _refused_endpoints(
    checker: CollisionChecker, q0: np.ndarray, q1: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> str | None:
    """Why planning from `q0` to `q1` (8,) is refused before it starts: the start state
    (clipped to the joint limits `lo`, `hi`) or the goal state in collision; None if neither
    is. The checker's state at construction is put back after each query."""
    why = checker.why(np.clip(q0, lo, hi))
    if why is not None:
        return f"start state in collision with {why}"
    why = checker.why(q1)
    if why is not None:
        return f"handover pose in collision with {why}"
    return None


def _rrt_connect_attempt(
    ob,
    og,
    checker: CollisionChecker,
    q0: np.ndarray,
    q1: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    config: PlanningConfig,
) -> tuple[np.ndarray | None, str | None]:
    """One RRT-Connect attempt (OMPL modules `ob`, `og`; seed already set) in the box of the
    joint limits `lo`, `hi` (8,) from `q0` (clipped to them) to `q1`, simplified when
    `PlanningConfig.simplify`, its ends set to exactly `q0` and `q1`, then re-checked densely:
    ``(path (K, 8), None)``, or ``(None, why)`` when no path was found or it failed the check."""
    n = len(lo)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i, (a, b) in enumerate(zip(lo, hi, strict=True)):
        bounds.setLow(i, float(a))
        bounds.setHigh(i, float(b))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    checks = [0]

    def valid(s) -> bool:
        checks[0] += 1
        return checker.valid(np.array([s[i] for i in range(n)]))

    def spent(budget: int):
        """OMPL's termination condition: ``budget`` more validity checks done."""
        end = checks[0] + budget
        return ob.PlannerTerminationCondition(lambda: checks[0] >= end)

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(config.edge_resolution)
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i] = float(np.clip(q0[i], lo[i], hi[i]))
        goal[i] = float(q1[i])
    ss.setStartAndGoalStates(start, goal)
    rrt = og.RRTConnect(si)
    if config.range_rad > 0:
        rrt.setRange(config.range_rad)
    ss.setPlanner(rrt)
    status = ss.solve(spent(config.max_checks))
    if not (status and ss.haveExactSolutionPath()):
        return None, f"RRT-Connect found no path in {config.max_checks} state checks"
    sol = ss.getSolutionPath()
    if config.simplify:
        ss.getPathSimplifier().simplify(sol, spent(config.simplify_checks))
    path = np.array([[sol.getState(k)[i] for i in range(n)] for k in range(sol.getStateCount())])
    path[0], path[-1] = q0, q1
    if checker.first_invalid(path, config.check_step_rad) is not None:
        return None, "the simplified path failed the dense collision check"
    return path, None


def time_parameterise(
    path: np.ndarray,
    dt_s: float,
    config: PlanningConfig = _DEFAULT_PLANNING,
    prismatic: tuple[bool, ...] | None = None,
) -> np.ndarray:
    """(K, J) waypoints -> (T, J) joint targets every `dt_s` seconds, each segment a
    rest-to-rest trapezoidal profile limited by the slowest joint (prismatic joints, the
    Fetch's torso: m/s, the others: rad/s). `prismatic` (J,) flags: default the first joint
    (the Fetch's torso lift)."""
    path = np.asarray(path, float)
    if prismatic is None:
        prismatic = (True,) + (False,) * (path.shape[1] - 1)
    vmax = np.array(
        [config.max_torso_speed_m_s if p else config.max_joint_speed_rad_s for p in prismatic]
    )
    amax = np.array(
        [config.max_torso_accel_m_s2 if p else config.max_joint_accel_rad_s2 for p in prismatic]
    )
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        d = np.abs(b - a)
        if d.max() < 1e-12:
            continue
        # profile in s in [0, 1]: each joint's limits scaled by its share of the segment
        with np.errstate(divide="ignore"):
            v = float(np.min(np.where(d > 0, vmax / d, np.inf)))
            acc = float(np.min(np.where(d > 0, amax / d, np.inf)))
        t_acc = v / acc
        if v * t_acc >= 1.0:  # triangular profile
            t_acc = float(np.sqrt(1.0 / acc))
            v = acc * t_acc
            total = 2 * t_acc
        else:
            total = 2 * t_acc + (1.0 - v * t_acc) / v
        n = max(1, int(np.ceil(total / dt_s)))
        for k in range(1, n + 1):
            t = min(total, k * dt_s)
            if t < t_acc:
                s = 0.5 * acc * t * t
            elif t > total - t_acc:
                s = 1.0 - 0.5 * acc * (total - t) ** 2
            else:
                s = 0.5 * acc * t_acc * t_acc + v * (t - t_acc)
            out.append(a + (b - a) * min(1.0, max(0.0, s)))
    return np.array(out)


CLEARANCE_CAP_M = 0.5


def clearance_to_human(
    world, hand_excluded: bool, max_distance_m: float = CLEARANCE_CAP_M
) -> float:
    """Smallest signed distance (m) between the robot plus the object and the receiver's body
    links (the receiving hand left out when `hand_excluded`), current state; `max_distance_m`
    (0.5 m: the query's cost grows with it) when nothing is nearer, i.e. read a value at the
    cap as "at least that far"."""
    c = world.client
    hand = set(world.human.hand_links()) if hand_excluded else set()
    best = max_distance_m
    for body in (world.robot.body, world.obj.body if world.obj is not None else None):
        if body is None:
            continue
        for p in pb.getClosestPoints(body, world.human.body, max_distance_m, physicsClientId=c):
            if p[4] not in hand:
                best = min(best, float(p[8]))
    return best


def human_contacts_by_body(world) -> tuple[int, int]:
    """PyBullet contact points with the receiver after the last physics step: (the robot's,
    the object's, held or falling)."""
    c = world.client
    n_robot = len(pb.getContactPoints(world.robot.body, world.human.body, physicsClientId=c))
    n_obj = 0
    if world.obj is not None:
        n_obj = len(pb.getContactPoints(world.obj.body, world.human.body, physicsClientId=c))
    return n_robot, n_obj


__all__ = [
    "CollisionChecker",
    "PLANNERS",
    "PlanResult",
    "PlanningConfig",
    "clearance_to_human",
    "densify",
    "human_contacts_by_body",
    "path_length",
    "plan_arm_path",
    "time_parameterise",
]
