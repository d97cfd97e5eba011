<!--
  Fish: a neutrally buoyant swimmer in a dense medium (5000 kg/m3; gravity and all
  constraints off). The torso is a free body whose mass is an invisible box; a two-segment
  tail and two fins are driven by position servos, the fins' roll through two fixed tendons
  (flap: antisymmetric, driven; sym: symmetric, a weak spring).
-->
<mujoco model="fish">
  <include file="./common/visual.xml"/>
  <!-- materials before the sky: the floor texture comes first in this model. -->
  <include file="./common/materials.xml"/>
  <include file="./common/skybox.xml"/>

  <option timestep="0.004" density="5000">
    <flag gravity="disable" constraint="disable"/>
  </option>

  <default>
    <general ctrllimited="true"/>
    <default class="fish">
      <joint type="hinge" limited="false" range="-60 60" damping="2e-5" solreflimit="0.1 1"
             solimplimit="0 0.8 0.1"/>
      <geom material="self"/>
    </default>
  </default>

  <worldbody>
    <camera name="tracking_top" pos="0 0 1" xyaxes="1 0 0 0 1 0" mode="trackcom"/>
    <camera name="tracking_x" pos="-0.3 0 0.2" xyaxes="0 -1 0 0.342 0 0.940" fovy="60" mode="trackcom"/>
    <camera name="tracking_y" pos="0 -0.3 0.2" xyaxes="1 0 0 0 0.342 0.940" fovy="60" mode="trackcom"/>
    <camera name="fixed_top" pos="0 0 5.5" fovy="10"/>
    <geom name="ground" type="plane" size="0.5 0.5 0.1" material="grid"/>
    <!-- What the mouth swims to (swim moves it at reset). -->
    <geom name="target" type="sphere" pos="0 0.4 0.1" size="0.04" material="target"/>

    <!-- The head points along +y. -->
    <body name="torso" pos="0 0 0.1" childclass="fish">
      <light name="light" pos="0 0 0.5" dir="0 0 -1" diffuse="0.6 0.6 0.6" specular="0.3 0.3 0.3"
             mode="track"/>
      <camera name="eye" pos="0 0.06 0.02" xyaxes="1 0 0 0 0 1"/>
      <joint name="root" type="free" limited="false" damping="0"/>
      <site name="torso" size="0.01" rgba="0 0 0 0"/>
      <!-- Visual shell (massless) ... -->
      <geom name="eye" type="ellipsoid" pos="0 0.055 0.015" euler="-10 0 0" size="0.008 0.012 0.008"
            mass="0" material="eye"/>
      <geom name="mouth" type="capsule" fromto="0 0.079 0 0 0.07 0" size="0.005" mass="0"
            material="effector"/>
      <geom name="lower_mouth" type="capsule" fromto="0 0.079 -0.004 0 0.07 -0.003" size="0.0045"
            mass="0" material="effector"/>
      <geom name="torso" type="ellipsoid" size="0.01 0.08 0.04" mass="0"/>
      <geom name="back_fin" type="ellipsoid" pos="0 -0.03 0.03" size="0.001 0.03 0.015" mass="0"
            material="effector"/>
      <!-- ... and the one geom with mass (hidden, group 4): it sets the inertia, and so the
           equivalent box MuJoCo computes the fluid drag from. -->
      <geom name="torso_massive" type="box" size="0.002 0.06 0.03" group="4"/>

      <body name="tail1" pos="0 -0.09 0">
        <joint name="tail1" pos="0 0.01 0" axis="0 0 1"/>
        <joint name="tail_twist" pos="0 0.01 0" axis="0 1 0" range="-30 30"/>
        <geom name="tail1" type="ellipsoid" size="0.001 0.008 0.016"/>
        <body name="tail2" pos="0 -0.028 0">
          <joint name="tail2" pos="0 0.02 0" axis="0 0 1" stiffness="8e-5"/>
          <geom name="tail2" type="ellipsoid" size="0.001 0.018 0.035"/>
        </body>
      </body>

      <body name="finright" pos="0.01 0 0">
        <joint name="finright_roll" axis="0 1 0"/>
        <joint name="finright_pitch" pos="0 0.005 0" axis="1 0 0"/>
        <geom name="finright" type="ellipsoid" pos="0.015 0 0" size="0.02 0.015 0.001"/>
      </body>
      <body name="finleft" pos="-0.01 0 0">
        <joint name="finleft_roll" axis="0 1 0"/>
        <joint name="finleft_pitch" pos="0 0.005 0" axis="1 0 0"/>
        <geom name="finleft" type="ellipsoid" pos="-0.015 0 0" size="0.02 0.015 0.001"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="fins_flap">
      <joint joint="finleft_roll" coef="-0.5"/>
      <joint joint="finright_roll" coef="0.5"/>
    </fixed>
    <fixed name="fins_sym" stiffness="1e-4">
      <joint joint="finleft_roll" coef="0.5"/>
      <joint joint="finright_roll" coef="0.5"/>
    </fixed>
  </tendon>

  <actuator>
    <position name="tail" joint="tail1" ctrlrange="-1 1" kp="5e-4"/>
    <position name="tail_twist" joint="tail_twist" ctrlrange="-1 1" kp="1e-4"/>
    <position name="fins_flap" tendon="fins_flap" ctrlrange="-1 1" kp="3e-4"/>
    <position name="finleft_pitch" joint="finleft_pitch" ctrlrange="-1 1" kp="1e-4"/>
    <position name="finright_pitch" joint="finright_pitch" ctrlrange="-1 1" kp="1e-4"/>
  </actuator>

  <!-- Not used by the tasks' observations; kept so sensordata matches dm_control's. -->
  <sensor>
    <velocimeter name="velocimeter" site="torso"/>
    <gyro name="gyro" site="torso"/>
  </sensor>
</mujoco>
