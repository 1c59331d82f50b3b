"""The receiver's take: can the person close their hand on the contacts they would use?

For one participant's contact map in the delivered state (contact voxels, the object's
surface, the robot's boxes and the receiver, all in the world frame, metres) the search
looks for a hand pose of the MPL hand (`contacthandover.robot.hand`, scaled to the
receiver's hand length, mirrored for a left hand):

1. **Candidates** (a few dozen per map: anchors x yaws x offsets x kinds). Anchors are
   points of a lattice over the object's surface (``anchor_spacing_m``); a map takes the
   ``anchors`` with most contacts within ``patch_radius_m`` (weighted toward surfaces facing
   the shoulder, spread apart by 1.5 spacings). At each the palm faces the surface (palm
   normal = minus the surface normal) and the fingers curl about the patch's axis: the
   direction along which the contacts' normals vary least (a rod's or handle's axis), or, on
   a flat patch, the contacts' long axis. The yaw about the palm normal is a lattice of
   ``yaw_bins``; a map tries the bin nearest each sense of its axis (thumb one way or the
   other; ``yaw_neighbours`` more either side). The point placed over the anchor is the
   kind's centre (`hand_surface.HandKit`) moved ``offsets`` of the way toward the knuckles (a
   thin rod sits at the finger bases, a wide one in the palm). Kinds: a pinch and a wrap for a
   patch smaller than ``pinch_max_extent_m``, else a wrap and a hook. Because anchors, yaws
   and offsets come from lattices, maps of one object share most candidates, and each
   distinct candidate is closed once per episode.
2. **Kinematic closing** (`metrics.hand_surface`, vectorised over candidates). Candidates
   whose wrist is out of reach all along the approach, or whose forearm points well away from
   the shoulder, are not closed (they stay invalid). The others: the open hand slides in along
   the anchor normal until it touches (sphere tracing on the object's signed distance field),
   then every finger chain closes along its synergy (`robot.hand.grasp_synergy`; a wrap's
   knuckles lead) by GraspIt's autograsp rule: a link that touches stops the joints between
   it and the palm, the joints beyond it go on.
3. **Scoring**: coverage = share of the map's contact voxels within ``coverage_radius_m`` of
   the closed hand's surface samples (contacts inside a robot box or a gripper closing
   volume cannot be covered: they count in the denominator only); penetration = deepest
   hand sample inside the object; reach = the wrist (the hand's flexion joint) within
   ``upper_arm_m + forearm_m + reach_margin_m`` of the shoulder, with the forearm leaving the
   wrist toward the shoulder (cosine >= ``min_forearm_cos``); clearance = signed distance of
   the hand's samples to the robot's boxes and to the receiver's body boxes.

A pose is **valid** when coverage >= ``min_coverage``, it is within reach, no hand sample is
inside a robot box (clearance > ``robot_clearance_m``), none sinks deeper into the object
than ``penetration_tol_m``, (``avoid_body``) none is inside a body box, and the open hand's
way in (``approach_back_m`` back along its approach, as the physics take comes,
`path_clearance`) stays outside the robot's and the body's boxes (``check_path``: on for the
pose the physics take executes, `executable_pose`; `graspable_share` asks for a hand pose,
not for a way in). The best candidate is the
valid one with the highest coverage (a small bonus for a forearm pointing at the shoulder
breaks ties); invalid candidates rank below valid ones. The path is checked last, on the
best candidates only (``path_tries`` per map). A hand whose palm or wrist is inside the robot
or the body once it has slid in is not closed (the fingers cannot get it out): it keeps the
open pose.

The search runs in two rounds over the pooled maps: first every map's leading candidates
(its ``first_anchors`` best anchors, the yaw bins nearest its axis), then, for the maps still
without a valid pose, all of them (``anchors`` anchors, ``yaw_neighbours`` bins either side).
Anchors near the robot weigh less (``anchor_clear_m``): a palm placed there would mostly meet
the gripper.

When no candidate is valid the reason (`TAKE_FAILURES`, `take_failure_reason`) is, first that
applies: ``no_contacts`` (an empty map), ``out_of_reach`` (no candidate's wrist within
reach), ``contacts_blocked`` (under ``min_coverage`` of the contacts lie outside the robot's
boxes and closing volumes, or every candidate within reach that covers enough without
penetrating intersects the robot), else ``no_hand_pose``. `graspable_share` is the share of
participant maps with a valid pose.

Frames: ``T_world_hand`` maps the hand frame (of the mirrored model for a left hand) to the
world; joint angles are the MPL file's 22 hinges, wrist joints at 0.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np
from scipy.spatial import cKDTree

from contacthandover import kernels
from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel
from contacthandover.metrics import hand_surface as hs
from contacthandover.metrics.base import check_points
from contacthandover.robot import hand as mpl
from contacthandover.robot.boxes import BoxStack, OrientedBox, as_box, stack_boxes
from contacthandover.transforms import apply
from contacthandover.voxelgrid import GridFrame

log = logging.getLogger(__name__)

TAKE_FAILURES = ("no_contacts", "out_of_reach", "contacts_blocked", "no_hand_pose")
N_KINDS = len(mpl.GRASP_KINDS)
MAX_OFFSETS = 8  # offsets per key (the key lattice's offset digit)


@dataclass(frozen=True)
class TakeSearchConfig:
    """Settings of the receiver-hand search (module doc). Lengths in metres."""

    anchors: int = 8  # palm placements tried per map
    first_anchors: int = 4  # ... of which the first round closes (the nearest yaw only)
    anchor_spacing_m: float = 0.012  # lattice of anchor points over the object surface
    patch_radius_m: float = 0.03  # contacts counted around an anchor
    anchor_clear_m: float = 0.05  # anchors nearer the robot than this weigh less (linearly)
    yaw_bins: int = 12  # yaw lattice about the palm normal (30 degrees)
    kinds: tuple[str, ...] = mpl.GRASP_KINDS  # the synergies allowed
    pinch_max_extent_m: float = 0.03  # a patch smaller than this is pinched
    offsets: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)  # centre toward the knuckles (share)
    yaw_neighbours: int = 1  # yaw bins tried either side of the nearest (per axis sense)
    closure_steps: int = 36  # closures from open to closed in the tables
    coarse_every: int = 5  # closing tests every 5th step, then the bracket
    approach_start_m: float = 0.12  # the open hand starts this far out along the normal
    approach_back_m: float = 0.10  # the physics take's approach (`sim.config.TakeConfig`) ...
    approach_checks: int = 4  # ... checked at this many waypoints against the boxes
    approach_preshape: float = 0.0  # ... with the fingers so far closed (`TakeConfig.preshape`)
    path_tries: int = 6  # candidates whose approach is checked per map, best first
    approach_dirs: int = 3  # ways in tried per candidate (`approach_directions`, 1..3)
    check_path: bool = False  # check the approach (`executable_pose` turns it on)
    check_hold: bool = False  # with check_path: the closed hand's closure too (docs/take.md)
    min_closure: float = -0.2  # closure quality a held pose needs (`hold_closure`)
    hold_contact_m: float = 0.004  # a closed-hand sample this near the surface bears on it
    exec_clearance_m: float = 0.0  # with check_path: the hand's least gap to the robot
    approach_iters: int = 8
    contact_eps_m: float = 0.002  # a hand sample this close to the surface touches it
    coverage_radius_m: float = 0.01
    min_coverage: float = 0.5
    penetration_tol_m: float = 0.005
    reach_margin_m: float = 0.0  # added to upper arm + forearm
    min_forearm_cos: float = 0.0  # forearm direction vs wrist -> shoulder
    robot_clearance_m: float = 0.0  # hand samples must be farther than this from robot boxes
    avoid_body: bool = True  # a hand inside a body box is invalid
    coverage_samples: int = 64  # contacts used to rank candidates (all for the finalists)
    refine_top: int = 3  # finalists per map scored on all contacts ...
    per_link_measure: int = 128  # ... against this many hand samples per link (`_measured`)
    field_cell_m: float = 0.003  # signed distance grid
    field_margin_m: float = 0.02
    per_link_close: int = 12  # hand samples per finger link for closing
    per_link_cover: int = 16  # ... for coverage, penetration and clearance
    scale_to_receiver: bool = True  # rescale the hand model to `HumanModel.hand_m`
    seed: int = 0  # the coverage subsample

    def __post_init__(self) -> None:
        if not 1 <= len(self.offsets) <= MAX_OFFSETS or not all(
            isinstance(o, (int, float)) and np.isfinite(o) and 0.0 <= o <= 1.0 for o in self.offsets
        ):
            raise InputError(
                f"take offsets: 1 to {MAX_OFFSETS} shares in [0, 1], got {self.offsets!r}"
            )
        bad = [k for k in self.kinds if k not in mpl.GRASP_KINDS]
        if bad or not self.kinds:
            raise InputError(
                f"take kinds {bad or '()'} unknown; use some of {', '.join(mpl.GRASP_KINDS)}"
            )
        if isinstance(self.yaw_bins, bool) or self.yaw_bins < 4 or self.yaw_bins % 2:
            raise InputError(f"take yaw_bins must be an even number >= 4, got {self.yaw_bins}")
        _check_fields(self, _POSITIVE_M, lambda v: v > 0, "a finite length > 0")
        _check_fields(self, _NONNEG_M + _NONNEG_EXTRA, lambda v: v >= 0, "a finite length >= 0")
        _check_fields(self, _COUNTS, lambda v: v >= 1, "an integer >= 1", integer=True)
        _check_fields(self, ("yaw_neighbours", "seed"), lambda v: v >= 0, "an integer >= 0", True)
        _check_fields(self, ("min_coverage",), lambda v: 0 < v <= 1, "a share in (0, 1]")
        _check_fields(self, ("approach_preshape",), lambda v: 0 <= v <= 1, "a share in [0, 1]")
        _check_fields(self, ("min_forearm_cos",), lambda v: -1 <= v <= 1, "a cosine in [-1, 1]")
        _check_fields(self, ("min_closure",), lambda v: -1 <= v <= 1, "a cosine in [-1, 1]")
        _check_fields(self, ("approach_dirs",), lambda v: 1 <= v <= 3, "1, 2 or 3", True)
        for name in ("avoid_body", "scale_to_receiver", "check_path", "check_hold"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"take {name} must be true or false, got {getattr(self, name)!r}")


_POSITIVE_M = (
    "anchor_spacing_m",
    "anchor_clear_m",
    "patch_radius_m",
    "pinch_max_extent_m",
    "approach_start_m",
    "contact_eps_m",
    "coverage_radius_m",
    "field_cell_m",
    "hold_contact_m",
)
_NONNEG_EXTRA = ("exec_clearance_m",)
_NONNEG_M = (
    "approach_back_m",
    "penetration_tol_m",
    "reach_margin_m",
    "robot_clearance_m",
    "field_margin_m",
)
_COUNTS = (
    "approach_checks",
    "path_tries",
    "anchors",
    "first_anchors",
    "closure_steps",
    "coarse_every",
    "approach_iters",
    "coverage_samples",
    "refine_top",
    "per_link_close",
    "per_link_cover",
    "per_link_measure",
)


def _check_fields(cfg, names, ok, what: str, integer: bool = False) -> None:
    """One-line `InputError` naming the first field of ``names`` that is not ``what``."""
    for name in names:
        v = getattr(cfg, name)
        wrong_type = isinstance(v, bool) or not isinstance(v, (int, float))
        if integer and not wrong_type:
            wrong_type = not float(v).is_integer()
        if wrong_type or not np.isfinite(v) or not ok(v):
            raise InputError(f"take config {name} must be {what}, got {v!r}")


@dataclass(frozen=True)
class HandPose:
    """The search's answer for one map. ``T_world_hand`` (4, 4) and ``q`` (22,) radians of the
    best candidate (valid or not; NaN when none was tried), its ``kind``, ``coverage`` (share
    of the map's contacts), ``penetration_m`` (>= 0), ``reach_ok``, ``wrist_distance_m`` /
    ``reach_limit_m`` (shoulder to wrist, and the limit), ``robot_clearance_m`` /
    ``body_clearance_m`` (signed, negative: inside; inf without boxes), ``forearm_cos`` (the
    forearm's direction against wrist -> shoulder), ``success`` (a valid
    pose), ``failure`` (one of `TAKE_FAILURES`, or None), the ``candidate_scores`` and
    ``candidate_coverage`` (C,) of the candidates tried, ``n_contacts``, ``mirrored`` (left
    hand), ``hand_scale`` (the model scale used), ``approach_back_world`` (3,): the way
    in found clear (`approach_directions`; NaN when the way in was not checked), and
    ``candidate_key``: the chosen candidate's key in the search's lattice (-1: none), which
    a later search may ``exclude``."""

    T_world_hand: np.ndarray
    q: np.ndarray
    kind: str | None
    coverage: float
    penetration_m: float
    reach_ok: bool
    wrist_distance_m: float
    reach_limit_m: float
    robot_clearance_m: float
    body_clearance_m: float
    forearm_cos: float
    success: bool
    failure: str | None
    candidate_scores: np.ndarray = field(default_factory=lambda: np.zeros(0))
    candidate_coverage: np.ndarray = field(default_factory=lambda: np.zeros(0))
    n_contacts: int = 0
    mirrored: bool = False
    hand_scale: float = 1.0
    approach_back_world: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    candidate_key: int = -1

    def to_json(self) -> dict:
        out = {}
        for k, v in self.__dict__.items():
            if isinstance(v, np.ndarray):
                v = np.where(np.isfinite(v), v, None).tolist()  # JSON has no NaN
            elif isinstance(v, float) and not np.isfinite(v):
                v = None
            out[k] = v
        return out


@dataclass(frozen=True)
class TakeScene:
    """The map-independent part of one episode's search: the object's distance ``field``, the
    anchor lattice (``anchors``, ``anchor_normals`` (A, 3), ``anchor_tangents`` (A, 2, 3),
    world; ``anchor_robot_m`` (A,) each anchor's distance to the nearest robot box), the
    robot's boxes, the receiver's body boxes, the gripper's closing volumes, the
    receiver, the scaled (and for a left hand mirrored) hand ``kit`` and its ``model``."""

    field: hs.ObjectField
    anchors: np.ndarray
    anchor_normals: np.ndarray
    anchor_tangents: np.ndarray
    anchor_robot_m: np.ndarray
    robot_boxes: tuple[OrientedBox, ...]
    body_boxes: tuple[OrientedBox, ...]
    closing_volumes: tuple[OrientedBox, ...]
    human: HumanModel
    model: mpl.HandModel
    kit: hs.HandKit
    config: TakeSearchConfig
    dense: dict = field(default_factory=dict)  # closed candidate -> `_measured`'s samples

    @property
    def reach_limit_m(self) -> float:
        return self.human.upper_arm_m + self.human.forearm_m + self.config.reach_margin_m

    @cached_property
    def anchor_prior(self) -> tuple[np.ndarray, np.ndarray]:
        """(A,) and (A,): each anchor's weight factors in `_pick_anchors`, its facing the
        shoulder (1.25 plus the cosine of its normal to the shoulder) and its clearance of
        the robot (the distance to the nearest robot box over ``anchor_clear_m``, in 0.2 to
        1)."""
        to_sh = self.human.shoulder_world - self.anchors
        to_sh /= np.linalg.norm(to_sh, axis=1, keepdims=True)
        facing = 1.25 + np.einsum("ij,ij->i", self.anchor_normals, to_sh)
        return facing, np.clip(self.anchor_robot_m / self.config.anchor_clear_m, 0.2, 1.0)

    @cached_property
    def robot_stack(self) -> BoxStack:
        """``robot_boxes`` stacked (`stack_boxes`), built once for the many clearance tests."""
        return stack_boxes(self.robot_boxes)

    @cached_property
    def body_stack(self) -> BoxStack:
        return stack_boxes(self.body_boxes)

    @cached_property
    def path_stack(self) -> BoxStack:
        """The boxes an approach path must clear: the robot's, and the body's when
        ``config.avoid_body``."""
        return stack_boxes(self.robot_boxes + (self.body_boxes if self.config.avoid_body else ()))

    @cached_property
    def blocking_stack(self) -> BoxStack:
        """The robot's boxes and the gripper's closing volumes: a contact inside one cannot be
        covered."""
        return stack_boxes(self.robot_boxes + self.closing_volumes)


def _tangents(n: np.ndarray) -> np.ndarray:
    """(A, 2, 3) unit tangents t1, t2 (t1 x t2 = n) of the unit normals (A, 3)."""
    ref = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    t1 = np.cross(n, ref)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return np.stack([t1, np.cross(n, t1)], axis=1)


def _anchor_lattice(f: hs.ObjectField, spacing: float) -> tuple[np.ndarray, ...]:
    """One anchor per occupied lattice cell: the surface sample nearest the cell's mean, with
    the cell's mean normal (that sample's where the mean vanishes)."""
    keys = np.floor((f.points_world - f.points_world.min(0)) / spacing).astype(np.int64)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.ravel()
    counts = np.bincount(inv).astype(float)[:, None]
    mean_p = np.stack([np.bincount(inv, f.points_world[:, k]) for k in range(3)], 1) / counts
    mean_n = np.stack([np.bincount(inv, f.normals_world[:, k]) for k in range(3)], 1) / counts
    idx = f.tree.query(mean_p)[1]
    n = np.where(np.linalg.norm(mean_n, axis=1, keepdims=True) > 0.3, mean_n, f.normals_world[idx])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return f.points_world[idx], n, _tangents(n)


def _boxes(boxes) -> tuple[OrientedBox, ...]:
    return tuple(as_box(b) for b in (boxes or ()))


def scene_kit(model: mpl.HandModel, human: HumanModel, config: TakeSearchConfig) -> hs.HandKit:
    """The hand kit (`hand_surface.hand_kit`) a `take_scene` of this receiver builds, for
    scenes that share it (``config.scale_to_receiver`` off: ``model`` as given)."""
    return hs.hand_kit(
        model,
        human.hand == "left",
        config.closure_steps,
        config.per_link_close,
        config.per_link_cover,
    )


def take_scene(
    object_points_world: np.ndarray,
    object_normals_world: np.ndarray,
    robot_boxes: Sequence[OrientedBox],
    body_boxes: Sequence[OrientedBox],
    human: HumanModel,
    model: mpl.HandModel,
    config: TakeSearchConfig | None = None,
    closing_volumes: Sequence[OrientedBox] = (),
    kit: hs.HandKit | None = None,
) -> TakeScene:
    """Build the map-independent `TakeScene` from the object's surface samples (S, 3) and
    outward normals (S, 3) at the delivered pose (world, metres), the robot's boxes (gripper
    and arm links, world), the receiver's body boxes (world; leave out the reaching arm), the
    receiver and the MPL hand model (rescaled to ``human.hand_m`` unless the config says not;
    mirrored for ``human.hand == "left"``). ``closing_volumes``: the gripper's closing boxes
    (contacts inside them cannot be covered; the hand may enter them). ``kit``: the hand kit
    of an earlier scene with the same receiver, model and config, to reuse (`scene_kit`)."""
    cfg = config or TakeSearchConfig()
    if cfg.scale_to_receiver:
        scale = mpl.hand_scale_for(str(model.mjcf_path), human.hand_m)
        model = mpl.load_hand_model(str(model.mjcf_path), scale)
    if kit is None:
        kit = scene_kit(model, human, cfg)
    f = hs.build_object_field(
        object_points_world, object_normals_world, cfg.field_cell_m, cfg.field_margin_m
    )
    anchors, normals, tangents = _anchor_lattice(f, cfg.anchor_spacing_m)
    robot = _boxes(robot_boxes)
    near_robot = hs.box_clearance(anchors[:, None, :], robot, anchors, 0.0)
    return TakeScene(
        f,
        anchors,
        normals,
        tangents,
        near_robot,
        robot,
        _boxes(body_boxes),
        _boxes(closing_volumes),
        human,
        model,
        kit,
        cfg,
    )


@dataclass(frozen=True)
class _MapRequest:
    """One map's contacts (K, 3), which can be covered (K,), its candidate keys (C,) and the
    contact subsample (Ks,) that ranks them; ``first`` (C,): the keys of the first round
    (`search_maps`)."""

    contacts: np.ndarray
    coverable: np.ndarray
    keys: np.ndarray
    sample: np.ndarray
    first: np.ndarray
    measured: dict = field(default_factory=dict)  # candidate key -> `_measured` coverage

    @cached_property
    def coverable_contacts(self) -> np.ndarray:
        """(Kc, 3) float64 contiguous: the contacts a hand can cover."""
        return np.ascontiguousarray(self.contacts[self.coverable], float)


def _patch_axis(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The wrap axis of a patch: the direction its normals vary least along when they vary
    (a curved patch), else the long axis of its points."""
    w, v = np.linalg.eigh(normals.T @ normals / len(normals))
    if w[1] > 0.02:
        return v[:, 0]
    c = points - points.mean(0)
    return np.linalg.eigh(c.T @ c)[1][:, -1]


def _pick_anchors(scene: TakeScene, counts: np.ndarray) -> np.ndarray:
    """The map's anchors (indices into ``scene.anchors``): most coverable contacts within the
    patch radius (``counts`` (A,) per anchor), weighted toward surfaces facing the shoulder
    and away from the robot (an anchor within ``anchor_clear_m`` of a robot box weighs in
    proportion to its distance, at least a fifth: a palm placed there would mostly meet the
    gripper; `TakeScene.anchor_prior`), at least 1.5 lattice spacings apart."""
    cfg = scene.config
    facing, clear = scene.anchor_prior
    weight = counts * facing
    weight *= clear
    chosen: list[int] = []
    nearest = np.full(len(counts), np.inf)  # each anchor's distance to the nearest chosen
    for a in np.argsort(-weight, kind="stable"):
        if counts[a] == 0 or len(chosen) == cfg.anchors:
            break
        if not chosen or nearest[a] >= 1.5 * cfg.anchor_spacing_m:
            chosen.append(int(a))
            gaps = np.linalg.norm(scene.anchors - scene.anchors[a], axis=1)
            nearest = np.minimum(nearest, gaps)
    return np.array(chosen, dtype=np.int64)


def _kinds(cfg: TakeSearchConfig, contacts: np.ndarray) -> np.ndarray:
    """Kind indices tried on a patch: pinch and wrap when its extent (4 standard deviations
    along its long axis) is under ``pinch_max_extent_m``, else wrap and hook."""
    spread = np.linalg.eigvalsh(np.cov(contacts.T)).max() if len(contacts) > 1 else 0.0
    small = 4.0 * np.sqrt(max(spread, 0.0)) < cfg.pinch_max_extent_m
    kinds = [k for k in (("pinch", "wrap") if small else ("wrap", "hook")) if k in cfg.kinds]
    return np.array([mpl.GRASP_KINDS.index(k) for k in kinds or cfg.kinds[:1]])


def _anchor_keys(
    scene: TakeScene, a: int, axis: np.ndarray, kinds: np.ndarray, first: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Keys of the candidates at anchor ``a``: the yaw bins nearest each sense of ``axis``
    (and ``yaw_neighbours`` either side) x offsets x kinds; and which belong to the first
    round (``first`` anchors: the nearest yaw bins only)."""
    cfg = scene.config
    t1, t2 = scene.anchor_tangents[a]
    b0 = int(np.rint(np.arctan2(axis @ t2, axis @ t1) / (2 * np.pi / cfg.yaw_bins)))
    yaws, nearest = _yaw_bins(b0 % cfg.yaw_bins, cfg.yaw_neighbours, cfg.yaw_bins)
    y, o = yaws[:, None, None], np.arange(len(cfg.offsets))[None, :, None]
    keys = (((a * cfg.yaw_bins + y) * MAX_OFFSETS + o) * N_KINDS + kinds[None, None, :]).ravel()
    lead = np.broadcast_to(
        (nearest & first)[:, None, None], (len(yaws), len(cfg.offsets), len(kinds))
    )
    return keys, lead.ravel()


@lru_cache(maxsize=256)
def _yaw_bins(b0: int, neighbours: int, bins: int) -> tuple[np.ndarray, np.ndarray]:
    """The yaw bins about bin ``b0`` and its opposite (``neighbours`` either side), sorted and
    unique, and which of them are the two nearest (offset 0); read-only arrays."""
    around = np.arange(-neighbours, neighbours + 1)
    yaws, at = np.unique((b0 + np.r_[around, around + bins // 2]) % bins, return_index=True)
    nearest = np.abs(np.r_[around, around][at]) == 0
    yaws.setflags(write=False)
    nearest.setflags(write=False)
    return yaws, nearest


def _map_request(scene: TakeScene, contacts: np.ndarray) -> _MapRequest:
    """One map's candidates (module doc, step 1) and its coverage subsample."""
    cfg = scene.config
    contacts = check_points(contacts, "contact points")
    K = len(contacts)
    if K == 0:
        none = np.zeros(0, np.int64)
        return _MapRequest(contacts, np.zeros(0, bool), none, none, np.zeros(0, bool))
    coverable = ~scene.blocking_stack.contains_any(contacts)
    usable = contacts[coverable] if coverable.any() else contacts
    normals = scene.field.normals_world[scene.field.nearest(usable)]
    # contacts within the patch radius of each anchor (the boundary inside, as <= r)
    tree = cKDTree(usable)
    counts = tree.query_ball_point(scene.anchors, cfg.patch_radius_m, return_length=True)
    kinds = _kinds(cfg, contacts)
    keys, first = [np.zeros(0, np.int64)], [np.zeros(0, bool)]
    for j, a in enumerate(_pick_anchors(scene, np.asarray(counts))):
        m = np.sort(np.asarray(tree.query_ball_point(scene.anchors[a], cfg.patch_radius_m), int))
        axis = _patch_axis(usable[m], normals[m])
        k, f = _anchor_keys(scene, int(a), axis, kinds, j < cfg.first_anchors)
        keys.append(k)
        first.append(f)
    keys_all, at = np.unique(np.concatenate(keys), return_index=True)
    n = min(K, cfg.coverage_samples)
    sample = np.sort(np.random.default_rng(cfg.seed).permutation(K)[:n])
    return _MapRequest(contacts, coverable, keys_all, sample, np.concatenate(first)[at])


@dataclass(frozen=True)
class _Batch:
    """Closed candidates, one row per unique key (sorted): poses (U, 3, 3) and (U, 3), joint
    angles (U, 22), kind index (U,), dense closed samples (U, P, 3), those near the object
    first, and which lie near it (U, P), penetration, robot and body clearance, wrist
    distance, forearm cosine (U,)."""

    keys: np.ndarray
    R: np.ndarray
    origin: np.ndarray
    q: np.ndarray
    kind: np.ndarray
    cover_pts: np.ndarray
    near: np.ndarray
    penetration: np.ndarray
    robot_clear: np.ndarray
    body_clear: np.ndarray
    wrist_dist: np.ndarray
    forearm_cos: np.ndarray


def _poses(scene: TakeScene, keys: np.ndarray) -> tuple[np.ndarray, ...]:
    """Rotations (U, 3, 3), anchor points and normals (U, 3) and kind indices of the keys."""
    cfg, kit = scene.config, scene.kit
    kind = keys % N_KINDS
    offset = np.asarray(cfg.offsets)[(keys // N_KINDS) % MAX_OFFSETS]
    yaw = (keys // N_KINDS // MAX_OFFSETS) % cfg.yaw_bins
    a = keys // N_KINDS // MAX_OFFSETS // cfg.yaw_bins
    theta = 2 * np.pi * yaw / cfg.yaw_bins
    t = scene.anchor_tangents[a]
    w1 = np.cos(theta)[:, None] * t[:, 0] + np.sin(theta)[:, None] * t[:, 1]
    w3 = -scene.anchor_normals[a]
    W = np.stack([w1, np.cross(w3, w1), w3], axis=-1)
    E = np.stack([kit.x_axis, np.cross(kit.palm_normal, kit.x_axis), kit.palm_normal], axis=-1)
    return W @ E.T, scene.anchors[a], scene.anchor_normals[a], kind, offset


def _centres(scene: TakeScene, kind: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """(U, 3) hand-frame points placed over the anchors: each kind's centre moved ``offset``
    of the way to the knuckles."""
    kit = scene.kit
    base = np.stack([kit.centre[k] for k in mpl.GRASP_KINDS])[kind]
    return base + np.outer(offset, kit.knuckle_m * kit.finger_dir)


def _approach_kind(scene: TakeScene, R, anchor, normal, centre, kind_name: str) -> np.ndarray:
    """Where U open hands of one kind (``centre`` (U, 3) placed over the anchors) stop when
    they slide in along the anchor normals: hand origins (U, 3), world."""
    cfg, kit = scene.config, scene.kit
    start = anchor - np.einsum("uij,uj->ui", R, centre)
    s = hs.approach(
        scene.field,
        kit.open_pts[kind_name] @ kit.M.T,
        R,
        start,
        normal,
        cfg.approach_start_m,
        cfg.approach_iters,
        cfg.contact_eps_m,
    )
    return start + s[:, None] * normal


def _close_kind(scene: TakeScene, R, origin, kind_name: str):
    """Close U approached hands of one kind (hand origins ``origin`` (U, 3)): joint angles
    (U, 22) and the closed hands' dense samples (U, N, 3) float32, world."""
    cfg, kit = scene.config, scene.kit
    A = R @ kit.M
    steps = hs.close_chains(
        scene.field,
        kit.chains[kind_name],
        A,
        origin,
        cfg.coarse_every,
        cfg.contact_eps_m,
        cfg.penetration_tol_m,
        len(scene.model.joints),
    )
    q = mpl.grasp_synergy(scene.model, kind_name).q_at(kit.t[steps])
    return q, hs.surface_world(scene.model, q, kit.cover_surface, A, origin)


def _rigid_points_hand(scene: TakeScene) -> np.ndarray:
    """(R, 3) (mirrored) hand-frame positions of the dense samples on the links the fingers
    do not move (palm, wrist: `robot.hand.link_chains` -1)."""
    kit, model = scene.kit, scene.model
    rigid = mpl.link_chains(model)[kit.cover_surface.link] < 0
    q0 = np.zeros(len(model.joints))
    return mpl.points_at(model, q0, kit.cover_surface)[rigid] @ kit.M.T


def _prune(scene: TakeScene, R, anchor, normal, centre) -> tuple[np.ndarray, ...]:
    """Before closing: the least shoulder-to-wrist distance over the approach (U,), the
    forearm cosine at the anchor (U,), and which candidates are worth closing (U,): within
    reach somewhere along the approach, forearm not more than 0.25 below the cosine limit."""
    cfg, kit, h = scene.config, scene.kit, scene.human
    wrist0 = anchor + np.einsum("uij,uj->ui", R, kit.wrist - centre)
    to_sh = h.shoulder_world - wrist0
    s = np.clip(np.einsum("ui,ui->u", to_sh, normal), 0.0, cfg.approach_start_m)
    dmin = np.linalg.norm(to_sh - s[:, None] * normal, axis=1)
    forearm = np.einsum("uij,j->ui", R, kit.forearm_dir)
    fcos = np.einsum("ui,ui->u", forearm, to_sh) / np.maximum(np.linalg.norm(to_sh, axis=1), 1e-9)
    live = (dmin <= scene.reach_limit_m) & (fcos >= cfg.min_forearm_cos - 0.25)
    return dmin, fcos, live


def _evaluate(scene: TakeScene, keys: np.ndarray) -> _Batch:
    """Approach, close and measure every candidate worth it (`_prune`); the others keep the
    open pose, no coverage, infinite penetration and NaN clearances (invalid)."""
    cfg, kit, f, h = scene.config, scene.kit, scene.field, scene.human
    R, anchor, normal, kind, offset = _poses(scene, keys)
    centre = _centres(scene, kind, offset)
    U, N, J = len(keys), len(kit.cover_surface), len(scene.model.joints)
    dist, fcos, live = _prune(scene, R, anchor, normal, centre)
    origin = anchor + cfg.approach_start_m * normal - np.einsum("uij,uj->ui", R, centre)
    q, pts = np.zeros((U, J)), np.zeros((U, N, 3), np.float32)
    rigid_robot, rigid_body = np.full(U, np.nan), np.full(U, np.nan)
    rigid_hand = _rigid_points_hand(scene)
    for k, name in enumerate(mpl.GRASP_KINDS):
        q[kind == k] = mpl.grasp_synergy(scene.model, name).q_open
        rows = np.flatnonzero((kind == k) & live)
        if not rows.size:
            continue
        origin[rows] = _approach_kind(
            scene, R[rows], anchor[rows], normal[rows], centre[rows], name
        )
        # the palm and wrist do not move while the fingers close: a hand whose palm is
        # already inside the robot (or the body) is invalid whatever its fingers do
        rp = (rigid_hand @ np.swapaxes(R[rows], 1, 2) + origin[rows, None, :]).astype(np.float32)
        mid = origin[rows] + R[rows] @ kit.palm_point
        rigid_robot[rows] = hs.box_clearance(rp, scene.robot_stack, mid, kit.radius_m)
        rigid_body[rows] = hs.box_clearance(rp, scene.body_stack, mid, kit.radius_m)
        blocked = (rigid_robot[rows] <= cfg.robot_clearance_m) | (
            cfg.avoid_body & (rigid_body[rows] <= 0.0)
        )
        # such a hand is not closed: it keeps the open pose (its coverage then only serves
        # the failure reason, `contacts_blocked` when it would have covered enough)
        shut = rows[blocked]
        if shut.size:
            A = R[shut] @ kit.M
            pts[shut] = hs.surface_world(scene.model, q[shut], kit.cover_surface, A, origin[shut])
        rows = rows[~blocked]
        if rows.size:
            q[rows], pts[rows] = _close_kind(scene, R[rows], origin[rows], name)
    sdf = np.full((U, N), np.inf, np.float32)
    sdf[live] = f.distance(pts[live])
    wrist = origin + R @ kit.wrist
    to_sh = h.shoulder_world - wrist
    dist = np.where(live, np.linalg.norm(to_sh, axis=1), dist)
    fcos = np.where(live, np.einsum("ui,ui->u", R @ kit.forearm_dir, to_sh) / dist, fcos)
    centres = origin + R @ kit.palm_point
    nan = np.full(U, np.nan)
    clear = [nan.copy(), nan.copy()]
    for i, boxes in enumerate((scene.robot_stack, scene.body_stack)):
        clear[i][live] = hs.box_clearance(pts[live], boxes, centres[live], kit.radius_m)
    # only samples near the object can cover a contact on it: kept, first, for `covered`
    near = sdf < cfg.coverage_radius_m + 2 * f.cell_m
    first = np.argsort(~near, axis=1, kind="stable")[:, : max(1, int(near.sum(1).max()))]
    return _Batch(
        keys,
        R,
        origin,
        q,
        kind,
        np.take_along_axis(pts, first[..., None], 1),
        np.take_along_axis(near, first, 1),
        np.where(live, np.maximum(-sdf.min(1), 0.0), np.inf),
        clear[0],
        clear[1],
        dist,
        fcos,
    )


def _flags(scene: TakeScene, b: _Batch, rows: np.ndarray) -> dict[str, np.ndarray]:
    cfg = scene.config
    return {
        "reach": b.wrist_dist[rows] <= scene.reach_limit_m,
        "arm": b.forearm_cos[rows] >= cfg.min_forearm_cos,
        "robot": b.robot_clear[rows] > cfg.robot_clearance_m,
        "pen": b.penetration[rows] <= cfg.penetration_tol_m,
        "body": (b.body_clear[rows] > 0.0) | (not cfg.avoid_body),
    }


def _coverage(scene: TakeScene, b: _Batch, rows, req: _MapRequest, idx) -> np.ndarray:
    hit = hs.covered(
        b.cover_pts[rows], b.near[rows], req.contacts[idx], scene.config.coverage_radius_m
    )
    return (hit & req.coverable[idx]).sum(1) / max(len(idx), 1)


def _measured(scene: TakeScene, b: _Batch, rows: np.ndarray, req: _MapRequest) -> np.ndarray:
    """(len(rows),) the share of all the map's contacts within ``coverage_radius_m`` of the
    closed hand's surface, sampled with ``per_link_measure`` points per link: the coverage
    that decides a pose's validity. The search's own samples (``per_link_cover``, 16 per
    link, about a centimetre apart) leave gaps as wide as the radius and read low (docs/take.md,
    "Measuring the cover"; `tests/metrics/test_take.py` checks the measure against the posed
    link meshes). Only the coverable contacts can count, so only they are tested
    (`kernels.within_radius`). Memoised per map and candidate key; each closed candidate's
    dense samples near the object are kept on the scene (``scene.dense``, keyed by the
    candidate's key and its closed pose, so a scene reused with settings that close it
    elsewhere recomputes)."""
    cfg = scene.config

    def closed(r: int) -> tuple:
        return int(b.keys[r]), b.origin[r].tobytes(), b.R[r].tobytes(), b.q[r].tobytes()

    todo = [r for r in rows.tolist() if int(b.keys[r]) not in req.measured]
    keys = {r: closed(r) for r in todo}
    new = np.array([r for r in todo if keys[r] not in scene.dense], np.int64)
    if new.size:
        dense = mpl.hand_surface_points(scene.model, cfg.per_link_measure)
        pts = hs.surface_world(scene.model, b.q[new], dense, b.R[new] @ scene.kit.M, b.origin[new])
        near = scene.field.distance(pts) < cfg.coverage_radius_m + 2 * scene.field.cell_m
        for r, p, m in zip(new.tolist(), pts, near, strict=True):
            scene.dense[keys[r]] = np.ascontiguousarray(p[m], float)
    targets = req.coverable_contacts
    for r in todo:
        hit = kernels.within_radius(scene.dense[keys[r]], targets, cfg.coverage_radius_m)
        req.measured[int(b.keys[r])] = float(hit.sum() / max(len(req.contacts), 1))
    return np.array([req.measured[int(b.keys[r])] for r in rows.tolist()], float)


def _score(coverage: np.ndarray, flags: dict, fcos: np.ndarray) -> np.ndarray:
    penalty = sum((~v).astype(float) for v in flags.values())
    return coverage - penalty + 0.05 * np.clip(fcos, -1, 1)


def take_failure_reason(
    n_contacts: int,
    coverable_share: float,
    reach_ok: np.ndarray,
    robot_ok: np.ndarray,
    penetration_ok: np.ndarray,
    coverage: np.ndarray,
    min_coverage: float = 0.5,
) -> str:
    """Why a map found no valid pose, the first that applies (`TAKE_FAILURES`):
    ``no_contacts`` (``n_contacts`` == 0); ``out_of_reach`` (no candidate's wrist within
    reach, ``reach_ok`` (C,) all False); ``contacts_blocked`` (the share of contacts outside
    the robot's boxes and closing volumes is under ``min_coverage``, or the candidates within
    reach that cover at least ``min_coverage`` without penetrating all intersect the robot);
    else ``no_hand_pose``. Arrays (C,) are per candidate."""
    reach_ok = np.asarray(reach_ok, bool)
    if n_contacts == 0:
        return "no_contacts"
    if not reach_ok.any():
        return "out_of_reach"
    if coverable_share < min_coverage:
        return "contacts_blocked"
    good = reach_ok & np.asarray(penetration_ok, bool) & (np.asarray(coverage) >= min_coverage)
    if good.any() and not (good & np.asarray(robot_ok, bool)).any():
        return "contacts_blocked"
    return "no_hand_pose"


def _no_pose(scene: TakeScene, reason: str, n: int = 0) -> HandPose:
    nan = float("nan")
    return HandPose(
        np.full((4, 4), nan),
        np.full(len(scene.model.joints), nan),
        None,
        0.0,
        nan,
        False,
        nan,
        scene.reach_limit_m,
        nan,
        nan,
        nan,
        False,
        reason,
        n_contacts=n,
        mirrored=scene.kit.mirror,
        hand_scale=scene.model.scale,
    )


def _rank(scene: TakeScene, b: _Batch, req: _MapRequest, rows, flags, cov, todo) -> int:
    """Score the candidates ``todo`` (indices into ``rows``) on the contact subsample, fill
    ``cov`` in place, rescore the ``refine_top`` best of everything scored so far on all
    contacts; returns the best candidate's index (-1 when nothing is scored)."""
    cfg = scene.config
    if todo.size:
        cov[todo] = _coverage(scene, b, rows[todo], req, req.sample)
    scored = np.flatnonzero(~np.isnan(cov))
    if not scored.size:
        return -1

    def score(sel):
        return _score(cov[sel], {k: v[sel] for k, v in flags.items()}, b.forearm_cos[rows[sel]])

    top = scored[np.argsort(-score(scored), kind="stable")[: cfg.refine_top]]
    cov[top] = _measured(scene, b, rows[top], req)
    return int(top[np.argmax(score(top))])


def path_clearance(
    scene: TakeScene, b: _Batch, r: np.ndarray, back_world: np.ndarray | None = None
) -> np.ndarray:
    """(len(r),) least signed distance (metres) of the approaching hands of batch rows ``r``
    to the robot's and the body's boxes along the physics take's approach (`sim.take`):
    ``approach_back_m`` back along ``back_world`` (len(r), 3) unit vectors, the way the hand
    comes from (default: against its approach direction, hand +z), at
    ``approach_checks`` evenly spaced waypoints, in the approach shape of
    `sim.take.open_angles` (flexion hinges at ``approach_preshape`` of their closing angles,
    abduction and wrist hinges at theirs: the thumb already opposed); then at the take pose
    in that shape and halfway to the closing angles (the fingers sweep on their way in)."""
    cfg, kit, model = scene.config, scene.kit, scene.model
    keep = mpl.posture_joints(model)
    q = b.q[r]
    q_path = model.clip(np.where(keep, q, cfg.approach_preshape * q))
    R = b.R[r]
    A = R @ kit.M
    back = R[:, :, 2] if back_world is None else np.asarray(back_world, float).reshape(-1, 3)
    out = np.full(len(r), np.inf)
    steps = [
        (d, q_path)
        for d in np.linspace(cfg.approach_back_m, 0.0, cfg.approach_checks, endpoint=False)
    ]
    steps.append((0.0, q_path))  # at the take pose, before and halfway through the closing
    steps.append((0.0, 0.5 * (q_path + q)))
    for d, qk in steps:
        o = b.origin[r] + d * back
        pts = hs.surface_world(model, qk, kit.close_surface, A, o)
        mid = o + R @ kit.palm_point
        out = np.minimum(out, hs.box_clearance(pts, scene.path_stack, mid, kit.radius_m))
    return out


def _sphere_directions(n: int) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5**0.5) * k
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


_DIRECTIONS = _sphere_directions(200)


def closure_quality(normals_world: np.ndarray) -> float:
    """How well contacts with outward object normals (N, 3) enclose the object: the least,
    over directions d, of the largest ``n . d`` -- positive when every motion of the object
    pushes into some contact (frictionless form closure), about 0 when some motion only
    slides along the contacts (a wrap's axis, a pinch's plane: friction holds it), negative
    when the object can move away from every contact (a palm under nothing, fingers all on
    one side); -1 for no contact. Directions: a 200-point lattice of the sphere."""
    n = np.asarray(normals_world, float).reshape(-1, 3)
    if len(n) == 0:
        return -1.0
    return float((n @ _DIRECTIONS.T).max(0).min())


def _touch_closure(scene: TakeScene, pts: np.ndarray) -> float:
    """`closure_quality` of the object's normals at the hand samples ``pts`` (N, 3) within
    ``hold_contact_m`` of its surface (the contacts a closed hand bears on)."""
    f = scene.field
    touching = pts[np.abs(f.distance(pts)) <= scene.config.hold_contact_m] if len(pts) else pts
    if not len(touching):
        return -1.0
    return closure_quality(f.normals_world[f.nearest(touching)])


def hold_closure(scene: TakeScene, b: _Batch, r: np.ndarray) -> np.ndarray:
    """(len(r),) closure of the closed hands of batch rows ``r`` (`_touch_closure` of their
    samples near the object)."""
    return np.array([_touch_closure(scene, b.cover_pts[i][b.near[i]]) for i in np.asarray(r)])


def pose_closure(scene: TakeScene, pose: HandPose) -> float:
    """The closure of a searched pose's closed hand (as `hold_closure`; -1 for no pose)."""
    if not np.all(np.isfinite(pose.T_world_hand)):
        return -1.0
    T, kit = pose.T_world_hand, scene.kit
    pts = hs.surface_world(
        scene.model, pose.q[None], kit.cover_surface, T[:3, :3][None] @ kit.M, T[:3, 3][None]
    )[0]
    return _touch_closure(scene, pts)


def approach_directions(scene: TakeScene, b: _Batch, row: int) -> np.ndarray:
    """(k, 3) unit vectors, world, the ways batch row ``row``'s hand may come in from, in
    the order tried: back along the palm normal (hand +z), back along the forearm (the arm
    extending toward the object), halfway between (``approach_dirs`` of them)."""
    R = b.R[row]
    palm = R[:, 2]
    arm = R @ scene.kit.forearm_dir
    mid = palm + arm
    dirs = [palm, arm, mid / max(np.linalg.norm(mid), 1e-9)]
    return np.stack(dirs[: scene.config.approach_dirs])


def _path_checked(scene, b, req, rows, flags, cov, best: int, way: dict | None = None) -> int:
    """While the best candidate is valid but its approach path (`path_clearance`) or its
    closed hand comes within ``exec_clearance_m`` of the robot's boxes (or meets the body),
    or (``check_hold``) its closed hand does not enclose the object (`hold_closure` under
    ``min_closure``), mark it (``flags["path"]``) and rank again; at most ``path_tries``
    candidates are checked. The way in is tried along each of `approach_directions`; the
    clear one is put in ``way`` (candidate -> (3,) back direction). Returns the best
    candidate then. (The margin: PyBullet's meshes
    touch within their collision margins, and the samples leave gaps of a few millimetres
    between them.)"""
    cfg = scene.config
    for _ in range(cfg.path_tries):
        if best < 0 or cov[best] < cfg.min_coverage or not all(v[best] for v in flags.values()):
            return best
        r = rows[[best]]
        gap = max(cfg.robot_clearance_m, cfg.exec_clearance_m)
        held = not cfg.check_hold or hold_closure(scene, b, r)[0] >= cfg.min_closure
        if held and b.robot_clear[r[0]] > gap:
            for d in approach_directions(scene, b, int(r[0])):
                if path_clearance(scene, b, r, d[None])[0] > gap:
                    if way is not None:
                        way[best] = d
                    return best
        flags["path"][best] = False
        best = _rank(scene, b, req, rows, flags, cov, np.zeros(0, np.int64))
    if best >= 0:  # the tries ran out before this candidate's way in was checked
        flags["path"][best] = False
    return best


def _choose(scene: TakeScene, req: _MapRequest, b: _Batch, exclude=()) -> HandPose:
    """The map's best candidate (valid when one passes every check and covers enough);
    candidates whose keys are in ``exclude`` count as failing their way in."""
    cfg = scene.config
    K = len(req.contacts)
    if K == 0 or len(req.keys) == 0:
        return _no_pose(scene, "no_contacts" if K == 0 else "no_hand_pose", K)
    rows = np.searchsorted(b.keys, req.keys)
    flags = _flags(scene, b, rows)
    ok = np.logical_and.reduce(list(flags.values()))
    # A candidate passing every check outranks any that fails one (`_score`), so the others
    # are scored only when no such candidate covers enough (for the ranking and the reason);
    # until then their coverage stays NaN.
    flags["path"] = ~np.isin(b.keys[rows], np.asarray(exclude, np.int64))  # False: no way in
    ok &= flags["path"]
    cov = np.full(len(rows), np.nan)
    way: dict[int, np.ndarray] = {}
    best = _rank(scene, b, req, rows, flags, cov, np.flatnonzero(ok))
    if cfg.check_path:
        best = _path_checked(scene, b, req, rows, flags, cov, best, way)
    if best < 0 or cov[best] < cfg.min_coverage or not flags["path"][best]:
        best = _rank(scene, b, req, rows, flags, cov, np.flatnonzero(np.isnan(cov)))
        if cfg.check_path:
            best = _path_checked(scene, b, req, rows, flags, cov, best, way)
    score = _score(cov, flags, b.forearm_cos[rows])
    valid = bool(all(v[best] for v in flags.values()) and cov[best] >= cfg.min_coverage)
    reason = None
    if not valid:
        reason = take_failure_reason(
            K,
            float(req.coverable.mean()),
            flags["reach"],
            flags["robot"] & flags["path"],
            flags["pen"],
            cov,
            cfg.min_coverage,
        )
    r = rows[best]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = b.R[r], b.origin[r]
    name = mpl.GRASP_KINDS[int(b.kind[r])]
    q = b.q[r].copy()
    return HandPose(
        T,
        q,
        name,
        float(cov[best]),
        float(b.penetration[r]),
        bool(flags["reach"][best]),
        float(b.wrist_dist[r]),
        scene.reach_limit_m,
        float(b.robot_clear[r]),
        float(b.body_clear[r]),
        float(b.forearm_cos[r]),
        valid,
        reason,
        score,
        cov,
        K,
        scene.kit.mirror,
        scene.model.scale,
        way.get(best, np.full(3, np.nan)),
        int(b.keys[r]),
    )


def _merge(a: _Batch, b: _Batch) -> _Batch:
    """The candidates of two batches with distinct keys, sorted by key (the near samples
    padded to the longer list)."""
    order = np.argsort(np.r_[a.keys, b.keys], kind="stable")
    P = max(a.near.shape[1], b.near.shape[1])

    def pad(x: np.ndarray) -> np.ndarray:
        return np.pad(x, [(0, 0), (0, P - x.shape[1])] + [(0, 0)] * (x.ndim - 2))

    parts = {}
    for f in dataclasses.fields(_Batch):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name in ("cover_pts", "near"):
            x, y = pad(x), pad(y)
        parts[f.name] = np.concatenate([x, y])[order]
    return _Batch(**parts)


def _subset(req: _MapRequest, keep: np.ndarray) -> _MapRequest:
    return dataclasses.replace(req, keys=req.keys[keep], first=req.first[keep])


def search_maps(
    scene: TakeScene, contacts_world: Sequence[np.ndarray], exclude: Sequence[int] = ()
) -> list[HandPose]:
    """One `HandPose` per map, from each map's (K, 3) contact points (world, metres): the
    candidates of all maps are pooled and each distinct one is closed once. Two rounds: the
    first closes every map's leading candidates (its ``first_anchors`` best anchors, the yaw
    nearest the patch axis); maps without a valid pose then get all their candidates.
    ``exclude``: candidate keys (`HandPose.candidate_key`) treated as having no way in (a
    way in found blocked by a finer check than the search's)."""
    t0 = time.perf_counter()
    reqs = [_map_request(scene, c) for c in contacts_world]
    empty = [np.zeros(0, np.int64)]
    keys = np.unique(np.concatenate([r.keys[r.first] for r in reqs] + empty))
    t1 = time.perf_counter()
    batch = _evaluate(scene, keys)
    out = [_choose(scene, _subset(r, r.first), batch, exclude) for r in reqs]
    again = [i for i, p in enumerate(out) if not p.success and len(reqs[i].keys)]
    more = np.setdiff1d(np.concatenate([reqs[i].keys for i in again] + empty), keys)
    if more.size:
        batch = _merge(batch, _evaluate(scene, more))
    for i in again:
        out[i] = _choose(scene, reqs[i], batch, exclude)
    log.debug(
        "take search: %d maps, %d + %d candidates (%d maps in round 2); requests %.3f s, "
        "closing and choice %.3f s",
        len(reqs),
        len(keys),
        len(more),
        len(again),
        t1 - t0,
        time.perf_counter() - t1,
    )
    return out


def search_hand_pose(
    contact_points_world: np.ndarray,
    object_points_world: np.ndarray,
    object_normals_world: np.ndarray,
    robot_boxes: Sequence[OrientedBox],
    body_boxes: Sequence[OrientedBox],
    human: HumanModel,
    model: mpl.HandModel,
    config: TakeSearchConfig | None = None,
    closing_volumes: Sequence[OrientedBox] = (),
) -> HandPose:
    """The receiver's hand pose for one map: contacts (K, 3), the object's surface samples and
    outward normals (S, 3), boxes and receiver as in `take_scene`; world frame, metres."""
    scene = take_scene(
        object_points_world,
        object_normals_world,
        robot_boxes,
        body_boxes,
        human,
        model,
        config,
        closing_volumes,
    )
    return search_maps(scene, [contact_points_world])[0]


@dataclass(frozen=True)
class GridObject:
    """What `grid_scene` reads from an object's grids, in the object frame (the same for
    every delivered pose of it): the surface samples and normals (S, 3) and every map's
    contact points, concatenated (K, 3) with the split points ``ends`` between maps."""

    points_obj: np.ndarray
    normals_obj: np.ndarray
    contacts_obj: np.ndarray
    ends: np.ndarray

    def maps_world(self, T_world_obj: np.ndarray) -> list[np.ndarray]:
        """Each map's (K, 3) contact points with the object posed by ``T_world_obj``."""
        return np.split(apply(np.asarray(T_world_obj, float), self.contacts_obj), self.ends)


def grid_object(labels: np.ndarray, frame: GridFrame, solid: np.ndarray) -> GridObject:
    """The `GridObject` of ``labels`` (P, R, R, R) uint8 (1 = contact) on the grid ``frame``
    (``T_frame_grid`` = T_obj_grid) and the ``solid`` (R, R, R) bool grid (surface samples
    and normals via `hand_surface.surface_samples`)."""
    labels = np.asarray(labels)
    if labels.ndim != 4:
        raise InputError(f"labels must be (P, R, R, R), got shape {labels.shape}")
    pts_obj, nrm_obj = hs.surface_samples(solid, frame)
    which, flat = np.nonzero(labels.reshape(len(labels), -1) == 1)
    ijk = np.stack(np.unravel_index(flat, labels.shape[1:]), axis=1)
    ends = np.cumsum(np.bincount(which, minlength=len(labels)))[:-1]
    return GridObject(pts_obj, nrm_obj, frame.indices_to_points(ijk), ends)


def grid_scene(
    labels: np.ndarray,
    frame: GridFrame,
    T_world_obj: np.ndarray,
    solid: np.ndarray,
    robot_boxes: Sequence[OrientedBox],
    body_boxes: Sequence[OrientedBox],
    human: HumanModel,
    model: mpl.HandModel,
    config: TakeSearchConfig | None = None,
    closing_volumes: Sequence[OrientedBox] = (),
) -> tuple[TakeScene, list[np.ndarray]]:
    """The `TakeScene` of an object given as grids, and each participant map's (K, 3) world
    contact points: ``labels`` (P, R, R, R) uint8 (1 = contact) on the object's grid
    ``frame`` (``T_frame_grid`` = T_obj_grid), the object posed by ``T_world_obj`` (4, 4), its
    ``solid`` (R, R, R) bool grid (surface samples and normals via
    `hand_surface.surface_samples`); the rest as in `take_scene`. (The take step keeps the
    `grid_object` of its task and poses it itself.)"""
    grid_obj = grid_object(labels, frame, solid)
    T = np.asarray(T_world_obj, float)
    scene = take_scene(
        apply(T, grid_obj.points_obj),
        grid_obj.normals_obj @ T[:3, :3].T,
        robot_boxes,
        body_boxes,
        human,
        model,
        config,
        closing_volumes,
    )
    return scene, grid_obj.maps_world(T)


def search_all_maps(*args, **kwargs) -> list[HandPose]:
    """One `HandPose` per participant map of an object given as grids (the arguments of
    `grid_scene`). The field, the anchors and every candidate's closing are shared by the
    maps."""
    scene, maps = grid_scene(*args, **kwargs)
    return search_maps(scene, maps)


def executable_pose(
    scene: TakeScene,
    contacts_world: np.ndarray,
    check_hold: bool | None = None,
    clearance_m: float | None = None,
    exclude: Sequence[int] = (),
) -> HandPose:
    """The hand pose for one map whose way in is also clear (``check_path`` on, at least
    ``clearance_m`` from the robot, default the config's ``exec_clearance_m``) and, with
    ``check_hold`` (default: the config's), whose closed hand encloses the object: the pose
    the physics take executes. Not valid when no candidate covering enough passes.
    ``exclude``: candidate keys whose way in was found blocked (`search_maps`)."""
    hold = scene.config.check_hold if check_hold is None else check_hold
    gap = scene.config.exec_clearance_m if clearance_m is None else clearance_m
    cfg = dataclasses.replace(scene.config, check_path=True, check_hold=hold, exec_clearance_m=gap)
    return search_maps(dataclasses.replace(scene, config=cfg), [contacts_world], exclude)[0]


def graspable_share(poses: Sequence[HandPose]) -> float:
    """Share of the participant maps whose search found a valid hand pose (an empty map
    counts as not graspable); `InputError` for no maps."""
    if len(poses) == 0:
        raise InputError("graspable share of zero participant maps is undefined")
    return float(np.mean([p.success for p in poses]))


def squeezed_angles(model: mpl.HandModel, kind: str, q: np.ndarray, squeeze: float) -> np.ndarray:
    """Joint targets (22,) that squeeze a closed hand: the flexion hinges of ``q`` (the angles
    where the fingers met the object) moved on by ``squeeze`` of their synergy's range
    (`robot.hand.grasp_synergy` of ``kind``) toward closed, clipped to the ranges; wrist and
    abduction hinges unchanged. Position control toward these targets presses with the force
    limit, as a hand grips; toward the contact angles themselves it would hardly press."""
    q = np.asarray(q, float)
    if squeeze == 0.0 or kind is None:
        return q.copy()
    syn = mpl.grasp_synergy(model, kind)
    flex = ~mpl.posture_joints(model)
    return model.clip(np.where(flex, q + squeeze * (syn.q_closed - syn.q_open), q))


def hand_points_world(pose: HandPose, model: mpl.HandModel, per_link: int = 16) -> np.ndarray:
    """(N, 3) world points of the hand's surface at ``pose`` (for pictures and checks);
    ``model`` at any scale of the same file: it is reloaded at ``pose.hand_scale``."""
    m = mpl.load_hand_model(str(model.mjcf_path), pose.hand_scale)
    pts = mpl.points_at(m, pose.q, mpl.hand_surface_points(m, per_link))
    if pose.mirrored:
        pts = pts @ hs.MIRROR_X
    return apply(pose.T_world_hand, pts)


def hand_mesh_world(pose: HandPose, model: mpl.HandModel):
    """The hand's link meshes at ``pose`` as one world-frame ``trimesh.Trimesh`` (the surface
    the coverage is defined on; for checks of the sampled measure and for pictures);
    ``model`` at any scale of the same file."""
    import trimesh

    m = mpl.load_hand_model(str(model.mjcf_path), pose.hand_scale)
    T = m.forward_kinematics(np.asarray(pose.q, float))
    M = hs.MIRROR_X if pose.mirrored else np.eye(3)
    parts = []
    for i, link in enumerate(m.links):
        if link.mesh_file is None:
            continue
        mesh = trimesh.load(str(link.mesh_file), force="mesh")
        v = (np.asarray(mesh.vertices) * m.scale) @ T[i, :3, :3].T + T[i, :3, 3]
        faces = np.asarray(mesh.faces)
        parts.append(trimesh.Trimesh(apply(pose.T_world_hand, v @ M), faces, process=False))
    if not parts:
        raise InputError("the hand model has no link meshes")
    return trimesh.util.concatenate(parts)
