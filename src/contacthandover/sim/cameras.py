"""Rendering PyBullet views into `RGBDView` records, with the OpenGL matrices built from the
`PinholeCamera` so that ``camera.project`` and the rendered pixels agree.

Conventions: ``T_world_camera`` uses opencv axes (x right, y down, z forward); pixel (u, v)
centres sit at integer + 0.5 (as `PinholeCamera.backproject` assumes); depth is metres along
the optical axis (z), ``inf`` where no surface was hit; segmentation is the body unique id,
-1 for background.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

from contacthandover.camera_model import PinholeCamera, RGBDView, intrinsics_from_fov
from contacthandover.sim.config import CaptureConfig
from contacthandover.transforms import invert, look_at

# opencv camera axes -> OpenGL camera axes (x right, y up, z backward).
_T_CV_GL = np.diag([1.0, -1.0, -1.0, 1.0])
_DEFAULT_CAPTURE = CaptureConfig()  # the default of the functions below


@dataclass(frozen=True)
class RenderConfig:
    """Near/far clipping planes (m) used for rendering and depth linearisation."""

    near_m: float = 0.02
    far_m: float = 10.0
    shadow: bool = False


def view_matrix(camera: PinholeCamera) -> list[float]:
    """PyBullet view matrix (16 floats, column-major) of ``camera.T_world_camera``."""
    T_gl_world = invert(np.asarray(camera.T_world_camera, float) @ _T_CV_GL)
    return T_gl_world.T.reshape(-1).tolist()


def projection_matrix(camera: PinholeCamera, near_m: float, far_m: float) -> list[float]:
    """PyBullet projection matrix (16 floats, column-major) reproducing ``camera.K``:
    a camera point (x, y, z) lands at ``u = fx x/z + cx``, ``v = fy y/z + cy`` (pixel units,
    pixel centres at integer + 0.5), row 0 at the top of the image."""
    K, w, h = np.asarray(camera.K, float), camera.width, camera.height
    fx, fy, cx, cy, s = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    # TinyRenderer samples pixel (i, j) at window coordinates (i, j) from the bottom-left,
    # not at pixel centres; shifting the principal point by half a pixel makes pixel
    # (u, v) of the returned image (row 0 at the top) sample the point u + 0.5, v + 0.5.
    cx, cy = cx - 0.5, cy + 0.5
    n, f = near_m, far_m
    P = np.zeros((4, 4))
    P[0, 0] = 2 * fx / w
    P[0, 1] = -2 * s / w
    P[0, 2] = 1 - 2 * cx / w
    P[1, 1] = 2 * fy / h
    P[1, 2] = 2 * cy / h - 1
    P[2, 2] = -(f + n) / (f - n)
    P[2, 3] = -2 * f * n / (f - n)
    P[3, 2] = -1.0
    return P.T.reshape(-1).tolist()


def linearise_depth(buffer: np.ndarray, near_m: float, far_m: float) -> np.ndarray:
    """OpenGL depth buffer values in [0, 1] -> metric z along the optical axis (inf at 1)."""
    d = np.asarray(buffer, float)
    z = 2 * far_m * near_m / ((far_m + near_m) - (2 * d - 1) * (far_m - near_m))
    return np.where(d >= 1.0 - 1e-7, np.inf, z)


def render(client: int, camera: PinholeCamera, config: RenderConfig = RenderConfig()) -> RGBDView:
    """Render RGB, linear depth and body segmentation with the CPU TinyRenderer."""
    _, _, rgba, depth, seg = pb.getCameraImage(
        camera.width,
        camera.height,
        viewMatrix=view_matrix(camera),
        projectionMatrix=projection_matrix(camera, config.near_m, config.far_m),
        renderer=pb.ER_TINY_RENDERER,
        shadow=int(config.shadow),
        physicsClientId=client,
    )
    rgba = np.asarray(rgba, np.uint8).reshape(camera.height, camera.width, 4)
    depth = np.asarray(depth, float).reshape(camera.height, camera.width)
    seg = np.asarray(seg, np.int64).reshape(camera.height, camera.width)
    seg = np.where(seg < 0, -1, seg)
    return RGBDView(
        rgb=np.ascontiguousarray(rgba[..., :3]),
        depth_m=linearise_depth(depth, config.near_m, config.far_m),
        segmentation=seg,
        camera=camera,
    )


def camera_looking_at(
    eye_world: np.ndarray,
    target_world: np.ndarray,
    width: int = 320,
    height: int = 240,
    fov_y_deg: float = 45.0,
) -> PinholeCamera:
    """A camera at `eye_world` (3,) m looking at `target_world` (3,) m, world z up."""
    return PinholeCamera(
        intrinsics_from_fov(width, height, fov_y_deg),
        width,
        height,
        look_at(np.asarray(eye_world, float), np.asarray(target_world, float)),
    )


def capture_cameras(
    table_centre_world: np.ndarray,
    table_top_height_m: float,
    target_world: np.ndarray,
    config: CaptureConfig = _DEFAULT_CAPTURE,
) -> list[PinholeCamera]:
    """Ring cameras around the table centre (x, y), ring by ring, azimuth 0 (+x) first, counter
    clockwise; each looks at `target_world` (3,) m (the table centre or the object)."""
    cx, cy = float(table_centre_world[0]), float(table_centre_world[1])
    cams = []
    for dz in config.ring_heights_m:
        for k in range(config.n_per_ring):
            az = 2 * np.pi * k / config.n_per_ring
            eye = np.array(
                [
                    cx + config.radius_m * np.cos(az),
                    cy + config.radius_m * np.sin(az),
                    table_top_height_m + dz,
                ]
            )
            cams.append(
                camera_looking_at(eye, target_world, config.width, config.height, config.fov_y_deg)
            )
    return cams


# Fetch head camera (PrimeSense Carmine): 640x480 at fx = fy = 554.25 px -> vertical FoV.
FETCH_HEAD_FOV_Y_DEG = float(np.rad2deg(2 * np.arctan(240 / 554.25)))
