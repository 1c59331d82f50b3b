"""Synthetic maps: determinism, realism bounds on one object, two clusters for two hands."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from contacthandover import assets
from contacthandover.contacts.maps import load_mesh, load_object_maps
from contacthandover.contacts.stats import contact_clusters, mean_pairwise_iou
from contacthandover.contacts.synthetic import (
    GENERATOR_VERSION,
    load_grasp_modes,
    object_grasps,
    participant_rng,
    participant_values,
    surface_geometry,
    unavailable_objects,
)
from contacthandover.contacts.voxelize import voxelize_mesh
from contacthandover.errors import UnknownObjectError


@pytest.fixture(scope="module")
def hammer_geo():
    mesh, _, _ = load_mesh("hammer")
    return surface_geometry(voxelize_mesh(mesh))


def test_grasp_table_covers_every_use_object():
    modes = load_grasp_modes()
    names = set(assets.contactdb_use_objects())
    assert set(modes) | set(unavailable_objects()) == names
    assert set(unavailable_objects()) == {"hand"}
    for name, ms in modes.items():
        assert ms, name
        for m in ms:
            assert m.why and abs(np.linalg.norm(m.axis) - 1) < 1e-9
    with pytest.raises(UnknownObjectError, match="hand"):
        load_object_maps("hand")


def test_rng_is_a_stable_hash_of_object_and_participant():
    digest = hashlib.sha256(f"{GENERATOR_VERSION}:mug:7".encode()).digest()
    expected = np.random.default_rng(int.from_bytes(digest[:8], "little")).random()
    assert participant_rng("mug", 7).random() == expected
    assert participant_rng("mug", 8).random() != expected


def test_generator_is_deterministic_per_participant(hammer_geo):
    grasps = object_grasps("hammer")
    a = participant_values(hammer_geo, grasps, 5, "hammer")
    b = participant_values(hammer_geo, grasps, 5, "hammer")
    c = participant_values(hammer_geo, grasps, 6, "hammer")
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_hammer_maps_touch_the_handle_not_the_head():
    maps = load_object_maps("hammer", cache=False)
    assert maps.contact_source == "synthetic"
    assert maps.labels.shape == (48, 64, 64, 64) and maps.labels.dtype == np.uint8
    assert np.all(maps.labels[:, ~maps.surface] == 2)
    contact = maps.labels[:, maps.surface] == 1
    share = contact.mean(axis=1)
    assert 0.10 < np.median(share) < 0.40
    assert 0.3 < mean_pairwise_iou(contact) < 0.7
    pts = np.concatenate([maps.contact_points_obj(i) for i in range(len(maps.labels))])
    # Head at x < -5 cm, handle end at x ~ 12 cm (mesh frame, see the axis renders).
    assert np.mean(pts[:, 0] > 0.02) > 0.95
    # Grid <-> mesh frame: every contact voxel centre lies on the mesh surface.
    mesh, _, _ = load_mesh("hammer")
    from scipy.spatial import cKDTree

    from contacthandover.contacts.voxelize import surface_samples

    d, _ = cKDTree(surface_samples(mesh, 0.0005)).query(pts)
    assert d.max() < maps.frame.voxel_size_m


def test_two_hand_object_gives_two_clusters():
    maps = load_object_maps("binoculars", cache=False)
    clusters = [contact_clusters(maps.labels[i] == 1) for i in range(len(maps.labels))]
    assert np.mean(np.array(clusters) >= 2) > 0.75
    # One cluster per side: left (x < 0) and right (x > 0) barrels.
    two = [i for i, c in enumerate(clusters) if c >= 2]
    sides = [np.sign(maps.contact_points_obj(i)[:, 0]) for i in two]
    assert np.mean([(s < 0).mean() > 0.2 and (s > 0).mean() > 0.2 for s in sides]) > 0.9


def test_cluster_counter_on_hand_made_grid():
    grid = np.zeros((20, 20, 20), bool)
    grid[2:5, 2:5, 2:5] = True
    grid[12:16, 12:16, 12:16] = True
    grid[9, 0, 19] = True  # a speck: too small to count
    assert contact_clusters(grid) == 2
    grid[5:12, 4, 4] = True
    grid[11, 4:13, 4] = True
    grid[11, 12, 4:13] = True  # a bridge joins them
    assert contact_clusters(grid) == 1
