<!--
  Ball in cup: a cup moved in the x-z plane by two motors, and a ball tied to the cup's
  bottom by a 0.3 m string (a spatial tendon with an upper length limit). The task is to
  swing the ball into the cup.
-->
<mujoco model="ball in cup">
  <include file="./common/visual.xml"/>
  <include file="./common/skybox.xml"/>
  <include file="./common/materials.xml"/>

  <default>
    <motor gear="5" ctrllimited="true" ctrlrange="-1 1"/>
    <!-- The cup rides on two spring-loaded, damped slides; its wall is five thin capsules. -->
    <default class="cup">
      <joint type="slide" damping="3" stiffness="20"/>
      <geom type="capsule" size="0.008" material="self"/>
    </default>
  </default>

  <worldbody>
    <light name="light" pos="0 0 2" directional="true" diffuse="0.6 0.6 0.6" specular="0.3 0.3 0.3"/>
    <camera name="cam0" pos="0 -1 0.8" xyaxes="1 0 0 0 1 2"/>
    <camera name="cam1" pos="0 -1 0.4" xyaxes="1 0 0 0 0 1"/>
    <geom name="ground" type="plane" pos="0 0 0" size="0.6 0.2 10" material="grid"/>

    <body name="cup" pos="0 0 0.6" childclass="cup">
      <joint name="cup_x" axis="1 0 0"/>
      <joint name="cup_z" axis="0 0 1"/>
      <!-- Cross-section of the cup: left wall, bottom (three segments), right wall. -->
      <geom name="cup_part_0" fromto="-0.05 0 0 -0.05 0 -0.075"/>
      <geom name="cup_part_1" fromto="-0.05 0 -0.075 -0.025 0 -0.1"/>
      <geom name="cup_part_2" fromto="-0.025 0 -0.1 0.025 0 -0.1"/>
      <geom name="cup_part_3" fromto="0.025 0 -0.1 0.05 0 -0.075"/>
      <geom name="cup_part_4" fromto="0.05 0 -0.075 0.05 0 0"/>
      <!-- The string's anchor under the bottom, and the "ball is in" box (hidden, group 4). -->
      <site name="cup" pos="0 0 -0.108" size="0.005"/>
      <site name="target" type="box" pos="0 0 -0.05" size="0.05 0.006 0.05" group="4"/>
    </body>

    <!-- The ball moves freely in the plane (two unactuated, undamped slides). -->
    <body name="ball" pos="0 0 0.2">
      <joint name="ball_x" type="slide" axis="1 0 0"/>
      <joint name="ball_z" type="slide" axis="0 0 1"/>
      <geom name="ball" type="sphere" size="0.025" material="effector"/>
      <site name="ball" size="0.005"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="x" joint="cup_x"/>
    <motor name="z" joint="cup_z"/>
  </actuator>

  <tendon>
    <spatial name="string" limited="true" range="0 0.3" width="0.003">
      <site site="ball"/>
      <site site="cup"/>
    </spatial>
  </tendon>
</mujoco>
