<?xml version="1.0"?>
<!-- Work table of the Sheepdog cell (planner.workspace.default_workspace()).
     Frame: the table frame (origin on the top surface, z up). Top z = 0,
     x in [-0.36, 0.20], y in [-0.28, 0.28], 8 cm thick; a floor 10 cm below catches
     particles that leave the table. Grey, unsaturated, so colour segmentation ignores it. -->
<robot name="table">
  <material name="table_grey"><color rgba="0.62 0.62 0.62 1"/></material>
  <material name="floor_grey"><color rgba="0.30 0.30 0.30 1"/></material>
  <link name="top">
    <inertial><origin xyz="-0.08 0 -0.04"/><mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
    <visual><origin xyz="-0.08 0 -0.04"/><geometry><box size="0.56 0.56 0.08"/></geometry>
      <material name="table_grey"/></visual>
    <collision><origin xyz="-0.08 0 -0.04"/><geometry><box size="0.56 0.56 0.08"/></geometry>
    </collision>
  </link>
  <link name="floor">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual><origin xyz="0 0 -0.105"/><geometry><box size="2.0 2.0 0.01"/></geometry>
      <material name="floor_grey"/></visual>
    <collision><origin xyz="0 0 -0.105"/><geometry><box size="2.0 2.0 0.01"/></geometry>
    </collision>
  </link>
  <joint name="top_to_floor" type="fixed"><parent link="top"/><child link="floor"/></joint>
</robot>
