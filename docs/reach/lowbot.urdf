<?xml version="1.0"?>
<!-- A low delivery platform for `nerfoot experiment reach` (docs/reach.md): 0.18 m tall,
     0.64 m x 0.44 m deck, four wheels inside the deck's outline, a rounded front bumper. -->
<robot name="lowbot">
  <link name="base">
    <visual>
      <origin xyz="0 0 0.11"/>
      <geometry><box size="0.64 0.44 0.14"/></geometry>
      <material name="teal"><color rgba="0.1 0.55 0.55 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.11"/>
      <geometry><box size="0.64 0.44 0.14"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.32 0 0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.12" length="0.08"/></geometry>
      <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.32 0 0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.12" length="0.08"/></geometry>
    </collision>
  </link>
  <link name="wheel_fl">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.05" length="0.04"/></geometry></visual>
    <collision><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.05" length="0.04"/></geometry></collision>
  </link>
  <link name="wheel_fr">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.05" length="0.04"/></geometry></visual>
    <collision><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.05" length="0.04"/></geometry></collision>
  </link>
  <link name="wheel_rl">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.05" length="0.04"/></geometry></visual>
    <collision><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.05" length="0.04"/></geometry></collision>
  </link>
  <link name="wheel_rr">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.05" length="0.04"/></geometry></visual>
    <collision><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.05" length="0.04"/></geometry></collision>
  </link>
  <joint name="front_left_wheel" type="continuous">
    <parent link="base"/><child link="wheel_fl"/><origin xyz="0.22 0.18 0.05"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="front_right_wheel" type="continuous">
    <parent link="base"/><child link="wheel_fr"/><origin xyz="0.22 -0.18 0.05"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="rear_left_wheel" type="continuous">
    <parent link="base"/><child link="wheel_rl"/><origin xyz="-0.22 0.18 0.05"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="rear_right_wheel" type="continuous">
    <parent link="base"/><child link="wheel_rr"/><origin xyz="-0.22 -0.18 0.05"/><axis xyz="0 1 0"/>
  </joint>
</robot>
