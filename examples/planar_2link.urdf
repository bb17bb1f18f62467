<?xml version="1.0"?>
<!--
  A hand-written planar 2-link arm moving in the x-z plane (both joints about y), for
  docs/own_arm.md and the tests. Links are uniform solid rods of radius 0.02 m.
  Its cylinders are given in planar_2link.toml by pin points (link + xyz), not by frames.
-->
<robot name="planar_2link">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.05"/>
      <geometry><box size="0.12 0.12 0.1"/></geometry>
    </visual>
  </link>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.25 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.10467" iyz="0" izz="0.10467"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.5"/></geometry>
    </visual>
  </link>
  <link name="forearm">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0006" ixy="0" ixz="0" iyy="0.0403" iyz="0" izz="0.0403"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.4"/></geometry>
    </visual>
  </link>
  <link name="tool"/>
  <joint name="shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="0.3" effort="2000" velocity="2"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.5 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.2" upper="2.6" effort="1000" velocity="2"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="forearm"/>
    <child link="tool"/>
    <origin xyz="0.4 0 0"/>
  </joint>
</robot>
