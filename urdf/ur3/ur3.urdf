<?xml version="1.0"?>
<!-- UR3 (CB-series) with primitive collision geometry, built on Universal Robots' published
     DH parameters (d1 0.1519, a2 -0.24365, a3 -0.21325, d4 0.11235, d5 0.08535, d6 0.0819 m;
     alpha = pi/2, 0, 0, pi/2, -pi/2, 0). Each link frame is the standard-DH frame i-1 turned
     by theta_i, so tool0 equals the DH end frame 6 exactly (tested against twin.kinematics).
     Limits: +-2 pi position; 180 deg/s base, shoulder, elbow; 360 deg/s wrists; efforts
     56/56/28/12/12/12 N m (UR3 technical specification). Masses are approximate. -->
<robot name="ur3">
  <material name="ur_grey"><color rgba="0.70 0.70 0.72 1"/></material>
  <link name="base_link">
    <inertial><origin xyz="0 0 0.025"/><mass value="2.0"/>
      <inertia ixx="0.0016" ixy="0" ixz="0" iyy="0.0016" iyz="0" izz="0.0016"/></inertial>
    <visual><origin xyz="0 0 0.025" rpy="0 0 0"/><geometry><cylinder radius="0.064" length="0.05"/></geometry>
      <material name="ur_grey"/></visual>
    <collision><origin xyz="0 0 0.025" rpy="0 0 0"/><geometry><cylinder radius="0.064" length="0.05"/></geometry>
    </collision>
  </link>
  <link name="shoulder_link">
    <inertial><origin xyz="0 0 0.1"/><mass value="2.0"/>
      <inertia ixx="0.0016" ixy="0" ixz="0" iyy="0.0016" iyz="0" izz="0.0016"/></inertial>
    <visual><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.10"/></geometry>
      <material name="ur_grey"/></visual>
    <collision><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.10"/></geometry>
    </collision>
  </link>
  <link name="upper_arm_link">
    <inertial><origin xyz="-0.121825 0 0"/><mass value="3.42"/>
      <inertia ixx="0.002736" ixy="0" ixz="0" iyy="0.002736" iyz="0" izz="0.002736"/></inertial>
    <visual><origin xyz="-0.121825 0 0" rpy="0 1.57079632679 0"/><geometry><cylinder radius="0.04" length="0.24365"/></geometry>
      <material name="ur_grey"/></visual>
    <collision><origin xyz="-0.121825 0 0" rpy="0 1.57079632679 0"/><geometry><cylinder radius="0.04" length="0.24365"/></geometry>
    </collision>
  </link>
  <link name="forearm_link">
    <inertial><origin xyz="-0.106625 0 0"/><mass value="1.26"/>
      <inertia ixx="0.001008" ixy="0" ixz="0" iyy="0.001008" iyz="0" izz="0.001008"/></inertial>
    <visual><origin xyz="-0.106625 0 0" rpy="0 1.57079632679 0"/><geometry><cylinder radius="0.032" length="0.21325"/></geometry>
      <material name="ur_grey"/></visual>
    <collision><origin xyz="-0.106625 0 0" rpy="0 1.57079632679 0"/><geometry><cylinder radius="0.032" length="0.21325"/></geometry>
    </collision>
  </link>
  <link name="wrist_1_link">
    <inertial><origin xyz="0 0 0.06"/><mass value="0.8"/>
      <inertia ixx="0.00064" ixy="0" ixz="0" iyy="0.00064" iyz="0" izz="0.00064"/></inertial>
    <visual><origin xyz="0 0 0.06" rpy="0 0 0"/><geometry><cylinder radius="0.032" length="0.09"/></geometry>
      <material name="ur_grey"/></visual>
    <collision><origin xyz="0 0 0.06" rpy="0 0 0"/><geometry><cylinder radius="0.032" length="0.09"/></geometry>
    </collision>
  </link>
  <link name="wrist_2_link">
    <inertial><origin xyz="0 0 0.045"/><mass value="0.8"/>
      <inertia ixx="0.00064" ixy="0" ixz="0" iyy="0.00064" iyz="0" izz="0.00064"/></inertial>
    <visual><origin xyz="0 0 0.045" rpy="0 0 0"/><geometry><cylinder radius="0.032" length="0.08"/></geometry>
      <material name="ur_grey"/></visual>
    <collision><origin xyz="0 0 0.045" rpy="0 0 0"/><geometry><cylinder radius="0.032" length="0.08"/></geometry>
    </collision>
  </link>
  <link name="wrist_3_link">
    <inertial><origin xyz="0 0 0.06"/><mass value="0.35"/>
      <inertia ixx="0.00028" ixy="0" ixz="0" iyy="0.00028" iyz="0" izz="0.00028"/></inertial>
    <visual><origin xyz="0 0 0.06" rpy="0 0 0"/><geometry><cylinder radius="0.032" length="0.04"/></geometry>
      <material name="ur_grey"/></visual>
    <collision><origin xyz="0 0 0.06" rpy="0 0 0"/><geometry><cylinder radius="0.032" length="0.04"/></geometry>
    </collision>
  </link>
  <link name="tool0">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" velocity="3.14159265359" effort="56.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0 0.1519" rpy="1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" velocity="3.14159265359" effort="56.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="-0.24365 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" velocity="3.14159265359" effort="28.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="-0.21325 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" velocity="6.28318530718" effort="12.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 0 0.11235" rpy="1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" velocity="6.28318530718" effort="12.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0 0.08535" rpy="-1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" velocity="6.28318530718" effort="12.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link"/><child link="tool0"/>
    <origin xyz="0 0 0.0819" rpy="0 0 0"/>
  </joint>
</robot>
