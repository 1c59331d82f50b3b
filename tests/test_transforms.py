"""The quaternion form of the geodesic angle against the matrix form and an analytic angle."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contacthandover.transforms import R_from_quat_xyzw, angle_between_rotations, quaternion_angle


def test_quaternion_angle_matches_the_matrix_angle_over_the_whole_range():
    rng = np.random.default_rng(0)
    a = Rotation.random(400, random_state=1)
    # relative rotations from 1e-9 rad to just below pi about random axes
    angles = np.concatenate([np.geomspace(1e-9, 1e-2, 100), rng.uniform(0, np.pi - 1e-6, 300)])
    axes = rng.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    b = a * Rotation.from_rotvec(axes * angles[:, None])
    for qa, qb, ra, rb, want in zip(
        a.as_quat(), b.as_quat(), a.as_matrix(), b.as_matrix(), angles, strict=True
    ):
        got = quaternion_angle(qa, qb)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)
        assert got == pytest.approx(angle_between_rotations(ra, rb), rel=1e-9, abs=1e-12)
        assert quaternion_angle(qa, -qb) == pytest.approx(got, abs=1e-15)  # q and -q alike


def test_quaternion_angle_of_a_half_turn_is_pi():
    assert quaternion_angle((0, 0, 0, 1), (0, 0, 1, 0)) == pytest.approx(np.pi)


def test_the_quaternion_matrix_is_scipys_to_the_bit():
    rng = np.random.default_rng(3)
    quats = rng.normal(size=(20000, 4))
    quats[:10000] /= np.linalg.norm(quats[:10000], axis=1, keepdims=True)  # unit and not
    for q in quats:
        assert np.array_equal(R_from_quat_xyzw(q), Rotation.from_quat(q).as_matrix())
    with pytest.raises(ValueError):  # scipy's refusal of a zero quaternion stays
        R_from_quat_xyzw((0.0, 0.0, 0.0, 0.0))
