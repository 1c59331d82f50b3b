"""Pure geometry of the robot, below both the simulator and the stages.

``gripper``: the Fetch gripper as oriented boxes in the ``gripper_link`` frame (palm, fingers,
closing volume), read from the robot's URDF and meshes. `sim.grasp_execution` (table checks,
grip state) and `grasping.rerank` (occlusion rays) both use it; it imports neither.
"""
