<!--
  Walker: a planar biped, a torso with two legs (thigh, leg, foot), free to move in the x-z
  plane. Only the floor collides with the body (geoms have conaffinity 0, the floor 1), so
  the legs pass through each other.
-->
<mujoco model="planar walker">
  <include file="./common/visual.xml"/>
  <include file="./common/skybox.xml"/>
  <include file="./common/materials.xml"/>

  <option timestep="0.0025"/>
  <statistic extent="2" center="0 0 1"/>

  <default>
    <joint limited="true" damping="0.1" armature="0.01" solimplimit="0 0.99 0.01"/>
    <geom contype="1" conaffinity="0" friction="0.7 0.1 0.1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
    <site size="0.01"/>
    <default class="walker">
      <joint axis="0 -1 0"/>
      <geom type="capsule" material="self"/>
      <!-- The three root degrees of freedom: unlimited, no damping or armature. -->
      <default class="root">
        <joint limited="false" damping="0" armature="0"/>
      </default>
      <!-- Each leg joint's range, and where it sits in its body. -->
      <default class="hip">
        <joint range="-20 100"/>
      </default>
      <default class="knee">
        <joint pos="0 0 0.25" range="-150 0"/>
      </default>
      <default class="ankle">
        <joint pos="-0.06 0 0" range="-45 45"/>
      </default>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" pos="248 0 0" size="250 0.8 0.2" zaxis="0 0 1" conaffinity="1"
          material="grid"/>

    <body name="torso" pos="0 0 1.3" childclass="walker">
      <light name="light" pos="0 0 2" mode="trackcom"/>
      <camera name="side" pos="0 -2 0.7" euler="60 0 0" mode="trackcom"/>
      <camera name="back" pos="-2 0 0.5" xyaxes="0 -1 0 1 0 3" mode="trackcom"/>
      <joint name="rootz" class="root" type="slide" axis="0 0 1"/>
      <joint name="rootx" class="root" type="slide" axis="1 0 0"/>
      <joint name="rooty" class="root" type="hinge" axis="0 1 0"/>
      <geom name="torso" size="0.07 0.3"/>

      <body name="right_thigh" pos="0 -0.05 -0.3">
        <joint name="right_hip" class="hip"/>
        <geom name="right_thigh" pos="0 0 -0.225" size="0.05 0.225"/>
        <body name="right_leg" pos="0 0 -0.7">
          <joint name="right_knee" class="knee"/>
          <geom name="right_leg" size="0.04 0.25"/>
          <body name="right_foot" pos="0.06 0 -0.25">
            <joint name="right_ankle" class="ankle"/>
            <geom name="right_foot" zaxis="1 0 0" size="0.05 0.1"/>
          </body>
        </body>
      </body>

      <body name="left_thigh" pos="0 0.05 -0.3">
        <joint name="left_hip" class="hip"/>
        <geom name="left_thigh" pos="0 0 -0.225" size="0.05 0.225"/>
        <body name="left_leg" pos="0 0 -0.7">
          <joint name="left_knee" class="knee"/>
          <geom name="left_leg" size="0.04 0.25"/>
          <body name="left_foot" pos="0.06 0 -0.25">
            <joint name="left_ankle" class="ankle"/>
            <geom name="left_foot" zaxis="1 0 0" size="0.05 0.1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <sensor>
    <subtreelinvel name="torso_subtreelinvel" body="torso"/>
  </sensor>

  <actuator>
    <motor name="right_hip" joint="right_hip" gear="100"/>
    <motor name="right_knee" joint="right_knee" gear="50"/>
    <motor name="right_ankle" joint="right_ankle" gear="20"/>
    <motor name="left_hip" joint="left_hip" gear="100"/>
    <motor name="left_knee" joint="left_knee" gear="50"/>
    <motor name="left_ankle" joint="left_ankle" gear="20"/>
  </actuator>
</mujoco>
