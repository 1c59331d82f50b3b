"""The partial point cloud the grasp predictor reads: one depth image back-projected to world
points (z up), cropped to a workspace box over the table top, with normals and the object
mask, sub-sampled to about 20,000 points.

Normals come from the depth image itself: the cross product of the central differences of
the back-projected points along image rows and columns (a one-sided difference where the
central one crosses a depth discontinuity), averaged over 3x3 pixels and turned towards the
camera. Pixels with no valid neighbour pair (isolated, or at a discontinuity on both sides)
are dropped. Depth that is NaN, zero, negative or inf is ignored.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contacthandover.camera_model import PinholeCamera, RGBDView
from contacthandover.errors import InputError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CloudConfig:
    """Sub-sampling and normal-estimation settings."""

    n_points: int = 20000
    discontinuity_ratio: float = 0.02  # neighbours whose depths differ by > ratio x depth
    min_points: int = 100  # fewer valid points in the workspace is an error

    def __post_init__(self) -> None:
        for name in ("n_points", "min_points"):
            if getattr(self, name) < 1:
                raise InputError(f"CloudConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not 0 < self.discontinuity_ratio <= 1:
            raise InputError(
                f"CloudConfig.discontinuity_ratio must be in (0, 1] (of the depth), got "
                f"{self.discontinuity_ratio}"
            )


@dataclass(frozen=True)
class WorkspaceBox:
    """Axis-aligned box in the world, (3,) metres each."""

    lo_world: np.ndarray
    hi_world: np.ndarray

    def contains(self, points_world: np.ndarray) -> np.ndarray:
        """(N,) bool: which (N, 3) world points lie inside the box."""
        p = np.asarray(points_world, float)
        return np.all((p >= self.lo_world) & (p <= self.hi_world), axis=1)


def table_workspace(
    T_world_table: np.ndarray,
    size_xy_m: tuple[float, float],
    margin_m: float = 0.02,
    below_m: float = 0.02,
    above_m: float = 0.40,
) -> WorkspaceBox:
    """The box over a table: its top (pose ``T_world_table`` at the top's centre, world-aligned
    axes, size (x, y) m) grown by `margin_m` sideways, from `below_m` under the top to
    `above_m` over it: the top and the object, not the floor, the robot or the person."""
    c = np.asarray(T_world_table, float)[:3, 3]
    half = np.array([size_xy_m[0] / 2 + margin_m, size_xy_m[1] / 2 + margin_m])
    lo = np.array([c[0] - half[0], c[1] - half[1], c[2] - below_m])
    hi = np.array([c[0] + half[0], c[1] + half[1], c[2] + above_m])
    return WorkspaceBox(lo, hi)


@dataclass(frozen=True)
class PartialCloud:
    """``points_world`` (N, 3) m, ``normals_world`` (N, 3) unit (towards the camera),
    ``object_mask`` (N,) bool, ``pixels_vu`` (N, 2) int source pixel (row, column), the
    camera, and how many valid workspace points there were before sub-sampling."""

    points_world: np.ndarray
    normals_world: np.ndarray
    object_mask: np.ndarray
    pixels_vu: np.ndarray
    camera: PinholeCamera
    n_before_subsampling: int

    def save_npz(self, path: Path) -> None:
        np.savez_compressed(
            path,
            points_world=self.points_world,
            normals_world=self.normals_world,
            object_mask=self.object_mask,
            pixels_vu=self.pixels_vu,
            T_world_camera=self.camera.T_world_camera,
            K=self.camera.K,
        )


def organised_points_camera(
    camera: PinholeCamera, depth_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) camera-frame points of every pixel (NaN where the depth is invalid) and the
    (H, W) validity mask."""
    depth = np.asarray(depth_m, float)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth) & (depth > 0)
    z = np.where(valid, depth, np.nan)
    v, u = np.mgrid[0 : camera.height, 0 : camera.width]
    x = (u + 0.5 - camera.K[0, 2]) / camera.K[0, 0] * z
    y = (v + 0.5 - camera.K[1, 2]) / camera.K[1, 1] * z
    return np.stack([x, y, z], axis=-1), valid


def _difference(
    P: np.ndarray, valid: np.ndarray, axis: int, ratio: float
) -> tuple[np.ndarray, np.ndarray]:
    """Tangent along image `axis` (0 rows, 1 columns): central difference, else the one-sided
    difference on the side without a depth discontinuity. Returns (H, W, 3) and (H, W) ok."""
    z = P[..., 2]

    def shifted(a, step):
        out = np.full_like(a, np.nan) if a.dtype.kind == "f" else np.zeros_like(a)
        src = [slice(None)] * a.ndim
        dst = [slice(None)] * a.ndim
        if step > 0:
            src[axis], dst[axis] = slice(step, None), slice(None, -step)
        else:
            src[axis], dst[axis] = slice(None, step), slice(-step, None)
        out[tuple(dst)] = a[tuple(src)]
        return out

    fwd, bwd = shifted(P, 1), shifted(P, -1)
    fwd_ok, bwd_ok = shifted(valid, 1), shifted(valid, -1)
    with np.errstate(invalid="ignore"):
        fwd_ok &= valid & (np.abs(fwd[..., 2] - z) <= ratio * z)
        bwd_ok &= valid & (np.abs(bwd[..., 2] - z) <= ratio * z)
    central = fwd_ok & bwd_ok
    t = np.where(central[..., None], fwd - bwd, np.where(fwd_ok[..., None], fwd - P, P - bwd))
    ok = fwd_ok | bwd_ok
    return np.where(ok[..., None], t, 0.0), ok


def depth_normals_camera(
    camera: PinholeCamera, depth_m: np.ndarray, ratio: float = 0.02
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) unit normals in the camera frame, facing the camera, and (H, W) bool where
    they are defined (see the module docstring)."""
    P, valid = organised_points_camera(camera, depth_m)
    t_u, ok_u = _difference(P, valid, 1, ratio)
    t_v, ok_v = _difference(P, valid, 0, ratio)
    n = np.cross(t_u, t_v)
    ok = valid & ok_u & ok_v
    n = np.where(
        ok[..., None], n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12), 0.0
    )
    # Average over the 3x3 neighbours on the same surface (depth within the ratio).
    z = np.where(valid, P[..., 2], np.nan)
    H, W = z.shape
    zp = np.pad(z, 1, constant_values=np.nan)
    npad = np.pad(n, ((1, 1), (1, 1), (0, 0)))
    okp = np.pad(ok, 1)
    acc = np.zeros_like(n)
    for dv in range(3):
        for du in range(3):
            zn = zp[dv : dv + H, du : du + W]
            with np.errstate(invalid="ignore"):
                same = okp[dv : dv + H, du : du + W] & (np.abs(zn - z) <= ratio * z)
            acc += np.where(same[..., None], npad[dv : dv + H, du : du + W], 0.0)
    norm = np.linalg.norm(acc, axis=-1)
    ok &= norm > 1e-6
    n = acc / np.maximum(norm, 1e-12)[..., None]
    with np.errstate(invalid="ignore"):
        facing_away = np.sum(n * np.nan_to_num(P), axis=-1) > 0
    n[facing_away] *= -1.0
    return n, ok


def partial_cloud(
    view: RGBDView,
    object_id: int,
    rng: np.random.Generator,
    workspace: WorkspaceBox | None = None,
    config: CloudConfig = CloudConfig(),
) -> PartialCloud:
    """Back-project `view` into world points inside `workspace` (all valid pixels if None),
    with normals and the object mask (segmentation == `object_id`), and sub-sample uniformly
    to `config.n_points` (all points are kept when there are fewer; logged). Raises
    `InputError` if fewer than `config.min_points` valid points remain."""
    cam = view.camera
    if np.shape(view.depth_m) != (cam.height, cam.width):
        raise InputError(
            f"depth image {np.shape(view.depth_m)} does not match the camera's "
            f"{(cam.height, cam.width)}"
        )
    normals_cam, ok = depth_normals_camera(cam, view.depth_m, config.discontinuity_ratio)
    P, _ = organised_points_camera(cam, view.depth_m)
    v, u = np.nonzero(ok)
    R, t = np.asarray(cam.T_world_camera[:3, :3]), np.asarray(cam.T_world_camera[:3, 3])
    points = (R @ P[v, u].T).T + t
    normals = (R @ normals_cam[v, u].T).T
    if workspace is not None:
        keep = workspace.contains(points)
        v, u, points, normals = v[keep], u[keep], points[keep], normals[keep]
    n = len(points)
    if n < config.min_points:
        raise InputError(
            f"only {n} valid depth points in the workspace (need {config.min_points}); check "
            "that the camera looks at the table and the workspace box covers it"
        )
    if n > config.n_points:
        pick = np.sort(rng.choice(n, config.n_points, replace=False))
    else:
        log.info("partial cloud has %d points, fewer than %d: all kept", n, config.n_points)
        pick = np.arange(n)
    seg = np.asarray(view.segmentation)
    return PartialCloud(
        points_world=points[pick],
        normals_world=normals[pick],
        object_mask=seg[v[pick], u[pick]] == int(object_id),
        pixels_vu=np.stack([v[pick], u[pick]], axis=1),
        camera=cam,
        n_before_subsampling=n,
    )
