<?xml version="1.0"?>
<!-- The gate: two walls on the table's far edge x = 0.20 (centre line), 1 cm thick, 4 cm
     high, from y = +-0.075 to +-0.28, leaving a 0.15 m opening centred at y = 0.
     Table frame. -->
<robot name="gate">
  <material name="wall_grey"><color rgba="0.80 0.80 0.80 1"/></material>
  <link name="left_wall">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual><origin xyz="0.20 0.1775 0.02"/><geometry><box size="0.01 0.205 0.04"/></geometry>
      <material name="wall_grey"/></visual>
    <collision><origin xyz="0.20 0.1775 0.02"/><geometry><box size="0.01 0.205 0.04"/>
    </geometry></collision>
  </link>
  <link name="right_wall">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual><origin xyz="0.20 -0.1775 0.02"/><geometry><box size="0.01 0.205 0.04"/>
    </geometry><material name="wall_grey"/></visual>
    <collision><origin xyz="0.20 -0.1775 0.02"/><geometry><box size="0.01 0.205 0.04"/>
    </geometry></collision>
  </link>
  <joint name="left_to_right" type="fixed"><parent link="left_wall"/><child link="right_wall"/>
  </joint>
</robot>
