<mujoco model="sawyer">
  <!-- Collision-only copy of the Rethink Robotics Sawyer from MuJoCo Menagerie
       (Apache-2.0, see LICENSE and NOTICE beside this file). Removed: visual meshes and
       geoms, materials, the position actuators (sim-mujoco drives the joints through
       qfrc_applied) and the keyframe (the home posture is a sim-mujoco config field).
       Keep angle="radian": joint ranges below are in radians. -->
  <compiler angle="radian" autolimits="true"/>

  <option integrator="implicit"/>

  <default>
    <default class="sawyer">
      <joint axis="0 0 1"/>
      <default class="collision">
        <geom group="3" type="capsule" rgba="0.5 0.5 0.5 1"/>
        <default class="eef_collision">
          <geom type="cylinder"/>
        </default>
      </default>
      <site size="0.001" rgba="0.5 0.5 0.5 0.3" group="4"/>

      <default class="large_joint">
        <joint frictionloss="0.3" armature="1" damping="0.1"/>
      </default>
      <default class="medium_joint">
        <joint frictionloss="0.3" armature="1" damping="0.1"/>
      </default>
      <default class="small_joint">
        <joint frictionloss="0.1" armature="1" damping="0.1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 2" mode="trackcom"/>
    <body name="base" childclass="sawyer">
      <inertial mass="2.0687" pos="-0.0006241 -2.8025E-05 0.065404"
        fullinertia="0.0067599 0.0067877 0.0074031 -4.2024E-05 -6.1904E-07 1.5888E-05"/>
      <body name="right_l0" pos="0 0 0.08">
        <inertial mass="5.3213" pos="0.0243645 0.0109688 0.143631" quat="0.894821 0.0089945 -0.17028 0.412576"
          diaginertia="0.0651599 0.0510954 0.0186221"/>
        <joint name="right_j0" class="large_joint" range="-3.0503 3.0503"/>
        <geom class="collision" fromto="0 0 -0.005 0 0 0.25" size="0.07"/>
        <body name="head" pos="0 0 0.2965">
          <inertial mass="1.5795" pos="0.00532226 -2.65473e-05 0.1021"
            quat="0.999993 7.08384e-05 -0.00359812 -0.000626267" diaginertia="0.0118334 0.00827097 0.00496582"/>
          <geom class="collision" fromto="-0.005 0 0.02 -0.005 0 0.205" size="0.04"/>
          <geom class="collision" type="box" pos="0.025 0 0.1" size="0.01 0.13 0.08"/>
        </body>
        <body name="right_l1" pos="0.081 0.05 0.237" quat="1 -1 1 1">
          <inertial mass="4.505" pos="-0.0030849 -0.026811 0.092521" quat="0.424888 0.891987 0.132364 -0.0794294"
            diaginertia="0.0224339 0.0221624 0.00970971"/>
          <joint name="right_j1" class="large_joint" range="-3.8095 2.2736"/>
          <geom class="collision" fromto="0 0 -0.06 0 0 0.13" size="0.068"/>
          <body name="right_l2" pos="0 -0.14 0.1425" quat="1 1 0 0">
            <inertial mass="1.745" pos="-0.00016044 -0.014967 0.13582" quat="0.707831 -0.0524761 0.0516006 0.702537"
              diaginertia="0.0257928 0.025506 0.00292516"/>
            <joint name="right_j2" class="medium_joint" range="-3.0426 3.0426"/>
            <geom class="collision" fromto="0 0 -0.15 0 0 0.26" size="0.055"/>
            <body name="right_l3" pos="0 -0.042 0.26" quat="1 -1 0 0">
              <inertial mass="2.5097" pos="-0.0048135 -0.0281 -0.084154" quat="0.902999 0.385391 -0.0880901 0.168247"
                diaginertia="0.0102404 0.0096997 0.00369622"/>
              <joint name="right_j3" class="medium_joint" range="-3.0439 3.0439"/>
              <geom class="collision" fromto="0 0 -0.115 0 0 0.03" size="0.055"/>
              <body name="right_l4" pos="0 -0.125 -0.1265" quat="1 1 0 0">
                <inertial mass="1.1136" pos="-0.00188917 0.00689948 0.134095"
                  quat="0.803247 0.031244 -0.0298409 0.594077" diaginertia="0.0136555 0.0135498 0.00127385"/>
                <joint name="right_j4" class="small_joint" range="-2.9761 2.9761"/>
                <geom class="collision" fromto="0 0 -0.13 0 0 0.27" size="0.045"/>
                <body name="right_l5" pos="0 0.031 0.275" quat="1 -1 0 0">
                  <inertial mass="1.5625" pos="0.0061133 -0.023697 0.076416" quat="0.404076 0.9135 0.0473125 0.00158335"
                    diaginertia="0.00474131 0.00422857 0.00190672"/>
                  <joint name="right_j5" class="small_joint" range="-2.9761 2.9761"/>
                  <geom fromto="0 0 -0.02 0 0 0.1" size="0.045" class="collision"/>
                  <geom fromto="0 0 0.105 0 -0.082 0.105" size="0.045" class="collision"/>
                  <body name="right_l6" pos="0 -0.11 0.1053" quat="0.0616248 0.06163 -0.704416 0.704416">
                    <inertial mass="0.3292" pos="-8.0726e-06 0.0085838 -0.0049566"
                      quat="0.479044 0.515636 -0.513069 0.491321" diaginertia="0.000360268 0.000311078 0.000214984"/>
                    <joint name="right_j6" class="small_joint" range="-4.7124 4.7124"/>
                    <geom class="eef_collision" size="0.045 0.02"/>
                    <site name="attachment_site" pos="0 0 0.0245" quat="0 0 0 1"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="base" body2="right_l0"/>
  </contact>

</mujoco>
