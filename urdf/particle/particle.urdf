<?xml version="1.0"?>
<!-- A candy as a sphere: 13 mm diameter, 1.5 g (sugar candy, ~1300 kg/m^3). Rolling and
     spinning friction (set by twin.physics.PhysicsSettings at load time) stop it rolling like
     a marble. Frame at the centre. Colour is set per particle by the cell. -->
<robot name="particle">
  <link name="candy">
    <contact><lateral_friction value="0.4"/><rolling_friction value="0.0002"/>
      <spinning_friction value="0.0002"/><restitution value="0.05"/></contact>
    <inertial><mass value="0.0015"/>
      <inertia ixx="2.535e-8" ixy="0" ixz="0" iyy="2.535e-8" iyz="0" izz="2.535e-8"/></inertial>
    <visual><geometry><sphere radius="0.0065"/></geometry>
      <material name="red"><color rgba="0.9 0.1 0.1 1"/></material></visual>
    <collision><geometry><sphere radius="0.0065"/></geometry></collision>
  </link>
</robot>
