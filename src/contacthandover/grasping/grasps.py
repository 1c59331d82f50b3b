"""A set of 6-DoF parallel-jaw grasp candidates, and how the pipeline selects them.

Selection (`select_candidates`), as Contact-GraspNet's own inference does it
(``contact_grasp_estimator.py``, ``select_grasps`` with ``TEST.first_thres`` 0.23 and
``TEST.second_thres`` 0.19 of its ``config.yaml``; ``forward_passes`` of ``inference.py``):
the grasps whose contact lies on the object with S >= the first threshold; when none does
(or none of them can be executed at all, when the caller says which can), more forward
passes of the network over the same cloud (their union), then the second threshold; the
caller may then try a second view. What was used is recorded in `Grasps.selection`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

FIRST_THRESHOLD = 0.23  # Contact-GraspNet TEST.first_thres
SECOND_THRESHOLD = 0.19  # Contact-GraspNet TEST.second_thres: what it keeps below the first


@dataclass(frozen=True)
class Grasps:
    """M grasps in the frame of the points they were predicted from (world for the pipeline).

    ``T_world_grasp`` (M, 4, 4): Panda/ACRONYM grasp frames (z approach, x closing/baseline,
    origin at the gripper base); ``scores`` (M,) confidence S in [0, 1]; ``widths_m`` (M,)
    opening width in [0, 0.08] m; ``contact_points_world`` (M, 3) predicted contact point;
    ``selection``: how they were selected (`select_candidates`; empty when not selected).
    """

    T_world_grasp: np.ndarray
    scores: np.ndarray
    widths_m: np.ndarray
    contact_points_world: np.ndarray
    selection: dict = field(default_factory=dict, compare=False)

    def __len__(self) -> int:
        return int(self.scores.shape[0])

    def subset(self, index: np.ndarray) -> Grasps:
        """The grasps at `index` (bool mask or integer indices), in that order."""
        return Grasps(
            self.T_world_grasp[index],
            self.scores[index],
            self.widths_m[index],
            self.contact_points_world[index],
            dict(self.selection),
        )

    def filter(self, min_score: float = 0.23) -> Grasps:
        """The grasps with S >= `min_score`, in their original order."""
        return self.subset(np.nonzero(self.scores >= min_score)[0])

    def to_npz_dict(self) -> dict[str, np.ndarray]:
        return {
            "T_world_grasp": self.T_world_grasp,
            "scores": self.scores,
            "widths_m": self.widths_m,
            "contact_points_world": self.contact_points_world,
        }


def contacts_on_mask(
    contact_points_world: np.ndarray, points_world: np.ndarray, mask: np.ndarray
) -> np.ndarray:
    """(M,) bool: which contacts are (to 1e-6 m) points of the cloud flagged in `mask` (N,).
    Contact-GraspNet's contacts are input points, so this is the segment filter of the
    original inference ("filter grasps" by the object's segmentation)."""
    from scipy.spatial import cKDTree

    dist, index = cKDTree(points_world).query(contact_points_world)
    return (dist < 1e-6) & np.asarray(mask, bool)[index]


def concatenate(parts: Sequence[Grasps]) -> Grasps:
    """The grasps of all `parts` in order (e.g. several forward passes of the network)."""
    return Grasps(
        np.concatenate([g.T_world_grasp for g in parts]).reshape(-1, 4, 4),
        np.concatenate([g.scores for g in parts]),
        np.concatenate([g.widths_m for g in parts]),
        np.concatenate([g.contact_points_world for g in parts]).reshape(-1, 3),
    )


def select_candidates(
    predict: Callable[[], Grasps],
    first_threshold: float = FIRST_THRESHOLD,
    second_threshold: float = SECOND_THRESHOLD,
    max_passes: int = 5,
    view: str = "head camera",
    usable: Callable[[Grasps], bool] | None = None,
) -> Grasps:
    """The candidates of one view. ``predict()`` runs one forward pass and returns its
    grasps whose contact lies on the object. Returns those with S >= `first_threshold`;
    if there are none, the union of up to `max_passes` passes (Contact-GraspNet's
    ``forward_passes``) with S >= `first_threshold`, else with S >= `second_threshold`
    (its ``second_thres``), else none. With `usable` (grasps -> whether any of them can be
    executed at all, e.g. clears the table), candidates none of which is usable count as
    none for the passes and thresholds (they are still returned if nothing better comes).
    ``selection`` records the threshold used (None: none left), the passes run, the view,
    the best score seen and whether the candidates are usable."""
    passes = [predict()]
    while True:
        union = concatenate(passes)
        threshold = first_threshold
        picked = union.filter(first_threshold)
        ok = len(picked) > 0 and (usable is None or usable(picked))
        if not ok and len(passes) >= max_passes:
            threshold = min(second_threshold, first_threshold)
            low = union.filter(threshold)
            low_ok = len(low) > 0 and (usable is None or usable(low))
            if low_ok or len(picked) == 0:
                picked, ok = low, low_ok
            else:
                threshold = first_threshold
        if ok or len(passes) >= max_passes:
            break
        passes.append(predict())
    best = float(union.scores.max()) if len(union) else None
    return Grasps(
        picked.T_world_grasp,
        picked.scores,
        picked.widths_m,
        picked.contact_points_world,
        {
            "threshold": threshold if len(picked) else None,
            "first_threshold": first_threshold,
            "passes": len(passes),
            "view": view,
            "best_score": best,
            "usable": bool(ok),
        },
    )
