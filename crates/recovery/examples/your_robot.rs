//! How to run the framework on your own robot: implement `SkillEnvironment` over your
//! driver, describe the demonstration, configure, run, read the results. Walked through in
//! `docs/YOUR_ROBOT.md`.
//!
//! ```text
//! cargo run -p recovery --example your_robot
//! ```
//!
//! The "driver" below stands in for a real robot API: it speaks SI units (metres, seconds),
//! moves in straight lines, can refuse a motion (an emergency stop), and can probe its local
//! compliance. The environment adapter converts to the framework's units (centimetres in the
//! task frame), computes the reward, keeps time and maps driver faults to errors.

use funnel_core::{
    AugmentedState, Skill, SkillEnvironment, SkillId, StateLayout, Terminal, Transition,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use recovery::{Event, Step, Trainer, TrainerParams};

// ---------------------------------------------------------------------------------------
// 1. Your robot's driver (here: a simulated planar arm tip in metres).
// ---------------------------------------------------------------------------------------

/// A driver fault (a real driver would report joint limits, lost connection, ...).
#[derive(Debug, thiserror::Error)]
#[error("driver: {0}")]
struct DriverError(&'static str);

/// What a motion did.
struct MoveReport {
    /// Path length, m.
    travelled: f64,
    /// Time taken, s.
    seconds: f64,
}

/// A stand-in for a robot driver: a point at `pos` (m) with one wall at x = 0.2 m for
/// y < -0.003 m, and 1 cm of positioning noise.
struct Driver {
    pos: [f64; 2],
    rng: ChaCha8Rng,
}

impl Driver {
    fn home(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.pos = [0.0, 0.0];
    }

    fn gauss(&mut self, sd: f64) -> f64 {
        // Box-Muller from two uniforms.
        let (u, v): (f64, f64) = (self.rng.random(), self.rng.random());
        sd * (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// Straight-line motion to `target` (m), stopped by the wall.
    fn move_linear(&mut self, target: [f64; 2]) -> Result<MoveReport, DriverError> {
        if target.iter().any(|v| v.abs() > 1.0) {
            return Err(DriverError("target outside the workspace"));
        }
        let noisy = [target[0] + self.gauss(0.01), target[1] + self.gauss(0.01)];
        let p = self.pos;
        let mut end = noisy;
        let mut blocked = false;
        if p[0] < 0.2 && noisy[0] > 0.2 {
            let s = (0.2 - p[0]) / (noisy[0] - p[0]);
            let y = p[1] + s * (noisy[1] - p[1]);
            if y < -0.003 {
                end = [0.1995, y];
                blocked = true;
            }
        }
        let travelled = (end[0] - p[0]).hypot(end[1] - p[1]);
        self.pos = end;
        Ok(MoveReport {
            travelled,
            seconds: travelled / 0.1 + if blocked { 2.0 } else { 0.0 },
        })
    }

    /// Local compliance along x and y: ~1 free, ~0 against the wall (`diag(A)` of a probe;
    /// the `contact-probe` crate fits it from perturbations on a real robot).
    fn probe(&mut self) -> ([f64; 2], f64) {
        let against = (self.pos[0] - 0.1995).abs() < 1e-9;
        let ox = if against { 0.05 } else { 1.0 } + self.gauss(0.02);
        let oy = 1.0 + self.gauss(0.02);
        ([ox, oy], 1.0)
    }
}

// ---------------------------------------------------------------------------------------
// 2. The adapter: SkillEnvironment over the driver.
// ---------------------------------------------------------------------------------------

struct MyRobotEnv {
    driver: Driver,
    elapsed: f64,
    time_limit: f64,
}

impl MyRobotEnv {
    fn new() -> Self {
        Self {
            driver: Driver {
                pos: [0.0, 0.0],
                rng: ChaCha8Rng::seed_from_u64(0),
            },
            elapsed: 0.0,
            time_limit: 20.0,
        }
    }

    /// The augmented state in the framework's units: pose in cm, no object coordinates,
    /// the probed mode. Returns it with the probe's duration.
    fn observe(&mut self) -> (AugmentedState, f64) {
        let (mode, seconds) = self.driver.probe();
        let pose = self.driver.pos.iter().map(|m| m * 100.0).collect();
        (AugmentedState::new(pose, vec![], mode.to_vec()), seconds)
    }

    fn in_goal(&self) -> bool {
        self.driver.pos[0] > 0.25 && self.driver.pos[1] > 0.08
    }
}

impl SkillEnvironment for MyRobotEnv {
    type Error = DriverError;

    fn layout(&self) -> StateLayout {
        StateLayout {
            pose: 2,
            object: 0,
            mode: 2,
        }
    }

    fn reset(&mut self, seed: u64) -> Result<AugmentedState, DriverError> {
        self.driver.home(seed); // every random draw of the episode from `seed`
        self.elapsed = 0.0;
        Ok(self.observe().0)
    }

    fn execute(&mut self, skill: &Skill) -> Result<Transition, DriverError> {
        // Goals are in cm in the task frame: convert at this boundary, in one place.
        let target = [skill.goal[0] / 100.0, skill.goal[1] / 100.0];
        let report = self.driver.move_linear(target)?; // a fault ends the episode, recorded
        let (next, probe_seconds) = self.observe();
        let duration = report.seconds + probe_seconds;
        self.elapsed += duration;
        let goal = self.in_goal();
        Ok(Transition {
            next,
            // r = -d - [s' not in G] dt (Sec. V-A), d in metres, dt in seconds.
            reward: -report.travelled - if goal { 0.0 } else { duration },
            duration,
            distance: report.travelled * 100.0,
            terminal: if goal {
                Some(Terminal::Goal)
            } else if self.elapsed >= self.time_limit {
                Some(Terminal::Timeout)
            } else {
                None
            },
        })
    }
}

// ---------------------------------------------------------------------------------------
// 3. The demonstration, the configuration, the run.
// ---------------------------------------------------------------------------------------

fn demonstration() -> Vec<Skill> {
    // Goal poses in cm in the task frame, in demonstration order.
    [[30.0, 0.0], [30.0, 10.0]]
        .into_iter()
        .enumerate()
        .map(|(index, g)| Skill {
            id: SkillId(index as u32),
            goal: g.to_vec(),
            gripper: None,
        })
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let config = TrainerParams::default()
        .seed(1)
        .exploration_episodes(30)
        .training_episodes(30)
        .checkpoint_every(15)
        .evaluation_episodes(50)
        .check()?; // every field validated; errors name the field
    let mut trainer = Trainer::new(config, demonstration())?;

    // The factory gives each evaluation worker its own environment (a real robot: one).
    let factory = || Ok::<_, DriverError>(MyRobotEnv::new());
    let mut env = MyRobotEnv::new();
    while trainer.next_step() != Step::Done {
        let step = trainer.step(&mut env, &factory, &mut |e: &Event<'_>| match e {
            Event::SkillGenerated { skill, origin, .. } => {
                println!("  new skill {}: {origin:?}", skill.id)
            }
            Event::CheckpointEvaluated { checkpoint, .. } => println!(
                "checkpoint {} after {} training episodes: success {:.2}",
                checkpoint.index,
                checkpoint.training_episodes,
                checkpoint.evaluation.success_rate()
            ),
            Event::DemonstrationEvaluated { evaluation } => {
                println!("demonstration: success {:.2}", evaluation.success_rate())
            }
            _ => {}
        })?;
        // A real robot run would persist its state after every episode:
        if let Step::Train { episode } = step
            && episode % 10 == 9
        {
            let _saved: String = trainer.save()?; // write it to disk; Trainer::load resumes
        }
    }
    println!(
        "{} recovery skills; library as RON:\n{}",
        trainer.library().recoveries().len(),
        trainer.library().to_ron()?
    );
    Ok(())
}
