<?xml version="1.0"?>
<!--
  A variant of models/pendubot/pendubot.urdf: upper link 20 % lighter and 10 % longer, lower link 20 % heavier and 10 % shorter.
  The same joints, links and conventions: the same configs run on it (ebpilco run CONFIG with the plant option).
    upper  0.4 kg, 0.55 m, frictionless
    lower  0.6 kg, 0.45 m, frictionless
  Inertias: thin uniform rods, m l² / 12 about x and y.
-->
<robot name="pendubot-heavy-lower">
  <link name="world"/>

  <link name="upper">
    <inertial>
      <origin xyz="0 0 -0.275" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.010083333333333335" ixy="0" ixz="0"
               iyy="0.010083333333333335" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.55"/></geometry>
    </visual>
  </link>

  <link name="lower">
    <inertial>
      <origin xyz="0 0 -0.225" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.010125" ixy="0" ixz="0"
               iyy="0.010125" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.45"/></geometry>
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
    <origin xyz="0 0 -0.55" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <joint name="tip" type="fixed">
    <parent link="lower"/>
    <child link="tip"/>
    <origin xyz="0 0 -0.45" rpy="0 0 0"/>
  </joint>
</robot>
