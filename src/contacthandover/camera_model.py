"""Pinhole camera model and the RGB-D view record shared by sim, perception and metrics.

Axis convention ``"opencv"``: camera x right, y down, z forward; pixel (u, v) with u along
image columns, v along rows; pixel centres at integer + 0.5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contacthandover.transforms import apply


def intrinsics_from_fov(width: int, height: int, fov_y_deg: float) -> np.ndarray:
    """3x3 K for a vertical field of view (degrees), principal point at the image centre."""
    f = 0.5 * height / np.tan(np.deg2rad(fov_y_deg) / 2)
    return np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics ``K`` (3x3, pixels), image size and pose ``T_world_camera`` (opencv axes)."""

    K: np.ndarray
    width: int
    height: int
    T_world_camera: np.ndarray

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world points -> (N, 2) pixel coordinates (u, v) and (N,) depth z (m).
        Points behind the camera get depth <= 0."""
        T_cw = np.linalg.inv(self.T_world_camera)
        p = apply(T_cw, points_world)
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (p[:, :2] / z[:, None]) @ self.K[:2, :2].T + self.K[:2, 2]
        return uv, z

    def backproject(self, depth_m: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """(H, W) metric depth -> (M, 3) world points of the valid pixels (finite, > 0, and
        inside `mask` if given), in row-major pixel order."""
        depth_m = np.asarray(depth_m, float)
        valid = np.isfinite(depth_m) & (depth_m > 0)
        if mask is not None:
            valid &= mask.astype(bool)
        v, u = np.nonzero(valid)
        z = depth_m[v, u]
        x = (u + 0.5 - self.K[0, 2]) / self.K[0, 0] * z
        y = (v + 0.5 - self.K[1, 2]) / self.K[1, 1] * z
        p_cam = np.stack([x, y, z], axis=1)
        return apply(self.T_world_camera, p_cam)

    def to_json(self) -> dict:
        return {
            "T_world_camera": self.T_world_camera.tolist(),
            "K": self.K.tolist(),
            "width": int(self.width),
            "height": int(self.height),
            "axes": "opencv",
        }


@dataclass(frozen=True)
class RGBDView:
    """One rendered view: ``rgb`` (H, W, 3) uint8, ``depth_m`` (H, W) float metres along the
    optical axis (inf where nothing was hit), ``segmentation`` (H, W) int body unique ids
    (-1 for background), and the camera."""

    rgb: np.ndarray
    depth_m: np.ndarray
    segmentation: np.ndarray
    camera: PinholeCamera
