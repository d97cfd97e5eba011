<!--
  Swimmer: a chain of capsule links moving in a viscous plane (density 3000, contacts off),
  its head free in x, y and heading. This file holds the head only; the swimmer6 and
  swimmer15 models are built from it in code (dmc::models::swimmer), which chains n-1
  segments below the head. Segments use the classes "visual" and "inertial" defined here.
-->
<mujoco model="swimmer">
  <include file="./common/visual.xml"/>
  <include file="./common/skybox.xml"/>
  <include file="./common/materials.xml"/>

  <option timestep="0.002" density="3000">
    <flag contact="disable"/>
  </option>

  <default>
    <motor gear="5e-4" ctrllimited="true" ctrlrange="-1 1"/>
    <default class="swimmer">
      <!-- Link joints sit at the back end of each 0.1 m link. -->
      <joint type="hinge" pos="0 -0.05 0" axis="0 0 1" limited="true" solreflimit="0.05 1"
             solimplimit="0 0.8 0.1" armature="1e-6"/>
      <site size="0.01" rgba="0 0 0 0"/>
      <!-- Each link's mass and drag: a thin invisible box ... -->
      <default class="inertial">
        <geom type="box" size="0.001 0.05 0.01" mass="0.01" rgba="0 0 0 0"/>
      </default>
      <!-- ... and what is seen: a massless capsule over the same length. -->
      <default class="visual">
        <geom type="capsule" fromto="0 -0.05 0 0 0.05 0" size="0.01" mass="0" material="self"/>
      </default>
    </default>
    <default class="free">
      <joint limited="false" stiffness="0" armature="0"/>
    </default>
  </default>

  <worldbody>
    <geom name="ground" type="plane" size="2 2 0.1" material="grid"/>

    <body name="head" pos="0 0 0.05" childclass="swimmer">
      <light name="light_1" pos="0 0 1.5" diffuse="0.8 0.8 0.8"/>
      <!-- The builder scales tracking camera positions with the swimmer's length. -->
      <camera name="tracking1" pos="0 -0.2 0.5" xyaxes="1 0 0 0 1 1" fovy="60" mode="trackcom"/>
      <camera name="tracking2" pos="-0.9 0.5 0.15" xyaxes="0 -1 0 0.3 0 1" fovy="60" mode="trackcom"/>
      <camera name="eyes" pos="0 -0.058 0.005" xyaxes="-1 0 0 0 0 1"/>
      <joint name="rootx" class="free" type="slide" pos="0 -0.05 0" axis="1 0 0"/>
      <joint name="rooty" class="free" type="slide" pos="0 -0.05 0" axis="0 1 0"/>
      <joint name="rootz" class="free" type="hinge" pos="0 -0.05 0" axis="0 0 1"/>
      <!-- The head: massless decorations on top of a standard link. -->
      <geom name="head" type="ellipsoid" pos="0 -0.022 0" size="0.02 0.04 0.017" mass="0"
            material="self"/>
      <geom name="nose" type="sphere" pos="0 -0.06 0" size="0.004" mass="0" material="effector"/>
      <geom name="eyes" type="capsule" fromto="-0.006 -0.054 0.005 0.006 -0.054 0.005" size="0.004"
            mass="0" material="eye"/>
      <geom name="inertial" class="inertial"/>
      <geom name="visual" class="visual"/>
      <site name="head"/>
    </body>

    <!-- The target and a light over it (the task moves both together). -->
    <geom name="target" type="sphere" pos="1 1 0.05" size="0.1" material="target"/>
    <light name="target_light" pos="1 1 1.5" diffuse="1 1 1"/>
  </worldbody>

  <sensor>
    <framepos name="nose_pos" objtype="geom" objname="nose"/>
    <framepos name="target_pos" objtype="geom" objname="target"/>
    <framexaxis name="head_xaxis" objtype="xbody" objname="head"/>
    <frameyaxis name="head_yaxis" objtype="xbody" objname="head"/>
    <velocimeter name="head_vel" site="head"/>
    <gyro name="head_gyro" site="head"/>
  </sensor>
</mujoco>
