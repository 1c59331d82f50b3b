"""DBSCAN cluster choice, its fallbacks, and the re-ranking formula."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.errors import InputError
from contacthandover.grasping.cluster import ClusterConfig, largest_contact_cluster
from contacthandover.grasping.grasps import Grasps
from contacthandover.grasping.rerank import (
    RerankConfig,
    combined_score,
    rank_from_scores,
    rerank_grasps,
)
from contacthandover.transforms import make_T


def _blob(rng, centre, n, spread=0.002):
    return centre + rng.normal(scale=spread, size=(n, 3))


def _two_blobs(rng, n_big=120, n_small=80):
    big = _blob(rng, np.array([0.0, 0.0, 0.0]), n_big)
    small = _blob(rng, np.array([0.2, 0.0, 0.0]), n_small)
    far = rng.uniform(-0.3, 0.3, (40, 3))  # low-probability background
    p = np.concatenate([small, big, far])
    prob = np.concatenate([np.full(n_small, 0.9), np.full(n_big, 0.7), np.full(40, 0.1)])
    n = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    return p, n, prob


def test_two_blobs_bigger_chosen(rng):
    p, n, prob = _two_blobs(rng)
    c = largest_contact_cluster(p, n, prob)
    assert c.fallback is None
    assert len(c) == 120 and c.cluster_sizes == (120, 80)
    np.testing.assert_array_equal(c.indices, np.arange(80, 200))
    assert np.linalg.norm(c.centroid_world) < 0.005
    assert c.n_above_threshold == 200
    js = c.to_json()
    assert js["n_clusters"] == 2 and js["fallback"] is None


def test_threshold_moves_the_choice(rng):
    # at threshold 0.8 only the small (0.9) blob passes
    p, n, prob = _two_blobs(rng)
    c = largest_contact_cluster(p, n, prob, ClusterConfig(threshold=0.8))
    assert len(c) == 80 and c.indices.max() < 80
    assert c.to_json()["threshold"] == 0.8 and not c.threshold_derived


def test_threshold_from_the_contact_stage_is_recorded_as_derived(rng):
    """No cluster threshold set: the contact stage's one is used and recorded as derived,
    and the setting itself stays None (never overwritten)."""
    p, n, prob = _two_blobs(rng)
    c = largest_contact_cluster(p, n, prob, ClusterConfig(), default_threshold=0.8)
    assert len(c) == 80 and c.threshold == 0.8 and c.threshold_derived
    js = c.to_json()
    assert js["threshold"] == 0.8 and js["threshold_derived"] is True
    assert js["config"]["threshold"] is None
    # an explicit setting wins over the contact stage's threshold
    c = largest_contact_cluster(p, n, prob, ClusterConfig(threshold=0.5), default_threshold=0.8)
    assert c.threshold == 0.5 and not c.threshold_derived and len(c) > 80


def test_fallback_below_threshold(rng):
    p, n, _ = _two_blobs(rng)
    prob = np.linspace(0.0, 0.4, len(p))
    c = largest_contact_cluster(p, n, prob, ClusterConfig(fallback_top_k=10))
    assert c.fallback == "below_threshold" and c.n_above_threshold == 0
    np.testing.assert_array_equal(c.indices, np.arange(len(p) - 10, len(p)))


def test_fallback_dbscan_noise(rng):
    p = rng.uniform(-1, 1, (30, 3))  # sparse: every point is noise at eps = 1 cm
    prob = np.linspace(0.5, 1.0, 30)
    c = largest_contact_cluster(p, np.ones((30, 3)), prob, ClusterConfig(fallback_top_k=5))
    assert c.fallback == "dbscan_noise" and c.cluster_sizes == ()
    np.testing.assert_array_equal(c.indices, np.arange(25, 30))


def test_empty_and_bad_input():
    c = largest_contact_cluster(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    assert c.fallback == "no_points" and len(c) == 0 and c.to_json()["centroid_world"] is None
    with pytest.raises(InputError):
        largest_contact_cluster(np.zeros((4, 2)), np.zeros((4, 2)), np.zeros(4))
    with pytest.raises(InputError):
        largest_contact_cluster(np.full((4, 3), np.nan), np.zeros((4, 3)), np.zeros(4))
    with pytest.raises(InputError):
        ClusterConfig(threshold=1.5)


def test_rerank_formula_and_orders():
    S = np.array([0.9, 0.8, 0.5, 0.3])
    O = np.array([0.8, 0.0, 0.1, 0.0])
    r = rank_from_scores(S, O, RerankConfig())
    # hand-computed C = 0.5 S - 0.5 O
    np.testing.assert_allclose(r.C, [0.05, 0.40, 0.20, 0.15])
    assert r.order.tolist() == [1, 2, 3, 0] and r.rank.tolist() == [3, 0, 1, 2]
    a1 = rank_from_scores(S, O, RerankConfig(rank_by="score"))
    assert a1.order.tolist() == [0, 1, 2, 3]
    np.testing.assert_allclose(a1.C, r.C)  # C is reported the same way under a1
    lam = rank_from_scores(S, O, RerankConfig(lam=0.9))
    np.testing.assert_allclose(lam.C, 0.9 * S - 0.1 * O)
    assert lam.order.tolist() == [0, 1, 2, 3]  # C = 0.73, 0.72, 0.44, 0.27
    np.testing.assert_allclose(combined_score(S, O, 1.0), S)
    with pytest.raises(InputError):
        RerankConfig(rank_by="best")


def test_rerank_ties_broken_by_score():
    r = rank_from_scores(np.array([0.2, 0.6]), np.array([0.0, 0.4]), RerankConfig())
    assert r.C[0] == pytest.approx(r.C[1]) and r.order.tolist() == [1, 0]


def test_rerank_grasps_prefers_unoccluding_grasp():
    """Contacts on top of a plane (normals +z); grasp 0 comes from above (covers them), grasp 1
    from the side far away; grasp 0 has the higher S but ranks second under ours."""
    v = np.arange(-0.02, 0.021, 0.01)
    x, y = np.meshgrid(v, v)
    p = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    n = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    from contacthandover.grasping.cluster import largest_contact_cluster

    cluster = largest_contact_cluster(p, n, np.ones(len(p)))
    R_down = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    T = np.stack([make_T(R_down, [0, 0, 0.035]), make_T(np.eye(3), [0.5, 0, 0])])
    grasps = Grasps(T, np.array([0.7, 0.6]), np.array([0.04, 0.04]), np.zeros((2, 3)))
    r = rerank_grasps(grasps, cluster, T)
    assert r.O[0] == 1.0 and r.O[1] == 0.0
    assert r.order.tolist() == [1, 0]
    assert rerank_grasps(grasps, cluster, T, RerankConfig(rank_by="score")).order.tolist() == [0, 1]
    empty = largest_contact_cluster(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    re = rerank_grasps(grasps, empty, T)
    assert not re.occlusion_defined and re.order.tolist() == [0, 1]
    with pytest.raises(InputError):
        rerank_grasps(grasps, cluster, T[:1])


def test_rerank_with_no_grasps_is_empty_not_a_crash():
    """No candidate above the score threshold: empty scores and order, no exception."""
    from contacthandover.grasping.cluster import largest_contact_cluster
    from contacthandover.grasping.grasps import Grasps
    from contacthandover.grasping.rerank import rerank_grasps

    rng = np.random.default_rng(0)
    p = rng.normal(size=(50, 3)) * 0.01
    n = p / np.linalg.norm(p, axis=1, keepdims=True)
    cluster = largest_contact_cluster(p, n, np.ones(50))
    none = Grasps(np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0), np.zeros((0, 3)))
    res = rerank_grasps(none, cluster, np.zeros((0, 4, 4)))
    assert res.S.shape == res.O.shape == res.order.shape == (0,)
