<?xml version="1.0"?>
<!-- A Kinova-Gen3-like 7-DoF arm, written from the published classic-DH table of the Gen3 user guide (base to frame 0 a half turn about x; d per joint; theta offsets of pi) and its joint limits (joints 1, 3, 5, 7 are continuous on the real arm: here two full turns each way, as the UR5-like arm), for "any arm" tests and ik-bench. Base link `base`, tip `tool0` (the interface). -->
<robot name="gen3_like">
  <link name="base"/>
  <link name="link_1"/>
  <link name="link_2"/>
  <link name="link_3"/>
  <link name="link_4"/>
  <link name="link_5"/>
  <link name="link_6"/>
  <link name="link_7"/>
  <link name="tool0"/>
  <joint name="joint_1" type="revolute">
    <parent link="base"/><child link="link_1"/>
    <origin xyz="0 0 0" rpy="3.141593 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50" velocity="1.39"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0 0 -0.2848" rpy="1.570796 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.2497" upper="2.2497" effort="50" velocity="1.39"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0 0 -0.0118" rpy="1.570796 0 3.141593"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50" velocity="1.39"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0 0 -0.4208" rpy="1.570796 0 3.141593"/><axis xyz="0 0 1"/>
    <limit lower="-2.5796" upper="2.5796" effort="50" velocity="1.39"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0 0 -0.0128" rpy="1.570796 0 3.141593"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50" velocity="1.22"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0 0 -0.3143" rpy="1.570796 0 3.141593"/><axis xyz="0 0 1"/>
    <limit lower="-2.0996" upper="2.0996" effort="50" velocity="1.22"/>
  </joint>
  <joint name="joint_7" type="revolute">
    <parent link="link_6"/><child link="link_7"/>
    <origin xyz="0 0 0" rpy="1.570796 0 3.141593"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="50" velocity="1.22"/>
  </joint>
  <joint name="flange" type="fixed">
    <parent link="link_7"/><child link="tool0"/>
    <origin xyz="0 0 -0.1674" rpy="3.141593 0 3.141593"/>
  </joint>
</robot>
