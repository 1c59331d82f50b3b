"""The orientation oracle against a brute-force search over the same candidates."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.delivery.oracle import CandidateScore, oracle_orientation
from contacthandover.delivery.orientation import (
    OrientationConfig,
    choose_orientation,
    object_poses,
    orientation_candidates,
)

POINT = np.array([0.8, 0.1, 1.1])
EYE = np.array([1.6, 0.0, 1.6])
T_OBJ_GRIPPER = np.eye(4)
T_OBJ_GRIPPER[:3, 3] = [0.0, 0.0, 0.05]
TARGET = np.array([0.6, -0.48, 0.64])  # where the "ground truth" wants the object's x axis


def reach_up(T_world_gripper):  # reachable: object x axis not pointing down
    return bool(T_world_gripper[2, 0] > -0.1)


def score_towards(threshold=0.9):
    def score(T_world_obj, T_world_gripper, ik):
        np.testing.assert_allclose(T_world_gripper, T_world_obj @ T_OBJ_GRIPPER)
        v = float(0.5 + 0.5 * T_world_obj[:3, 0] @ TARGET)
        r = float(0.5 + 0.5 * T_world_obj[:3, 1] @ [0, 0, 1])
        return CandidateScore(v > threshold and r > 0.5, v, r)

    return score


def test_oracle_picks_the_best_reachable_candidate_of_the_grid():
    pts = np.array([[0.03, 0.0, 0.0], [0.04, 0.01, 0.0]])
    out = oracle_orientation(POINT, T_OBJ_GRIPPER, pts, EYE, reach_up, score_towards())
    R = orientation_candidates(45.0)
    T = object_poses(R, POINT, np.zeros(3))
    ok = [reach_up(t @ T_OBJ_GRIPPER) for t in T]
    scores = [score_towards()(t, t @ T_OBJ_GRIPPER, None) for t in T]
    best = max((s.key, -k) for k, s in enumerate(scores) if ok[k])
    assert out.result.success and out.result.level == "grid" and out.result.method == "oracle"
    assert out.best.key == best[0]
    np.testing.assert_allclose(out.result.T_world_obj, T[-best[1]])
    assert out.n_scored == sum(ok) and out.result.n_tested == len(T)  # every candidate tested
    assert out.n_success == sum(s.success for k, s in enumerate(scores) if ok[k])
    assert 0 < out.n_success < out.n_scored
    assert set(out.to_json()["oracle"]) == {"best", "n_scored", "n_success", "score_seconds"}


def test_success_comes_before_the_mean():
    # only a narrow set succeeds; a candidate with a higher mean that fails must lose
    def score(T_world_obj, T_world_gripper, ik):
        x = T_world_obj[:3, 0]
        if x @ [0, 0, 1] > 0.99:  # pointing up: succeeds with a low mean
            return CandidateScore(True, 0.51, 0.51)
        return CandidateScore(False, 0.5, 1.0)  # fails with mean 0.75

    out = oracle_orientation(POINT, T_OBJ_GRIPPER, np.zeros((0, 3)), EYE, reach_up, score)
    assert out.best.success and out.result.T_world_obj[2, 0] > 0.99


def test_with_constant_scores_it_picks_what_ours_picks():
    pts = np.array([[0.05, 0.0, 0.0], [0.05, 0.02, 0.01]])

    def flat(T_world_obj, T_world_gripper, ik):
        return CandidateScore(False, 0.3, 0.3)

    out = oracle_orientation(POINT, T_OBJ_GRIPPER, pts, EYE, reach_up, flat)
    ours = choose_orientation(POINT, T_OBJ_GRIPPER, pts, EYE, reach_up)
    np.testing.assert_allclose(out.result.T_world_obj, ours.T_world_obj)


def test_widens_only_when_the_grid_is_unreachable_and_fails_when_nothing_is():
    grid_keys = {np.round(R, 6).tobytes() for R in orientation_candidates(45.0)}

    def finer_only(T_world_gripper):
        return np.round(T_world_gripper[:3, :3], 6).tobytes() not in grid_keys

    cfg = OrientationConfig(widen_max_ik_calls=20)
    out = oracle_orientation(
        POINT, T_OBJ_GRIPPER, np.zeros((0, 3)), EYE, finer_only, score_towards(), cfg
    )
    assert out.result.success and out.result.level == "finer_rotations"
    assert out.n_scored == 20 and out.result.ik_calls == 208 + 20  # the widening budget holds
    none = oracle_orientation(
        POINT, T_OBJ_GRIPPER, np.zeros((0, 3)), EYE, lambda T: False, score_towards(), cfg
    )
    assert not none.result.success and none.best is None and "none of" in none.result.failure


@pytest.mark.parametrize("bad", [np.full(3, np.nan), np.zeros(2)])
def test_bad_point_raises(bad):
    from contacthandover.errors import InputError

    with pytest.raises(InputError):
        oracle_orientation(bad, T_OBJ_GRIPPER, np.zeros((0, 3)), EYE, reach_up, score_towards())


@pytest.mark.parametrize("threshold", [0.9, 0.99, 2.0])  # some successes / few / none
def test_shortcuts_give_the_exhaustive_answer_with_fewer_ik_calls(threshold):
    pts = np.array([[0.03, 0.0, 0.0], [0.04, 0.01, 0.0]])
    full_calls, quick_calls = [], []

    def reachable(T):
        full_calls.append(1)
        return reach_up(T)

    def quick(T):  # implies `reachable` (a strict subset of its successes)
        quick_calls.append(1)
        return reach_up(T) and T[1, 0] > 0.0

    def r_of(T_world_obj, T_world_gripper):
        return float(0.5 + 0.5 * T_world_obj[:3, 1] @ [0, 0, 1])

    score = score_towards(threshold)
    exhaustive = oracle_orientation(POINT, T_OBJ_GRIPPER, pts, EYE, reach_up, score)
    fast = oracle_orientation(
        POINT, T_OBJ_GRIPPER, pts, EYE, reachable, score, reachability=r_of, quick_reachable=quick
    )
    np.testing.assert_allclose(fast.result.T_world_obj, exhaustive.result.T_world_obj)
    assert fast.best == exhaustive.best
    assert len(full_calls) < 208 and len(full_calls) + len(quick_calls) <= 2 * 208
    assert fast.n_scored <= exhaustive.n_scored


def test_a_bound_that_disagrees_with_the_score_is_an_error():
    from contacthandover.errors import ContactHandoverError

    with pytest.raises(ContactHandoverError, match="reachability bound"):
        oracle_orientation(
            POINT,
            T_OBJ_GRIPPER,
            np.zeros((0, 3)),
            EYE,
            reach_up,
            score_towards(),
            reachability=lambda T_o, T_g: 0.123,
        )
