"""Ground truth handed to the method's own machinery, for the oracle ceilings.

The oracle methods (``oracle-contacts``, ``oracle-orientation``, ``oracle`` in the method
registry) are not methods a robot could run: they read the evaluation's ground-truth maps.
They measure how far each stage's own machinery could go with perfect input, so the
benchmark can say which stage loses the handovers.

`majority_surface_contacts` turns an object's participant maps into the input ours'
contact stages take: the surface voxel centres (at a given object pose), their outward
normals (from the gradient of the object's smoothed solid occupancy, as the contact model
does for perception grids) and, in place of a predicted probability, the share of maps that
mark each voxel. Clustering that with the usual threshold of 0.5 clusters exactly the
majority map (voxels in at least half of the maps, `metrics.majority_map`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contacthandover.errors import InputError
from contacthandover.metrics.base import check_points
from contacthandover.transforms import apply

MAJORITY_THRESHOLD = 0.5


@dataclass(frozen=True)
class MajorityContacts:
    """``points_world`` (N, 3) surface voxel centres (metres, world), ``normals_world``
    (N, 3) unit outward normals, ``frequency`` (N,) share of participant maps marking each
    as contact, ``voxel_size_m`` the maps' voxel edge."""

    points_world: np.ndarray
    normals_world: np.ndarray
    frequency: np.ndarray
    voxel_size_m: float

    @property
    def majority(self) -> np.ndarray:
        """(N,) bool: the voxels of the majority map (frequency >= 0.5)."""
        return self.frequency >= MAJORITY_THRESHOLD

    def majority_points_world(self) -> np.ndarray:
        return self.points_world[self.majority]


def majority_surface_contacts(maps, T_world_obj: np.ndarray) -> MajorityContacts:
    """`MajorityContacts` of ``maps`` (a `ContactMaps`: labels (P, R, R, R), frame, solid,
    surface) carried to the object pose ``T_world_obj`` (4, 4, world <- object)."""
    from contacthandover.contacts.voxnet import occupancy_normals

    T = np.asarray(T_world_obj, float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise InputError(f"T_world_obj must be a finite 4x4 pose, got shape {T.shape}")
    labels = np.asarray(maps.labels)
    if labels.ndim != 4 or len(labels) == 0:
        raise InputError(f"participant maps must have shape (P, R, R, R), got {labels.shape}")
    surface = np.asarray(maps.surface, bool)
    ijk = np.argwhere(surface)
    freq = (labels[:, ijk[:, 0], ijk[:, 1], ijk[:, 2]] == 1).mean(axis=0)
    # contact voxels off the stored surface (none in well-formed maps) are kept too
    extra = np.argwhere(((labels == 1).mean(axis=0) >= MAJORITY_THRESHOLD) & ~surface)
    if len(extra):
        ijk = np.concatenate([ijk, extra])
        freq = np.concatenate(
            [freq, (labels[:, extra[:, 0], extra[:, 1], extra[:, 2]] == 1).mean(0)]
        )
    frame = maps.frame
    points_obj = frame.indices_to_points(ijk)
    n_grid = occupancy_normals(np.asarray(maps.solid, bool))[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    normals_obj = n_grid @ np.asarray(frame.T_frame_grid, float)[:3, :3].T
    return MajorityContacts(
        points_obj @ T[:3, :3].T + T[:3, 3],
        normals_obj @ T[:3, :3].T,
        freq.astype(float),
        float(frame.voxel_size_m),
    )


def ground_truth_frequency_world(maps, T_world_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Surface voxel centres (N, 3, world) of the ground-truth maps and the share (N,) of
    participant maps marking each as contact."""
    surface = np.argwhere(maps.surface)
    freq = (maps.labels[:, surface[:, 0], surface[:, 1], surface[:, 2]] == 1).mean(axis=0)
    points_obj = maps.frame.indices_to_points(surface)
    return apply(T_world_obj, points_obj), freq


def majority_map(labels: np.ndarray) -> np.ndarray:
    """(R, R, R) bool: the voxels marked contact (label 1) in at least half of the
    participant maps ``labels`` (P, R, R, R) (labels 0 and 2, no contact and ignore, both
    count as not marked)."""
    labels = np.asarray(labels)
    if labels.ndim == 3:
        labels = labels[None]
    if labels.ndim != 4 or len(labels) == 0:
        raise InputError(f"participant maps must have shape (P, R, R, R), got {labels.shape}")
    return (labels == 1).mean(axis=0) >= 0.5


def cluster_precision(
    cluster_points_world: np.ndarray, majority_points_world: np.ndarray, voxel_size_m: float
) -> float | None:
    """Share in [0, 1] of the (N, 3) predicted cluster points lying within one voxel
    (Euclidean distance <= ``voxel_size_m``) of a majority-map voxel centre (M, 3), both in
    the same frame; None for an empty cluster, 0.0 when the majority map is empty."""
    cluster = check_points(cluster_points_world, "cluster points")
    majority = check_points(majority_points_world, "majority-map points")
    if not voxel_size_m > 0:
        raise InputError(f"voxel_size_m must be > 0, got {voxel_size_m}")
    if len(cluster) == 0:
        return None
    if len(majority) == 0:
        return 0.0
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(majority).query(cluster, k=1)
    return float(np.mean(dist <= voxel_size_m * (1 + 1e-9)))
