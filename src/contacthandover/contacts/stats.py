"""Summary statistics of contact maps (realism checks): IoU and cluster counts."""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def mean_pairwise_iou(contact: np.ndarray) -> float:
    """Mean IoU of the contact sets over all pairs of maps; ``contact`` (P, ...) bool."""
    flat = np.asarray(contact, dtype=bool).reshape(len(contact), -1).astype(np.float32)
    if len(flat) < 2:
        raise ValueError("need at least two maps for a pairwise IoU")
    inter = flat @ flat.T
    sizes = flat.sum(axis=1)
    union = sizes[:, None] + sizes[None, :] - inter
    iu = np.triu_indices(len(flat), k=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union[iu] > 0, inter[iu] / union[iu], 1.0)
    return float(iou.mean())


def contact_clusters(contact_grid: np.ndarray, min_share: float = 0.05, min_voxels: int = 5) -> int:
    """Number of 26-connected clusters of contact voxels holding at least ``min_share`` of the
    contacts (and ``min_voxels``), so isolated noise specks do not count."""
    labels, n = ndimage.label(np.asarray(contact_grid, bool), structure=np.ones((3, 3, 3)))
    if n == 0:
        return 0
    sizes = np.bincount(labels.ravel())[1:]
    return int(np.sum(sizes >= max(min_voxels, min_share * sizes.sum())))
