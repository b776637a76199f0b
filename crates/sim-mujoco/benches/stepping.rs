//! MuJoCo steps per second, bare `mj_step` versus inside skill execution with probing, for
//! each robot model, same model, same run (`cargo bench -p sim-mujoco`).
//!
//! "Ours" runs an episode-like sequence (three noisy skills, one into a wall, each followed
//! by a probe, repeated four times) through `World`. "Bare" resets the same world and replays
//! exactly that trajectory with `mj_step` alone, copying the applied forces recorded in an
//! untimed run of the same episode into `qfrc_applied` before each step (`nv` numbers). Both therefore
//! simulate the same states with the same contacts; the difference is our controller,
//! bookkeeping, stall/settle checks and the probe's fitting. Rounds alternate between the
//! two; the rates are medians over rounds, the overhead is the median of the per-round
//! ratios (robust to load from other processes on a shared machine). Pass `floating` or
//! `sawyer` to run one robot only.

use std::hint::black_box;
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sim_mujoco::{
    FloatingEe, FloatingParams, Robot, Sawyer, SawyerParams, SimParams, Skill, World,
};

const ROUNDS: usize = 11;
/// Times the three-skill sequence repeats per round (longer rounds, steadier timings).
const REPEATS: usize = 4;

fn scene(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/test")
        .join(name)
}

fn params() -> sim_mujoco::SimConfig {
    SimParams {
        task_frame_site: Some("task".into()),
        ..SimParams::default()
    }
    .check()
    .expect("valid parameters")
}

fn episode<R: Robot>(w: &mut World<R>) -> u64 {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let start = w.steps();
    let legs = [[-5.0, 3.0, -2.0], [10.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
    for goal in legs.iter().cycle().take(3 * REPEATS) {
        let out = w
            .execute(&Skill::to(*goal), &mut rng, 60.0)
            .expect("healthy skill");
        black_box(&out);
        let probe = w.probe().expect("healthy probe");
        black_box(&probe);
    }
    w.steps() - start
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn bench<R: Robot>(mut w: World<R>) {
    let nv = w.data().model().ffi().nv as usize;
    let mut ours = Vec::new();
    let mut bare = Vec::new();
    let mut ratio = Vec::new();
    let mut split = Vec::new();
    let mut steps = 0;
    let mut identical = true;
    // The forces of the (deterministic) episode, recorded once, untimed.
    w.reset();
    w.record_forces(true);
    episode(&mut w);
    let forces = w.take_recorded_forces();
    w.record_forces(false);
    for _ in 0..ROUNDS {
        w.reset();
        let t = Instant::now();
        steps = episode(&mut w);
        ours.push(t.elapsed().as_secs_f64());
        let end_ours: Vec<f64> = w.data().qpos().to_vec();

        w.reset();
        let data = w.data_mut();
        let t = Instant::now();
        for frame in forces.chunks_exact(nv) {
            data.qfrc_applied_mut().copy_from_slice(frame);
            data.step();
        }
        bare.push(t.elapsed().as_secs_f64());
        ratio.push(ours[ours.len() - 1] / bare[bare.len() - 1]);
        identical &= data.qpos() == end_ours.as_slice();

        // The same replay through mj_step1 + mj_step2 (what a controller that reads the
        // current state needs), to separate that cost from ours.
        w.reset();
        let data = w.data_mut();
        let t = Instant::now();
        for frame in forces.chunks_exact(nv) {
            data.step1();
            data.qfrc_applied_mut().copy_from_slice(frame);
            data.step2();
        }
        split.push(t.elapsed().as_secs_f64() / bare[bare.len() - 1]);
        identical &= data.qpos() == end_ours.as_slice();
    }
    let split = 100.0 * (median(split) - 1.0);
    let (t_ours, t_bare) = (median(ours), median(bare));
    let (r_ours, r_bare) = (steps as f64 / t_ours, steps as f64 / t_bare);
    println!(
        "{:<9} steps/episode {:>6}  bare mj_step {:>9.0} steps/s  ours {:>9.0} steps/s  \
         overhead {:>5.1}% (of which split stepping {:>4.1}%)  replay identical: {identical}",
        R::KIND,
        steps,
        r_bare,
        r_ours,
        100.0 * (median(ratio) - 1.0),
        split,
    );
}

fn main() {
    println!(
        "sim-mujoco stepping bench (MuJoCo {}, {ROUNDS} rounds, medians)",
        sim_mujoco::mujoco_version()
    );
    let only: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with("--"));
    let run = |kind: &str| only.as_deref().is_none_or(|o| o == kind);
    let floating = FloatingParams {
        yaw_hinge: Some("ee_yaw".into()),
        ..FloatingParams::default()
    };
    if run(FloatingEe::KIND) {
        bench(
            World::<FloatingEe>::from_xml_path(scene("floating_wall.xml"), &floating, params())
                .expect("floating scene loads"),
        );
    }
    if run(Sawyer::KIND) {
        bench(
            World::<Sawyer>::from_xml_path(
                scene("sawyer_wall.xml"),
                &SawyerParams::default(),
                params(),
            )
            .expect("sawyer scene loads"),
        );
    }
}
