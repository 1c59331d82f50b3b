"""Augmentation of mesh-voxelization examples (`augment`): a random yaw about the vertical
axis with the grid re-framed around the rotated object by `voxelgrid.frame_cube`'s rule
(as perception frames its world-aligned grids), the solid resampled by nearest neighbour,
every new surface voxel labelled from the nearest source surface voxel; optionally
TSDF-like defects (one-voxel dilation or erosion, surface speckle, a jittered margin)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from scipy.ndimage import binary_dilation, binary_erosion
from scipy.spatial import cKDTree

from contacthandover.contacts.examples import IGNORE, ObjectExample
from contacthandover.contacts.voxnet import input_channels
from contacthandover.errors import InputError
from contacthandover.voxelgrid import PAD_VOXELS, GridFrame, surface_of


@dataclass(frozen=True)
class AugmentConfig:
    """Random yaw (+-``max_yaw_deg``) and, with probability ``p_tsdf``, TSDF-like defects:
    a one-voxel dilation (``p_dilate``) or erosion (``p_erode``) of the solid, speckle that
    flips ``speckle`` of the surface voxels, and a framing margin jittered by
    +-``margin_jitter_vox`` voxels."""

    rotate: bool = True
    max_yaw_deg: float = 180.0
    p_tsdf: float = 0.5
    p_dilate: float = 0.35
    p_erode: float = 0.2
    speckle: float = 0.05
    margin_jitter_vox: float = 1.0
    label_max_dist_vox: float = 2.0


NO_AUGMENT = AugmentConfig(rotate=False, p_tsdf=0.0)


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate_example(
    ex: ObjectExample,
    labels_surface: np.ndarray,
    yaw_rad: float,
    margin_vox: float = 0.0,
    with_labels: bool = True,
) -> tuple[np.ndarray, np.ndarray | None, GridFrame]:
    """Yaw the object by ``yaw_rad`` about the mesh frame's z axis and re-frame.

    Returns (solid (R, R, R) bool, labels (R, R, R) uint8 with 2 off the new surface, frame
    of the new grid in the *rotated* object frame (axes of the rotated frame, like
    perception's world-aligned grids)). The new cube is framed by the `frame_cube` rule
    around the rotated solid voxels (their centres +- half a voxel), the edge enlarged by
    ``margin_vox`` source voxels on each side; solid voxels are resampled by nearest
    neighbour; each new surface voxel takes the label of the nearest source surface voxel,
    2 when that lies more than ``label_max_dist_vox`` new voxels away.
    """
    R = _rot_z(yaw_rad)
    res = ex.solid.shape[0]
    src = ex.frame
    if not np.allclose(src.T_frame_grid[:3, :3], np.eye(3)):
        raise InputError("rotate_example needs a grid axis-aligned with the object frame")
    vs = src.voxel_size_m
    # The rotation is about z, so the footprint (xy) and the z range frame the new cube.
    foot = np.argwhere(ex.solid.any(axis=2))
    ks = np.flatnonzero(ex.solid.any(axis=(0, 1)))
    foot_xy = ((foot + 0.5) * vs + src.T_frame_grid[:2, 3]) @ R[:2, :2].T
    z = (ks[[0, -1]] + 0.5) * vs + src.T_frame_grid[2, 3]
    half = (0.5 + margin_vox) * vs
    lo = np.array([*foot_xy.min(axis=0), z[0]]) - half
    hi = np.array([*foot_xy.max(axis=0), z[1]]) + half
    edge = float(np.max(hi - lo)) * res / (res - 2 * PAD_VOXELS)
    T = np.eye(4)
    T[:3, 3] = 0.5 * (lo + hi) - 0.5 * edge
    frame = GridFrame(T, edge / res, res)
    # Nearest-neighbour resampling, separable: source (i, j) depends on the new (i, j) only
    # (rotated frame -> mesh frame is R^T), source k on the new k only.
    axis = (np.arange(res) + 0.5) * frame.voxel_size_m
    qx, qy = np.meshgrid(axis + T[0, 3], axis + T[1, 3], indexing="ij")
    px = R[0, 0] * qx + R[1, 0] * qy
    py = R[0, 1] * qx + R[1, 1] * qy
    si = np.floor((px - src.T_frame_grid[0, 3]) / vs).astype(np.int64)
    sj = np.floor((py - src.T_frame_grid[1, 3]) / vs).astype(np.int64)
    sk = np.floor((axis + T[2, 3] - src.T_frame_grid[2, 3]) / vs).astype(np.int64)
    ok_ij = (si >= 0) & (si < res) & (sj >= 0) & (sj < res)
    ok_k = (sk >= 0) & (sk < res)
    gathered = ex.solid[
        np.clip(si, 0, res - 1)[:, :, None],
        np.clip(sj, 0, res - 1)[:, :, None],
        np.clip(sk, 0, res - 1)[None, None, :],
    ]
    solid = gathered & ok_ij[:, :, None] & ok_k[None, None, :]
    labels = transfer_labels(ex, labels_surface, R, solid, frame) if with_labels else None
    return solid, labels, frame


def transfer_labels(
    ex: ObjectExample,
    labels_surface: np.ndarray,
    R: np.ndarray,
    solid: np.ndarray,
    frame: GridFrame,
    max_dist_vox: float = 2.0,
) -> np.ndarray:
    """(R, R, R) uint8: each surface voxel of ``solid`` (on ``frame``, rotated object frame)
    gets the label of the nearest source surface voxel (source points rotated by ``R``);
    2 elsewhere or when the nearest is farther than ``max_dist_vox`` voxels."""
    out = np.full(solid.shape, IGNORE, np.uint8)
    ijk = np.argwhere(surface_of(solid))
    if len(ijk) == 0 or len(ex.surface_ijk) == 0:
        return out
    src_pts = ex.frame.indices_to_points(ex.surface_ijk) @ R.T
    dist, idx = cKDTree(src_pts).query(frame.indices_to_points(ijk))
    lab = labels_surface[idx].copy()
    lab[dist > max_dist_vox * frame.voxel_size_m] = IGNORE
    out[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = lab
    return out


def tsdf_defects(solid: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig) -> np.ndarray:
    """A copy of ``solid`` with TSDF-like defects: maybe one-voxel dilation or erosion
    (erosion skipped where it would remove more than half the solid: thin parts), then
    speckle on the surface (removing some surface voxels, adding some outside neighbours)."""
    out = solid.copy()
    u = rng.random()
    if u < cfg.p_dilate:
        out = binary_dilation(out)
    elif u < cfg.p_dilate + cfg.p_erode:
        eroded = binary_erosion(out)
        if eroded.sum() > 0.5 * out.sum():
            out = eroded
    if cfg.speckle > 0:
        surf = surface_of(out)
        shell = binary_dilation(out) & ~out
        out &= ~(surf & (rng.random(out.shape) < cfg.speckle))
        out |= shell & (rng.random(out.shape) < cfg.speckle)
    if not out.any():
        return solid.copy()
    return out


def augment(
    ex: ObjectExample, p: int, rng: np.random.Generator, cfg: AugmentConfig = AugmentConfig()
) -> tuple[np.ndarray, np.ndarray, float]:
    """One training sample of participant index ``p``: (solid (R, R, R) bool, labels (R, R, R)
    uint8, voxel size m), randomly yawed and maybe given TSDF-like defects."""
    yaw = math.radians(rng.uniform(-cfg.max_yaw_deg, cfg.max_yaw_deg)) if cfg.rotate else 0.0
    tsdf = rng.random() < cfg.p_tsdf
    margin = rng.uniform(-cfg.margin_jitter_vox, cfg.margin_jitter_vox) if tsdf else 0.0
    if not cfg.rotate and not tsdf:
        return ex.solid, ex.label_grid(p), ex.frame.voxel_size_m
    solid, labels, frame = rotate_example(ex, ex.labels[p], yaw, margin, with_labels=not tsdf)
    if tsdf:
        solid = tsdf_defects(solid, rng, cfg)
        labels = transfer_labels(
            ex, ex.labels[p], _rot_z(yaw), solid, frame, cfg.label_max_dist_vox
        )
    return solid, labels, frame.voxel_size_m


def make_batch(
    examples: Sequence[ObjectExample],
    rng: np.random.Generator,
    cfg: AugmentConfig = AugmentConfig(),
) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 5, R, R, R) float32 inputs and (B, R, R, R) int64 labels (one random participant
    map per object)."""
    xs, ys = [], []
    for ex in examples:
        p = int(rng.integers(len(ex.participants)))
        solid, labels, size = augment(ex, p, rng, cfg)
        xs.append(input_channels(solid, size))
        ys.append(labels.astype(np.int64))
    return torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ys))
