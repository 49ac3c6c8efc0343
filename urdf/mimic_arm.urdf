<?xml version="1.0"?>
<!--
  mimic_arm: urdf/three_link.urdf (planar 3-link arm, point masses of 1 kg at the tips of
  0.6 m links, revolute joints about -y with relative angles, vertical x-z plane, gravity
  along -z) with joint2 a MIMIC of joint1: q2 = 0.5 q1 + 0.2 (rad).
  joint2 is not controlled: the arm has two controlled joints, joint1 and joint3 (nv = 2),
  and link 2 moves with joint1. With q_full = (q1, 0.5 q1 + 0.2, q3) and the mimic Jacobian
  G = [[1, 0], [0.5, 0], [0, 1]] (q_full' = G q'), M0(q) = G^T M_full(q_full) G and
  h0(q, q') = G^T h_full(q_full, G q'); tests/test_mimic.py checks both against the closed form.
-->
<robot name="mimic_arm">
  <link name="base_link">
    <visual>
      <geometry>
        <box size="0.12 0.12 0.12"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <material name="base_grey"/>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.6 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.0"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.03" length="0.6"/>
      </geometry>
      <origin xyz="0.3 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="link_blue"/>
    </visual>
    <visual>
      <geometry>
        <sphere radius="0.075"/>
      </geometry>
      <origin xyz="0.6 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <material name="mass_orange"/>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.6 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.0"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.03" length="0.6"/>
      </geometry>
      <origin xyz="0.3 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="link_blue"/>
    </visual>
    <visual>
      <geometry>
        <sphere radius="0.075"/>
      </geometry>
      <origin xyz="0.6 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <material name="mass_orange"/>
    </visual>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.6 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.0"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.03" length="0.6"/>
      </geometry>
      <origin xyz="0.3 0.0 0.0" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="link_blue"/>
    </visual>
    <visual>
      <geometry>
        <sphere radius="0.075"/>
      </geometry>
      <origin xyz="0.6 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <material name="mass_orange"/>
    </visual>
  </link>
  <link name="tool"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="1000.0" velocity="100.0" lower="-6.283185307179586" upper="6.283185307179586"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.6 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="1000.0" velocity="100.0" lower="-6.283185307179586" upper="6.283185307179586"/>
    <mimic joint="joint1" multiplier="0.5" offset="0.2"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.6 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="1000.0" velocity="100.0" lower="-6.283185307179586" upper="6.283185307179586"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.6 0.0 0.0" rpy="0.0 0.0 0.0"/>
  </joint>
  <material name="base_grey">
    <color rgba="0.4 0.4 0.4 1.0"/>
  </material>
  <material name="link_blue">
    <color rgba="0.2 0.4 0.8 1.0"/>
  </material>
  <material name="mass_orange">
    <color rgba="0.9 0.5 0.1 1.0"/>
  </material>
</robot>
