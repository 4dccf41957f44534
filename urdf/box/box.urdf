<?xml version="1.0"?>
<!-- The open box beyond the gate: footprint x in [0.20, 0.36], y in [-0.12, 0.12], floor top
     6 cm below the table top; 5 mm side and back walls from under the floor up to z = +0.01
     (1 cm above the table top); the table's own side face closes the front. Table frame. -->
<robot name="box">
  <material name="box_grey"><color rgba="0.45 0.45 0.45 1"/></material>
  <link name="floor">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual><origin xyz="0.28 0 -0.065"/><geometry><box size="0.16 0.24 0.01"/></geometry>
      <material name="box_grey"/></visual>
    <collision><origin xyz="0.28 0 -0.065"/><geometry><box size="0.16 0.24 0.01"/></geometry>
    </collision>
  </link>
  <link name="left_side">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual><origin xyz="0.2825 0.1225 -0.03"/><geometry><box size="0.165 0.005 0.08"/>
    </geometry><material name="box_grey"/></visual>
    <collision><origin xyz="0.2825 0.1225 -0.03"/><geometry><box size="0.165 0.005 0.08"/>
    </geometry></collision>
  </link>
  <link name="right_side">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual><origin xyz="0.2825 -0.1225 -0.03"/><geometry><box size="0.165 0.005 0.08"/>
    </geometry><material name="box_grey"/></visual>
    <collision><origin xyz="0.2825 -0.1225 -0.03"/><geometry><box size="0.165 0.005 0.08"/>
    </geometry></collision>
  </link>
  <link name="back">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual><origin xyz="0.3625 0 -0.03"/><geometry><box size="0.005 0.25 0.08"/></geometry>
      <material name="box_grey"/></visual>
    <collision><origin xyz="0.3625 0 -0.03"/><geometry><box size="0.005 0.25 0.08"/>
    </geometry></collision>
  </link>
  <joint name="floor_left" type="fixed"><parent link="floor"/><child link="left_side"/></joint>
  <joint name="floor_right" type="fixed"><parent link="floor"/><child link="right_side"/></joint>
  <joint name="floor_back" type="fixed"><parent link="floor"/><child link="back"/></joint>
</robot>
