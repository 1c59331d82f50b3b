<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0"
    iyz="0"/></inertial></link>
  <link name="upper"><collision><origin xyz="0.15 0 0"/><geometry><box size="0.3 0.04 0.04"/>
    </geometry></collision><inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001"
    izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="fore"><collision><origin xyz="0.125 0 0"/><geometry><box size="0.25 0.04 0.04"/>
    </geometry></collision><inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001"
    izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="palm"><collision><origin xyz="0 0 0.025"/><geometry><box size="0.04 0.1 0.05"/>
    </geometry></collision><inertial><mass value="0.2"/><inertia ixx="0.0001" iyy="0.0001"
    izz="0.0001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="finger_a"><collision><origin xyz="0 0.005 0.02"/><geometry>
    <box size="0.01 0.01 0.04"/></geometry></collision><inertial><mass value="0.02"/>
    <inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="finger_b"><collision><origin xyz="0 -0.005 0.02"/><geometry>
    <box size="0.01 0.01 0.04"/></geometry></collision><inertial><mass value="0.02"/>
    <inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="50" velocity="2"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="50" velocity="2"/></joint>
  <joint name="tool" type="fixed"><parent link="fore"/><child link="palm"/>
    <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/></joint>
  <joint name="finger_a_joint" type="prismatic"><parent link="palm"/><child link="finger_a"/>
    <origin xyz="0 0 0.05"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.03" effort="15" velocity="0.1"/></joint>
  <joint name="finger_b_joint" type="prismatic"><parent link="palm"/><child link="finger_b"/>
    <origin xyz="0 0 0.05"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.03" effort="15" velocity="0.1"/></joint>
</robot>
