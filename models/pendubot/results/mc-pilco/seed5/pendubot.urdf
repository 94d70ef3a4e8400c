<?xml version="1.0"?>
<!--
  The pendubot of PILCO's scenario: two uniform rods in series, hinged at a fixed
  shoulder; the shoulder is driven (torque ±3.5 N·m), the elbow is passive.
    upper  0.5 kg, 0.5 m, frictionless
    lower  0.5 kg, 0.5 m, frictionless
  Planar in the x–z plane, z up, gravity along −z (how UrdfPlant reads it).

  Conventions, shared by other URDFs of this robot so that they drop in:
  - the root link is `world`;
  - joints `shoulder` (world → upper, actuated) and `elbow` (upper → lower,
    passive), both continuous with axis "0 -1 0" (positive angles swing the links
    toward +x), joint frames at the joints;
  - all angles zero with both links hanging straight down (centres of mass along −z);
  - the elbow angle is relative to the upper link: the lower link's absolute angle
    is shoulder + elbow;
  - a massless link `tip` on a fixed joint at the lower link's free end names the
    point that tip costs and tip conditions refer to.
-->
<robot name="pendubot">
  <link name="world"/>

  <link name="upper">
    <inertial>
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

  <link name="lower">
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

  <!-- The free end of the lower link: no mass, only a name for its position. -->
  <link name="tip"/>

  <joint name="shoulder" type="continuous">
    <parent link="world"/>
    <child link="upper"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="3.5" velocity="100"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <joint name="elbow" type="continuous">
    <parent link="upper"/>
    <child link="lower"/>
    <origin xyz="0 0 -0.5" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <joint name="tip" type="fixed">
    <parent link="lower"/>
    <child link="tip"/>
    <origin xyz="0 0 -0.5" rpy="0 0 0"/>
  </joint>
</robot>
