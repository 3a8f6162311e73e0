<?xml version="1.0"?>
<!-- Kinova JACO2 7-DOF spherical-wrist arm (j2s7s300): kinematic model of the FERL recording system.
     Joint origins derived from the recorded frames of ../shared/data/ferl/arrays (every frame j is
     T_{j-1} * origin_j * Rz(q_j)); they are the JACO2 DH model with D = (0.15675, 0.11875, 0.205, 0.205,
     0.2073, 0.10375, 0.10375) m and offsets e = (0.0016, 0.0098) m (0.0114 = e1 + e2).
     Frames j2s7s300_link_1..7 are the recorded joint frames; link_7 is the end effector. -->
<robot name="j2s7s300">
  <link name="j2s7s300_link_base"/>
  <link name="j2s7s300_link_1"/>
  <joint name="j2s7s300_joint_1" type="continuous">
    <parent link="j2s7s300_link_base"/>
    <child link="j2s7s300_link_1"/>
    <origin xyz="0 0 0.15675" rpy="3.141592653589793 0.0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="j2s7s300_link_2"/>
  <joint name="j2s7s300_joint_2" type="continuous">
    <parent link="j2s7s300_link_1"/>
    <child link="j2s7s300_link_2"/>
    <origin xyz="0 0.0016 -0.11875" rpy="-1.5707963267948966 0.0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="j2s7s300_link_3"/>
  <joint name="j2s7s300_joint_3" type="continuous">
    <parent link="j2s7s300_link_2"/>
    <child link="j2s7s300_link_3"/>
    <origin xyz="0 -0.205 0" rpy="-1.5707963267948966 0.0 0.0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="j2s7s300_link_4"/>
  <joint name="j2s7s300_joint_4" type="continuous">
    <parent link="j2s7s300_link_3"/>
    <child link="j2s7s300_link_4"/>
    <origin xyz="0 0 -0.205" rpy="1.5707963267948966 0.0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="j2s7s300_link_5"/>
  <joint name="j2s7s300_joint_5" type="continuous">
    <parent link="j2s7s300_link_4"/>
    <child link="j2s7s300_link_5"/>
    <origin xyz="0 0.2073 -0.0114" rpy="-1.5707963267948966 0.0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="j2s7s300_link_6"/>
  <joint name="j2s7s300_joint_6" type="continuous">
    <parent link="j2s7s300_link_5"/>
    <child link="j2s7s300_link_6"/>
    <origin xyz="0 0 -0.10375" rpy="1.5707963267948966 0.0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="j2s7s300_link_7"/>
  <joint name="j2s7s300_joint_7" type="continuous">
    <parent link="j2s7s300_link_6"/>
    <child link="j2s7s300_link_7"/>
    <origin xyz="0 0.10375 0" rpy="-1.5707963267948966 0.0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
  </joint>
</robot>
