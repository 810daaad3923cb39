<?xml version="1.0"?>
<!-- examples/arms/arm3.toml as URDF (less the armature, which URDF does not state); link2's
     inertial frame is turned about z, which leaves its moment about z as it is. -->
<robot name="arm3">
  <link name="base"/>
  <link name="link0">
    <inertial>
      <origin xyz="0.05 0 0"/>
      <mass value="0.12"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1.1e-4" iyz="0" izz="1.1e-4"/>
    </inertial>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.05 0 0.01" rpy="0 0 0.7"/>
      <mass value="0.1"/>
      <inertia ixx="8e-6" ixy="1e-6" ixz="0" iyy="8.5e-5" iyz="0" izz="8.5e-5"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.045 0 0"/>
      <mass value="0.06"/>
      <inertia ixx="3e-6" ixy="0" ixz="0" iyy="3.5e-5" iyz="0" izz="3.5e-5"/>
    </inertial>
  </link>
  <link name="tip"/>
  <joint name="shoulder" type="continuous">
    <parent link="base"/>
    <child link="link0"/>
    <origin xyz="0 0 0.01"/>
    <axis xyz="0 0 1"/>
    <limit effort="0.5" velocity="10"/>
    <dynamics damping="0.05"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="link0"/>
    <child link="link1"/>
    <origin xyz="0.1 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.4" upper="2.4" effort="0.3" velocity="10"/>
    <dynamics damping="0.04"/>
  </joint>
  <joint name="wrist" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.1 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="0.15" velocity="10"/>
    <dynamics damping="0.03"/>
  </joint>
  <joint name="tip_frame" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0.08 0 0"/>
  </joint>
</robot>
