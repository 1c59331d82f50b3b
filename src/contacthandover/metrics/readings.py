"""An episode's scores from the participant maps at the realised pose: every map's contact
voxels posed in the world, both readings (strict, lenient) of visibility and reachability in
one pass, the medians over the maps, success, and the strict reading's loss breakdown."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from contacthandover.camera_model import RGBDView
from contacthandover.errors import InputError
from contacthandover.human_model import HumanModel
from contacthandover.metrics.base import READINGS, SUCCESS_THRESHOLD, check_points, check_reading
from contacthandover.metrics.reachability import reach_checks
from contacthandover.metrics.visibility import VisibilityConfig, visibility_checks
from contacthandover.transforms import apply
from contacthandover.voxelgrid import GridFrame


def contact_points_world(
    labels: np.ndarray,
    grid_obj: GridFrame,
    T_world_obj: np.ndarray,
    surface: np.ndarray | None = None,
) -> np.ndarray:
    """World positions (M, 3) of one participant map's contact voxels.

    ``labels`` (R, R, R): the map, 1 on contact voxels; ``grid_obj``: where that grid sits in
    the object (mesh) frame; ``T_world_obj``: the object's realised pose at handover;
    ``surface`` (R, R, R) bool, optional: restrict to these voxels (the surface).
    """
    labels = np.asarray(labels)
    r = grid_obj.resolution
    if labels.shape != (r, r, r):
        raise InputError(f"participant map shape {labels.shape} != grid ({r}, {r}, {r})")
    mask = labels == 1
    if surface is not None:
        mask &= np.asarray(surface, bool)
    ijk = np.argwhere(mask)
    points_obj = grid_obj.indices_to_points(ijk)
    T = np.asarray(T_world_obj, float)
    return apply(T, points_obj)


@dataclass(frozen=True)
class EpisodeScores:
    """An episode's scores: medians over the participant maps and the per-map values."""

    visibility: float
    reachability: float
    success: bool
    visibility_per_map: tuple[float, ...]
    reachability_per_map: tuple[float, ...]

    def to_json(self) -> dict:
        return {
            "visibility": self.visibility,
            "reachability": self.reachability,
            "success": self.success,
            "visibility_per_map": list(self.visibility_per_map),
            "reachability_per_map": list(self.reachability_per_map),
        }


def episode_scores(
    visibility_per_map: Sequence[float], reachability_per_map: Sequence[float]
) -> EpisodeScores:
    """Median visibility and median reachability over the participant maps (same order,
    one value each in [0, 1]); success when both medians exceed `SUCCESS_THRESHOLD`."""
    vis = np.asarray(visibility_per_map, float).reshape(-1)
    reach = np.asarray(reachability_per_map, float).reshape(-1)
    if len(vis) == 0 or len(vis) != len(reach):
        raise InputError(
            f"need one visibility and one reachability per participant map, got {len(vis)} "
            f"and {len(reach)}"
        )
    for name, arr in (("visibility", vis), ("reachability", reach)):
        if not np.all(np.isfinite(arr)) or np.any((arr < 0) | (arr > 1)):
            raise InputError(f"{name} values must lie in [0, 1], got {arr.tolist()}")
    v, r = float(np.median(vis)), float(np.median(reach))
    return EpisodeScores(
        v,
        r,
        bool(v > SUCCESS_THRESHOLD and r > SUCCESS_THRESHOLD),
        tuple(vis.tolist()),
        tuple(reach.tolist()),
    )


def failed_scores() -> dict:
    """The scores of a failed episode (no grasp, dropped object, unreachable pose): 0."""
    return {"visibility": 0.0, "reachability": 0.0, "success": False}


@dataclass(frozen=True)
class ContactVoxels:
    """The contact voxels of P participant maps, in sparse form: ``ijk`` (K, 3) int grid
    indices and ``counts`` (P,) voxels per map (``ijk`` is grouped by map, in map order).
    Build it once per object with `contact_voxels` (the maps do not change across seeds and
    methods) and pass it to `score_handover` instead of the dense labels."""

    ijk: np.ndarray
    counts: np.ndarray


def contact_voxels(labels: np.ndarray, resolution: int | None = None) -> ContactVoxels:
    """`ContactVoxels` of dense participant maps ``labels`` (P, R, R, R) or (R, R, R),
    1 = contact."""
    labels = np.asarray(labels)
    if labels.ndim == 3:
        labels = labels[None]
    r = resolution or labels.shape[-1]
    if labels.ndim != 4 or labels.shape[1:] != (r, r, r):
        raise InputError(f"participant maps shape {labels.shape} != (P, {r}, {r}, {r})")
    pijk = np.argwhere(labels == 1)  # sorted by map index first
    return ContactVoxels(pijk[:, 1:], np.bincount(pijk[:, 0], minlength=len(labels)))


@dataclass(frozen=True)
class HandoverReadings:
    """Both readings of one handover state and the strict reading's loss breakdown.

    ``strict``, ``lenient``: `EpisodeScores`; ``visibility_loss``: shares (mean over maps) of
    ``seen``, ``outside_image``, ``robot_in_front``, ``self_occlusion``, ``inside_gripper``;
    ``reachability_loss``: of ``reached``, ``beyond_arm``, ``behind_gripper`` (each sums to
    1; module docstring)."""

    strict: EpisodeScores
    lenient: EpisodeScores
    visibility_loss: dict[str, float]
    reachability_loss: dict[str, float]

    def reading(self, name: str) -> EpisodeScores:
        check_reading(name)
        return self.strict if name == "strict" else self.lenient

    def readings_json(self) -> dict:
        """``{"strict": {...}, "lenient": {...}}``, each `EpisodeScores.to_json`."""
        return {name: self.reading(name).to_json() for name in READINGS}


def _per_map_means(mask: np.ndarray, splits: np.ndarray) -> list[float]:
    return [float(x.mean()) for x in np.split(mask, splits)]


def _posed_contacts(
    labels: np.ndarray | ContactVoxels, grid_obj: GridFrame, T_world_obj: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World points (K, 3) of every non-empty map's contact voxels at ``T_world_obj`` and the
    split indices between maps (for `np.split`)."""
    voxels = (
        labels if isinstance(labels, ContactVoxels) else contact_voxels(labels, grid_obj.resolution)
    )
    counts = np.asarray(voxels.counts)
    empty = np.nonzero(counts == 0)[0].tolist()
    if empty:
        logging.getLogger(__name__).warning(
            "participant maps %s have no contact voxels; skipped", empty
        )
    if counts.sum() == 0:
        raise InputError(f"none of the {len(counts)} participant maps has contact voxels")
    T = np.asarray(T_world_obj, float)
    points = apply(T, grid_obj.indices_to_points(voxels.ijk))
    return points, np.cumsum(counts[counts > 0])[:-1]


def _reach_of(points, human: HumanModel, gripper_points_world, gripper_origin_world):
    return reach_checks(
        points,
        human.shoulder_world,
        human.arm_length_m,
        np.asarray(human.T_world_base, float)[:2, 3],
        gripper_points_world,
        gripper_origin_world,
    )


def reachability_readings(
    labels: np.ndarray | ContactVoxels,
    grid_obj: GridFrame,
    T_world_obj: np.ndarray,
    human: HumanModel,
    gripper_points_world: np.ndarray,
    gripper_origin_world: np.ndarray | None = None,
) -> dict[str, float]:
    """The median reachability per reading, ``{"strict": r, "lenient": r}``, computed exactly
    as `score_readings` computes it (the same code), without a view: reachability needs no
    image."""
    points, splits = _posed_contacts(labels, grid_obj, T_world_obj)
    reach = _reach_of(points, human, gripper_points_world, gripper_origin_world)
    return {
        name: float(np.median(np.asarray(_per_map_means(reach.reached(name), splits), float)))
        for name in READINGS
    }


@dataclass(frozen=True)
class HandoverScene:
    """What the metric reads of one handover state besides the contacts: the receiver's eye
    ``view`` (rendered at that moment), the held object's ``object_body_id`` in its
    segmentation, the receiver (``human``), ``gripper_points_world`` (M, 3) points on the
    gripper, its ``closing_boxes`` (world; anything `robot.boxes.as_box` accepts), the
    visibility tolerances (``config``) and ``gripper_origin_world`` (3,), the gripper frame's
    origin for the lenient reachability (None: the nearest gripper point, as strict)."""

    view: RGBDView
    object_body_id: int
    human: HumanModel
    gripper_points_world: np.ndarray
    closing_boxes: Sequence = ()
    config: VisibilityConfig = VisibilityConfig()
    gripper_origin_world: np.ndarray | None = None


def readings_of_points(
    points_world: np.ndarray, splits: np.ndarray, voxel_size_m: float, scene: HandoverScene
) -> HandoverReadings:
    """Both readings and the loss breakdown of contact points (K, 3, world) grouped into
    maps by ``splits`` (indices for `np.split`; empty: one map), each group non-empty;
    ``voxel_size_m``: edge of their voxels (the depth tolerance)."""
    points = check_points(points_world)
    if len(points) == 0:
        raise InputError("visibility of a participant map with no contact voxels is undefined")
    # one pass over all maps' points (the image-wide work is done once), then split per map
    vis = visibility_checks(
        points,
        scene.view,
        scene.object_body_id,
        voxel_size_m,
        scene.closing_boxes,
        scene.config,
    )
    reach = _reach_of(points, scene.human, scene.gripper_points_world, scene.gripper_origin_world)
    scores = {
        name: episode_scores(
            _per_map_means(vis.seen(name), splits), _per_map_means(reach.reached(name), splits)
        )
        for name in READINGS
    }
    vis_loss = {k: float(np.mean(_per_map_means(v, splits))) for k, v in vis.losses().items()}
    reach_loss = {k: float(np.mean(_per_map_means(v, splits))) for k, v in reach.losses().items()}
    return HandoverReadings(scores["strict"], scores["lenient"], vis_loss, reach_loss)


def score_readings(
    labels: np.ndarray | ContactVoxels,
    grid_obj: GridFrame,
    T_world_obj: np.ndarray,
    scene: HandoverScene,
) -> HandoverReadings:
    """Both readings of an episode from the ground-truth maps at the realised pose, and the
    loss breakdown; arguments as for `score_handover`."""
    points, splits = _posed_contacts(labels, grid_obj, T_world_obj)
    return readings_of_points(points, splits, grid_obj.voxel_size_m, scene)


def score_handover(
    labels: np.ndarray | ContactVoxels,
    grid_obj: GridFrame,
    T_world_obj: np.ndarray,
    scene: HandoverScene,
) -> EpisodeScores:
    """An episode's (strict) scores from the ground-truth participant maps at the realised
    pose.

    ``labels``: the object's participant maps (P, R, R, R) (1 = contact; e.g.
    ``ContactMaps.labels``) or their `ContactVoxels` (faster when reused); ``grid_obj``:
    their grid in the object (mesh) frame (e.g. ``ContactMaps.frame``); ``T_world_obj``:
    the object's pose at handover, realised by physics; ``scene``: the eye view, receiver
    and gripper of that moment (`HandoverScene`). Maps without contact voxels are skipped
    (logged); if all are empty, `InputError`. `score_readings` gives both readings and the
    loss breakdown.
    """
    return score_readings(labels, grid_obj, T_world_obj, scene).strict
