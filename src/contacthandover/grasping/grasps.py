"""A set of 6-DoF parallel-jaw grasp candidates."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Grasps:
    """M grasps in the frame of the points they were predicted from (world for the pipeline).

    ``T_world_grasp`` (M, 4, 4): Panda/ACRONYM grasp frames (z approach, x closing/baseline,
    origin at the gripper base); ``scores`` (M,) confidence S in [0, 1]; ``widths_m`` (M,)
    opening width in [0, 0.08] m; ``contact_points_world`` (M, 3) predicted contact point.
    """

    T_world_grasp: np.ndarray
    scores: np.ndarray
    widths_m: np.ndarray
    contact_points_world: np.ndarray

    def __len__(self) -> int:
        return int(self.scores.shape[0])

    def subset(self, index: np.ndarray) -> Grasps:
        """The grasps at `index` (bool mask or integer indices), in that order."""
        return Grasps(
            self.T_world_grasp[index],
            self.scores[index],
            self.widths_m[index],
            self.contact_points_world[index],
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
