//! Behavioural tests that both robots must pass, on scenes built so that the numbers are the
//! same: the task frame sits at the end-effector's start, and a wall stops the end-effector
//! at task x = 4 cm (assets/test/floating_wall.xml, assets/test/sawyer_wall.xml).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sim_mujoco::{
    FloatingEe, FloatingParams, Robot, Sawyer, SawyerParams, SimError, SimParams, Skill, StepTally,
    Stop, World,
};

/// Free-space goals are reached within this distance, cm (measured: 0.002 floating, 0.006
/// Sawyer).
const REACH_TOL_CM: f64 = 0.05;
/// Where the wall stops the end-effector, task x, cm.
const WALL_STOP_CM: f64 = 4.0;
/// Tolerance on the stop position, cm (contact softness, the 0.9 cm push of a stalled skill).
const WALL_TOL_CM: f64 = 0.3;

fn scene(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/test")
        .join(name)
}

fn params() -> SimParams {
    SimParams {
        task_frame_site: Some("task".into()),
        ..SimParams::default()
    }
}

fn floating() -> World<FloatingEe> {
    let robot = FloatingParams {
        yaw_hinge: Some("ee_yaw".into()),
        ..FloatingParams::default()
    };
    World::from_xml_path(
        scene("floating_wall.xml"),
        &robot,
        params().check().unwrap(),
    )
    .unwrap()
}

fn sawyer() -> World<Sawyer> {
    World::from_xml_path(
        scene("sawyer_wall.xml"),
        &SawyerParams::default(),
        params().check().unwrap(),
    )
    .unwrap()
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn starts_at_task_origin<R: Robot>(w: &World<R>) {
    let s = w.state();
    assert!(
        dist(s.position_cm, [0.0; 3]) < 1e-3,
        "{} starts at {:?}",
        R::KIND,
        s.position_cm
    );
}

fn free_space_skill_reaches_goal<R: Robot>(mut w: World<R>) {
    let goal = [-5.0, 3.0, -2.0];
    let out = w.execute_exact(&Skill::to(goal), 60.0).unwrap();
    assert_eq!(out.stop, Stop::Settled, "{}", R::KIND);
    let err = dist(out.state.position_cm, goal);
    assert!(err < REACH_TOL_CM, "{}: error {err} cm", R::KIND);
    // Straight line: the path is about as long as the chord, and the duration is the line
    // at 5 cm/s plus a settle.
    let chord = dist(goal, [0.0; 3]);
    assert!(
        (out.distance_cm - chord).abs() < 0.1,
        "{}: {} vs {chord}",
        R::KIND,
        out.distance_cm
    );
    let line = chord / 5.0;
    assert!(
        out.duration_s > line && out.duration_s < line + 0.31,
        "{}: {}",
        R::KIND,
        out.duration_s
    );
    assert!(out.health.is_clean());
    // Free space probes as identity.
    let probe = w.probe().unwrap();
    for (i, m) in probe.result.mode().iter().enumerate() {
        assert!(
            (m - 1.0).abs() < 0.02,
            "{} free-space mode[{i}] = {m}",
            R::KIND
        );
    }
    assert!(
        probe.duration_s > 0.5 && probe.duration_s < 3.0,
        "{}",
        probe.duration_s
    );
    // The probe returns to the hold pose.
    assert!(dist(w.state().position_cm, goal) < REACH_TOL_CM);
}

fn skill_into_wall_stops_and_probe_shows_it<R: Robot>(mut w: World<R>) {
    let goal = [10.0, 0.0, 0.0];
    let out = w.execute_exact(&Skill::to(goal), 60.0).unwrap();
    assert_eq!(out.stop, Stop::Stalled, "{}", R::KIND);
    let x = out.state.position_cm[0];
    assert!(
        (x - WALL_STOP_CM).abs() < WALL_TOL_CM,
        "{} stopped at x = {x}",
        R::KIND
    );
    assert!(out.state.position_cm[1].abs() < 0.2 && out.state.position_cm[2].abs() < 0.2);
    // Stopped early: well before the 2 s the full line would take.
    assert!(out.duration_s < 1.5, "{}", out.duration_s);
    let obs = w.observe().unwrap();
    let m = obs.mode;
    assert!(m[0] < 0.2, "{}: o_m = {m:?}", R::KIND);
    assert!(m[0] < 0.5 * m[1].min(m[2]), "{}: o_m = {m:?}", R::KIND);
    assert_eq!(obs.to_vec().len(), obs.state.to_vec().len() + 3);
    // Back into free space: the mode returns to 1.
    w.execute_exact(&Skill::to([0.0, 0.0, 0.0]), 60.0).unwrap();
    let m = w.probe().unwrap().result.mode();
    assert!(
        m.iter().all(|v| (v - 1.0).abs() < 0.02),
        "{}: {m:?}",
        R::KIND
    );
}

/// A seeded episode: two noisy skills and their probes; returns every number it produced.
fn episode<R: Robot>(w: &mut World<R>, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for goal in [[-3.0, 2.0, 1.0], [8.0, 0.0, 0.0]] {
        let o = w.execute(&Skill::to(goal), &mut rng, 60.0).unwrap();
        out.extend(o.state.to_vec());
        out.extend([o.duration_s, o.distance_cm]);
        out.extend(w.observe().unwrap().to_vec());
    }
    out.extend_from_slice(w.data().qpos());
    out.extend_from_slice(w.data().qvel());
    out.extend_from_slice(w.data().qacc_warmstart());
    out
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn same_seed_same_trajectory_after_reset<R: Robot>(make: fn() -> World<R>) {
    let mut w = make();
    let a = episode(&mut w, 7);
    w.reset();
    let b = episode(&mut w, 7);
    let c = episode(&mut make(), 7);
    assert_eq!(
        bits(&a),
        bits(&b),
        "{}: reset changed the trajectory",
        R::KIND
    );
    assert_eq!(bits(&a), bits(&c), "{}: a fresh world differs", R::KIND);
    w.reset();
    let d = episode(&mut w, 8);
    assert_ne!(bits(&a), bits(&d), "{}: the seed has no effect", R::KIND);
}

fn divergence_is_an_error_and_reset_recovers<R: Robot>(make: fn() -> World<R>) {
    let mut w = make();
    let reference = episode(&mut make(), 3);
    w.data_mut().qvel_mut()[0] = f64::NAN;
    let err = w
        .execute_exact(&Skill::to([1.0, 0.0, 0.0]), 60.0)
        .unwrap_err();
    assert!(
        matches!(err, SimError::Diverged { .. }),
        "{}: {err:?}",
        R::KIND
    );
    assert!(w.is_diverged());
    assert_eq!(
        w.execute_exact(&Skill::to([1.0, 0.0, 0.0]), 60.0)
            .unwrap_err(),
        SimError::NeedsReset
    );
    assert!(w.probe().is_err());
    w.reset();
    assert_eq!(
        bits(&episode(&mut w, 3)),
        bits(&reference),
        "{}: not recovered",
        R::KIND
    );
}

fn budget_cuts_a_skill_short<R: Robot>(mut w: World<R>) {
    let out = w.execute_exact(&Skill::to([-10.0, 0.0, 0.0]), 0.5).unwrap();
    assert_eq!(out.stop, Stop::TimedOut);
    assert!(out.duration_s <= 0.5 + 1e-9, "{}", out.duration_s);
    assert!(out.state.position_cm[0] < -1.5 && out.state.position_cm[0] > -3.0);
}

fn yaw_goal_is_reached<R: Robot>(mut w: World<R>) {
    let mut skill = Skill::to([-2.0, 0.0, 0.0]);
    skill.goal.yaw_rad = 0.4;
    let out = w.execute_exact(&skill, 60.0).unwrap();
    let yaw = out.state.yaw_rad.unwrap();
    assert!((yaw - 0.4).abs() < 0.01, "{}: yaw {yaw}", R::KIND);
    assert!(dist(out.state.position_cm, skill.goal.position_cm) < REACH_TOL_CM);
}

/// Noisy episodes into the wall and back stay healthy, and the applied generalized forces stay
/// bounded (fails if a contact drives the arm unstable, as one can when only the force part
/// is saturated).
fn noisy_wall_episodes_stay_bounded<R: Robot>(make: fn() -> World<R>) {
    let mut w = make();
    for seed in 0..4 {
        w.reset();
        w.record_forces(true);
        episode(&mut w, 100 + seed);
        let forces = w.take_recorded_forces();
        let max = forces.iter().fold(0.0f64, |m, f| m.max(f.abs()));
        assert!(
            max < 200.0,
            "{} seed {seed}: |qfrc_applied| reached {max}",
            R::KIND
        );
        let s = w.state().position_cm;
        assert!(
            s.iter().all(|v| v.abs() < 15.0),
            "{} seed {seed}: ended at {s:?}",
            R::KIND
        );
    }
}

/// The step tally splits every physics step into motion, settling and probing: a free skill
/// has both motion and settling, a stalled one settles nothing, and a probe only probes.
fn steps_are_tallied_by_purpose<R: Robot>(make: fn() -> World<R>) {
    let mut w = make();
    assert_eq!(w.step_tally(), StepTally::default());
    let free = w.execute_exact(&Skill::to([0.0, 4.0, 0.0]), 60.0).unwrap();
    let t1 = w.step_tally();
    assert_eq!(t1.total(), free.steps, "{}", R::KIND);
    assert!(
        t1.motion > 0 && t1.settle > 0 && t1.probe == 0,
        "{}: {t1:?}",
        R::KIND
    );
    let probe = w.probe().unwrap();
    let t2 = w.step_tally().since(&t1);
    assert_eq!(
        (t2.motion, t2.settle, t2.probe),
        (0, 0, probe.steps),
        "{}",
        R::KIND
    );
    w.reset();
    let t3 = w.step_tally();
    let wall = w.execute_exact(&Skill::to([10.0, 0.0, 0.0]), 60.0).unwrap();
    assert_eq!(wall.stop, Stop::Stalled);
    let t4 = w.step_tally().since(&t3);
    assert_eq!(
        (t4.motion, t4.settle),
        (wall.steps, 0),
        "{}: {t4:?}",
        R::KIND
    );
}

macro_rules! both_robots {
    ($($name:ident => $body:expr;)*) => {
        mod floating {
            use super::*;
            $(#[test] fn $name() { let make: fn() -> World<FloatingEe> = floating; ($body)(make) })*
        }
        mod sawyer {
            use super::*;
            $(#[test] fn $name() { let make: fn() -> World<Sawyer> = sawyer; ($body)(make) })*
        }
    };
}

both_robots! {
    starts_at_origin => |make: fn() -> World<_>| starts_at_task_origin(&make());
    free_space => |make: fn() -> World<_>| free_space_skill_reaches_goal(make());
    wall => |make: fn() -> World<_>| skill_into_wall_stops_and_probe_shows_it(make());
    determinism => same_seed_same_trajectory_after_reset;
    step_tally => steps_are_tallied_by_purpose;
    divergence => divergence_is_an_error_and_reset_recovers;
    budget => |make: fn() -> World<_>| budget_cuts_a_skill_short(make());
    yaw => |make: fn() -> World<_>| yaw_goal_is_reached(make());
    bounded => noisy_wall_episodes_stay_bounded;
    probe_in_place => probe_leaves_blocked_end_effector_in_place;
}

/// After a skill that ends blocked by the wall short of its goal (straight in, or sliding
/// along it), the probe leaves the end-effector where its state was recorded: the hold
/// target is a bounded push, not the unreachable goal.
fn probe_leaves_blocked_end_effector_in_place<R: Robot>(make: fn() -> World<R>) {
    for goal in [
        [10.0, 0.0, 0.0],
        [10.0, 3.0, 0.0],
        [8.0, -6.0, 1.0],
        [6.0, 8.0, 0.0],
    ] {
        let mut w = make();
        let out = w.execute_exact(&Skill::to(goal), 60.0).unwrap();
        let before = out.state.position_cm;
        assert!(
            before[0] < 5.0,
            "{}: {goal:?} went through the wall",
            R::KIND
        );
        w.observe().unwrap();
        let after = w.state().position_cm;
        assert!(
            dist(before, after) < 1.0,
            "{}: goal {goal:?}, stop {:?}: recorded {before:?}, after the probe {after:?}",
            R::KIND,
            out.stop
        );
    }
}
