"""The metric of a handover state as the pipeline scores it: render the receiver's eye view
(`score_episode`) and read both metric readings against the ground-truth maps, or, for an
object without maps, the predicted contact cluster (`score_view`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from contacthandover.config import PipelineConfig
from contacthandover.delivery.orientation import to_object_frame
from contacthandover.transforms import apply

if TYPE_CHECKING:
    from contacthandover.pipeline.prepared import Prepared


def score_episode(
    prepared: Prepared,
    T_world_obj: np.ndarray,
    T_world_gripper: np.ndarray,
    config: PipelineConfig | None = None,
) -> dict:
    """Visibility, reachability and success at the realised handover state, against the
    ground-truth maps (or, without maps, the predicted contact cluster, labelled so): the
    strict reading at the top level, both readings in ``metric_readings`` and the loss
    breakdown (`score_view` on the eye view rendered now); ``config.visibility`` (default:
    the prepared config's) holds the tolerances."""
    world = prepared.world
    view = world.render(world.eye_camera(target_world=T_world_obj[:3, 3]))
    return score_view(prepared, view, T_world_obj, T_world_gripper, config)


def score_view(
    prepared: Prepared,
    view,
    T_world_obj: np.ndarray,
    T_world_gripper: np.ndarray,
    config: PipelineConfig | None = None,
    contact_voxels=None,
) -> dict:
    """The metric on an eye ``view`` of a state with the object at ``T_world_obj`` and the
    gripper at ``T_world_gripper`` (4, 4, world), the fingers as they are now: the strict
    scores at the top level (``visibility``, ``reachability``, ``success``, per map),
    ``metric_readings`` {"strict", "lenient"}, ``visibility_loss``, ``reachability_loss``,
    ``scored_against``. ``contact_voxels``: the ground truth's `ContactVoxels` when the
    caller scores many states. The final state and the orientation oracle's candidates are
    scored by this one function."""
    from contacthandover.metrics import HandoverScene, readings_of_points, score_readings
    from contacthandover.robot.gripper import pose_closing_volumes, pose_gripper_boxes

    world = prepared.world
    width = world.robot.gripper_opening_m()
    g = world.robot.gripper_geometry  # the robot's own boxes: "inside" / "nearer than"
    T_world_gripper = np.asarray(T_world_gripper, float)
    scene = HandoverScene(
        view=view,
        object_body_id=world.obj.body,
        human=world.human_model(),
        gripper_points_world=pose_gripper_boxes(T_world_gripper[None], [width], g).surface_points(
            0
        ),
        closing_boxes=pose_closing_volumes(T_world_gripper[None], [width], g).world_boxes(0),
        config=(config if config is not None else prepared.config).visibility,
        gripper_origin_world=world.robot.grip_point_world(T_world_gripper),
    )
    gt = prepared.ground_truth
    if gt is not None:
        labels = gt.labels if contact_voxels is None else contact_voxels
        readings = score_readings(labels, gt.frame, T_world_obj, scene)
        against = gt.contact_source
    else:
        # no ground truth: the predicted cluster, carried from the rest pose to the handover
        points_obj = to_object_frame(prepared.T_world_obj_rest, prepared.cluster.points_world)
        points = apply(T_world_obj, points_obj)
        readings = readings_of_points(
            points, np.zeros(0, np.int64), prepared.grid.voxel_size_m, scene
        )
        against = "predicted_cluster"
    return {
        **readings.strict.to_json(),
        "metric_readings": readings.readings_json(),
        "visibility_loss": readings.visibility_loss,
        "reachability_loss": readings.reachability_loss,
        "scored_against": against,
    }
