"""Synthetic ContactDB-style `use` contact maps: a documented stand-in for the real dataset.

For each participant id of ``datapoints.json`` (`use`) the generator draws, from an rng seeded
by a stable hash of (object, participant, `GENERATOR_VERSION`):

1. which grasp modes of ``use_grasps.yaml`` the participant uses (two-hand objects mostly both);
2. per hand, a hand size from an adult distribution (hand length and palm breadth, a 50/50
   mix of adult male and female figures), the grasp centre on the mode's segment and the palm
   side about the grasp axis;
3. the surface voxels that hand touches: a band along the axis as wide as the palm (or two
   fingertips for pinches) that wraps around the axis as far as the hand's length reaches
   (all the way round thin handles), only on surface the hand can get to (``wrap``: the held
   part and, within a finger's thickness, surfaces facing it; ``body``: the outermost surface),
   with finger gaps beyond the palm and soft edges (``touch: tips``: only the fingertips);
4. a "thermal" value per surface voxel (ambient + contact + smooth noise), a patch and a few
   specks of unobserved surface, then the same processing as real ContactDB data
   (`contacthandover.contacts.data.values_to_labels`): labels 0 / 1 / 2.

Everything here is in the object's mesh frame, metres, on the grid of `voxelize.voxelize_mesh`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np
import yaml
from scipy import ndimage

from contacthandover.contacts.voxelize import VoxelizedMesh
from contacthandover.errors import AssetError, InputError, UnknownObjectError

GENERATOR_VERSION = "synthetic-v3"

# Adult hand figures (metres): hand length wrist crease -> middle fingertip, palm breadth at
# the knuckles, (mean, s.d.) for men and women (rounded anthropometric survey values).
HAND_LENGTH_M = {"male": (0.193, 0.009), "female": (0.176, 0.008)}
PALM_BREADTH_M = {"male": (0.089, 0.004), "female": (0.078, 0.004)}
FINGERTIP_BAND_M = 0.026  # two fingertips side by side (pinch)
PALM_SHARE = 0.45  # share of the wrapped arc under the palm; beyond it, separate fingers
# Calibrated on the real ContactDB maps (docs/contacts/synthetic_vs_real.md): a real hand
# touches less than its outline. Separate fingers leave gaps about as wide as themselves
# (FINGER_DUTY of the band is in contact), and with ``touch: tips`` only the distal
# phalanges (TIP_LENGTH_M of each finger's end of the wrapped arc) touch.
FINGER_DUTY = 0.55
TIP_LENGTH_M = 0.024


@dataclass(frozen=True)
class GraspMode:
    """One way of holding an object to use it (see the header of ``use_grasps.yaml``)."""

    name: str
    kind: str
    p0: np.ndarray
    p1: np.ndarray
    axis: np.ndarray
    approach: np.ndarray | None
    spread_deg: float
    reach_m: float
    wrap_deg: float
    gap_m: float
    grip: str
    band_scale: float
    touch: str
    jitter_m: float
    weight: float
    why: str


@dataclass(frozen=True)
class ObjectGrasps:
    """The modes of one object and how participants pick among them."""

    name: str
    pick: str
    p_both: float
    modes: tuple[GraspMode, ...]


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if not np.isfinite(n) or n == 0:
        raise InputError(f"zero-length direction {v.tolist()} in use_grasps.yaml")
    return v / n


def grasps_yaml_text() -> str:
    """The packaged ``use_grasps.yaml`` text (part of the cache key of the maps)."""
    return resources.files("contacthandover.contacts").joinpath("use_grasps.yaml").read_text()


def _parse_mode(obj: str, raw: dict) -> GraspMode:
    try:
        p0, p1 = np.asarray(raw["p0"], float), np.asarray(raw["p1"], float)
        axis = _unit(raw["axis"]) if raw.get("axis") is not None else _unit(p1 - p0)
        approach = None
        if raw.get("approach") is not None:
            a = np.asarray(raw["approach"], float)
            a = a - axis * (a @ axis)
            approach = _unit(a)
        mode = GraspMode(
            name=str(raw["name"]),
            kind=str(raw["kind"]),
            p0=p0,
            p1=p1,
            axis=axis,
            approach=approach,
            spread_deg=float(raw.get("spread_deg", 180.0)),
            reach_m=float(raw["reach_m"]),
            wrap_deg=float(raw["wrap_deg"]),
            gap_m=float(raw.get("gap_m", 0.02)),
            grip=str(raw["grip"]),
            band_scale=float(raw.get("band_scale", 1.0)),
            touch=str(raw.get("touch", "hand")),
            jitter_m=float(raw.get("jitter_m", 0.004)),
            weight=float(raw.get("weight", 1.0)),
            why=str(raw["why"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise AssetError(f"use_grasps.yaml: bad mode for '{obj}' ({exc!r})") from exc
    if (
        mode.kind not in ("wrap", "body")
        or mode.grip not in ("power", "pinch")
        or mode.touch not in ("hand", "tips")
    ):
        raise AssetError(
            f"use_grasps.yaml: '{obj}/{mode.name}' needs kind wrap|body, grip power|pinch and "
            "touch hand|tips"
        )
    return mode


@lru_cache(maxsize=1)
def load_grasp_modes() -> dict[str, tuple[GraspMode, ...]]:
    """Object name -> its grasp modes, for every available object of ``use_grasps.yaml``."""
    return {name: g.modes for name, g in _load_all().items()}


@lru_cache(maxsize=1)
def _load_all() -> dict[str, ObjectGrasps]:
    data = yaml.safe_load(grasps_yaml_text())
    out = {}
    for name, entry in data.items():
        if "unavailable" in entry:
            continue
        modes = tuple(_parse_mode(name, m) for m in entry["modes"])
        pick = entry.get("pick", "one")
        if pick not in ("one", "all", "two_hands"):
            raise AssetError(f"use_grasps.yaml: '{name}' pick must be one|all|two_hands")
        out[name] = ObjectGrasps(name, pick, float(entry.get("p_both", 1.0)), modes)
    return out


def unavailable_objects() -> dict[str, str]:
    """Objects ``use_grasps.yaml`` lists as unavailable, with the reason."""
    data = yaml.safe_load(grasps_yaml_text())
    return {k: v["unavailable"] for k, v in data.items() if "unavailable" in v}


def object_grasps(name: str) -> ObjectGrasps:
    """The grasp modes of one object; `UnknownObjectError` for unavailable/unknown names."""
    table = _load_all()
    if name in table:
        return table[name]
    missing = unavailable_objects()
    if name in missing:
        raise UnknownObjectError(f"object '{name}' has no contact maps: {missing[name]}")
    raise UnknownObjectError(
        f"object '{name}' is not a ContactDB `use` object; choose one of {', '.join(sorted(table))}"
    )


def region_points(mode: GraspMode, n: int = 400) -> np.ndarray:
    """(n, 3) points sketching a mode's region (its segment and a ring of radius reach_m around
    the centre, in the plane normal to the axis), mesh frame, for renders."""
    t = np.linspace(0, 1, n // 2)[:, None]
    seg = mode.p0 + t * (mode.p1 - mode.p0)
    e1 = np.cross(mode.axis, [1.0, 0, 0] if abs(mode.axis[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(mode.axis, e1)
    ang = np.linspace(0, 2 * np.pi, n - n // 2)[:, None]
    ring = 0.5 * (mode.p0 + mode.p1) + mode.reach_m * (np.cos(ang) * e1 + np.sin(ang) * e2)
    return np.concatenate([seg, ring])


# ---------------------------------------------------------------------------------------
# Generator


def participant_rng(object_name: str, participant: int) -> np.random.Generator:
    """A generator seeded by a stable hash of (object, participant, generator version)."""
    digest = hashlib.sha256(f"{GENERATOR_VERSION}:{object_name}:{int(participant)}".encode())
    return np.random.default_rng(int.from_bytes(digest.digest()[:8], "little"))


@dataclass(frozen=True)
class Hand:
    """One participant's hand: length and palm breadth, metres."""

    length_m: float
    palm_breadth_m: float


def sample_hand(rng: np.random.Generator) -> Hand:
    """An adult hand: 50/50 male/female, normal length and breadth (clipped to +-2.5 s.d.)."""
    sex = "male" if rng.random() < 0.5 else "female"
    z = np.clip(rng.normal(size=2), -2.5, 2.5)
    corr = 0.6  # length and breadth are correlated
    zb = corr * z[0] + np.sqrt(1 - corr**2) * z[1]
    (lm, ls), (bm, bs) = HAND_LENGTH_M[sex], PALM_BREADTH_M[sex]
    return Hand(lm + ls * z[0], bm + bs * zb)


@dataclass(frozen=True)
class SurfaceGeometry:
    """Surface voxels of a voxelized mesh: indices (S, 3), centres (S, 3) and outward unit
    normals (S, 3) in the mesh frame, plus the solid grid and the frame."""

    vox: VoxelizedMesh
    ijk: np.ndarray
    centres: np.ndarray
    normals: np.ndarray


def surface_geometry(vox: VoxelizedMesh) -> SurfaceGeometry:
    """Surface voxel centres and normals (gradient of the smoothed solid, mesh frame)."""
    ijk = np.argwhere(vox.surface)
    smooth = ndimage.gaussian_filter(vox.solid.astype(np.float32), sigma=1.5)
    grads = np.stack(np.gradient(smooth), axis=-1)[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    R = vox.frame.T_frame_grid[:3, :3]
    normals = -grads @ R.T
    norms = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(norms > 1e-9, normals / np.maximum(norms, 1e-12), 0.0)
    return SurfaceGeometry(vox, ijk, vox.frame.indices_to_points(ijk), normals)


def _solid_at(geo: SurfaceGeometry, points: np.ndarray) -> np.ndarray:
    """Occupancy of the solid grid at points (..., 3), False outside the grid."""
    ijk = geo.vox.frame.points_to_indices(points.reshape(-1, 3))
    ok = geo.vox.frame.inside(ijk)
    out = np.zeros(len(ijk), dtype=bool)
    out[ok] = geo.vox.solid[ijk[ok, 0], ijk[ok, 1], ijk[ok, 2]]
    return out.reshape(points.shape[:-1])


def _perpendicular(axis: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    v -= axis * (v @ axis)
    return v / np.linalg.norm(v)


def _rotate_about(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    return (
        v * np.cos(angle)
        + np.cross(axis, v) * np.sin(angle)
        + axis * (axis @ v) * (1 - np.cos(angle))
    )


def hand_contact(
    geo: SurfaceGeometry, mode: GraspMode, hand: Hand, rng: np.random.Generator
) -> np.ndarray:
    """(S,) contact strength in [0, 1] of one hand holding by ``mode`` on the surface voxels."""
    pitch = geo.vox.frame.voxel_size_m
    axis = mode.axis
    centre = mode.p0 + rng.random() * (mode.p1 - mode.p0)
    jitter = rng.normal(scale=mode.jitter_m, size=3)
    centre = centre + jitter - 0.5 * axis * (jitter @ axis)
    if mode.approach is None:
        palm = _perpendicular(axis, rng)
    else:
        palm = _rotate_about(mode.approach, axis, np.deg2rad(rng.normal(scale=mode.spread_deg)))
    d = geo.centres - centre
    s = d @ axis
    radial = d - s[:, None] * axis
    r = np.linalg.norm(radial, axis=1)
    cos_t = (radial @ palm) / np.maximum(r, 1e-9)
    sin_t = np.linalg.norm(np.cross(palm, radial), axis=1) / np.maximum(r, 1e-9)
    theta = np.arctan2(sin_t, cos_t)  # 0 on the palm side, pi opposite
    band = (hand.palm_breadth_m if mode.grip == "power" else FINGERTIP_BAND_M) * mode.band_scale
    band *= rng.uniform(0.85, 1.1)
    arc_half = 0.5 * (0.95 * hand.length_m if mode.grip == "power" else 0.09)
    arc = theta * np.maximum(r, pitch)
    max_theta = min(np.pi, np.deg2rad(mode.wrap_deg) * rng.uniform(0.9, 1.1))
    if mode.touch == "tips":
        # The fingers stretch out to wrap_deg (the palm stays off the surface).
        arc_half = max(arc_half, float(max_theta * max(mode.reach_m, pitch)))
    margins = np.stack(
        [
            0.5 * band - np.abs(s),
            mode.reach_m - r,
            (max_theta - theta) * np.maximum(r, pitch),
            arc_half - arc,
        ],
        axis=1,
    )
    # Organic patch outlines: the edges wander by about a centimetre.
    margin = margins.min(axis=1) + 0.006 * _smooth_noise(geo.centres, rng, length_m=0.012)
    strength = 1.0 / (1.0 + np.exp(-margin / (0.5 * pitch)))
    candidate = margin > -2 * pitch
    strength[~candidate] = 0.0
    strength[candidate] *= _reachable(geo, mode, centre, axis, s, radial, r, candidate)
    # Separate fingers beyond the palm: four strips across the band, with gaps between them.
    phase = rng.uniform(0, 2 * np.pi)
    stripes = 0.5 + 0.5 * np.cos(2 * np.pi * s / (band / 4) + phase)
    finger_mask = np.clip((stripes - (1 - FINGER_DUTY)) / 0.15 + 0.5, 0, 1)
    if mode.touch == "tips":
        # Fingertips only: the last TIP_LENGTH_M of the wrapped arc on either side.
        end_arc = max_theta * np.maximum(r, pitch)
        tips = np.clip((arc - (end_arc - TIP_LENGTH_M)) / pitch + 0.5, 0, 1)
        strength *= tips * (finger_mask if mode.grip == "power" else 1.0)
    elif mode.grip == "power":
        fingers = arc > PALM_SHARE * arc_half
        strength[fingers] *= finger_mask[fingers]
    return strength


def _reachable(
    geo: SurfaceGeometry,
    mode: GraspMode,
    centre: np.ndarray,
    axis: np.ndarray,
    s: np.ndarray,
    radial: np.ndarray,
    r: np.ndarray,
    sel: np.ndarray,
) -> np.ndarray:
    """(sum(sel),) float 0/1: which candidate voxels the hand can get to (see module doc)."""
    pitch = geo.vox.frame.voxel_size_m
    v = geo.centres[sel]
    n_samples = 24
    if mode.kind == "wrap":
        # From the axis point out to the voxel: at most one stretch of solid (the held part,
        # which the hand wraps even when the drawn centre falls just outside it) and at most
        # gap_m of empty space (fingers between parts); a second solid stretch means the
        # voxel is hidden behind another part (e.g. the inside of a mug behind its wall).
        q = centre + s[sel, None] * axis
        length = np.linalg.norm(v - q, axis=1)
        stop = np.clip(1.0 - 1.2 * pitch / np.maximum(length, 1e-9), 0.0, 1.0)
        t = np.linspace(0.0, 1.0, n_samples)[None, :] * stop[:, None]
        pts = q[:, None, :] + t[..., None] * (v - q)[:, None, :]
        occ = _solid_at(geo, pts)
        solid_runs = occ[:, 0].astype(int) + (occ[:, 1:] & ~occ[:, :-1]).sum(axis=1)
        empty_len = (~occ).sum(axis=1) / n_samples * stop * length
        ok = (solid_runs <= 1) & (empty_len <= mode.gap_m + pitch)
    else:
        # The outermost surface: nothing solid radially outwards within 3 cm.
        out_dir = radial[sel] / np.maximum(r[sel, None], 1e-9)
        out_dir = np.where(r[sel, None] > 1e-9, out_dir, geo.normals[sel])
        t = 1.5 * pitch + np.linspace(0.0, 0.03, n_samples)
        pts = v[:, None, :] + t[None, :, None] * out_dir[:, None, :]
        ok = ~_solid_at(geo, pts).any(axis=1)
    return ok.astype(float)


def _smooth_noise(
    points: np.ndarray, rng: np.random.Generator, length_m: float, n_waves: int = 24
) -> np.ndarray:
    """(N,) smooth random field of unit variance at (N, 3) points (random Fourier features,
    correlation length ``length_m``)."""
    waves = rng.normal(scale=1.0 / length_m, size=(n_waves, 3))
    phases = rng.uniform(0, 2 * np.pi, size=n_waves)
    return np.sqrt(2.0 / n_waves) * np.cos(points @ waves.T + phases).sum(axis=1)


def participant_values(
    geo: SurfaceGeometry, grasps: ObjectGrasps, participant: int, object_name: str
) -> np.ndarray:
    """(S,) thermal-style contact values of one participant on the surface voxels, in (0, 1],
    0 marking unobserved voxels (the convention of ContactDB's textures)."""
    rng = participant_rng(object_name, participant)
    modes = grasps.modes
    weights = np.array([m.weight for m in modes], float)
    weights /= weights.sum()
    if grasps.pick == "all" or (grasps.pick == "two_hands" and rng.random() < grasps.p_both):
        chosen = list(modes)
    else:
        chosen = [modes[rng.choice(len(modes), p=weights)]]
    hand = sample_hand(rng)
    contact = np.zeros(len(geo.centres))
    for mode in chosen:
        pressure = rng.uniform(0.75, 1.0)
        contact = np.maximum(contact, pressure * hand_contact(geo, mode, hand, rng))
    noise_s = _smooth_noise(geo.centres, rng, length_m=3.0 * geo.vox.frame.voxel_size_m)
    ambient = rng.uniform(0.05, 0.12)
    values = ambient + 0.8 * contact + 0.06 * noise_s + rng.normal(scale=0.02, size=len(contact))
    values = np.clip(values, 1.0 / 255.0, 1.0)
    # Unobserved: a cap of surface facing one direction (mostly the underside) + specks.
    direction = np.array([0, 0, -1.0]) if rng.random() < 0.6 else rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    half_angle = np.deg2rad(rng.uniform(15.0, 35.0))
    unobserved = geo.normals @ direction > np.cos(half_angle)
    unobserved |= rng.random(len(values)) < 0.01
    values[unobserved] = 0.0
    return values


def synthetic_values(
    vox: VoxelizedMesh, object_name: str, participants
) -> tuple[SurfaceGeometry, np.ndarray]:
    """Surface geometry and (P, S) values for every participant (see `participant_values`)."""
    geo = surface_geometry(vox)
    grasps = object_grasps(object_name)
    values = np.stack([participant_values(geo, grasps, p, object_name) for p in participants])
    return geo, values
