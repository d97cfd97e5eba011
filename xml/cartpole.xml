<!--
  Cart-pole: a cart on a rail, pushed by a motor, with a free-swinging pole hinged on top.
  Contacts are off (the cart is stopped by the soft limit of its slide joint); RK4 keeps the
  nearly undamped pole energy-consistent.
-->
<mujoco model="cart-pole">
  <include file="./common/skybox.xml"/>
  <include file="./common/visual.xml"/>
  <include file="./common/materials.xml"/>

  <option timestep="0.01" integrator="RK4">
    <flag contact="disable" energy="enable"/>
  </option>

  <default>
    <!-- The two rails, 4 m long, on either side of the cart. -->
    <default class="rail">
      <geom type="capsule" zaxis="1 0 0" size="0.02 2" material="decoration"/>
    </default>
    <!-- A 1 m pole of 0.1 kg, hinged at its lower end. -->
    <default class="pole">
      <joint type="hinge" axis="0 1 0" damping="2e-6"/>
      <geom type="capsule" fromto="0 0 0 0 0 1" size="0.045" mass="0.1" material="self"/>
    </default>
  </default>

  <worldbody>
    <light name="light" pos="0 0 6"/>
    <camera name="fixed" pos="0 -4 1" zaxis="0 -1 0"/>
    <camera name="lookatcart" mode="targetbody" target="cart" pos="0 -2 2"/>
    <geom name="floor" type="plane" pos="0 0 -0.05" size="4 4 0.2" material="grid"/>
    <geom name="rail1" class="rail" pos="0 0.07 1"/>
    <geom name="rail2" class="rail" pos="0 -0.07 1"/>

    <body name="cart" pos="0 0 1">
      <joint name="slider" type="slide" axis="1 0 0" limited="true" range="-1.8 1.8"
             solreflimit="0.08 1" damping="5e-4"/>
      <geom name="cart" type="box" size="0.2 0.15 0.1" mass="1" material="self"/>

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
