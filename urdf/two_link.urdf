<?xml version="1.0"?>
<!--
  two_link.urdf: the two-link arm of the paper's section 4 (Figure 3),
  m1 = m2 = 1 kg, l1 = l2 = 1 m.

  This is the standard point-mass double pendulum, NOT the model printed in
  the paper's eq. (46). Eq. (46) mixes absolute and relative joint angles
  (M12 = m2 l1 l2 cos(q1 - q2), gravity term (m1 + m2) cos(q2) g in h1, no
  gravity in h2) and describes no physical arm. Here:

  * each link's mass is a POINT mass at the link's tip (inertial origin at the
    tip, zero rotational inertia); the visuals carry no mass;
  * the arm moves in the vertical x-z plane; gravity is Pinocchio's default
    (0, 0, -9.81) m/s^2, which lies in that plane;
  * q = 0 is the arm stretched out horizontally along +x;
  * the angles are relative (q2 is link 2's angle to link 1);
  * the joints rotate about -y, so a positive q raises the arm (+z).

  Closed form (tests/closed_form.py), with c2 = cos q2, s2 = sin q2:
    M11 = (m1 + m2) l1^2 + m2 l2^2 + 2 m2 l1 l2 c2
    M12 = M21 = m2 l2^2 + m2 l1 l2 c2,   M22 = m2 l2^2
    h1 = -m2 l1 l2 s2 (2 dq1 dq2 + dq2^2) + (m1 + m2) g l1 cos q1 + m2 g l2 cos(q1 + q2)
    h2 =  m2 l1 l2 s2 dq1^2 + m2 g l2 cos(q1 + q2)

  Written by hand for readability; it is dynamically identical to
  afcontrol.model.planar.planar_arm_urdf(2) (tests/test_model.py checks it).
-->
<robot name="two_link">
  <material name="base_grey">
    <color rgba="0.4 0.4 0.4 1"/>
  </material>
  <material name="link_blue">
    <color rgba="0.2 0.4 0.8 1"/>
  </material>
  <material name="mass_orange">
    <color rgba="0.9 0.5 0.1 1"/>
  </material>

  <!-- Fixed base: a small box around the shoulder, no mass. -->
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.12 0.12 0.12"/>
      </geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link1">
    <!-- m1 = 1 kg, point mass at the tip (l1 = 1 m along x). -->
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <!-- A thin massless rod from the joint to the tip (cylinders lie along z: turn it onto x). -->
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry>
        <cylinder radius="0.03" length="1"/>
      </geometry>
      <material name="link_blue"/>
    </visual>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.075"/>
      </geometry>
      <material name="mass_orange"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link2">
    <!-- m2 = 1 kg, point mass at the tip (l2 = 1 m along x). -->
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry>
        <cylinder radius="0.03" length="1"/>
      </geometry>
      <material name="link_blue"/>
    </visual>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.075"/>
      </geometry>
      <material name="mass_orange"/>
    </visual>
  </link>

  <!-- The end effector: a massless frame at link 2's tip. -->
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>
</robot>
