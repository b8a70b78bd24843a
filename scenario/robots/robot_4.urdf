<?xml version="1.0"?>
<!-- Robot_4 of the SAUDE paper's virtual experiment (Table 2): a Kobuki-like disc base with a
     laser. The mass is the paper's Table 2 value, read here as kilograms; the footprint is the
     Kobuki base cylinder (radius 0.178 m). Capabilities (velocity, acceleration) are declared
     in the scenario file. -->
<robot name="Robot_4">
  <link name="base_footprint"/>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="0.10"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0002"/>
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
  <link name="laser_link">
    <visual>
      <geometry><box size="0.05 0.05 0.07"/></geometry>
    </visual>
  </link>
  <joint name="base_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="base_link"/>
    <origin xyz="0 0 0.0102" rpy="0 0 0"/>
  </joint>
  <joint name="laser_joint" type="fixed">
    <parent link="base_link"/>
    <child link="laser_link"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>
</robot>
