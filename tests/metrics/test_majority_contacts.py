"""Ground-truth majority contacts on a hand-built box whose majority map is known."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from contacthandover import metrics as m
from contacthandover.errors import InputError
from contacthandover.grasping.cluster import ClusterConfig, largest_contact_cluster
from contacthandover.metrics.majority import majority_surface_contacts
from contacthandover.transforms import make_T
from contacthandover.voxelgrid import GridFrame, surface_of

R = 24
VOXEL = 0.004


@dataclass
class FakeMaps:
    labels: np.ndarray
    frame: GridFrame
    solid: np.ndarray
    surface: np.ndarray


def box_maps() -> tuple[FakeMaps, np.ndarray]:
    """A 12 x 12 x 8 voxel box; 3 of 5 maps mark its top face (the majority), 2 mark one
    side face, 1 marks the bottom; returns the maps and the expected majority mask."""
    solid = np.zeros((R, R, R), bool)
    solid[6:18, 6:18, 8:16] = True
    surface = surface_of(solid)
    top = surface & (np.arange(R) == 15)[None, None, :]
    side = surface & (np.arange(R) == 6)[:, None, None]
    bottom = surface & (np.arange(R) == 8)[None, None, :]
    labels = np.zeros((5, R, R, R), np.uint8)
    labels[:, ~solid] = 2  # "ignore" off the object, as real maps mark it
    for p in range(3):
        labels[p][top] = 1
    for p in (3, 4):
        labels[p][side] = 1
    labels[4][bottom] = 1
    frame = GridFrame(make_T(np.eye(3), [-0.048, -0.048, -0.048]), VOXEL, R)
    return FakeMaps(labels, frame, solid, surface), top


def test_majority_contacts_are_the_top_face_with_upward_normals():
    maps, top = box_maps()
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    T_world_obj = make_T(rot, [0.7, -0.2, 0.8])
    mc = majority_surface_contacts(maps, T_world_obj)
    np.testing.assert_array_equal(m.majority_map(maps.labels), top)
    expected = maps.frame.indices_to_points(np.argwhere(top)) @ rot.T + T_world_obj[:3, 3]
    got = mc.majority_points_world()
    assert len(got) == top.sum()
    np.testing.assert_allclose(np.sort(got, axis=0), np.sort(expected, axis=0))
    # normals of the top face's interior voxels point up (world z; the box turned about z)
    interior = mc.majority & (np.abs(mc.points_world[:, :2] - [0.7, -0.2]).max(1) < 0.012)
    assert interior.sum() > 10
    assert np.all(mc.normals_world[interior] @ [0, 0, 1] > 0.95)
    assert set(np.unique(mc.frequency).round(3)) <= {0.0, 0.2, 0.4, 0.6, 1.0}  # 1: top-side edge
    # clustering it the way ours clusters predictions keeps exactly the majority map
    cluster = largest_contact_cluster(
        mc.points_world, mc.normals_world, mc.frequency, ClusterConfig(threshold=0.5)
    )
    assert cluster.fallback is None and len(cluster) == top.sum()
    assert m.cluster_precision(cluster.points_world, got, VOXEL) == 1.0
    side_pts = mc.points_world[mc.frequency == 0.4]
    assert m.cluster_precision(side_pts, got, VOXEL) < 0.2  # only the shared edge


def test_bad_pose_raises():
    maps, _ = box_maps()
    with pytest.raises(InputError):
        majority_surface_contacts(maps, np.eye(3))
