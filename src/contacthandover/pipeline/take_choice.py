"""The predicted take of a grasp (``receiver_plan.grasp.take_aware``; the ``ours+take``
method): can the receiver's hand take the object where the robot predicts people hold it,
if the robot delivers it with this grasp?

For one grasp's screened delivery pose (`delivery.receiver_plan.choose_grasp`), the take
search of the reading (`metrics.take.search_maps`) runs on what the robot knows, never on the
ground truth: the object is the fused estimate (`take_inputs.estimate_surface_obj`), the map is
the method's contact cluster, both posed at the planned delivery; the obstacles are the
gripper's boxes and closing volumes at the planned gripper pose at the grasp's predicted
opening, and the receiver's body without the reaching arm (the robot's other links are left
out: their configuration is not planned yet). The value is the best valid hand pose's share
of the cluster it covers (0 when no pose is valid).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from contacthandover.delivery.orientation import to_object_frame
from contacthandover.transforms import apply

if TYPE_CHECKING:
    from contacthandover.delivery.delivery_pose import DeliveryPose


def take_value_function(ep) -> Callable[[DeliveryPose, float], tuple[float, dict]]:
    """``take_value(pose, width_m) -> (value, record)`` for the pipeline's `Episode` ``ep``
    (its grasp choice, module doc); the parts that do not depend on the grasp are built once
    here."""
    from contacthandover.metrics.take import scene_kit, search_maps, take_scene
    from contacthandover.pipeline.take_inputs import estimate_surface_obj, receiver_hand_model
    from contacthandover.robot.gripper import pose_closing_volumes, pose_gripper_boxes
    from contacthandover.sim.take_scene import receiver_body_boxes

    prepared, world = ep.prepared, ep.world
    cfg = ep.config.take.search
    pts_obj, nrm_obj = estimate_surface_obj(prepared)
    cluster = prepared.contact_cluster(ep.config.contacts)
    cluster_obj = to_object_frame(prepared.T_world_obj_rest, cluster.points_world)
    model = receiver_hand_model(world)
    human = world.human_model()
    body = receiver_body_boxes(world, world.human.config.hand)
    kit = None if cfg.scale_to_receiver else scene_kit(model, human, cfg)
    geometry = world.robot.gripper_geometry

    def take_value(pose: DeliveryPose, width_m: float) -> tuple[float, dict]:
        T_obj = np.asarray(pose.T_world_obj, float)
        T_g = np.asarray(pose.T_world_gripper, float)[None]
        scene = take_scene(
            apply(T_obj, pts_obj),
            nrm_obj @ T_obj[:3, :3].T,
            pose_gripper_boxes(T_g, [width_m], geometry).world_boxes(0),
            body,
            human,
            model,
            cfg,
            pose_closing_volumes(T_g, [width_m], geometry).world_boxes(0),
            kit,
        )
        hand = search_maps(scene, [apply(T_obj, cluster_obj)])[0]
        value = float(hand.coverage) if hand.success else 0.0
        return value, {
            "coverage": float(hand.coverage),
            "success": bool(hand.success),
            "failure": hand.failure,
            "kind": hand.kind,
        }

    return take_value


__all__ = ["take_value_function"]
