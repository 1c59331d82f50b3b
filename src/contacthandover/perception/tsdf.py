"""Fuse segmented RGB-D views into the object's 64^3 grid: TSDF, solid occupancy, surface.

Vectorised numpy (no Open3D): 64^3 voxels x 16 views is 4 M projections, a fraction of a
second, and it keeps the install free of Open3D's large wheel and its ``libusb`` system
dependency. Per view every voxel centre is projected into the image and compared with the
depth of the pixel centres around the projection (a 2r x 2r window, r >= 1 the radius of
the voxel cube's circumscribed sphere in pixels, rounded), with a depth slack `tol` of half
the cube's diagonal: the tests are conservative, a voxel survives while the surface could
pass anywhere through its cube, which is how the training grids are voxelized:

* **supported**: some *object* pixel of the footprint sees a surface at or in front of the
  voxel (``z_voxel + tol >= depth``): the voxel may be inside the object;
* **carved** (seen free): not supported, and some pixel of the footprint -- of any body, or
  background -- lets its ray reach the voxel's depth (``depth >= z_voxel - tol``): the ray
  passed the voxel, or ended there on another body, without meeting the object;
* otherwise the voxel is hidden behind another body (table, robot) in this view: no vote.

**Solid occupancy** = supported in at least one view, carved in at most
`TsdfConfig.max_carving_views` views, and not below the supporting plane. This is space
carving with depth: table pixels around and behind the object carve free space even though
they are not object pixels, while surfaces in front of the object (occluders) only hide it.
The one region no view can carve is the shadow of the object under the table top; the
supporting plane, fitted (RANSAC) to the non-object points around the object, removes it.

The **TSDF** (truncation `truncation_voxels`) is fused from the centre pixel of each voxel:
object pixels give ``clip((depth - z) / trunc, -1, 1)`` where ``depth - z > -trunc``; other
pixels whose ray reaches the voxel count as free (+1). Surface normals are the normalised
TSDF gradient, oriented by (and where the TSDF is unobserved replaced with) the gradient of
the smoothed occupancy, so they always point out of the solid.

**Grid framing** (the rule the contact model's training grids share): `voxelgrid.frame_cube`
applied to the back-projected object pixels of all used views -- a cube centred on their
axis-aligned bounding box (world axes), edge = largest extent x 64 / 58.

Bad input: depth that is NaN, zero, negative or +inf on a body (inf is valid only as
background, segmentation -1) is ignored; views with fewer than `min_object_pixels` valid
object pixels are skipped (``ObjectGrid.views_skipped``); no usable view raises `InputError`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from contacthandover.camera_model import RGBDView
from contacthandover.errors import InputError
from contacthandover.perception.grid import ObjectGrid
from contacthandover.transforms import invert
from contacthandover.voxelgrid import PAD_VOXELS, RESOLUTION, GridFrame, frame_cube, surface_of

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TsdfConfig:
    """Fusion settings; lengths are in voxels of the object's grid. Checked on creation: a
    4..256 grid with room left by the padding, positive truncation and footprint, tolerances
    and margins >= 0, counts >= 0 (a plane needs >= 3 inliers, within ``max_plane_points``)."""

    resolution: int = RESOLUTION
    pad_voxels: int = PAD_VOXELS
    truncation_voxels: float = 3.0
    # Conservative tests (a voxel stays while the surface may pass anywhere through its cube):
    # depth slack = half the cube's diagonal, footprint = the cube's circumscribed sphere.
    carve_tolerance_voxels: float = 0.866  # depth slack of the supported / carved tests
    footprint_scale: float = 1.732  # footprint radius = scale x half the voxel's size in px
    max_carving_views: int = 0  # >0 tolerates that many views wrongly seeing through a voxel
    min_object_pixels: int = 20  # views with fewer valid object pixels are skipped
    support_plane: bool = True  # cut the object's shadow below a fitted supporting plane
    plane_tolerance_voxels: float = 0.5  # voxel centres this far below the plane stay solid
    plane_search_margin: float = 0.25  # non-object points within the cube grown by this share
    min_plane_inliers: int = 200
    ransac_iterations: int = 100
    max_plane_points: int = 5000

    def __post_init__(self) -> None:
        if not 4 <= self.resolution <= 256:
            raise InputError(f"TsdfConfig.resolution must be 4..256 voxels, got {self.resolution}")
        if not 0 <= 2 * self.pad_voxels < self.resolution:
            raise InputError(
                f"TsdfConfig.pad_voxels must be >= 0 and leave room in the {self.resolution}^3 "
                f"grid, got {self.pad_voxels}"
            )
        for name in ("truncation_voxels", "footprint_scale"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"TsdfConfig.{name} must be a finite number > 0, got {v}")
        for name in ("carve_tolerance_voxels", "plane_tolerance_voxels", "plane_search_margin"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"TsdfConfig.{name} must be a finite number >= 0, got {v}")
        for name, low in (
            ("max_carving_views", 0),
            ("min_object_pixels", 0),
            ("min_plane_inliers", 3),
            ("ransac_iterations", 1),
        ):
            if getattr(self, name) < low:
                raise InputError(f"TsdfConfig.{name} must be >= {low}, got {getattr(self, name)}")
        if self.max_plane_points < self.min_plane_inliers:
            raise InputError(
                f"TsdfConfig.max_plane_points {self.max_plane_points} is below min_plane_inliers "
                f"{self.min_plane_inliers}: the supporting plane could never be found"
            )


@dataclass(frozen=True)
class _ViewData:
    index: int
    view: RGBDView
    object_valid: np.ndarray  # (H, W) bool
    valid: np.ndarray  # (H, W) bool: finite positive depth
    background: np.ndarray  # (H, W) bool: segmentation -1 and depth inf


def _check_view(i: int, view: RGBDView) -> None:
    if not isinstance(view, RGBDView):
        raise InputError(f"view {i} is a {type(view).__name__}, expected an RGBDView")
    cam = view.camera
    shape = (cam.height, cam.width)
    if np.shape(view.depth_m) != shape or np.shape(view.segmentation) != shape:
        raise InputError(
            f"view {i}: depth {np.shape(view.depth_m)} / segmentation "
            f"{np.shape(view.segmentation)} do not match the camera's {shape} image"
        )
    T = np.asarray(cam.T_world_camera, float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.all(np.isfinite(cam.K)):
        raise InputError(f"view {i}: camera pose or intrinsics are not finite 4x4 / 3x3")


def _prepare(views: Sequence[RGBDView], object_id: int, config: TsdfConfig):
    used, skipped = [], []
    for i, view in enumerate(views):
        _check_view(i, view)
        depth = np.asarray(view.depth_m, float)
        seg = np.asarray(view.segmentation)
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(depth) & (depth > 0)
        background = (seg == -1) & np.isposinf(depth)
        obj = valid & (seg == object_id)
        if np.count_nonzero(obj) < config.min_object_pixels:
            skipped.append(i)
            continue
        used.append(_ViewData(i, view, obj, valid, background))
    return used, skipped


def fit_support_plane(
    points: np.ndarray,
    object_points: np.ndarray,
    tolerance_m: float,
    min_inliers: int,
    iterations: int,
    rng: np.random.Generator,
) -> np.ndarray | None:
    """RANSAC plane through (N, 3) non-object points that has the (M, 3) object points on one
    side (99 %). Returns (4,) ``(n, d)``, ``n`` unit towards the object, or None."""
    if len(points) < max(3, min_inliers):
        return None
    tri = points[rng.integers(0, len(points), size=(iterations, 3))]  # (I, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    good = norm > 1e-12
    if not np.any(good):
        return None
    n, a = n[good] / norm[good, None], tri[good, 0]
    offsets = np.sum(n * a, axis=1)
    counts = np.count_nonzero(
        np.abs(n @ np.ascontiguousarray(points.T) - offsets[:, None]) < tolerance_m, axis=1
    )
    best = int(np.argmax(counts))
    if counts[best] < min_inliers:
        return None
    n, a = n[best], a[best]
    inl = points[np.abs((points - a) @ n) < tolerance_m]
    centre = inl.mean(axis=0)  # least-squares refit on the inliers
    n = np.linalg.svd(inl - centre, full_matrices=False)[2][-1]
    side = (object_points - centre) @ n
    if np.median(side) < 0:
        n = -n
        side = -side
    if np.mean(side >= -tolerance_m) < 0.99:
        return None  # the plane cuts through the object: not a support
    return np.append(n, -n @ centre)


def _support_plane(used, frame: GridFrame, object_points, config, rng):
    edge = frame.voxel_size_m * frame.resolution
    lo = frame.T_frame_grid[:3, 3] - config.plane_search_margin * edge
    hi = lo + (1 + 2 * config.plane_search_margin) * edge
    pts = []
    for vd in used:
        sparse = np.zeros_like(vd.valid)
        sparse[::3, ::3] = True  # every 9th pixel is plenty for a plane
        p = backproject_world(vd.view, sparse & vd.valid & ~vd.object_valid)
        pts.append(p[np.all((p >= lo) & (p <= hi), axis=1)])
    pts = np.concatenate(pts)
    if len(pts) > config.max_plane_points:
        pts = pts[rng.choice(len(pts), config.max_plane_points, replace=False)]
    tol = config.plane_tolerance_voxels * frame.voxel_size_m
    return fit_support_plane(
        pts, object_points, tol, config.min_plane_inliers, config.ransac_iterations, rng
    )


def backproject_world(view: RGBDView, mask: np.ndarray) -> np.ndarray:
    """(M, 3) world points (m) of the pixels in `mask` (H, W) bool (their depth must be valid):
    `PinholeCamera.backproject`, written to avoid numpy's slow (N, 3) @ (3, 3) path."""
    cam = view.camera
    v, u = np.nonzero(mask)
    z = np.asarray(view.depth_m, float)[v, u]
    x = (u + 0.5 - cam.K[0, 2]) / cam.K[0, 0] * z
    y = (v + 0.5 - cam.K[1, 2]) / cam.K[1, 1] * z
    T = np.asarray(cam.T_world_camera, float)
    return (T[:3, :3] @ np.stack([x, y, z]) + T[:3, 3:4]).T


def _footprint_radius(vd: _ViewData, voxel_size_m: float, scale: float) -> int:
    """Half-width (pixels, >= 1) of the window of pixel centres a voxel's rays go through."""
    depth = vd.view.depth_m[vd.object_valid]
    f = float(vd.view.camera.K[0, 0])
    return max(1, int(round(scale * 0.5 * voxel_size_m * f / float(np.median(depth)))))


def _window_reduce(image: np.ndarray, r: int, neutral: float, reduce) -> np.ndarray:
    """(H+1, W+1) map: entry (a, b) reduces `image` over rows a-r .. a+r-1 and columns
    b-r .. b+r-1 (out-of-image pixels count as `neutral`). For a point (u, v) in pixels, entry
    (floor(v - 0.5) + 1, floor(u - 0.5) + 1) covers the 2r x 2r pixel centres around it."""
    padded = np.pad(image, r, constant_values=neutral)
    h, w = image.shape[0] + 1, image.shape[1] + 1
    rows = reduce.reduce([padded[k : k + h] for k in range(2 * r)])
    return reduce.reduce([rows[:, k : k + w] for k in range(2 * r)])


@dataclass(frozen=True)
class _Maps:
    """Per-view arrays, flattened row-major: depth, object mask, reach depth (how far each
    ray got: depth, inf for background, -inf for invalid), and their window reductions."""

    T_cw: np.ndarray
    K: np.ndarray
    W: int
    H: int
    depth: np.ndarray
    object_valid: np.ndarray
    d_reach: np.ndarray
    obj_min: np.ndarray  # (H+1)*(W+1): nearest object depth among the window's pixels
    reach_max: np.ndarray  # (H+1)*(W+1): farthest reach among the window's pixels


def _view_maps(vd: _ViewData, voxel_size_m: float, footprint_scale: float) -> _Maps:
    depth = np.asarray(vd.view.depth_m, np.float32)
    H, W = depth.shape
    d_obj = np.where(vd.object_valid, depth, np.float32(np.inf))
    d_reach = np.where(vd.valid, depth, np.where(vd.background, np.inf, -np.inf)).astype(np.float32)
    r = _footprint_radius(vd, voxel_size_m, footprint_scale)
    return _Maps(
        T_cw=invert(vd.view.camera.T_world_camera),
        K=np.asarray(vd.view.camera.K, float),
        W=W,
        H=H,
        depth=depth.ravel(),
        object_valid=vd.object_valid.ravel(),
        d_reach=d_reach.ravel(),
        obj_min=_window_reduce(d_obj, r, np.inf, np.minimum).ravel(),
        reach_max=_window_reduce(d_reach, r, -np.inf, np.maximum).ravel(),
    )


def _project(m: _Maps, C: np.ndarray):
    """Project (3, n) float32 voxel centres (world). Returns their depth z, pixel coordinates
    u, v (float32) and whether each lands in front of the camera inside the image."""
    R, t, K = m.T_cw[:3, :3].astype(np.float32), m.T_cw[:3, 3].astype(np.float32), m.K
    x = R[0, 0] * C[0] + R[0, 1] * C[1] + R[0, 2] * C[2] + t[0]
    y = R[1, 0] * C[0] + R[1, 1] * C[1] + R[1, 2] * C[2] + t[1]
    z = R[2, 0] * C[0] + R[2, 1] * C[1] + R[2, 2] * C[2] + t[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = 1.0 / np.maximum(z, np.float32(1e-6))
        x *= inv_z
        y *= inv_z
        u = np.float32(K[0, 0]) * x + np.float32(K[0, 1]) * y + np.float32(K[0, 2])
        v = np.float32(K[1, 1]) * y + np.float32(K[1, 2])
        ok = (z > 1e-6) & (u >= 0) & (u < m.W) & (v >= 0) & (v < m.H)
    return z, u, v, ok


def _window_index(m: _Maps, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Flat index into the (H+1, W+1) window maps for pixel coordinates u, v."""
    a = np.clip(np.floor(v - 0.5).astype(np.int64) + 1, 0, m.H)
    b = np.clip(np.floor(u - 0.5).astype(np.int64) + 1, 0, m.W)
    return a * (m.W + 1) + b


def _pixel_index(m: _Maps, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Flat row-major index of the pixel containing u, v (clipped into the image)."""
    a = np.clip(v.astype(np.int64), 0, m.H - 1)
    b = np.clip(u.astype(np.int64), 0, m.W - 1)
    return a * m.W + b


def _voxel_centres_T(frame: GridFrame) -> np.ndarray:
    """(3, R^3) voxel centres in the parent frame (column per voxel, C order of ijk)."""
    r = np.arange(frame.resolution, dtype=float)
    ijk = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=0).reshape(3, -1)
    T = frame.T_frame_grid
    return T[:3, :3] @ ((ijk + 0.5) * frame.voxel_size_m) + T[:3, 3:4]


def _usable_views(
    views: list[RGBDView], object_id: int, config: TsdfConfig
) -> tuple[list[_ViewData], list[int]]:
    """The views showing the object (checked, with their masks) and the indices of those
    skipped; `InputError` when there is no view or none shows the object."""
    if not views:
        raise InputError("no views to fuse; render the capture views first")
    used, skipped = _prepare(views, int(object_id), config)
    if not used:
        raise InputError(
            f"object body {object_id} is visible in none of the {len(views)} views (each has "
            f"fewer than {config.min_object_pixels} valid object pixels); check the object id "
            "and that the cameras look at the object"
        )
    if skipped:
        log.info(
            "fusion skipped %d of %d views without the object: %s",
            len(skipped),
            len(views),
            skipped,
        )
    return used, skipped


@dataclass(frozen=True)
class _FusionGrid:
    """The grid being fused: its ``frame``, ``centres_T`` (3, N) world voxel centres (m,
    N = R^3, C order of ijk), the per-view ``maps``, the depth slack ``tol`` of the
    supported / carved tests and the TSDF truncation ``trunc`` (both m)."""

    frame: GridFrame
    centres_T: np.ndarray
    maps: list[_Maps]
    tol: float
    trunc: float


def _plane_cut(
    used: list[_ViewData],
    grid: _FusionGrid,
    object_points: np.ndarray,
    config: TsdfConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray | None, np.ndarray]:
    """The supporting plane (4,) ``(n, d)`` world (None: none fitted or none asked for) and
    the flat indices (into N) of the voxels not below it, where carving starts;
    ``object_points`` (M, 3) world."""
    plane = None
    alive = np.arange(grid.centres_T.shape[1])
    if config.support_plane:
        plane = _support_plane(used, grid.frame, object_points, config, rng)
        if plane is None:
            log.info("no supporting plane found under the object; none cut")
        else:
            height = plane[:3] @ grid.centres_T + plane[3]
            alive = np.flatnonzero(
                height >= -config.plane_tolerance_voxels * grid.frame.voxel_size_m
            )
    return plane, alive


def _carve(grid: _FusionGrid, alive: np.ndarray, config: TsdfConfig) -> np.ndarray:
    """(R, R, R) bool solid occupancy: of the voxels ``alive`` (flat indices), those
    supported in at least one view and carved in at most ``max_carving_views`` (space
    carving over the survivors; most die in the first views)."""
    tol = grid.tol
    C = grid.centres_T[:, alive].astype(np.float32)
    carved = np.zeros(len(alive), np.int16)
    supported = np.zeros(len(alive), np.int16)
    for m in grid.maps:
        z, u, v, ok = _project(m, C)
        win = _window_index(m, u, v)
        sup = ok & (z + tol >= m.obj_min[win])
        supported += sup
        carved += ok & ~sup & (m.reach_max[win] >= z - tol)
        keep = carved <= config.max_carving_views
        if np.count_nonzero(keep) < 0.8 * len(keep):  # compact the survivors
            C, alive, carved, supported = C[:, keep], alive[keep], carved[keep], supported[keep]
    solid = alive[(carved <= config.max_carving_views) & (supported >= 1)]
    R = config.resolution
    occupancy = np.zeros(grid.centres_T.shape[1], bool)
    occupancy[solid] = True
    return occupancy.reshape(R, R, R)


def _fuse_tsdf(grid: _FusionGrid, occupancy: np.ndarray, config: TsdfConfig) -> np.ndarray:
    """(R, R, R) float32 TSDF (in [-1, 1], truncation units; NaN where unobserved), fused
    from each voxel's centre pixel in a band around the surface of ``occupancy`` (R, R, R)
    bool (enough for the normals; NaN outside the band)."""
    tol, trunc = grid.tol, grid.trunc
    R = config.resolution
    grow = int(np.ceil(config.truncation_voxels)) + 1
    band = ndimage.binary_dilation(occupancy, iterations=grow) & ~ndimage.binary_erosion(
        occupancy, iterations=grow
    )
    band_idx = np.flatnonzero(band)
    C = grid.centres_T[:, band_idx].astype(np.float32)
    tsdf_sum = np.zeros(len(band_idx), np.float32)
    weight = np.zeros(len(band_idx), np.float32)
    for m in grid.maps:
        z, u, v, ok = _project(m, C)
        pix = _pixel_index(m, u, v)
        is_obj = m.object_valid[pix]
        with np.errstate(invalid="ignore"):
            sdf = m.depth[pix] - z
            upd_obj = ok & is_obj & (sdf > -trunc)
            upd_free = ok & ~is_obj & (m.d_reach[pix] >= z - tol)
        tsdf_sum += np.where(upd_obj, np.clip(sdf / trunc, -1.0, 1.0), upd_free)
        weight += upd_obj | upd_free
    tsdf_flat = np.full(grid.centres_T.shape[1], np.nan, np.float32)
    with np.errstate(invalid="ignore", divide="ignore"):
        tsdf_flat[band_idx] = np.where(weight > 0, tsdf_sum / weight, np.nan)
    return tsdf_flat.reshape(R, R, R)


def fuse_object(
    views: Sequence[RGBDView],
    object_id: int,
    config: TsdfConfig = TsdfConfig(),
    rng: np.random.Generator | None = None,
) -> ObjectGrid:
    """Fuse RGB-D views (depth, segmentation, cameras) into the grid of body `object_id`.

    `rng` drives the support-plane RANSAC (default: a fixed seed, so fusion is
    deterministic). Returns an `ObjectGrid` (world frame). Raises `InputError` when no view
    shows the object.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    used, skipped = _usable_views(list(views), object_id, config)
    object_points = np.concatenate([backproject_world(vd.view, vd.object_valid) for vd in used])
    frame = frame_cube(object_points, config.resolution, config.pad_voxels)
    s = frame.voxel_size_m
    grid = _FusionGrid(
        frame=frame,
        centres_T=_voxel_centres_T(frame),
        maps=[_view_maps(vd, s, config.footprint_scale) for vd in used],
        tol=config.carve_tolerance_voxels * s,
        trunc=config.truncation_voxels * s,
    )
    plane, alive = _plane_cut(used, grid, object_points, config, rng)
    occupancy = _carve(grid, alive, config)
    tsdf = _fuse_tsdf(grid, occupancy, config)
    surface = surface_of(occupancy)
    ijk = np.argwhere(surface)
    normals_grid = _surface_normals(tsdf, occupancy, ijk)
    normals_world = normals_grid @ frame.T_frame_grid[:3, :3].T
    return ObjectGrid(
        occupancy=occupancy,
        surface=surface,
        frame=frame,
        surface_ijk=ijk,
        points_world=frame.indices_to_points(ijk),
        normals_world=normals_world,
        tsdf=tsdf,
        views_used=tuple(vd.index for vd in used),
        views_skipped=tuple(skipped),
        support_plane=plane,
    )


def _unit(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.linalg.norm(g, axis=1, keepdims=True)
    return g / np.maximum(norm, 1e-12), norm[:, 0]


def _surface_normals(tsdf: np.ndarray, occupancy: np.ndarray, ijk: np.ndarray) -> np.ndarray:
    """(M, 3) unit outward normals (grid axes) at surface voxels `ijk`: the TSDF gradient
    where the TSDF around the voxel was observed and agrees with the occupancy's outward
    direction, else the gradient of the smoothed occupancy."""
    if len(ijk) == 0:
        return np.zeros((0, 3))
    outside = ndimage.gaussian_filter(np.where(occupancy, -1.0, 1.0), sigma=1.0, mode="nearest")
    g_occ = np.stack([g[tuple(ijk.T)] for g in np.gradient(outside)], axis=1)
    n_occ, norm_occ = _unit(g_occ)
    observed = np.isfinite(tsdf)
    field = np.where(observed, tsdf, np.where(occupancy, -1.0, 1.0))
    field = ndimage.gaussian_filter(field, sigma=0.5, mode="nearest")
    g_tsdf = np.stack([g[tuple(ijk.T)] for g in np.gradient(field)], axis=1)
    n_tsdf, norm_tsdf = _unit(g_tsdf)
    seen = ndimage.minimum_filter(observed.astype(np.uint8), size=3, mode="nearest")
    use_tsdf = seen[tuple(ijk.T)].astype(bool) & (norm_tsdf > 1e-6)
    use_tsdf &= np.sum(n_tsdf * n_occ, axis=1) > 0.0
    normals = np.where(use_tsdf[:, None], n_tsdf, n_occ)
    bad = ~use_tsdf & (norm_occ < 1e-9)
    normals[bad] = (0.0, 0.0, 1.0)  # isolated voxel with no preferred direction
    return normals
