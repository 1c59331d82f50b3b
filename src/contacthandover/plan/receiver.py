"""The receiver from a body tracker's keypoints (robot world frame, metres, z up) as the
`HumanModel` the delivery stages take.

Keypoints (JSON object, each a 3-list): ``left_eye``, ``right_eye`` (or one ``eyes``
mid-point), ``left_shoulder``, ``right_shoulder``, ``left_elbow``, ``right_elbow``,
``left_wrist``, ``right_wrist``. Optional keypoints: ``hip`` (or ``left_hip`` and
``right_hip``: the waist height; default shoulder height - 0.288 H), ``<hand>_hand_tip``
(the reaching hand's middle fingertip: hand length and centre; default 0.108 H along the
forearm). Optional: ``hand`` ("right" | "left", the reaching
arm; default right), ``height_m`` (stature; default eye height / 0.936), ``mass_kg``
(default 70), ``posture`` ("standing" | "seated"), ``floor_z_m`` (default 0),
``max_shoulder_torque_nm`` (default 20). Segment ratios are Winter's (as `sim.human`):
hand length 0.108 H, hip 0.530 H, segment masses 2.8 / 1.6 / 0.6 % of body mass.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from contacthandover.errors import InputError
from contacthandover.human_model import HANDS, POSTURES, HumanModel

KEYPOINTS = tuple(
    f"{side}_{part}" for part in ("shoulder", "elbow", "wrist") for side in ("left", "right")
)
EYE_RATIO, HIP_RATIO, HAND_RATIO = 0.936, 0.530, 0.108


def _point(data: dict, key: str) -> np.ndarray:
    if key not in data:
        raise InputError(f"receiver keypoints: '{key}' is missing (need {', '.join(KEYPOINTS)})")
    try:
        p = np.asarray(data[key], float).reshape(3)
    except (TypeError, ValueError):
        raise InputError(f"receiver keypoints: '{key}' must be [x, y, z] metres") from None
    if not np.isfinite(p).all():
        raise InputError(f"receiver keypoints: '{key}' is not finite")
    return p


def _horizontal_unit(v: np.ndarray, what: str) -> np.ndarray:
    h = np.array([v[0], v[1], 0.0])
    n = np.linalg.norm(h)
    if n < 1e-3:
        raise InputError(f"receiver keypoints: {what} has no horizontal direction")
    return h / n


def receiver_from_keypoints(data: dict) -> HumanModel:
    """The `HumanModel` of tracked keypoints (module docstring); `InputError` (one line)
    for a missing or malformed keypoint, a bad option or an arm of implausible length."""
    if not isinstance(data, dict):
        raise InputError("receiver keypoints must be a JSON object of named [x, y, z] points")
    p = {k: _point(data, k) for k in KEYPOINTS}
    if "eyes" in data:
        eye = _point(data, "eyes")
    else:
        eye = 0.5 * (_point(data, "left_eye") + _point(data, "right_eye"))
    hand = str(data.get("hand", "right"))
    posture = str(data.get("posture", "standing"))
    if hand not in HANDS or posture not in POSTURES:
        raise InputError(
            f"receiver keypoints: hand '{hand}' / posture '{posture}'; use one of "
            f"{', '.join(HANDS)} / {', '.join(POSTURES)}"
        )
    floor_z = float(data.get("floor_z_m", 0.0))
    height = float(data.get("height_m", (eye[2] - floor_z) / EYE_RATIO))
    mass = float(data.get("mass_kg", 70.0))
    if not (0.5 < height < 2.5 and 20 < mass < 250):
        raise InputError(
            f"receiver keypoints: height {height:.2f} m / mass {mass:.0f} kg implausible; "
            "keypoints in metres, robot world frame?"
        )
    right = _horizontal_unit(p["right_shoulder"] - p["left_shoulder"], "left->right shoulder")
    forward = np.cross([0.0, 0.0, 1.0], right)
    sh, el, wr = (p[f"{hand}_{k}"] for k in ("shoulder", "elbow", "wrist"))
    upper, fore = float(np.linalg.norm(sh - el)), float(np.linalg.norm(el - wr))
    if not (0.1 < upper < 0.6 and 0.1 < fore < 0.6):
        raise InputError(
            f"receiver keypoints: {hand} upper arm {upper:.2f} m, forearm {fore:.2f} m; "
            "keypoints in metres, robot world frame?"
        )
    tip_key = f"{hand}_hand_tip"
    # no tracked tip: the hand continues the forearm for HAND_RATIO of the stature
    tip = _point(data, tip_key) if tip_key in data else wr + HAND_RATIO * height * (wr - el) / fore
    if "hip" in data:
        waist_z = float(_point(data, "hip")[2])
    elif "left_hip" in data or "right_hip" in data:
        waist_z = float(0.5 * (_point(data, "left_hip") + _point(data, "right_hip"))[2])
    else:
        waist_z = float(sh[2] - (0.818 - HIP_RATIO) * height)
    centre = 0.5 * (p["left_shoulder"] + p["right_shoulder"])
    T_world_base = np.eye(4)
    T_world_base[:3, 0], T_world_base[:3, 1] = forward, -right
    T_world_base[:3, 2] = [0.0, 0.0, 1.0]
    T_world_base[:3, 3] = [centre[0], centre[1], floor_z]
    seated = posture == "seated"
    return HumanModel.from_landmarks(
        shoulder_world=sh,
        elbow_world=el,
        wrist_world=wr,
        hand_tip_world=tip,
        waist_z_m=waist_z,
        floor_z_m=floor_z,
        mass_kg=mass,
        T_world_base=T_world_base,
        height_m=height,
        eye_world=eye,
        forward_world=forward,
        right_world=right,
        hand=hand,
        posture=posture,
        max_shoulder_torque_nm=float(data.get("max_shoulder_torque_nm", 20.0)),
        lap_height_m=float(data["lap_height_m"]) if seated and "lap_height_m" in data else None,
    )


BODY_PAD_M = 0.06  # half a limb's thickness around its keypoints
TORSO_PAD_M = 0.10  # half the torso's depth (and the shoulders' width beyond their joints)


def body_from_keypoints(data: dict):
    """The receiver's body as axis-aligned world boxes (`delivery.constraints.ReceiverBody`,
    what ours+' clearance constraint keeps the object and the gripper away from): the torso
    (shoulders down to the hips, padded by `TORSO_PAD_M`), the head (a 0.22 m cube round the eyes)
    and each upper arm and forearm (its two keypoints padded by `BODY_PAD_M`). Keypoints as
    `receiver_from_keypoints` takes them (checked there first)."""
    from contacthandover.delivery.constraints import ReceiverBody

    human = receiver_from_keypoints(data)
    p = {k: _point(data, k) for k in KEYPOINTS}
    eye = np.asarray(human.eye_world, float)
    waist_z = float(human.T_world_base[2, 3] + human.waist_height_m)
    shoulders = np.stack([p["left_shoulder"], p["right_shoulder"]])
    boxes = [
        (
            np.minimum(shoulders.min(0) - TORSO_PAD_M, [np.inf, np.inf, waist_z]),
            shoulders.max(0) + TORSO_PAD_M,
        ),
        (eye - 0.11, eye + 0.11),
    ]
    for side in ("left", "right"):
        for a, b in (("shoulder", "elbow"), ("elbow", "wrist")):
            ends = np.stack([p[f"{side}_{a}"], p[f"{side}_{b}"]])
            boxes.append((ends.min(0) - BODY_PAD_M, ends.max(0) + BODY_PAD_M))
    lo, hi = (np.array([b[i] for b in boxes]) for i in (0, 1))
    return ReceiverBody(lo, hi, np.asarray(human.T_world_base, float)[:2, 3])


def read_keypoints(path: Path | str) -> dict:
    """The keypoints JSON object of a file; `InputError` for a missing/unreadable file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"--receiver-keypoints {path}: no such file")
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"--receiver-keypoints {path}: not readable JSON ({exc})") from None


def load_keypoints(path: Path | str) -> HumanModel:
    """`receiver_from_keypoints` of a JSON file; `InputError` for a missing/unreadable file."""
    return receiver_from_keypoints(read_keypoints(path))


def keypoints_from_landmarks(landmarks_world: dict) -> dict:
    """Tracker-style keypoints from a simulated figure's landmarks (scene.json's
    ``receiver.landmarks_world``): for examples and tests on frames from `perceive`."""
    out = {k: list(map(float, landmarks_world[k])) for k in KEYPOINTS}
    out["eyes"] = list(map(float, landmarks_world["eye"]))
    for key in ("hip", "right_hand_tip", "left_hand_tip"):
        if key in landmarks_world:
            out[key] = list(map(float, landmarks_world[key]))
    return out
