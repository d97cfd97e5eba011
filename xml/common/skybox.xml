<!--
  The sky: a gradient from light blue (top) to black, sprinkled with white dots (1% of the
  pixels, MuJoCo's default). MuJoCo 2.2 places the dots with the C library's rand() after
  seeding it with srand(123) at the start of each compile, so the stars never change.
-->
<mujoco>
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" width="800" height="800"
             rgb1="0.4 0.6 0.8" rgb2="0 0 0" mark="random" markrgb="1 1 1"/>
  </asset>
</mujoco>
