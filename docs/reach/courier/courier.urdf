<?xml version="1.0"?>
<!-- A courier robot for issue 31's held-out measurement (docs/reach.md): never used to
     choose any rule or threshold. Unlike the Husky: a tall textured body on wheels tucked
     under it, a thin mast with a sensor head (1.14 m), a sensor bracket overhanging the
     front at 0.35 m, a rear bumper low down, and casters. Collision shapes equal the
     visual shapes, so the judge is the robot a camera sees. -->
<robot name="courier">
  <material name="decals"><color rgba="1 1 1 1"/><texture filename="decals.png"/></material>
  <material name="graphite"><color rgba="0.15 0.15 0.17 1"/></material>
  <material name="orange"><color rgba="0.95 0.45 0.1 1"/></material>
  <link name="base">
    <visual><origin xyz="0 0 0.29"/><geometry><box size="0.56 0.44 0.42"/></geometry><material name="decals"/></visual>
    <collision><origin xyz="0 0 0.29"/><geometry><box size="0.56 0.44 0.42"/></geometry></collision>
    <visual><origin xyz="-0.15 0 0.8"/><geometry><cylinder radius="0.04" length="0.6"/></geometry><material name="graphite"/></visual>
    <collision><origin xyz="-0.15 0 0.8"/><geometry><cylinder radius="0.04" length="0.6"/></geometry></collision>
    <visual><origin xyz="-0.12 0 1.1"/><geometry><box size="0.14 0.18 0.08"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="-0.12 0 1.1"/><geometry><box size="0.14 0.18 0.08"/></geometry></collision>
    <visual><origin xyz="0.32 0 0.35"/><geometry><box size="0.10 0.30 0.05"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0.32 0 0.35"/><geometry><box size="0.10 0.30 0.05"/></geometry></collision>
    <visual><origin xyz="-0.30 0 0.09"/><geometry><box size="0.04 0.40 0.07"/></geometry><material name="graphite"/></visual>
    <collision><origin xyz="-0.30 0 0.09"/><geometry><box size="0.04 0.40 0.07"/></geometry></collision>
  </link>
  <link name="wheel_l">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.08" length="0.05"/></geometry><material name="graphite"/></visual>
    <collision><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.08" length="0.05"/></geometry></collision>
  </link>
  <link name="wheel_r">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.08" length="0.05"/></geometry><material name="graphite"/></visual>
    <collision><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.08" length="0.05"/></geometry></collision>
  </link>
  <link name="caster_f">
    <visual><geometry><sphere radius="0.04"/></geometry><material name="graphite"/></visual>
    <collision><geometry><sphere radius="0.04"/></geometry></collision>
  </link>
  <link name="caster_r">
    <visual><geometry><sphere radius="0.04"/></geometry><material name="graphite"/></visual>
    <collision><geometry><sphere radius="0.04"/></geometry></collision>
  </link>
  <joint name="left_wheel" type="continuous">
    <parent link="base"/><child link="wheel_l"/><origin xyz="0 0.17 0.08"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="right_wheel" type="continuous">
    <parent link="base"/><child link="wheel_r"/><origin xyz="0 -0.17 0.08"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="front_caster" type="fixed">
    <parent link="base"/><child link="caster_f"/><origin xyz="0.2 0 0.04"/>
  </joint>
  <joint name="rear_caster" type="fixed">
    <parent link="base"/><child link="caster_r"/><origin xyz="-0.2 0 0.04"/>
  </joint>
</robot>
