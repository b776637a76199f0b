//! The paper's protocol (Sec. V-A) over a grid of (task, condition, run): training runs of
//! the `recovery` trainer on the MuJoCo tasks, results on disk, resumable and shardable.
//!
//! Layout of a results folder:
//!
//! ```text
//! DIR/experiment.ron                the resolved grid and parameters; a rerun must match it
//! DIR/summary.csv                   one row per (task, robot, condition, policy, checkpoint, run)
//! DIR/runs/TASK-ROBOT-CONDITION-runK/
//!     state.ron                     the trainer's whole state, after every step (resume)
//!     model-checkpoint-C.ron        the frozen model of checkpoint C
//!     timing.ron                    wall time of the run and the part spent in the simulator
//!     library.ron, episodes.csv     when the run is done
//!     done                          marker: the run is complete
//! ```
//!
//! Every file is written atomically (temporary file, then rename), so an interrupted run
//! (Ctrl-C, a crash) leaves the last complete state and a rerun resumes from it.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use funnel_core::{AugmentedState, Skill, SkillEnvironment, StateLayout, Transition};
use recovery::{NoObserver, Step, Trainer, TrainerParams, environment_seed};
use serde::{Deserialize, Serialize};

use crate::log::write_atomic;
use crate::sweep::{Setting, SweepParam};
use crate::task::{EnvError, RobotKind, Task};

/// With or without the contact-mode observation in the model (the paper's ablation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Condition {
    /// `z = <s, o_m>`.
    ContactModes,
    /// `z = s` only.
    NoContactModes,
}

impl Condition {
    /// Name in files: `contact_modes` or `no_contact_modes`.
    pub fn name(self) -> &'static str {
        match self {
            Condition::ContactModes => "contact_modes",
            Condition::NoContactModes => "no_contact_modes",
        }
    }
}

/// The paper's training episodes per task (Sec. V-A): Maze 40, Keyhole 100, Drawer 100.
pub fn paper_training_episodes(task: &str) -> usize {
    match task {
        "maze" => 40,
        _ => 100,
    }
}

/// A whole experiment: what `experiments run` was asked to do, fully resolved.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Experiment {
    /// Task names.
    pub tasks: Vec<String>,
    /// Robot.
    pub robot: RobotKind,
    /// Conditions.
    pub conditions: Vec<Condition>,
    /// Runs per (task, condition); run `k` has seed `seed + k` in every condition, so the
    /// conditions see the same exploration data (paired).
    pub runs: usize,
    /// Base seed.
    pub seed: u64,
    /// Trainer parameters, except `seed`, `training_episodes` (per task, below) and
    /// `funnel.use_contact_modes` (per condition).
    pub params: TrainerParams,
    /// Training episodes per task, in the order of `tasks`.
    pub training_episodes: Vec<usize>,
    /// Swept parameters (`experiments sweep`); empty for a plain run. Every setting (their
    /// cross product) runs the whole grid with the same seeds, so settings are paired too.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sweep: Vec<SweepParam>,
}

/// One cell of the grid.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Cell {
    /// Index into `Experiment::tasks`.
    pub task: usize,
    /// Index into [`Experiment::settings`] (0 for a plain run).
    pub setting: usize,
    /// Condition.
    pub condition: Condition,
    /// Run index.
    pub run: usize,
}

/// What can go wrong running the protocol.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    /// The results folder holds an experiment with other settings.
    #[error(
        "{path} describes a different experiment; use another --out folder, or delete it to \
         start over (first difference: {difference})"
    )]
    Mismatch {
        /// The existing experiment file.
        path: PathBuf,
        /// What differs.
        difference: String,
    },
    /// A shard specification is malformed.
    #[error("--shard {0}: expected I/N with 1 <= I <= N")]
    Shard(String),
    /// A file could not be read, parsed or written.
    #[error("{0}")]
    File(String),
    /// The task could not be loaded or built.
    #[error(transparent)]
    Task(#[from] crate::task::TaskError),
    /// A swept setting does not apply.
    #[error(transparent)]
    Sweep(#[from] crate::sweep::SweepError),
    /// The trainer failed.
    #[error("{cell}: {source}")]
    Trainer {
        /// The run.
        cell: String,
        /// The cause.
        #[source]
        source: recovery::RecoveryError,
    },
}

/// Parses `I/N` (1-based).
pub fn parse_shard(s: &str) -> Result<(usize, usize), ProtocolError> {
    let bad = || ProtocolError::Shard(s.to_string());
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i == 0 || i > n {
        return Err(bad());
    }
    Ok((i, n))
}

impl Experiment {
    /// The settings of the sweep (one empty setting for a plain run).
    pub fn settings(&self) -> Vec<Setting> {
        crate::sweep::settings(&self.sweep)
    }

    /// Every cell of the grid, in a fixed order (task, setting, condition, run).
    pub fn cells(&self) -> Vec<Cell> {
        let mut v = Vec::new();
        let settings = crate::sweep::setting_count(&self.sweep);
        for task in 0..self.tasks.len() {
            for setting in 0..settings {
                for &condition in &self.conditions {
                    for run in 0..self.runs {
                        v.push(Cell {
                            task,
                            setting,
                            condition,
                            run,
                        });
                    }
                }
            }
        }
        v
    }

    /// The cells of shard `i` of `n` (1-based): every `n`-th cell from the `i`-th.
    pub fn shard(&self, i: usize, n: usize) -> Vec<Cell> {
        self.cells()
            .into_iter()
            .enumerate()
            .filter(|(k, _)| k % n == i - 1)
            .map(|(_, c)| c)
            .collect()
    }

    /// The folder name of a cell: `TASK-ROBOT-CONDITION-runK`, with `-setS` after the robot
    /// in a sweep.
    pub fn cell_name(&self, c: &Cell) -> String {
        let setting = if self.sweep.is_empty() {
            String::new()
        } else {
            format!("-set{}", c.setting)
        };
        format!(
            "{}-{}{setting}-{}-run{}",
            self.tasks[c.task],
            self.robot.name(),
            c.condition.name(),
            c.run
        )
    }

    /// The trainer parameters of a cell (its setting applied; unchecked).
    pub fn cell_params(&self, c: &Cell) -> Result<TrainerParams, ProtocolError> {
        Ok(self.cell_setup(c, None)?.0)
    }

    /// The task of a cell: `task` with the cell's `skill.*` settings applied.
    pub fn cell_task(&self, c: &Cell, task: &Task) -> Result<Task, ProtocolError> {
        Ok(self
            .cell_setup(c, Some(task))?
            .1
            .unwrap_or_else(|| task.clone()))
    }

    fn cell_setup(
        &self,
        c: &Cell,
        task: Option<&Task>,
    ) -> Result<(TrainerParams, Option<Task>), ProtocolError> {
        let mut p = self.params.clone();
        let setting = crate::sweep::setting(&self.sweep, c.setting);
        let mut skill = task.map(Task::skill_params).unwrap_or_default();
        let touches_skill = setting.iter().any(|(path, _)| path.starts_with("skill."));
        for (path, value) in &setting {
            crate::sweep::apply(&mut p, &mut skill, path, value)?;
        }
        p.seed = self.seed + c.run as u64;
        p.training_episodes = self.training_episodes[c.task];
        p.funnel.use_contact_modes = c.condition == Condition::ContactModes;
        let task = match task {
            Some(t) if touches_skill => Some(t.clone().with_skill(skill)),
            _ => None,
        };
        Ok((p, task))
    }

    /// Writes `DIR/experiment.ron`, or checks that the one there is identical.
    pub fn claim(&self, dir: &Path) -> Result<(), ProtocolError> {
        let path = dir.join("experiment.ron");
        let text = ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .map_err(|e| ProtocolError::File(format!("experiment: {e}")))?;
        if dir.exists() && !dir.is_dir() {
            return Err(ProtocolError::File(format!(
                "{}: --out names a file, not a folder; give a folder (new or of this experiment)",
                dir.display()
            )));
        }
        if path.exists() {
            let old = std::fs::read_to_string(&path)
                .map_err(|e| ProtocolError::File(format!("{}: {e}", path.display())))?;
            if ron::from_str::<Experiment>(&old).is_err() {
                return Err(ProtocolError::File(format!(
                    "{}: unreadable (truncated or edited?); it describes the results in {}: \
                     restore it, or use another --out folder",
                    path.display(),
                    dir.display()
                )));
            }
            if old != text {
                let difference = old
                    .lines()
                    .zip(text.lines())
                    .find(|(a, b)| a != b)
                    .map(|(a, b)| format!("`{}` here, `{}` asked", a.trim(), b.trim()))
                    .unwrap_or_else(|| "length".into());
                return Err(ProtocolError::Mismatch { path, difference });
            }
            return Ok(());
        }
        std::fs::create_dir_all(dir)
            .map_err(|e| ProtocolError::File(format!("{}: {e}", dir.display())))?;
        write_atomic(&path, &text).map_err(|e| ProtocolError::File(e.to_string()))
    }
}

/// Where a run's time went: `DIR/runs/NAME/timing.ron`, summed over every session that worked
/// on the run (a resumed run adds to it).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Wall time of the run, seconds.
    pub wall_s: f64,
    /// Time inside the simulator (resets, skill execution and probing), seconds, summed over
    /// the threads that ran episodes: with one worker thread the rest of `wall_s` is learning
    /// (model fits, value iteration, the heuristic) and bookkeeping.
    pub physics_s: f64,
    /// Worker threads of the last session (with more than one, `physics_s` can exceed the
    /// wall time, since evaluation episodes run in parallel).
    pub threads: usize,
}

impl Timing {
    /// Reads `timing.ron` of a run folder; a missing file is a run without timing (zero).
    pub fn read(cell_dir: &Path) -> Result<Timing, ProtocolError> {
        let path = cell_dir.join("timing.ron");
        match std::fs::read_to_string(&path) {
            Ok(text) => ron::from_str(&text).map_err(|e| {
                ProtocolError::File(format!(
                    "{}:{}:{}: {}",
                    path.display(),
                    e.span.start.line,
                    e.span.start.col,
                    e.code
                ))
            }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Timing::default()),
            Err(e) => Err(ProtocolError::File(format!("{}: {e}", path.display()))),
        }
    }
}

/// An environment that adds the time spent in its calls to a shared clock (nanoseconds).
struct Timed<E> {
    inner: E,
    clock: Arc<AtomicU64>,
}

impl<E> Timed<E> {
    fn time<T>(&mut self, f: impl FnOnce(&mut E) -> T) -> T {
        let t = Instant::now();
        let out = f(&mut self.inner);
        let ns = u64::try_from(t.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.clock.fetch_add(ns, Ordering::Relaxed);
        out
    }
}

impl<E: SkillEnvironment> SkillEnvironment for Timed<E> {
    type Error = E::Error;
    fn layout(&self) -> StateLayout {
        self.inner.layout()
    }
    fn reset(&mut self, seed: u64) -> Result<AugmentedState, E::Error> {
        self.time(|e| e.reset(seed))
    }
    fn execute(&mut self, skill: &Skill) -> Result<Transition, E::Error> {
        self.time(|e| e.execute(skill))
    }
}

fn io(e: impl std::fmt::Display) -> ProtocolError {
    ProtocolError::File(e.to_string())
}

/// Runs (or resumes) one cell to completion, saving after every step. `tick` is called after
/// every step with the cell's progress (steps done, steps in all).
pub fn run_cell(
    exp: &Experiment,
    cell: &Cell,
    task: &Task,
    dir: &Path,
    tick: &(dyn Fn(usize, usize) + Sync),
) -> Result<(), ProtocolError> {
    let name = exp.cell_name(cell);
    let cdir = dir.join("runs").join(&name);
    if cdir.join("done").exists() {
        return Ok(());
    }
    std::fs::create_dir_all(&cdir).map_err(io)?;
    let trainer_err = |source| ProtocolError::Trainer {
        cell: name.clone(),
        source,
    };
    let state = cdir.join("state.ron");
    let mut trainer = if state.exists() {
        let text = std::fs::read_to_string(&state).map_err(io)?;
        Trainer::load(&text).map_err(|e| {
            ProtocolError::File(format!(
                "{}: {e}; delete the folder {} to rerun this run from the start",
                state.display(),
                cdir.display()
            ))
        })?
    } else {
        let config = exp.cell_params(cell)?.check().map_err(trainer_err)?;
        Trainer::new(config, task.demonstration_for(exp.robot)).map_err(trainer_err)?
    };
    let before = Timing::read(&cdir)?;
    let started = Instant::now();
    let clock = Arc::new(AtomicU64::new(0));
    let timing_path = cdir.join("timing.ron");
    let timing_now = || {
        let t = Timing {
            wall_s: before.wall_s + started.elapsed().as_secs_f64(),
            physics_s: before.physics_s + clock.load(Ordering::Relaxed) as f64 * 1e-9,
            threads: rayon::current_num_threads(),
        };
        ron::to_string(&t).map_err(io)
    };
    let p = trainer.config().params().clone();
    let total = p.exploration_episodes + 2 + trainer.config().checkpoints() + p.training_episodes;
    let robot = exp.robot;
    let factory_task = task.clone();
    let run = |trainer: &mut Trainer| -> Result<(), ProtocolError> {
        macro_rules! go {
            ($make:expr) => {{
                let factory = || {
                    $make(&factory_task)
                        .map(|inner| Timed {
                            inner,
                            clock: Arc::clone(&clock),
                        })
                        .map_err(EnvError::from)
                };
                let mut env = factory().map_err(|e| ProtocolError::File(e.to_string()))?;
                while trainer.next_step() != Step::Done {
                    let before = trainer.checkpoints().len();
                    trainer
                        .step(&mut env, &factory, &mut NoObserver)
                        .map_err(trainer_err)?;
                    if trainer.checkpoints().len() > before {
                        if let Some(m) = trainer.model() {
                            let path = cdir.join(format!("model-checkpoint-{before}.ron"));
                            write_atomic(&path, &m.to_ron().map_err(io)?).map_err(io)?;
                        }
                    }
                    write_atomic(&state, &trainer.save().map_err(trainer_err)?).map_err(io)?;
                    write_atomic(&timing_path, &timing_now()?).map_err(io)?;
                    let done = trainer.exploration().len()
                        + trainer.training().len()
                        + trainer.checkpoints().len()
                        + usize::from(trainer.model().is_some())
                        + usize::from(trainer.demonstration_baseline().is_some());
                    tick(done, total);
                }
                Ok(())
            }};
        }
        match robot {
            RobotKind::Floating => go!(|t: &Task| t.floating_env()),
            RobotKind::Sawyer => go!(|t: &Task| t.sawyer_env()),
        }
    };
    // Build one environment up front so that a broken task fails clearly, not in a worker.
    match robot {
        RobotKind::Floating => drop(task.floating_env()?),
        RobotKind::Sawyer => drop(task.sawyer_env()?),
    }
    run(&mut trainer)?;
    write_atomic(
        &cdir.join("library.ron"),
        &trainer.library().to_ron().map_err(io)?,
    )
    .map_err(io)?;
    write_atomic(&cdir.join("episodes.csv"), &episodes_csv(&trainer)).map_err(io)?;
    write_atomic(&cdir.join("done"), "").map_err(io)
}

/// Every episode of a run: phase, checkpoint, episode, environment seed, end, success,
/// duration, return, skills executed (space-separated ids), skills generated.
pub fn episodes_csv(t: &Trainer) -> String {
    let seed = t.config().params().seed;
    let mut s = String::from(
        "phase,checkpoint,episode,env_seed,end,success,duration_s,return,skills,generated\n",
    );
    let mut row = |phase: &str, checkpoint: String, r: &recovery::EpisodeRecord| {
        let ids = |v: &[funnel_core::SkillId]| {
            v.iter()
                .map(|k| k.0.to_string())
                .collect::<Vec<_>>()
                .join(" ")
        };
        let end = match &r.end {
            recovery::EpisodeEnd::EnvironmentError { .. } => "environment_error".to_string(),
            e => format!("{e:?}").to_lowercase(),
        };
        s.push_str(&format!(
            "{phase},{checkpoint},{},{},{end},{},{:.3},{:.4},{},{}\n",
            r.episode,
            environment_seed(seed, r.phase, r.episode),
            r.success(),
            r.duration,
            r.total_reward,
            ids(&r.skills),
            ids(&r.generated)
        ));
    };
    for r in t.exploration() {
        row("exploration", String::new(), r);
    }
    for r in t.training() {
        row("training", String::new(), r);
    }
    if let Some(e) = t.demonstration_baseline() {
        for r in &e.episodes {
            row("demonstration", String::new(), r);
        }
    }
    for c in t.checkpoints() {
        for r in &c.evaluation.episodes {
            row("evaluation", c.training_episodes.to_string(), r);
        }
    }
    s
}

/// The header of `summary.csv`.
pub const SUMMARY_HEADER: &str =
    "task,robot,condition,policy,checkpoint,run,episodes,successes,success_rate,mean_time_s";

/// Rebuilds `DIR/summary.csv` from every finished run in `DIR/runs` (all shards): the
/// demonstration (`demo`, checkpoint 0), the initial model (`mdp`, checkpoint 0) and the model
/// with recovery skills (`mdp_recovery`) at every later checkpoint (training episodes done).
/// A sweep adds one column per swept parameter, named by its path, after the usual ones.
pub fn write_summary(exp: &Experiment, dir: &Path) -> Result<usize, ProtocolError> {
    let mut header = SUMMARY_HEADER.to_string();
    for p in &exp.sweep {
        header.push(',');
        header.push_str(&p.path);
    }
    let mut rows = vec![header];
    let mut finished = 0;
    let settings = exp.settings();
    for cell in exp.cells() {
        let cdir = dir.join("runs").join(exp.cell_name(&cell));
        if !cdir.join("done").exists() {
            continue;
        }
        let text = std::fs::read_to_string(cdir.join("state.ron")).map_err(io)?;
        let t = Trainer::load(&text).map_err(|source| ProtocolError::Trainer {
            cell: exp.cell_name(&cell),
            source,
        })?;
        finished += 1;
        let prefix = format!(
            "{},{},{}",
            exp.tasks[cell.task],
            exp.robot.name(),
            cell.condition.name()
        );
        let values: String = settings[cell.setting]
            .iter()
            .map(|(_, v)| format!(",{v}"))
            .collect();
        let mut push = |policy: &str, checkpoint: usize, e: &recovery::Evaluation| {
            rows.push(format!(
                "{prefix},{policy},{checkpoint},{},{},{},{:.4},{:.3}{values}",
                cell.run,
                e.episodes.len(),
                e.successes(),
                e.success_rate(),
                e.mean_duration()
            ));
        };
        if let Some(e) = t.demonstration_baseline() {
            push("demo", 0, e);
        }
        for c in t.checkpoints() {
            let policy = if c.index == 0 { "mdp" } else { "mdp_recovery" };
            push(policy, c.training_episodes, &c.evaluation);
        }
    }
    let mut text = rows.join("\n");
    text.push('\n');
    write_atomic(&dir.join("summary.csv"), &text).map_err(io)?;
    Ok(finished)
}
