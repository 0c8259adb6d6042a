<?xml version="1.0"?>
<!-- da3c_opt mobile manipulator: holonomic base (prismatic x, prismatic y, revolute yaw)
     carrying a 6-DOF arm with UR5 link lengths, masses and torque limits (150 x3, 28 x3 N m).
     Inertias: uniform cylinders / box. Base joints: 400 N, 400 N, 200 N m. -->
<robot name="mobile_manipulator">
  <link name="world_anchor">

  </link>
  <link name="base_x_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/>
    </inertial>
  </link>
  <link name="base_y_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/>
    </inertial>
  </link>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="40.0"/>
      <inertia ixx="1.13333" ixy="0" ixz="0" iyy="1.5" iyz="0" izz="2.03333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><box size="0.6 0.5 0.3"/></geometry>
      <material name="c636"><color rgba="0.2 0.3 0.6 1"/></material>
    </visual>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <mass value="3.7"/>
      <inertia ixx="0.00577231" ixy="0" ixz="0" iyy="0.00577231" iyz="0" izz="0.00666"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.089"/></geometry>
      <material name="c635"><color rgba="0.8 0.8 0.8 1"/></material>
    </visual>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <mass value="8.393"/>
      <inertia ixx="0.131578" ixy="0" ixz="0" iyy="0.131578" iyz="0" izz="0.0104913"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.425"/></geometry>
      <material name="c635"><color rgba="0.8 0.8 0.8 1"/></material>
    </visual>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="0 0 0.196" rpy="0 0 0"/>
      <mass value="2.275"/>
      <inertia ixx="0.0300421" ixy="0" ixz="0" iyy="0.0300421" iyz="0" izz="0.00182"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.196" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.392"/></geometry>
      <material name="c635"><color rgba="0.8 0.8 0.8 1"/></material>
    </visual>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 0.0545 0" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.00169451" ixy="0" ixz="0" iyy="0.0009752" iyz="0" izz="0.00169451"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0545 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.04" length="0.109"/></geometry>
      <material name="c635"><color rgba="0.8 0.8 0.8 1"/></material>
    </visual>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0 0.0475" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.00140439" ixy="0" ixz="0" iyy="0.00140439" iyz="0" izz="0.0009752"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.095"/></geometry>
      <material name="c635"><color rgba="0.8 0.8 0.8 1"/></material>
    </visual>
  </link>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0.041 0" rpy="0 0 0"/>
      <mass value="0.1879"/>
      <inertia ixx="0.000162831" ixy="0" ixz="0" iyy="0.000115089" iyz="0" izz="0.000162831"/>
    </inertial>
    <visual>
      <origin xyz="0 0.041 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.035" length="0.082"/></geometry>
      <material name="c635"><color rgba="0.8 0.8 0.8 1"/></material>
    </visual>
  </link>
  <link name="tool0">

  </link>
  <joint name="base_x" type="prismatic">
    <parent link="world_anchor"/>
    <child link="base_x_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="400" velocity="1.0" lower="-10" upper="10"/>
  </joint>
  <joint name="base_y" type="prismatic">
    <parent link="base_x_link"/>
    <child link="base_y_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="400" velocity="1.0" lower="-10" upper="10"/>
  </joint>
  <joint name="base_yaw" type="revolute">
    <parent link="base_y_link"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="200" velocity="1.0" lower="-6.283" upper="6.283"/>
  </joint>
  <joint name="shoulder_pan" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0.15 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="150" velocity="3.15" lower="-6.283" upper="6.283"/>
  </joint>
  <joint name="shoulder_lift" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.089" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="150" velocity="3.15" lower="-6.283" upper="6.283"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 0 0.425" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="150" velocity="3.15" lower="-3.1416" upper="3.1416"/>
  </joint>
  <joint name="wrist_1" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="0 0 0.392" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="28" velocity="3.2" lower="-6.283" upper="6.283"/>
  </joint>
  <joint name="wrist_2" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0.109 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="28" velocity="3.2" lower="-6.283" upper="6.283"/>
  </joint>
  <joint name="wrist_3" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.095" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="28" velocity="3.2" lower="-6.283" upper="6.283"/>
  </joint>
  <joint name="tool0_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0.082 0" rpy="0 0 0"/>
  </joint>
</robot>
