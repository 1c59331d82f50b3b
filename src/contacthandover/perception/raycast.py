"""A tiny ray-casting renderer of triangle meshes into `RGBDView` records.

It stands in for the simulator where an exact, independent depth image is wanted: tests of
the fusion against analytic shapes and the sim-free variant of the perception benchmark.
Each ray goes through a pixel centre (integer + 0.5, as `PinholeCamera` assumes); depth is
metres along the optical axis, ``inf`` where no mesh is hit; segmentation is the id given to
each mesh, -1 for background.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh

from contacthandover.camera_model import PinholeCamera, RGBDView


def pixel_rays_world(camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Ray origin (3,) and (H*W, 3) unit directions (world, row-major) through pixel centres."""
    v, u = np.mgrid[0 : camera.height, 0 : camera.width]
    x = (u.ravel() + 0.5 - camera.K[0, 2]) / camera.K[0, 0]
    y = (v.ravel() + 0.5 - camera.K[1, 2]) / camera.K[1, 1]
    d_cam = np.stack([x, y, np.ones_like(x)], axis=1)
    d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
    R = camera.T_world_camera[:3, :3]
    return camera.T_world_camera[:3, 3].copy(), d_cam @ R.T


def _intersector(mesh: trimesh.Trimesh):
    try:
        from trimesh.ray.ray_pyembree import RayMeshIntersector

        return RayMeshIntersector(mesh)
    except Exception:  # noqa: BLE001 - embreex missing: trimesh's slower pure-python caster
        from trimesh.ray.ray_triangle import RayMeshIntersector

        return RayMeshIntersector(mesh)


def render_meshes(meshes: Sequence[tuple[int, trimesh.Trimesh]], camera: PinholeCamera) -> RGBDView:
    """Render ``(body_id, mesh_world)`` pairs (world-frame meshes) from `camera`.

    Returns an `RGBDView`: depth (H, W) metres along the optical axis (inf on background),
    segmentation (H, W) int64 body ids (-1 background), rgb a grey Lambert shading.
    """
    if not meshes:
        raise ValueError("render_meshes needs at least one mesh")
    ids = np.concatenate([np.full(len(m.faces), i, np.int64) for i, m in meshes])
    scene = trimesh.util.concatenate([m for _, m in meshes])
    origin, dirs = pixel_rays_world(camera)
    origins = np.broadcast_to(origin, dirs.shape)
    locations, ray_idx, tri_idx = _intersector(scene).intersects_location(
        origins, dirs, multiple_hits=False
    )
    n = camera.height * camera.width
    depth = np.full(n, np.inf)
    seg = np.full(n, -1, np.int64)
    shade = np.zeros(n)
    z_axis = camera.T_world_camera[:3, 2]
    if len(ray_idx):
        depth[ray_idx] = (locations - origin) @ z_axis
        seg[ray_idx] = ids[tri_idx]
        shade[ray_idx] = np.abs(np.sum(scene.face_normals[tri_idx] * dirs[ray_idx], axis=1))
    rgb = np.repeat((40 + 200 * shade).astype(np.uint8)[:, None], 3, axis=1)
    shape = (camera.height, camera.width)
    return RGBDView(rgb.reshape(*shape, 3), depth.reshape(shape), seg.reshape(shape), camera)
