<?xml version="1.0"?>
<!--
  A cart with two poles in series (double inverted pendulum on a cart).
    cart   0.5 kg on a rail along x, viscous friction 0.1 N·s/m, force input ±10 N;
    pole1  uniform rod, 0.5 kg, 0.5 m, hinged at the cart;
    pole2  uniform rod, 0.5 kg, 0.5 m, hinged at the lower end of pole1.
  Hinges are frictionless. Planar in the x–z plane, z up, gravity along −z.

  Coordinates as in ../cartpole/cartpole.urdf: `cart` is the cart position (m);
  `pole1` is pole1's angle from hanging down and `pole2` the angle of pole2
  relative to pole1 (rad), positive swinging toward +x (axis "0 -1 0").
  Both poles hang straight down at zero.
-->
<robot name="double_cartpole">
  <link name="world"/>

  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0026041666666666665" ixy="0" ixz="0"
               iyy="0.0046875" iyz="0" izz="0.005416666666666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.3 0.2 0.15"/></geometry>
    </visual>
  </link>

  <link name="pole1">
    <inertial>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.010416666666666666" ixy="0" ixz="0"
               iyy="0.010416666666666666" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.5"/></geometry>
    </visual>
  </link>

  <link name="pole2">
    <inertial>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.010416666666666666" ixy="0" ixz="0"
               iyy="0.010416666666666666" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.5"/></geometry>
    </visual>
  </link>

  <joint name="cart" type="prismatic">
    <parent link="world"/>
    <child link="cart"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-100" upper="100" effort="10" velocity="100"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>

  <joint name="pole1" type="continuous">
    <parent link="cart"/>
    <child link="pole1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <joint name="pole2" type="continuous">
    <parent link="pole1"/>
    <child link="pole2"/>
    <!-- The lower end of pole1. -->
    <origin xyz="0 0 -0.5" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>
</robot>
