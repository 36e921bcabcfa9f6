<?xml version="1.0"?>
<!-- TurtleBot 2 (Kobuki base + plates + Kinect) built from primitives for tb_explore.
     Figures: kobuki_description / turtlebot_description as listed in REFERENCE.md.
     Frames (REP-103): x forward, y left, z up. base_footprint lies on the floor.
     Wheels collide as spheres (they track commands far better than cylinders in
     PyBullet); the casters are frictionless and sit 2.5 mm above the floor. -->
<robot name="turtlebot2">
  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>
  <material name="black"><color rgba="0.05 0.05 0.05 1"/></material>
  <material name="wood"><color rgba="0.55 0.45 0.3 1"/></material>
  <link name="base_footprint">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="base_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="base_link"/>
    <origin xyz="0 0 0.0102" rpy="0 0 0"/>
  </joint>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05949" rpy="0 0 0"/>
      <mass value="2.4"/>
      <inertia ixx="0.0214032" ixy="0" ixz="0" iyy="0.0214032" iyz="0" izz="0.0380208"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05949" rpy="0 0 0"/>
      <geometry><cylinder radius="0.178" length="0.10938"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05949" rpy="0 0 0"/>
      <geometry><cylinder radius="0.178" length="0.10938"/></geometry>
    </collision>
  </link>
  <link name="wheel_left_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="3.41613e-05" ixy="0" ixz="0" iyy="3.41613e-05" iyz="0" izz="6.125e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.0206"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
    </collision>
  </link>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.115 0.0250" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="wheel_right_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="3.41613e-05" ixy="0" ixz="0" iyy="3.41613e-05" iyz="0" izz="6.125e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.0206"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
    </collision>
  </link>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.115 0.0250" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="caster_front_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.156e-06" ixy="0" ixz="0" iyy="1.156e-06" iyz="0" izz="1.156e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.017"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.017"/></geometry>
    </collision>
  </link>
  <joint name="caster_front_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_front_link"/>
    <origin xyz="0.115 0 0.0093" rpy="0 0 0"/>
  </joint>
  <link name="caster_back_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.156e-06" ixy="0" ixz="0" iyy="1.156e-06" iyz="0" izz="1.156e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.017"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.017"/></geometry>
    </collision>
  </link>
  <joint name="caster_back_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_back_link"/>
    <origin xyz="-0.135 0 0.0093" rpy="0 0 0"/>
  </joint>
  <link name="plate_bottom_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.55"/>
      <inertia ixx="0.0039754" ixy="0" ixz="0" iyy="0.0039754" iyz="0" izz="0.0079475"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.17" length="0.006"/></geometry>
      <material name="wood"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.17" length="0.006"/></geometry>
    </collision>
  </link>
  <joint name="plate_bottom_joint" type="fixed">
    <parent link="base_link"/>
    <child link="plate_bottom_link"/>
    <origin xyz="0 0 0.1298" rpy="0 0 0"/>
  </joint>
  <link name="plate_middle_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.55"/>
      <inertia ixx="0.0039754" ixy="0" ixz="0" iyy="0.0039754" iyz="0" izz="0.0079475"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.17" length="0.006"/></geometry>
      <material name="wood"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.17" length="0.006"/></geometry>
    </collision>
  </link>
  <joint name="plate_middle_joint" type="fixed">
    <parent link="base_link"/>
    <child link="plate_middle_link"/>
    <origin xyz="0 0 0.1898" rpy="0 0 0"/>
  </joint>
  <link name="plate_top_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.003614" ixy="0" ixz="0" iyy="0.003614" iyz="0" izz="0.007225"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.17" length="0.006"/></geometry>
      <material name="wood"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.17" length="0.006"/></geometry>
    </collision>
  </link>
  <joint name="plate_top_joint" type="fixed">
    <parent link="base_link"/>
    <child link="plate_top_link"/>
    <origin xyz="0 0 0.3998" rpy="0 0 0"/>
  </joint>
  <link name="pole_bottom_0_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="3.64e-07" ixy="0" ixz="0" iyy="3.64e-07" iyz="0" izz="2.16e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.016"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.016"/></geometry>
    </collision>
  </link>
  <joint name="pole_bottom_0_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_bottom_0_link"/>
    <origin xyz="0.038 0.1505 0.1218" rpy="0 0 0"/>
  </joint>
  <link name="pole_bottom_1_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="3.64e-07" ixy="0" ixz="0" iyy="3.64e-07" iyz="0" izz="2.16e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.016"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.016"/></geometry>
    </collision>
  </link>
  <joint name="pole_bottom_1_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_bottom_1_link"/>
    <origin xyz="0.038 -0.1505 0.1218" rpy="0 0 0"/>
  </joint>
  <link name="pole_bottom_2_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="3.64e-07" ixy="0" ixz="0" iyy="3.64e-07" iyz="0" izz="2.16e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.016"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.016"/></geometry>
    </collision>
  </link>
  <joint name="pole_bottom_2_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_bottom_2_link"/>
    <origin xyz="-0.052 0.1505 0.1218" rpy="0 0 0"/>
  </joint>
  <link name="pole_bottom_3_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="3.64e-07" ixy="0" ixz="0" iyy="3.64e-07" iyz="0" izz="2.16e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.016"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.016"/></geometry>
    </collision>
  </link>
  <joint name="pole_bottom_3_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_bottom_3_link"/>
    <origin xyz="-0.052 -0.1505 0.1218" rpy="0 0 0"/>
  </joint>
  <link name="pole_middle_0_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="6.18e-06" ixy="0" ixz="0" iyy="6.18e-06" iyz="0" izz="3.6e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.06"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="pole_middle_0_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_middle_0_link"/>
    <origin xyz="0.038 0.1505 0.1598" rpy="0 0 0"/>
  </joint>
  <link name="pole_middle_1_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="6.18e-06" ixy="0" ixz="0" iyy="6.18e-06" iyz="0" izz="3.6e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.06"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="pole_middle_1_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_middle_1_link"/>
    <origin xyz="0.038 -0.1505 0.1598" rpy="0 0 0"/>
  </joint>
  <link name="pole_middle_2_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="6.18e-06" ixy="0" ixz="0" iyy="6.18e-06" iyz="0" izz="3.6e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.06"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="pole_middle_2_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_middle_2_link"/>
    <origin xyz="-0.052 0.1505 0.1598" rpy="0 0 0"/>
  </joint>
  <link name="pole_middle_3_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="6.18e-06" ixy="0" ixz="0" iyy="6.18e-06" iyz="0" izz="3.6e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.06"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="pole_middle_3_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_middle_3_link"/>
    <origin xyz="-0.052 -0.1505 0.1598" rpy="0 0 0"/>
  </joint>
  <link name="pole_top_0_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="0.00011052" ixy="0" ixz="0" iyy="0.00011052" iyz="0" izz="5.4e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.21"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.21"/></geometry>
    </collision>
  </link>
  <joint name="pole_top_0_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_top_0_link"/>
    <origin xyz="0.038 0.1505 0.2948" rpy="0 0 0"/>
  </joint>
  <link name="pole_top_1_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="0.00011052" ixy="0" ixz="0" iyy="0.00011052" iyz="0" izz="5.4e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.21"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.21"/></geometry>
    </collision>
  </link>
  <joint name="pole_top_1_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_top_1_link"/>
    <origin xyz="0.038 -0.1505 0.2948" rpy="0 0 0"/>
  </joint>
  <link name="pole_top_2_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="0.00011052" ixy="0" ixz="0" iyy="0.00011052" iyz="0" izz="5.4e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.21"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.21"/></geometry>
    </collision>
  </link>
  <joint name="pole_top_2_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_top_2_link"/>
    <origin xyz="-0.052 0.1505 0.2948" rpy="0 0 0"/>
  </joint>
  <link name="pole_top_3_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="0.00011052" ixy="0" ixz="0" iyy="0.00011052" iyz="0" izz="5.4e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.21"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.006" length="0.21"/></geometry>
    </collision>
  </link>
  <joint name="pole_top_3_joint" type="fixed">
    <parent link="base_link"/>
    <child link="pole_top_3_link"/>
    <origin xyz="-0.052 -0.1505 0.2948" rpy="0 0 0"/>
  </joint>
  <link name="camera_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.0002136" iyz="0" izz="0.0030936"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.064 0.28 0.04"/></geometry>
      <material name="black"/>
    </visual>
    <!-- The collision box is kept inside the plates' 0.17 m radius: the full-size box's back
         corners stick out 0.23 m from the centre, above the bumpers' band, and jammed the robot
         against walls while it turned in place (no sensor could notice). -->
    <collision>
      <origin xyz="0.044 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.2 0.04"/></geometry>
    </collision>
  </link>
  <joint name="camera_joint" type="fixed">
    <parent link="base_link"/>
    <child link="camera_link"/>
    <origin xyz="-0.1540 0 0.2710" rpy="0 0 0"/>
  </joint>
  <!-- The depth camera's optical centre: x forward along the view (no tilt). -->
  <link name="camera_depth_frame">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-07" ixy="0" ixz="0" iyy="1e-07" iyz="0" izz="1e-07"/>
    </inertial>
  </link>
  <joint name="camera_depth_joint" type="fixed">
    <parent link="base_link"/>
    <child link="camera_depth_frame"/>
    <origin xyz="-0.118 0 0.2710" rpy="0 0 0"/>
  </joint>
</robot>
