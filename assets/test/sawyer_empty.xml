<!-- Test scene for sim-mujoco: the collision-only Sawyer alone. -->
<mujoco model="sawyer-empty">
  <include file="../sawyer/sawyer.xml"/>
</mujoco>
