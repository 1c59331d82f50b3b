"""Visibility of contact points from the receiver's eyes: the four criteria of the metric
(in the image, the pixel shows the object, the depth matches, not inside the gripper's
closing volume) on a rendered eye view, and the fraction seen. See `contacthandover.metrics`
for the definitions and the depth tolerance's reasoning."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from contacthandover.camera_model import RGBDView
from contacthandover.errors import InputError
from contacthandover.metrics.base import check_points, check_reading, fraction
from contacthandover.robot.boxes import inside_any_box


@dataclass(frozen=True)
class VisibilityConfig:
    """Tolerances of the visibility test (see the module docstring for their reasoning):
    depth slack in voxels and metres (>= 0), the cap of the slope factor (>= 1)."""

    depth_tol_voxels: float = 1.0
    depth_tol_abs_m: float = 0.001
    max_slope_factor: float = 8.0

    def __post_init__(self) -> None:
        for name in ("depth_tol_voxels", "depth_tol_abs_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"visibility {name} must be a finite number >= 0, got {v}")
        if not (np.isfinite(self.max_slope_factor) and self.max_slope_factor >= 1):
            raise InputError(
                "visibility max_slope_factor must be a finite number >= 1 (the flat-surface "
                f"factor), got {self.max_slope_factor}"
            )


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
        check_reading(reading)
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
    points = check_points(points_world)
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


def visibility(
    points_world: np.ndarray,
    view: RGBDView,
    object_body_id: int,
    voxel_size_m: float,
    closing_boxes: Sequence = (),
    config: VisibilityConfig = VisibilityConfig(),
) -> float:
    """Fraction in [0, 1] of the (N, 3) contact points seen (see `visible_mask`); N > 0."""
    return fraction(
        visible_mask(points_world, view, object_body_id, voxel_size_m, closing_boxes, config),
        "visibility",
    )
