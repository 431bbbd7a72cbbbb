<!-- A hare: a small sand-coloured box with two ears. Visual only: robots drive onto it. -->
<mujoco model="hare">
  <worldbody>
    <body name="hare">
      <geom name="body" type="box" size="0.05 0.035 0.025" pos="0 0 0.025" contype="0" conaffinity="0"
            group="1" rgba="0.85 0.72 0.35 1"/>
      <geom name="ear_left" type="box" size="0.008 0.005 0.025" pos="0.035 0.015 0.07" contype="0"
            conaffinity="0" group="1" rgba="0.95 0.85 0.55 1"/>
      <geom name="ear_right" type="box" size="0.008 0.005 0.025" pos="0.035 -0.015 0.07" contype="0"
            conaffinity="0" group="1" rgba="0.95 0.85 0.55 1"/>
    </body>
  </worldbody>
</mujoco>
