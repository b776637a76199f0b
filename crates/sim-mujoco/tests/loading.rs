//! Loading, binding, noise statistics, gripper and object coordinates.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sim_mujoco::{
    FloatingEe, FloatingParams, GripperCommand, GripperParams, LoadError, Pose, Robot, Sawyer,
    SawyerParams, SimConfig, SimError, SimParams, Skill, World,
};

/// A floating end-effector without yaw, a finger on a position actuator, and a drawer.
const XML: &str = r#"
<mujoco>
  <worldbody>
    <body name="ee_body" pos="0 0 0.3">
      <joint name="ee_x" type="slide" axis="1 0 0"/>
      <joint name="ee_y" type="slide" axis="0 1 0"/>
      <joint name="ee_z" type="slide" axis="0 0 1"/>
      <geom type="sphere" size="0.01" mass="0.3"/>
      <site name="ee"/>
      <body name="finger" pos="0.02 0 0">
        <joint name="finger" type="slide" axis="1 0 0" range="0 0.02" damping="0.5"/>
        <geom type="box" size="0.003 0.003 0.003" mass="0.01" contype="0" conaffinity="0"/>
      </body>
    </body>
    <body name="drawer" pos="0.5 0 0">
      <joint name="drawer" type="slide" axis="1 0 0" range="0 0.3"/>
      <geom type="box" size="0.05 0.05 0.05" mass="1"/>
    </body>
  </worldbody>
  <actuator>
    <position name="grip" joint="finger" kp="20"/>
  </actuator>
</mujoco>"#;

fn world(params: SimParams) -> World<FloatingEe> {
    World::from_xml_str(XML, &FloatingParams::default(), params.check().unwrap()).unwrap()
}

#[test]
fn bad_mjcf_carries_mujocos_message() {
    let err = World::<FloatingEe>::from_xml_str(
        "<mujoco><worldbody><bogus/></worldbody></mujoco>",
        &FloatingParams::default(),
        SimConfig::default(),
    )
    .unwrap_err();
    match &err {
        LoadError::Mujoco {
            source_name,
            message,
        } => {
            assert_eq!(source_name, "<string>");
            assert!(message.contains("bogus"), "MuJoCo said: {message}");
        }
        other => panic!("expected MuJoCo's error, got {other:?}"),
    }
    assert!(err.to_string().contains("MuJoCo could not load"));

    let err = World::<FloatingEe>::from_xml_path(
        "/nonexistent/scene.xml",
        &FloatingParams::default(),
        SimConfig::default(),
    )
    .unwrap_err();
    assert!(
        matches!(&err, LoadError::Mujoco { source_name, message }
            if source_name.contains("nonexistent") && !message.is_empty()),
        "{err:?}"
    );
    let err = World::<FloatingEe>::from_xml_path(
        "scene\0.xml",
        &FloatingParams::default(),
        SimConfig::default(),
    )
    .unwrap_err();
    assert!(matches!(err, LoadError::Path(_)), "{err:?}");
}

#[test]
fn names_that_are_not_in_the_model_are_named_in_the_error() {
    let robot = FloatingParams {
        site: "tip".into(),
        ..FloatingParams::default()
    };
    let err = World::<FloatingEe>::from_xml_str(XML, &robot, SimConfig::default()).unwrap_err();
    assert!(
        matches!(&err, LoadError::MissingName { kind: "site", name, .. } if name == "tip"),
        "{err:?}"
    );
    let robot = FloatingParams {
        slides: ["ee_x".into(), "ee_y".into(), "nope".into()],
        ..FloatingParams::default()
    };
    let err = World::<FloatingEe>::from_xml_str(XML, &robot, SimConfig::default()).unwrap_err();
    assert!(
        matches!(&err, LoadError::MissingName { kind: "joint", .. }),
        "{err:?}"
    );
    // A Sawyer bound to a model without its joints.
    let err = World::<Sawyer>::from_xml_str(XML, &SawyerParams::default(), SimConfig::default())
        .unwrap_err();
    assert!(matches!(&err, LoadError::MissingName { .. }), "{err:?}");
    // A hinge where a slide is needed.
    let robot = FloatingParams {
        yaw_hinge: Some("finger".into()),
        ..FloatingParams::default()
    };
    let err = World::<FloatingEe>::from_xml_str(XML, &robot, SimConfig::default()).unwrap_err();
    assert!(
        matches!(
            &err,
            LoadError::JointType {
                expected: "hinge",
                ..
            }
        ),
        "{err:?}"
    );
    let p = SimParams {
        keyframe: Some("home".into()),
        ..SimParams::default()
    };
    let err =
        World::<FloatingEe>::from_xml_str(XML, &FloatingParams::default(), p.check().unwrap())
            .unwrap_err();
    assert!(
        matches!(
            &err,
            LoadError::MissingName {
                kind: "keyframe",
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn goal_noise_has_the_configured_statistics() {
    // 4000 draws: the standard error of the mean is 0.016 cm, of the standard deviation
    // about 0.011 cm; the bounds are over 4 standard errors.
    let w = world(SimParams::default());
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let goal = Pose::at([1.0, 2.0, 3.0]);
    let n = 4000;
    let mut sum = [0.0; 3];
    let mut sq = [0.0; 3];
    let mut cross = 0.0;
    for _ in 0..n {
        let g = w.noisy_goal(&goal, &mut rng);
        let e = [
            g.position_cm[0] - 1.0,
            g.position_cm[1] - 2.0,
            g.position_cm[2] - 3.0,
        ];
        for i in 0..3 {
            sum[i] += e[i];
            sq[i] += e[i] * e[i];
        }
        cross += e[0] * e[1];
        assert_eq!(g.yaw_rad, 0.0);
    }
    let n = n as f64;
    for i in 0..3 {
        let mean = sum[i] / n;
        let sd = (sq[i] / n - mean * mean).sqrt();
        assert!(mean.abs() < 0.07, "axis {i}: mean {mean}");
        assert!((sd - 1.0).abs() < 0.05, "axis {i}: sd {sd}");
    }
    assert!((cross / n).abs() < 0.07, "x-y covariance {}", cross / n);

    // sigma is a config field; execute draws the same goal as noisy_goal.
    let p = SimParams {
        skill: sim_mujoco::SkillParams {
            noise_sigma_cm: 0.25,
            ..Default::default()
        },
        ..SimParams::default()
    };
    let mut w = world(p);
    let expected = w.noisy_goal(&goal, &mut ChaCha8Rng::seed_from_u64(1));
    let out = w
        .execute(
            &Skill {
                goal,
                gripper: None,
            },
            &mut ChaCha8Rng::seed_from_u64(1),
            60.0,
        )
        .unwrap();
    assert_eq!(out.noisy_goal, expected);
    assert!((expected.position_cm[0] - 1.0).abs() < 1.5);
}

#[test]
fn state_has_objects_in_cm_and_no_yaw_without_a_hinge() {
    let p = SimParams {
        object_joints: vec!["drawer".into()],
        ..SimParams::default()
    };
    let mut w = world(p);
    w.data_mut().qpos_mut()[4] = 0.12; // drawer opened 12 cm (qpos: ee x y z, finger, drawer)
    w.refresh();
    let s = w.state();
    assert_eq!(s.yaw_rad, None);
    assert!((s.objects[0] - 12.0).abs() < 1e-12);
    assert_eq!(s.to_vec().len(), 4);
}

#[test]
fn gripper_commands_drive_the_actuators() {
    let mut w = world(SimParams::default());
    let err = w
        .execute_exact(
            &Skill {
                goal: Pose::at([0.0, 0.0, 30.0]),
                gripper: Some(GripperCommand::Close),
            },
            60.0,
        )
        .unwrap_err();
    assert_eq!(err, SimError::NoGripper);

    let p = SimParams {
        gripper: Some(GripperParams {
            actuators: vec!["grip".into()],
            open: 0.0,
            closed: 0.015,
        }),
        ..SimParams::default()
    };
    let mut w = world(p);
    let skill = Skill {
        goal: Pose::at([1.0, 0.0, 30.0]),
        gripper: Some(GripperCommand::Close),
    };
    w.execute_exact(&skill, 60.0).unwrap();
    assert_eq!(w.data().ctrl()[0], 0.015);
    let finger = w.data().qpos()[3];
    assert!((finger - 0.015).abs() < 0.002, "finger at {finger}");
}

#[test]
fn sawyer_asset_keeps_radian_joint_ranges() {
    let w = World::<Sawyer>::from_xml_path(
        sim_mujoco::sawyer_xml_path(),
        &SawyerParams::default(),
        SimConfig::default(),
    )
    .unwrap();
    let m = w.data().model();
    // right_j1's range is [-3.8095, 2.2736] rad; read as degrees it would be 0.066 wide.
    let range = m.jnt_range()[1];
    assert!((range[0] + 3.8095).abs() < 1e-9 && (range[1] - 2.2736).abs() < 1e-9);
    assert_eq!(m.ffi().nmesh, 0);
    assert_eq!(m.ffi().nu, 0);
    // Home posture: no contacts, the flange points down.
    assert_eq!(w.data().ffi().ncon, 0);
    let z = w.data().site_xmat()[w.robot().site()];
    assert!(z[8] < -0.99, "flange z axis {z:?}");
}

#[test]
fn worlds_can_move_to_worker_threads() {
    fn assert_send<T: Send>() {}
    assert_send::<World<FloatingEe>>();
    assert_send::<World<Sawyer>>();
}
