//! The paper's protocol (Sec. V-A) over a grid of (task, condition, run): training runs of
//! the `recovery` trainer on the MuJoCo tasks, results on disk, resumable and shardable.
//!
//! The results folder's layout is in [`crate::layout`].
//!
//! Shards of one grid may run at once into one folder, on one machine or several sharing it
//! (a Slurm array, docs/CLUSTER.md): every writer has its own temporary files, the first shard
//! creates `experiment.ron` and the others check it, and each run's files are written only by
//! the shard that runs it. Each shard rewrites `summary.csv` with the runs finished when it
//! ends; `experiments summarize DIR` rebuilds it from all of them once every shard is done.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use funnel_core::{AugmentedState, Skill, SkillEnvironment, StateLayout, Transition};
use recovery::formats::{StoredParams, results_params_version, upgrade_params};
use recovery::{Event, Step, Trainer, TrainerParams, environment_seed};
use serde::{Deserialize, Serialize};
use sim_mujoco::{Robot, StepTally};

use crate::log::{write_atomic, write_new};
use crate::sweep::{Setting, SweepParam};
use crate::task::{EnvError, OnRobot, RobotKind, Task, TaskEnv, TaskError};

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

/// A whole experiment: what `experiments run` was asked to do, fully resolved. Written to a
/// results folder as `experiment.ron` with every field and its format version
/// ([`EXPERIMENT_FORMAT_VERSION`]); a file of an older build is upgraded as
/// `recovery::formats` says.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ExperimentFile", into = "ExperimentFile")]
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
    pub sweep: Vec<SweepParam>,
    /// Each task's [`Task::fingerprint`] on `robot`, in the order of `tasks`: a results
    /// folder refuses a different task under the same name (the mismatch names the line).
    /// Empty when read from a folder written before fingerprints.
    pub task_fingerprints: Vec<String>,
}

/// Version of `experiment.ron` this build writes (0: the files before it had a version).
pub const EXPERIMENT_FORMAT_VERSION: u32 = 1;

/// [`Experiment`] as `experiment.ron` holds it.
#[derive(Serialize, Deserialize)]
struct ExperimentFile {
    #[serde(default)]
    format_version: u32,
    tasks: Vec<String>,
    robot: RobotKind,
    conditions: Vec<Condition>,
    runs: usize,
    seed: u64,
    params: StoredParams,
    training_episodes: Vec<usize>,
    #[serde(default)]
    sweep: Vec<SweepParam>,
    #[serde(default)]
    task_fingerprints: Vec<String>,
}

impl TryFrom<ExperimentFile> for Experiment {
    type Error = String;
    fn try_from(f: ExperimentFile) -> Result<Self, String> {
        if f.format_version > EXPERIMENT_FORMAT_VERSION {
            return Err(format!(
                "format version {}, this build reads 0 to {EXPERIMENT_FORMAT_VERSION}: written \
                 by a newer build, read it with that build",
                f.format_version
            ));
        }
        let params = upgrade_params(f.params, results_params_version(f.format_version))?;
        Ok(Self {
            tasks: f.tasks,
            robot: f.robot,
            conditions: f.conditions,
            runs: f.runs,
            seed: f.seed,
            params,
            training_episodes: f.training_episodes,
            sweep: f.sweep,
            task_fingerprints: f.task_fingerprints,
        })
    }
}

impl From<Experiment> for ExperimentFile {
    fn from(e: Experiment) -> Self {
        Self {
            format_version: EXPERIMENT_FORMAT_VERSION,
            tasks: e.tasks,
            robot: e.robot,
            conditions: e.conditions,
            runs: e.runs,
            seed: e.seed,
            params: StoredParams::current(e.params),
            training_episodes: e.training_episodes,
            sweep: e.sweep,
            task_fingerprints: e.task_fingerprints,
        }
    }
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
    /// A file or folder could not be read, made or opened.
    #[error("{}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The run's environment could not be built.
    #[error(transparent)]
    Env(crate::task::EnvError),
    /// The task could not be loaded or built.
    #[error(transparent)]
    Task(#[from] crate::task::TaskError),
    /// A swept setting does not apply.
    #[error(transparent)]
    Sweep(#[from] crate::sweep::SweepError),
    /// The trainer failed.
    #[error("run {cell}")]
    Trainer {
        /// The run.
        cell: String,
        /// The cause.
        #[source]
        source: recovery::RecoveryError,
    },
}

/// The order in which to start `cells` (indices into it): by [`Experiment::cell_cost`],
/// largest first, ties in grid order, so the longest runs do not start last and leave a
/// worker idle at the end. `tasks` are the loaded tasks, indexed like `Experiment::tasks` (a
/// sweep's `skill.*` settings change neither the time limit nor the timestep).
pub fn longest_first(
    exp: &Experiment,
    cells: &[Cell],
    tasks: &[Task],
) -> Result<Vec<usize>, ProtocolError> {
    let mut costs = Vec::with_capacity(cells.len());
    for (i, c) in cells.iter().enumerate() {
        costs.push((exp.cell_cost(c, &tasks[c.task])?, i));
    }
    costs.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    Ok(costs.into_iter().map(|(_, i)| i).collect())
}

/// Runs `f` on every index of `order`, started in that order by the current rayon pool's
/// threads, each taking the next index when it is free; the results come back indexed like
/// the items (`out[i]` is `f(i)`), whatever the order. `order` is a permutation of
/// `0..order.len()`, as [`longest_first`] gives.
pub fn run_in_order<T: Send>(order: &[usize], f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let slots: Vec<std::sync::Mutex<Option<T>>> =
        order.iter().map(|_| std::sync::Mutex::new(None)).collect();
    rayon::scope(|s| {
        for _ in 0..rayon::current_num_threads() {
            s.spawn(|_| {
                while let Some(&i) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
                    let value = f(i);
                    if let Some(slot) = slots.get(i) {
                        *slot.lock().unwrap_or_else(|p| p.into_inner()) = Some(value);
                    }
                }
            });
        }
    });
    slots
        .into_iter()
        .filter_map(|m| m.into_inner().unwrap_or_else(|p| p.into_inner()))
        .collect()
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

    /// An upper bound of a cell's physics steps, for running the longest cells first: its
    /// episodes (exploration, training, and every evaluation) times the task's time limit
    /// over its timestep on the experiment's robot.
    pub fn cell_cost(&self, c: &Cell, task: &Task) -> Result<f64, ProtocolError> {
        let config = self
            .cell_params(c)?
            .check()
            .map_err(|source| ProtocolError::Trainer {
                cell: self.cell_name(c),
                source,
            })?;
        let p = config.params();
        let evaluations = config.checkpoints() + usize::from(p.evaluate_demonstration);
        let episodes = p.exploration_episodes
            + p.training_episodes
            + evaluations * p.evaluation_episodes
            + config.checkpoints() * p.validation_episodes;
        Ok(episodes as f64 * task.file().time_limit_s / task.timestep_s(self.robot))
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

    /// Writes `DIR/experiment.ron`, or checks that the one there is identical. Shards that
    /// start at once may all claim the folder: one creates the file, the others check it.
    pub fn claim(&self, dir: &Path) -> Result<(), ProtocolError> {
        let path = dir.join(crate::layout::EXPERIMENT);
        let text = ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .map_err(|e| ProtocolError::File(format!("experiment: {e}")))?;
        if dir.exists() && !dir.is_dir() {
            return Err(ProtocolError::File(format!(
                "{}: --out names a file, not a folder; give a folder (new or of this experiment)",
                dir.display()
            )));
        }
        if !path.exists() {
            std::fs::create_dir_all(dir).map_err(|e| io_at(dir, e))?;
            if write_new(&path, &text).map_err(io)? {
                return Ok(());
            }
        }
        let (old_exp, old) = read_experiment_file(&path)?;
        if old != text && old_exp == *self {
            // The same experiment, written by an older build in its form: now in this one's.
            return write_atomic(&path, &text).map_err(io);
        }
        if old != text {
            let difference = self.changed_task(&old_exp).unwrap_or_else(|| {
                old.lines()
                    .zip(text.lines())
                    .find(|(a, b)| a != b)
                    .map(|(a, b)| format!("`{}` here, `{}` asked", a.trim(), b.trim()))
                    .unwrap_or_else(|| "length".into())
            });
            return Err(ProtocolError::Mismatch { path, difference });
        }
        Ok(())
    }

    /// The first task whose fingerprint differs from `old`'s under the same name, said so.
    fn changed_task(&self, old: &Experiment) -> Option<String> {
        if self.tasks != old.tasks {
            return None;
        }
        self.tasks
            .iter()
            .zip(self.task_fingerprints.iter().zip(&old.task_fingerprints))
            .find(|(_, (new, was))| new != was)
            .map(|(name, (new, was))| {
                format!(
                    "task `{name}` is not the one this folder was run with: its task file or \
                     MJCF changed (task_fingerprints: {was} here, {new} asked)"
                )
            })
    }

    /// Reads the experiment of a results folder, `DIR/experiment.ron`.
    pub fn read(dir: &Path) -> Result<Experiment, ProtocolError> {
        let path = dir.join(crate::layout::EXPERIMENT);
        if !path.exists() {
            return Err(ProtocolError::File(format!(
                "{}: not found; is {} a results folder of `experiments run` or `sweep`?",
                path.display(),
                dir.display()
            )));
        }
        Ok(read_experiment_file(&path)?.0)
    }
}

/// `DIR/experiment.ron`, parsed and as text.
fn read_experiment_file(path: &Path) -> Result<(Experiment, String), ProtocolError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_at(path, e))?;
    match ron::from_str::<Experiment>(&text) {
        Ok(mut exp) => {
            for p in &mut exp.sweep {
                p.path = crate::sweep::current_path(&p.path).to_string();
            }
            Ok((exp, text))
        }
        Err(e) => Err(ProtocolError::File(format!(
            "{}:{}:{}: unreadable ({}; truncated or edited?); it describes the results in {}: \
             restore it, or use another --out folder",
            path.display(),
            e.span.start.line,
            e.span.start.col,
            e.code,
            path.parent().unwrap_or(Path::new(".")).display()
        ))),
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
    /// Physics steps along the skills' straight lines.
    #[serde(default)]
    pub motion_steps: u64,
    /// Physics steps settling at the end of skills.
    #[serde(default)]
    pub settle_steps: u64,
    /// Physics steps inside the contact probes.
    #[serde(default)]
    pub probe_steps: u64,
}

impl Timing {
    /// Reads `timing.ron` of a run folder; a missing file is a run without timing (zero).
    pub fn read(cell_dir: &Path) -> Result<Timing, ProtocolError> {
        let path = cell_dir.join(crate::layout::TIMING);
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
            Err(e) => Err(io_at(&path, e)),
        }
    }
}

/// Counters shared by a run's environments: nanoseconds inside the simulator, and physics
/// steps in motion, settling and probing.
#[derive(Default)]
struct Meters {
    clock_ns: AtomicU64,
    steps: [AtomicU64; 3],
}

impl Meters {
    fn add(&self, ns: u64, steps: StepTally) {
        self.clock_ns.fetch_add(ns, Ordering::Relaxed);
        for (m, v) in self
            .steps
            .iter()
            .zip([steps.motion, steps.settle, steps.probe])
        {
            m.fetch_add(v, Ordering::Relaxed);
        }
    }

    /// `before` plus what was measured in this session.
    fn timing(&self, before: &Timing, wall_s: f64) -> Timing {
        let steps = |k: usize| self.steps[k].load(Ordering::Relaxed);
        Timing {
            wall_s: before.wall_s + wall_s,
            physics_s: before.physics_s + self.clock_ns.load(Ordering::Relaxed) as f64 * 1e-9,
            threads: rayon::current_num_threads(),
            motion_steps: before.motion_steps + steps(0),
            settle_steps: before.settle_steps + steps(1),
            probe_steps: before.probe_steps + steps(2),
        }
    }
}

/// A task environment that adds the time and the physics steps of its calls to shared
/// meters.
struct Timed<R: Robot> {
    inner: TaskEnv<R>,
    meters: Arc<Meters>,
}

impl<R: Robot> Timed<R> {
    fn time<T>(&mut self, f: impl FnOnce(&mut TaskEnv<R>) -> T) -> T {
        let t = Instant::now();
        let steps0 = self.inner.step_tally();
        let out = f(&mut self.inner);
        let ns = u64::try_from(t.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.meters.add(ns, self.inner.step_tally().since(&steps0));
        out
    }
}

impl<R: Robot> SkillEnvironment for Timed<R> {
    type Error = EnvError;
    fn layout(&self) -> StateLayout {
        self.inner.layout()
    }
    fn reset(&mut self, seed: u64) -> Result<AugmentedState, EnvError> {
        self.time(|e| e.reset(seed))
    }
    fn execute(&mut self, skill: &Skill) -> Result<Transition, EnvError> {
        self.time(|e| e.execute(skill))
    }
}

/// [`ProtocolError::Io`] at `path`.
pub(crate) fn io_at(path: &Path, source: std::io::Error) -> ProtocolError {
    ProtocolError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn io(e: impl std::error::Error + 'static) -> ProtocolError {
    ProtocolError::File(crate::error_chain(&e))
}

/// What [`run_cell`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellOutcome {
    /// The run was run (or resumed) to its end.
    Ran,
    /// The run was already finished.
    AlreadyDone,
    /// Another process holds the run's lock (`runs/NAME/run.lock`) and is writing it: the run
    /// was left alone.
    Locked,
}

/// Holds the advisory lock of a run folder (`run.lock`, `flock`) until dropped; `None` when
/// another process holds it. The kernel releases the lock of a process that dies, so a
/// killed run never blocks the next.
fn lock_run(cdir: &Path) -> Result<Option<std::fs::File>, ProtocolError> {
    use std::os::fd::AsRawFd;
    let path = cdir.join(crate::layout::LOCK);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| io_at(&path, e))?;
    // SAFETY: flock on a file descriptor this function owns (open until `file` drops).
    let held = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0;
    if held {
        return Ok(Some(file));
    }
    let e = std::io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(None)
    } else {
        Err(ProtocolError::File(format!(
            "{}: lock: {e}",
            path.display()
        )))
    }
}

/// Builds one environment of the task and drops it: a broken task fails once, clearly.
struct BuildOnce;

impl OnRobot for BuildOnce {
    type Output = Result<(), TaskError>;
    fn run<R: Robot>(
        self,
        make: &(dyn Fn() -> Result<TaskEnv<R>, TaskError> + Sync),
    ) -> Self::Output {
        make().map(drop)
    }
}

/// A run being run: its trainer, its folder, and the meters of its time and steps.
struct CellRun<'a> {
    trainer: &'a mut Trainer,
    cdir: &'a Path,
    name: &'a str,
    meters: Arc<Meters>,
    before: Timing,
    started: Instant,
    tick: &'a (dyn Fn(usize, usize) + Sync),
}

impl CellRun<'_> {
    fn trainer_error(&self, source: recovery::RecoveryError) -> ProtocolError {
        ProtocolError::Trainer {
            cell: self.name.to_string(),
            source,
        }
    }

    /// Saves what the last step changed: a new checkpoint's model, the state and the timing.
    fn save(&self, checkpoints_before: usize) -> Result<(), ProtocolError> {
        if self.trainer.checkpoints().len() > checkpoints_before
            && let Some(m) = self.trainer.model()
        {
            let path = crate::layout::model_checkpoint(self.cdir, checkpoints_before);
            write_atomic(&path, &m.to_ron().map_err(io)?).map_err(io)?;
        }
        let state = self.trainer.save().map_err(|e| self.trainer_error(e))?;
        write_atomic(&self.cdir.join(crate::layout::STATE), &state).map_err(io)?;
        let timing = self
            .meters
            .timing(&self.before, self.started.elapsed().as_secs_f64());
        write_atomic(
            &self.cdir.join(crate::layout::TIMING),
            &ron::to_string(&timing).map_err(io)?,
        )
        .map_err(io)
    }
}

impl OnRobot for CellRun<'_> {
    type Output = Result<(), ProtocolError>;
    fn run<R: Robot>(
        self,
        make: &(dyn Fn() -> Result<TaskEnv<R>, TaskError> + Sync),
    ) -> Self::Output {
        let meters = &self.meters;
        let factory = || {
            make()
                .map(|inner| Timed {
                    inner,
                    meters: Arc::clone(meters),
                })
                .map_err(EnvError::from)
        };
        let mut env = factory().map_err(ProtocolError::Env)?;
        let total = self.trainer.config().total_steps();
        let cell = self
            .cdir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned());
        let mut warn = |event: &Event<'_>| {
            if let Event::ModelUpdated { report, model, .. } = event {
                for w in report.warnings() {
                    let seen = model.experiences_seen();
                    eprintln!(
                        "warning: {}: model at {seen} experiences: {w}",
                        cell.as_deref().unwrap_or("")
                    );
                }
            }
        };
        while self.trainer.next_step() != Step::Done {
            let before = self.trainer.checkpoints().len();
            let stepped = self.trainer.step(&mut env, &factory, &mut warn);
            stepped.map_err(|e| self.trainer_error(e))?;
            self.save(before)?;
            (self.tick)(self.trainer.steps_done(), total);
        }
        Ok(())
    }
}

/// Runs (or resumes) one cell to completion, saving after every step, while holding the run
/// folder's lock; a run another process is writing is left alone ([`CellOutcome::Locked`]).
/// `tick` is called after every step with the cell's progress (steps done, steps in all).
pub fn run_cell(
    exp: &Experiment,
    cell: &Cell,
    task: &Task,
    dir: &Path,
    tick: &(dyn Fn(usize, usize) + Sync),
) -> Result<CellOutcome, ProtocolError> {
    let name = exp.cell_name(cell);
    let cdir = crate::layout::run(dir, &name);
    let finished = || {
        cdir.join(crate::layout::DONE).exists() && cdir.join(crate::baselines::BASELINES).exists()
    };
    if finished() {
        return Ok(CellOutcome::AlreadyDone);
    }
    std::fs::create_dir_all(&cdir).map_err(io)?;
    let Some(_lock) = lock_run(&cdir)? else {
        return Ok(CellOutcome::Locked);
    };
    // Finished by another process between the first look and the lock.
    if finished() {
        return Ok(CellOutcome::AlreadyDone);
    }
    let trainer_err = |source| ProtocolError::Trainer {
        cell: name.clone(),
        source,
    };
    let state = cdir.join(crate::layout::STATE);
    let mut trainer = if state.exists() {
        let text = std::fs::read_to_string(&state).map_err(io)?;
        Trainer::load(&text).map_err(|e| {
            ProtocolError::File(format!(
                "{}: {}; delete the folder {} to rerun this run from the start",
                state.display(),
                crate::error_chain(&e),
                cdir.display()
            ))
        })?
    } else {
        let config = exp.cell_params(cell)?.check().map_err(trainer_err)?;
        Trainer::new(config, task.demonstration_for(exp.robot)).map_err(trainer_err)?
    };
    // Build one environment up front so that a broken task fails clearly, not in a worker.
    task.on_robot(exp.robot, BuildOnce)?;
    let cell_run = CellRun {
        trainer: &mut trainer,
        cdir: &cdir,
        name: &name,
        meters: Arc::new(Meters::default()),
        before: Timing::read(&cdir)?,
        started: Instant::now(),
        tick,
    };
    task.on_robot(exp.robot, cell_run)?;
    write_atomic(
        &cdir.join(crate::layout::LIBRARY),
        &trainer.library().to_ron().map_err(io)?,
    )
    .map_err(io)?;
    write_atomic(&cdir.join(crate::layout::EPISODES), &episodes_csv(&trainer)).map_err(io)?;
    // The baselines, also for a run finished before they existed (its `done` is there).
    if !cdir.join(crate::baselines::BASELINES).exists() {
        crate::baselines::write_baselines(&trainer, task, exp.robot, &cdir)?;
    }
    write_atomic(&cdir.join(crate::layout::DONE), "").map_err(io)?;
    Ok(CellOutcome::Ran)
}

/// Every episode of a run: phase, checkpoint, episode, environment seed, end, success,
/// duration, return, skills executed (space-separated ids), skills generated.
pub fn episodes_csv(t: &Trainer) -> String {
    let seed = t.config().params().seed;
    let mut s = String::from(
        "phase,checkpoint,episode,env_seed,end,success,duration_s,return,skills,generated\n",
    );
    let mut row = |phase: &str, checkpoint: String, r: &recovery::EpisodeRecord| {
        let ids = skill_ids;
        let end = end_name(&r.end);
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
        for r in c.validation.iter().flat_map(|v| &v.episodes) {
            row("validation", c.training_episodes.to_string(), r);
        }
        for r in &c.evaluation.episodes {
            row("evaluation", c.training_episodes.to_string(), r);
        }
    }
    s
}

/// The header of `summary.csv`: the evaluation, then what the robot executed to get there
/// ([`recovery::RobotCost`]: exploration, training and validation episodes, probes, robot
/// hours; zero for the baselines, which learn nothing).
pub const SUMMARY_HEADER: &str = "task,robot,condition,policy,checkpoint,run,episodes,successes,success_rate,mean_time_s,exploration,training,validation,probes,robot_time_h";

/// The header of the summaries written before the robot's executions were counted (read,
/// without them).
pub const SUMMARY_HEADER_V0: &str =
    "task,robot,condition,policy,checkpoint,run,episodes,successes,success_rate,mean_time_s";

/// The robot-cost fields of a summary row.
fn cost_fields(c: &recovery::RobotCost) -> String {
    format!(
        "{},{},{},{},{:.3}",
        c.exploration,
        c.training,
        c.validation,
        c.probes,
        c.robot_time_s / 3600.0
    )
}

/// Rebuilds `DIR/summary.csv` from every finished run in `DIR/runs` (all shards): the
/// demonstration (`demo`, checkpoint 0), the initial model (`mdp`, checkpoint 0) and the model
/// with recovery skills (`mdp_recovery`) at every later checkpoint (training episodes done):
/// the model each checkpoint deployed. With validation, `validation` rows hold each
/// checkpoint's validation of its newly fitted model.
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
        let cdir = crate::layout::run(dir, &exp.cell_name(&cell));
        if !cdir.join(crate::layout::DONE).exists() {
            continue;
        }
        let text = std::fs::read_to_string(cdir.join(crate::layout::STATE)).map_err(io)?;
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
        let none = cost_fields(&recovery::RobotCost::default());
        let mut push = |policy: &str, checkpoint: usize, e: &recovery::Evaluation, cost: &str| {
            rows.push(format!(
                "{prefix},{policy},{checkpoint},{},{},{},{:.4},{:.3},{cost}{values}",
                cell.run,
                e.episodes.len(),
                e.successes(),
                e.success_rate(),
                e.mean_duration()
            ));
        };
        if let Some(e) = t.demonstration_baseline() {
            push("demo", 0, e, &none);
        }
        for c in t.checkpoints() {
            let policy = if c.index == 0 { "mdp" } else { "mdp_recovery" };
            let cost = t
                .robot_cost(c.index)
                .map_or(none.clone(), |c| cost_fields(&c));
            push(policy, c.training_episodes, &c.evaluation, &cost);
            if let Some(v) = &c.validation {
                push("validation", c.training_episodes, v, &cost);
            }
        }
        for (policy, episodes) in crate::baselines::read_baselines(&cdir)? {
            let n = episodes.len();
            let successes = episodes.values().filter(|e| e.0).count();
            let time: f64 = episodes.values().map(|e| e.1).sum::<f64>() / n.max(1) as f64;
            rows.push(format!(
                "{prefix},{policy},0,{},{n},{successes},{:.4},{time:.3},{none}{values}",
                cell.run,
                successes as f64 / n.max(1) as f64,
            ));
        }
    }
    let mut text = rows.join("\n");
    text.push('\n');
    write_atomic(&dir.join(crate::layout::SUMMARY), &text).map_err(io)?;
    Ok(finished)
}

/// How an episode ended, as episodes.csv spells it (`goal`, `timeout`, `environment_error`).
pub(crate) fn end_name(end: &recovery::EpisodeEnd) -> String {
    match end {
        recovery::EpisodeEnd::EnvironmentError { .. } => "environment_error".to_string(),
        e => format!("{e:?}").to_lowercase(),
    }
}

/// Skill ids separated by spaces, as episodes.csv writes them.
pub(crate) fn skill_ids(v: &[funnel_core::SkillId]) -> String {
    v.iter()
        .map(|k| k.0.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}
