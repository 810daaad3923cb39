<!-- Generated from an hcmpc arm description (docs/arm-description.md). -->
<mujoco model="arm3">
  <compiler angle="radian" inertiafromgeom="false" autolimits="false"/>
  <option timestep="0.005" integrator="RK4" gravity="0 0 0">
    <flag contact="disable"/>
  </option>
  <custom>
    <numeric name="frame_skip" data="4"/>
  </custom>
  <worldbody>
    <body name="link0" pos="0 0 0">
      <joint name="joint0" type="hinge" axis="0 0 1" pos="0 0 0" damping="0.05" armature="0.002" limited="false"/>
      <geom name="link0" type="capsule" fromto="0 0 0 0.1 0 0" size="0.015" contype="0" conaffinity="0"/>
      <inertial pos="0.05 0 0" mass="0.12" diaginertia="0.00011 0.00011 0.00011"/>
      <body name="link1" pos="0.1 0 0">
        <joint name="joint1" type="hinge" axis="0 0 1" pos="0 0 0" damping="0.04" armature="0.0015" limited="true" range="-2.4 2.4" solreflimit="0.02 1" solimplimit="0.9 0.95 0.001 0.5 2"/>
        <geom name="link1" type="capsule" fromto="0 0 0 0.1 0 0" size="0.012" contype="0" conaffinity="0"/>
        <inertial pos="0.05 0 0" mass="0.1" diaginertia="0.000085 0.000085 0.000085"/>
        <body name="link2" pos="0.1 0 0">
          <joint name="joint2" type="hinge" axis="0 0 1" pos="0 0 0" damping="0.03" armature="0.001" limited="true" range="-2 2" solreflimit="0.02 1" solimplimit="0.9 0.95 0.001 0.5 2"/>
          <geom name="link2" type="capsule" fromto="0 0 0 0.08 0 0" size="0.01" contype="0" conaffinity="0"/>
          <inertial pos="0.045 0 0" mass="0.06" diaginertia="0.000035 0.000035 0.000035"/>
          <site name="fingertip" pos="0.08 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor0" joint="joint0" gear="0.5" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="motor1" joint="joint1" gear="0.3" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="motor2" joint="joint2" gear="0.15" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
