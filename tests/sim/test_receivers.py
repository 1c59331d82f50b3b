"""Receivers: each preset's landmarks on the posed figure, the handover point that follows,
the chair, scene.json's record and the bad inputs."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from contacthandover.delivery.position import PositionConfig, handover_position, load_failure
from contacthandover.errors import InputError
from contacthandover.sim.human import (
    HEIGHT_RANGE_M,
    RECEIVER_PRESETS,
    SEAT_HEIGHT_M,
    ReceiverConfig,
    receiver_preset,
    sample_receiver,
)


@pytest.fixture(scope="module")
def receivers():
    """preset name -> (HumanModel, link positions by name, record, chair top z or None)."""
    from contacthandover import assets
    from contacthandover.errors import AssetError

    try:
        assets.assets_root()
    except AssetError as exc:
        pytest.skip(f"assets not available: {exc}")
    from contacthandover.sim.world import HandoverWorld, WorldConfig

    out = {}
    for name, cfg in RECEIVER_PRESETS.items():
        with HandoverWorld(None, 0, WorldConfig(receiver=cfg)) as w:
            fig, c = w.human, w.client
            links = {
                pb.getJointInfo(fig.body, j, physicsClientId=c)[12].decode(): np.array(
                    pb.getLinkState(fig.body, j, physicsClientId=c)[4]
                )
                for j in range(pb.getNumJoints(fig.body, physicsClientId=c))
            }
            chair_top = None
            if fig.chair is not None:
                chair_top = pb.getAABB(fig.chair, -1, physicsClientId=c)[1][2]
            from contacthandover.sim.scene import scene_record

            rec = scene_record(w, capture=[])
            out[name] = (w.human_model(), links, rec, chair_top)
    return out


def _point(hm, mass=0.3):
    return handover_position(hm, mass).position_world


@pytest.mark.parametrize(
    "name,height", [("standing", 1.70), ("standing-short", 1.55), ("standing-tall", 1.90)]
)
def test_standing_presets_scale_the_figure(receivers, name, height):
    hm, links, _, chair = receivers[name]
    assert chair is None
    assert hm.height_m == pytest.approx(height, abs=2e-3)
    assert hm.posture == "standing" and hm.hand == "right"
    # Winter's ratios hold at every stature (the figure is scaled, not stretched)
    assert hm.shoulder_height_m / height == pytest.approx(0.80, abs=0.03)
    assert hm.waist_height_m / height == pytest.approx(0.530, abs=0.02)
    assert hm.eye_world[2] / height == pytest.approx(0.936, abs=0.02)
    np.testing.assert_allclose(hm.shoulder_world, links["link11"], atol=1e-6)
    np.testing.assert_allclose(hm.elbow_world, links["link14"], atol=1e-6)
    ref = receivers["standing"][0]
    assert hm.arm_length_m == pytest.approx(ref.arm_length_m * height / 1.70, rel=0.01)
    p = _point(hm)
    assert hm.waist_height_m < p[2] < hm.shoulder_height_m


def test_seated_preset_sits_on_the_chair(receivers):
    hm, links, rec, chair_top = receivers["seated"]
    standing = receivers["standing"][0]
    assert hm.posture == "seated" and hm.height_m == pytest.approx(1.70, abs=2e-3)
    assert chair_top == pytest.approx(SEAT_HEIGHT_M, abs=0.01)  # AABB margin
    hip, knee, ankle = links["link29"], links["link32"], links["link33"]
    fwd = hm.forward_world
    # hips at 90 deg: thigh horizontal and forward; knees at 90 deg: shank vertical
    thigh, shank = knee - hip, ankle - knee
    assert abs(thigh[2]) < 0.01 and np.dot(thigh, fwd) > 0.35
    assert np.linalg.norm(shank[:2]) < 0.01 and shank[2] < -0.35
    # the seat carries the thighs: hip joint one thigh radius above the seat
    assert SEAT_HEIGHT_M < hm.waist_height_m < SEAT_HEIGHT_M + 0.12
    assert hm.lap_height_m > hm.waist_height_m
    # the landmarks come from the posed figure: same arm, lower shoulder and eyes
    np.testing.assert_allclose(hm.shoulder_world, links["link11"], atol=1e-6)
    assert hm.arm_length_m == pytest.approx(standing.arm_length_m, abs=1e-6)
    assert standing.shoulder_height_m - hm.shoulder_height_m > 0.3
    assert standing.eye_world[2] - hm.eye_world[2] > 0.3
    # the target: lower than standing (the band above the thighs, issue 23, lifts it from
    # 4 cm to 15 cm above the lap), between the waist and the shoulder
    p, q = _point(hm), _point(standing)
    assert q[2] - p[2] >= 0.1
    assert hm.waist_height_m < p[2] < hm.shoulder_height_m
    # a band above the thighs with room for half an object, 5 cm clearance and a hand
    assert p[2] >= hm.lap_height_m + PositionConfig().lap_clearance_m - 1e-9
    assert PositionConfig().lap_clearance_m >= 0.12
    assert rec["receiver"]["seat_height_m"] == SEAT_HEIGHT_M


def test_left_handed_preset_reaches_on_the_left(receivers):
    hm, links, _, _ = receivers["left-handed"]
    axis = hm.T_world_base[:3, 3]
    assert hm.hand == "left"
    np.testing.assert_allclose(hm.shoulder_world, links["link18"], atol=1e-6)
    np.testing.assert_allclose(hm.elbow_world, links["link21"], atol=1e-6)
    np.testing.assert_allclose(hm.wrist_world, links["link23"], atol=1e-6)
    assert np.dot(hm.shoulder_world - axis, hm.right_world) < -0.15
    right = receivers["standing"][0]
    assert hm.arm_length_m == pytest.approx(right.arm_length_m, abs=1e-3)  # symmetric figure
    p = _point(hm)
    assert np.dot(p - axis, hm.right_world) < -0.1  # the point is on the left of the body axis
    assert np.dot(_point(right) - axis, right.right_world) > 0.1


def test_scene_json_records_the_receiver(receivers):
    for name, (hm, _, rec, _) in receivers.items():
        r = rec["receiver"]
        assert r["preset"] == name
        assert r["parameters"] == RECEIVER_PRESETS[name].to_json()
        np.testing.assert_allclose(r["T_world_base"], hm.T_world_base)
        for key in ("right_shoulder", "left_shoulder", "hip", "eye", "right_elbow"):
            assert len(r["landmarks_world"][key]) == 3
        np.testing.assert_allclose(r["landmarks_world"]["eye"], hm.eye_world)
        assert rec["human"]["hand"] == hm.hand


def test_position_and_facing_relative_to_the_robot():
    cfg = ReceiverConfig(distance_m=2.5, bearing_deg=30.0, facing_deg=-20.0)
    x, y, yaw = cfg.T_world_base_xy_yaw()
    assert np.hypot(x, y) == pytest.approx(2.5)
    # facing the robot's start (the origin) would be yaw = bearing; turned 20 deg clockwise
    assert np.arctan2(-y, -x) == pytest.approx(np.deg2rad(30.0))
    assert yaw == pytest.approx(np.deg2rad(10.0))


@pytest.mark.parametrize(
    "kwargs,word",
    [
        ({"height_m": 1.2}, "height"),
        ({"height_m": 2.1}, "height"),
        ({"facing_deg": 180.0}, "facing away"),
        ({"distance_m": 0.5}, "distance"),
        ({"posture": "lying"}, "posture"),
        ({"hand": "both"}, "hand"),
    ],
)
def test_bad_receivers_are_one_line_errors(kwargs, word):
    with pytest.raises(InputError, match=word) as info:
        ReceiverConfig(**kwargs)
    assert "\n" not in str(info.value)


def test_presets_and_random_receivers():
    assert set(RECEIVER_PRESETS) == {
        "standing",
        "standing-short",
        "standing-tall",
        "seated",
        "left-handed",
    }
    with pytest.raises(InputError, match="standing-short"):
        receiver_preset("sitting")
    a = [sample_receiver(np.random.default_rng(s)) for s in range(20)]
    b = [sample_receiver(np.random.default_rng(s)) for s in range(20)]
    assert a == b
    assert all(HEIGHT_RANGE_M[0] <= r.height_m <= HEIGHT_RANGE_M[1] for r in a)
    assert {r.posture for r in a} == {"standing", "seated"} and {r.hand for r in a} == {
        "right",
        "left",
    }


def test_too_heavy_for_the_seated_arm_is_a_recorded_failure(receivers):
    hm = receivers["seated"][0]
    assert load_failure(handover_position(hm, 0.5), hm) is None
    heavy = handover_position(hm, 8.0)
    why = load_failure(heavy, hm)
    assert why is not None and "too heavy" in why and "seated" in why
