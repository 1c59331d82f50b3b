"""DBSCAN cluster choice, its fallbacks, and the re-ranking formula."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.errors import InputError
from contacthandover.grasping.cluster import ClusterConfig, dbscan_labels, largest_contact_cluster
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


# ---------------------------------------------------------------- DBSCAN as scikit-learn's


def _sklearn_dbscan(points, eps, min_samples):
    """scikit-learn's plain DBSCAN: (labels, core mask), the reference."""
    from sklearn.cluster import DBSCAN

    db = DBSCAN(eps=eps, min_samples=min_samples).fit(points)
    core = np.zeros(len(points), bool)
    core[db.core_sample_indices_] = True
    return db.labels_, core


def _assert_same_dbscan(points, eps=0.01, min_samples=5):
    labels, core = dbscan_labels(points, eps, min_samples)
    ref_labels, ref_core = _sklearn_dbscan(points, eps, min_samples)
    np.testing.assert_array_equal(core, ref_core)  # same core points
    np.testing.assert_array_equal(labels, ref_labels)  # same labels, same numbering


def _shell(rng, spacing, kind):
    """Voxel-centre surface points of a sphere or box (the shape of a fused grid's surface),
    rigidly moved to a random pose: (N, 3) metres."""
    from scipy.spatial.transform import Rotation

    from contacthandover.transforms import apply

    r = int(round(0.04 / spacing))
    ijk = np.argwhere(np.ones((2 * r + 1,) * 3, bool)) - r
    d = np.linalg.norm(ijk, axis=1) if kind == "sphere" else np.abs(ijk).max(1)
    pts = ijk[(d <= r) & (d > r - 1)] * spacing
    T = make_T(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-0.5, 0.5, 3))
    return apply(T, pts)


def test_dbscan_labels_equal_sklearn_on_random_clouds(rng):
    for _ in range(40):
        n = int(rng.integers(1, 1500))
        points = rng.uniform(-0.08, 0.08, (n, 3)) * rng.uniform(0.2, 1.5)
        eps, min_samples = float(rng.uniform(0.004, 0.02)), int(rng.integers(1, 12))
        _assert_same_dbscan(points, eps, min_samples)
    duplicated = np.repeat(rng.uniform(-0.05, 0.05, (60, 3)), 3, axis=0)
    _assert_same_dbscan(duplicated)
    _assert_same_dbscan(rng.uniform(-0.01, 0.01, (7, 3)))  # scikit-learn's brute-force size


@pytest.mark.parametrize("kind", ["sphere", "box"])
@pytest.mark.parametrize("spacing", [0.002, 0.003, 0.004])
def test_dbscan_labels_equal_sklearn_on_surfaces(rng, kind, spacing):
    """Surface point sets of the grids' voxel sizes, thinned at random to a patch whose
    density falls off from its centre (the thresholded contacts): core, border and noise."""
    points = _shell(rng, spacing, kind)
    centre = points[rng.integers(len(points))]
    d = np.linalg.norm(points - centre, axis=1)
    keep = rng.random(len(points)) < 0.7 * np.exp(-((d / 0.02) ** 2)) + 0.02
    labels, core = dbscan_labels(points[keep], 0.01, 5)
    assert (labels >= 0).any() and (~core & (labels >= 0)).any() and (labels == -1).any()
    _assert_same_dbscan(points[keep])
    _assert_same_dbscan(points)


def test_dbscan_labels_ties_at_eps_go_to_sklearn(monkeypatch):
    """Points exactly eps apart: the distance test is scikit-learn's to decide."""
    from contacthandover.grasping import cluster as module

    calls = []
    real = module._dbscan_sklearn
    monkeypatch.setattr(
        module, "_dbscan_sklearn", lambda *a: calls.append(1) or real(*a), raising=True
    )
    line = np.stack([np.arange(20) * 0.005, np.zeros(20), np.zeros(20)], axis=1)
    _assert_same_dbscan(line, eps=0.01, min_samples=5)
    assert calls


@pytest.fixture(scope="module")
def predicted_contacts():
    """The contact model's predictions on the surfaces of four objects (their mesh
    voxelization, moved to a random world pose): object -> (points (N, 3), prob (N,),
    the model's threshold)."""
    from scipy.spatial.transform import Rotation

    from contacthandover.contacts.examples import example_from_maps
    from contacthandover.contacts.maps import load_object_maps
    from contacthandover.contacts.voxnet import ContactModel
    from contacthandover.transforms import apply

    model = ContactModel.from_pretrained("all")
    rng = np.random.default_rng(1)
    out = {}
    for name in ("mug", "apple", "flashlight", "scissors"):
        ex = example_from_maps(load_object_maps(name))
        prob = model.predict((ex.solid, ex.frame))
        i, j, k = ex.surface_ijk.T.astype(np.int64)
        T = make_T(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-1.0, 1.0, 3))
        points = apply(T, ex.frame.indices_to_points(ex.surface_ijk))
        out[name] = (points, prob[i, j, k].astype(np.float64), model.threshold)
    return out


def test_largest_cluster_equals_sklearns_on_predicted_contacts(predicted_contacts):
    """On real predictions, at the model's threshold and around it: the same labels, core
    points and largest cluster as scikit-learn's plain DBSCAN."""
    for name, (points, prob, threshold) in predicted_contacts.items():
        for t in (threshold - 0.15, threshold, threshold + 0.1):
            above = np.nonzero(prob >= t)[0]
            if len(above) == 0:
                continue
            _assert_same_dbscan(points[above])
            ref, _ = _sklearn_dbscan(points[above], 0.01, 5)
            ids = np.unique(ref[ref >= 0])
            c = largest_contact_cluster(points, np.ones_like(points), prob, ClusterConfig(t))
            if ids.size == 0:
                assert c.fallback == "dbscan_noise", name
                continue
            sizes = np.array([(ref == i).sum() for i in ids])
            mass = np.array([prob[above][ref == i].sum() for i in ids])
            order = np.lexsort((ids, -mass, -sizes))
            assert c.fallback is None and c.cluster_sizes == tuple(sizes[order]), name
            np.testing.assert_array_equal(c.indices, above[ref == ids[order[0]]])
