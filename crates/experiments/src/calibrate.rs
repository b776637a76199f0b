//! Executing a task's demonstration many times with action noise: the success rate and the
//! failure modes (`experiments calibrate`).

use std::collections::BTreeMap;

use funnel_core::{AugmentedState, Skill, Transition};
use rayon::prelude::*;
use recovery::{EpisodeEnd, EpisodeHook, HookError, Phase, environment_seed, run_demonstration};
use sim_mujoco::Robot;

use crate::task::{OnRobot, RobotKind, StateBox, Task, TaskEnv, TaskError};

/// One executed skill of a calibration episode.
#[derive(Clone, Debug, PartialEq)]
pub struct StepRecord {
    /// Index of the demonstrated skill.
    pub skill: usize,
    /// The augmented state after it.
    pub z: AugmentedState,
    /// Its duration including the probe, s.
    pub duration_s: f64,
}

/// One calibration episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeOutcome {
    /// The environment seed (replayable).
    pub seed: u64,
    /// Whether the goal was reached.
    pub success: bool,
    /// `goal`, a failure mode of the task, `other`, `timeout` or `sim_error`.
    pub label: String,
    /// Simulated time used, s.
    pub time_s: f64,
    /// The state vector `s` at the end.
    pub final_s: Vec<f64>,
    /// The steps, in order.
    pub steps: Vec<StepRecord>,
}

/// The calibration's hook: one [`StepRecord`] per executed skill.
struct Steps(Vec<StepRecord>);

impl<R: Robot> EpisodeHook<TaskEnv<R>> for Steps {
    fn after_skill(
        &mut self,
        _: &mut TaskEnv<R>,
        _: &Skill,
        tr: &Transition,
    ) -> Result<(), HookError> {
        self.0.push(StepRecord {
            skill: self.0.len(),
            z: tr.next.clone(),
            duration_s: tr.duration,
        });
        Ok(())
    }
}

fn run_episode<R: Robot>(env: &mut TaskEnv<R>, episode: usize, seed: u64) -> EpisodeOutcome {
    let demo = env.task().demonstration_for(RobotKind::of::<R>());
    let mut steps = Steps(Vec::with_capacity(demo.len()));
    let mut experiences = Vec::with_capacity(demo.len());
    let phase = Phase::DemoBaseline;
    let record = run_demonstration(
        env,
        &demo,
        phase,
        episode,
        seed,
        &mut experiences,
        &mut steps,
    )
    .expect("the calibration hook never fails");
    let final_s = env.state_vector().to_vec();
    let label = match record.end {
        EpisodeEnd::Goal => "goal".to_string(),
        EpisodeEnd::Timeout => "timeout".to_string(),
        EpisodeEnd::EnvironmentError { .. } => "sim_error".to_string(),
        EpisodeEnd::SequenceEnd | EpisodeEnd::StepLimit => {
            env.task().classify(&final_s, env.mode()).to_string()
        }
    };
    EpisodeOutcome {
        seed,
        success: label == "goal",
        label,
        time_s: env.elapsed_s(),
        final_s,
        steps: steps.0,
    }
}

/// Runs the demonstration `episodes` times; episode `i` uses the environment seed
/// `recovery::environment_seed(seed, Phase::DemoBaseline, i)` (the trainer's demonstration
/// baseline sees the same episodes). Parallel over the current rayon pool; the result does
/// not depend on the number of threads.
pub fn calibrate<R, F>(
    make_env: F,
    episodes: usize,
    seed: u64,
) -> Result<Vec<EpisodeOutcome>, TaskError>
where
    R: Robot,
    F: Fn() -> Result<TaskEnv<R>, TaskError> + Sync,
{
    // Build one environment up front so that a broken task fails once, clearly.
    drop(make_env()?);
    (0..episodes)
        .into_par_iter()
        .map_init(
            || None::<TaskEnv<R>>,
            |slot, i| {
                let env = match slot {
                    Some(env) => env,
                    None => slot.insert(make_env()?),
                };
                Ok(run_episode(
                    env,
                    i,
                    environment_seed(seed, Phase::DemoBaseline, i),
                ))
            },
        )
        .collect()
}

/// [`calibrate`] of `task` on `robot`.
///
/// # Errors
/// The task's environment cannot be built.
pub fn calibrate_task(
    task: &Task,
    robot: RobotKind,
    episodes: usize,
    seed: u64,
) -> Result<Vec<EpisodeOutcome>, TaskError> {
    struct Job {
        episodes: usize,
        seed: u64,
    }
    impl OnRobot for Job {
        type Output = Result<Vec<EpisodeOutcome>, TaskError>;
        fn run<R: Robot>(
            self,
            make: &(dyn Fn() -> Result<TaskEnv<R>, TaskError> + Sync),
        ) -> Self::Output {
            calibrate(make, self.episodes, self.seed)
        }
    }
    task.on_robot(robot, Job { episodes, seed })
}

/// The table `calibrate` prints: outcome label, count, share; then the success rate.
pub fn report(task: &Task, robot: &str, outcomes: &[EpisodeOutcome]) -> String {
    let n = outcomes.len().max(1);
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for o in outcomes {
        *counts.entry(o.label.as_str()).or_default() += 1;
    }
    let successes = outcomes.iter().filter(|o| o.success).count();
    let mean_time = outcomes.iter().map(|o| o.time_s).sum::<f64>() / n as f64;
    let mut s = format!(
        "task {} ({robot}), {} episodes of the {}-skill demonstration, mean time {mean_time:.1} s\n\n",
        task.name(),
        outcomes.len(),
        task.file().demonstration.len()
    );
    s.push_str(&format!(
        "{:<28} {:>8} {:>8}\n",
        "outcome", "episodes", "share"
    ));
    for (label, c) in &counts {
        s.push_str(&format!(
            "{label:<28} {c:>8} {:>8.3}\n",
            *c as f64 / n as f64
        ));
    }
    s.push_str(&format!(
        "\nsuccess_rate: {:.3}\n",
        successes as f64 / n as f64
    ));
    s
}

/// Every step of every episode as CSV: `episode,seed,skill,label,duration_s,s...,o_m...`.
pub fn steps_csv(outcomes: &[EpisodeOutcome]) -> String {
    let mut out = String::new();
    if let Some(z) = outcomes
        .iter()
        .flat_map(|o| o.steps.first())
        .next()
        .map(|s| &s.z)
    {
        out.push_str("episode,seed,skill,label,duration_s");
        for k in 0..z.pose.len() + z.object.len() {
            out.push_str(&format!(",s{k}"));
        }
        for k in 0..z.mode.len() {
            out.push_str(&format!(",o{k}"));
        }
        out.push('\n');
    }
    for (e, o) in outcomes.iter().enumerate() {
        for st in &o.steps {
            out.push_str(&format!(
                "{e},{},{},{},{:.3}",
                o.seed, st.skill, o.label, st.duration_s
            ));
            for v in st.z.pose.iter().chain(&st.z.object).chain(&st.z.mode) {
                out.push_str(&format!(",{v:.4}"));
            }
            out.push('\n');
        }
    }
    out
}

fn mean_of<'a>(rows: impl Iterator<Item = &'a [f64]>) -> Vec<f64> {
    let mut sum: Vec<f64> = Vec::new();
    let mut n = 0usize;
    for r in rows {
        if sum.is_empty() {
            sum = vec![0.0; r.len()];
        }
        for (s, v) in sum.iter_mut().zip(r) {
            *s += v;
        }
        n += 1;
    }
    sum.iter().map(|s| s / n.max(1) as f64).collect()
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn fmt(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.2}")).collect();
    format!("({})", parts.join(", "))
}

/// Contact states of a calibration: the mean pose and `o_m` after each demonstrated skill in
/// successful episodes (the nominal states), and for each failure mode the state where the
/// episode entered it for good (after that step it stayed in the mode to the end), compared with the nearest nominal set: the median distance in
/// pose to the nearest nominal state, and the median `|o_m - mean nominal o_m|`.
pub fn contact_analysis(task: &Task, outcomes: &[EpisodeOutcome]) -> String {
    let n_skills = task.file().demonstration.len();
    let mut nominal: Vec<Vec<&AugmentedState>> = vec![Vec::new(); n_skills];
    for o in outcomes.iter().filter(|o| o.success) {
        for st in &o.steps {
            nominal[st.skill].push(&st.z);
        }
    }
    let mut s =
        String::from("\nnominal states (successful episodes): after skill, n, mean s, mean o_m\n");
    for (k, set) in nominal.iter().enumerate() {
        if set.is_empty() {
            continue;
        }
        let pose = mean_of(set.iter().map(|z| &z.pose[..]));
        let mode = mean_of(set.iter().map(|z| &z.mode[..]));
        s.push_str(&format!(
            "  skill {:<2} {:>5}  {}  {}\n",
            k + 1,
            set.len(),
            fmt(&pose),
            fmt(&mode)
        ));
    }
    s.push_str("\nfailure modes: entered after skill, n, mean o_m; nearest nominal set; median pose distance to its nearest state; median |o_m - its mean o_m|\n");
    for m in &task.file().failure_modes {
        let entered = entered_states(m, outcomes);
        if entered.is_empty() {
            continue;
        }
        let mode = mean_of(entered.iter().map(|(_, z)| &z.mode[..]));
        let after = median(entered.iter().map(|(k, _)| *k as f64 + 1.0).collect());
        if let Some((k, nn, dm)) = nearest_nominal(&entered, &nominal) {
            s.push_str(&format!(
                "  {:<32} after skill {after:.0}, n {:>4}, o_m {}; nearest: after skill {}; pose {nn:.2} cm; o_m {dm:.2}\n",
                m.name,
                entered.len(),
                fmt(&mode),
                k + 1
            ));
        }
    }
    s
}

/// For each episode labelled with failure mode `m`, the skill and state after which it stayed
/// in the mode to the end.
fn entered_states<'o>(
    m: &StateBox,
    outcomes: &'o [EpisodeOutcome],
) -> Vec<(usize, &'o AugmentedState)> {
    outcomes
        .iter()
        .filter(|o| o.label == m.name)
        .filter_map(|o| {
            let inside = |st: &&StepRecord| {
                let mut sv = st.z.pose.clone();
                sv.extend_from_slice(&st.z.object);
                m.contains(&sv, &st.z.mode)
            };
            let stay = o.steps.iter().rev().take_while(inside).count();
            (stay > 0).then(|| &o.steps[o.steps.len() - stay])
        })
        .map(|st| (st.skill, &st.z))
        .collect()
}

/// The nominal set nearest to the `entered` states (by the median pose distance to its
/// nearest state, the first on ties): its skill index, that median, and the median
/// `|o_m - its mean o_m|`. `None` if every set is empty.
fn nearest_nominal(
    entered: &[(usize, &AugmentedState)],
    nominal: &[Vec<&AugmentedState>],
) -> Option<(usize, f64, f64)> {
    let mut best: Option<(usize, f64, f64)> = None;
    for (k, set) in nominal.iter().enumerate() {
        if set.is_empty() {
            continue;
        }
        let nearest = |z: &AugmentedState| {
            set.iter()
                .map(|n| dist(&z.pose, &n.pose))
                .fold(f64::INFINITY, f64::min)
        };
        let nn = median(entered.iter().map(|(_, z)| nearest(z)).collect());
        let nominal_mode = mean_of(set.iter().map(|z| &z.mode[..]));
        let dm = median(
            entered
                .iter()
                .map(|(_, z)| dist(&z.mode, &nominal_mode))
                .collect(),
        );
        if best.is_none_or(|(_, d, _)| nn < d) {
            best = Some((k, nn, dm));
        }
    }
    best
}
