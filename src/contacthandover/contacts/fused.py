"""Fused perception grids of the contact objects as training and evaluation inputs.

The contact model meets TSDF-fused grids in the pipeline (world-aligned, framed around what
the cameras saw, with fusion's blur and holes), not the mesh voxelizations its labels live
on. `FusedGrid` is one such grid cached on disk with the object's true pose, and
`fused_labels` carries every participant's labels from the mesh-frame surface voxels of an
`ObjectExample` onto the fused grid's surface voxels (nearest ground-truth surface voxel,
within a distance), so the model can be trained and scored on exactly the inputs it meets.

The grids are rendered by ``scripts/cache_fused_grids.py`` (the simulator lives in `sim/`,
which this stage does not import).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from contacthandover.errors import InputError
from contacthandover.storage import CACHE_READ_ERRORS, load_npz_checked, save_npz_atomic
from contacthandover.voxelgrid import GridFrame

IGNORE = 2
TRAIN_SEED_START = 1000  # seeds 0.. are the benchmark's poses: kept for evaluation


def default_cache_dir() -> Path:
    """``<user cache>/contacthandover/fused_grids`` (outside the repository)."""
    from contacthandover import assets

    return assets.cache_dir() / "fused_grids"


def fused_path(root: Path, object_name: str, seed: int) -> Path:
    return Path(root) / object_name.replace(":", "_") / f"seed{int(seed):04d}.npz"


@dataclass(frozen=True)
class FusedGrid:
    """One fused grid of an object resting at the pose of ``seed``.

    ``occupancy`` (R, R, R) bool; ``surface_ijk`` (M, 3) int16 surface voxels; ``frame``
    world <- grid; ``T_world_obj`` 4x4 the object's (mesh frame's) true pose; ``yaw_rad`` the
    seed's drop yaw.
    """

    object_name: str
    seed: int
    occupancy: np.ndarray
    surface_ijk: np.ndarray
    frame: GridFrame
    T_world_obj: np.ndarray
    yaw_rad: float

    @property
    def surface(self) -> np.ndarray:
        s = np.zeros(self.occupancy.shape, bool)
        i, j, k = self.surface_ijk.T.astype(np.int64)
        s[i, j, k] = True
        return s

    @classmethod
    def from_object_grid(cls, name: str, seed: int, grid, T_world_obj, yaw_rad: float):
        return cls(
            name,
            int(seed),
            np.asarray(grid.occupancy, bool),
            np.asarray(grid.surface_ijk, np.int16),
            grid.frame,
            np.asarray(T_world_obj, float),
            float(yaw_rad),
        )

    def save(self, path: Path) -> Path:
        return save_npz_atomic(
            path,
            object_name=self.object_name,
            seed=self.seed,
            occupancy=np.packbits(self.occupancy),
            shape=np.array(self.occupancy.shape),
            surface_ijk=self.surface_ijk,
            T_world_grid=self.frame.T_frame_grid,
            voxel_size_m=self.frame.voxel_size_m,
            T_world_obj=self.T_world_obj,
            yaw_rad=self.yaw_rad,
        )

    @classmethod
    def load(cls, path: Path) -> FusedGrid:
        """The grid saved at ``path``; `InputError` naming the file and the fix when it is
        unreadable, cut short, lacks a key or holds inconsistent arrays."""
        try:
            with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
                return _grid_from_arrays({k: z[k] for k in z.files})
        except CACHE_READ_ERRORS as exc:
            raise InputError(
                f"unreadable fused grid {path} ({type(exc).__name__}); delete it and re-run "
                "scripts/cache_fused_grids.py"
            ) from exc

    @classmethod
    def load_checked(cls, path: Path, action: str = "rebuilding it") -> FusedGrid | None:
        """The grid cached at ``path``, or None when it is missing or damaged (one warning
        line naming the file and ``action`` then, `storage.load_npz_checked`)."""
        return load_npz_checked(path, FUSED_KEYS, _grid_from_arrays, action)


FUSED_KEYS = (
    "object_name",
    "seed",
    "occupancy",
    "shape",
    "surface_ijk",
    "T_world_grid",
    "voxel_size_m",
    "T_world_obj",
    "yaw_rad",
)


def _grid_from_arrays(z: dict[str, np.ndarray]) -> FusedGrid:
    """`FusedGrid` from the arrays of its file; ValueError (KeyError for a missing key) when
    they do not fit together: a cubic shape, enough occupancy bits, (M, 3) surface voxels
    inside the grid, finite 4x4 poses, a positive voxel size."""
    shape = tuple(int(s) for s in z["shape"])
    if len(shape) != 3 or len(set(shape)) != 1 or shape[0] < 1:
        raise ValueError(f"grid shape {shape} is not (R, R, R)")
    bits = np.unpackbits(z["occupancy"])
    if bits.size < int(np.prod(shape)):
        raise ValueError(f"{bits.size} occupancy bits for a {shape} grid")
    ijk = z["surface_ijk"]
    if (
        ijk.ndim != 2
        or ijk.shape[1] != 3
        or (ijk.size and (ijk.min() < 0 or ijk.max() >= shape[0]))
    ):
        raise ValueError(f"surface_ijk of shape {ijk.shape} outside the {shape} grid")
    T_world_grid, T_world_obj = (np.asarray(z[k], float) for k in ("T_world_grid", "T_world_obj"))
    for T in (T_world_grid, T_world_obj):
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError("a pose is not a finite 4x4 matrix")
    voxel_size_m, yaw_rad = float(z["voxel_size_m"]), float(z["yaw_rad"])
    if not (np.isfinite(voxel_size_m) and voxel_size_m > 0 and np.isfinite(yaw_rad)):
        raise ValueError(f"voxel_size_m {voxel_size_m}, yaw_rad {yaw_rad}")
    return FusedGrid(
        str(z["object_name"]),
        int(z["seed"]),
        bits[: int(np.prod(shape))].reshape(shape).astype(bool),
        ijk.astype(np.int16),
        GridFrame(T_world_grid, voxel_size_m, shape[0]),
        T_world_obj,
        yaw_rad,
    )


REMOVED = "removing it; render it again with scripts/cache_fused_grids.py"


def load_fused(
    root: Path,
    object_name: str,
    seeds,
    build: Callable[[str, int], FusedGrid] | None = None,
) -> list[FusedGrid]:
    """The cached grids of ``object_name`` at ``seeds``. A missing or damaged grid (one
    warning line naming a damaged file) is rendered by ``build(object_name, seed)`` and
    cached when a builder is given (this stage cannot run the simulator itself); without
    one, a damaged file is removed, so that ``scripts/cache_fused_grids.py`` renders it
    again, and `InputError` names that fix."""
    out = []
    for s in seeds:
        p = fused_path(root, object_name, s)
        grid = FusedGrid.load_checked(p, "rebuilding it" if build else REMOVED)
        if grid is None and build is not None:
            grid = build(object_name, int(s))
            grid.save(p)
        if grid is None:
            damaged = p.is_file()
            p.unlink(missing_ok=True)
            raise InputError(
                f"{'damaged (removed)' if damaged else 'no'} fused grid for {object_name} "
                f"seed {s} under {root}; render it with "
                f"scripts/cache_fused_grids.py --objects {object_name} --seeds {s}"
            )
        out.append(grid)
    return out


def nearest_truth(ex, fg: FusedGrid) -> tuple[np.ndarray, np.ndarray]:
    """For each fused surface voxel: (index of the nearest ground-truth surface voxel of
    ``ex`` placed by ``fg.T_world_obj``, its distance in fused voxels)."""
    truth = ex.frame.reframed(fg.T_world_obj).indices_to_points(ex.surface_ijk)
    pts = fg.frame.indices_to_points(fg.surface_ijk.astype(np.int64))
    dist, idx = cKDTree(truth).query(pts)
    return idx, dist / fg.frame.voxel_size_m


def fused_labels(ex, fg: FusedGrid, max_dist_vox: float = 2.0) -> np.ndarray:
    """(P, M) uint8 participant labels on the fused surface voxels (2 where the nearest
    ground-truth surface voxel is farther than ``max_dist_vox`` fused voxels)."""
    idx, dist = nearest_truth(ex, fg)
    lab = np.asarray(ex.labels)[:, idx].copy()
    lab[:, dist > max_dist_vox] = IGNORE
    return lab


@dataclass(frozen=True)
class FusedExample:
    """A fused grid with its training targets on the fused surface voxels.

    ``occupancy`` (R, R, R) bool; ``surface_ijk`` (M, 3) int64; ``soft`` (M,) float32 share
    of the participants who observed the voxel's nearest ground-truth voxel and marked it
    contact; ``observed`` (M,) bool (some participant observed it and it lies within the
    matching distance); ``majority`` (M,) uint8 majority-vote label (2 = ignore);
    ``labels`` (P, M) uint8 the participant labels (for ContactDB's best-participant error).
    """

    name: str
    seed: int
    occupancy: np.ndarray
    surface_ijk: np.ndarray
    voxel_size_m: float
    soft: np.ndarray
    observed: np.ndarray
    majority: np.ndarray
    labels: np.ndarray


def fused_example(ex, fg: FusedGrid, max_dist_vox: float = 2.0) -> FusedExample:
    """`FusedExample` of fused grid ``fg`` of the object of `ObjectExample` ``ex``."""
    from contacthandover.contacts.examples import majority_labels

    if fg.object_name != ex.name:
        raise InputError(f"fused grid of {fg.object_name} given with the maps of {ex.name}")
    lab = fused_labels(ex, fg, max_dist_vox)
    n1 = (lab == 1).sum(axis=0)
    n = ((lab == 0) | (lab == 1)).sum(axis=0)
    soft = np.where(n > 0, n1 / np.maximum(n, 1), 0.0).astype(np.float32)
    return FusedExample(
        ex.name,
        fg.seed,
        fg.occupancy,
        fg.surface_ijk.astype(np.int64),
        float(fg.frame.voxel_size_m),
        soft,
        n > 0,
        majority_labels(lab),
        lab,
    )


def target_grids(fx: FusedExample) -> tuple[np.ndarray, np.ndarray]:
    """(R, R, R) float32 soft target and (R, R, R) bool loss mask of ``fx``."""
    t = np.zeros(fx.occupancy.shape, np.float32)
    m = np.zeros(fx.occupancy.shape, bool)
    i, j, k = fx.surface_ijk.T
    t[i, j, k] = fx.soft
    m[i, j, k] = fx.observed
    return t, m
