<!--
  Finger: a two-link planar finger (proximal and distal phalanges, position-limited hinges)
  that flicks a free-spinning body, a hinged pair of capsules with a tip site. Gravity is off.
  All observations are sensor readings, which makes finite differencing straightforward.
-->
<mujoco model="finger">
  <include file="./common/visual.xml"/>
  <include file="./common/skybox.xml"/>
  <include file="./common/materials.xml"/>

  <option timestep="0.01" cone="elliptic" iterations="200">
    <flag gravity="disable"/>
  </option>

  <default>
    <!-- Soft, quickly yielding contacts everywhere. -->
    <geom solimp="0 0.9 0.01" solref="0.02 1"/>
    <!-- Hinges turn about -y, so positive angles curl the finger the intuitive way. -->
    <joint type="hinge" axis="0 -1 0"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
    <default class="finger">
      <joint limited="true" damping="2.5"/>
      <site type="ellipsoid" size="0.025 0.03 0.025" material="site" group="3"/>
    </default>
  </default>

  <worldbody>
    <light name="light" pos="0 0 2" directional="true" diffuse="0.6 0.6 0.6" specular="0.3 0.3 0.3"/>
    <camera name="cam0" pos="0 -1 0.8" xyaxes="1 0 0 0 1 2"/>
    <camera name="cam1" pos="0 -1 0.4" xyaxes="1 0 0 0 0 1"/>
    <geom name="ground" type="plane" pos="0 0 0" size="0.6 0.2 10" material="grid"/>
    <!-- The goal for the spinner's tip (turn tasks move and resize it at reset). -->
    <site name="target" type="sphere" pos="0 0 0.4" size="0.03" material="target"/>

    <!-- The finger, hanging down from its base; ref="-90" makes qpos 0 point sideways. -->
    <body name="proximal" pos="-0.2 0 0.4" childclass="finger">
      <joint name="proximal" range="-110 110" ref="-90"/>
      <geom name="proximal_decoration" type="cylinder" fromto="0 -0.033 0 0 0.033 0" size="0.034"
            material="decoration"/>
      <geom name="proximal" type="capsule" fromto="0 0 0 0 0 -0.17" size="0.03" material="self"/>

      <body name="distal" pos="0 0 -0.18" childclass="finger">
        <joint name="distal" range="-110 110"/>
        <!-- The distal link does not collide; only its rounded tip does. -->
        <geom name="distal" type="capsule" fromto="0 0 0 0 0 -0.16" size="0.028" contype="0"
              conaffinity="0" material="self"/>
        <geom name="fingertip" type="capsule" fromto="0 0 -0.13 0 0 -0.161" size="0.03"
              material="effector"/>
        <!-- Touch sensor zones on either face of the tip. -->
        <site name="touchtop" pos="0.01 0 -0.17"/>
        <site name="touchbottom" pos="-0.01 0 -0.17"/>
      </body>
    </body>

    <!-- The spinner: a passive hinge with friction and damping. -->
    <body name="spinner" pos="0.2 0 0.4">
      <joint name="hinge" damping="0.5" frictionloss="0.1"/>
      <geom name="cap1" type="capsule" pos="0.02 0 0" size="0.04 0.09" material="self"/>
      <geom name="cap2" type="capsule" pos="-0.02 0 0" size="0.04 0.09" material="self"/>
      <geom name="spinner_decoration" type="cylinder" fromto="0 -0.045 0 0 0.045 0" size="0.02"
            material="decoration"/>
      <site name="tip" type="sphere" pos="0 0 0.13" size="0.02" material="target"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="proximal" joint="proximal" gear="30"/>
    <motor name="distal" joint="distal" gear="15"/>
  </actuator>

  <sensor>
    <jointpos name="proximal" joint="proximal"/>
    <jointpos name="distal" joint="distal"/>
    <jointvel name="proximal_velocity" joint="proximal"/>
    <jointvel name="distal_velocity" joint="distal"/>
    <jointvel name="hinge_velocity" joint="hinge"/>
    <framepos name="tip" objtype="site" objname="tip"/>
    <framepos name="target" objtype="site" objname="target"/>
    <framepos name="spinner" objtype="xbody" objname="spinner"/>
    <touch name="touchtop" site="touchtop"/>
    <touch name="touchbottom" site="touchbottom"/>
    <framepos name="touchtop_pos" objtype="site" objname="touchtop"/>
    <framepos name="touchbottom_pos" objtype="site" objname="touchbottom"/>
  </sensor>
</mujoco>
