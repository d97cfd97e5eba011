<!--
  Reacher: a two-link planar arm on a table (shoulder unlimited, wrist limited to +-160 deg),
  driven by weak motors. The task is to put the fingertip on the target, which the task
  places at reset. Contacts are off: the walls are only a visual frame.
-->
<mujoco model="two-link planar reacher">
  <include file="./common/skybox.xml"/>
  <include file="./common/visual.xml"/>
  <include file="./common/materials.xml"/>

  <option timestep="0.02">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 0 1" damping="0.01"/>
    <motor gear="0.05" ctrllimited="true" ctrlrange="-1 1"/>
    <default class="wall">
      <geom type="plane" material="decoration"/>
    </default>
  </default>

  <worldbody>
    <light name="light" pos="0 0 1"/>
    <camera name="fixed" pos="0 0 0.75" quat="1 0 0 0"/>

    <!-- The arena: a 0.6 m square table with a low wall on each side. -->
    <geom name="ground" type="plane" pos="0 0 0" size="0.3 0.3 10" material="grid"/>
    <geom name="wall_x" class="wall" pos="-0.3 0 0.02" zaxis="1 0 0" size="0.02 0.3 0.02"/>
    <geom name="wall_y" class="wall" pos="0 -0.3 0.02" zaxis="0 1 0" size="0.3 0.02 0.02"/>
    <geom name="wall_neg_x" class="wall" pos="0.3 0 0.02" zaxis="-1 0 0" size="0.02 0.3 0.02"/>
    <geom name="wall_neg_y" class="wall" pos="0 0.3 0.02" zaxis="0 -1 0" size="0.3 0.02 0.02"/>

    <!-- The arm: 0.12 m upper link, 0.1 m hand, fingertip 0.12 m past the wrist. -->
    <geom name="root" type="cylinder" fromto="0 0 0 0 0 0.02" size="0.011" material="decoration"/>
    <body name="arm" pos="0 0 0.01">
      <joint name="shoulder"/>
      <geom name="arm" type="capsule" fromto="0 0 0 0.12 0 0" size="0.01" material="self"/>
      <body name="hand" pos="0.12 0 0">
        <joint name="wrist" limited="true" range="-160 160"/>
        <geom name="hand" type="capsule" fromto="0 0 0 0.1 0 0" size="0.01" material="self"/>
        <body name="finger" pos="0.12 0 0">
          <camera name="hand" pos="0 0 0.2" mode="track"/>
          <geom name="finger" type="sphere" size="0.01" material="effector"/>
        </body>
      </body>
    </body>

    <!-- The target; its radius sets the reward's tolerance (the hard task shrinks it). -->
    <geom name="target" type="sphere" pos="0 0 0.01" size="0.05" material="target"/>
  </worldbody>

  <actuator>
    <motor name="shoulder" joint="shoulder"/>
    <motor name="wrist" joint="wrist"/>
  </actuator>
</mujoco>
