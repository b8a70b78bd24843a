<?xml version="1.0"?>
<!-- Robot_1 of the SAUDE paper's real-robot experiments (sections 5.6-5.7, Table 2): a Turtlebot
     on a Kobuki base with an Asus Xtion Pro depth camera. Mass 2.4 kg (Table 2, which gives the
     same mass for the three real robots); footprint: the Kobuki base cylinder, radius 0.178 m.
     Inertia: a solid cylinder of that mass and radius, 0.10 m tall. Velocity and acceleration
     (the capabilities that differ between the three robots) are declared in the scenario file. -->
<robot name="Robot_1">
  <link name="base_footprint"/>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="2.4"/>
      <inertia ixx="0.0210" ixy="0" ixz="0" iyy="0.0210" iyz="0" izz="0.0380"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder length="0.10" radius="0.178"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder length="0.10" radius="0.178"/></geometry>
    </collision>
  </link>
  <link name="camera_link">
    <visual>
      <geometry><box size="0.04 0.18 0.04"/></geometry>
    </visual>
  </link>
  <joint name="base_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="base_link"/>
    <origin xyz="0 0 0.0102" rpy="0 0 0"/>
  </joint>
  <joint name="camera_joint" type="fixed">
    <parent link="base_link"/>
    <child link="camera_link"/>
    <origin xyz="0.09 0 0.30" rpy="0 0 0"/>
  </joint>
</robot>
