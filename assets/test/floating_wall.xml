<!-- Test scene for sim-mujoco: a floating rod end-effector (3 slides + yaw hinge) in front of
     a wall whose face is at x = 0.11 m (the rod's axis stops at x = 0.10 m). -->
<mujoco model="floating-wall">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <light pos="0 0 1"/>
    <body name="rod" pos="0 0 0.2">
      <joint name="ee_x" type="slide" axis="1 0 0"/>
      <joint name="ee_y" type="slide" axis="0 1 0"/>
      <joint name="ee_z" type="slide" axis="0 0 1"/>
      <joint name="ee_yaw" type="hinge" axis="0 0 1"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0 0 0.1" size="0.01" mass="0.5"/>
      <geom name="handle" type="box" pos="0 0 0.1" size="0.005 0.03 0.005" mass="0.1"/>
      <site name="ee"/>
    </body>
    <geom name="wall" type="box" pos="0.13 0 0.25" size="0.02 0.2 0.2"/>
  </worldbody>
</mujoco>
