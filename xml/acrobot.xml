<!--
  Acrobot: two 1 m links hanging from a fixed pivot, actuated at the elbow only. The task is
  to swing the tip up into the target sphere 2 m above the pivot.

  This is Coulom's formulation (R. Coulom, "Reinforcement learning using neural networks,
  with applications to motor control", PhD thesis, INPG Grenoble, 2002), not Spong's: equal
  unit masses spread along the links, light joint damping, no joint limits. The links never
  collide: all constraints are off.
-->
<mujoco model="acrobot">
  <include file="./common/visual.xml"/>
  <include file="./common/skybox.xml"/>
  <include file="./common/materials.xml"/>

  <option timestep="0.01" integrator="RK4">
    <flag constraint="disable" energy="enable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 1 0" damping="0.05"/>
    <geom type="capsule" mass="1"/>
  </default>

  <worldbody>
    <light name="light" pos="0 0 6"/>
    <camera name="fixed" pos="0 -6 2" zaxis="0 -1 0"/>
    <camera name="lookat" mode="targetbodycom" target="upper_arm" pos="0 -2 3"/>
    <geom name="floor" type="plane" size="3 3 0.2" material="grid"/>
    <!-- The goal region, in the hidden site group 3. -->
    <site name="target" type="sphere" pos="0 0 4" size="0.2" material="target" group="3"/>

    <body name="upper_arm" pos="0 0 2">
      <joint name="shoulder"/>
      <!-- A massless disc that marks the pivot. -->
      <geom name="upper_arm_decoration" type="cylinder" fromto="0 -0.06 0 0 0.06 0" size="0.051"
            mass="0" material="decoration"/>
      <geom name="upper_arm" fromto="0 0 0 0 0 1" size="0.05" material="self"/>

      <body name="lower_arm" pos="0 0 1">
        <joint name="elbow"/>
        <geom name="lower_arm" fromto="0 0 0 0 0 1" size="0.049" material="self"/>
        <site name="tip" pos="0 0 1" size="0.01"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="elbow" joint="elbow" gear="2" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
