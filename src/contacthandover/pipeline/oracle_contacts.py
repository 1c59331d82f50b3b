"""The ground truth in place of the predicted contacts (``contacts.source =
"ground_truth_majority"``, the oracle ceilings): the ground-truth majority map (voxels in at
least half of the object's participant maps), carried to the object's resting pose, goes
through ours' own contact machinery: the same DBSCAN clustering (largest cluster kept), the
same re-ranking C = λS − (1 − λ)O against that cluster, and the same orientation cost.
Objects without maps fall back to the predicted contacts, recorded as
``contacts_fallback``. Reads only the prepared record; no simulator."""

from __future__ import annotations

import dataclasses

import numpy as np


def majority_cluster(prepared):
    """ours' cluster stage run on the ground-truth majority map at the resting pose: a
    `ContactCluster` (world), or None for an object without maps."""
    from contacthandover.grasping.cluster import largest_contact_cluster
    from contacthandover.metrics.majority import MAJORITY_THRESHOLD, majority_surface_contacts

    gt = prepared.ground_truth
    if gt is None:
        return None
    mc = majority_surface_contacts(gt, prepared.T_world_obj_rest)
    config = dataclasses.replace(prepared.config.cluster, threshold=MAJORITY_THRESHOLD)
    return largest_contact_cluster(mc.points_world, mc.normals_world, mc.frequency, config)


def majority_points_world(prepared, T_world_obj: np.ndarray) -> np.ndarray:
    """(N, 3) world points of the majority map at ``T_world_obj`` (empty without maps)."""
    from contacthandover.metrics.majority import majority_surface_contacts

    gt = prepared.ground_truth
    if gt is None:
        return np.zeros((0, 3))
    return majority_surface_contacts(gt, T_world_obj).majority_points_world()


def majority_points_obj(prepared) -> np.ndarray:
    """(N, 3) the majority map's voxel centres in the object (mesh) frame."""
    return majority_points_world(prepared, np.eye(4))


def cluster_precision_of(prepared, cluster) -> float | None:
    """`metrics.cluster_precision` of ``cluster`` (world, resting pose) against the majority
    map at the resting pose; None without maps or for an empty cluster."""
    from contacthandover.metrics import cluster_precision

    if prepared.ground_truth is None:
        return None
    majority = majority_points_world(prepared, prepared.T_world_obj_rest)
    voxel = float(prepared.ground_truth.frame.voxel_size_m)
    return cluster_precision(cluster.points_world, majority, voxel)
