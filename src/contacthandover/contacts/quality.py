"""Quality of contact predictions on surface voxels: the majority-vote map, F1 against it,
ContactDB's best-participant error, and the threshold calibration on F1."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from contacthandover.contacts.examples import IGNORE, ObjectExample, majority_labels
from contacthandover.contacts.voxnet import VoxNet, input_channels


def f1_score(pred: np.ndarray, target: np.ndarray) -> float:
    """F1 of the positive class over voxels where ``target`` is 0/1 (``pred`` bool)."""
    keep = target != IGNORE
    p, t = np.asarray(pred, bool)[keep], target[keep] == 1
    tp = float(np.sum(p & t))
    denom = float(np.sum(p) + np.sum(t))
    return 2.0 * tp / denom if denom > 0 else 1.0


def best_participant_error(pred: np.ndarray, labels: np.ndarray) -> tuple[float, int]:
    """(share of misclassified observed surface voxels for the best-matching participant
    map, its index) for (S,) bool ``pred`` and (P, S) ``labels``."""
    labels = np.asarray(labels)
    obs = labels != IGNORE
    wrong = (labels == 1) != np.asarray(pred, bool)[None]
    err = (wrong & obs).sum(axis=1) / np.maximum(obs.sum(axis=1), 1)
    i = int(np.argmin(err))
    return float(err[i]), i


def surface_metrics(pred: np.ndarray, labels: np.ndarray) -> dict[str, float]:
    """ContactDB error (best participant) and majority-vote F1 for (S,) bool predictions."""
    err, _ = best_participant_error(pred, labels)
    return {
        "error_best": err,
        "f1_majority": f1_score(pred, majority_labels(labels)),
        "pred_contact_share": float(np.mean(pred)),
    }


def surface_probabilities(net: VoxNet, examples: Sequence[ObjectExample]) -> list[np.ndarray]:
    """(S,) contact probability at each example's surface voxels (unrotated solid input)."""
    net.eval()
    out = []
    with torch.no_grad():
        for ex in examples:
            x = torch.from_numpy(input_channels(ex.solid, ex.frame.voxel_size_m)[None])
            prob = torch.softmax(net(x), 1)[0, 1].numpy()
            i, j, k = ex.surface_ijk.T.astype(np.int64)
            out.append(prob[i, j, k])
    return out


def evaluate_examples(
    net: VoxNet,
    examples: Sequence[ObjectExample],
    threshold: float = 0.5,
    probs: Sequence[np.ndarray] | None = None,
) -> dict[str, dict[str, float]]:
    """Per-object `surface_metrics` of the net on the (unrotated) solid voxelizations."""
    probs = surface_probabilities(net, examples) if probs is None else probs
    return {
        ex.name: surface_metrics(p >= threshold, ex.labels)
        for ex, p in zip(examples, probs, strict=True)
    }


THRESHOLDS = tuple(np.round(np.arange(0.3, 0.96, 0.05), 2))


def calibrate_threshold(examples: Sequence[ObjectExample], probs: Sequence[np.ndarray]) -> float:
    """The probability threshold (of `THRESHOLDS`) with the best mean majority-vote F1 on
    ``examples`` (the class weights push probabilities up, so 0.5 over-predicts contact)."""
    best, best_f1 = 0.5, -1.0
    for t in THRESHOLDS:
        f1 = np.mean(
            [
                f1_score(p >= t, majority_labels(ex.labels))
                for ex, p in zip(examples, probs, strict=True)
            ]
        )
        if f1 > best_f1 + 1e-9:
            best, best_f1 = float(t), float(f1)
    return best
