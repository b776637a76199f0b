//! The shipped tasks: they load, the noise-free demonstration reaches the goal, and a seeded
//! batch of noisy episodes gives the same outcomes twice (on different thread counts), on the
//! floating end-effector and on the Sawyer.

use std::path::Path;

use experiments::calibrate::calibrate;
use experiments::task::{Task, TaskError};
use funnel_core::SkillEnvironment;

const TASKS: [&str; 3] = ["maze", "keyhole", "drawer"];

#[test]
fn noise_free_demonstrations_reach_the_goal() {
    for name in TASKS {
        let task = Task::named(name).unwrap().with_noise(0.0).unwrap();
        let out = calibrate(|| task.floating_env(), 1, 0).unwrap();
        assert!(out[0].success, "{name}: {:?}", out[0]);
    }
}

/// `episodes` seeded noisy episodes of every task on one robot give identical outcomes on one
/// and two threads, and the noise really acts (not every episode ends in the same state).
fn seeded_batches_repeat<R: sim_mujoco::Robot>(
    make: impl Fn(&Task) -> Result<experiments::task::TaskEnv<R>, TaskError> + Sync,
    episodes: usize,
) {
    for name in TASKS {
        let task = Task::named(name).unwrap();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| calibrate(|| make(&task), episodes, 5).unwrap())
        };
        let a = run(1);
        let b = run(2);
        assert_eq!(a, b, "{name}");
        assert!(a.windows(2).any(|w| w[0].final_s != w[1].final_s), "{name}");
    }
}

#[test]
fn seeded_noisy_batches_repeat_exactly_on_any_thread_count() {
    seeded_batches_repeat(Task::floating_env, 12);
}

#[test]
fn every_task_has_a_sawyer_model_with_the_same_state_layout() {
    for name in TASKS {
        let task = Task::named(name).unwrap();
        let floating = task.floating_env().unwrap();
        let sawyer = task.sawyer_env().unwrap();
        // The bounds of the goal and the failure modes index the same entries of `s`.
        assert_eq!(floating.layout(), sawyer.layout(), "{name}");
        // The demonstration's goals have the pose's dimension (the trainer checks this).
        assert_eq!(task.demonstration()[0].goal.len(), sawyer.layout().pose);
    }
}

#[test]
fn noise_free_demonstrations_reach_the_goal_on_the_sawyer() {
    for name in TASKS {
        let task = Task::named(name).unwrap().with_noise(0.0).unwrap();
        let out = calibrate(|| task.sawyer_env(), 1, 0).unwrap();
        assert!(out[0].success, "{name}: {:?}", out[0]);
        // The Sawyer starts where the floating tool does (same task frame, same start).
        let mut f = task.floating_env().unwrap();
        let mut s = task.sawyer_env().unwrap();
        let (zf, zs) = (f.reset(0).unwrap(), s.reset(0).unwrap());
        for (a, b) in zf.pose.iter().zip(&zs.pose) {
            assert!(
                (a - b).abs() < 0.05,
                "{name}: start {:?} vs {:?}",
                zf.pose,
                zs.pose
            );
        }
    }
}

#[test]
fn seeded_noisy_batches_repeat_exactly_on_the_sawyer() {
    seeded_batches_repeat(Task::sawyer_env, 6);
}

#[test]
fn bad_task_files_name_the_field() {
    let p = Path::new("bad.ron");
    let base = std::fs::read_to_string(experiments::task::tasks_dir().join("maze.ron")).unwrap();
    let cases = [
        (
            base.replace("time_limit_s: 60.0", "time_limit_s: -1.0"),
            "time_limit_s",
        ),
        (
            base.replace("(index: 1, min: Some(41.0))", "(index: 9, min: Some(41.0))"),
            "index",
        ),
        (
            base.replace("demonstration: [", "demonstration: [] , unused: ["),
            "unused",
        ),
    ];
    let drawer =
        std::fs::read_to_string(experiments::task::tasks_dir().join("drawer.ron")).unwrap();
    let scale =
        |s: &str| drawer.replace("object_scale: [1.0, 5.5],", &format!("object_scale: {s},"));
    assert_ne!(
        scale("[1.0]"),
        drawer,
        "the drawer's object_scale line changed"
    );
    let maze_sawyer = |s: &str| {
        base.replace(
            "sawyer_demonstration: Some([",
            &format!("sawyer_demonstration: Some([{s}"),
        )
    };
    let cases = cases.into_iter().chain([
        (
            maze_sawyer("(goal_cm: (0.0, NaN, 0.0)),"),
            "sawyer_demonstration[0]",
        ),
        (scale("[1.0]"), "object_scale"),
        (scale("[1.0, -5.5]"), "object_scale[1]"),
    ]);
    let with_skill = |s: &str| {
        base.replace(
            "time_limit_s: 60.0,",
            &format!("time_limit_s: 60.0, skill: Some({s}),"),
        )
    };
    let cases = cases.chain([
        (with_skill("(stall_press_cm: -1.0)"), "stall_press_cm"),
        (with_skill("(no_such_field: 1.0)"), "no_such_field"),
    ]);
    // The previous settle behaviour is one field away, and the noise follows the file.
    let old = Task::parse(
        &experiments::task::tasks_dir().join("maze.ron"),
        &with_skill("(press_when_settled_blocked: false, noise_sigma_cm: 0.5)"),
    )
    .unwrap();
    assert_eq!(
        old.file()
            .skill
            .as_ref()
            .map(|s| s.press_when_settled_blocked),
        Some(false)
    );
    assert_eq!(old.noise_sigma_cm(), 0.5);
    let mut env = old.floating_env().unwrap();
    assert!(env.reset(0).is_ok());
    for (text, field) in cases {
        let err = Task::parse(p, &text).unwrap_err();
        assert!(err.to_string().contains(field), "{field}: {err}");
    }
    assert!(matches!(
        Task::parse(p, "(name: \"x\""),
        Err(TaskError::Parse { .. })
    ));
    assert!(Task::named("maze").unwrap().with_noise(f64::NAN).is_err());
}

#[test]
fn the_sawyer_uses_its_own_demonstration_where_the_task_gives_one() {
    use experiments::task::RobotKind;
    let maze = Task::named("maze").unwrap();
    let (f, s) = (
        maze.demonstration_for(RobotKind::Floating),
        maze.demonstration_for(RobotKind::Sawyer),
    );
    assert_eq!(f.len(), s.len());
    assert_ne!(f[1].goal, s[1].goal);
    assert_eq!(f, maze.demonstration());
    let keyhole = Task::named("keyhole").unwrap();
    assert_eq!(
        keyhole.demonstration_for(RobotKind::Sawyer),
        keyhole.demonstration()
    );
    let p = Path::new("bad.ron");
    let text = std::fs::read_to_string(experiments::task::tasks_dir().join("maze.ron")).unwrap();
    // An empty Sawyer demonstration is refused, naming the field.
    let at = text.find("sawyer_demonstration:").unwrap();
    let empty = format!("{}sawyer_demonstration: Some([]),\n)\n", &text[..at]);
    let err = Task::parse(p, &empty).unwrap_err();
    assert!(err.to_string().contains("sawyer_demonstration"), "{err}");
}

/// The Drawer's gripper reports its opening and effort; the opening in `s` tells a grasped
/// bar from fingers closed on nothing by more than the clustering radius (without the
/// gripper in `s`, the two states differ only by the palm's noise).
#[test]
fn the_drawer_state_tells_holding_the_bar_from_closing_on_nothing() {
    use sim_mujoco::GripperReading;
    let task = Task::named("drawer").unwrap().with_noise(0.0).unwrap();
    let demo = task.demonstration();
    let mut env = task.floating_env().unwrap();
    let layout = env.layout();
    let last = layout.pose + layout.object - 1;
    let run = |env: &mut experiments::task::TaskEnv<_>, skills: &[funnel_core::Skill]| {
        env.reset(0).unwrap();
        for k in skills {
            env.execute(k).unwrap();
        }
        let reading: GripperReading = env.world().state().gripper.unwrap();
        (reading, env.state_vector()[last])
    };
    // Open, reach, grasp: the fingers stop on the bar and squeeze it.
    let (held, s_held) = run(&mut env, &demo[..3]);
    // Open, then close at the pre-grasp, in free space.
    let mut close_here = demo[0].clone();
    close_here.gripper = demo[2].gripper;
    let (empty, s_empty) = run(&mut env, &[demo[0].clone(), close_here]);
    assert!(held.effort_n > 10.0, "{held:?}");
    assert!(empty.effort_n < 3.0, "{empty:?}");
    assert!(
        held.opening_cm > empty.opening_cm + 0.05,
        "{held:?} {empty:?}"
    );
    let scale = task.file().gripper_sense.unwrap().opening_scale.unwrap();
    // `s` is read before the probe, the reading here after it: the fingers barely move.
    assert!(
        (s_held - scale * held.opening_cm).abs() < 0.01 * scale,
        "{s_held} {held:?}"
    );
    assert!(s_held - s_empty > 2.0, "held {s_held}, empty {s_empty}");
}

#[test]
fn gripper_sense_is_validated() {
    let p = Path::new("bad.ron");
    let drawer =
        std::fs::read_to_string(experiments::task::tasks_dir().join("drawer.ron")).unwrap();
    let line = "gripper_sense: Some((opening_scale: Some(20.0))),";
    assert!(
        drawer.contains(line),
        "the drawer's gripper_sense line changed"
    );
    let with = |s: &str| drawer.replace(line, s);
    let cases = [
        (with("gripper_sense: Some(()),"), "gripper_sense"),
        (
            with("gripper_sense: Some((opening_scale: Some(-1.0))),"),
            "gripper_sense.opening_scale",
        ),
        (
            with("gripper_sense: Some((effort_scale: Some(NaN))),"),
            "gripper_sense.effort_scale",
        ),
        (
            with("gripper_sense: Some((opening_scale: Some(1.0), force: Some(1.0))),"),
            "force",
        ),
    ];
    for (text, field) in cases {
        let err = Task::parse(p, &text).unwrap_err();
        assert!(err.to_string().contains(field), "{field}: {err}");
    }
    // Without a gripper there is nothing to read.
    let maze = std::fs::read_to_string(experiments::task::tasks_dir().join("maze.ron")).unwrap();
    let text = maze.replace(
        "time_limit_s: 60.0,",
        "time_limit_s: 60.0, gripper_sense: Some((opening_scale: Some(1.0))),",
    );
    let err = Task::parse(p, &text).unwrap_err();
    assert!(err.to_string().contains("gripper_sense"), "{err}");
    // Both readings: two entries after the object joints.
    let both = Task::parse(
        &experiments::task::tasks_dir().join("drawer.ron"),
        &with("gripper_sense: Some((opening_scale: Some(1.0), effort_scale: Some(0.16))),"),
    )
    .unwrap();
    let env = both.floating_env().unwrap();
    assert_eq!(env.layout().object, 4);
}

/// A task can set its physics timestep; a bad one names the field, and the default task's
/// fingerprint does not depend on the field it does not set.
#[test]
fn a_task_sets_its_timestep_and_a_bad_one_is_refused() {
    let p = experiments::task::tasks_dir().join("maze.ron");
    let shipped = std::fs::read_to_string(&p).unwrap();
    let maze = shipped.replacen("    timestep_s: Some(0.004),\n", "", 1);
    assert_ne!(maze, shipped, "maze.ron sets its timestep");
    let with = |dt: &str| {
        maze.replacen(
            "time_limit_s:",
            &format!("timestep_s: {dt},\n    time_limit_s:"),
            1,
        )
    };
    for bad in ["Some(-0.002)", "Some(NaN)", "Some(0.0)"] {
        let err = Task::parse(&p, &with(bad)).unwrap_err().to_string();
        assert!(err.contains("timestep_s"), "{bad}: {err}");
    }
    let coarse = Task::parse(&p, &with("Some(0.004)")).unwrap();
    let env = coarse.floating_env().unwrap();
    assert_eq!(env.world().config().timestep_s(), 0.004);
    let plain = Task::parse(&p, &maze).unwrap();
    assert_eq!(
        plain.floating_env().unwrap().world().config().timestep_s(),
        0.002
    );
    let fp = |t: &Task| {
        t.fingerprint(experiments::task::RobotKind::Floating)
            .unwrap()
    };
    assert_eq!(fp(&plain), fp(&Task::parse(&p, &with("None")).unwrap()));
    assert_ne!(fp(&plain), fp(&coarse));
}

/// The Drawer runs at 4 ms on the floating gripper and at 2 ms on the Sawyer
/// (`sawyer_timestep_s`); a bad Sawyer timestep names its field.
#[test]
fn the_sawyer_can_have_its_own_timestep() {
    let drawer = Task::named("drawer").unwrap();
    let floating = drawer.floating_env().unwrap();
    assert_eq!(floating.world().config().timestep_s(), 0.004);
    let sawyer = drawer.sawyer_env().unwrap();
    assert_eq!(sawyer.world().config().timestep_s(), 0.002);
    let p = experiments::task::tasks_dir().join("drawer.ron");
    let text = std::fs::read_to_string(&p).unwrap();
    let bad = text.replacen(
        "sawyer_timestep_s: Some(0.002)",
        "sawyer_timestep_s: Some(-1.0)",
        1,
    );
    assert_ne!(bad, text);
    let err = Task::parse(&p, &bad).unwrap_err().to_string();
    assert!(err.contains("sawyer_timestep_s"), "{err}");
    // The maze sets no Sawyer timestep: its arm runs at the task's 4 ms.
    let maze = Task::named("maze").unwrap().sawyer_env().unwrap();
    assert_eq!(maze.world().config().timestep_s(), 0.004);
}

/// An episode's time never passes the task's limit and a success is a goal reached within it:
/// the skill's motion stops at the limit, and the probe after it is charged only up to the
/// limit (a failure) or not at all (the motion ended in the goal). A 2 s limit ends the Maze's
/// first skill by its budget; the probe after it takes more than a second.
#[test]
fn an_episode_never_takes_longer_than_its_time_limit() {
    let p = experiments::task::tasks_dir().join("maze.ron");
    let shipped = std::fs::read_to_string(&p).unwrap();
    let short = shipped.replacen("time_limit_s: 60.0", "time_limit_s: 2.0", 1);
    assert_ne!(short, shipped, "maze.ron has a 60 s limit");
    let anywhere = short.replacen(
        "bounds: [(index: 1, min: Some(41.0))]",
        "bounds: [(index: 0, min: Some(-1000.0))]",
        1,
    );
    assert_ne!(anywhere, short, "maze.ron's goal has the expected form");
    for (text, reached) in [(&short, false), (&anywhere, true)] {
        let task = Task::parse(&p, text).unwrap().with_noise(0.0).unwrap();
        let mut env = task.floating_env().unwrap();
        env.reset(0).unwrap();
        let tr = env.execute(&task.demonstration()[0]).unwrap();
        let end = if reached {
            funnel_core::Terminal::Goal
        } else {
            funnel_core::Terminal::Timeout
        };
        assert_eq!(tr.terminal, Some(end));
        assert!(tr.duration <= 2.0, "{}", tr.duration);
        assert_eq!(env.elapsed_s(), tr.duration);
        if !reached {
            assert_eq!(tr.duration, 2.0, "a timeout is charged up to the limit");
            // The reward still charges the probe's time: more than the 2 s.
            assert!(-tr.reward - tr.distance / 100.0 > 2.5, "{}", tr.reward);
        }
    }
}

/// No shipped demonstration has a goal far outside its scene, on either robot; a goal a
/// metre out (a wrong unit, say) is reported with the skill's index and the scene's box.
#[test]
fn goals_far_outside_the_scene_are_reported() {
    use experiments::task::RobotKind;
    for name in TASKS {
        let task = Task::named(name).unwrap();
        for robot in [RobotKind::Floating, RobotKind::Sawyer] {
            assert_eq!(
                task.far_goals(robot).unwrap(),
                Vec::<String>::new(),
                "{name}"
            );
        }
    }
    let p = experiments::task::tasks_dir().join("drawer.ron");
    let text = std::fs::read_to_string(&p).unwrap();
    let far = text.replacen(
        "(goal_cm: (0.0, -17.0, -2.7))",
        "(goal_cm: (0.0, -170.0, -2.7))",
        1,
    );
    assert_ne!(far, text);
    let warnings = Task::parse(&p, &far)
        .unwrap()
        .far_goals(RobotKind::Floating)
        .unwrap();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0].contains("skill 4's goal (0.0, -170.0, -2.7) cm lies"),
        "{}",
        warnings[0]
    );
}
