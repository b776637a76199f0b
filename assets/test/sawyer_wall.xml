<!-- Test scene for sim-mujoco: the collision-only Sawyer. The task frame (site "task") is at
     the flange site in the home posture; a low wall's face is at task x = 8.5 cm, so the flange
     cylinder (radius 4.5 cm) stops the site at task x = 4 cm, as in floating_wall.xml. The
     wall's top is 2.5 cm above the site, halfway up the cylinder and below the wrist link,
     which would otherwise hit it first. -->
<mujoco model="sawyer-wall">
  <include file="../sawyer/sawyer.xml"/>
  <worldbody>
    <site name="task" pos="0.449598 0.1603 0.215754"/>
    <geom name="wall" type="box" pos="0.554598 0.1603 0.128254" size="0.02 0.2 0.1125"/>
  </worldbody>
</mujoco>
