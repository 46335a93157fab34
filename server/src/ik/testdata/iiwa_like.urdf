<?xml version="1.0"?>
<!-- A KUKA-iiwa-14-like 7-DoF arm (kinematics after the public iiwa_stack model), for "any arm" tests. -->
<robot name="iiwa_like">
  <link name="world"/>
  <link name="link_0"/>
  <link name="link_1"/>
  <link name="link_2"/>
  <link name="link_3"/>
  <link name="link_4"/>
  <link name="link_5"/>
  <link name="link_6"/>
  <link name="link_7"/>
  <link name="tool0"/>
  <joint name="world_joint" type="fixed">
    <parent link="world"/><child link="link_0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="joint_a1" type="revolute">
    <parent link="link_0"/><child link="link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="320" velocity="1.48"/>
    <safety_controller soft_lower_limit="-2.93215" soft_upper_limit="2.93215" k_position="100" k_velocity="2"/>
  </joint>
  <joint name="joint_a2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0 0 0.2025" rpy="1.570796 0 3.141593"/><axis xyz="0 0 1"/>
    <limit lower="-2.094395" upper="2.094395" effort="320" velocity="1.48"/>
  </joint>
  <joint name="joint_a3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0 0.2045 0" rpy="1.570796 0 3.141593"/><axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="176" velocity="1.75"/>
  </joint>
  <joint name="joint_a4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0 0 0.2155" rpy="1.570796 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.094395" upper="2.094395" effort="176" velocity="1.31"/>
  </joint>
  <joint name="joint_a5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0 0.1845 0" rpy="-1.570796 3.141593 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="110" velocity="2.27"/>
  </joint>
  <joint name="joint_a6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0 0 0.2155" rpy="1.570796 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.094395" upper="2.094395" effort="40" velocity="2.36"/>
  </joint>
  <joint name="joint_a7" type="revolute">
    <parent link="link_6"/><child link="link_7"/>
    <origin xyz="0 0.081 0" rpy="-1.570796 3.141593 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.054326" upper="3.054326" effort="40" velocity="2.36"/>
  </joint>
  <joint name="tool0_joint" type="fixed">
    <parent link="link_7"/><child link="tool0"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
</robot>
