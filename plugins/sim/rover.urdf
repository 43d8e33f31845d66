<?xml version="1.0"?>
<!-- Sojourner-like six-wheel rover (thesis §6.1): wheel radius 0.065 m, front axle l1 = 0.22 m
     ahead of the middle axle, rear axle l2 = 0.20 m behind it, track l3 = 0.36 m; about 11.5 kg.
     base_link sits at the centre of the middle axle (x forward, y left, z up), at the height
     of the wheel centres with the swing arms level. Front and middle wheels ride a passive
     swing arm (bogie) per side; the four corner wheels steer within +-60 deg. Geometry only
     (boxes and cylinders): no mesh files. Generated from the numbers above; keep them in sync
     with sojourn.plugins.sojourner.RoverGeometry. -->
<robot name="sojourner">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.12" rpy="0 0 0"/>
      <mass value="7.0"/>
      <inertia ixx="0.0508667" ixy="0" ixz="0" iyy="0.114333" iyz="0" izz="0.142333"/>
    </inertial>
    <visual><origin xyz="0 0 0.12" rpy="0 0 0"/><geometry><box size="0.42 0.26 0.14"/></geometry></visual>
    <collision><origin xyz="0 0 0.12" rpy="0 0 0"/><geometry><box size="0.42 0.26 0.14"/></geometry></collision>
  </link>
  <link name="solar_panel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.00864667" ixy="0" ixz="0" iyy="0.0153667" iyz="0" izz="0.024"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.48 0.36 0.01"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.48 0.36 0.01"/></geometry></collision>
  </link>
  <joint name="solar_panel_joint" type="fixed">
    <parent link="base_link"/>
    <child link="solar_panel"/>
    <origin xyz="0 0 0.20500000000000002" rpy="0 0 0"/>
  </joint>
  <link name="sensor_mount">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000866667" ixy="0" ixz="0" iyy="0.000333333" iyz="0" izz="0.000773333"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.06 0.14 0.08"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.06 0.14 0.08"/></geometry></collision>
  </link>
  <joint name="sensor_mount_joint" type="fixed">
    <parent link="base_link"/>
    <child link="sensor_mount"/>
    <origin xyz="0.24 0 0.15" rpy="0 0 0"/>
  </joint>
  <link name="bogie_left">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="4.33333e-05" ixy="0" ixz="0" iyy="0.00228333" iyz="0" izz="0.00226667"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.26 0.02 0.03"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.26 0.02 0.03"/></geometry></collision>
  </link>
  <joint name="bogie_left_joint" type="revolute">
    <parent link="base_link"/>
    <child link="bogie_left"/>
    <origin xyz="0.11 0.18 0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="0.6" effort="100" velocity="10"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="steer_bracket_front_left">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1.5e-05" ixy="0" ixz="0" iyy="1.5e-05" iyz="0" izz="1.5e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.03 0.03 0.03"/></geometry></visual>
  </link>
  <joint name="steer_front_left" type="revolute">
    <parent link="bogie_left"/>
    <child link="steer_bracket_front_left"/>
    <origin xyz="0.11 0 -0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.047197551" upper="1.047197551" effort="20" velocity="3"/>
  </joint>
  <link name="wheel_link_front_left">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.000474688" ixy="0" ixz="0" iyy="0.000739375" iyz="0" izz="0.000474688"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></collision>
  </link>
  <joint name="wheel_front_left" type="continuous">
    <parent link="steer_bracket_front_left"/>
    <child link="wheel_link_front_left"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" velocity="20"/>
  </joint>
  <link name="wheel_link_middle_left">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.000474688" ixy="0" ixz="0" iyy="0.000739375" iyz="0" izz="0.000474688"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></collision>
  </link>
  <joint name="wheel_middle_left" type="continuous">
    <parent link="bogie_left"/>
    <child link="wheel_link_middle_left"/>
    <origin xyz="-0.11 0 -0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" velocity="20"/>
  </joint>
  <link name="steer_bracket_rear_left">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1.5e-05" ixy="0" ixz="0" iyy="1.5e-05" iyz="0" izz="1.5e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.03 0.03 0.03"/></geometry></visual>
  </link>
  <joint name="steer_rear_left" type="revolute">
    <parent link="base_link"/>
    <child link="steer_bracket_rear_left"/>
    <origin xyz="-0.2 0.18 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.047197551" upper="1.047197551" effort="20" velocity="3"/>
  </joint>
  <link name="wheel_link_rear_left">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.000474688" ixy="0" ixz="0" iyy="0.000739375" iyz="0" izz="0.000474688"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></collision>
  </link>
  <joint name="wheel_rear_left" type="continuous">
    <parent link="steer_bracket_rear_left"/>
    <child link="wheel_link_rear_left"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" velocity="20"/>
  </joint>
  <link name="bogie_right">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="4.33333e-05" ixy="0" ixz="0" iyy="0.00228333" iyz="0" izz="0.00226667"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.26 0.02 0.03"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.26 0.02 0.03"/></geometry></collision>
  </link>
  <joint name="bogie_right_joint" type="revolute">
    <parent link="base_link"/>
    <child link="bogie_right"/>
    <origin xyz="0.11 -0.18 0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="0.6" effort="100" velocity="10"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="steer_bracket_front_right">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1.5e-05" ixy="0" ixz="0" iyy="1.5e-05" iyz="0" izz="1.5e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.03 0.03 0.03"/></geometry></visual>
  </link>
  <joint name="steer_front_right" type="revolute">
    <parent link="bogie_right"/>
    <child link="steer_bracket_front_right"/>
    <origin xyz="0.11 0 -0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.047197551" upper="1.047197551" effort="20" velocity="3"/>
  </joint>
  <link name="wheel_link_front_right">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.000474688" ixy="0" ixz="0" iyy="0.000739375" iyz="0" izz="0.000474688"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></collision>
  </link>
  <joint name="wheel_front_right" type="continuous">
    <parent link="steer_bracket_front_right"/>
    <child link="wheel_link_front_right"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" velocity="20"/>
  </joint>
  <link name="wheel_link_middle_right">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.000474688" ixy="0" ixz="0" iyy="0.000739375" iyz="0" izz="0.000474688"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></collision>
  </link>
  <joint name="wheel_middle_right" type="continuous">
    <parent link="bogie_right"/>
    <child link="wheel_link_middle_right"/>
    <origin xyz="-0.11 0 -0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" velocity="20"/>
  </joint>
  <link name="steer_bracket_rear_right">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1.5e-05" ixy="0" ixz="0" iyy="1.5e-05" iyz="0" izz="1.5e-05"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.03 0.03 0.03"/></geometry></visual>
  </link>
  <joint name="steer_rear_right" type="revolute">
    <parent link="base_link"/>
    <child link="steer_bracket_rear_right"/>
    <origin xyz="-0.2 -0.18 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.047197551" upper="1.047197551" effort="20" velocity="3"/>
  </joint>
  <link name="wheel_link_rear_right">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.000474688" ixy="0" ixz="0" iyy="0.000739375" iyz="0" izz="0.000474688"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.065" length="0.06"/></geometry></collision>
  </link>
  <joint name="wheel_rear_right" type="continuous">
    <parent link="steer_bracket_rear_right"/>
    <child link="wheel_link_rear_right"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" velocity="20"/>
  </joint>
</robot>
