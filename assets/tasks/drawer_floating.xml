<!-- Drawer task (paper Sec. V-A, Fig. 4 right), floating parallel gripper.
     Generated (parameters: L=5.5 kp=10000.0 fl=3.0 mu_pad=1.0 hrange=0.7 cb=0.5 fopen=0.025 flen=2.3); coordinates are written
     in metres, the comments use task-frame centimetres.

     Task frame (site "task"): origin at the centre of the handle's grip bar with the handle up
     and the drawer closed; x along the bar (parallel to the drawer front), y towards the
     cabinet (the drawer opens towards -y), z up. The gripper's site "ee" is the centre of its
     palm; the fingers reach from 0.5 to 2.8 cm in front of it (+y) and close along z.

     Drawer: slides along -y (joint "drawer", slide, reported in cm = the opening, 0 closed,
     range 0..20 cm, friction loss 3.0 N). Its front face is at y = 6.0; the handle is a lever on a
     hinge (joint "handle", axis +x at (0, 5.5, 0), reported in rad, 0 = up, positive = grip
     pulled down, range 0..0.7, sprung back up). The grip bar (radius 0.6 cm, along x) sits 5.5 cm in
     front of the hinge on two arms.
     Latch: a tooth on the left arm (x = -4.3, 2.6 to 3.2 cm in front of the hinge, 0.9 cm tall
     above the arm); with the handle up it sits 0.3 cm behind the lip of a catch bracket fixed to
     the cabinet (lip: y = 1.0 to 2.0, bottom at z = 0.5), so the drawer cannot open more than
     0.3 cm. Pulling the handle down past about 0.26 rad (grip bar 1.4 cm lower) lowers the tooth
     under the lip and frees the drawer; after about 2 cm of opening the tooth is past the lip.
     Fingers: position actuators (kp 10000 N/m, force limit 25 N), "open" 2.5 cm out each, "closed"
     0.25 cm inside the bar's surface (squeeze about 25 N), pad friction 1.0; elliptic friction
     cones with impratio 10 (MuJoCo's advice for grasping: the default pyramidal, soft cone lets
     a squeezed bar creep out under a steady pull).
     Collision groups: gripper (contype 1, conaffinity 7) touches everything; drawer and handle
     (1, 1 / 1, 5) touch the gripper, the handle's tooth touches the catch (4, 4); the cabinet
     (2, 2) touches only the gripper, so the drawer slides on its joint alone.
-->
<mujoco model="drawer-floating">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" cone="elliptic" impratio="10"/>
  <default>
    <default class="cabinet">
      <geom type="box" contype="2" conaffinity="2" rgba="0.55 0.42 0.3 1" friction="0.5 0.005 0.0001"/>
    </default>
    <default class="drawer">
      <geom type="box" contype="1" conaffinity="1" rgba="0.7 0.55 0.4 1" friction="0.5 0.005 0.0001"/>
    </default>
    <default class="handle">
      <geom contype="1" conaffinity="5" rgba="0.3 0.3 0.32 1" friction="0.5 0.005 0.0001"/>
    </default>
    <default class="gripper">
      <geom type="box" contype="1" conaffinity="7" rgba="0.2 0.3 0.8 1" friction="1.0 0.005 0.0001"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 -0.3 1.2" dir="0 0.3 -1" directional="true"/>
    <site name="task" pos="0.0000 0.0000 0.3000"/>
    <!-- cabinet around the drawer opening (x -12..12, z -14..4 at the face y = 6.0) -->
    <geom name="cab_top" class="cabinet" pos="0.0000 0.2100 0.3500" size="0.1300 0.1500 0.0100"/>
    <geom name="cab_bottom" class="cabinet" pos="0.0000 0.2100 0.1500" size="0.1300 0.1500 0.0100"/>
    <geom name="cab_left" class="cabinet" pos="-0.1300 0.2100 0.2500" size="0.0100 0.1500 0.1100"/>
    <geom name="cab_right" class="cabinet" pos="0.1300 0.2100 0.2500" size="0.0100 0.1500 0.1100"/>
    <geom name="cab_back" class="cabinet" pos="0.0000 0.3650 0.2500" size="0.1300 0.0050 0.1100"/>
    <!-- catch bracket: arm from the cabinet face over the hinge, lip down in front of the tooth -->
    <geom name="catch_arm" class="cabinet" pos="-0.0430 0.0350 0.3250" size="0.0070 0.0250 0.0050"/>
    <geom name="catch_lip" type="box" contype="4" conaffinity="4" rgba="0.25 0.25 0.25 1" friction="0.3 0.005 0.0001" pos="-0.0430 0.0150 0.3175" size="0.0070 0.0050 0.0125"/>
    <body name="drawer" pos="0.0000 0.0600 0.3000">
      <joint name="drawer" type="slide" axis="0 -1 0" range="0 0.2" frictionloss="3.0" damping="10" armature="0.1"/>
      <geom name="drawer_front" class="drawer" pos="0.0000 0.0050 -0.0500" size="0.1180 0.0050 0.0850" mass="0.5"/>
      <geom name="drawer_bottom" class="drawer" pos="0.0000 0.1400 -0.1300" size="0.1150 0.1300 0.0050" mass="0.5"/>
      <geom name="drawer_left" class="drawer" pos="-0.1130 0.1400 -0.0900" size="0.0050 0.1300 0.0350" mass="0.2"/>
      <geom name="drawer_right" class="drawer" pos="0.1130 0.1400 -0.0900" size="0.0050 0.1300 0.0350" mass="0.2"/>
      <geom name="drawer_back" class="drawer" pos="0.0000 0.2650 -0.0900" size="0.1150 0.0050 0.0350" mass="0.2"/>
      <body name="handle" pos="0.0000 -0.0050 0.0000">
        <joint name="handle" type="hinge" axis="1 0 0" range="0 0.7" stiffness="0.6" springref="-0.3" damping="0.02" armature="0.0005"/>
        <geom name="handle_bar" class="handle" type="capsule" fromto="-0.0400 -0.0550 0.0000 0.0400 -0.0550 0.0000" size="0.006" mass="0.05"/>
        <geom name="handle_arm_l" class="handle" type="box" pos="-0.0430 -0.0275 0.0000" size="0.0030 0.0275 0.0030" mass="0.02"/>
        <geom name="handle_arm_r" class="handle" type="box" pos="0.0430 -0.0275 0.0000" size="0.0030 0.0275 0.0030" mass="0.02"/>
        <geom name="handle_pivot" class="handle" type="capsule" fromto="-0.0460 0.0000 0.0000 0.0460 0.0000 0.0000" size="0.003" mass="0.01"/>
        <geom name="latch_tooth" class="handle" type="box" pos="-0.0430 -0.0290 0.0075" size="0.0030 0.0030 0.0045" mass="0.01" rgba="0.8 0.2 0.2 1"/>
      </body>
    </body>
    <body name="gripper" pos="0.0000 -0.0900 0.3000">
      <joint name="ee_x" type="slide" axis="1 0 0"/>
      <joint name="ee_y" type="slide" axis="0 1 0"/>
      <joint name="ee_z" type="slide" axis="0 0 1"/>
      <site name="ee" pos="0 0 0"/>
      <geom name="palm" class="gripper" pos="0 0 0" size="0.0150 0.0050 0.0400" mass="0.4"/>
      <geom name="wrist" class="gripper" pos="0.0000 -0.0300 0.0000" size="0.0100 0.0250 0.0100" mass="0.1"/>
      <body name="finger_top" pos="0.0000 0.0000 0.0085">
        <joint name="finger_top" type="slide" axis="0 0 1" range="-0.015 0.03" damping="50" armature="0.02"/>
        <geom name="finger_top" class="gripper" pos="0.0000 0.0165 0.0000" size="0.0100 0.0115 0.0025" mass="0.1" rgba="0.15 0.15 0.2 1"/>
      </body>
      <body name="finger_bot" pos="0.0000 0.0000 -0.0085">
        <joint name="finger_bot" type="slide" axis="0 0 -1" range="-0.015 0.03" damping="50" armature="0.02"/>
        <geom name="finger_bot" class="gripper" pos="0.0000 0.0165 0.0000" size="0.0100 0.0115 0.0025" mass="0.1" rgba="0.15 0.15 0.2 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="finger_top" joint="finger_top" kp="10000.0" ctrlrange="-0.015 0.03" forcerange="-25 25"/>
    <position name="finger_bot" joint="finger_bot" kp="10000.0" ctrlrange="-0.015 0.03" forcerange="-25 25"/>
  </actuator>
</mujoco>
