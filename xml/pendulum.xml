<!--
  Pendulum: a 1 kg point-like mass on a massless 0.5 m rod, with a weak motor at the pivot
  (too weak to lift it directly: it has to be swung up). Contacts are off.
-->
<mujoco model="pendulum">
  <include file="./common/visual.xml"/>
  <include file="./common/skybox.xml"/>
  <include file="./common/materials.xml"/>

  <option timestep="0.02">
    <flag contact="disable" energy="enable"/>
  </option>

  <worldbody>
    <light name="light" pos="0 0 2"/>
    <camera name="fixed" pos="0 -1.5 2" xyaxes="1 0 0 0 1 1"/>
    <camera name="lookat" mode="targetbodycom" target="pole" pos="0 -2 1"/>
    <geom name="floor" type="plane" size="2 2 0.2" material="grid"/>

    <body name="pole" pos="0 0 0.6">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0.1"/>
      <!-- Only the bob has mass: the pivot disc and the rod are visual. -->
      <geom name="base" type="cylinder" fromto="0 -0.03 0 0 0.03 0" size="0.021" mass="0"
            material="decoration"/>
      <geom name="pole" type="capsule" fromto="0 0 0 0 0 0.5" size="0.02" mass="0" material="self"/>
      <geom name="mass" type="sphere" pos="0 0 0.5" size="0.05" mass="1" material="effector"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="torque" joint="hinge" gear="1" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
