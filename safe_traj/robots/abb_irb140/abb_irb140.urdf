<?xml version="1.0"?>
<!--
  ABB IRB 140 (6 kg payload, 0.81 m reach), written for safe_traj from the published kinematics.

  Sources (checked against each other):
  - Link offsets: ABB "Product specification IRB 140" dimension drawing / "Robot motion" figure:
    base to axis 2 height 352 mm, axis 2 forward offset 70 mm, upper arm 360 mm, axis 3 to wrist
    centre 380 mm (= 239 mm to axis 4 housing + 141 mm to axis 5), wrist centre to flange 65 mm.
    The same numbers appear in the ROS-Industrial abb_irb140_support description and the
    Robotics Toolbox mdl_irb140 model (DH a2 = 70, d1 = 352, a3 = 360, d4 = 380, d6 = 65 mm).
  - Position limits: ABB product specification, "Working range" table:
    axis 1 +-180 deg, axis 2 -90..+110 deg, axis 3 -230..+50 deg, axis 4 +-200 deg,
    axis 5 +-115 deg, axis 6 +-400 deg. (ROS-I uses the same default ranges.)
  - Velocity limits: ABB product specification, "Maximum axis speed":
    200, 200, 260, 360, 360, 450 deg/s = 3.4907, 3.4907, 4.5379, 6.2832, 6.2832, 7.8540 rad/s.
  - Acceleration limits: NOT published by ABB. We choose u_max,i = qdot_max,i / T_s with the
    worst-case braking time T_s = 0.377 s of Ragaglia et al. eq. (70), so that braking from full
    speed at the acceleration limit takes exactly T_s (see safe_traj/robots/abb_irb140/README.md). They live
    in links.toml ([limits] acceleration), not in the URDF (URDF has no acceleration field).
  Conventions: at q = 0 the upper arm is vertical and the forearm points along +x; all axes follow
  the issue's layout (J1 z, J2 y, J3 y, J4 x, J5 y, J6 x). tool0 has z out of the flange (ROS-I
  convention); "tcp" is the gripper's grasp point 0.14 m beyond the flange.
  Inertias are rough placeholders (kinematics only; safe_traj never uses dynamics).
-->
<robot name="abb_irb140">
  <link name="base_link">
    <inertial><mass value="20"/><origin xyz="0 0 0.1"/><inertia ixx="0.5" iyy="0.5" izz="0.5" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link_1">
    <inertial><mass value="10"/><origin xyz="0 0 0.2"/><inertia ixx="0.2" iyy="0.2" izz="0.2" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link_2">
    <inertial><mass value="6"/><origin xyz="0 0 0.18"/><inertia ixx="0.1" iyy="0.1" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link_3">
    <inertial><mass value="5"/><origin xyz="0.1 0 0"/><inertia ixx="0.05" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link_4">
    <inertial><mass value="2"/><origin xyz="0.07 0 0"/><inertia ixx="0.01" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link_5">
    <inertial><mass value="1"/><origin xyz="0.03 0 0"/><inertia ixx="0.005" iyy="0.005" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link_6">
    <inertial><mass value="0.5"/><origin xyz="0.01 0 0"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="tool0"/>
  <link name="tcp"/>

  <joint name="joint_1" type="revolute">
    <parent link="base_link"/><child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" velocity="3.4907" effort="1000"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0.070 0 0.352" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5708" upper="1.9199" velocity="3.4907" effort="1000"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0 0 0.360" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-4.0143" upper="0.8727" velocity="4.5379" effort="1000"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0.239 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.4907" upper="3.4907" velocity="6.2832" effort="1000"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0.141 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0071" upper="2.0071" velocity="6.2832" effort="1000"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0.065 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.9813" upper="6.9813" velocity="7.8540" effort="1000"/>
  </joint>
  <joint name="joint_6-tool0" type="fixed">
    <parent link="link_6"/><child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <joint name="tool0-tcp" type="fixed">
    <parent link="tool0"/><child link="tcp"/>
    <origin xyz="0 0 0.14" rpy="0 0 0"/>
  </joint>
</robot>
