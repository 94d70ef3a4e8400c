<?xml version="1.0"?>
<!--
  A cart with two poles in series (double inverted pendulum on a cart), with the
  parameters of PILCO's cart-double-pendulum scenario:
    cart   0.5 kg on a rail along x, viscous friction 0.1 N·s/m, force input ±20 N;
    pole1  uniform rod, 0.5 kg, 0.6 m, hinged at the cart;
    pole2  uniform rod, 0.5 kg, 0.6 m, hinged at pole1's free end;
    tip    a massless link at pole2's free end: the point a tip cost refers to.
  Hinges are frictionless. Planar in the x–z plane, z up, gravity along −z.

  Coordinates as in ../cartpole/cartpole.urdf: `cart` is the cart position (m);
  `pole1` is pole1's angle from hanging down and `pole2` the angle of pole2
  relative to pole1 (rad), positive swinging toward +x (axis "0 -1 0").
  Both poles hang straight down at zero; the joint frames are at the joints.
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
      <origin xyz="0 0 -0.3" rpy="0 0 0"/>
      <mass value="0.5"/>
      <!-- Thin uniform rod along z: m l² / 12 = 0.5 · 0.36 / 12 about x and y. -->
      <inertia ixx="0.015" ixy="0" ixz="0"
               iyy="0.015" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.3" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.6"/></geometry>
    </visual>
  </link>

  <link name="pole2">
    <inertial>
      <origin xyz="0 0 -0.3" rpy="0 0 0"/>
      <mass value="0.5"/>
      <!-- Thin uniform rod along z: m l² / 12 = 0.5 · 0.36 / 12 about x and y. -->
      <inertia ixx="0.015" ixy="0" ixz="0"
               iyy="0.015" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.3" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.6"/></geometry>
    </visual>
  </link>

  <!-- The free end of pole2: no mass, only a name for its position. -->
  <link name="tip"/>

  <joint name="cart" type="prismatic">
    <parent link="world"/>
    <child link="cart"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-100" upper="100" effort="20" velocity="100"/>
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
    <!-- The free end of pole1. -->
    <origin xyz="0 0 -0.6" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <joint name="tip" type="fixed">
    <parent link="pole2"/>
    <child link="tip"/>
    <origin xyz="0 0 -0.6" rpy="0 0 0"/>
  </joint>
</robot>
