"""Orientation candidates, the contact-facing choice against brute force, widening, failure."""

from __future__ import annotations

import numpy as np
import pytest

from contacthandover.delivery.orientation import (
    OrientationConfig,
    ReachabilityCache,
    choose_orientation,
    grasp_in_object,
    orientation_candidates,
    random_reachable_orientation,
    to_object_frame,
)
from contacthandover.errors import InputError
from contacthandover.transforms import make_T

POINT = np.array([0.0, 1.65, 0.95])
EYE = np.array([0.0, 2.0, 1.55])
# toy object: a handle-like contact cluster 8 cm along the object's +y, a few points
CLUSTER_OBJ = np.array(
    [[0.0, 0.08, 0.0], [0.01, 0.09, 0.0], [-0.01, 0.085, 0.01], [0.0, 0.075, -0.01]]
)
# the gripper holds the object 10 cm along the object's -x, approaching along +x_obj
T_OBJ_GRIPPER = make_T(np.eye(3), [-0.10, 0.0, 0.0])


def test_candidate_sets():
    R = orientation_candidates(45.0)
    assert R.shape == (208, 3, 3)
    np.testing.assert_allclose(
        np.einsum("kji,kjl->kil", R, R), np.tile(np.eye(3), (208, 1, 1)), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    # distinct: pairwise geodesic angles at least 35 deg
    tr = np.einsum("aij,bij->ab", R, R)
    np.fill_diagonal(tr, -1.0)
    assert np.rad2deg(np.arccos(np.clip((tr.max() - 1) / 2, -1, 1))) > 35.0
    # every object-x direction of the 26 appears 8 times
    dirs = np.round(R[:, :, 0], 6)
    _, counts = np.unique(dirs, axis=0, return_counts=True)
    assert len(counts) == 26 and (counts == 8).all()
    assert len(orientation_candidates(22.5)) == 1568
    assert len(orientation_candidates(90.0)) == 24  # the rotation group of the cube
    with pytest.raises(InputError):
        orientation_candidates(40.0)


def _reachable_toward_plus_y(T_world_gripper):
    """Toy IK: reachable iff the gripper approach axis (x) points toward +y enough and the
    gripper is below 1.0 m."""
    return bool(T_world_gripper[1, 0] > 0.3 and T_world_gripper[2, 3] < 1.0)


def _brute_force(reachable, anchor):
    best, best_cost = None, np.inf
    for R in orientation_candidates(45.0):
        T_obj = make_T(R, POINT - R @ anchor)
        if not reachable(T_obj @ T_OBJ_GRIPPER):
            continue
        cost = 0.0
        for p in CLUSTER_OBJ:
            cost += float(np.sqrt(np.sum((R @ p + T_obj[:3, 3] - EYE) ** 2)))
        if cost < best_cost - 1e-12:
            best, best_cost = T_obj, cost
    return best, best_cost


@pytest.mark.parametrize("anchor", [np.zeros(3), np.array([0.02, -0.01, 0.03])])
def test_choice_matches_brute_force(anchor):
    res = choose_orientation(
        POINT, T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, _reachable_toward_plus_y, anchor_obj=anchor
    )
    best, best_cost = _brute_force(_reachable_toward_plus_y, anchor)
    assert res.success and res.level == "grid" and res.failure is None
    np.testing.assert_allclose(res.T_world_obj, best, atol=1e-12)
    assert res.cost_m == pytest.approx(best_cost, rel=1e-12)
    np.testing.assert_allclose(res.T_world_gripper, res.T_world_obj @ T_OBJ_GRIPPER)
    np.testing.assert_allclose(res.T_world_obj[:3, :3] @ anchor + res.T_world_obj[:3, 3], POINT)
    assert res.ik_calls == res.n_tested >= 1 and res.n_reachable_tested == 1
    js = res.to_json()
    assert js["level"] == "grid" and js["n_candidates"] == {"grid": 208}


def test_all_reachable_faces_the_cluster_to_the_eye():
    res = choose_orientation(POINT, T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, lambda T: True)
    assert res.ik_calls == 1
    c = res.T_world_obj[:3, :3] @ CLUSTER_OBJ.mean(0)
    to_eye = EYE - POINT
    cos = np.dot(c, to_eye) / np.linalg.norm(c) / np.linalg.norm(to_eye)
    assert cos > np.cos(np.deg2rad(35.0))  # within the 45-degree grid's covering radius


def test_unreachable_everywhere_is_a_recorded_failure():
    calls = []

    def never(T):
        calls.append(1)
        return False

    cfg = OrientationConfig(widen_max_ik_calls=100000)
    res = choose_orientation(POINT, T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, never, cfg)
    assert not res.success and res.T_world_gripper is None and res.T_world_obj is None
    assert res.failure == (
        "none of 2816 tested poses is reachable (2816 candidates in grid, "
        "finer_rotations, position_offsets)"
    )
    assert res.n_candidates == {"grid": 208, "finer_rotations": 1360, "position_offsets": 1248}
    assert res.ik_calls == len(calls) == 208 + 1360 + 1248 and res.n_reachable_tested == 0
    assert res.to_json()["success"] is False
    # the default budget: the grid in full, then 150 calls per widening level, recorded
    small = choose_orientation(POINT, T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, never)
    assert not small.success and small.ik_calls == 208 + 150 + 150
    assert "budget of 150 spent in finer_rotations, position_offsets" in small.failure


def test_widening_levels_are_used_and_recorded():
    # reachable only at the point moved 5 cm down (any orientation)
    target_z = (POINT - np.array([0, 0, 0.05]))[2]

    def at_offset(T):
        T_obj = T @ np.linalg.inv(T_OBJ_GRIPPER)
        return bool(abs(T_obj[2, 3] - target_z) < 1e-9)

    res = choose_orientation(POINT, T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, at_offset)
    assert res.success and res.level == "position_offsets"
    np.testing.assert_allclose(res.offset_world, [0, 0, -0.05])
    # reachable only for an orientation that is not on the 45-degree grid
    fine_only = {np.round(R, 6).tobytes() for R in orientation_candidates(22.5)} - {
        np.round(R, 6).tobytes() for R in orientation_candidates(45.0)
    }

    def fine(T):
        R = (T @ np.linalg.inv(T_OBJ_GRIPPER))[:3, :3]
        return (np.round(R, 6) + 0.0).tobytes() in fine_only and abs(T[2, 3] - 0.95) < 0.2

    res = choose_orientation(POINT, T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, fine)
    assert res.success and res.level == "finer_rotations" and res.ik_calls == 209


def test_cache_shared_between_searches():
    cache = ReachabilityCache(_reachable_toward_plus_y)
    a = choose_orientation(POINT, T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, cache)
    b = choose_orientation(POINT, T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, cache)
    assert b.ik_calls == 0 and b.cache_hits == a.n_tested
    np.testing.assert_allclose(a.T_world_obj, b.T_world_obj)


def test_random_reachable_is_seeded_and_reachable():
    r1 = random_reachable_orientation(
        POINT, T_OBJ_GRIPPER, _reachable_toward_plus_y, np.random.default_rng(3)
    )
    r2 = random_reachable_orientation(
        POINT, T_OBJ_GRIPPER, _reachable_toward_plus_y, np.random.default_rng(3)
    )
    assert r1.success and r1.method == "random"
    np.testing.assert_allclose(r1.T_world_obj, r2.T_world_obj)
    assert _reachable_toward_plus_y(r1.T_world_gripper)
    picks = {
        random_reachable_orientation(
            POINT, T_OBJ_GRIPPER, _reachable_toward_plus_y, np.random.default_rng(s)
        ).T_world_obj.tobytes()
        for s in range(8)
    }
    assert len(picks) > 3


def test_ik_result_objects_and_helpers():
    class Ik:
        def __init__(self, ok):
            self.success = ok

    res = choose_orientation(
        POINT, T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, lambda T: Ik(_reachable_toward_plus_y(T))
    )
    assert res.success and res.ik_result.success
    T_world_obj = make_T(orientation_candidates()[17], [0.3, 0.2, 0.8])
    T_world_gripper = T_world_obj @ T_OBJ_GRIPPER
    np.testing.assert_allclose(
        grasp_in_object(T_world_obj, T_world_gripper), T_OBJ_GRIPPER, atol=1e-12
    )
    pw = CLUSTER_OBJ @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
    np.testing.assert_allclose(to_object_frame(T_world_obj, pw), CLUSTER_OBJ, atol=1e-12)
    with pytest.raises(InputError):
        choose_orientation(POINT[:2], T_OBJ_GRIPPER, CLUSTER_OBJ, EYE, lambda T: True)
    empty = choose_orientation(POINT, T_OBJ_GRIPPER, np.zeros((0, 3)), EYE, lambda T: True)
    assert empty.success and empty.cost_m is None
