<!-- Cart-pole swing-up: the physics of dm_control 1.0.54's cart-pole (suite/cartpole.xml,
     one pole). A 1 kg cart (box 0.4 x 0.3 x 0.2 m) on a slide joint with a soft limit at
     +-1.8 m (the rail's half length), a 0.1 kg pole (capsule, 1 m, radius 0.045) on a hinge
     without a limit, angle 0 upright; a motor on the cart (gear 10, ctrl +-1); contacts off,
     RK4 at 10 ms. qpos = (cart x, pole angle), qvel their rates. dm_control's floor, rails,
     lights, cameras and materials are left out, as they change no physics (contacts are off).
     docs/systems.md -->
<mujoco model="cartpole_swingup">
  <option timestep="0.01" integrator="RK4">
    <flag contact="disable" energy="enable"/>
  </option>
  <default>
    <default class="pole">
      <joint type="hinge" axis="0 1 0" damping="2e-6"/>
      <geom type="capsule" fromto="0 0 0 0 0 1" size="0.045" mass=".1"/>
    </default>
  </default>
  <worldbody>
    <body name="cart" pos="0 0 1">
      <joint name="slider" type="slide" limited="true" axis="1 0 0" range="-1.8 1.8" solreflimit=".08 1" damping="5e-4"/>
      <geom name="cart" type="box" size="0.2 0.15 0.1" mass="1"/>
      <body name="pole_1" childclass="pole">
        <joint name="hinge_1"/>
        <geom name="pole_1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="slide" joint="slider" gear="10" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
