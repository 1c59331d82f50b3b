"""Candidate selection as Contact-GraspNet's inference does it (`grasps.select_candidates`):
the first threshold on one pass; more forward passes (their union) when it leaves nothing;
then the second threshold; the record of what was used."""

from __future__ import annotations

import numpy as np

from contacthandover.grasping.grasps import (
    FIRST_THRESHOLD,
    SECOND_THRESHOLD,
    Grasps,
    concatenate,
    select_candidates,
)


def _grasps(scores) -> Grasps:
    s = np.asarray(scores, float)
    T = np.repeat(np.eye(4)[None], len(s), 0)
    T[:, 0, 3] = s  # tag each grasp by its score
    return Grasps(T, s, np.full(len(s), 0.03), np.zeros((len(s), 3)))


def _scripted(*passes):
    it = iter(passes)
    calls = []

    def predict():
        calls.append(1)
        return _grasps(next(it))

    return predict, calls


def test_first_pass_above_threshold_is_kept_as_is():
    predict, calls = _scripted([0.5, 0.1, 0.23, 0.22])
    g = select_candidates(predict)
    assert len(calls) == 1
    np.testing.assert_allclose(g.scores, [0.5, 0.23])  # in the network's order, S >= 0.23
    assert g.selection["threshold"] == FIRST_THRESHOLD and g.selection["passes"] == 1


def test_more_passes_when_the_first_leaves_nothing():
    predict, calls = _scripted([0.1, 0.2], [0.15], [0.3, 0.05], [0.9])
    g = select_candidates(predict)
    assert len(calls) == 3  # stops at the first pass that yields one
    np.testing.assert_allclose(g.scores, [0.3])
    assert g.selection == {
        "threshold": FIRST_THRESHOLD,
        "first_threshold": FIRST_THRESHOLD,
        "passes": 3,
        "view": "head camera",
        "best_score": 0.3,
        "usable": True,
    }


def test_second_threshold_after_all_passes_then_none():
    predict, calls = _scripted([0.1], [0.2], [0.195, 0.05])
    g = select_candidates(predict, max_passes=3)
    assert len(calls) == 3
    np.testing.assert_allclose(g.scores, [0.2, 0.195])  # S >= 0.19 over the union
    assert g.selection["threshold"] == SECOND_THRESHOLD
    predict, _ = _scripted([0.1], [0.05])
    none = select_candidates(predict, max_passes=2)
    assert len(none) == 0 and none.selection["threshold"] is None
    assert none.selection["best_score"] == 0.1
    predict, _ = _scripted([], [])
    assert select_candidates(predict, max_passes=2).selection["best_score"] is None


def test_concatenate_and_subset_keep_rows_and_record():
    a, b = _grasps([0.4, 0.3]), _grasps([0.9])
    u = concatenate([a, b])
    np.testing.assert_allclose(u.scores, [0.4, 0.3, 0.9])
    np.testing.assert_allclose(u.T_world_grasp[:, 0, 3], u.scores)
    g = Grasps(u.T_world_grasp, u.scores, u.widths_m, u.contact_points_world, {"passes": 2})
    assert g.subset(np.array([2])).selection == {"passes": 2}
    assert len(concatenate([_grasps([]), _grasps([])])) == 0


def test_candidates_none_of_which_is_usable_count_as_none():
    """E.g. every candidate of a flat object hits the table: more passes, then the second
    threshold, and the unusable candidates are returned only when nothing better came."""
    usable = lambda g: bool((g.scores > 0.5).any())  # noqa: E731 - a stand-in check
    predict, calls = _scripted([0.3, 0.4], [0.45], [0.6, 0.2])
    g = select_candidates(predict, usable=usable)
    assert len(calls) == 3 and g.selection["usable"] and g.selection["threshold"] == 0.23
    np.testing.assert_allclose(g.scores, [0.3, 0.4, 0.45, 0.6])
    predict, calls = _scripted([0.3], [0.2])
    g = select_candidates(predict, max_passes=2, usable=usable)
    assert len(calls) == 2 and not g.selection["usable"]
    np.testing.assert_allclose(g.scores, [0.3])  # S >= 0.23 kept: the second threshold adds
    assert g.selection["threshold"] == FIRST_THRESHOLD  # nothing usable either
