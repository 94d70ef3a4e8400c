<?xml version="1.0"?>
<!--
  The MC-PILCO cart-pole as a URDF, the same physical system as the analytic ODE
  plant (CartPoleOde with its defaults):
    cart  0.5 kg on a rail along x, viscous friction 0.1 N·s/m, force input ±10 N;
    pole  uniform rod, 0.5 kg, 0.5 m, hinged at the cart, frictionless.
  Planar in the x–z plane, z up, gravity along −z (how UrdfPlant reads it).

  Joint coordinates equal the ODE's state: `cart` is p (m), and `pole` is θ (rad)
  with θ = 0 hanging straight down and positive θ swinging the tip toward +x; that
  is a right-hand rotation about −y, hence axis "0 -1 0".

  Every attribute is written out (all six inertia terms, velocity in <limit>) so
  that the file parses the same under URDF 1.0 and 1.2 rules.
-->
<robot name="cartpole">
  <!-- The root link: welded to the world, carries no mass. -->
  <link name="world"/>

  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <!-- A 0.3 × 0.2 × 0.15 m box; the cart never turns, so only its mass matters. -->
      <inertia ixx="0.0026041666666666665" ixy="0" ixz="0"
               iyy="0.0046875" iyz="0" izz="0.005416666666666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.3 0.2 0.15"/></geometry>
    </visual>
  </link>

  <link name="pole">
    <inertial>
      <!-- Centre of mass halfway down the rod when θ = 0. -->
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <mass value="0.5"/>
      <!-- Thin uniform rod along z: m l² / 12 = 0.5 · 0.25 / 12 about x and y. -->
      <inertia ixx="0.010416666666666666" ixy="0" ixz="0"
               iyy="0.010416666666666666" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.5"/></geometry>
    </visual>
  </link>

  <!-- The free end of the pole: no mass, only a name for its position (tip costs and
       tip conditions refer to it). -->
  <link name="tip"/>

  <joint name="cart" type="prismatic">
    <parent link="world"/>
    <child link="cart"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <!-- The rail is long enough that the limits never engage in an experiment. -->
    <limit lower="-100" upper="100" effort="10" velocity="100"/>
    <!-- Viscous cart friction b = 0.1 N·s/m. -->
    <dynamics damping="0.1" friction="0"/>
  </joint>

  <joint name="pole" type="continuous">
    <parent link="cart"/>
    <child link="pole"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <joint name="tip" type="fixed">
    <parent link="pole"/>
    <child link="tip"/>
    <origin xyz="0 0 -0.5" rpy="0 0 0"/>
  </joint>
</robot>
