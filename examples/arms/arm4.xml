<!-- Generated from an hcmpc arm description (docs/arm-description.md). -->
<mujoco model="arm4">
  <compiler angle="radian" inertiafromgeom="false" autolimits="false"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 0">
    <flag contact="disable"/>
  </option>
  <custom>
    <numeric name="frame_skip" data="2"/>
  </custom>
  <worldbody>
    <body name="link0" pos="0 0 0">
      <joint name="joint0" type="hinge" axis="0 0 1" pos="0 0 0" damping="0.1" armature="0.005" limited="false"/>
      <geom name="link0" type="capsule" fromto="0 0 0 0.15 0 0" size="0.02" contype="0" conaffinity="0"/>
      <inertial pos="0.07 0 0" mass="0.25" diaginertia="0.0005 0.0005 0.0005"/>
      <body name="link1" pos="0.15 0 0">
        <joint name="joint1" type="hinge" axis="0 0 1" pos="0 0 0" damping="0.06" armature="0.003" limited="true" range="-1.6 1.6" solreflimit="0.02 1" solimplimit="0.9 0.95 0.001 0.5 2"/>
        <geom name="link1" type="capsule" fromto="0 0 0 0.12 0 0" size="0.015" contype="0" conaffinity="0"/>
        <inertial pos="0.06 0 0" mass="0.15" diaginertia="0.00019 0.00019 0.00019"/>
        <body name="link2" pos="0.12 0 0">
          <joint name="joint2" type="hinge" axis="0 0 1" pos="0 0 0" damping="0.03" armature="0.001" limited="true" range="-1.2 1.2" solreflimit="0.03 1.2" solimplimit="0.85 0.95 0.002 0.4 2"/>
          <geom name="link2" type="capsule" fromto="0 0 0 0.07 0 0" size="0.01" contype="0" conaffinity="0"/>
          <inertial pos="0.035 0 0" mass="0.06" diaginertia="0.000026 0.000026 0.000026"/>
          <body name="link3" pos="0.07 0 0">
            <joint name="joint3" type="hinge" axis="0 0 1" pos="0 0 0" damping="0.02" armature="0.0008" limited="true" range="-1 1" solreflimit="0.02 1" solimplimit="0.99 0.99 0.001 0.5 2"/>
            <geom name="link3" type="capsule" fromto="0 0 0 0.05 0 0" size="0.008" contype="0" conaffinity="0"/>
            <inertial pos="0.03 0 0" mass="0.03" diaginertia="0.000007 0.000007 0.000007"/>
            <site name="fingertip" pos="0.05 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor0" joint="joint0" gear="1" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="motor1" joint="joint1" gear="0.5" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="motor2" joint="joint2" gear="0.2" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="motor3" joint="joint3" gear="0.1" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
