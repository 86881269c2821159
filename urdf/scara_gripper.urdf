<?xml version="1.0"?>
<!--
  The reference robot of grasp_ik_ros: the paper's Sec. V example made concrete
  (see docs/reference-robot.md). A planar SCARA arm (shoulder, elbow, wrist about z)
  carrying a 3-finger gripper: three prismatic fingers and one abduction joint that
  turns finger_2 and finger_3 in opposite directions (finger_3_abduction mimics
  abduction with multiplier -1). REP 103: metres, radians, z up; everything lies in
  the x-y plane of base_link. Palm frame: x = approach direction, y = left.
  This file is the source of truth for the solver's model (grasp_ik_ros.robot).
-->
<robot name="scara_gripper">
  <material name="arm"><color rgba="0.55 0.6 0.7 1"/></material>
  <material name="palm"><color rgba="0.3 0.3 0.35 1"/></material>
  <material name="finger"><color rgba="0.85 0.55 0.2 1"/></material>

  <link name="base_link">
    <visual><geometry><cylinder radius="0.04" length="0.02"/></geometry><material name="arm"/></visual>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="50" velocity="2.0"/>
  </joint>
  <link name="link_1">
    <visual><origin xyz="0.15 0 0"/><geometry><box size="0.30 0.03 0.02"/></geometry><material name="arm"/></visual>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="30" velocity="2.0"/>
  </joint>
  <link name="link_2">
    <visual><origin xyz="0.125 0 0"/><geometry><box size="0.25 0.025 0.02"/></geometry><material name="arm"/></visual>
  </link>

  <joint name="wrist" type="revolute">
    <parent link="link_2"/>
    <child link="wrist_link"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="10" velocity="3.0"/>
  </joint>
  <link name="wrist_link">
    <visual><origin xyz="0.03 0 0"/><geometry><box size="0.06 0.02 0.02"/></geometry><material name="arm"/></visual>
  </link>

  <joint name="palm_mount" type="fixed">
    <parent link="wrist_link"/>
    <child link="palm"/>
    <origin xyz="0.06 0 0" rpy="0 0 0"/>
  </joint>
  <!-- The palm plate is the segment x = 0, y in [-0.07, 0.07] of this frame. -->
  <link name="palm">
    <visual><geometry><box size="0.01 0.14 0.02"/></geometry><material name="palm"/></visual>
  </link>

  <!-- finger_1 (thumb): fixed base at (0.08, -0.06), closes along +y of the palm. -->
  <joint name="finger_1_mount" type="fixed">
    <parent link="palm"/>
    <child link="finger_1_base"/>
    <origin xyz="0.08 -0.06 0" rpy="0 0 1.5707963267948966"/>
  </joint>
  <link name="finger_1_base"/>
  <joint name="finger_1_slide" type="prismatic">
    <parent link="finger_1_base"/>
    <child link="finger_1_tip"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.11" effort="20" velocity="0.1"/>
  </joint>
  <link name="finger_1_tip">
    <visual><geometry><sphere radius="0.006"/></geometry><material name="finger"/></visual>
  </link>

  <!-- finger_2: base at (0.06, 0.06), closes along -pi/2 + abduction (tilts toward finger_3). -->
  <joint name="abduction" type="revolute">
    <parent link="palm"/>
    <child link="finger_2_base"/>
    <origin xyz="0.06 0.06 0" rpy="0 0 -1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.5" effort="5" velocity="1.0"/>
  </joint>
  <link name="finger_2_base"/>
  <joint name="finger_2_slide" type="prismatic">
    <parent link="finger_2_base"/>
    <child link="finger_2_tip"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.11" effort="20" velocity="0.1"/>
  </joint>
  <link name="finger_2_tip">
    <visual><geometry><sphere radius="0.006"/></geometry><material name="finger"/></visual>
  </link>

  <!-- finger_3: base at (0.10, 0.06), closes along -pi/2 - abduction (coupled, tilts toward finger_2). -->
  <joint name="finger_3_abduction" type="revolute">
    <parent link="palm"/>
    <child link="finger_3_base"/>
    <origin xyz="0.10 0.06 0" rpy="0 0 -1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0" effort="5" velocity="1.0"/>
    <mimic joint="abduction" multiplier="-1" offset="0"/>
  </joint>
  <link name="finger_3_base"/>
  <joint name="finger_3_slide" type="prismatic">
    <parent link="finger_3_base"/>
    <child link="finger_3_tip"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.11" effort="20" velocity="0.1"/>
  </joint>
  <link name="finger_3_tip">
    <visual><geometry><sphere radius="0.006"/></geometry><material name="finger"/></visual>
  </link>
</robot>
