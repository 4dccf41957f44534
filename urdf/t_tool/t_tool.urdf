<?xml version="1.0"?>
<!-- The T-tool. Frame "tooltip": origin at the centre of the crossbar's bottom face, x the
     direction of travel, y along the 0.10 m crossbar, z up the handle. Crossbar 12 mm thick
     (x), 25 mm high; handle 16 mm diameter, 150 mm; grip plate on top, whose top face at
     z = 0.185 m mates with the UR3 flange (flange z axis = -tooltip z). Dark grey,
     unsaturated. -->
<robot name="t_tool">
  <material name="tool_grey"><color rgba="0.25 0.25 0.25 1"/></material>
  <link name="tooltip">
    <contact><lateral_friction value="0.3"/></contact>
    <inertial><origin xyz="0 0 0.07"/><mass value="0.25"/>
      <inertia ixx="6.0e-4" ixy="0" ixz="0" iyy="6.0e-4" iyz="0" izz="2.0e-4"/></inertial>
    <visual><origin xyz="0 0 0.0125"/><geometry><box size="0.012 0.10 0.025"/></geometry>
      <material name="tool_grey"/></visual>
    <collision><origin xyz="0 0 0.0125"/><geometry><box size="0.012 0.10 0.025"/></geometry>
    </collision>
    <visual><origin xyz="0 0 0.10"/><geometry><cylinder radius="0.008" length="0.15"/></geometry>
      <material name="tool_grey"/></visual>
    <collision><origin xyz="0 0 0.10"/><geometry><cylinder radius="0.008" length="0.15"/>
    </geometry></collision>
    <visual><origin xyz="0 0 0.18"/><geometry><cylinder radius="0.02" length="0.01"/></geometry>
      <material name="tool_grey"/></visual>
    <collision><origin xyz="0 0 0.18"/><geometry><cylinder radius="0.02" length="0.01"/>
    </geometry></collision>
  </link>
</robot>
