<!--
  Rendering settings shared by every domain: a soft grey headlight, a near clipping plane at
  1% of the model extent and a 2048x2048 shadow map.
-->
<mujoco>
  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.8 0.8 0.8" specular="0.1 0.1 0.1"/>
    <map znear="0.01"/>
    <quality shadowsize="2048"/>
  </visual>
</mujoco>
