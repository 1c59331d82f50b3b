"""Pure geometry of the robot, below both the simulator and the stages.

``description`` / ``robots``: one frozen `RobotDescription` per robot (URDF source, IK joints
and limits, end-effector link, gripper, Contact-GraspNet grasp-to-end-effector rule, home and
carry configurations, base, camera): the Fetch and the Panda, `robot_description(name)`.
``checks``: does a description agree with its URDF. ``kinematics``: the IK chain's forward
kinematics and damped least-squares IK from the URDF (numpy).
``gripper``: a robot's gripper as oriented boxes in its palm link frame (palm, fingers,
closing volume), read from the robot's URDF and meshes, and `T_grasp_ee`.
`sim.grasp_execution` (table checks, grip state) and `grasping.rerank` (occlusion rays) both
use it; it imports neither.
"""
