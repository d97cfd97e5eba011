<!--
  The suite's palette. Every domain includes this file, so the order below is the material
  order of every model. The *_default / *_highlight pairs let task code recolour a part on an
  event (e.g. a reward) by swapping material colours.
-->
<mujoco>
  <asset>
    <!-- Floor: a dark blue checkerboard with lighter cell edges, one tile per world unit. -->
    <texture name="grid" type="2d" builtin="checker" width="300" height="300"
             rgb1="0.1 0.2 0.3" rgb2="0.2 0.3 0.4" mark="edge" markrgb="0.2 0.3 0.4"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.2"/>

    <!-- The agent's body (orange-brown) and its end effectors (darker orange). -->
    <material name="self" rgba="0.7 0.5 0.3 1"/>
    <material name="self_default" rgba="0.7 0.5 0.3 1"/>
    <material name="self_highlight" rgba="0 0.5 0.3 1"/>
    <material name="effector" rgba="0.7 0.4 0.2 1"/>
    <material name="effector_default" rgba="0.7 0.4 0.2 1"/>
    <material name="effector_highlight" rgba="0 0.5 0.3 1"/>

    <!-- Non-physical decoration (pivots, rails, walls) and eyes. -->
    <material name="decoration" rgba="0.3 0.5 0.7 1"/>
    <material name="eye" rgba="0 0.2 1 1"/>

    <!-- Targets (reddish; the highlight is translucent) and translucent grey sites. -->
    <material name="target" rgba="0.6 0.3 0.3 1"/>
    <material name="target_default" rgba="0.6 0.3 0.3 1"/>
    <material name="target_highlight" rgba="0.6 0.3 0.3 0.4"/>
    <material name="site" rgba="0.5 0.5 0.5 0.3"/>
  </asset>
</mujoco>
