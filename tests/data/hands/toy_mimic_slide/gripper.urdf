<?xml version="1.0"?>
<!-- SPDX-License-Identifier: GPL-3.0-or-later -->
<!-- A toy gripper for the tests: a mimic joint (jb = 0.1 - ja) and a prismatic finger (jc). -->
<robot name="toy_gripper">
  <link name="base">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <collision><geometry><box size="0.04 0.06 0.01"/></geometry></collision>
  </link>
  <link name="a">
    <inertial><mass value="0.02"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <collision><origin xyz="0 0 0.02"/><geometry><box size="0.01 0.01 0.04"/></geometry></collision>
  </link>
  <link name="b">
    <inertial><mass value="0.02"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <collision><origin xyz="0 0 0.02"/><geometry><box size="0.01 0.01 0.04"/></geometry></collision>
  </link>
  <link name="c">
    <inertial><mass value="0.02"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <collision><origin xyz="0 0 0.015"/><geometry><cylinder radius="0.004" length="0.03"/></geometry></collision>
  </link>
  <joint name="ja" type="revolute">
    <parent link="base"/><child link="a"/><origin xyz="0 0.02 0.004"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="jb" type="revolute">
    <parent link="base"/><child link="b"/><origin xyz="0 -0.02 0.004"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="0.2" effort="1" velocity="1"/>
    <mimic joint="ja" multiplier="-1" offset="0.1"/>
  </joint>
  <joint name="jc" type="prismatic">
    <parent link="base"/><child link="c"/><origin xyz="0.012 0 0.004"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.02" effort="1" velocity="1"/>
  </joint>
</robot>
