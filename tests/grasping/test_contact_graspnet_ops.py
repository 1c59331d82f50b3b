"""PointNet++ operators and the grasp-pose construction against brute force / analytic cases."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from contacthandover.grasping import pointnet_ops as ops
from contacthandover.grasping.contact_graspnet import PANDA_DEPTH_M, grasp_poses


def _clustered_cloud(rng: np.random.Generator, n: int) -> torch.Tensor:
    """A table plane plus two dense blobs: uneven density like a table-top scene."""
    table = np.c_[rng.uniform(-0.4, 0.4, (n // 2, 2)), rng.normal(0, 0.002, n // 2)]
    blob_specs = (((0.1, 0.0, 0.05), 0.02), ((-0.2, 0.1, 0.1), 0.05))
    blobs = np.concatenate([rng.normal(c, s, (n // 4, 3)) for c, s in blob_specs])
    pts = np.concatenate([table, blobs])[rng.permutation(n)]
    return torch.from_numpy(pts.astype(np.float32))


def test_fps_matches_bruteforce_greedy(rng):
    pts = _clustered_cloud(rng, 400)
    for start in (0, 123):
        fast = ops.farthest_point_sample(pts, 80, start)
        slow = ops.farthest_point_sample_bruteforce(pts, 80, start)
        assert torch.equal(fast, slow)
    assert len(set(fast.tolist())) == 80


def test_fps_ties_go_to_lowest_index(rng):
    # every point duplicated: the second copy (higher index) must never be preferred
    base = _clustered_cloud(rng, 100)
    pts = torch.cat([base, base])
    fast = ops.farthest_point_sample(pts, 50, 3)
    assert torch.equal(fast, ops.farthest_point_sample_bruteforce(pts, 50, 3))
    assert (fast[1:] < 100).all()


@pytest.mark.parametrize("radius", [0.02, 0.05, 0.15])
def test_radius_neighbours_match_bruteforce(rng, radius):
    src = _clustered_cloud(rng, 3000)
    centres = torch.cat([src[rng.choice(3000, 200, replace=False)], torch.rand(20, 3) * 2 - 1])
    for first_prefix in (64, 20000):  # growing index prefixes, and one pass
        fast_idx, fast_cnt = ops.radius_neighbours(src, centres, radius, 16, first_prefix)
        slow_idx, slow_cnt = ops.radius_neighbours_bruteforce(src, centres, radius, 16)
        assert torch.equal(fast_cnt, slow_cnt)
        assert torch.equal(fast_idx, slow_idx)
    # the rule itself: the first 16 in index order, not the 16 nearest
    row = int(torch.argmax(slow_cnt))
    d2 = ((src - centres[row]) ** 2).sum(1)
    inside = torch.nonzero(d2 < radius**2).reshape(-1)
    if inside.numel() > 16:
        assert torch.equal(fast_idx[row], inside[:16])


def test_radius_neighbours_empty_rows_are_padded(rng):
    src = _clustered_cloud(rng, 500)
    far = torch.tensor([[10.0, 10.0, 10.0]])
    idx, cnt = ops.radius_neighbours(src, far, 0.05, 8)
    assert cnt.tolist() == [0] and (idx == -1).all()


def test_knn_interpolate_matches_bruteforce(rng):
    src = _clustered_cloud(rng, 300)
    dst = torch.cat([_clustered_cloud(rng, 200), src[:5]])  # includes coincident points
    feats = torch.from_numpy(rng.normal(size=(300, 7)).astype(np.float32))
    fast = ops.knn_interpolate(feats, src, dst, k=3)
    slow = ops.knn_interpolate_bruteforce(feats, src, dst, k=3)
    assert torch.allclose(fast, slow, rtol=1e-4, atol=1e-5)
    assert torch.allclose(fast[-5:], feats[:5], atol=1e-5)  # a coincident source dominates
    # a constant field interpolates to itself (weights normalised)
    ones = torch.ones(300, 1)
    assert torch.allclose(ops.knn_interpolate(ones, src, dst), torch.ones(205, 1))


def test_grasp_pose_known_case():
    c = np.array([[0.1, 0.2, 0.3]])
    T = grasp_poses(c, np.array([[1.0, 0, 0]]), np.array([[0, 0, 1.0]]), np.array([-0.04]))
    assert np.allclose(T[0, :3, :3], np.eye(3))
    expected_t = c[0] - PANDA_DEPTH_M * np.array([0, 0, 1.0]) + (-0.02) * np.array([1.0, 0, 0])
    assert np.allclose(T[0, :3, 3], expected_t)
    assert np.allclose(T[0, 3], [0, 0, 0, 1])


def test_grasp_pose_orthonormal_right_handed(rng):
    R = Rotation.random(50, random_state=1).as_matrix()
    b, a = R[:, :, 0], R[:, :, 2]
    c = rng.normal(size=(50, 3))
    w = rng.uniform(-0.08, 0.08, 50)
    T = grasp_poses(c, b, a, w)
    rot = T[:, :3, :3]
    assert np.allclose(rot @ np.swapaxes(rot, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(rot), 1.0)
    assert np.allclose(rot, R)  # [b, a x b, a] of a rotation's columns is that rotation
    # the contact sits at depth along a and half the signed width along b from the origin
    back = np.einsum("mji,mj->mi", rot, c - T[:, :3, 3])
    assert np.allclose(back, np.c_[-w / 2, np.zeros(50), np.full(50, PANDA_DEPTH_M)])
