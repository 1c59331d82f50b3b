"""Execute ranked grasps with the world's robot (`world.robot`, an `ArmRobot`: the Fetch,
or an arm on its pedestal; gripper boxes, finger joints and links, the approach axis from
its description): kinematic checks, then pre-grasp, approach, close,
lift, carry, check.

The candidates are taken in the given order (each method's own ranking, never reordered).
Everything that needs no physics step is decided first (`KinematicPlan`, in chunks of
candidates, in that order), and a rejected candidate is recorded with ``stage="kinematics"``
and skipped without counting as an attempt:

1. **Table (vectorised box test):** the gripper boxes (`robot.gripper`, at the approach
   opening) at the grasp and the pre-grasp pose against the table box, for every candidate
   and every back-off along the approach at once (up to 2.5 cm, the contact staying between
   the pads; Fetch fingers are longer than the Panda's). ``skipped_table`` if none clears.
2. **Object:** at least ``closing_min_points`` samples of the object's collision shape as
   the physics has it (`object_hulls_world`: the convex parts PyBullet built) must lie in
   the closing volume (grown by ``closing_margin_m``), else ``empty``: the fingers would
   close on nothing or graze a thin rim; and, with ``check_fingers`` (off by default), no
   sample may lie within ``finger_clear_margin_m`` of a finger box swept back along the
   approach (a fingertip that lands on the object beside the part to be grasped), else
   ``collision``. The first back-off and opening that passes
   both is used. (How
   deep the fingers meet the object is not a test: in the benchmark, grasps that held and
   grasps that missed or slipped overlap it alike.) A candidate whose usual opening hits the
   table, or runs a finger into the object, at every back-off is tried with width +
   ``open_margin_m`` alone.
3. **IK (batch):** `Fetch.solve_ik_batch` to the pre-grasp (``pregrasp_backoff_m``, or the
   fallback back-offs) and to the grasp seeded there, with per-candidate random restarts
   (streams ``[seed, index]``: a verdict does not depend on the candidates before it).
   ``ik_failed`` with the remaining error.
4. **PyBullet, still no physics:** arm configurations for the pre-grasp and the grasp, tried
   in turn: PyBullet's IK from the current configuration (as every attempt always started),
   then from random starts, then the batch solution (checked by PyBullet's forward
   kinematics); the first whose robot links clear the table at both configurations and the
   object at the pre-grasp (resetJointState + getClosestPoints) is used, else ``collision``.

Then physics (``stage="physics"``, counted against ``max_attempts``): the arm is *reset* to
the pre-grasp configuration (no path planning from the tucked pose), the fingers opened; from
there on everything is simulated: the approach along a straight Cartesian line (IK waypoints,
joint position control at high force); the arm is then held where the approach ended (an
approach stopped 2 cm to ``stop_short_max_m`` short, fingertips on the object, closes there
when the object is between the fingers, else ``missed``; an approach stopped short with a
finger touching the object first backs off ``landing_retract_m``, as a fingertip pressed on
the object is pinned there by its friction while the other finger closes alone); closing
the fingers under force-limited position control (friction anchors on the fingers only once
closed), a lift of ``lift_m`` and a horizontal carry of ``carry_m`` towards the robot, the
fingers squeezing and kept centred from the lift on (`hold_grip`, as in the delivery's motion).
**Success** = after the lift AND after the carry (and a short hold) the object's lowest point
is above the table top + ``off_table_m`` and it touches both fingers (or one finger while
overlapping the closing volume); else ``missed`` (stopped short, closed on nothing) or
``slipped``.

A failed attempt restores the world (``pb.restoreState`` of the state at entry: object at
rest, robot as it was) before the next one. Every candidate looked at is recorded with its
index into the given arrays, an outcome, a reason and its stage; a `ContactHandoverError`
raised while checking or executing one is recorded as outcome ``error``. Widths are clipped
to the gripper's range (a width below zero is a closed gripper). On success the world is
left with the object held.

Side effects on the world (idempotent): finger and object friction (`GraspExecutionConfig`)
and the solver iterations are raised, as a grasp under PyBullet's defaults slips.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from contacthandover.errors import ContactHandoverError, InputError, ObserverStop
from contacthandover.robot.gripper import (
    FetchGripperGeometry,
    points_in_boxes,
    pose_closing_volumes,
    pose_gripper_boxes,
)
from contacthandover.sim import recorded
from contacthandover.sim._pb import body_aabb
from contacthandover.sim.config import GraspExecutionConfig
from contacthandover.transforms import angle_between_rotations, apply, invert, make_T

log = logging.getLogger(__name__)

_DEFAULT_GRASP = GraspExecutionConfig()  # the default of the functions below


@dataclass(frozen=True)
class GraspAttempt:
    """One grasp tried (or skipped): ``index`` into the given arrays, ``outcome`` one of
    success / missed / slipped (physics) or skipped_table / empty / collision / ik_failed /
    invalid (decided before any physics step: ``stage`` "kinematics"), error (a raised
    `ContactHandoverError`, recorded with its message) or stopped (the observer's
    `ObserverStop`), a reason."""

    index: int
    outcome: str
    reason: str
    seconds: float
    ik_position_error_m: float | None = None
    ik_angle_error_rad: float | None = None
    finger_opening_m: float | None = None
    depth_shift_m: float = 0.0  # how far the grasp was backed off to clear table and object
    stage: str = "physics"  # "kinematics": decided before any physics step (not an attempt)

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


APPROACH_X = (0, 1.0)  # the Fetch's approach: gripper_link +x (`ArmRobot.approach_column`)


def _approach(T: np.ndarray, column: tuple[int, float]) -> np.ndarray:
    """(..., 3) the approach direction of ee poses (..., 4, 4): sign * rotation column."""
    k, sign = column
    return T[..., :3, k] if sign > 0 else -T[..., :3, k]


def pregrasp_pose(
    T_world_gripper: np.ndarray, backoff_m: float, approach: tuple[int, float] = APPROACH_X
) -> np.ndarray:
    """The grasp pose moved back by `backoff_m` against its approach axis (`approach`: the
    ee frame's (column, sign), the Fetch's gripper_link +x by default)."""
    T = np.array(T_world_gripper, dtype=float)
    T[:3, 3] -= backoff_m * _approach(T, approach)
    return T


def top_down_grasp(
    world, depth_m: float = 0.02, clearance_m: float = 0.012
) -> tuple[np.ndarray, float]:
    """A hand-made top-down grasp of the world's object by the world's robot:
    ``(T_world_gripper (4, 4) of its ee link, width_m)``.

    Approach straight down (the gripper's approach axis = world -z), closing across the
    footprint's narrow principal axis through the object's centre of mass; the pads' centre
    `depth_m` below the object's top there, but the fingertips at least `clearance_m` above
    the table. The width is the object's extent along the closing axis within 3 cm of the
    grasp point."""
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
    robot = world.robot
    g = robot.gripper_geometry
    ka, sa = robot.approach_column
    tip_x = max(
        f.origin_m[ka] * sa + f.box_link.T_frame_box[ka, 3] * sa + f.box_link.half_extents_m[ka]
        for f in g.fingers
    )
    z = max(top - depth_m, world.table_top_height_m + clearance_m + tip_x)
    y_axis = np.array([minor[0], minor[1], 0.0])
    y_axis /= np.linalg.norm(y_axis)
    x_axis = np.array([0.0, 0.0, -1.0])
    kc = int(np.argmax(np.abs(g.closing_axis)))
    cols = [None, None, None]
    cols[ka], cols[kc] = sa * x_axis, np.sign(g.closing_axis[kc]) * y_axis
    kt = 3 - ka - kc
    cols[kt] = np.cross(cols[(kt + 1) % 3], cols[(kt + 2) % 3])
    R = np.stack(cols, axis=1)
    return make_T(R, [centre_xy[0], centre_xy[1], z]), width


# ----------------------------------------------------------------------------- kinematics
def boxes_overlap_aabb(
    centre: np.ndarray,
    R: np.ndarray,
    half: np.ndarray,
    centre_b: np.ndarray,
    half_b: np.ndarray,
    margin_m: float = 0.0,
) -> np.ndarray:
    """(...,) bool: which oriented boxes (centres (..., 3), axes as columns (..., 3, 3), half
    extents (..., 3)) come closer than `margin_m` to the axis-aligned box (`centre_b` (3,),
    `half_b` (3,)): the separating-axis test of `obb_overlap`, vectorised over the boxes."""
    eye = np.eye(3)
    rows = np.swapaxes(R, -1, -2)  # (..., 3, 3): the box axes as rows
    cross = np.cross(rows[..., :, None, :], eye).reshape(*R.shape[:-2], 9, 3)
    norm = np.linalg.norm(cross, axis=-1, keepdims=True)
    cross = np.where(norm > 1e-9, cross / np.maximum(norm, 1e-12), 0.0)  # parallel: no axis
    axes = np.concatenate([rows, np.broadcast_to(eye, rows.shape), cross], axis=-2)
    ra = np.abs(axes @ R) @ (half + margin_m)[..., None]
    rb = np.abs(axes) @ np.asarray(half_b, float)
    d = np.abs(axes @ (np.asarray(centre_b, float) - centre)[..., None])
    return ~(d[..., 0] > ra[..., 0] + rb).any(-1)


def _table_box(world) -> tuple[np.ndarray, np.ndarray]:
    cfg = world.config
    half = np.array([cfg.table_size_m[0] / 2, cfg.table_size_m[1] / 2, cfg.table_top_height_m / 2])
    return np.array([*cfg.table_centre_xy, cfg.table_top_height_m / 2]), half


def gripper_hits_table(
    world,
    T_world_gripper: np.ndarray,
    width_m: float | np.ndarray,
    margin_m: float,
    geometry: FetchGripperGeometry | None = None,
) -> bool | np.ndarray:
    """Palm or finger box (opened to `width_m`) at the pose within `margin_m` of the table;
    for poses (M, 4, 4) and widths (M,) an (M,) bool array."""
    T = np.asarray(T_world_gripper, float)
    single = T.ndim == 2
    T = T.reshape(-1, 4, 4)
    w = np.broadcast_to(np.asarray(width_m, float), (T.shape[0],))
    boxes = pose_gripper_boxes(T, w, geometry)
    hit = boxes_overlap_aabb(
        boxes.centre_world, boxes.R_world_box, boxes.half_extents_m, *_table_box(world), margin_m
    ).any(-1)
    return bool(hit[0]) if single else hit


def backoff_shifts(config: GraspExecutionConfig) -> np.ndarray:
    """(S,) m: the back-offs along the approach tried to clear the table, 0 first, in steps
    of ``table_backoff_step_m`` up to ``table_backoff_max_m``."""
    n = int(round(config.table_backoff_max_m / config.table_backoff_step_m))
    return np.arange(n + 1) * config.table_backoff_step_m


def table_backoffs(
    world, T_all: np.ndarray, open_w: np.ndarray, config: GraspExecutionConfig, geometry
) -> tuple[np.ndarray, np.ndarray]:
    """For M grasps (M, 4, 4) opened to `open_w` (M,): the back-offs along the approach that
    clear the table (``shifts`` (S,) m from 0 to ``table_backoff_max_m``) and an (M, S, 1 + F)
    bool: the grasp and its pre-grasp clear the table at shift s (column 0), and the
    fallback pre-grasps of ``pregrasp_fallback_backoffs_m`` clear it too (columns 1..F)."""
    shifts = backoff_shifts(config)
    backoffs = (0.0, config.pregrasp_backoff_m, *config.pregrasp_fallback_backoffs_m)
    M, S, B = len(T_all), len(shifts), len(backoffs)
    T = np.repeat(np.asarray(T_all, float)[:, None, None], S, 1).repeat(B, 2)  # (M, S, B, 4, 4)
    back = shifts[None, :, None] + np.asarray(backoffs)[None, None, :]
    T[..., :3, 3] -= back[..., None] * _approach(T, world.robot.approach_column)
    w = np.repeat(np.asarray(open_w, float), S * B)
    hits = gripper_hits_table(world, T.reshape(-1, 4, 4), w, config.table_margin_m, geometry)
    hits = hits.reshape(M, S, B)
    clear = np.concatenate([~(hits[..., :1] | hits[..., 1:2]), ~hits[..., 2:]], axis=-1)
    return shifts, clear


def _triangle_samples(tri: np.ndarray, spacing_m: float) -> np.ndarray:
    """About two points per `spacing_m` squared of the triangles (F, 3, 3) (a deterministic
    low-discrepancy sequence per triangle) plus their corners and edges every `spacing_m`."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    n = np.ceil(2.0 * area / spacing_m**2).astype(int)
    face = np.repeat(np.arange(len(tri)), n)
    k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)  # index within its face
    u = (0.5 + k * 0.7548776662466927) % 1.0  # the R2 sequence
    v = (0.5 + k * 0.5698402909980532) % 1.0
    r = np.sqrt(u)
    w = np.stack([1 - r, r * (1 - v), r * v], 1)
    out = [np.einsum("pj,pjd->pd", w, tri[face])]
    for e0, e1 in ((a, b), (b, c), (c, a)):
        m = np.ceil(np.linalg.norm(e1 - e0, axis=1) / spacing_m).astype(int) + 1
        t = np.arange(m.sum()) - np.repeat(np.cumsum(m) - m, m)
        t = t / np.repeat(np.maximum(m - 1, 1), m)
        i = np.repeat(np.arange(len(tri)), m)
        out.append(e0[i] + t[:, None] * (e1[i] - e0[i]))
    return np.concatenate(out)


def object_hulls_world(world) -> list[np.ndarray]:
    """The convex parts of the object's collision shape, each (V, 3) world metres, read from
    what the physics loaded: the cached convex decomposition of a ContactDB object (one hull
    per OBJ group, as PyBullet builds its compound), the groups of a URDF's collision mesh
    file (YCB: ``collision_vhacd.obj``) scaled and placed by PyBullet's shape data, and the
    corners of box parts. (PyBullet's ``getMeshData`` returns one child of a compound only.)"""
    import itertools

    from contacthandover.transforms import T_from_pos_quat_xyzw

    c, obj = world.client, world.obj
    shapes = pb.getCollisionShapeData(obj.body, -1, physicsClientId=c)
    T_world_inertial = T_from_pos_quat_xyzw(
        *pb.getBasePositionAndOrientation(obj.body, physicsClientId=c)
    )
    deco = _own_decomposition(world, shapes)
    if deco is not None:
        return [apply(world.T_world_obj(), v) for v in deco.hulls]
    hulls = []
    for shape in shapes:
        T_world_shape = T_world_inertial @ T_from_pos_quat_xyzw(shape[5], shape[6])
        if shape[2] == pb.GEOM_BOX:
            half = 0.5 * np.asarray(shape[3], float)
            parts = [np.array(list(itertools.product(*[(-h, h) for h in half])))]
        elif shape[2] == pb.GEOM_MESH and shape[4] not in (b"", b"unknown_file"):
            parts = [v * np.asarray(shape[3], float) for v in _mesh_groups(shape[4].decode())]
        else:
            continue  # spheres, cylinders, in-memory meshes: no object here has them
        hulls.extend(apply(T_world_shape, v) for v in parts if len(v) >= 4)
    return hulls


def _own_decomposition(world, shapes):
    """The object's cached convex decomposition when its body was built from it (one
    compound child per hull), else None."""
    from contacthandover.sim.objects import convex_decomposition

    if world.obj.asset.source == "ycb" or world.obj.asset.mesh_path is None:
        return None
    deco = convex_decomposition(world.obj.asset.mesh_path, world.config.decomposition)
    return deco if len(shapes) == len(deco.hulls) else None


def _mesh_groups(path: str) -> list[np.ndarray]:
    """The vertices (V, 3) of each ``o``/``g`` group of an OBJ file (PyBullet makes one
    convex hull of each; the vertices listed after a group's line are its own), or of the
    whole mesh for other formats."""
    if not path.lower().endswith(".obj"):
        import trimesh

        return [np.asarray(trimesh.load(path, force="mesh").vertices, float)]
    groups: list[list[list[float]]] = [[]]
    with open(path) as f:
        for line in f:
            if line.startswith(("o ", "g ")) and groups[-1]:
                groups.append([])
            elif line.startswith("v "):
                groups[-1].append([float(x) for x in line.split()[1:4]])
    return [np.asarray(g, float) for g in groups if g]


def object_solid_points(world, spacing_m: float) -> np.ndarray | None:
    """(N, 3) world points of the object's collision shape (`object_hulls_world`): each
    hull's surface on grids about `spacing_m` apart, its interior on a grid of 3 x
    `spacing_m` (a gripper box inside the object holds some). None when the shape has no
    part these checks can read (the object checks are then skipped)."""
    from scipy.spatial import ConvexHull, QhullError

    pts = []
    for v in object_hulls_world(world):
        try:
            hull = ConvexHull(v)
        except QhullError:  # flat part: its vertices only
            pts.append(v)
            continue
        coarse = 3.0 * spacing_m
        lo_hi = zip(v.min(0), v.max(0), strict=True)
        axes = [np.arange(lo + coarse / 2, hi, coarse) for lo, hi in lo_hi]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        inside = (grid @ hull.equations[:, :3].T + hull.equations[:, 3] <= 1e-9).all(1)
        pts.extend([grid[inside], _triangle_samples(v[hull.simplices], spacing_m)])
    return np.concatenate(pts) if pts else None


def points_between_fingers(
    points_world: np.ndarray,
    T_world_gripper: np.ndarray,
    open_w: np.ndarray,
    margin_m: float,
    geometry: FetchGripperGeometry,
) -> np.ndarray:
    """(K,) int: how many of the object's points (N, 3, `object_solid_points`) lie in the
    closing volume of each of K grasp poses (K, 4, 4) opened to `open_w` (K,), the volume
    grown by `margin_m` on every side (contact margins, finger meshes a little outside
    their boxes); 0: the fingers would close on nothing. One product per pose: the points go
    into its gripper_link frame, where the volume is axis-aligned."""
    T = np.asarray(T_world_gripper, float).reshape(-1, 4, 4)
    out = np.zeros(len(T), int)
    for k in range(len(T)):
        box = geometry.closing_box_in_gripper(float(open_w[k]))
        centre = box.T_frame_box[:3, 3]
        half = np.abs(box.T_frame_box[:3, :3]) @ box.half_extents_m + margin_m
        local = (points_world - T[k, :3, 3]) @ T[k, :3, :3]
        out[k] = int((np.abs(local - centre) <= half).all(1).sum())
    return out


def points_in_fingers(
    points_world: np.ndarray,
    T_world_gripper: np.ndarray,
    open_w: np.ndarray,
    sweep_m: float,
    margin_m: float,
    geometry: FetchGripperGeometry,
) -> np.ndarray:
    """(K,) int: how many of the object's points (N, 3) lie within `margin_m` of a finger box
    of each of K grasp poses (K, 4, 4) opened to `open_w` (K,), each box swept back along
    the approach by `sweep_m` (the straight approach from the pre-grasp): > 0, a finger
    runs into the object (or passes closer than the margin) instead of beside it."""
    from contacthandover.kernels import points_in_boxes

    T = np.asarray(T_world_gripper, float).reshape(-1, 4, 4)
    a = geometry.approach_axis
    centres, rotations, halves = [], [], []
    for k in range(len(T)):  # each finger box swept back along the approach, in the world
        Rg, tg = T[k, :3, :3], T[k, :3, 3]
        for box in geometry.boxes_in_gripper(float(open_w[k]))[1:]:
            R, c = box.T_frame_box[:3, :3], box.T_frame_box[:3, 3]
            along = np.abs(R.T @ a)  # the approach axis in the box frame
            halves.append(box.half_extents_m + margin_m + 0.5 * sweep_m * along)
            centres.append(tg + Rg @ (c - 0.5 * sweep_m * a))
            rotations.append(Rg @ R)
    if not len(T):
        return np.zeros(0, int)
    shape = (len(T), len(centres) // len(T))
    return points_in_boxes(
        np.ascontiguousarray(np.asarray(points_world, dtype=np.float64).reshape(-1, 3)),
        np.asarray(centres, float).reshape(*shape, 3),
        np.asarray(rotations, float).reshape(*shape, 3, 3),
        np.asarray(halves, float).reshape(*shape, 3),
    ).astype(int)


@dataclass(frozen=True)
class KinematicCheck:
    """The pre-physics verdict on one candidate. ``outcome`` "" when it can be executed,
    else why not (invalid / skipped_table / empty / ik_failed / collision) with ``reason``.
    For an executable one: ``T`` (4x4, world) the grasp backed off by ``shift_m`` along its
    approach (clear of the table), ``T_pre`` the pre-grasp used, ``open_w``
    the approach opening (m), ``q_pre`` and ``q_grasp`` (8,) the batch IK configurations
    (the straight approach between them followed) and their worst ``ik_error`` (m, rad)."""

    outcome: str
    reason: str = ""
    shift_m: float = 0.0
    open_w: float = 0.0
    T: np.ndarray | None = None
    T_pre: np.ndarray | None = None
    q_pre: np.ndarray | None = None
    q_grasp: np.ndarray | None = None
    ik_error: tuple[float, float] | None = None


class KinematicPlan:
    """The checks that need no physics step, for M candidates (``T_all`` (M, 4, 4) world,
    widths (M,) m), in the order `check` is asked, evaluated in chunks: the table (every
    candidate at once, vectorised box test, with the back-off along the approach), the
    object (some of its collision shape between the fingers), then the arm: batch IK
    (`Fetch.solve_ik_batch`) to the pre-grasp, then to the grasp seeded there. Every
    candidate draws its IK restarts from its own stream (``[seed, index]``), so a verdict
    does not depend on which candidates were checked before it. The table test runs for
    `candidates` (indices; default all) at once, for any other candidate when it is checked
    (each candidate's test is its own: the verdicts do not depend on the set)."""

    def __init__(
        self,
        world,
        T_all,
        widths_m,
        config: GraspExecutionConfig,
        geometry,
        seed: int,
        candidates: Sequence[int] | None = None,
    ):
        self.world, self.config, self.geometry, self.seed = world, config, geometry, int(seed)
        self.approach = world.robot.approach_column
        self.finite = np.isfinite(T_all).all((1, 2)) & np.isfinite(widths_m)
        self.T_all = np.where(self.finite[:, None, None], T_all, np.eye(4))
        w = np.where(self.finite, widths_m, 0.0)
        # the approach openings tried, in turn: the usual one, then the width + margin alone
        self.openings = np.clip(
            np.stack([np.maximum(w + config.open_margin_m, config.min_open_m), w], 1)
            + np.array([0.0, config.open_margin_m]),
            0.0,
            geometry.max_width_m,
        )
        M, F = len(self.T_all), len(config.pregrasp_fallback_backoffs_m)
        self.shifts = backoff_shifts(config)
        self.clear = np.zeros((M, self.openings.shape[1], len(self.shifts), 1 + F), bool)
        self._tabled = np.zeros(M, bool)
        self._table(range(M) if candidates is None else candidates)
        spacing = config.object_spacing_m
        self.points = object_solid_points(world, spacing) if config.check_object else None
        self.results: dict[int, KinematicCheck] = {}

    def _table(self, rows) -> None:
        """The table test (`table_backoffs`, both openings) for the `rows` not yet tested."""
        rows = np.unique(np.asarray(list(rows), int))
        rows = rows[~self._tabled[rows]]
        if not len(rows):
            return
        for o in range(self.openings.shape[1]):
            self.clear[rows, o] = table_backoffs(
                self.world, self.T_all[rows], self.openings[rows, o], self.config, self.geometry
            )[1]
        self._tabled[rows] = True

    def check(self, index: int, upcoming: Sequence[int]) -> KinematicCheck:
        """The verdict on candidate `index`; evaluates it with the next unchecked ones of
        `upcoming` (the rest of the order) as one chunk."""
        if index not in self.results:
            batch = [index] + [i for i in upcoming if i not in self.results and i != index]
            self._evaluate(batch[: max(1, self.config.check_chunk)])
        return self.results[index]

    def _options(self, i: int) -> list[tuple[int, int]]:
        """Candidate `i`'s (shift, opening) indices that clear the table, in the order tried:
        every back-off with the usual opening (smallest first: the choice the executor always
        made), then with the narrow one."""
        o_idx, s_idx = np.nonzero(self.clear[i, :, :, 0])  # (openings, shifts), row-major
        return list(zip(s_idx.tolist(), o_idx.tolist(), strict=True))

    def _evaluate(self, batch: list[int]) -> None:
        cfg = self.config
        self._table(batch)
        todo = []
        for i in batch:
            if not self.finite[i]:
                self.results[i] = KinematicCheck("invalid", "pose or width is not finite")
            elif not self._options(i):
                where = "grasp" if _grasp_hits(self, i) else "pre-grasp"
                self.results[i] = KinematicCheck(
                    "skipped_table",
                    f"gripper boxes hit the table at the {where} pose "
                    f"(also when backed off by up to {cfg.table_backoff_max_m * 100:.1f} cm)",
                )
            else:
                todo.append(i)
        chosen = self._object_options(todo)
        ready = [i for i in todo if i not in self.results]
        if ready:
            self._arm(ready, chosen)

    def _object_options(self, todo: list[int]) -> dict[int, tuple[int, int]]:
        """Per candidate the first (shift, opening) of `_options` with some of the object's
        collision shape between the fingers and none in the fingers' sweep
        (`points_in_fingers`; tried in turn, the candidates of a round at once); records the
        candidates that have none as ``empty``, or ``collision`` where the object lies
        between the fingers but a finger runs into it at every option."""
        cfg = self.config
        options = {i: self._options(i) for i in todo}
        if self.points is None:
            return {i: v[0] for i, v in options.items()}
        out: dict[int, tuple[int, int]] = {}
        blocked: dict[int, int] = {}  # held between the fingers, but a finger in the object
        for r in range(max((len(v) for v in options.values()), default=0)):
            live = [i for i in todo if i not in out and r < len(options[i])]
            if not live:
                break
            idx = np.array(live)
            s_idx = np.array([options[i][r][0] for i in live])
            o_idx = np.array([options[i][r][1] for i in live])
            T = pregrasp_pose_batch(self.T_all[idx], self.shifts[s_idx], self.approach)
            between = points_between_fingers(
                self.points, T, self.openings[idx, o_idx], cfg.closing_margin_m, self.geometry
            )
            held = between >= cfg.closing_min_points
            in_fingers = np.zeros(len(live), int)
            if cfg.check_fingers and held.any():
                in_fingers[held] = points_in_fingers(
                    self.points,
                    T[held],
                    self.openings[idx[held], o_idx[held]],
                    self._sweep_m(),
                    cfg.finger_clear_margin_m,
                    self.geometry,
                )
            for k, i in enumerate(live):
                if held[k] and in_fingers[k] == 0:
                    out[i] = options[i][r]
                elif held[k]:
                    blocked[i] = max(blocked.get(i, 0), int(in_fingers[k]))
        for i in todo:
            if i in out:
                continue
            if i in blocked:
                self.results[i] = KinematicCheck(
                    "collision",
                    "a finger runs into the object on the approach at every back-off and "
                    f"opening that has the object between the fingers (up to {blocked[i]} "
                    f"points of its collision shape within "
                    f"{cfg.finger_clear_margin_m * 1000:.0f} mm of a finger box)",
                )
            else:
                self.results[i] = KinematicCheck(
                    "empty",
                    f"fewer than {cfg.closing_min_points} points of the object's collision "
                    f"shape lie between the fingers (within {cfg.closing_margin_m * 1000:.0f} "
                    "mm) at any back-off and opening",
                )
        return out

    def _sweep_m(self) -> float:
        """How far the fingers travel on the approach: the shortest pre-grasp back-off."""
        cfg = self.config
        return float(min((cfg.pregrasp_backoff_m, *cfg.pregrasp_fallback_backoffs_m)))

    def _arm(self, ready: list[int], chosen: dict[int, tuple[int, int]]) -> None:
        """Batch IK to the pre-grasps (the fallback back-offs where the first is out of
        reach), then to the grasps seeded there; records every verdict."""
        cfg, fetch, ap = self.config, self.world.robot, self.approach
        idx = np.array(ready)
        s_idx = np.array([chosen[i][0] for i in ready])
        o_idx = np.array([chosen[i][1] for i in ready])
        sh = self.shifts[s_idx]
        T = pregrasp_pose_batch(self.T_all[idx], sh, ap)
        starts = np.stack(
            [
                np.random.default_rng([self.seed, int(i)]).uniform(
                    fetch.lower, fetch.upper, size=(cfg.batch_ik_restarts, len(fetch.lower))
                )
                for i in ready
            ]
        )
        backoff = np.full(len(idx), cfg.pregrasp_backoff_m)
        pre = fetch.solve_ik_batch(pregrasp_pose_batch(T, backoff, ap), starts, cfg.ik)
        for k, b in enumerate(cfg.pregrasp_fallback_backoffs_m, start=1):
            retry = ~pre.success & self.clear[idx, o_idx, s_idx, k]
            if not retry.any():
                continue
            alt = fetch.solve_ik_batch(
                pregrasp_pose_batch(T[retry], np.full(retry.sum(), b), ap), starts[retry], cfg.ik
            )
            pre = _merge(pre, alt, retry)
            backoff[retry] = np.where(alt.success, b, backoff[retry])
        # the grasp seeded at the pre-grasp solution (and a few restarts, as PyBullet's
        # IK of an attempt always had): the approach servo starts there
        grasp = fetch.solve_ik_batch(T, starts[:, :4], cfg.ik, q_start=pre.joint_positions)
        for k, i in enumerate(ready):
            err = (
                float(max(pre.position_error_m[k], grasp.position_error_m[k])),
                float(max(pre.angle_error_rad[k], grasp.angle_error_rad[k])),
            )
            opening = float(self.openings[i, o_idx[k]])
            if not (pre.success[k] and grasp.success[k]):
                bad = pre if not pre.success[k] else grasp
                name = "pre-grasp" if not pre.success[k] else "grasp"
                why = _ik_reason(name, bad.position_error_m[k], bad.angle_error_rad[k])
                self.results[i] = KinematicCheck(
                    "ik_failed", why, float(sh[k]), opening, ik_error=err
                )
                continue
            self.results[i] = KinematicCheck(
                "",
                "",
                float(sh[k]),
                opening,
                T[k],
                pregrasp_pose(T[k], float(backoff[k]), ap),
                pre.joint_positions[k],
                grasp.joint_positions[k],
                err,
            )


def _grasp_hits(plan: KinematicPlan, i: int) -> bool:
    """Whether candidate `i`'s gripper (usual opening) hits the table at the unshifted grasp
    pose itself."""
    T, w = plan.T_all[i], plan.openings[i, 0]
    return bool(gripper_hits_table(plan.world, T, w, plan.config.table_margin_m, plan.geometry))


def _merge(a, b, rows: np.ndarray):
    """`a` (BatchIkResult) with the results of `b` (solved for the rows where `rows` is
    True) taken where `b` succeeded."""
    from contacthandover.sim.arm_robot import BatchIkResult

    at = np.nonzero(rows)[0][b.success]
    fields = []
    for x, y in zip(
        (a.joint_positions, a.position_error_m, a.angle_error_rad, a.success),
        (b.joint_positions, b.position_error_m, b.angle_error_rad, b.success),
        strict=True,
    ):
        x = np.array(x, copy=True)
        x[at] = y[b.success]
        fields.append(x)
    return BatchIkResult(*fields)


def _ik_reason(name: str, e_pos: float, e_ang: float) -> str:
    return (
        f"no IK solution for the {name} pose (error {e_pos * 100:.1f} cm, "
        f"{np.rad2deg(e_ang):.0f} deg)"
    )


def pregrasp_pose_batch(
    T_world_gripper: np.ndarray, backoff_m: np.ndarray, approach: tuple[int, float] = APPROACH_X
) -> np.ndarray:
    """`pregrasp_pose` for poses (K, 4, 4) and back-offs (K,) m."""
    T = np.array(T_world_gripper, dtype=float)
    T[:, :3, 3] -= np.asarray(backoff_m, float)[:, None] * _approach(T, approach)
    return T


def first_executable(
    world,
    T_world_gripper: np.ndarray,
    widths_m: np.ndarray,
    order: Sequence[int],
    config: GraspExecutionConfig = _DEFAULT_GRASP,
) -> int | None:
    """The first candidate of `order` (indices into the (M, 4, 4) robot ee poses and
    (M,) widths) that the kinematic checks of `KinematicPlan` pass, from the robot's current
    state, or None; no physics step, the world is not changed."""
    T_all, w_all, order = _grasp_arrays(world, T_world_gripper, widths_m, order)
    plan = KinematicPlan(world, T_all, w_all, config, world.robot.gripper_geometry, seed=0)
    for k, i in enumerate(order):
        if plan.check(i, order[k + 1 :]).outcome == "":
            return i
    return None


# ----------------------------------------------------------------------------- physics
def _finger_anchors(world, on: bool) -> None:
    """Friction anchors of the finger links: off while the fingers close (an anchored contact
    pins a finger where it first touches, so a finger landing on an edge stops there with
    1-3 N instead of squeezing with the grip force: teapot handle and spout grasps, issue
    28), on once the grip is made (the squeezed contacts then do not creep under the load)."""
    fetch = world.robot
    for link in fetch.links_named(fetch.description.gripper.finger_links):
        recorded.changeDynamics(
            fetch.body, link, frictionAnchor=int(on), physicsClientId=world.client
        )


def _prepare_dynamics(world, config: GraspExecutionConfig) -> list[int]:
    c, fetch = world.client, world.robot
    fingers = fetch.links_named(fetch.description.gripper.finger_links)
    for link in fingers:
        recorded.changeDynamics(
            fetch.body,
            link,
            lateralFriction=config.finger_lateral_friction,
            spinningFriction=config.finger_spinning_friction,
            frictionAnchor=0,  # `_finger_anchors`: on only once the grip is made
            physicsClientId=c,
        )
    recorded.changeDynamics(
        world.obj.body,
        -1,
        lateralFriction=config.object_lateral_friction,
        spinningFriction=config.object_spinning_friction,
        physicsClientId=c,
    )
    recorded.setPhysicsEngineParameter(
        numSolverIterations=config.solver_iterations, physicsClientId=c
    )
    return fingers


def command_arm(fetch, q_ik: np.ndarray, force_n: float) -> None:
    """Position-control the robot's IK joints (the Fetch's torso + arm) towards `q_ik` (J,)
    with `force_n` each."""
    idx = [fetch.joint_index[n] for n in fetch.arm_joints]
    recorded.setJointMotorControlArray(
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
    Returns the worst waypoint IK position error (m). Fingers commanded closed (`grip_m`
    0) hold the object: `hold_steps` with `grip_force_n` and the config's centring."""
    fetch = world.robot
    holding = grip_m <= 0.0
    hold = dataclasses.replace(config, grip_force_n=grip_force_n)
    q = fetch.joint_positions(fetch.arm_joints)
    worst = 0.0
    for T in targets:
        res = fetch.solve_ik(T, rng, config.waypoint_ik, q_start=q)
        q = res.joint_positions
        worst = max(worst, res.position_error_m)
        command_arm(fetch, q, config.arm_force_n)
        if holding:
            hold_steps(world, config.steps_per_waypoint, hold)
        else:
            fetch.command_fingers(grip_m, grip_force_n)
            world.step(config.steps_per_waypoint)
    if holding:
        hold_steps(world, config.settle_steps, hold)
    else:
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
    c, fetch, obj = world.client, world.robot, world.obj
    lo, _ = body_aabb(obj.body, c)
    off = bool(lo[2] > world.table_top_height_m + config.off_table_m)
    pb.performCollisionDetection(physicsClientId=c)
    touching, near_points = [], []
    for link in fetch.links_named(fetch.description.gripper.finger_links):
        pts = pb.getClosestPoints(fetch.body, obj.body, 0.05, linkIndexA=link, physicsClientId=c)
        touching.append(any(q[8] <= config.contact_distance_m for q in pts))
        near_points.extend(q[6] for q in pts)  # closest points on the object
    between = all(touching)
    if not between and any(touching) and near_points:
        # one finger touches: still between the fingers if the object's points closest to
        # the fingers lie in the closing volume
        # the measured opening: under contact a closed finger sits a hair past its limit
        w = max(0.0, fetch.gripper_opening_m() if width_m is None else width_m)
        box = pose_closing_volumes(
            fetch.T_world_gripper()[None], np.array([w]), fetch.gripper_geometry
        )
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
    """Try the grasps ``T_world_gripper`` (M, 4, 4, the robot's ee link in world) with opening
    ``widths_m`` (M,) metres in `order` (indices, default 0..M-1) until one succeeds or
    ``max_attempts`` (argument, else ``config.max_attempts``) have been executed with
    physics. Candidates the kinematic checks reject are recorded and skipped without
    counting. Never raises for unreachable or colliding grasps: see the module docstring.
    `observer` (optional) is called as ``observer(phase, index)`` at "pregrasp",
    "approached", "closed", "lifted" and "carried" (e.g. to render pictures)."""
    t0 = time.perf_counter()
    rng = rng if rng is not None else np.random.default_rng(0)
    limit = int(config.max_attempts if max_attempts is None else max_attempts)
    T_all, w_all, order = _grasp_arrays(world, T_world_gripper, widths_m, order)
    fetch, c = world.robot, world.client
    _prepare_dynamics(world, config)
    geometry = fetch.gripper_geometry
    attempts: list[GraspAttempt] = []
    timings = {"checks": 0.0, "ik": 0.0, "physics": 0.0}
    seed = int(rng.integers(2**63))  # one draw: each candidate then has its own stream
    plan = KinematicPlan(world, T_all, w_all, config, geometry, seed, candidates=order)
    timings["checks"] += time.perf_counter() - t0
    state = pb.saveState(physicsClientId=c)
    robot_state = fetch.save()
    tried = 0
    try:
        for pos, index in enumerate(order):
            if tried >= limit:
                break
            ta = time.perf_counter()
            try:
                check = _check_grasp(world, plan, index, order[pos + 1 :], config, seed, timings)
            except ContactHandoverError as exc:  # recorded in the attempt log, not lost
                check = KinematicCheck("error", f"{type(exc).__name__}: {exc}")
            if check.outcome:
                fetch.restore(robot_state)
                attempts.append(_attempt(index, check, ta, stage="kinematics"))
                continue
            tried += 1
            t1 = time.perf_counter()
            observe = (lambda phase, i=index: observer(phase, i)) if observer else None
            try:
                outcome, reason, opening = _execute_one(
                    world, check.T, check.T_pre, check.q_pre, check.open_w, config, rng, observe
                )
            except ObserverStop as exc:  # the caller's observer ended the attempt on purpose
                outcome, reason, opening = "stopped", str(exc), None
            except ContactHandoverError as exc:
                outcome, reason, opening = "error", f"{type(exc).__name__}: {exc}", None
            timings["physics"] += time.perf_counter() - t1
            attempts.append(
                _attempt(index, check, ta, outcome=outcome, reason=reason, opening=opening)
            )
            if outcome == "success":
                T_wg, T_wo = fetch.T_world_gripper(), world.T_world_obj()
                timings["total"] = time.perf_counter() - t0
                return GraspExecution(
                    True, index, tuple(attempts), invert(T_wo) @ T_wg, T_wg, T_wo, None, timings
                )
            if outcome != "stopped":
                log.info("grasp %d: %s (%s)", index, outcome, reason)
            pb.restoreState(state, physicsClientId=c)
            fetch.hold_position()
    finally:
        pb.removeState(state, physicsClientId=c)
    # nothing worked: leave the world as it was at entry
    fetch.restore(robot_state)
    fetch.hold_position()
    timings["total"] = time.perf_counter() - t0
    failure = failure_summary(order, attempts)
    return GraspExecution(False, None, tuple(attempts), None, None, None, failure, timings)


def _attempt(index, check, t_start, stage="physics", outcome=None, reason=None, opening=None):
    """The `GraspAttempt` of candidate `index` from its checks (and physics outcome)."""
    err = check.ik_error or (None, None)
    return GraspAttempt(
        index,
        check.outcome if outcome is None else outcome,
        check.reason if reason is None else reason,
        time.perf_counter() - t_start,
        ik_position_error_m=err[0],
        ik_angle_error_rad=err[1],
        finger_opening_m=opening,
        depth_shift_m=check.shift_m,
        stage=stage,
    )


def _grasp_arrays(
    world, T_world_gripper: np.ndarray, widths_m: np.ndarray, order: Sequence[int] | None
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """The checked inputs of `execute_ranked_grasps`: poses (M, 4, 4), widths (M,) metres
    (finite ones clipped to the gripper's range [0, max opening], as Contact-GraspNet clips
    its own) and the order (indices into them; default 0..M-1). Raises `InputError` for
    mismatched arrays, an index out of range or a world without an object."""
    T_all = np.asarray(T_world_gripper, dtype=float).reshape(-1, 4, 4)
    w_all = np.asarray(widths_m, dtype=float).reshape(-1)
    if T_all.shape[0] != w_all.shape[0]:
        raise InputError(f"{T_all.shape[0]} grasp poses but {w_all.shape[0]} widths")
    order = list(range(len(w_all))) if order is None else [int(i) for i in order]
    if any(i < 0 or i >= len(w_all) for i in order):
        raise InputError(f"grasp order indexes outside 0..{len(w_all) - 1}")
    if world.obj is None:
        raise InputError("the world has no object to grasp; build it with an object name")
    with np.errstate(invalid="ignore"):
        w_all = np.where(
            np.isfinite(w_all), np.clip(w_all, 0.0, world.robot.gripper_geometry.max_width_m), w_all
        )
    return T_all, w_all, order


def _check_grasp(world, plan, index, upcoming, config, seed, timings) -> KinematicCheck:
    """Everything about candidate `index` that needs no physics step: the plan's verdict
    (table, object, batch IK), then the arm configurations (`_ik_solutions`, the first one
    whose robot links clear the table at both and the object at the pre-grasp). Adds to
    ``timings``; leaves the robot at the pre-grasp configuration of an executable one."""
    t1 = time.perf_counter()
    check = plan.check(index, upcoming)
    timings["checks"] += time.perf_counter() - t1
    if check.outcome:
        return check
    rng = np.random.default_rng([seed, index, 1])
    tol = (config.ik.tol_position_m, config.ik.tol_angle_rad)
    why, worst = "", check.ik_error
    for q_pre, q_grasp, err in _ik_solutions(world, check, config, rng, timings):
        if err[0] >= tol[0] or err[1] >= tol[1]:
            worst = err
            continue
        t1 = time.perf_counter()
        why = _configuration_collisions(world, q_pre, q_grasp, check.open_w, plan.geometry)
        timings["checks"] += time.perf_counter() - t1
        if not why:
            return dataclasses.replace(check, q_pre=q_pre, q_grasp=q_grasp, ik_error=err)
    if why:
        return dataclasses.replace(check, outcome="collision", reason=why)
    return dataclasses.replace(
        check, outcome="ik_failed", reason=_ik_reason("grasp", *worst) + " (PyBullet FK)"
    )


def _ik_solutions(world, check: KinematicCheck, config, rng, timings):
    """Arm configurations for the pre-grasp and the grasp of an executable `check`, in the
    order tried: PyBullet's IK from the current configuration (as every attempt always
    started, then seeded there for the grasp), the same from random configurations, then the
    batch solution; each as (q_pre, q_grasp (8,), worst (position m, angle rad) error), the errors
    of the batch one read from PyBullet's forward kinematics."""
    fetch = world.robot
    for restarts in (0, config.ik.restarts):
        t1 = time.perf_counter()
        ik = dataclasses.replace(config.ik, restarts=restarts)
        start = None if restarts == 0 else fetch.random_configuration(rng)
        ik_pre = fetch.solve_ik(check.T_pre, rng, ik, q_start=start)
        ik_g = fetch.solve_ik(check.T, rng, ik, q_start=ik_pre.joint_positions)
        timings["ik"] += time.perf_counter() - t1
        if ik_pre.success and ik_g.success:
            yield (
                ik_pre.joint_positions,
                ik_g.joint_positions,
                (
                    max(ik_pre.position_error_m, ik_g.position_error_m),
                    max(ik_pre.angle_error_rad, ik_g.angle_error_rad),
                ),
            )
    errs = []
    for q, T in ((check.q_pre, check.T_pre), (check.q_grasp, check.T)):
        T_fk = fetch.forward_kinematics(q)
        errs.append(
            (
                float(np.linalg.norm(T_fk[:3, 3] - T[:3, 3])),
                angle_between_rotations(T_fk[:3, :3], T[:3, :3]),
            )
        )
    yield check.q_pre, check.q_grasp, tuple(map(max, zip(*errs, strict=True)))


def failure_summary(order: list[int], attempts: list[GraspAttempt]) -> str:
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
    fetch = world.robot
    q_fingers = float(geometry.finger_position_for_width(np.array([open_w]))[0])
    fetch.set_joint_positions(fetch.finger_joints, (q_fingers, q_fingers))
    fetch.set_joint_positions(fetch.arm_joints, q_grasp)
    hits = fetch.closest_points(world.table, 0.0)
    if hits:
        return f"robot link {hits[0][0]} touches the table at the grasp configuration"
    fetch.set_joint_positions(fetch.arm_joints, q_pre)
    hits = fetch.closest_points(world.table, 0.0)
    if hits:
        return f"robot link {hits[0][0]} touches the table at the pre-grasp configuration"
    hits = fetch.closest_points(world.obj.body, 0.0)
    if hits:
        return f"robot link {hits[0][0]} touches the object at the pre-grasp configuration"
    return ""


HOLD_STEPS = 20  # physics steps with the arm held where the approach ended, before closing


def hold_grip(fetch, force_n: float, centring_n_per_m: float) -> None:
    """Command the fingers closed, each with `force_n` plus a centring term: the finger
    further out (joint position, m) pushes harder by ``centring_n_per_m`` times the fingers'
    difference (at most half of `force_n`), the other one less by as much. Two fingers
    that push equally leave the object free to slide along the closing axis, fingers and
    all, until a finger stops at a joint limit (issue 28: the objects dropped in the
    delivery's arm motion sat against a finger at 0 or 0.05 m); the Fetch's gripper
    controller centres its fingers in simulation for the same reason. Call before every
    physics step while the object is held (`hold_steps`)."""
    q = fetch.joint_positions(fetch.finger_joints)
    c = float(np.clip(centring_n_per_m * (q[0] - q[1]), -0.5 * force_n, 0.5 * force_n))
    fetch.command_fingers(0.0, force_n)  # target and velocity clamp as before
    recorded.setJointMotorControlArray(
        fetch.body,
        [fetch.joint_index[n] for n in fetch.finger_joints],
        pb.POSITION_CONTROL,
        targetPositions=[0.0, 0.0],
        forces=[force_n + c, force_n - c],
        physicsClientId=fetch.client,
    )


def hold_steps(world, n: int, config: GraspExecutionConfig, after_step=None) -> None:
    """`n` physics steps with the fingers squeezing (`hold_grip` with ``config``'s grip
    force and centring before each step); ``after_step(k)`` after step k when given."""
    for k in range(int(n)):
        hold_grip(world.robot, config.grip_force_n, config.grip_centring_n_per_m)
        world.step(1)
        if after_step is not None:
            after_step(k)


def _object_between_fingers(world, finger_m: float, config: GraspExecutionConfig) -> bool:
    """Whether the object's collision shape, where it is now, has at least
    ``config.closing_min_points`` in the closing volume (grown by ``closing_margin_m``) of
    the gripper as it is now (fingers at `finger_m` each), as `KinematicPlan` asks."""
    pts = object_solid_points(world, config.object_spacing_m)
    if pts is None:
        return True  # the shape cannot be read: let the physics decide
    geometry = world.robot.gripper_geometry
    open_w = np.array([float(geometry.inner_gap_m(np.array([finger_m]))[0])])
    T = world.robot.T_world_gripper()[None]
    n = points_between_fingers(pts, T, open_w, config.closing_margin_m, geometry)[0]
    return bool(n >= config.closing_min_points)


def _finger_on_object(world) -> bool:
    """Whether a finger link touches the object now (PyBullet's contact points)."""
    fetch, c = world.robot, world.client
    return any(
        pb.getContactPoints(fetch.body, world.obj.body, linkIndexA=link, physicsClientId=c)
        for link in fetch.links_named(fetch.description.gripper.finger_links)
    )


def _execute_one(
    world, T, T_pre, q_pre, open_w, config, rng, observe=None
) -> tuple[str, str, float]:
    """Physics part of one attempt, from the pre-grasp configuration (reset)."""
    fetch = world.robot
    _finger_anchors(world, False)  # closing without anchors (an earlier attempt set them)
    fetch.set_joint_positions(fetch.arm_joints, q_pre)
    q_f = float(
        np.clip(
            fetch.gripper_geometry.finger_position_for_width(np.array([open_w]))[0],
            0.0,
            fetch.finger_max_m,
        )
    )
    fetch.set_joint_positions(fetch.finger_joints, (q_f, q_f))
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
    short = ""
    if reach > 0.02:
        # the fingertips stopped on the object (a lid, a body beside a handle): close there
        # when the object is between the fingers, the arm held where it stopped
        if reach > config.stop_short_max_m or not _object_between_fingers(world, q_f, config):
            return (
                "missed",
                f"gripper stopped {reach * 100:.1f} cm short of the grasp pose",
                float(fetch.gripper_opening_m()),
            )
        short = f"closed {reach * 100:.1f} cm short of the grasp pose; "
    if config.landing_retract_m > 0 and reach > 0.003 and _finger_on_object(world):
        # the approach stopped with a fingertip on the object (a teapot's body beside its
        # handle, a lid): lift it off before closing, else its friction pins it there while
        # the other finger closes alone
        up = T_pre[:3, 3] - T[:3, 3]
        up = config.landing_retract_m * up / max(float(np.linalg.norm(up)), 1e-9)
        servo_cartesian(
            world,
            line_poses(fetch.T_world_gripper(), up, config.waypoint_m),
            q_f,
            config.grip_force_n,
            config,
            rng,
        )
        short = f"{short}fingertip lifted {config.landing_retract_m * 1000:.0f} mm off the object; "
    # hold the arm where the approach ended: a target inside the object would keep the
    # fingers pressed on its surface (300-800 N), their friction stronger than the closing force
    command_arm(fetch, fetch.joint_positions(fetch.arm_joints), config.arm_force_n)
    world.step(HOLD_STEPS)
    if observe:
        observe("approached")
    # close
    opening = fetch.close_gripper(config.grip_force_n, config.close_steps)
    if observe:
        observe("closed")
    if opening < 1e-3:
        return "missed", f"{short}fingers closed on nothing", opening
    # the grip is made: friction anchors now keep the squeezed contacts from creeping under
    # the carried load (a mug turned 11 degrees in the fingers during the delivery without)
    _finger_anchors(world, True)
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
        return "slipped", f"{short}after the lift: {why}", float(fetch.gripper_opening_m())
    # carry towards the robot base, horizontally
    T_now = fetch.T_world_gripper()
    d = fetch.T_world_base()[:3, 3] - T_now[:3, 3]
    d[2] = 0.0
    d = config.carry_m * d / max(np.linalg.norm(d), 1e-9)
    servo_cartesian(
        world, line_poses(T_now, d, config.waypoint_m), 0.0, config.grip_force_n, config, rng
    )
    hold_steps(world, config.settle_steps, config)
    if observe:
        observe("carried")
    off, between, why = object_grip_state(world, config)
    if not (off and between):
        return "slipped", f"{short}after the carry: {why}", float(fetch.gripper_opening_m())
    return (
        "success",
        f"{short}held after lift and carry (waypoint IK error <= {err * 100:.1f} cm)",
        float(fetch.gripper_opening_m()),
    )
