<!-- Maze task (paper Sec. V-A, Fig. 4 left): a rod end-effector at a fixed height escapes a
     2-D maze of corridors 4-5 cm wide. Task frame (site "task") at the rod tip's start; the
     table top is 3 cm below the tip, the walls 8 cm tall. Geometry in docs/TASKS.md.
     Generated coordinates: walls given in task-frame cm, written here in metres. -->
<mujoco model="maze-floating">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>
  <default>
    <default class="wall">
      <geom type="box" rgba="0.55 0.45 0.35 1" friction="1.0 0.005 0.0001"/>
    </default>
  </default>
  <worldbody>
    <light pos="0.07 0.2 1.2" dir="0 0 -1" directional="true"/>
    <geom name="table" type="box" pos="0.07 0.2 0.0600" size="0.3 0.35 0.01" rgba="0.8 0.8 0.8 1"/>
    <geom name="outer_bottom" class="wall" pos="0.0725 -0.0350 0.1100" size="0.1075 0.0050 0.04"/>
    <geom name="outer_left" class="wall" pos="-0.0300 0.1850 0.1100" size="0.0050 0.2250 0.04"/>
    <geom name="outer_right" class="wall" pos="0.1750 0.1850 0.1100" size="0.0050 0.2250 0.04"/>
    <geom name="outer_top" class="wall" pos="0.1025 0.4050 0.1100" size="0.0775 0.0050 0.04"/>
    <geom name="block_1" class="wall" pos="0.0975 0.0400 0.1100" size="0.0725 0.0700 0.04"/>
    <geom name="block_2" class="wall" pos="0.0525 0.2000 0.1100" size="0.0775 0.0500 0.04"/>
    <geom name="block_3" class="wall" pos="0.0975 0.3450 0.1100" size="0.0725 0.0550 0.04"/>
    <body name="rod" pos="0 0 0.1">
      <joint name="ee_x" type="slide" axis="1 0 0" damping="0"/>
      <joint name="ee_y" type="slide" axis="0 1 0" damping="0"/>
      <joint name="ee_z" type="slide" axis="0 0 1" damping="0"/>
      <geom name="rod" type="capsule" fromto="0 0 0.008 0 0 0.15" size="0.008" mass="0.3" rgba="0.2 0.3 0.8 1" friction="1.0 0.005 0.0001"/>
      <site name="ee" pos="0 0 0"/>
    </body>
    <site name="task" pos="0 0 0.1"/>
  </worldbody>
</mujoco>
