"""Arm model torques by hand, the position search against brute force, body-size effects."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from contacthandover.delivery.arm import ArmConfig, PlanarArm
from contacthandover.delivery.position import PositionConfig, evaluate_grid, handover_position
from contacthandover.errors import InputError

G = 9.81


def _arm():
    # round numbers for the hand calculation
    human = SimpleNamespace(
        upper_arm_m=0.30,
        forearm_m=0.25,
        hand_m=0.20,
        upper_arm_kg=2.0,
        forearm_kg=1.2,
        hand_kg=0.4,
        shoulder_world=np.array([0.0, 0.0, 1.4]),
    )
    return PlanarArm(human, np.array([1.0, 0.0, 0.0]), 1.0)


def test_torques_arm_horizontal_forward():
    """Shoulder 90, elbow 0: the whole arm horizontal, object 0.5 kg at the hand centre."""
    tau_s, tau_e = _arm().gravity_torques(np.deg2rad(90.0), 0.0, object_mass_kg=0.5)
    # elbow: forearm CoM 0.43*0.25 = 0.1075; hand CoM 0.25 + 0.506*0.2 = 0.3512;
    # object 0.25 + 0.1 = 0.35
    e = 1.2 * 0.1075 + 0.4 * 0.3512 + 0.5 * 0.35  # = 0.44448
    # shoulder: upper arm CoM 0.436*0.3 = 0.1308, the rest shifted by 0.30
    s = 2.0 * 0.1308 + 1.2 * 0.4075 + 0.4 * 0.6512 + 0.5 * 0.65  # = 1.33608
    assert tau_e == pytest.approx(G * e, rel=1e-12)
    assert tau_s == pytest.approx(G * s, rel=1e-12)
    assert G * s == pytest.approx(13.10694, abs=1e-5)


def test_torques_upper_arm_down_forearm_forward():
    """Shoulder 0, elbow 90: upper arm hanging (no lever), forearm and hand horizontal;
    then shoulder 30, elbow 60 (forearm horizontal again, upper arm leaning forward)."""
    arm = _arm()
    tau_s, tau_e = arm.gravity_torques(0.0, np.deg2rad(90.0), object_mass_kg=0.0)
    e = 1.2 * 0.1075 + 0.4 * 0.3512  # = 0.26948
    assert tau_e == pytest.approx(G * e, rel=1e-12)
    assert tau_s == pytest.approx(G * e, rel=1e-12)
    tau_s, tau_e = arm.gravity_torques(np.deg2rad(30.0), np.deg2rad(60.0), object_mass_kg=1.0)
    e = 1.2 * 0.1075 + 0.4 * 0.3512 + 1.0 * 0.35  # = 0.61948
    s = e + 2.0 * 0.1308 * 0.5 + (1.2 + 0.4 + 1.0) * 0.30 * 0.5  # sin 30 = 0.5
    assert tau_e == pytest.approx(G * e, rel=1e-12)
    assert tau_s == pytest.approx(G * s, rel=1e-12)


def test_forward_kinematics_world(human):
    arm = PlanarArm.from_human(human)
    pts = arm.joint_points(np.deg2rad(90.0), np.deg2rad(90.0))
    # upper arm forward horizontal, forearm straight up
    np.testing.assert_allclose(pts["elbow"], [human.upper_arm_m, 0.0], atol=1e-12)
    np.testing.assert_allclose(
        pts["hand"], [human.upper_arm_m, human.forearm_m + 0.5 * human.hand_m], atol=1e-12
    )
    w = arm.to_world(pts["elbow"])
    np.testing.assert_allclose(w, human.shoulder_world + human.upper_arm_m * human.forward_world)
    straight = arm.joint_points(0.0, 0.0)["hand"]
    np.testing.assert_allclose(arm.to_world(straight), human.hand_world, atol=1e-12)


def _brute_force(human, mass, config):
    """Loop over the same grid; torques from 3D cross products; own normalisation."""
    cfg = config.arm
    g = np.array([0.0, 0.0, -cfg.gravity_m_s2])
    fwd, up = human.forward_world, np.array([0.0, 0.0, 1.0])
    sh = human.shoulder_world
    L1, L2, Lh = human.upper_arm_m, human.forearm_m, human.hand_m
    waist_z = sh[2] - human.shoulder_height_m + human.waist_height_m
    rows = []
    s_vals = np.arange(cfg.shoulder_range_deg[0], cfg.shoulder_range_deg[1] + 1e-9, 5.0)
    e_vals = np.arange(cfg.elbow_range_deg[0], cfg.elbow_range_deg[1] + 1e-9, 5.0)
    for s_deg, e_deg in itertools.product(s_vals, e_vals):
        a, b = np.deg2rad(s_deg), np.deg2rad(s_deg + e_deg)
        d1 = np.sin(a) * fwd - np.cos(a) * up
        d2 = np.sin(b) * fwd - np.cos(b) * up
        elbow = sh + L1 * d1
        wrist = elbow + L2 * d2
        hand = wrist + 0.5 * Lh * d2
        if not (waist_z + 1e-9 < hand[2] < sh[2] - 1e-9):
            continue
        masses = [
            (human.upper_arm_kg, sh + cfg.com_upper_arm * L1 * d1),
            (human.forearm_kg, elbow + cfg.com_forearm * L2 * d2),
            (human.hand_kg, wrist + cfg.com_hand * Lh * d2),
            (mass, hand),
        ]
        ts = sum(np.cross(p - sh, m * g) for m, p in masses)
        te = sum(np.cross(p - elbow, m * g) for m, p in masses[1:])
        torque = np.dot(ts, ts) + np.dot(te, te)
        disp = (np.deg2rad(67.5 - s_deg)) ** 2 + (np.deg2rad(62.5 - e_deg)) ** 2
        rows.append((s_deg, e_deg, torque, disp, hand))
    T = np.array([r[2] for r in rows])
    D = np.array([r[3] for r in rows])
    f = (1 - config.alpha) * T / T.max() + config.alpha * D / D.max()
    k = int(np.argmin(f))
    return rows[k], f[k], len(rows)


@pytest.mark.parametrize("alpha,mass", [(0.5, 0.0), (0.5, 1.0), (0.2, 0.3), (0.9, 0.3)])
def test_search_matches_brute_force(human, alpha, mass):
    config = PositionConfig(alpha=alpha)
    got = handover_position(human, mass, config)
    (s_deg, e_deg, _, _, hand), f_best, n = _brute_force(human, mass, config)
    assert got.n_candidates == n
    assert (got.shoulder_deg, got.elbow_deg) == pytest.approx((s_deg, e_deg))
    assert got.f_total == pytest.approx(f_best, rel=1e-9)
    np.testing.assert_allclose(got.position_world, hand, atol=1e-12)
    js = got.to_json()
    assert js["alpha"] == alpha and len(js["position_world"]) == 3


def test_point_is_in_front_between_waist_and_shoulder(human):
    p = handover_position(human, 0.3)
    rel = p.position_world - human.shoulder_world
    assert np.dot(rel, human.forward_world) > 0.1
    assert abs(np.dot(rel, human.right_world)) < 1e-12
    assert human.waist_height_m < p.position_world[2] < human.shoulder_height_m
    grid = evaluate_grid(PlanarArm.from_human(human), 0.3)
    assert np.nanmin(grid.f_total) == pytest.approx(p.f_total)
    assert np.nanmax(grid.f_torque) == 1.0 and np.nanmax(grid.f_disp) == 1.0


def test_body_size_moves_the_point(make_human):
    winter_human = make_human
    standing = handover_position(winter_human(1.70), 0.3).position_world
    tall = handover_position(winter_human(1.90), 0.3).position_world
    short = handover_position(winter_human(1.50), 0.3).position_world
    seated = handover_position(winter_human(1.70, seat_drop_m=0.45), 0.3).position_world
    assert tall[2] > standing[2] > short[2]
    # farther forward for a longer arm
    assert tall[1] < standing[1] < short[1]  # the person faces -y
    assert seated[2] == pytest.approx(standing[2] - 0.45)


def test_bad_config_and_impossible_body(human):
    with pytest.raises(InputError):
        PositionConfig(alpha=1.5)
    with pytest.raises(InputError):
        ArmConfig(elbow_range_deg=(90.0, 10.0))
    import dataclasses

    h = human
    bad = dataclasses.replace(h, waist_height_m=h.shoulder_height_m + 0.1)
    with pytest.raises(InputError):
        handover_position(bad)
