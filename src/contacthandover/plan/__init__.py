"""The simulator-free planning API: a robot's RGB-D frames and the receiver's tracked
keypoints in (or a fused point cloud, `load_cloud`), a `HandoverPlan` out
(`plan_handover`). Nothing here imports ``pybullet``.

    from contacthandover.plan import load_frames, load_keypoints, plan_handover
    plan = plan_handover(load_frames("frames.npz"), load_keypoints("receiver.json"))
"""

from contacthandover.plan.cloud import FusedCloud, check_cloud, load_cloud
from contacthandover.plan.frames import Frame, Frames, check_frames, load_frames
from contacthandover.plan.planner import HandoverPlan, HeldGrasp, plan_handover
from contacthandover.plan.receiver import load_keypoints, receiver_from_keypoints

__all__ = [
    "Frame",
    "Frames",
    "FusedCloud",
    "HandoverPlan",
    "HeldGrasp",
    "check_cloud",
    "check_frames",
    "load_cloud",
    "load_frames",
    "load_keypoints",
    "plan_handover",
    "receiver_from_keypoints",
]
