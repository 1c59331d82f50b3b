"""The take, with physics: the receiver's MPL hand (`sim.receiver_hand`) takes the object
from the giver (the Fetch, or any `Giver`) at a chosen hand pose.

For the hand pose ``T_world_hand`` (4x4, the MPL hand frame in the world; the fingers along
its -y, the palm facing -z) and the closing joint angles ``q_closed`` (22,) radians:

1. **Reach** (no physics): the hand's anatomical wrist within the receiver's upper arm +
   forearm (+ ``reach_margin_m``) of the receiving side's shoulder, else ``unreachable``.
2. **Path check** (no physics): the approach starts ``approach_back_m`` back along the
   approach direction, the palm normal (hand frame -z), the hand open (`open_angles`).
   Every waypoint (``approach_step_m`` apart, both ends included) of the open hand is
   checked with ``getClosestPoints`` against the robot, the table, the chair if any and the
   person's body (less the reaching arm: the MPL replaces its hand and forearm, and the
   figure's upper arm is not posed to follow the floating hand): any closer than
   ``path_clearance_m`` is ``approach_collides``. The object is not an obstacle: the hand is
   meant to reach it.
3. **Physics** (timestep of the world): the hand is placed at the start and driven along the
   path by its constraint (a floating hand: the figure's arm is not posed to follow it),
   then the fingers close (force-limited position control); the giver releases
   (`RobotGiver`: the world's robot opens its gripper and retracts ``retract_m`` against
   its approach axis, the Fetch's gripper_link -x); ``hold_s`` of physics follow.
4. **Held** when (a) the object stays in the hand: its pose relative to the palm moves less
   than ``max_drift_m`` and turns less than ``max_drift_rad`` over the hold, and it still
   touches the hand at its end (an object that fell out during the release would not drift
   relative to a palm it no longer touches), (b) the hand never touched the giver before the
   release started (a contact point that penetrates or presses, `receiver_hand.is_touch`;
   Bullet's points up to its margin apart with no force are near, not touching), and (c)
   the object touched nothing of the person (the figure's body; its hidden hand excepted)
   during the whole take. The failure recorded is the first of
   ``robot_contact``, ``slipped``, ``person_contact``. How far the object settled in the hand
   between the closed fingers and the start of the hold (the giver letting go) is recorded
   too (``settle_m``, ``settle_rad``): the giver held it where the fingers pushed it from.

The hand is removed before `execute_take` returns (whatever the outcome: a PyBullet state
saved before the take can then be restored); the caller restores the world. Recorded
`TakeFrame` poses (start, approached, closed, released, end) serve pictures; an `observer`
sees each phase while the hand still exists.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pybullet as pb

from contacthandover.errors import InputError
from contacthandover.sim import recorded
from contacthandover.sim._pb import get_T_world_base
from contacthandover.sim.config import TakeConfig
from contacthandover.sim.receiver_hand import (
    N_HAND_JOINTS,
    ReceiverHand,
    figure_hand_links,
    receiver_hand_scale,
    wrist_in_world,
)
from contacthandover.transforms import angle_between_rotations, invert

log = logging.getLogger(__name__)

FAILURES = ("unreachable", "approach_collides", "robot_contact", "slipped", "person_contact")
_DEFAULT_TAKE = TakeConfig()  # the default of the functions below


@dataclass(frozen=True)
class TakeFrame:
    """The scene at one phase of the take (world frame): the hand's pose and joint angles
    (22,), the object's base pose and the robot gripper's pose (None without a robot)."""

    phase: str
    T_world_hand: np.ndarray
    q: np.ndarray
    T_world_obj: np.ndarray
    T_world_gripper: np.ndarray | None

    def to_json(self) -> dict:
        return {
            "phase": self.phase,
            "T_world_hand": self.T_world_hand.tolist(),
            "q": self.q.tolist(),
            "T_world_obj": self.T_world_obj.tolist(),
            "T_world_gripper": None
            if self.T_world_gripper is None
            else self.T_world_gripper.tolist(),
        }


@dataclass(frozen=True)
class TakeOutcome:
    """Result of `execute_take`. ``drift_m`` / ``drift_rad``: the object's motion relative to
    the palm over the hold; ``settle_m`` / ``settle_rad``: from the closed fingers to the
    start of the hold; ``in_hand``: whether it touches the hand at the end (all None when no
    physics ran); ``detail``: why the take stopped before the physics, or where the hand
    first touched the robot ("" otherwise);
    ``timings_s``: wall-clock seconds per phase and ``total``."""

    held: bool
    failure: str | None
    drift_m: float | None
    drift_rad: float | None
    robot_contact_before_release: bool
    person_contact: bool
    side: str
    scale: float
    hand_length_m: float | None
    detail: str = ""
    settle_m: float | None = None
    settle_rad: float | None = None
    in_hand: bool | None = None
    timings_s: dict = field(default_factory=dict)
    frames: tuple[TakeFrame, ...] = ()

    @property
    def drift_deg(self) -> float | None:
        return None if self.drift_rad is None else float(np.rad2deg(self.drift_rad))

    def to_json(self) -> dict:
        out = {k: v for k, v in self.__dict__.items() if k != "frames"}
        out["drift_deg"] = self.drift_deg
        out["timings_s"] = dict(self.timings_s)
        out["frames"] = [f.to_json() for f in self.frames]
        return out


# ----------------------------------------------------------------------------- givers
class Giver(Protocol):
    """Who holds the object before the take: `bodies` the hand must not touch before the
    release; `release` lets go (stepping the physics only through ``step``)."""

    bodies: tuple[int, ...]

    def release(self, world, step: Callable[[int], None], config: TakeConfig, rng) -> None: ...

    def T_world_gripper(self) -> np.ndarray | None: ...


class RobotGiver:
    """The world's robot (`world.robot`): opens its gripper, then retracts against its
    approach axis."""

    def __init__(self, world):
        self.world = world
        self.bodies = tuple(world.robot.bodies)

    def T_world_gripper(self) -> np.ndarray:
        return self.world.robot.T_world_gripper()

    def release(self, world, step, config: TakeConfig, rng) -> None:
        from contacthandover.sim.grasp_execution import command_arm, line_poses

        robot = world.robot
        robot.command_fingers(robot.finger_max_m, config.gripper_force_n)
        step(config.release_steps)
        T = robot.T_world_gripper()
        q = robot.joint_positions(robot.arm_joints)
        if config.retract_m <= 0:
            return
        back = -config.retract_m * robot.approach_world(T)
        for T_k in line_poses(T, back, config.retract_step_m):
            q = robot.solve_ik(T_k, rng, config.retract_ik, q_start=q).joint_positions
            command_arm(robot, q, config.arm_force_n)
            robot.command_fingers(robot.finger_max_m, config.gripper_force_n)
            step(config.steps_per_retract_waypoint)
        step(config.settle_steps)


class ConstraintGiver:
    """A stand-in giver: a PyBullet constraint holding the object, removed at the release
    (`bodies`: what stands for the robot, e.g. nothing)."""

    def __init__(self, client: int, constraint: int, bodies: tuple[int, ...] = ()):
        self.client, self.constraint, self.bodies = client, int(constraint), tuple(bodies)

    def T_world_gripper(self) -> None:
        return None

    def release(self, world, step, config: TakeConfig, rng) -> None:
        pb.removeConstraint(self.constraint, physicsClientId=self.client)


# ----------------------------------------------------------------------------- helpers
def approach_path(
    T_world_hand: np.ndarray,
    config: TakeConfig = _DEFAULT_TAKE,
    back_world: np.ndarray | None = None,
) -> list:
    """Hand poses (4x4, world) from ``approach_back_m`` back along ``back_world`` (a unit
    vector, world: the way the hand comes from; default against the approach direction,
    hand +z) to `T_world_hand`, ``approach_step_m`` apart, both ends included."""
    T = np.asarray(T_world_hand, float)
    a = -T[:3, 2]
    if back_world is not None and np.all(np.isfinite(back_world)):
        b = np.asarray(back_world, float).reshape(3)
        a = -b / np.linalg.norm(b)
    n = max(1, int(np.ceil(config.approach_back_m / config.approach_step_m)))
    out = []
    for k in range(n + 1):
        P = T.copy()
        P[:3, 3] -= a * config.approach_back_m * (1.0 - k / n)
        out.append(P)
    return out


def open_angles(hand: ReceiverHand, q_closed: np.ndarray, preshape: float) -> np.ndarray:
    """The approach angles: the flexion hinges at ``preshape`` times their closing angles (0:
    straight), the wrist and abduction hinges at their closing angles (the thumb already
    opposed, as a hand preshapes before it closes: swinging it in last sweeps it through
    the object); clipped to the ranges."""
    q_closed = np.asarray(q_closed, float)
    keep = hand.is_wrist | hand.is_abduction
    return hand.model.clip(np.where(keep, q_closed, preshape * q_closed))


def _reaching_arm_links(human, side: str) -> list[int]:
    """The figure's links of the reaching arm, shoulder to hand tip (`sim.take_scene`): the
    figure is not posed to follow the floating hand, so its arm stays where the handover
    left it; a real arm moves with its hand, so neither the search nor the path check
    treats it as an obstacle."""
    from contacthandover.sim.take_scene import REACHING_ARM_LINKS

    names = set(REACHING_ARM_LINKS[side])
    c, b = human.client, human.body
    return [
        j
        for j in range(pb.getNumJoints(b, physicsClientId=c))
        if pb.getJointInfo(b, j, physicsClientId=c)[12].decode().split("---")[0] in names
    ]


def _path_collision(world, hand: ReceiverHand, path, q_open, config: TakeConfig) -> str:
    """ "" when every pose of `path` (open hand) is clear of robot, table and person, else
    what it hits and where (no physics; the hand is left at the last pose checked)."""
    human = world.human
    skip = set(figure_hand_links(human, hand.side, forearm=True)) | set(
        _reaching_arm_links(human, hand.side)
    )
    obstacles = [("robot", b, ()) for b in world.robot.bodies] + [("table", world.table, ())]
    obstacles.append(("person", human.body, skip))
    if getattr(human, "chair", None) is not None:
        obstacles.append(("chair", human.chair, ()))
    for k, T in enumerate(path):
        hand.teleport(T, q_open if k == 0 else None)  # no physics between: the joints stay
        for name, body, skip_links in obstacles:
            d = hand.closest_distance(body, config.path_clearance_m, skip_links)
            if d is not None and d <= config.path_clearance_m:
                back = config.approach_back_m * (1.0 - k / max(1, len(path) - 1))
                return f"{name} at {d * 1000:.1f} mm, {back * 100:.1f} cm before the take pose"
    return ""


# Steps between two `ReceiverHand.separate_from_figure` calls: 8 steps (1/30 s) move the
# hand's constraint target 1 cm on the approach and a finger at its 3 rad/s about 1 cm,
# inside the 5 cm margin, so no hand-figure pair that should be off reaches the broadphase.
FIGURE_CHECK_STEPS = 8


class _Monitor:
    """Steps the physics and records contacts: hand vs giver (until `released`) and object
    vs person (always); keeps the hand's pairs with the figure's hand and forearm off
    (`ReceiverHand.separate_from_figure`) and counts any contact of them that slipped
    through (``figure_pair_contacts``: 0 when the margin held)."""

    def __init__(self, world, hand: ReceiverHand, obj: int, giver: Giver):
        self.world, self.hand, self.obj, self.giver = world, hand, obj, giver
        self.released = False
        self.person_contact = False
        self.steps = 0
        self.figure_pair_contacts = 0
        self.robot_touch = ""  # the first touch of the giver, described ("": none yet)

    @property
    def robot_contact(self) -> bool:
        """Whether the hand has touched the giver (before the release)."""
        return bool(self.robot_touch)

    def step(self, n: int) -> None:
        c = self.world.client
        human = self.world.human.body
        for _ in range(int(n)):
            if self.steps % FIGURE_CHECK_STEPS == 0:
                self.hand.separate_from_figure()
            self.steps += 1
            pb.stepSimulation(physicsClientId=c)
            self.figure_pair_contacts += self.hand.figure_pair_contacts()
            if not self.released and not self.robot_contact:
                self._check_giver()
            if not self.person_contact:
                self.person_contact = bool(pb.getContactPoints(self.obj, human, physicsClientId=c))

    def _check_giver(self) -> None:
        """Sets ``robot_touch`` at the hand's first touch of a giver body
        (`ReceiverHand.first_touch`: penetrating or pressing, not merely near)."""
        c = self.world.client
        for b in self.giver.bodies:
            touch = self.hand.first_touch(b)
            if touch is None:
                continue
            hand_link, link, dist_m, force_n = touch
            name = pb.getJointInfo(b, link, physicsClientId=c)[12].decode() if link >= 0 else "base"
            self.robot_touch = (
                f"hand {hand_link} on the robot's {name} at step {self.steps}: "
                f"{dist_m * 1000:.2f} mm, {force_n:.1f} N"
            )
            return


def _frame(phase: str, hand: ReceiverHand, obj: int, giver: Giver, client: int) -> TakeFrame:
    T_g = giver.T_world_gripper()
    return TakeFrame(
        phase,
        hand.T_world_hand(),
        hand.joint_positions(),
        get_T_world_base(obj, client),
        None if T_g is None else np.asarray(T_g, float),
    )


def _T_palm_obj(hand: ReceiverHand, obj: int) -> np.ndarray:
    return invert(hand.T_world_palm()) @ get_T_world_base(obj, hand.client)


def _reach_failure(world, hand_wrist_world: np.ndarray, side: str, config: TakeConfig) -> str:
    hm = world.human_model()
    shoulder = np.asarray(world.human.landmarks_world()[f"{side}_shoulder"], float)
    reach = hm.upper_arm_m + hm.forearm_m + config.reach_margin_m
    dist = float(np.linalg.norm(hand_wrist_world - shoulder))
    if dist > reach:
        return f"wrist {dist:.3f} m from the {side} shoulder, reach {reach:.3f} m"
    return ""


# ----------------------------------------------------------------------------- the take
def execute_take(
    world,
    T_world_hand: np.ndarray,
    q_closed: np.ndarray,
    config: TakeConfig = _DEFAULT_TAKE,
    side: str | None = None,
    *,
    obj: int | None = None,
    giver: Giver | None = None,
    rng: np.random.Generator | None = None,
    observer: Callable[[str, ReceiverHand], None] | None = None,
    approach_back_world: np.ndarray | None = None,
    q_grip: np.ndarray | None = None,
) -> TakeOutcome:
    """Take the object at hand pose `T_world_hand` (4x4, world) with closing angles
    `q_closed` (22,) rad (module doc). `side`: the receiving hand (default: the receiver's);
    `obj`: the object's body (default: the world's object); `giver`: who lets go (default:
    the world's Fetch); `rng` for the retract IK; `observer(phase, hand)` is called at
    "start", "approached", "closed", "released" and "end"; `approach_back_world`: the way
    the hand comes in from (`approach_path`; default back along the palm normal); `q_grip`
    (22,) rad: finger targets commanded when the giver starts to let go (default: the
    fingers stay at `q_closed`). The hand
    is scaled to the receiver (`receiver_hand_scale`) and removed before returning."""
    t0 = time.perf_counter()
    T_world_hand = np.asarray(T_world_hand, float).reshape(4, 4)
    q_closed = np.asarray(q_closed, float).reshape(-1)
    side = side or world.human.config.hand
    obj = world.obj.body if obj is None and world.obj is not None else obj
    if obj is None:
        raise InputError("the take needs an object: the world has none and no obj was given")
    if q_closed.shape != (N_HAND_JOINTS,):
        raise InputError(f"q_closed needs {N_HAND_JOINTS} angles, got {q_closed.shape}")
    if q_grip is not None:
        q_grip = np.asarray(q_grip, float).reshape(-1)
        if q_grip.shape != (N_HAND_JOINTS,):
            raise InputError(f"q_grip needs {N_HAND_JOINTS} angles, got {q_grip.shape}")
    giver = giver or RobotGiver(world)
    rng = rng if rng is not None else np.random.default_rng(0)
    scale = receiver_hand_scale(world.human.config)
    why = _reach_failure(world, wrist_in_world(T_world_hand, scale, side, q_closed), side, config)
    if why:
        log.info("take: unreachable (%s)", why)
        timings = {"total": time.perf_counter() - t0}
        return TakeOutcome(
            False,
            "unreachable",
            None,
            None,
            False,
            False,
            side,
            scale,
            None,
            detail=why,
            timings_s=timings,
        )
    # Bullet's overlapping pairs in a fixed order: without it the same take from the same
    # delivered state held in one run and slipped or touched the robot in the next (knife
    # seed 0: drifts 3.6 mm / 7.5 deg, then 0.89 m; docs/take.md, "One take, one answer")
    recorded.setPhysicsEngineParameter(
        deterministicOverlappingPairs=1, physicsClientId=world.client
    )
    if config.solver_iterations:
        recorded.setPhysicsEngineParameter(
            numSolverIterations=config.solver_iterations, physicsClientId=world.client
        )
    hand = ReceiverHand.load(
        world,
        scale,
        side,
        config.base_max_force_n,
        config.hand_armature_kgm2,
        near_pairs_only=True,
    )
    try:
        path = approach_path(T_world_hand, config, approach_back_world)
        return _take(world, hand, path, q_closed, config, obj, giver, rng, observer, t0, q_grip)
    finally:
        hand.remove()


def _take(world, hand, path, q_closed, config, obj, giver, rng, observer, t0, q_grip=None):
    timings: dict[str, float] = {}
    frames: list[TakeFrame] = []
    base = dict(side=hand.side, scale=hand.scale, hand_length_m=hand.length_m)
    t = time.perf_counter()
    q_open = open_angles(hand, q_closed, config.preshape)
    why = _path_collision(world, hand, path, q_open, config)
    timings["checks"] = time.perf_counter() - t
    if why:
        log.info("take: approach_collides (%s)", why)
        timings["total"] = time.perf_counter() - t0
        return TakeOutcome(
            False,
            "approach_collides",
            None,
            None,
            False,
            False,
            detail=why,
            timings_s=timings,
            **base,
        )
    hand.exclude_figure_hand(obj)
    hand.set_friction(config.hand_lateral_friction, config.hand_spinning_friction)
    monitor = _Monitor(world, hand, obj, giver)

    def phase(name: str, started: float) -> None:
        timings[name] = time.perf_counter() - started
        frames.append(_frame(name, hand, obj, giver, world.client))
        if observer is not None:
            observer(name, hand)

    hand.teleport(path[0], q_open)
    hand.command(q_open, config.finger_torque_nm, config.wrist_torque_nm)
    phase("start", time.perf_counter())
    t = time.perf_counter()
    for T in path[1:]:
        hand.move_base(T)
        monitor.step(config.steps_per_approach_waypoint)
    monitor.step(config.settle_steps)
    phase("approached", t)
    t = time.perf_counter()
    hand.command(
        q_closed, config.finger_torque_nm, config.wrist_torque_nm, config.finger_max_speed_rad_s
    )
    monitor.step(config.close_steps)
    T_closed = _T_palm_obj(hand, obj)
    phase("closed", t)
    t = time.perf_counter()
    monitor.released = True
    if q_grip is not None:  # the grip tightens as the giver lets go
        hand.command(
            q_grip, config.finger_torque_nm, config.wrist_torque_nm, config.finger_max_speed_rad_s
        )
    giver.release(world, monitor.step, config, rng)
    T_released = _T_palm_obj(hand, obj)
    phase("released", t)
    t = time.perf_counter()
    monitor.step(int(round(config.hold_s / world.config.timestep_s)))
    T_end = _T_palm_obj(hand, obj)
    in_hand = hand.contacts(obj) > 0
    phase("end", t)
    poses = (T_closed, T_released, T_end)
    return _outcome(monitor, poses, in_hand, config, timings, frames, base, t0)


def _motion(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    return (
        float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3])),
        float(angle_between_rotations(T_a[:3, :3], T_b[:3, :3])),
    )


def _outcome(monitor, poses, in_hand, config, timings, frames, base, t0) -> TakeOutcome:
    T_closed, T_released, T_end = poses
    if monitor.figure_pair_contacts:
        log.warning(
            "take: %d contact points between the hand and the figure's hidden hand or forearm "
            "(a pair the %d-step check left on)",
            monitor.figure_pair_contacts,
            FIGURE_CHECK_STEPS,
        )
    drift_m, drift_rad = _motion(T_released, T_end)
    settle_m, settle_rad = _motion(T_closed, T_released)
    slipped = drift_m >= config.max_drift_m or drift_rad >= config.max_drift_rad or not in_hand
    failure = next(
        (
            name
            for name, bad in (
                ("robot_contact", monitor.robot_contact),
                ("slipped", slipped),
                ("person_contact", monitor.person_contact),
            )
            if bad
        ),
        None,
    )
    timings["total"] = time.perf_counter() - t0
    return TakeOutcome(
        failure is None,
        failure,
        drift_m,
        drift_rad,
        monitor.robot_contact,
        monitor.person_contact,
        detail=monitor.robot_touch,
        settle_m=settle_m,
        settle_rad=settle_rad,
        in_hand=bool(in_hand),
        timings_s=timings,
        frames=tuple(frames),
        **base,
    )
