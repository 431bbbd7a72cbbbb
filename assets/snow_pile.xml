<!-- A snow pile: a white mound. Visual only (contype/conaffinity 0): robots drive onto it. -->
<mujoco model="snow_pile">
  <worldbody>
    <body name="pile">
      <geom name="mound" type="ellipsoid" size="0.11 0.11 0.035" pos="0 0 0" contype="0" conaffinity="0"
            group="1" rgba="0.96 0.97 1.0 1"/>
      <geom name="cap" type="sphere" size="0.05" pos="0.02 -0.01 0.03" contype="0" conaffinity="0"
            group="1" rgba="0.90 0.93 0.98 1"/>
    </body>
  </worldbody>
</mujoco>
