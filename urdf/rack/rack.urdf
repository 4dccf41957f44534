<?xml version="1.0"?>
<!-- A tool rack: a pedestal whose top face (z = 0, table height) the T-tool stands on when
     parked. Frame at the centre of the top face. Grey, unsaturated. -->
<robot name="rack">
  <material name="rack_grey"><color rgba="0.55 0.55 0.55 1"/></material>
  <link name="pedestal">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual><origin xyz="0 0 -0.05"/><geometry><box size="0.06 0.14 0.10"/></geometry>
      <material name="rack_grey"/></visual>
    <collision><origin xyz="0 0 -0.05"/><geometry><box size="0.06 0.14 0.10"/></geometry>
    </collision>
  </link>
</robot>
