<!--
  Planar manipulator: a four-link arm (root, shoulder, elbow, wrist) in the x-z plane with a
  two-finger hand, among props: a ball and a peg (free in the plane), a slot and a cup
  (fixed receptacles), and translucent "ghost" targets for the ball and the peg.

  The hand's fingers (thumb and finger, each with a fingertip) are coupled: one actuator
  drives the "grasp" tendon (their mean angle) and an equality keeps the "coupling" tendon
  (their difference) at zero, so the fingers close symmetrically.

  bring_ball compiles this file without the peg, its target and the receptacles
  (dmc::models::manipulator_bring_ball).
-->
<mujoco model="planar manipulator">
  <include file="./common/visual.xml"/>
  <include file="./common/skybox.xml"/>
  <include file="./common/materials.xml"/>

  <asset>
    <!-- Backdrop: flat blue-grey with white speckles. -->
    <texture name="background" type="2d" builtin="flat" width="800" height="800" rgb1="0.2 0.3 0.4"
             mark="random" markrgb="1 1 1"/>
    <material name="background" texture="background" texrepeat="1 1" texuniform="true"/>
  </asset>

  <visual>
    <map shadowclip="0.5"/>
    <quality shadowsize="2048"/>
  </visual>

  <option timestep="0.001" cone="elliptic"/>

  <default>
    <!-- Stiff contacts and joint limits. -->
    <geom friction="0.7" solimp="0.9 0.97 0.001" solref="0.005 1"/>
    <joint solimplimit="0 0.99 0.01" solreflimit="0.005 1"/>
    <general ctrllimited="true"/>
    <tendon width="0.01"/>
    <site size="0.003 0.003 0.003" material="site" group="3"/>

    <!-- Arm links: capsules of density 500 on limited hinges about -y. -->
    <default class="arm">
      <geom type="capsule" density="500" material="self"/>
      <joint type="hinge" pos="0 0 0" axis="0 -1 0" limited="true"/>
      <!-- Fingers: thin capsules; their touch zones are boxes in group 4. -->
      <default class="hand">
        <joint damping="0.5" range="-10 60"/>
        <geom size="0.008"/>
        <site type="box" pos="0.022 0 -0.002" euler="0 15 0" size="0.018 0.005 0.005" group="4"/>
        <!-- Fingertips: two small spheres each, on a weak spring. -->
        <default class="fingertip">
          <geom type="sphere" size="0.008" material="effector"/>
          <joint damping="0.01" stiffness="0.01" range="-40 20"/>
          <site pos="0.003 0 0.003" euler="0 0 0" size="0.012 0.005 0.008" group="4"/>
        </default>
      </default>
    </default>

    <default class="object">
      <geom material="self"/>
    </default>
    <!-- Receptacles are frictionless. -->
    <default class="obstacle">
      <geom friction="0" material="decoration"/>
    </default>
    <!-- Targets are seen but never touched. -->
    <default class="ghost">
      <geom contype="0" conaffinity="0" material="target"/>
    </default>
  </default>

  <worldbody>
    <!-- The arena: floor, two walls leaning in at 45 degrees, and a backdrop. -->
    <light name="light" pos="0 0 1" directional="true" diffuse="0.6 0.6 0.6" specular="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" pos="0 0 0" size="0.4 0.2 10" material="grid"/>
    <geom name="wall1" type="plane" pos="-0.682843 0 0.282843" zaxis="1 0 1" size="0.4 0.2 10"
          material="grid"/>
    <geom name="wall2" type="plane" pos="0.682843 0 0.282843" zaxis="-1 0 1" size="0.4 0.2 10"
          material="grid"/>
    <geom name="background" type="plane" pos="0 0.2 0.5" zaxis="0 -1 0" size="1 0.5 10"
          material="background"/>
    <!-- A long lens far away: nearly orthographic. -->
    <camera name="fixed" pos="0 -16 0.4" xyaxes="1 0 0 0 0 1" fovy="4"/>

    <!-- The arm, mounted 0.4 m above the floor. -->
    <geom name="arm_root" type="cylinder" fromto="0 -0.022 0.4 0 0.022 0.4" size="0.024"
          contype="0" conaffinity="0" material="decoration"/>
    <body name="upper_arm" pos="0 0 0.4" childclass="arm">
      <joint name="arm_root" limited="false" damping="2"/>
      <geom name="upper_arm" fromto="0 0 0 0 0 0.18" size="0.02"/>
      <body name="middle_arm" pos="0 0 0.18" childclass="arm">
        <joint name="arm_shoulder" range="-160 160" damping="1.5"/>
        <geom name="middle_arm" fromto="0 0 0 0 0 0.15" size="0.017"/>
        <body name="lower_arm" pos="0 0 0.15">
          <joint name="arm_elbow" range="-160 160" damping="1"/>
          <geom name="lower_arm" fromto="0 0 0 0 0 0.12" size="0.014"/>
          <body name="hand" pos="0 0 0.12">
            <joint name="arm_wrist" range="-140 140" damping="0.5"/>
            <geom name="hand" fromto="0 0 0 0 0 0.03" size="0.011"/>
            <geom name="palm1" class="hand" fromto="0 0 0.03 0.03 0 0.045"/>
            <geom name="palm2" class="hand" fromto="0 0 0.03 -0.03 0 0.045"/>
            <site name="grasp" pos="0 0 0.065"/>
            <site name="palm_touch" type="box" pos="0 0 0.043" size="0.025 0.005 0.008" group="4"/>
            <!-- The point between the fingertips, as a tiny body with a hand camera. -->
            <body name="pinch site" pos="0 0 0.090">
              <site name="pinch"/>
              <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-12 1e-12 1e-12"/>
              <camera name="hand" pos="0 -0.3 0" xyaxes="1 0 0 0 0 1" mode="track"/>
            </body>

            <body name="thumb" pos="0.03 0 0.045" euler="0 -90 0" childclass="hand">
              <joint name="thumb"/>
              <geom name="thumb1" fromto="0 0 0 0.02 0 -0.01" size="0.007"/>
              <geom name="thumb2" fromto="0.02 0 -0.01 0.04 0 -0.01" size="0.007"/>
              <site name="thumb_touch" group="4"/>
              <body name="thumbtip" pos="0.05 0 -0.01" childclass="fingertip">
                <joint name="thumbtip"/>
                <geom name="thumbtip1" pos="-0.003 0 0"/>
                <geom name="thumbtip2" pos="0.003 0 0"/>
                <site name="thumbtip_touch" group="4"/>
              </body>
            </body>

            <!-- The finger: the thumb turned about z by 180 degrees. -->
            <body name="finger" pos="-0.03 0 0.045" euler="0 90 180" childclass="hand">
              <joint name="finger"/>
              <geom name="finger1" fromto="0 0 0 0.02 0 -0.01" size="0.007"/>
              <geom name="finger2" fromto="0.02 0 -0.01 0.04 0 -0.01" size="0.007"/>
              <site name="finger_touch"/>
              <body name="fingertip" pos="0.05 0 -0.01" childclass="fingertip">
                <joint name="fingertip"/>
                <geom name="fingertip1" pos="-0.003 0 0"/>
                <geom name="fingertip2" pos="0.003 0 0"/>
                <site name="fingertip_touch"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- Props, each free in the plane: x and z slides (ref = start) and a pitch hinge. -->
    <body name="ball" pos="0.4 0 0.4" childclass="object">
      <joint name="ball_x" type="slide" axis="1 0 0" ref="0.4"/>
      <joint name="ball_z" type="slide" axis="0 0 1" ref="0.4"/>
      <joint name="ball_y" type="hinge" axis="0 1 0"/>
      <geom name="ball" type="sphere" size="0.022"/>
      <site name="ball" type="sphere"/>
    </body>

    <body name="peg" pos="-0.4 0 0.4" childclass="object">
      <joint name="peg_x" type="slide" axis="1 0 0" ref="-0.4"/>
      <joint name="peg_z" type="slide" axis="0 0 1" ref="0.4"/>
      <joint name="peg_y" type="hinge" axis="0 1 0"/>
      <geom name="blade" type="capsule" fromto="0 0 -0.013 0 0 -0.113" size="0.005"/>
      <geom name="guard" type="capsule" fromto="-0.017 0 -0.043 0.017 0 -0.043" size="0.005"/>
      <body name="pommel" pos="0 0 -0.013">
        <geom name="pommel" type="sphere" size="0.009"/>
      </body>
      <site name="peg" type="box" pos="0 0 -0.063"/>
      <site name="peg_pinch" type="box" pos="0 0 -0.025"/>
      <site name="peg_grasp" type="box" pos="0 0 0"/>
      <site name="peg_tip" type="box" pos="0 0 -0.113"/>
    </body>

    <!-- Receptacles: a tilted slot for the peg and a tilted cup for the ball. -->
    <body name="slot" pos="-0.405 0 0.2" euler="0 20 0" childclass="obstacle">
      <geom name="slot_0" type="box" pos="-0.0252 0 -0.083" size="0.0198 0.01 0.035"/>
      <geom name="slot_1" type="box" pos="0.0252 0 -0.083" size="0.0198 0.01 0.035"/>
      <geom name="slot_2" type="box" pos="0 0 -0.138" size="0.045 0.01 0.02"/>
      <site name="slot" type="box" pos="0 0 0"/>
      <site name="slot_end" type="box" pos="0 0 -0.05"/>
    </body>

    <body name="cup" pos="0.3 0 0.4" euler="0 -15 0" childclass="obstacle">
      <geom name="cup_0" type="capsule" fromto="-0.03 0 0.06 -0.03 0 -0.015" size="0.008"/>
      <geom name="cup_1" type="capsule" fromto="-0.03 0 -0.015 0 0 -0.04" size="0.008"/>
      <geom name="cup_2" type="capsule" fromto="0 0 -0.04 0.03 0 -0.015" size="0.008"/>
      <geom name="cup_3" type="capsule" fromto="0.03 0 -0.015 0.03 0 0.06" size="0.008"/>
      <site name="cup" size="0.005"/>
    </body>

    <!-- Targets, 1 mm behind the plane of motion. -->
    <body name="target_ball" pos="0.4 0.001 0.4" childclass="ghost">
      <geom name="target_ball" type="sphere" size="0.02"/>
      <site name="target_ball" type="sphere"/>
    </body>

    <body name="target_peg" pos="-0.2 0.001 0.4" childclass="ghost">
      <geom name="target_blade" type="capsule" fromto="0 0 -0.013 0 0 -0.113" size="0.005"/>
      <geom name="target_guard" type="capsule" fromto="-0.017 0 -0.043 0.017 0 -0.043" size="0.005"/>
      <geom name="target_pommel" type="sphere" pos="0 0 -0.013" size="0.009"/>
      <site name="target_peg" type="box" pos="0 0 -0.063"/>
      <site name="target_peg_pinch" type="box" pos="0 0 -0.025"/>
      <site name="target_peg_grasp" type="box" pos="0 0 0"/>
      <site name="target_peg_tip" type="box" pos="0 0 -0.113"/>
    </body>
  </worldbody>

  <tendon>
    <fixed name="grasp">
      <joint joint="thumb" coef="0.5"/>
      <joint joint="finger" coef="0.5"/>
    </fixed>
    <fixed name="coupling">
      <joint joint="thumb" coef="-0.5"/>
      <joint joint="finger" coef="0.5"/>
    </fixed>
  </tendon>

  <equality>
    <tendon name="coupling" tendon1="coupling" solimp="0.95 0.99 0.001" solref="0.005 0.5"/>
  </equality>

  <sensor>
    <touch name="palm_touch" site="palm_touch"/>
    <touch name="finger_touch" site="finger_touch"/>
    <touch name="thumb_touch" site="thumb_touch"/>
    <touch name="fingertip_touch" site="fingertip_touch"/>
    <touch name="thumbtip_touch" site="thumbtip_touch"/>
  </sensor>

  <actuator>
    <motor name="root" joint="arm_root" gear="12" ctrlrange="-1 1"/>
    <motor name="shoulder" joint="arm_shoulder" gear="8" ctrlrange="-1 1"/>
    <motor name="elbow" joint="arm_elbow" gear="4" ctrlrange="-1 1"/>
    <motor name="wrist" joint="arm_wrist" gear="2" ctrlrange="-1 1"/>
    <motor name="grasp" tendon="grasp" gear="2" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
