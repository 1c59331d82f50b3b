"""A fused point cloud as the plan's input (in place of RGB-D frames): the format, its
checks, and the object grid the contact model reads, made from the object's points.

Format (`load_cloud`): ``cloud.npz`` with ``points_world`` (N, 3) float metres, robot world
frame (z up), the scene as the robot fused it (the object, and optionally the table and
surroundings the grasp net should avoid); ``object_mask`` (N,) bool, the object's points
(from the robot's segmenter; default: every point is the object); optional
``workspace_lo_world`` / ``workspace_hi_world`` (3,) metres, the box the grasp net's cloud is
cropped to. Extra arrays (normals, colours) are ignored, so perceive's ``cloud.npz`` loads.

The object grid (`cloud_grid`): the object's points framed as the TSDF fusion frames them
(`voxelgrid.frame_cube`, same resolution and padding), the voxels they fall in closed by
three voxels (the gaps between the points and a thin wall's two sides; a mug's cavity and
handle opening stay open), a floor laid under the object's footprint where the scan has no
bottom (an object scanned on a table), the enclosed interior filled; normals from the
occupancy (no TSDF: ``tsdf`` is NaN, unobserved). Every check raises `InputError` with one line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contacthandover.errors import InputError
from contacthandover.plan.frames import check_workspace

MIN_OBJECT_POINTS = 50  # fewer object points than this cannot make a grid of the object
MAX_OBJECT_EXTENT_M = 1.0  # as `--object` meshes: a larger object is not in metres
MIN_OBJECT_EXTENT_M = 0.02


@dataclass(frozen=True)
class FusedCloud:
    """Checked cloud: ``points_world`` (N, 3) m, ``object_mask`` (N,) bool, the optional
    workspace box (3,) m."""

    points_world: np.ndarray
    object_mask: np.ndarray
    workspace_lo_world: np.ndarray | None = None
    workspace_hi_world: np.ndarray | None = None

    @property
    def object_points_world(self) -> np.ndarray:
        return self.points_world[self.object_mask]


def check_cloud(
    points_world, object_mask=None, workspace_lo_world=None, workspace_hi_world=None
) -> FusedCloud:
    """The `FusedCloud`, or `InputError` (one line) for a bad shape, non-finite points, a
    mask that does not match, too few object points or an object not in metres."""
    try:
        pts = np.asarray(points_world, float)
    except (TypeError, ValueError):
        raise InputError("cloud points_world must be an (N, 3) float array of metres") from None
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise InputError(f"cloud points_world must be (N, 3) metres, got shape {pts.shape}")
    if not np.isfinite(pts).all():
        bad = int((~np.isfinite(pts).all(1)).sum())
        raise InputError(f"cloud points_world has {bad} non-finite points; drop them first")
    mask = np.ones(len(pts), bool) if object_mask is None else np.asarray(object_mask)
    if mask.shape != (len(pts),):
        raise InputError(
            f"cloud object_mask {mask.shape} does not match the {len(pts)} points (N,)"
        )
    mask = mask.astype(bool)
    n = int(mask.sum())
    if n < MIN_OBJECT_POINTS:
        raise InputError(
            f"cloud has {n} object points (object_mask), need at least {MIN_OBJECT_POINTS}"
        )
    obj = pts[mask]
    extent = float(np.max(obj.max(0) - obj.min(0)))
    if extent > MAX_OBJECT_EXTENT_M or extent < MIN_OBJECT_EXTENT_M:
        raise InputError(
            f"cloud's object spans {extent:.3g} (outside {MIN_OBJECT_EXTENT_M}-"
            f"{MAX_OBJECT_EXTENT_M} m): not metres? millimetres need points * 0.001"
        )
    box = check_workspace(workspace_lo_world, workspace_hi_world)
    return FusedCloud(pts, mask, box[0], box[1])


def load_cloud(path: Path | str) -> FusedCloud:
    """`FusedCloud` of a ``cloud.npz`` (module docstring); `InputError` naming the problem."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"--cloud {path}: no such file")
    try:
        z = dict(np.load(path, allow_pickle=False))
    except Exception as exc:  # noqa: BLE001 - zip, pickle and format errors alike
        raise InputError(f"--cloud {path}: not a readable npz ({exc})") from None
    if "points_world" not in z:
        raise InputError(f"--cloud {path}: no 'points_world' array (N x 3 metres)")
    try:
        return check_cloud(
            z["points_world"],
            z.get("object_mask"),
            z.get("workspace_lo_world"),
            z.get("workspace_hi_world"),
        )
    except InputError as exc:
        raise InputError(f"--cloud {path}: {exc}") from None


def _floor(shell: np.ndarray) -> np.ndarray:
    """The shell with its lowest occupied layer (grid z = world z) filled under the object's
    footprint, the xy projection with its holes filled: a scan with no bottom gets one."""
    from scipy import ndimage

    zs = np.nonzero(shell.any((0, 1)))[0]
    footprint = ndimage.binary_fill_holes(shell.any(2))
    out = shell.copy()
    out[:, :, zs[0]] |= footprint
    return out


def cloud_grid(cloud: FusedCloud, config=None):
    """The `perception.grid.ObjectGrid` of the cloud's object points (module docstring)
    under ``config`` (a `perception.tsdf.TsdfConfig`: resolution, padding)."""
    from scipy import ndimage

    from contacthandover.perception.grid import ObjectGrid
    from contacthandover.perception.tsdf import TsdfConfig, _surface_normals
    from contacthandover.voxelgrid import frame_cube, surface_of

    config = config or TsdfConfig()
    pts = cloud.object_points_world
    frame = frame_cube(pts, config.resolution, config.pad_voxels)
    r = frame.resolution
    ijk = frame.points_to_indices(pts)
    ijk = np.clip(ijk, 0, r - 1)
    shell = np.zeros((r, r, r), bool)
    shell[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
    shell = ndimage.binary_closing(shell, iterations=3, border_value=0) | shell
    occupancy = ndimage.binary_fill_holes(_floor(shell))
    surface = surface_of(occupancy)
    surface_ijk = np.argwhere(surface)
    tsdf = np.full((r, r, r), np.nan, np.float32)  # nothing observed as a signed distance
    normals_grid = _surface_normals(tsdf, occupancy, surface_ijk)
    return ObjectGrid(
        occupancy=occupancy,
        surface=surface,
        frame=frame,
        surface_ijk=surface_ijk,
        points_world=frame.indices_to_points(surface_ijk),
        normals_world=normals_grid @ frame.T_frame_grid[:3, :3].T,
        tsdf=tsdf,
        views_used=(),
        views_skipped=(),
    )


def grasp_points(
    cloud: FusedCloud, rng: np.random.Generator, n_points: int
) -> tuple[np.ndarray, np.ndarray]:
    """(points_world (n, 3), object_mask (n,)): the grasp net's input, the cloud cropped to
    its workspace and sub-sampled uniformly to ``n_points`` (all kept when fewer)."""
    pts, mask = cloud.points_world, cloud.object_mask
    if cloud.workspace_lo_world is not None:
        keep = np.all((pts >= cloud.workspace_lo_world) & (pts <= cloud.workspace_hi_world), 1)
        pts, mask = pts[keep], mask[keep]
        if mask.sum() < MIN_OBJECT_POINTS:
            raise InputError(
                f"only {int(mask.sum())} object points inside the cloud's workspace box; "
                "does the box cover the object?"
            )
    if len(pts) > n_points:
        pick = np.sort(rng.choice(len(pts), n_points, replace=False))
        pts, mask = pts[pick], mask[pick]
    return pts, mask


def cloud_from_frames(frames) -> FusedCloud:
    """The `FusedCloud` of checked `plan.frames.Frames`: every fused frame's object pixels
    and the grasp frame's pixels inside the workspace (the scene around the object),
    back-projected into the world (what a robot's own fusion hands over)."""
    from contacthandover.perception.tsdf import backproject_world
    from contacthandover.plan.frames import OBJECT_ID, rgbd_views

    views = rgbd_views(frames.frames)
    obj = [
        backproject_world(v, (np.asarray(v.segmentation) == OBJECT_ID) & np.isfinite(v.depth_m))
        for v in views
    ]
    grasp = rgbd_views([frames.grasp])[0]
    scene = backproject_world(grasp, np.isfinite(grasp.depth_m))
    scene_mask = (np.asarray(grasp.segmentation) == OBJECT_ID)[np.isfinite(grasp.depth_m)]
    pts = np.concatenate([*obj, scene])
    mask = np.concatenate([np.ones(sum(map(len, obj)), bool), scene_mask])
    return check_cloud(pts, mask, frames.workspace_lo_world, frames.workspace_hi_world)
