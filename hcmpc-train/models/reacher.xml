<!--
  hcmpc's planar arm for MuJoCo: the physics of gymnasium 1.4.0's Reacher-v5 arm
  (docs/reacher-physics.md), that is, of `sim::Arm::default()`. Two capsule links of 0.1 m and
  radius 0.01 (density 1000, so MuJoCo derives the masses and inertias the closed form uses),
  a fingertip sphere welded to link 2 at 0.11 m, armature 1 and damping 1 on both hinges, joint 2
  softly limited to |q2| <= 3 rad (MuJoCo's default solref and solimp), two motors of gear 200
  with controls clamped to [-1, 1], RK4 at 10 ms. No geom collides (contype 0 everywhere).
  The goal is the task's, not the model's: gymnasium's target body and its two slide joints,
  which touch nothing, are left out, so qpos = (q1, q2) and qvel = (qd1, qd2).
-->
<mujoco model="hcmpc-reacher">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.81"/>
  <default>
    <joint type="hinge" axis="0 0 1" armature="1" damping="1"/>
    <geom contype="0" conaffinity="0" density="1000"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="200"/>
  </default>
  <worldbody>
    <body name="upper" pos="0 0 0.01">
      <joint name="shoulder" limited="false"/>
      <geom name="upper" type="capsule" fromto="0 0 0 0.1 0 0" size="0.01"/>
      <body name="lower" pos="0.1 0 0">
        <joint name="elbow" limited="true" range="-3 3"/>
        <geom name="lower" type="capsule" fromto="0 0 0 0.1 0 0" size="0.01"/>
        <body name="fingertip" pos="0.11 0 0">
          <geom name="fingertip" type="sphere" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder" joint="shoulder"/>
    <motor name="elbow" joint="elbow"/>
  </actuator>
</mujoco>
