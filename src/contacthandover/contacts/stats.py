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


def contact_share(labels: np.ndarray) -> np.ndarray:
    """Share of observed voxels in contact per map: ``labels`` (P, S) or (S,) uint8 0/1/2 of
    the surface voxels -> (P,) or scalar float (the definition of the real maps' README)."""
    labels = np.asarray(labels)
    observed = (labels != 2).sum(axis=-1)
    return (labels == 1).sum(axis=-1) / np.maximum(observed, 1)


def contact_frequency(labels: np.ndarray) -> np.ndarray:
    """(S,) share of the maps that observed a voxel in which it is in contact (NaN: never
    observed); ``labels`` (P, S) uint8."""
    labels = np.asarray(labels)
    observed = (labels != 2).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(observed > 0, (labels == 1).sum(axis=0) / observed, np.nan)


def compare_to_real(
    synthetic: np.ndarray, real: np.ndarray, centres_m: np.ndarray, region_freq: float = 0.2
) -> dict[str, float]:
    """How one real map sits among the synthetic maps of the same object.

    ``synthetic`` (P, S) and ``real`` (S,) uint8 labels of the same S surface voxels, centres
    (S, 3) metres. Returns the real share, the synthetic shares' 10/50/90th percentiles, the
    share of the real contact voxels where the synthetic frequency exceeds ``region_freq``,
    the IoU of the synthetic majority (frequency > 0.5) with the real contacts, and the
    distance between the real and the synthetic contact centroids (metres).
    """
    shares = contact_share(synthetic)
    freq = np.nan_to_num(contact_frequency(synthetic), nan=0.0)
    real_c = np.asarray(real) == 1
    major = freq > 0.5
    union = (major | real_c).sum()
    synth_c = np.asarray(synthetic) == 1
    synth_centroid = (synth_c.sum(axis=0) @ centres_m) / max(synth_c.sum(), 1)
    real_centroid = centres_m[real_c].mean(axis=0) if real_c.any() else np.full(3, np.nan)
    return {
        "real_share": float(contact_share(real)),
        "synthetic_p10": float(np.percentile(shares, 10)),
        "synthetic_p50": float(np.percentile(shares, 50)),
        "synthetic_p90": float(np.percentile(shares, 90)),
        "real_in_region": float((freq[real_c] > region_freq).mean()) if real_c.any() else np.nan,
        "majority_iou": float((major & real_c).sum() / union) if union else np.nan,
        "centroid_m": float(np.linalg.norm(synth_centroid - real_centroid)),
    }
