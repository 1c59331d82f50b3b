"""The take reading: after the metric step, the receiver's hand takes the delivered object.

1. **Search** (`metrics.take`, no physics): for every participant map of the ground truth
   (for an object without maps, the predicted cluster as the one map), the best pose of the
   MPL hand, scaled to the receiver (`sim.receiver_hand.receiver_hand_scale`, mirrored for
   a left hand), against the object at its realised pose, the robot's gripper boxes and
   closing volumes at the realised gripper pose, the robot's other links and the receiver's
   body without the reaching arm (`sim.take_scene`). ``graspable`` = the share of maps with
   a valid pose (it covers at least half of that participant's contacts, within reach,
   touching neither the robot nor the body).
2. **Take** (`sim.take`, physics): the best pose of the *median participant* (the map whose
   best coverage is the median over the maps; ``take.extra_participants`` more, nearest the
   median), searched again with its way in checked (`metrics.take.executable_pose`: the open
   hand's approach and the closed hand ``exec_clearance_m`` clear of the robot's boxes and
   clear of the body's, and the closed hand enclosing the object, `metrics.take.hold_closure`;
   failing that, without the hold check; then the way in only; the first pose when none is
   clear; ``take.executed_checks`` records which passed), is executed from the delivered
   state with the fingers' targets squeezed beyond their contact angles (``take.squeeze``,
   `metrics.take.squeezed_angles`; as they close, or from the release on with
   ``take.squeeze_at`` = release): approach, close, the robot lets go and retracts, 1 s of
   physics. When the physics take's own check finds the way in blocked before any physics
   step, the participant's next best pose is tried, up to ``take.way_ins`` poses (the
   record's ``way_ins`` says how many). ``held`` when every executed take held. The world is
   restored to the delivered state afterwards.
3. ``metric_readings["take"]`` = {graspable, held, success = graspable > 0.5 and held};
   ``take`` the details (per-map coverage and reasons, the executed poses and outcomes);
   ``take_failure`` the reason when the reading fails: the executed take's failure
   (``out_of_reach`` for an unreachable wrist, ``approach_collides``, ``robot_contact``,
   ``slipped``, ``person_contact``), else the median participant's search failure
   (``no_contacts``, ``out_of_reach``, ``contacts_blocked``, ``no_hand_pose``), else, when
   only ``graspable`` is short, the most common search failure over the maps.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import TYPE_CHECKING

import numpy as np

from contacthandover.delivery.orientation import to_object_frame
from contacthandover.metrics.take import (
    executable_pose,
    graspable_share,
    grid_object,
    search_maps,
    squeezed_angles,
    take_scene,
)
from contacthandover.pipeline.prepared import share_once
from contacthandover.pipeline.take_inputs import estimate_surface_obj, receiver_hand_model
from contacthandover.transforms import apply

if TYPE_CHECKING:
    from contacthandover.metrics.take import HandPose
    from contacthandover.pipeline.steps import Episode

# the physics outcome's reasons, in the reading's vocabulary
_PHYSICS_FAILURE = {"unreachable": "out_of_reach"}


def _obstacles(ep: Episode):
    """(robot boxes, closing volumes, body boxes), world, at the delivered state."""
    from contacthandover.robot.gripper import pose_closing_volumes, pose_gripper_boxes
    from contacthandover.sim.take_scene import receiver_body_boxes, robot_link_boxes

    world = ep.world
    T_g = np.asarray(ep.delivered.T_world_gripper, float)[None]
    width = [world.robot.gripper_opening_m()]
    robot = pose_gripper_boxes(T_g, width, world.robot.gripper_geometry).world_boxes(
        0
    ) + robot_link_boxes(world)
    closing = pose_closing_volumes(T_g, width, world.robot.gripper_geometry).world_boxes(0)
    return robot, closing, receiver_body_boxes(world, world.human.config.hand)


def search_poses(ep: Episode) -> list[HandPose]:
    """Step 1: one `HandPose` per participant map (one for an object without maps)."""
    return _search(ep)[0]


def _search(ep: Episode):
    """Step 1's poses, and the search's scene and each map's world contacts (for the pose
    the physics take executes, `metrics.take.executable_pose`)."""
    prepared, cfg = ep.prepared, ep.config.take.search
    T_world_obj = np.asarray(ep.delivered.T_world_obj, float)
    robot, closing, body = _obstacles(ep)
    model = receiver_hand_model(ep.world)
    gt = prepared.ground_truth
    if gt is not None:  # the maps in the object frame: the same for every method of the task
        key = ("take_grid_object",)
        if key not in prepared.variants:
            prepared.variants[key] = grid_object(gt.labels, gt.frame, gt.solid)
        obj = prepared.variants[key]
        pts_obj, nrm_obj, maps = obj.points_obj, obj.normals_obj, obj.maps_world(T_world_obj)
    else:  # no maps: the fused grid as the object and the predicted cluster as the one map
        pts_obj, nrm_obj = estimate_surface_obj(prepared)
        cluster_obj = to_object_frame(prepared.T_world_obj_rest, prepared.cluster.points_world)
        maps = [apply(T_world_obj, cluster_obj)]
    scene = take_scene(
        apply(T_world_obj, pts_obj),
        nrm_obj @ T_world_obj[:3, :3].T,
        robot,
        body,
        ep.human,
        model,
        cfg,
        closing,
    )
    return search_maps(scene, maps), scene, maps


def median_participants(poses: list[HandPose], n: int) -> list[int]:
    """Indices of the ``n`` maps whose best coverage lies nearest the median coverage (the
    lower median first), over the maps that have contacts."""
    cov = np.array([p.coverage if p.n_contacts else np.nan for p in poses], float)
    ok = np.nonzero(np.isfinite(cov))[0]
    if len(ok) == 0:
        return [0] if poses else []
    order = ok[np.argsort(cov[ok], kind="stable")]
    median = order[(len(order) - 1) // 2]
    dist = np.abs(cov[ok] - cov[median])
    near = ok[np.lexsort((np.abs(ok - median), dist))]
    return [int(i) for i in near[:n]]


def _executable_tries(cfg) -> list[tuple[str, bool, float]]:
    """The checks the executed pose is searched with, strictest first (name, hold check,
    robot gap in metres): with ``check_hold`` the closed hand enclosing the object and
    with ``exec_clearance_m`` > 0 the way in and the closed hand that far from the robot's
    boxes; then without the hold check; then the way in only (touching allowed)."""
    gap = cfg.exec_clearance_m
    tries = [(True, gap)] if cfg.check_hold else []
    tries += [(False, gap)] if gap > 0 else []
    tries.append((False, 0.0))
    return [("path" + ("+gap" if g > 0 else "") + ("+hold" if h else ""), h, g) for h, g in tries]


def _clear_pose(
    scene, contacts_world: np.ndarray, exclude=()
) -> tuple[HandPose | None, str | None]:
    """The map's best valid pose with a clear way in under the strictest of
    `_executable_tries` that finds one, and that try's name; (None, None) when none does.
    ``exclude``: candidate keys whose way in was found blocked."""
    for name, hold, gap in _executable_tries(scene.config):
        pose = executable_pose(scene, contacts_world, hold, gap, exclude=exclude)
        if pose.success:
            return pose, name
    return None, None


def _another_way_in(scene, contacts_world: np.ndarray, blocked: list[int]) -> HandPose | None:
    """The participant's next pose when the physics take found the way in of the ``blocked``
    candidates obstructed: `_clear_pose` without them, else the best valid one; None when
    none is left."""
    pose = _clear_pose(scene, contacts_world, blocked)[0]
    if pose is None:
        pose = search_maps(scene, [contacts_world], exclude=blocked)[0]
    return pose if pose.success else None


def execute_ways_in(
    ep: Episode, pose: HandPose, scene, contacts_world, observer=None, execute=None
):
    """Execute ``pose``; while the physics take's own check finds the way in blocked
    (``approach_collides``, before any physics step) and fewer than ``take.way_ins`` poses
    were tried, execute the participant's next pose (`_another_way_in`). Returns (the pose
    executed last, its outcome, the number tried). ``execute``: `_execute` (a stand-in for
    tests)."""
    execute = execute or _execute
    out, tried, blocked = execute(ep, pose, observer), 1, [pose.candidate_key]
    while out.failure == "approach_collides" and tried < ep.config.take.way_ins:
        other = _another_way_in(scene, contacts_world, blocked)
        if other is None:
            break
        blocked.append(other.candidate_key)
        pose, out, tried = other, execute(ep, other, observer), tried + 1
    return pose, out, tried


def _execute(ep: Episode, pose: HandPose, observer=None):
    from contacthandover.sim.take import execute_take

    world = ep.world
    saved = world.snapshot()  # with the motor commands: a second take starts as the first
    try:
        take = ep.config.take
        q = squeezed_angles(receiver_hand_model(world), pose.kind, pose.q, take.squeeze)
        q_close, q_grip = (q, None) if take.squeeze_at == "close" else (pose.q, q)
        return execute_take(
            world,
            pose.T_world_hand,
            q_close,
            take.physics,
            q_grip=q_grip,
            rng=np.random.default_rng([ep.prepared.seed, 23]),
            observer=observer,
            approach_back_world=pose.approach_back_world,
        )
    finally:
        world.restore_state(saved)


def _pictures(ep: Episode, poses, chosen: list[int], frames: dict) -> None:
    """The take's filmstrip and GIF (`pipeline.pictures.take_pictures`): the first executed
    participant's contacts, covered (within the search's radius of the closed hand) or not."""
    from scipy.spatial import cKDTree

    from contacthandover.metrics.take import hand_points_world
    from contacthandover.pipeline.pictures import take_pictures

    if not chosen:
        return
    pose = poses[chosen[0]]
    contacts = _map_points(ep, chosen[0])
    covered = np.zeros(len(contacts), bool)
    hand = np.zeros((0, 3))
    if len(contacts) and np.all(np.isfinite(pose.T_world_hand)):
        model = receiver_hand_model(ep.world)
        hand = hand_points_world(pose, model)  # drawn
        # covered as the reading measures it (`metrics.take._measured`: the dense samples)
        dense = hand_points_world(pose, model, ep.config.take.search.per_link_measure)
        dist, _ = cKDTree(dense).query(contacts)
        covered = dist <= ep.config.take.search.coverage_radius_m
    if not frames:  # no physics ran: the searched hand pose, drawn over the delivered state
        from contacthandover.pipeline.pictures import take_observer

        take_observer(ep.world, ep.delivered.T_world_obj, frames, hand)("searched", None)
    take_pictures(ep.prepared.out_dir, ep.method, frames, contacts, covered)


def _map_points(ep: Episode, index: int) -> np.ndarray:
    """(K, 3) world contact voxels of participant map ``index`` at the delivered pose (the
    predicted cluster for an object without maps)."""
    prepared = ep.prepared
    T = np.asarray(ep.delivered.T_world_obj, float)
    gt = prepared.ground_truth
    if gt is None:
        return apply(T, to_object_frame(prepared.T_world_obj_rest, prepared.cluster.points_world))
    return apply(T, gt.frame.indices_to_points(np.argwhere(gt.labels[index] == 1)))


def _failure(poses, chosen, outcomes, graspable: float, held: bool) -> str | None:
    for i, out in zip(chosen, outcomes, strict=True):
        if out is None:
            return poses[i].failure or "no_hand_pose"
        if not out.held:
            return _PHYSICS_FAILURE.get(out.failure, out.failure or "slipped")
    if graspable > 0.5 and held:
        return None
    reasons = Counter(p.failure for p in poses if p.failure)
    return reasons.most_common(1)[0][0] if reasons else "no_hand_pose"


def _pose_json(pose: HandPose) -> dict:
    """A hand pose's record without its per-candidate arrays (kept off result.json)."""
    out = pose.to_json()
    for key in ("candidate_scores", "candidate_coverage"):
        out.pop(key, None)
    return out


def take_step(ep: Episode) -> None:
    """Steps 1-3 (module doc) on the delivered state; skipped when ``take.enabled`` is off.
    A take that cannot be scored (an `InputError` or `AssetError` of its own, e.g. the hand
    asset missing) does not fail the delivered episode: the reading records it as not
    graspable, not held, with ``take_failure`` "error: <reason>"."""
    from contacthandover.errors import ContactHandoverError

    if not ep.config.take.enabled:
        return
    try:
        _take(ep)
    except ContactHandoverError as exc:
        ep.fields.setdefault("metric_readings", {})["take"] = {
            "graspable": 0.0,
            "held": False,
            "success": False,
        }
        ep.fields["take"] = None
        ep.fields["take_failure"] = f"error: {exc}"


def _searched(ep: Episode):
    """Step 1 and the executed poses' search (no physics): (poses, scene, maps, graspable,
    chosen, checks, the method that searched: this one or an earlier one). A pure function
    of the delivered state's positions, the task's maps and the take settings, so episodes
    that delivered the same state (`HandoverWorld.state_digest`) share one search
    (``search_shared_with`` in the record); each gets its own lists."""
    key = ("take search", ep.world.state_digest(), repr(ep.config.take))
    found, shared_with = share_once(ep.prepared.variants, key, ep.method, lambda: _search_all(ep))
    poses, scene, maps, graspable, chosen, checks = found
    first = shared_with or ep.method
    return list(poses), scene, maps, graspable, list(chosen), list(checks), first


def _search_all(ep: Episode) -> tuple:
    """`_searched`'s search itself: every map's pose, the median participants and, for
    each, the pose with a clear way in where one exists (tuples: shared, not changed)."""
    cfg = ep.config.take
    with ep.timer("take_search"):
        poses, scene, maps = _search(ep)
    graspable = graspable_share(poses)
    chosen = median_participants(poses, 1 + cfg.extra_participants)
    with ep.timer("take_search"):  # the executed poses: also a clear way in where one exists
        way_in = dataclasses.replace(
            scene.config,
            approach_back_m=cfg.physics.approach_back_m,
            approach_preshape=cfg.physics.preshape,
        )
        scene = dataclasses.replace(scene, config=way_in)
        checks = []
        for i in chosen:
            checks.append(None)
            if not poses[i].success:
                continue
            clear, checks[-1] = _clear_pose(scene, maps[i])
            if clear is not None:
                poses[i] = clear
    return tuple(poses), scene, maps, graspable, tuple(chosen), tuple(checks)


def _take(ep: Episode) -> None:
    poses, scene, maps, graspable, chosen, checks, first = _searched(ep)
    outcomes, frames, way_ins = [], {}, []
    pictures = ep.prepared.out_dir is not None and ep.config.save_pictures
    with ep.timer("take_physics"):
        for k, i in enumerate(chosen):
            observer = None
            if pictures and k == 0:
                from contacthandover.pipeline.pictures import take_observer

                observer = take_observer(ep.world, ep.delivered.T_world_obj, frames)
            out, tried = None, 0
            if poses[i].success:
                poses[i], out, tried = execute_ways_in(ep, poses[i], scene, maps[i], observer)
            outcomes.append(out)
            way_ins.append(tried)
    if pictures:
        with ep.timer("take_pictures"):
            _pictures(ep, poses, chosen, frames)
    held = bool(outcomes) and all(o is not None and o.held for o in outcomes)
    failure = _failure(poses, chosen, outcomes, graspable, held)
    ep.fields.setdefault("metric_readings", {})["take"] = {
        "graspable": graspable,
        "held": held,
        "success": bool(graspable > 0.5 and held),
    }
    ep.fields["take"] = {
        "maps": [
            {"coverage": p.coverage, "success": p.success, "failure": p.failure, "kind": p.kind}
            for p in poses
        ],
        "participants": chosen,
        "poses": [_pose_json(poses[i]) for i in chosen],
        "executed_checks": checks,
        "way_ins": way_ins,
        "outcomes": [None if o is None else o.to_json() for o in outcomes],
        "search_shared_with": None if first == ep.method else first,
    }
    ep.fields["take_failure"] = failure
    ep.take = (poses, chosen, outcomes)
