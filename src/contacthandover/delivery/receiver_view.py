"""What the receiver will see and reach at a candidate delivery pose, predicted from what the
robot knows: its predicted contact cluster, its fused estimate of the object's shape, its own
gripper (and wrist), all rigidly held in the object frame by the grasp.

Everything the robot carries moves with the object, so the scene is built **once per grasp in
the object frame** (one embree ray intersector) and a candidate object pose ``T_world_obj``
only moves the receiver: the eye becomes ``T_obj_world @ eye_world``. Rays are cast from the
eye (object frame) to every cluster point for all K candidates in one batch.

**Predicted visibility** of a cluster point (mirrors `metrics.visible_mask`, whose
strict definition is the ruler): (1) its estimated outward normal faces the eye
(``cos > min_facing_cos``); (2) the first surface the eye ray meets -- of the object estimate
(exposed faces of the fused occupancy grid), the gripper boxes or the wrist box -- lies no more
than ``tol`` before the point, ``tol = tol_voxels * voxel / max(cos, 0.25) + tol_abs_m`` (the
point is a surface voxel centre, half a voxel under the estimated surface); (3) it is not inside
the gripper's closing volume (the metric's rule: the space between the fingers counts as the
hand). The arm beyond the wrist is not modelled (its configuration differs per IK solution);
the wrist box (``wrist_length_m`` behind the palm) stands in for the nearest arm links.

**Predicted reachability** uses the metric's own geometry (`metrics.reachable_mask`):
``d1 = |p - shoulder| < arm length`` and ``d2 < d2_gripper``, d2 the horizontal distance to the
receiver's body axis, d2_gripper its minimum over the gripper's box surface points (the same
points the metric uses). Soft versions (for a local optimiser) replace the step functions by
logistic ramps of width ``soft_m``.

Shapes: K candidates, P cluster points. Frames: ``_obj`` the object's mesh frame, ``_world``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel
from contacthandover.robot.boxes import OrientedBox, inside_any_box
from contacthandover.robot.gripper import (
    GripperGeometry,
    fetch_gripper_geometry,
    pose_closing_volumes,
    pose_gripper_boxes,
)
from contacthandover.transforms import invert


@dataclass(frozen=True)
class ViewConfig:
    """Predicted-visibility settings: depth slack (voxels of the object estimate, grown with
    incidence; plus metres), the facing threshold, the wrist box, the largest number of
    cluster points used (evenly subsampled), the soft-ramp width (m) of the soft scores and
    the reachability safety margin (m): `predict_scores` counts a point as reached only when
    both of its metric margins exceed it."""

    tol_voxels: float = 1.5
    tol_abs_m: float = 0.002
    min_facing_cos: float = 0.0
    wrist_length_m: float = 0.14
    wrist_half_width_m: float = 0.055
    max_points: int = 300
    soft_m: float = 0.01
    reach_margin_m: float = 0.02

    def __post_init__(self) -> None:
        for name in ("tol_voxels", "tol_abs_m", "wrist_length_m", "wrist_half_width_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"receiver view {name} must be a finite number >= 0, got {v}")
        if not (np.isfinite(self.reach_margin_m) and self.reach_margin_m >= 0):
            raise InputError(
                f"receiver view reach_margin_m must be a finite number >= 0 (m), got "
                f"{self.reach_margin_m}"
            )
        if not (np.isfinite(self.soft_m) and self.soft_m > 0):
            raise InputError(
                f"receiver view soft_m must be a finite width > 0 (m), got {self.soft_m}"
            )
        if not -1 <= self.min_facing_cos <= 1:
            raise InputError(
                f"receiver view min_facing_cos must be a cosine in [-1, 1], got "
                f"{self.min_facing_cos}"
            )
        if self.max_points < 1:
            raise InputError(f"receiver view max_points must be >= 1, got {self.max_points}")


def voxel_surface_mesh(occupancy: np.ndarray, T_frame_grid: np.ndarray, voxel_size_m: float):
    """The exposed faces of a solid voxel grid as a trimesh (two triangles per face between an
    occupied and an empty voxel), in the grid's parent frame (``T_frame_grid``, 4x4)."""
    import trimesh

    occ = np.asarray(occupancy, bool)
    if occ.ndim != 3 or not occ.any():
        raise InputError("object estimate is empty: no occupied voxel to build a mesh from")
    pad = np.pad(occ, 1)
    verts, faces = [], []
    n = 0
    # per axis and side: the unit face of each voxel whose neighbour there is empty (winding
    # is irrelevant: the ray test hits both sides)
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        for side in (-1, 1):
            nb = np.roll(pad, -side, axis=axis)[1:-1, 1:-1, 1:-1]
            ijk = np.argwhere(occ & ~nb).astype(float)
            if len(ijk) == 0:
                continue
            corners = np.zeros((4, 3))
            corners[:, axis] = 1.0 if side > 0 else 0.0
            corners[:, u] = [0, 1, 1, 0]
            corners[:, v] = [0, 0, 1, 1]
            quad = ijk[:, None, :] + corners[None]  # (F, 4, 3)
            verts.append(quad.reshape(-1, 3))
            idx = n + 4 * np.arange(len(ijk))[:, None]
            faces.append(np.concatenate([idx + [0, 1, 2], idx + [0, 2, 3]]))
            n += 4 * len(ijk)
    v = np.concatenate(verts) * float(voxel_size_m)
    T = np.asarray(T_frame_grid, float)
    v = v @ T[:3, :3].T + T[:3, 3]
    mesh = trimesh.Trimesh(v, np.concatenate(faces), process=False)
    return mesh


class ObjectRays:
    """Eye rays against the object estimate (trimesh, object frame), one embree intersector
    for every grasp, with the first-hit distances cached by (eye, points): the object's own
    occlusion of the cluster depends only on where the eye is in the object frame, which is
    the same for every grasp at the same candidate pose."""

    def __init__(self, mesh_obj):
        from trimesh.ray.ray_pyembree import RayMeshIntersector

        self.mesh_obj = mesh_obj
        self.intersector = RayMeshIntersector(mesh_obj)
        self._cache: dict[bytes, np.ndarray] = {}

    def first_hit(self, eyes: np.ndarray, points_obj: np.ndarray) -> np.ndarray:
        """(K, P) distance (m) from each eye (K, 3) along the ray to each point (P, 3) to the
        first surface of the object estimate (inf: none)."""
        key = np.round(eyes, 9).tobytes() + np.round(points_obj, 9).tobytes()
        hit = self._cache.get(key)
        if hit is None:
            K, P = len(eyes), len(points_obj)
            d = points_obj[None] - eyes[:, None]
            u = (d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)).reshape(-1, 3)
            origins = np.repeat(eyes, P, axis=0)
            hit = np.full(K * P, np.inf)
            loc, idx, _ = self.intersector.intersects_location(origins, u, multiple_hits=False)
            if len(idx):
                hit[idx] = np.linalg.norm(loc - origins[idx], axis=1)
            hit = hit.reshape(K, P)
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = hit
        return hit


def ray_box_distance(
    origins: np.ndarray, dirs: np.ndarray, T_frame_box: np.ndarray, half_extents_m: np.ndarray
) -> np.ndarray:
    """(N,) distance along unit rays (N, 3) from (N, 3) origins to an oriented box (slab
    test; 0 for an origin inside, inf for a miss)."""
    R, c = T_frame_box[:3, :3], T_frame_box[:3, 3]
    o = (origins - c) @ R
    d = dirs @ R
    d = np.where(np.abs(d) < 1e-12, np.copysign(1e-12, d), d)
    t1, t2 = (-half_extents_m - o) / d, (half_extents_m - o) / d
    t_enter = np.minimum(t1, t2).max(-1)
    t_exit = np.maximum(t1, t2).min(-1)
    hit = (t_enter <= t_exit) & (t_exit >= 0)
    return np.where(hit, np.maximum(t_enter, 0.0), np.inf)


@dataclass
class HeldScene:
    """The grasped object as the robot knows it, object frame: ``points_obj`` (P, 3) and
    ``normals_obj`` (P, 3) of the contact cluster (subsampled), ``weights`` (P,) summing to
    1 (the fractions are weighted means), ``object_rays`` the object
    estimate's ray caster, ``boxes_obj`` the gripper and wrist boxes (`OrientedBox`, object frame),
    ``in_closing`` (P,) bool (inside the closing volume: never seen), ``gripper_points_obj``
    (G, 3) the gripper's box surface points (the metric's reachability points),
    ``object_points_obj`` (N, 3) object-estimate surface points and ``clearance_points_obj``
    (C, 3) a coarser set on the gripper boxes (both for the body clearance), ``T_obj_gripper``, the
    opening, ``voxel_size_m`` and the `ViewConfig`."""

    points_obj: np.ndarray
    normals_obj: np.ndarray
    weights: np.ndarray
    object_rays: ObjectRays
    boxes_obj: list
    in_closing: np.ndarray
    gripper_points_obj: np.ndarray
    object_points_obj: np.ndarray
    clearance_points_obj: np.ndarray
    T_obj_gripper: np.ndarray
    width_m: float
    voxel_size_m: float
    config: ViewConfig = field(default_factory=ViewConfig)


def _subsample(n: int, k: int) -> np.ndarray:
    if n <= k:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, k).round().astype(int))


def build_held_scene(
    object_estimate,
    cluster_points_obj: np.ndarray,
    cluster_normals_obj: np.ndarray,
    T_obj_gripper: np.ndarray,
    width_m: float,
    voxel_size_m: float,
    config: ViewConfig = ViewConfig(),
    weights: np.ndarray | None = None,
    gripper: GripperGeometry | None = None,
) -> HeldScene:
    """Assemble the `HeldScene` of one grasp: ``object_estimate`` the object estimate (an
    `ObjectRays`, shared between grasps, or a trimesh in the object frame, e.g.
    `voxel_surface_mesh` moved into it), the cluster points and unit outward normals (P, 3,
    object frame), the grasp ``T_obj_gripper`` (4, 4) at opening ``width_m`` (m), the
    estimate's voxel size (m) and optional per-point ``weights`` (P,) >= 0 (e.g. the predicted
    contact probabilities: the predicted fractions become weighted means; default equal);
    ``gripper``: the robot's gripper boxes, ``T_obj_gripper`` its palm link (default: the
    Fetch's)."""
    rays = (
        object_estimate if isinstance(object_estimate, ObjectRays) else ObjectRays(object_estimate)
    )
    pts = np.asarray(cluster_points_obj, float).reshape(-1, 3)
    nrm = np.asarray(cluster_normals_obj, float).reshape(-1, 3)
    T = np.asarray(T_obj_gripper, float)
    if len(pts) == 0 or nrm.shape != pts.shape:
        raise InputError(
            f"predicted delivery scoring needs cluster points with one normal each, got "
            f"{pts.shape} points and {nrm.shape} normals"
        )
    if T.shape != (4, 4) or not (np.isfinite(T).all() and np.isfinite(pts).all()):
        raise InputError("T_obj_gripper must be a finite 4x4 pose and the points finite")
    w = np.ones(len(pts)) if weights is None else np.asarray(weights, float).reshape(-1)
    if w.shape != (len(pts),) or not np.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
        raise InputError(f"cluster weights must be {len(pts)} finite values >= 0, not all 0")
    keep = _subsample(len(pts), config.max_points)
    pts, nrm, w = pts[keep], nrm[keep], w[keep]
    nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    gripper = gripper or fetch_gripper_geometry()
    posed = pose_gripper_boxes(T[None], [width_m], gripper)
    boxes = list(posed.world_boxes(0))
    # the wrist: a box behind the palm against the approach axis (the Fetch's gripper -x)
    palm = gripper.palm
    k = int(np.argmax(np.abs(gripper.approach_axis)))  # the approach's palm-frame axis
    sign = float(np.sign(gripper.approach_axis[k]))
    back = float(sign * palm.T_frame_box[k, 3] - palm.half_extents_m[k])
    if config.wrist_length_m > 0:
        Tw = np.eye(4)
        Tw[k, 3] = sign * (back - 0.5 * config.wrist_length_m)
        half = np.full(3, float(config.wrist_half_width_m))
        half[k] = 0.5 * config.wrist_length_m
        boxes.append(OrientedBox(T @ Tw, half))
    closing = pose_closing_volumes(T[None], [width_m], gripper).world_boxes(0)
    in_closing = inside_any_box(pts, closing)
    obj_pts = np.asarray(rays.mesh_obj.vertices, float)
    obj_pts = obj_pts[_subsample(len(obj_pts), 200)]
    return HeldScene(
        pts,
        nrm,
        w / w.sum(),
        rays,
        boxes,
        in_closing,
        posed.surface_points(0),
        obj_pts,
        posed.surface_points(0, per_edge=3),
        T,
        float(width_m),
        float(voxel_size_m),
        config,
    )


def _check_poses(T_world_obj: np.ndarray) -> np.ndarray:
    T = np.asarray(T_world_obj, float)
    if T.ndim == 2:
        T = T[None]
    if T.ndim != 3 or T.shape[1:] != (4, 4) or not np.isfinite(T).all():
        raise InputError(f"candidate object poses must be finite (K, 4, 4), got {T.shape}")
    return T


def eye_in_object(T_world_obj: np.ndarray, eye_world: np.ndarray) -> np.ndarray:
    """(K, 3) the eye in the object frame of each candidate pose (K, 4, 4)."""
    T = _check_poses(T_world_obj)
    e = np.asarray(eye_world, float).reshape(3)
    R = T[:, :3, :3]
    return np.einsum("kji,kj->ki", R, e[None] - T[:, :3, 3])  # R^T (e - t)


def predicted_visible(
    scene: HeldScene, T_world_obj: np.ndarray, eye_world: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(K, P) bool: which cluster points the receiver is predicted to see at each candidate
    pose, and (K, P) the facing cosine (see the module docstring)."""
    eyes = eye_in_object(T_world_obj, eye_world)  # (K, 3)
    K, P = len(eyes), len(scene.points_obj)
    d = scene.points_obj[None] - eyes[:, None]  # eye -> point, (K, P, 3)
    dist = np.linalg.norm(d, axis=-1)
    u = d / np.maximum(dist[..., None], 1e-12)
    cos = -np.einsum("kpi,pi->kp", u, scene.normals_obj)  # normal . (eye - p) / |eye - p|
    facing = cos > scene.config.min_facing_cos
    t_hit = scene.object_rays.first_hit(eyes, scene.points_obj)
    origins = np.repeat(eyes, P, axis=0)
    for T_box, half in scene.boxes_obj:
        t_box = ray_box_distance(origins, u.reshape(-1, 3), T_box, half).reshape(K, P)
        t_hit = np.minimum(t_hit, t_box)
    cfg = scene.config
    tol = cfg.tol_voxels * scene.voxel_size_m / np.maximum(cos, 0.25) + cfg.tol_abs_m
    seen = facing & ~scene.in_closing[None] & (t_hit >= dist - tol)
    return seen, cos


def _world(T: np.ndarray, points_obj: np.ndarray) -> np.ndarray:
    return np.einsum("kij,pj->kpi", T[:, :3, :3], points_obj) + T[:, None, :3, 3]


def reach_margins(
    scene: HeldScene, T_world_obj: np.ndarray, human: HumanModel
) -> tuple[np.ndarray, np.ndarray]:
    """(K, P) ``arm_length - d1`` and (K, P) ``d2_gripper - d2`` (metres; a point is reachable
    when both are > 0, the metric's geometry)."""
    T = _check_poses(T_world_obj)
    p = _world(T, scene.points_obj)
    g = _world(T, scene.gripper_points_obj)
    axis = np.asarray(human.T_world_base, float)[:2, 3]
    d1 = np.linalg.norm(p - np.asarray(human.shoulder_world, float), axis=-1)
    d2 = np.linalg.norm(p[..., :2] - axis, axis=-1)
    d2g = np.linalg.norm(g[..., :2] - axis, axis=-1).min(-1)
    return human.arm_length_m - d1, d2g[:, None] - d2


@dataclass(frozen=True)
class PredictedScores:
    """Per candidate (K,): predicted visibility and reachability fractions of the cluster,
    the success margin ``min(visibility, reachability) - 0.5`` (> 0: predicted success) and
    the soft score used by the optimiser (higher is better)."""

    visibility: np.ndarray
    reachability: np.ndarray
    margin: np.ndarray
    soft: np.ndarray


def predict_scores(
    scene: HeldScene, T_world_obj: np.ndarray, eye_world: np.ndarray, human: HumanModel
) -> PredictedScores:
    """Predicted visibility, reachability, success margin and soft score of K poses."""
    T = _check_poses(T_world_obj)
    seen, cos = predicted_visible(scene, T, eye_world)
    m1, m2 = reach_margins(scene, T, human)
    # a safety margin: the true contacts spread beyond the predicted cluster and the object
    # slips in the hand, so a predicted point counts only when it is clearly reachable
    m1, m2 = m1 - scene.config.reach_margin_m, m2 - scene.config.reach_margin_m
    reached = (m1 > 0) & (m2 > 0)
    w = scene.weights
    vis, reach = seen @ w, reached @ w
    s = scene.config.soft_m
    soft_reach = (_sigmoid(m1 / s) * _sigmoid(m2 / s)) @ w
    soft_vis = (seen * np.clip(cos / 0.3, 0.0, 1.0)) @ w
    margin = np.minimum(vis, reach) - 0.5
    soft = np.minimum(soft_vis, soft_reach) + 0.25 * (soft_vis + soft_reach)
    return PredictedScores(vis, reach, margin, soft)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * np.clip(x, -60, 60)))


def object_estimate_in_object_frame(grid, T_world_obj_rest: np.ndarray):
    """The fused object estimate (`perception.grid.ObjectGrid`, world frame at rest) as a
    trimesh in the object frame."""
    T_obj_world = invert(np.asarray(T_world_obj_rest, float))
    return voxel_surface_mesh(
        grid.occupancy, T_obj_world @ grid.frame.T_frame_grid, grid.frame.voxel_size_m
    )


__all__ = [
    "ViewConfig",
    "HeldScene",
    "PredictedScores",
    "build_held_scene",
    "ObjectRays",
    "ray_box_distance",
    "voxel_surface_mesh",
    "eye_in_object",
    "predicted_visible",
    "reach_margins",
    "predict_scores",
    "object_estimate_in_object_frame",
]
