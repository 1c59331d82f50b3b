"""Handover metrics on the realised handover state: visibility, reachability, success.

Pure functions of arrays: the simulator renders the receiver's eye view and passes it in
with the ground-truth contact voxels (as world points), the gripper's closing volumes and
sample points of the gripper; nothing here touches a physics client.

Definitions (ContactHandover, Wang et al. 2024, Sec. V):

- **Visibility** of one participant map: the fraction of its contact voxels that the
  receiver sees. A voxel centre is *seen* when (1) it projects inside the eye camera's
  image, in front of the camera; (2) the pixel it falls in shows the object
  (segmentation == the object's body id, so a robot link, the person's own arm or the
  table in front of it hides it); (3) the object's rendered depth there matches the point's
  depth within the tolerance below (so another part of the object in front of it hides it
  too); and (4) it is not inside any closing volume of the gripper (the space between the
  fingers counts as covered by the hand).
- **Reachability** of one participant map: the fraction of contact voxels with
  ``d1 < l_arm`` and ``d2 < d2_gripper``, where d1 is the distance to the receiver's
  shoulder, l_arm the arm length, d2 the horizontal distance to the receiver's body axis
  and d2_gripper the smallest such distance over the gripper's points. The body axis is
  the vertical line through the human model's base (``T_world_base``'s origin), the centre
  line of the standing figure; "horizontal" means in the world xy plane (z is up).
- Per episode: the median visibility and the median reachability over the object's
  participant maps; **success** when both exceed 0.5.

Two readings of the same state (`READINGS`; `score_readings` computes both in one pass):

- **strict** (the definitions above, the benchmark's headline numbers). The paper asks for
  the contacts "captured in the image" of the eye camera and "not inside the robot gripper"
  and names self-occlusion among the things that hide a contact, so strict takes occlusion
  literally: a contact on the far side of the object from the eye is not seen. For d2 of
  the gripper, "the shortest distance between the robot gripper and human", it takes the
  gripper as a body and uses its nearest point.
- **lenient**. It reads "captured in the image" as "lies within the object's silhouette in
  the eye image": a contact voxel counts as seen when it projects inside the image onto a
  pixel that shows the object, at whatever depth (criterion 3, self-occlusion, is dropped;
  criteria 1, 2 and 4 stay, so the robot in front of the object and the gripper's closing
  volume still hide contacts). It reads "the robot gripper" as a point, the gripper frame's
  origin (``T_world_gripper``'s translation, between the fingers): ``d2_gripper`` is that
  point's horizontal distance to the body axis, never less than strict's nearest point
  (``max`` of the two; they differ only when the origin would be nearer the person than
  every point of the gripper, a pose in which the body axis passes through the gripper).
- Lenient >= strict on every map and so on every episode, by construction: each lenient
  test is implied by the strict one (visibility drops a condition; reachability compares
  against a threshold that is never smaller), the same points and the same medians.

Loss breakdown (`HandoverReadings.visibility_loss` / ``reachability_loss``, strict reading):
each contact voxel that is not seen is charged to the **first** visibility criterion it
fails, in the order above: ``outside_image`` (1: off the image or behind the camera),
``robot_in_front`` (2: its pixel shows another body; at handover that is the robot's arm or
gripper in front of the object, the receiver's arms hang at the sides and the table is
below), ``self_occlusion`` (3: the object's own surface is nearer the eye there) and
``inside_gripper`` (4: in a closing volume, though otherwise visible). Unreached voxels are
charged to ``beyond_arm`` (``d1 >= l_arm``) first, then ``behind_gripper``. Each share is
the mean over the participant maps of that map's fraction, so with ``seen`` (``reached``)
the shares of one breakdown sum to 1. The ``self_occlusion`` share is what the lenient
visibility gives back.

Depth test: the rendered depth is interpolated (bilinearly, over the object's pixels only)
at the point's exact sub-pixel projection, so the comparison is not blurred by where the
pixel centre happens to hit a slanted surface. A surface voxel's centre lies inside the
object, at most half a voxel diagonal (0.87 voxel) below the true surface, which along the
view ray becomes 0.87 voxel / cos(incidence). The incidence is estimated from the rendered
depth's own slope at that pixel (the smaller one-sided difference per image axis, so a
depth jump at an occlusion edge does not widen the tolerance there). ``VisibilityConfig``
accepts ``depth_tol_voxels * voxel_size_m * min(1 / cos, max_slope_factor) +
depth_tol_abs_m``. With the defaults (1 voxel, 1 mm for rasterisation, factor capped at 8,
i.e. faces up to 83 degrees from the view direction) a 3.4 mm voxel facing the eye gets
4.4 mm, far thinner than the gap between two surfaces of an object that could hide one
another; the depth buffer's quantisation (micrometres at these ranges) is negligible.
On a TinyRenderer view of a box (tests/metrics/test_metrics_render.py) no voxel farther
than 2 voxels from a visible face counts as seen, and under 5 % of the voxels on visible
faces are missed.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from contacthandover.camera_model import RGBDView
from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel
from contacthandover.transforms import apply
from contacthandover.voxelgrid import GridFrame

SUCCESS_THRESHOLD = 0.5


@dataclass(frozen=True)
class VisibilityConfig:
    """Tolerances of the visibility test (see the module docstring for their reasoning)."""

    depth_tol_voxels: float = 1.0
    depth_tol_abs_m: float = 0.001
    max_slope_factor: float = 8.0


@dataclass(frozen=True)
class OrientedBox:
    """A box ``T_world_box`` (4x4, world <- box, box centred on its origin) with
    ``half_extents_m`` (3,) along the box's own x, y, z axes."""

    T_world_box: np.ndarray
    half_extents_m: np.ndarray

    def contains(self, points_world: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the (N, 3) world points lie inside the box (boundary inside)."""
        T = np.asarray(self.T_world_box, float)
        local = (np.asarray(points_world, float) - T[:3, 3]) @ T[:3, :3]
        return np.all(np.abs(local) <= np.asarray(self.half_extents_m, float), axis=1)


def as_box(box) -> OrientedBox:
    """An `OrientedBox` from an `OrientedBox`, any object with ``T_world_box`` and
    ``half_extents_m`` attributes (e.g. the gripper module's closing volume), or a
    ``(T_world_box, half_extents_m)`` pair."""
    if isinstance(box, OrientedBox):
        return box
    if hasattr(box, "T_world_box") and hasattr(box, "half_extents_m"):
        T, half = box.T_world_box, box.half_extents_m
    elif hasattr(box, "T_frame_box"):
        raise InputError(
            "closing volume is posed in its own frame (T_frame_box); pass "
            "(T_world_gripper @ box.T_frame_box, box.half_extents_m) in world coordinates"
        )
    else:
        try:
            T, half = box
        except (TypeError, ValueError) as exc:
            raise InputError(
                f"a closing volume must be an OrientedBox or (T_world_box, half_extents_m), "
                f"got {type(box).__name__}"
            ) from exc
    T = np.asarray(T, float)
    half = np.asarray(half, float).reshape(-1)
    if T.shape != (4, 4) or half.shape != (3,) or not np.all(np.isfinite(T)):
        raise InputError(
            f"closing volume needs a finite 4x4 T_world_box and 3 half extents, got shapes "
            f"{T.shape} and {half.shape}"
        )
    if np.any(half < 0):
        raise InputError(f"closing volume half extents must be >= 0, got {half.tolist()}")
    return OrientedBox(T, half)


def _check_points(points_world: np.ndarray, what: str = "contact points") -> np.ndarray:
    points = np.asarray(points_world, float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"{what} must have shape (N, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise InputError(f"{what} contain NaN or inf")
    return points


def contact_points_world(
    labels: np.ndarray,
    grid_obj: GridFrame,
    T_world_obj: np.ndarray,
    surface: np.ndarray | None = None,
) -> np.ndarray:
    """World positions (M, 3) of one participant map's contact voxels.

    ``labels`` (R, R, R): the map, 1 on contact voxels; ``grid_obj``: where that grid sits in
    the object (mesh) frame; ``T_world_obj``: the object's realised pose at handover;
    ``surface`` (R, R, R) bool, optional: restrict to these voxels (the surface).
    """
    labels = np.asarray(labels)
    r = grid_obj.resolution
    if labels.shape != (r, r, r):
        raise InputError(f"participant map shape {labels.shape} != grid ({r}, {r}, {r})")
    mask = labels == 1
    if surface is not None:
        mask &= np.asarray(surface, bool)
    ijk = np.argwhere(mask)
    points_obj = grid_obj.indices_to_points(ijk)
    T = np.asarray(T_world_obj, float)
    return apply(T, points_obj)


def inside_any_box(points_world: np.ndarray, boxes: Iterable) -> np.ndarray:
    """(N,) bool: which (N, 3) world points lie inside at least one of the boxes."""
    points = _check_points(points_world, "points")
    inside = np.zeros(len(points), bool)
    for box in boxes:
        inside |= as_box(box).contains(points)
    return inside


def _one_sided_slope(z: np.ndarray, axis: int) -> np.ndarray:
    """(H, W) depth change (m per pixel) along ``axis``: the smaller of the backward and
    forward differences, 0 where neither neighbour is valid (NaN marks invalid pixels)."""
    d = np.abs(np.diff(z, axis=axis))
    pad_back = [(0, 0), (0, 0)]
    pad_back[axis] = (1, 0)
    pad_fwd = [(0, 0), (0, 0)]
    pad_fwd[axis] = (0, 1)
    back = np.pad(d, pad_back, constant_values=np.nan)
    fwd = np.pad(d, pad_fwd, constant_values=np.nan)
    return np.nan_to_num(np.fmin(back, fwd), nan=0.0)


def _interpolate_object_depth(
    z_obj: np.ndarray, obj: np.ndarray, u: np.ndarray, v: np.ndarray
) -> np.ndarray:
    """Bilinear depth at sub-pixel positions (u, v) (pixel centres at integer + 0.5) from
    the object pixels among the four nearest, weights renormalised; NaN if none is."""
    h, w = obj.shape
    x0 = np.floor(u - 0.5).astype(np.int64)
    y0 = np.floor(v - 0.5).astype(np.int64)
    fx, fy = u - 0.5 - x0, v - 0.5 - y0
    num = np.zeros(len(u))
    den = np.zeros(len(u))
    for dx, dy, weight in (
        (0, 0, (1 - fx) * (1 - fy)),
        (1, 0, fx * (1 - fy)),
        (0, 1, (1 - fx) * fy),
        (1, 1, fx * fy),
    ):
        xx, yy = x0 + dx, y0 + dy
        inb = (xx >= 0) & (xx < w) & (yy >= 0) & (yy < h)
        xx, yy = np.clip(xx, 0, w - 1), np.clip(yy, 0, h - 1)
        valid = inb & obj[yy, xx]
        num += np.where(valid, weight * np.nan_to_num(z_obj[yy, xx]), 0.0)
        den += np.where(valid, weight, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, np.nan)


@dataclass(frozen=True)
class VisibilityChecks:
    """The visibility criteria for (N,) contact points, each an (N,) bool array:
    ``in_image`` (1), ``shows_object`` (2, implies 1), ``depth_ok`` (3, implies 2) and
    ``in_gripper`` (4, inside a closing volume, independent of the others)."""

    in_image: np.ndarray
    shows_object: np.ndarray
    depth_ok: np.ndarray
    in_gripper: np.ndarray

    def seen(self, reading: str = "strict") -> np.ndarray:
        """(N,) bool: seen under ``reading`` ("strict" or "lenient", module docstring)."""
        _check_reading(reading)
        passed = self.depth_ok if reading == "strict" else self.shows_object
        return passed & ~self.in_gripper

    def losses(self) -> dict[str, np.ndarray]:
        """(N,) bool per loss, charged to the first strict criterion failed; with ``seen``
        exactly one is True per point."""
        return {
            "seen": self.seen("strict"),
            "outside_image": ~self.in_image,
            "robot_in_front": self.in_image & ~self.shows_object,
            "self_occlusion": self.shows_object & ~self.depth_ok,
            "inside_gripper": self.depth_ok & self.in_gripper,
        }


READINGS = ("strict", "lenient")


def _check_reading(reading: str) -> None:
    if reading not in READINGS:
        raise InputError(f"unknown metric reading '{reading}'; use one of {', '.join(READINGS)}")


def visibility_checks(
    points_world: np.ndarray,
    view: RGBDView,
    object_body_id: int,
    voxel_size_m: float,
    closing_boxes: Sequence = (),
    config: VisibilityConfig = VisibilityConfig(),
) -> VisibilityChecks:
    """The four visibility criteria (module docstring) for the (N, 3) world contact points;
    arguments as for `visible_mask`."""
    points = _check_points(points_world)
    if not voxel_size_m > 0:
        raise InputError(f"voxel_size_m must be > 0, got {voxel_size_m}")
    cam = view.camera
    depth = np.asarray(view.depth_m, float)
    seg = np.asarray(view.segmentation)
    if depth.shape != (cam.height, cam.width) or seg.shape != depth.shape:
        raise InputError(
            f"depth {depth.shape} / segmentation {seg.shape} do not match the camera's "
            f"{cam.height}x{cam.width} image"
        )
    n = len(points)
    in_image = np.zeros(n, bool)
    shows_object = np.zeros(n, bool)
    depth_ok = np.zeros(n, bool)
    in_gripper = np.zeros(n, bool)
    if n == 0:
        return VisibilityChecks(in_image, shows_object, depth_ok, in_gripper)
    obj = (seg == object_body_id) & np.isfinite(depth)
    z_obj = np.where(obj, depth, np.nan)
    slope_m_per_px = np.hypot(_one_sided_slope(z_obj, 1), _one_sided_slope(z_obj, 0))

    uv, z = cam.project(points)
    ok = (z > 0) & np.all(np.isfinite(uv), axis=1)
    ok &= (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
    in_image[:] = ok
    idx = np.nonzero(ok)[0]
    u, v, zi = uv[idx, 0], uv[idx, 1], z[idx]
    uc, vc = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    z_render = _interpolate_object_depth(z_obj, obj, u, v)
    tan_incidence = slope_m_per_px[vc, uc] * cam.K[0, 0] / zi
    factor = np.minimum(np.sqrt(1.0 + tan_incidence**2), config.max_slope_factor)
    tol = config.depth_tol_voxels * voxel_size_m * factor + config.depth_tol_abs_m
    shows_object[idx] = obj[vc, uc]
    depth_ok[idx] = obj[vc, uc] & (np.abs(zi - z_render) <= tol)
    if len(closing_boxes):
        in_gripper = inside_any_box(points, closing_boxes)
    return VisibilityChecks(in_image, shows_object, depth_ok, in_gripper)


def visible_mask(
    points_world: np.ndarray,
    view: RGBDView,
    object_body_id: int,
    voxel_size_m: float,
    closing_boxes: Sequence = (),
    config: VisibilityConfig = VisibilityConfig(),
) -> np.ndarray:
    """(N,) bool: which (N, 3) world contact points the eye camera of ``view`` sees (strict).

    ``view.depth_m`` (H, W) metres along the optical axis (inf for no hit),
    ``view.segmentation`` (H, W) body ids; ``object_body_id``: the held object's id;
    ``voxel_size_m``: edge of the map's voxels; ``closing_boxes``: the gripper's closing
    volumes (anything `as_box` accepts). The criteria are in the module docstring.
    """
    checks = visibility_checks(
        points_world, view, object_body_id, voxel_size_m, closing_boxes, config
    )
    return checks.seen("strict")


def reachable_mask(
    points_world: np.ndarray,
    shoulder_world: np.ndarray,
    arm_length_m: float,
    body_axis_xy: np.ndarray,
    gripper_points_world: np.ndarray,
) -> np.ndarray:
    """(N,) bool: which (N, 3) world contact points the receiver reaches first (strict).

    ``d1 = |p - shoulder_world| < arm_length_m`` and ``d2 < d2_gripper``, with d2 the
    horizontal (xy) distance from ``body_axis_xy`` (2,) and d2_gripper its minimum over the
    (M, 3) ``gripper_points_world``. Metres, world frame, z up.
    """
    checks = reach_checks(
        points_world, shoulder_world, arm_length_m, body_axis_xy, gripper_points_world
    )
    return checks.reached("strict")


@dataclass(frozen=True)
class ReachChecks:
    """The reachability criteria for (N,) contact points: ``within_arm`` (N,) bool
    (``d1 < l_arm``), ``d2_m`` (N,) horizontal distances to the body axis, and the two
    readings' gripper distances ``d2_gripper_strict_m`` (nearest gripper point) and
    ``d2_gripper_lenient_m`` (the gripper origin's, never below strict's)."""

    within_arm: np.ndarray
    d2_m: np.ndarray
    d2_gripper_strict_m: float
    d2_gripper_lenient_m: float

    def reached(self, reading: str = "strict") -> np.ndarray:
        """(N,) bool: reached first by the receiver under ``reading``."""
        _check_reading(reading)
        limit = self.d2_gripper_strict_m if reading == "strict" else self.d2_gripper_lenient_m
        return self.within_arm & (self.d2_m < limit)

    def losses(self) -> dict[str, np.ndarray]:
        """(N,) bool per loss (strict), charged to the first criterion failed."""
        return {
            "reached": self.reached("strict"),
            "beyond_arm": ~self.within_arm,
            "behind_gripper": self.within_arm & ~(self.d2_m < self.d2_gripper_strict_m),
        }


def reach_checks(
    points_world: np.ndarray,
    shoulder_world: np.ndarray,
    arm_length_m: float,
    body_axis_xy: np.ndarray,
    gripper_points_world: np.ndarray,
    gripper_origin_world: np.ndarray | None = None,
) -> ReachChecks:
    """`ReachChecks` of the (N, 3) world points; arguments as for `reachable_mask`, plus
    ``gripper_origin_world`` (3,), the gripper frame's origin for the lenient reading
    (None: lenient uses the nearest gripper point too)."""
    points = _check_points(points_world)
    grip = _check_points(gripper_points_world, "gripper points")
    if len(grip) == 0:
        raise InputError("reachability needs at least one gripper point")
    if not arm_length_m > 0:
        raise InputError(f"arm_length_m must be > 0, got {arm_length_m}")
    shoulder = np.asarray(shoulder_world, float).reshape(3)
    axis = np.asarray(body_axis_xy, float).reshape(-1)[:2]
    d1 = np.linalg.norm(points - shoulder, axis=1)
    d2 = np.linalg.norm(points[:, :2] - axis, axis=1)
    strict = float(np.min(np.linalg.norm(grip[:, :2] - axis, axis=1)))
    lenient = strict
    if gripper_origin_world is not None:
        origin = _check_points(np.reshape(gripper_origin_world, (1, 3)), "gripper origin")[0]
        lenient = max(strict, float(np.linalg.norm(origin[:2] - axis)))
    return ReachChecks(d1 < arm_length_m, d2, strict, lenient)


def _fraction(mask: np.ndarray, what: str) -> float:
    if mask.size == 0:
        raise InputError(f"{what} of a participant map with no contact voxels is undefined")
    return float(np.mean(mask))


def visibility(
    points_world: np.ndarray,
    view: RGBDView,
    object_body_id: int,
    voxel_size_m: float,
    closing_boxes: Sequence = (),
    config: VisibilityConfig = VisibilityConfig(),
) -> float:
    """Fraction in [0, 1] of the (N, 3) contact points seen (see `visible_mask`); N > 0."""
    return _fraction(
        visible_mask(points_world, view, object_body_id, voxel_size_m, closing_boxes, config),
        "visibility",
    )


def reachability(
    points_world: np.ndarray, human: HumanModel, gripper_points_world: np.ndarray
) -> float:
    """Fraction in [0, 1] of the (N, 3) contact points the receiver reaches (see
    `reachable_mask`), from the human model's shoulder, arm length and base axis; N > 0."""
    mask = reachable_mask(
        points_world,
        human.shoulder_world,
        human.arm_length_m,
        np.asarray(human.T_world_base, float)[:2, 3],
        gripper_points_world,
    )
    return _fraction(mask, "reachability")


@dataclass(frozen=True)
class EpisodeScores:
    """An episode's scores: medians over the participant maps and the per-map values."""

    visibility: float
    reachability: float
    success: bool
    visibility_per_map: tuple[float, ...]
    reachability_per_map: tuple[float, ...]

    def to_json(self) -> dict:
        return {
            "visibility": self.visibility,
            "reachability": self.reachability,
            "success": self.success,
            "visibility_per_map": list(self.visibility_per_map),
            "reachability_per_map": list(self.reachability_per_map),
        }


def episode_scores(
    visibility_per_map: Sequence[float], reachability_per_map: Sequence[float]
) -> EpisodeScores:
    """Median visibility and median reachability over the participant maps (same order,
    one value each in [0, 1]); success when both medians exceed `SUCCESS_THRESHOLD`."""
    vis = np.asarray(visibility_per_map, float).reshape(-1)
    reach = np.asarray(reachability_per_map, float).reshape(-1)
    if len(vis) == 0 or len(vis) != len(reach):
        raise InputError(
            f"need one visibility and one reachability per participant map, got {len(vis)} "
            f"and {len(reach)}"
        )
    for name, arr in (("visibility", vis), ("reachability", reach)):
        if not np.all(np.isfinite(arr)) or np.any((arr < 0) | (arr > 1)):
            raise InputError(f"{name} values must lie in [0, 1], got {arr.tolist()}")
    v, r = float(np.median(vis)), float(np.median(reach))
    return EpisodeScores(
        v,
        r,
        bool(v > SUCCESS_THRESHOLD and r > SUCCESS_THRESHOLD),
        tuple(vis.tolist()),
        tuple(reach.tolist()),
    )


def failed_scores() -> dict:
    """The scores of a failed episode (no grasp, dropped object, unreachable pose): 0."""
    return {"visibility": 0.0, "reachability": 0.0, "success": False}


@dataclass(frozen=True)
class ContactVoxels:
    """The contact voxels of P participant maps, in sparse form: ``ijk`` (K, 3) int grid
    indices and ``counts`` (P,) voxels per map (``ijk`` is grouped by map, in map order).
    Build it once per object with `contact_voxels` (the maps do not change across seeds and
    methods) and pass it to `score_handover` instead of the dense labels."""

    ijk: np.ndarray
    counts: np.ndarray


def contact_voxels(labels: np.ndarray, resolution: int | None = None) -> ContactVoxels:
    """`ContactVoxels` of dense participant maps ``labels`` (P, R, R, R) or (R, R, R),
    1 = contact."""
    labels = np.asarray(labels)
    if labels.ndim == 3:
        labels = labels[None]
    r = resolution or labels.shape[-1]
    if labels.ndim != 4 or labels.shape[1:] != (r, r, r):
        raise InputError(f"participant maps shape {labels.shape} != (P, {r}, {r}, {r})")
    pijk = np.argwhere(labels == 1)  # sorted by map index first
    return ContactVoxels(pijk[:, 1:], np.bincount(pijk[:, 0], minlength=len(labels)))


@dataclass(frozen=True)
class HandoverReadings:
    """Both readings of one handover state and the strict reading's loss breakdown.

    ``strict``, ``lenient``: `EpisodeScores`; ``visibility_loss``: shares (mean over maps) of
    ``seen``, ``outside_image``, ``robot_in_front``, ``self_occlusion``, ``inside_gripper``;
    ``reachability_loss``: of ``reached``, ``beyond_arm``, ``behind_gripper`` (each sums to
    1; module docstring)."""

    strict: EpisodeScores
    lenient: EpisodeScores
    visibility_loss: dict[str, float]
    reachability_loss: dict[str, float]

    def reading(self, name: str) -> EpisodeScores:
        _check_reading(name)
        return self.strict if name == "strict" else self.lenient

    def readings_json(self) -> dict:
        """``{"strict": {...}, "lenient": {...}}``, each `EpisodeScores.to_json`."""
        return {name: self.reading(name).to_json() for name in READINGS}


def _per_map_means(mask: np.ndarray, splits: np.ndarray) -> list[float]:
    return [float(x.mean()) for x in np.split(mask, splits)]


def _posed_contacts(
    labels: np.ndarray | ContactVoxels, grid_obj: GridFrame, T_world_obj: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World points (K, 3) of every non-empty map's contact voxels at ``T_world_obj`` and the
    split indices between maps (for `np.split`)."""
    voxels = (
        labels if isinstance(labels, ContactVoxels) else contact_voxels(labels, grid_obj.resolution)
    )
    counts = np.asarray(voxels.counts)
    empty = np.nonzero(counts == 0)[0].tolist()
    if empty:
        logging.getLogger(__name__).warning(
            "participant maps %s have no contact voxels; skipped", empty
        )
    if counts.sum() == 0:
        raise InputError(f"none of the {len(counts)} participant maps has contact voxels")
    T = np.asarray(T_world_obj, float)
    points = apply(T, grid_obj.indices_to_points(voxels.ijk))
    return points, np.cumsum(counts[counts > 0])[:-1]


def _reach_of(points, human: HumanModel, gripper_points_world, gripper_origin_world):
    return reach_checks(
        points,
        human.shoulder_world,
        human.arm_length_m,
        np.asarray(human.T_world_base, float)[:2, 3],
        gripper_points_world,
        gripper_origin_world,
    )


def reachability_readings(
    labels: np.ndarray | ContactVoxels,
    grid_obj: GridFrame,
    T_world_obj: np.ndarray,
    human: HumanModel,
    gripper_points_world: np.ndarray,
    gripper_origin_world: np.ndarray | None = None,
) -> dict[str, float]:
    """The median reachability per reading, ``{"strict": r, "lenient": r}``, computed exactly
    as `score_readings` computes it (the same code), without a view: reachability needs no
    image."""
    points, splits = _posed_contacts(labels, grid_obj, T_world_obj)
    reach = _reach_of(points, human, gripper_points_world, gripper_origin_world)
    return {
        name: float(np.median(np.asarray(_per_map_means(reach.reached(name), splits), float)))
        for name in READINGS
    }


def readings_of_points(
    points_world: np.ndarray,
    splits: np.ndarray,
    view: RGBDView,
    object_body_id: int,
    voxel_size_m: float,
    human: HumanModel,
    gripper_points_world: np.ndarray,
    closing_boxes: Sequence = (),
    config: VisibilityConfig = VisibilityConfig(),
    gripper_origin_world: np.ndarray | None = None,
) -> HandoverReadings:
    """Both readings and the loss breakdown of contact points (K, 3, world) grouped into
    maps by ``splits`` (indices for `np.split`; empty: one map), each group non-empty."""
    points = _check_points(points_world)
    if len(points) == 0:
        raise InputError("visibility of a participant map with no contact voxels is undefined")
    # one pass over all maps' points (the image-wide work is done once), then split per map
    vis = visibility_checks(points, view, object_body_id, voxel_size_m, closing_boxes, config)
    reach = _reach_of(points, human, gripper_points_world, gripper_origin_world)
    scores = {
        name: episode_scores(
            _per_map_means(vis.seen(name), splits), _per_map_means(reach.reached(name), splits)
        )
        for name in READINGS
    }
    vis_loss = {k: float(np.mean(_per_map_means(v, splits))) for k, v in vis.losses().items()}
    reach_loss = {k: float(np.mean(_per_map_means(v, splits))) for k, v in reach.losses().items()}
    return HandoverReadings(scores["strict"], scores["lenient"], vis_loss, reach_loss)


def score_readings(
    labels: np.ndarray | ContactVoxels,
    grid_obj: GridFrame,
    T_world_obj: np.ndarray,
    view: RGBDView,
    object_body_id: int,
    human: HumanModel,
    gripper_points_world: np.ndarray,
    closing_boxes: Sequence = (),
    config: VisibilityConfig = VisibilityConfig(),
    gripper_origin_world: np.ndarray | None = None,
) -> HandoverReadings:
    """Both readings of an episode from the ground-truth maps at the realised pose, and the
    loss breakdown; arguments as for `score_handover`, plus ``gripper_origin_world`` (3,)
    for the lenient reachability (None: the nearest gripper point, as strict)."""
    points, splits = _posed_contacts(labels, grid_obj, T_world_obj)
    return readings_of_points(
        points,
        splits,
        view,
        object_body_id,
        grid_obj.voxel_size_m,
        human,
        gripper_points_world,
        closing_boxes,
        config,
        gripper_origin_world,
    )


def score_handover(
    labels: np.ndarray | ContactVoxels,
    grid_obj: GridFrame,
    T_world_obj: np.ndarray,
    view: RGBDView,
    object_body_id: int,
    human: HumanModel,
    gripper_points_world: np.ndarray,
    closing_boxes: Sequence = (),
    config: VisibilityConfig = VisibilityConfig(),
) -> EpisodeScores:
    """An episode's (strict) scores from the ground-truth participant maps at the realised
    pose.

    ``labels``: the object's participant maps (P, R, R, R) (1 = contact; e.g.
    ``ContactMaps.labels``) or their `ContactVoxels` (faster when reused); ``grid_obj``:
    their grid in the object (mesh) frame (e.g. ``ContactMaps.frame``); ``T_world_obj``:
    the object's pose at handover, realised by physics; ``view``: the receiver's eye view
    rendered at that moment; ``human``: the receiver; ``gripper_points_world`` (M, 3):
    points on the gripper; ``closing_boxes``: its closing volumes in world coordinates.
    Maps without contact voxels are skipped (logged); if all are empty, `InputError`.
    `score_readings` gives both readings and the loss breakdown.
    """
    return score_readings(
        labels,
        grid_obj,
        T_world_obj,
        view,
        object_body_id,
        human,
        gripper_points_world,
        closing_boxes,
        config,
    ).strict


def majority_map(labels: np.ndarray) -> np.ndarray:
    """(R, R, R) bool: the voxels marked contact (label 1) in at least half of the
    participant maps ``labels`` (P, R, R, R) (labels 0 and 2, no contact and ignore, both
    count as not marked)."""
    labels = np.asarray(labels)
    if labels.ndim == 3:
        labels = labels[None]
    if labels.ndim != 4 or len(labels) == 0:
        raise InputError(f"participant maps must have shape (P, R, R, R), got {labels.shape}")
    return (labels == 1).mean(axis=0) >= 0.5


def cluster_precision(
    cluster_points_world: np.ndarray, majority_points_world: np.ndarray, voxel_size_m: float
) -> float | None:
    """Share in [0, 1] of the (N, 3) predicted cluster points lying within one voxel
    (Euclidean distance <= ``voxel_size_m``) of a majority-map voxel centre (M, 3), both in
    the same frame; None for an empty cluster, 0.0 when the majority map is empty."""
    cluster = _check_points(cluster_points_world, "cluster points")
    majority = _check_points(majority_points_world, "majority-map points")
    if not voxel_size_m > 0:
        raise InputError(f"voxel_size_m must be > 0, got {voxel_size_m}")
    if len(cluster) == 0:
        return None
    if len(majority) == 0:
        return 0.0
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(majority).query(cluster, k=1)
    return float(np.mean(dist <= voxel_size_m * (1 + 1e-9)))
