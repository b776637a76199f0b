<!-- Test scene for sim-mujoco: a floating rod end-effector (3 slides + yaw hinge). The task
     frame (site "task") is at the end-effector's start; a wall's face is at task x = 5 cm,
     so the rod (radius 1 cm) stops with its axis at task x = 4 cm. -->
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
    <site name="task" pos="0 0 0.2"/>
    <geom name="wall" type="box" pos="0.07 0 0.25" size="0.02 0.2 0.2"/>
  </worldbody>
</mujoco>
