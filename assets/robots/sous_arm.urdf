<?xml version="1.0"?>
<!-- sous arm: a 7-dof arm with a parallel gripper, built from the published Franka Panda
     kinematics (joint origins and limits; every joint turns about its local z). Primitive
     geometry only, so no mesh files are needed. The frame "grasp" is the point between the
     fingertips where objects are held. -->
<robot name="sous_arm">
  <material name="white"><color rgba="0.92 0.92 0.90 1"/></material>
  <material name="grey"><color rgba="0.35 0.36 0.38 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.16 1"/></material>

  <link name="base">
    <visual><origin xyz="0 0 0.08" rpy="0 0 0"/><geometry><cylinder radius="0.09" length="0.16"/></geometry><material name="grey"/></visual>
  </link>
  <link name="link1">
    <visual><origin xyz="0 0 -0.09" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.18"/></geometry><material name="white"/></visual>
  </link>
  <link name="link2">
    <visual><origin xyz="0 -0.06 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.06" length="0.12"/></geometry><material name="white"/></visual>
  </link>
  <link name="link3">
    <visual><origin xyz="0 0 -0.1" rpy="0 0 0"/><geometry><cylinder radius="0.055" length="0.2"/></geometry><material name="white"/></visual>
  </link>
  <link name="link4">
    <visual><origin xyz="-0.04 0.03 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.055" length="0.12"/></geometry><material name="white"/></visual>
  </link>
  <link name="link5">
    <visual><origin xyz="0 0 -0.12" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.24"/></geometry><material name="white"/></visual>
  </link>
  <link name="link6">
    <visual><origin xyz="0.04 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.05" length="0.1"/></geometry><material name="white"/></visual>
  </link>
  <link name="link7">
    <visual><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.1"/></geometry><material name="dark"/></visual>
  </link>
  <link name="flange"/>
  <link name="hand">
    <visual><origin xyz="0 0 0.035" rpy="0 0 0"/><geometry><box size="0.05 0.2 0.07"/></geometry><material name="white"/></visual>
  </link>
  <link name="left_finger">
    <visual><origin xyz="0 0.008 0.027" rpy="0 0 0"/><geometry><box size="0.02 0.016 0.054"/></geometry><material name="dark"/></visual>
  </link>
  <link name="right_finger">
    <visual><origin xyz="0 -0.008 0.027" rpy="0 0 0"/><geometry><box size="0.02 0.016 0.054"/></geometry><material name="dark"/></visual>
  </link>
  <link name="grasp"/>

  <joint name="joint1" type="revolute">
    <origin xyz="0 0 0.333" rpy="0 0 0"/><parent link="base"/><child link="link1"/>
    <axis xyz="0 0 1"/><limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <joint name="joint2" type="revolute">
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><parent link="link1"/><child link="link2"/>
    <axis xyz="0 0 1"/><limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>
  <joint name="joint3" type="revolute">
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/><parent link="link2"/><child link="link3"/>
    <axis xyz="0 0 1"/><limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <joint name="joint4" type="revolute">
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/><parent link="link3"/><child link="link4"/>
    <axis xyz="0 0 1"/><limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>
  <joint name="joint5" type="revolute">
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/><parent link="link4"/><child link="link5"/>
    <axis xyz="0 0 1"/><limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <joint name="joint6" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><parent link="link5"/><child link="link6"/>
    <axis xyz="0 0 1"/><limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>
  <joint name="joint7" type="revolute">
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/><parent link="link6"/><child link="link7"/>
    <axis xyz="0 0 1"/><limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <origin xyz="0 0 0.107" rpy="0 0 0"/><parent link="link7"/><child link="flange"/>
  </joint>
  <joint name="hand_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/><parent link="flange"/><child link="hand"/>
  </joint>
  <joint name="finger_joint1" type="prismatic">
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><parent link="hand"/><child link="left_finger"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>
  <joint name="finger_joint2" type="prismatic">
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><parent link="hand"/><child link="right_finger"/>
    <axis xyz="0 -1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="finger_joint1" multiplier="1" offset="0"/>
  </joint>
  <joint name="grasp_joint" type="fixed">
    <origin xyz="0 0 0.1034" rpy="0 0 0"/><parent link="hand"/><child link="grasp"/>
  </joint>
</robot>
