"""The simulator's frozen settings, free of pybullet: what the pipeline config tree
(`contacthandover.config.PipelineConfig`) holds from the simulator.

Each dataclass is documented where its stage runs and is importable from there too:
`IkConfig` (`sim.fetch`), `GraspExecutionConfig` (`sim.grasp_execution`), `PLANNERS` and
`PlanningConfig` (`sim.planning`), `MotionConfig` (`sim.motion`), `TakeConfig` (`sim.take`),
`DecompositionConfig` (`sim.objects`), `WorldConfig` (`sim.world`), `CaptureConfig`
(`sim.cameras`) and `CaptureSetup` (`sim.capture`). This module imports neither pybullet nor
a module that does, so reading or writing a config never starts the simulator.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

import numpy as np

from contacthandover.errors import InputError
from contacthandover.human_model import ReceiverConfig

PLANNERS = ("rrtconnect", "interpolate")


# ----------------------------------------------------------------------------- robot
@dataclass(frozen=True)
class IkConfig:
    """IK settings: PyBullet's damped IK called repeatedly from the current state, clamped to
    the limits, with random restarts; success thresholds on the final pose error."""

    iterations_per_call: int = 100
    calls: int = 20
    restarts: int = 4
    frozen_damping: float = 1e3  # damping of the joints the IK must not move
    ik_damping: float = 0.05
    tol_position_m: float = 0.01
    tol_angle_rad: float = float(np.deg2rad(5.0))
    converged_position_m: float = 5e-4  # stop early below these
    converged_angle_rad: float = 5e-3

    def __post_init__(self) -> None:
        _check_counts("IkConfig", self, (("iterations_per_call", 1), ("calls", 1), ("restarts", 0)))
        for name in ("frozen_damping", "ik_damping", "tol_position_m", "tol_angle_rad"):
            _check_number("IkConfig", name, getattr(self, name), strict=True)
        for name in ("converged_position_m", "converged_angle_rad"):
            _check_number("IkConfig", name, getattr(self, name), strict=False)


# ----------------------------------------------------------------------------- grasp
@dataclass(frozen=True)
class GraspExecutionConfig:
    """Grasp execution settings (metres, newtons, physics steps of the world's timestep).
    ``max_attempts`` counts physics attempts: candidates the kinematic checks reject do not
    count."""

    max_attempts: int = 10
    pregrasp_backoff_m: float = 0.10
    pregrasp_fallback_backoffs_m: tuple[float, ...] = (0.06,)  # tried if the first is out of reach
    lift_m: float = 0.15
    carry_m: float = 0.20  # horizontal arm carry towards the robot after the lift
    # approach opening: max(width + open_margin_m, min_open_m), clamped to the finger range;
    # 0.08 m = the Panda's full opening, the state Contact-GraspNet's grasps approach in
    open_margin_m: float = 0.02
    min_open_m: float = 0.08
    table_margin_m: float = 0.003  # gripper boxes closer than this to the table: skip
    # a grasp whose gripper hits the table is first backed off along its approach in steps
    # of table_backoff_step_m, up to table_backoff_max_m (the contact stays between the pads:
    # 0.025 m from the pads' middle leaves it 5 mm from the tips)
    table_backoff_max_m: float = 0.025
    table_backoff_step_m: float = 0.005
    # before any physics step (`KinematicPlan`): some of the object's collision shape
    # (points every object_spacing_m) must lie in the closing volume grown by
    # closing_margin_m, else the fingers would close on nothing; a candidate whose usual
    # opening hits the table at every back-off is tried with width + open_margin_m alone.
    # Batch IK: batch_ik_restarts random starts per candidate (plus the current and the
    # tucked arm). check_chunk candidates are checked at a time, in the order given.
    check_object: bool = True
    closing_margin_m: float = 0.005
    closing_min_points: int = 3  # fewer (a graze of a thin rim): 'empty'
    # the fingers themselves, opened for the approach, must not sweep into the object on
    # the way from the pre-grasp to the grasp (a fingertip planted on a teapot's body beside
    # its handle is pinned there by its own friction while the other finger closes alone):
    # no sample of the collision shape within finger_clear_margin_m of a finger box swept
    # along the approach (the samples lie object_spacing_m apart: a surface that cuts a
    # fingertip's corner holds none inside the box itself); the first (back-off, opening)
    # that also clears the fingers is used, else 'collision' before any physics step.
    # Off by default (issue 28): in Table I it rejected 147 grasps that held (the approach
    # stops on the object and closes there); the pinned fingertip is lifted off instead
    # (landing_retract_m)
    check_fingers: bool = False
    finger_clear_margin_m: float = 0.003
    object_spacing_m: float = 0.004
    batch_ik_restarts: int = 12
    check_chunk: int = 16
    off_table_m: float = 0.02  # success: lowest object point above table top + this
    contact_distance_m: float = 0.003  # finger "touches" the object within this
    # an approach that stops 2 cm to stop_short_max_m short of the grasp pose (fingertips on
    # the object) closes there when the object is between the fingers; further: 'missed'
    stop_short_max_m: float = 0.04
    # an approach that stops more than 3 mm short with a finger touching the object backs off
    # landing_retract_m along the approach before the fingers close (0: closes where it
    # stopped): a fingertip pressed on the object is pinned by its friction
    landing_retract_m: float = 0.005
    grip_force_n: float = 100.0  # per finger
    # while holding, the finger further out pushes harder by this times the fingers'
    # difference (N/m, up to half the grip force), the other less: the fingers stay centred
    # as under the Fetch's gripper controller (0: both push with the grip force alone)
    grip_centring_n_per_m: float = 2000.0
    arm_force_n: float = 1000.0  # per arm/torso joint motor during the motion
    finger_lateral_friction: float = 1.5
    finger_spinning_friction: float = 0.02
    object_lateral_friction: float = 1.0
    object_spinning_friction: float = 0.01
    solver_iterations: int = 150
    waypoint_m: float = 0.01  # Cartesian waypoint spacing of approach, lift, carry
    steps_per_waypoint: int = 8  # 1 cm per 8 steps of 1/240 s: 0.3 m/s
    settle_steps: int = 60  # physics steps at the end of each motion and after the carry
    close_steps: int = 360
    ik: IkConfig = field(default_factory=IkConfig)
    waypoint_ik: IkConfig = field(
        default_factory=lambda: IkConfig(calls=5, restarts=0, iterations_per_call=50)
    )

    def __post_init__(self) -> None:
        owner = "GraspExecutionConfig"
        _check_counts(
            owner,
            self,
            (
                ("max_attempts", 1),
                ("batch_ik_restarts", 0),
                ("closing_min_points", 1),
                ("check_chunk", 1),
                ("solver_iterations", 1),
                ("steps_per_waypoint", 1),
                ("settle_steps", 0),
                ("close_steps", 1),
            ),
        )
        for name in (
            "table_backoff_step_m",
            "object_spacing_m",
            "grip_force_n",
            "arm_force_n",
            "waypoint_m",
        ):
            _check_number(owner, name, getattr(self, name), strict=True)
        for name in (
            "pregrasp_backoff_m",
            "lift_m",
            "carry_m",
            "open_margin_m",
            "min_open_m",
            "table_backoff_max_m",
            "closing_margin_m",
            "finger_clear_margin_m",
            "off_table_m",
            "contact_distance_m",
            "stop_short_max_m",
            "landing_retract_m",
            "grip_centring_n_per_m",
            "finger_lateral_friction",
            "finger_spinning_friction",
            "object_lateral_friction",
            "object_spinning_friction",
        ):
            _check_number(owner, name, getattr(self, name), strict=False)
        # signed: a negative margin lets the gripper boxes sink that far into the table
        if not np.isfinite(self.table_margin_m):
            raise InputError(
                f"{owner}.table_margin_m must be a finite number, got {self.table_margin_m}"
            )
        backoffs = self.pregrasp_fallback_backoffs_m  # () : no fallback
        if not all(np.isfinite(b) and b >= 0 for b in backoffs):
            raise InputError(
                f"{owner}.pregrasp_fallback_backoffs_m must be finite distances >= 0 (m; "
                f"() for none), got {backoffs}"
            )
        steps = self.table_backoff_max_m / self.table_backoff_step_m
        if steps > 1000:
            raise InputError(
                f"{owner}.table_backoff_max_m / table_backoff_step_m must be at most 1000 "
                f"back-off steps, got {self.table_backoff_max_m} / {self.table_backoff_step_m}"
            )


def _check_counts(owner: str, config, minimums: tuple[tuple[str, int], ...]) -> None:
    """Each named integer field of ``config`` at least its minimum; `InputError` otherwise."""
    for name, least in minimums:
        v = getattr(config, name)
        if not v >= least:
            raise InputError(f"{owner}.{name} must be an integer >= {least}, got {v}")


# ----------------------------------------------------------------------------- motion
@dataclass(frozen=True)
class PlanningConfig:
    """Planner settings (metres, radians): RRT-Connect's budget and range, the collision
    margins, the hand-exclusion radius, the resolution of edge and final path checks, and the
    speed/acceleration limits of the time parameterisation.

    The planner's and the simplifier's budgets count state validity checks, not seconds: a
    wall-clock limit cut the path's simplification at a point that depended on the CPU's
    load, so the same episode delivered a different pose in a busy and in a quiet process.
    ``max_checks`` bounds one RRT-Connect attempt, ``simplify_checks`` the shortcutting and
    smoothing after it (a check costs 0.25 to 1 ms on these cores: 0.5 to 2 s and 0.1 to
    0.4 s; docs/receivers_and_planning.md)."""

    max_checks: int = 2000
    attempts: int = 3
    range_rad: float = 0.0  # RRT-Connect's maximum step; 0: OMPL's default (20 % of extent)
    edge_resolution: float = 0.004  # OMPL validity-checking resolution, fraction of extent
    check_step_rad: float = 0.02  # dense re-check of the final path (largest joint change)
    simplify: bool = True
    simplify_checks: int = 400
    human_margin_m: float = 0.02
    obstacle_margin_m: float = 0.005
    hand_exclusion_m: float = 0.05
    pre_handover_backoff_m: float = 0.10
    lift_step_m: float = 0.02  # raise a handover pose inside the receiver by these steps...
    max_lift_m: float = 0.10  # ... up to this (0: never)
    # check the fingers + object against the receiver at both ends of their slide in the hand
    finger_slide: bool = True
    # Limits of the time parameterisation. The arm's are near the Fetch's (1.3-2.3 rad/s);
    # the torso's is 2.5x the real one (0.1 m/s) so that a delivery costs ~1-2 s of simulated
    # time (each physics step with the grasp's solver settings costs ~5 ms on these CPUs).
    max_joint_speed_rad_s: float = 2.0
    max_joint_accel_rad_s2: float = 4.0
    max_torso_speed_m_s: float = 0.25
    max_torso_accel_m_s2: float = 0.5

    def __post_init__(self) -> None:
        for name in (
            "check_step_rad",
            "lift_step_m",
            "max_joint_speed_rad_s",
            "max_joint_accel_rad_s2",
            "max_torso_speed_m_s",
            "max_torso_accel_m_s2",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"PlanningConfig.{name} must be a finite number > 0, got {v}")
        for name in (
            "range_rad",
            "human_margin_m",
            "obstacle_margin_m",
            "hand_exclusion_m",
            "pre_handover_backoff_m",
            "max_lift_m",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"PlanningConfig.{name} must be a finite number >= 0, got {v}")
        if not 0 < self.edge_resolution <= 1:
            raise InputError(
                f"PlanningConfig.edge_resolution must be in (0, 1] (a fraction of the extent), "
                f"got {self.edge_resolution}"
            )
        _check_counts(
            "PlanningConfig",
            self,
            (("attempts", 1), ("max_checks", 1), ("simplify_checks", 0)),
        )


@dataclass(frozen=True)
class MotionConfig:
    """Delivery motion settings (metres, radians, newtons, physics steps)."""

    distance_to_human_m: float = 1.2  # robot base origin to the receiver's base, horizontal
    base_step_m: float = 0.05
    base_step_rad: float = 0.1
    steps_per_base_waypoint: int = 3
    joint_step_rad: float = 0.02  # joint-space waypoint spacing of the arm motion
    steps_per_arm_waypoint: int = 2
    settle_steps: int = 120
    grip_force_n: float = 100.0
    arm_force_n: float = 1000.0
    reach_tol_m: float = 0.02  # realised vs target gripper pose, after settling
    reach_tol_rad: float = float(np.deg2rad(5.0))
    held_max_distance_m: float = 0.15  # object centre to the grip point (ArmRobot.grip_point_ee)
    planner: str = "rrtconnect"  # "rrtconnect" (planned, checked) or "interpolate" (unchecked)
    goal_ik_tries: int = 4  # IK solutions tried for a collision-free handover configuration
    clearance_every_steps: int = 8  # physics steps between clearance measurements (30 Hz)
    ik: IkConfig = field(default_factory=IkConfig)
    grip: GraspExecutionConfig = field(default_factory=GraspExecutionConfig)
    planning: PlanningConfig = field(default_factory=PlanningConfig)

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise InputError(
                f"unknown motion planner {self.planner!r}; use one of {', '.join(PLANNERS)}"
            )
        for name in (
            "distance_to_human_m",
            "base_step_m",
            "base_step_rad",
            "joint_step_rad",
            "grip_force_n",
            "arm_force_n",
            "reach_tol_m",
            "reach_tol_rad",
            "held_max_distance_m",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"MotionConfig.{name} must be a finite number > 0, got {v}")
        for name in (
            "steps_per_base_waypoint",
            "steps_per_arm_waypoint",
            "goal_ik_tries",
            "clearance_every_steps",
        ):
            if getattr(self, name) < 1:
                raise InputError(f"MotionConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.settle_steps < 0:
            raise InputError(f"MotionConfig.settle_steps must be >= 0, got {self.settle_steps}")


# ----------------------------------------------------------------------------- take
@dataclass(frozen=True)
class TakeConfig:
    """The receiver hand's take (`sim.take`): metres, seconds, newtons, N m, radians and
    physics steps of the world's timestep (1/240 s).

    Approach: the hand starts ``approach_back_m`` back along its approach direction (the
    palm normal) with the fingers open and moves in waypoints of ``approach_step_m``; every
    waypoint is checked (``path_clearance_m``) against the robot, the table and the person's
    body. Close: the fingers and thumb go to the target angles under position control with
    ``finger_torque_nm`` per joint (the wrist joints with ``wrist_torque_nm``) for
    ``close_steps``. Release: the robot opens its gripper (``release_steps``) and retracts
    ``retract_m`` along its approach axis. Hold: ``hold_s`` of physics; held when the object,
    still touching the hand, moved less than ``max_drift_m`` and turned less than
    ``max_drift_rad`` relative to the palm over the hold. Reach: the hand's wrist at most the
    receiver's upper arm + forearm + ``reach_margin_m`` from the shoulder."""

    approach_back_m: float = 0.10
    approach_step_m: float = 0.005
    steps_per_approach_waypoint: int = 4  # 5 mm per 4 steps: 0.3 m/s
    settle_steps: int = 24
    path_clearance_m: float = 0.0  # a path pose collides closer than this (0: touching)
    reach_margin_m: float = 0.0
    preshape: float = 0.0  # approach finger angles: this fraction of the closed ones
    close_steps: int = 240
    finger_torque_nm: float = 1.0
    wrist_torque_nm: float = 10.0
    finger_max_speed_rad_s: float = 3.0
    base_max_force_n: float = 500.0  # the constraint that moves the hand
    hand_armature_kgm2: float = 1e-4  # added link inertia (`sim.receiver_hand.ARMATURE_KGM2`)
    hand_lateral_friction: float = 1.0
    hand_spinning_friction: float = 0.01
    gripper_force_n: float = 60.0  # the robot's fingers while opening
    release_steps: int = 120
    retract_m: float = 0.10
    retract_step_m: float = 0.01
    steps_per_retract_waypoint: int = 8
    arm_force_n: float = 1000.0
    hold_s: float = 1.0
    # the constraint solver's iterations during the take (0: the world's, which the grasp
    # executor sets to its own `GraspExecutionConfig.solver_iterations`, 150); 50 lost 14 of
    # 82 held takes to slips (docs/take.md, "Squeeze, a gap to the robot, ...")
    solver_iterations: int = 0
    max_drift_m: float = 0.02
    max_drift_rad: float = float(np.deg2rad(15.0))
    retract_ik: IkConfig = field(
        default_factory=lambda: IkConfig(calls=5, restarts=0, iterations_per_call=50)
    )

    def __post_init__(self) -> None:
        positive = (
            "approach_step_m",
            "finger_torque_nm",
            "wrist_torque_nm",
            "finger_max_speed_rad_s",
            "base_max_force_n",
            "gripper_force_n",
            "retract_step_m",
            "arm_force_n",
            "hold_s",
            "max_drift_m",
            "max_drift_rad",
        )
        for name in positive:
            _check_number("TakeConfig", name, getattr(self, name), strict=True)
        for name in (
            "approach_back_m",
            "retract_m",
            "path_clearance_m",
            "reach_margin_m",
            "hand_armature_kgm2",
            "hand_lateral_friction",
            "hand_spinning_friction",
        ):
            _check_number("TakeConfig", name, getattr(self, name), strict=False)
        if not 0.0 <= self.preshape <= 1.0:
            raise InputError(f"TakeConfig.preshape must be in 0..1, got {self.preshape}")
        for name, least in (
            ("steps_per_approach_waypoint", 1),
            ("settle_steps", 0),
            ("close_steps", 1),
            ("release_steps", 0),
            ("steps_per_retract_waypoint", 1),
            ("solver_iterations", 0),
        ):
            if not getattr(self, name) >= least:
                raise InputError(f"TakeConfig.{name} must be >= {least}, got {getattr(self, name)}")


def _check_number(owner: str, name: str, value: float, strict: bool) -> None:
    """A finite number > 0 (`strict`) or >= 0; `InputError` naming ``owner.name`` otherwise."""
    ok = np.isfinite(value) and (value > 0 if strict else value >= 0)
    if not ok:
        bound = "> 0" if strict else ">= 0"
        raise InputError(f"{owner}.{name} must be a finite number {bound}, got {value}")


# ----------------------------------------------------------------------------- world
PREPROCESS_MODES = ("auto", "on", "off")  # CoACD's manifold preprocessing


@dataclass(frozen=True)
class DecompositionConfig:
    """CoACD settings (chosen for speed: a few seconds per object), the shape check and the
    mass rule: the concavity threshold in (0, 1], hull, sampling and search sizes >= 1,
    ``max_faces`` and ``more_faces`` >= 4, ``preprocess_mode`` one of `PREPROCESS_MODES`,
    the outside gap (m) >= 0 and share in [0, 1], a positive density (kg/m^3) and mass range
    (kg), the refit tolerance (m) >= 0."""

    threshold: float = 0.08  # concavity tolerance; smaller = more hulls, slower
    max_convex_hull: int = 16
    resolution: int = 1000
    mcts_iterations: int = 50
    mcts_max_depth: int = 2
    mcts_nodes: int = 10
    max_faces: int = 2000  # meshes above this are decimated (quadric) before decomposition
    more_faces: tuple[int, ...] = (6000, 20000)  # ... then these, then the mesh, while the
    # hulls leave more than `max_outside_share` of the surface `outside_gap_m` outside them
    outside_gap_m: float = 0.003
    max_outside_share: float = 0.01
    fidelity_samples: int = 2000  # surface samples of that check
    preprocess_mode: str = "off"  # CoACD's manifold remeshing: "auto" is ~5x slower
    density_kg_m3: float = 1000.0
    min_mass_kg: float = 0.05
    max_mass_kg: float = 1.5
    refit_tolerance_m: float = 0.002
    version: int = 5  # bump to invalidate the cache when these settings change

    def __post_init__(self) -> None:
        if not 0 < self.threshold <= 1:
            raise InputError(
                f"DecompositionConfig.threshold (CoACD's concavity) must be in (0, 1], got "
                f"{self.threshold}"
            )
        for name in ("max_convex_hull", "resolution", "mcts_iterations", "mcts_max_depth"):
            if getattr(self, name) < 1:
                raise InputError(
                    f"DecompositionConfig.{name} must be >= 1, got {getattr(self, name)}"
                )
        for name, low in (
            ("mcts_nodes", 1),
            ("max_faces", 4),
            ("version", 1),
            ("fidelity_samples", 1),
        ):
            if getattr(self, name) < low:
                raise InputError(
                    f"DecompositionConfig.{name} must be >= {low}, got {getattr(self, name)}"
                )
        if self.preprocess_mode not in PREPROCESS_MODES:
            raise InputError(
                f"unknown DecompositionConfig.preprocess_mode {self.preprocess_mode!r}; use one "
                f"of {', '.join(PREPROCESS_MODES)}"
            )
        for name in ("density_kg_m3", "min_mass_kg"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"DecompositionConfig.{name} must be a finite number > 0, got {v}")
        if not (np.isfinite(self.max_mass_kg) and self.max_mass_kg >= self.min_mass_kg):
            raise InputError(
                f"DecompositionConfig.max_mass_kg {self.max_mass_kg} must be finite and >= "
                f"min_mass_kg {self.min_mass_kg}"
            )
        if not all(
            isinstance(f, (int, np.integer)) and not isinstance(f, bool) and f >= 4
            for f in self.more_faces
        ):
            raise InputError(
                f"DecompositionConfig.more_faces must be whole face counts >= 4, got "
                f"{list(self.more_faces)}"
            )
        if not (np.isfinite(self.outside_gap_m) and self.outside_gap_m >= 0):
            raise InputError(
                f"DecompositionConfig.outside_gap_m must be a finite number >= 0, got "
                f"{self.outside_gap_m}"
            )
        if not 0 <= self.max_outside_share <= 1:
            raise InputError(
                f"DecompositionConfig.max_outside_share must be in [0, 1], got "
                f"{self.max_outside_share}"
            )
        if not (np.isfinite(self.refit_tolerance_m) and self.refit_tolerance_m >= 0):
            raise InputError(
                "DecompositionConfig.refit_tolerance_m must be a finite number >= 0, got "
                f"{self.refit_tolerance_m}"
            )

    def key(self) -> str:
        return hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:8]


@dataclass(frozen=True)
class WorldConfig:
    """Geometry of the scene and the physics settings (see the `sim.world` docstring)."""

    table_size_m: tuple[float, float] = (0.50, 0.80)  # depth (x), width (y)
    table_top_height_m: float = 0.73
    table_near_edge_m: float = 0.40  # robot base origin to the table's near edge, along +x
    object_offset_m: float = 0.04  # max |dx|, |dy| of the object from the table centre
    drop_clearance_m: float = 0.002
    timestep_s: float = 1.0 / 240.0
    settle_max_s: float = 3.0
    settle_min_s: float = 0.25
    rest_speed_m_s: float = 2e-3
    rest_angular_rad_s: float = 2e-2
    # Bullet's overlapping pairs sorted (deterministicOverlappingPairs) once the object is
    # placed: every later contact (grasp, carry, arm motion, take) is solved in one order
    # whatever the client's history; unsorted, the fresh worlds the benchmark grasps in
    # slipped grasps their source world held (the `sim.world` docstring; docs/grasps.md,
    # "One order of contacts"). The placement runs in a fresh client and is unchanged.
    sorted_pairs: bool = True
    receiver: ReceiverConfig = field(default_factory=ReceiverConfig)
    decomposition: DecompositionConfig = field(default_factory=DecompositionConfig)

    def __post_init__(self) -> None:
        size = self.table_size_m
        if len(size) != 2 or not all(np.isfinite(v) and v > 0 for v in size):
            raise InputError(
                f"WorldConfig.table_size_m must be (depth, width), two finite lengths > 0, "
                f"got {size}"
            )
        positive = ("table_top_height_m", "table_near_edge_m", "timestep_s", "settle_max_s")
        for name in (*positive, "rest_speed_m_s", "rest_angular_rad_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"WorldConfig.{name} must be a finite number > 0, got {v}")
        for name in ("object_offset_m", "drop_clearance_m", "settle_min_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"WorldConfig.{name} must be a finite number >= 0, got {v}")
        if self.timestep_s > 0.1:
            raise InputError(f"WorldConfig.timestep_s {self.timestep_s} s is above 0.1 s")
        if not isinstance(self.sorted_pairs, bool):
            raise InputError(
                f"WorldConfig.sorted_pairs must be true or false, got {self.sorted_pairs!r}"
            )
        if self.settle_min_s > self.settle_max_s:
            raise InputError(
                f"WorldConfig.settle_min_s {self.settle_min_s} is above settle_max_s "
                f"{self.settle_max_s}"
            )
        if self.object_offset_m > min(size) / 2:
            raise InputError(
                f"WorldConfig.object_offset_m {self.object_offset_m} would put the object off "
                f"the table (table_size_m {size[0]} x {size[1]} m)"
            )

    @property
    def table_centre_xy(self) -> np.ndarray:
        return np.array([self.table_near_edge_m + self.table_size_m[0] / 2, 0.0])


# ----------------------------------------------------------------------------- capture
@dataclass(frozen=True)
class CaptureConfig:
    """The 16 capture views: rings of `n_per_ring` cameras at `radius_m` around the target,
    at heights `ring_heights_m` above the table top, looking at the target."""

    radius_m: float = 0.6
    ring_heights_m: tuple[float, ...] = (0.0, 1.0)
    n_per_ring: int = 8
    width: int = 320
    height: int = 240
    fov_y_deg: float = 35.0  # at 0.6 m the lower ring sees 0.38 m x 0.50 m around the target

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius_m) and self.radius_m > 0):
            raise InputError(
                f"CaptureConfig.radius_m must be a finite number > 0, got {self.radius_m}"
            )
        heights = self.ring_heights_m
        if len(heights) == 0 or not all(np.isfinite(h) and h >= 0 for h in heights):
            raise InputError(
                f"CaptureConfig.ring_heights_m must be one or more finite heights >= 0 (m above "
                f"the table top), got {heights}"
            )
        if self.n_per_ring < 1:
            raise InputError(f"CaptureConfig.n_per_ring must be >= 1, got {self.n_per_ring}")
        for name in ("width", "height"):
            if not 1 <= getattr(self, name) <= 8192:
                raise InputError(
                    f"CaptureConfig.{name} must be 1..8192 pixels, got {getattr(self, name)}"
                )
        if not 0 < self.fov_y_deg < 180:
            raise InputError(f"CaptureConfig.fov_y_deg must be in (0, 180), got {self.fov_y_deg}")


def _low_ring() -> CaptureConfig:
    """`CaptureSetup.low`: 8 cameras 0.6 m out, 5 cm above the table top, 320x240, 35 deg."""
    return CaptureConfig(
        radius_m=0.6, ring_heights_m=(0.05,), n_per_ring=8, width=320, height=240, fov_y_deg=35.0
    )


def _high_ring() -> CaptureConfig:
    """`CaptureSetup.high`: 8 cameras 0.3 m out, 0.9 m above the table top, 320x240, 35 deg."""
    return CaptureConfig(
        radius_m=0.3, ring_heights_m=(0.9,), n_per_ring=8, width=320, height=240, fov_y_deg=35.0
    )


@dataclass(frozen=True)
class CaptureSetup:
    """The capture rings (the sim's `CaptureConfig`s: radius around the table centre, height
    above the table top, image size, FoV) and where they look: `aim_height_m` above the
    table-top centre.

    Default, 8 + 8 views: a low ring (0.6 m out, 5 cm above the top: the object's outline
    against the far background, which carves its sides) and a high ring (0.3 m out, 0.9 m up,
    72 deg elevation: tops, and down into cups and bowls). Chosen by the IoU of
    benchmarks/bench_perception.py over rings at 0-1 m heights and 0.25-0.7 m radii.
    """

    low: CaptureConfig = field(default_factory=_low_ring)
    high: CaptureConfig = field(default_factory=_high_ring)
    aim_height_m: float = 0.05
    hide_robot_and_human: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.aim_height_m) and self.aim_height_m >= 0):
            raise InputError(
                f"CaptureSetup.aim_height_m must be a finite height >= 0 (m above the table "
                f"top), got {self.aim_height_m}"
            )

    @property
    def rings(self) -> tuple[CaptureConfig, ...]:
        return (self.low, self.high)


__all__ = [
    "PLANNERS",
    "CaptureConfig",
    "CaptureSetup",
    "DecompositionConfig",
    "GraspExecutionConfig",
    "IkConfig",
    "MotionConfig",
    "PlanningConfig",
    "TakeConfig",
    "WorldConfig",
]
