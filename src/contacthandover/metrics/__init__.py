"""Handover metrics on the realised handover state: visibility, reachability, success.

Modules: `base` (readings, threshold, checks), `visibility`, `reachability`, `readings`
(an episode's scores from the participant maps, both readings and the losses), `majority`
(the majority map, the oracles' ground truth), `attribution` (where an episode was lost).
The box test lives with the boxes, in `contacthandover.robot.boxes`.

Pure functions of arrays: the simulator renders the receiver's eye view and passes it in
with the ground-truth contact voxels (as world points), the gripper's closing volumes and
sample points of the gripper; nothing here touches a physics client.

Definitions (ContactHandover, Wang et al. 2024, Sec. V):

- **Visibility** of one participant map: the fraction of its contact voxels that the
  receiver sees. A voxel centre is *seen* when (1) it projects inside the eye camera's
  image, in front of the camera; (2) the pixel it falls in shows the object
  (segmentation == the object's body id, so a robot link, the person's own arm or the
  table in front of it hides it); (3) the object's rendered depth there matches the point's
  depth within the tolerance below (so another part of the object in front of it hides it
  too); and (4) it is not inside any closing volume of the gripper (the space between the
  fingers counts as covered by the hand).
- **Reachability** of one participant map: the fraction of contact voxels with
  ``d1 < l_arm`` and ``d2 < d2_gripper``, where d1 is the distance to the receiver's
  shoulder, l_arm the arm length, d2 the horizontal distance to the receiver's body axis
  and d2_gripper the smallest such distance over the gripper's points. The body axis is
  the vertical line through the human model's base (``T_world_base``'s origin), the centre
  line of the standing figure; "horizontal" means in the world xy plane (z is up).
- Per episode: the median visibility and the median reachability over the object's
  participant maps; **success** when both exceed 0.5.

Two readings of the same state (`READINGS`; `score_readings` computes both in one pass):

- **strict** (the definitions above, the benchmark's headline numbers). The paper asks for
  the contacts "captured in the image" of the eye camera and "not inside the robot gripper"
  and names self-occlusion among the things that hide a contact, so strict takes occlusion
  literally: a contact on the far side of the object from the eye is not seen. For d2 of
  the gripper, "the shortest distance between the robot gripper and human", it takes the
  gripper as a body and uses its nearest point.
- **lenient**. It reads "captured in the image" as "lies within the object's silhouette in
  the eye image": a contact voxel counts as seen when it projects inside the image onto a
  pixel that shows the object, at whatever depth (criterion 3, self-occlusion, is dropped;
  criteria 1, 2 and 4 stay, so the robot in front of the object and the gripper's closing
  volume still hide contacts). It reads "the robot gripper" as a point, the gripper frame's
  origin (``T_world_gripper``'s translation, between the fingers): ``d2_gripper`` is that
  point's horizontal distance to the body axis, never less than strict's nearest point
  (``max`` of the two; they differ only when the origin would be nearer the person than
  every point of the gripper, a pose in which the body axis passes through the gripper).
- Lenient >= strict on every map and so on every episode, by construction: each lenient
  test is implied by the strict one (visibility drops a condition; reachability compares
  against a threshold that is never smaller), the same points and the same medians.

Loss breakdown (`HandoverReadings.visibility_loss` / ``reachability_loss``, strict reading):
each contact voxel that is not seen is charged to the **first** visibility criterion it
fails, in the order above: ``outside_image`` (1: off the image or behind the camera),
``robot_in_front`` (2: its pixel shows another body; at handover that is the robot's arm or
gripper in front of the object, the receiver's arms hang at the sides and the table is
below), ``self_occlusion`` (3: the object's own surface is nearer the eye there) and
``inside_gripper`` (4: in a closing volume, though otherwise visible). Unreached voxels are
charged to ``beyond_arm`` (``d1 >= l_arm``) first, then ``behind_gripper``. Each share is
the mean over the participant maps of that map's fraction, so with ``seen`` (``reached``)
the shares of one breakdown sum to 1. The ``self_occlusion`` share is what the lenient
visibility gives back.

Depth test: the rendered depth is interpolated (bilinearly, over the object's pixels only)
at the point's exact sub-pixel projection, so the comparison is not blurred by where the
pixel centre happens to hit a slanted surface. A surface voxel's centre lies inside the
object, at most half a voxel diagonal (0.87 voxel) below the true surface, which along the
view ray becomes 0.87 voxel / cos(incidence). The incidence is estimated from the rendered
depth's own slope at that pixel (the smaller one-sided difference per image axis, so a
depth jump at an occlusion edge does not widen the tolerance there). ``VisibilityConfig``
accepts ``depth_tol_voxels * voxel_size_m * min(1 / cos, max_slope_factor) +
depth_tol_abs_m``. With the defaults (1 voxel, 1 mm for rasterisation, factor capped at 8,
i.e. faces up to 83 degrees from the view direction) a 3.4 mm voxel facing the eye gets
4.4 mm, far thinner than the gap between two surfaces of an object that could hide one
another; the depth buffer's quantisation (micrometres at these ranges) is negligible.
On a TinyRenderer view of a box (tests/metrics/test_metrics_render.py) no voxel farther
than 2 voxels from a visible face counts as seen, and under 5 % of the voxels on visible
faces are missed.
"""

from __future__ import annotations

from contacthandover.metrics.base import READINGS, SUCCESS_THRESHOLD
from contacthandover.metrics.majority import cluster_precision, majority_map
from contacthandover.metrics.reachability import (
    ReachChecks,
    reach_checks,
    reachability,
    reachable_mask,
)
from contacthandover.metrics.readings import (
    ContactVoxels,
    EpisodeScores,
    HandoverReadings,
    HandoverScene,
    contact_points_world,
    contact_voxels,
    episode_scores,
    failed_scores,
    reachability_readings,
    readings_of_points,
    score_handover,
    score_readings,
)
from contacthandover.metrics.visibility import (
    VisibilityChecks,
    VisibilityConfig,
    visibility,
    visibility_checks,
    visible_mask,
)
from contacthandover.robot.boxes import OrientedBox, as_box, inside_any_box

__all__ = [
    "READINGS",
    "SUCCESS_THRESHOLD",
    "ContactVoxels",
    "EpisodeScores",
    "HandoverReadings",
    "HandoverScene",
    "OrientedBox",
    "ReachChecks",
    "VisibilityChecks",
    "VisibilityConfig",
    "as_box",
    "cluster_precision",
    "contact_points_world",
    "contact_voxels",
    "episode_scores",
    "failed_scores",
    "inside_any_box",
    "majority_map",
    "reach_checks",
    "reachability",
    "reachability_readings",
    "reachable_mask",
    "readings_of_points",
    "score_handover",
    "score_readings",
    "visibility",
    "visibility_checks",
    "visible_mask",
]
