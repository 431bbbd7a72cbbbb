<!-- A stag: a large brown cylinder with a red marker ring. Visual only: robots drive onto it. -->
<mujoco model="stag">
  <worldbody>
    <body name="stag">
      <geom name="body" type="cylinder" size="0.10 0.04" pos="0 0 0.04" contype="0" conaffinity="0"
            group="1" rgba="0.55 0.33 0.14 1"/>
      <geom name="ring" type="cylinder" size="0.125 0.004" pos="0 0 0.004" contype="0" conaffinity="0"
            group="1" rgba="0.85 0.10 0.10 1"/>
      <geom name="antler_left" type="capsule" fromto="0 0.03 0.08 -0.03 0.07 0.14" size="0.008"
            contype="0" conaffinity="0" group="1" rgba="0.35 0.20 0.08 1"/>
      <geom name="antler_right" type="capsule" fromto="0 -0.03 0.08 -0.03 -0.07 0.14" size="0.008"
            contype="0" conaffinity="0" group="1" rgba="0.35 0.20 0.08 1"/>
    </body>
  </worldbody>
</mujoco>
