<?xml version="1.0"?>
<!-- A candy as a short cylinder (disc): 13 mm diameter, 6 mm thick, ~1.0 g. About 2x the
     contact cost of the sphere (NOTES.md); selectable with PhysicsSettings.particle_shape. -->
<robot name="disc">
  <link name="candy">
    <contact><lateral_friction value="0.4"/><rolling_friction value="0.0002"/>
      <spinning_friction value="0.0002"/><restitution value="0.05"/></contact>
    <inertial><mass value="0.0010"/>
      <inertia ixx="1.356e-8" ixy="0" ixz="0" iyy="1.356e-8" iyz="0" izz="2.113e-8"/></inertial>
    <visual><geometry><cylinder radius="0.0065" length="0.006"/></geometry>
      <material name="red"><color rgba="0.9 0.1 0.1 1"/></material></visual>
    <collision><geometry><cylinder radius="0.0065" length="0.006"/></geometry></collision>
  </link>
</robot>
