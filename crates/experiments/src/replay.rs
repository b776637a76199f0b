//! A finished (or interrupted) run folder, loaded: its trainer state, library and the frozen
//! model of one checkpoint; and its evaluation episodes run again, as recorded or under other
//! evaluation settings and on fresh episodes (`experiments evaluate`).

use std::ops::Range;
use std::path::{Path, PathBuf};

use funnel_core::{AugmentedState, FunnelError, FunnelModel, Skill, Transition};
use rayon::prelude::*;
use recovery::{EpisodeHook, EpisodeRecord, HookError, SkillLibrary, Trainer};
use sim_mujoco::Robot;

use crate::task::{OnRobot, RobotKind, Task, TaskEnv, TaskError};

/// What can go wrong loading or replaying a run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A file of the run is missing or malformed.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The run cannot be used as asked.
    #[error("{run}: {message}")]
    Run {
        /// The run folder.
        run: PathBuf,
        /// Why.
        message: String,
    },
    /// An episode could not be run (the message holds the whole cause).
    #[error("{run}: evaluation episode {episode}: {message}")]
    Episode {
        /// The run folder.
        run: PathBuf,
        /// The episode.
        episode: usize,
        /// What failed.
        message: String,
    },
    /// The task could not be built.
    #[error(transparent)]
    Task(#[from] TaskError),
}

/// The files of one run folder (`TASK-ROBOT-CONDITION-runK`), loaded and checked against
/// each other.
pub struct RunFiles {
    /// The run folder.
    pub dir: PathBuf,
    /// The trainer's saved state (configuration, records).
    pub trainer: Trainer,
    /// The run's skill library (`library.ron`, or the state's when that file is missing).
    pub library: SkillLibrary,
    /// The frozen model `checkpoint` deployed and evaluated: `model-checkpoint-J.ron` of the
    /// checkpoint `J` whose fitted model it deployed (itself, without validation).
    pub model: FunnelModel,
    /// The checkpoint loaded.
    pub checkpoint: usize,
    /// The task.
    pub task: Task,
    /// The robot, from the folder's name.
    pub robot: RobotKind,
}

fn read_file(path: &Path) -> Result<String, ReplayError> {
    std::fs::read_to_string(path).map_err(|e| ReplayError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn file_error(path: &Path, e: &(dyn std::error::Error + 'static)) -> ReplayError {
    ReplayError::File {
        path: path.to_path_buf(),
        message: crate::error_chain(e),
    }
}

/// The robot and task named by a run folder `TASK-ROBOT-CONDITION-runK`.
fn parse_run_name(dir: &Path) -> Result<(RobotKind, Option<String>), ReplayError> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut parts = name.rsplitn(4, '-');
    let (_run, _condition, robot, task) = (parts.next(), parts.next(), parts.next(), parts.next());
    let robot = match robot {
        Some("floating") => RobotKind::Floating,
        Some("sawyer") => RobotKind::Sawyer,
        _ => {
            return Err(ReplayError::Run {
                run: dir.to_path_buf(),
                message: "not a run folder: expected a name TASK-ROBOT-CONDITION-runK with \
                          ROBOT `floating` or `sawyer`"
                    .into(),
            });
        }
    };
    Ok((robot, task.map(str::to_string)))
}

/// Loads the run in `dir` with the model of `checkpoint` (`None`: the last one saved); the
/// task is `task`, or `assets/tasks/TASK.ron` with TASK from the folder's name.
///
/// # Errors
/// A folder that is not a run, a missing or malformed file ([`ReplayError::File`] names it),
/// a model that names skills the library lacks, or a checkpoint without a recorded
/// evaluation.
pub fn load_run(
    dir: &Path,
    checkpoint: Option<usize>,
    task: Option<Task>,
) -> Result<RunFiles, ReplayError> {
    let run_err = |message: String| ReplayError::Run {
        run: dir.to_path_buf(),
        message,
    };
    let (robot, task_name) = parse_run_name(dir)?;
    let task = match (task, task_name) {
        (Some(t), Some(name)) if t.name() != name => {
            return Err(run_err(format!(
                "is a `{name}` run; the task given is `{}` ({})",
                t.name(),
                t.path().display()
            )));
        }
        (Some(t), _) => t,
        (None, Some(t)) => Task::named(&t)?,
        (None, None) => return Err(run_err("no task in the folder's name".into())),
    };
    let state_path = dir.join(crate::layout::STATE);
    let trainer =
        Trainer::load(&read_file(&state_path)?).map_err(|e| file_error(&state_path, &e))?;
    let library_path = dir.join(crate::layout::LIBRARY);
    let library = if library_path.exists() {
        SkillLibrary::from_ron(&read_file(&library_path)?)
            .map_err(|e| file_error(&library_path, &e))?
    } else {
        trainer.library().clone()
    };
    let checkpoint = match checkpoint {
        Some(c) => c,
        None => crate::figures::last_checkpoint(dir)
            .ok_or_else(|| run_err("no model-checkpoint-C.ron in the run folder".into()))?,
    };
    let Some(recorded) = trainer.checkpoints().get(checkpoint) else {
        return Err(run_err(format!(
            "checkpoint {checkpoint} has no recorded evaluation (the run has {})",
            trainer.checkpoints().len()
        )));
    };
    let model_path = crate::layout::model_checkpoint(dir, recorded.deployed_checkpoint());
    let model =
        FunnelModel::from_ron(&read_file(&model_path)?).map_err(|e| file_error(&model_path, &e))?;
    if let Some(s) = model.skills().find(|s| library.get(*s).is_none()) {
        return Err(ReplayError::File {
            path: model_path,
            message: format!("names skill {s}, which the run's library lacks"),
        });
    }
    Ok(RunFiles {
        dir: dir.to_path_buf(),
        trainer,
        library,
        model,
        checkpoint,
        task,
        robot,
    })
}

/// Runs evaluation episodes `episodes` of the run's checkpoint with its frozen model (the
/// run's own, or one with other greedy values) through the deployed policy
/// ([`funnel_core::GreedyPolicy`]), on the current rayon pool. Episodes below the run's
/// `evaluation_episodes` are the recorded ones (with the run's own model they reproduce the
/// records); higher indices are fresh episodes of the same stream.
///
/// # Errors
/// The task's environment cannot be built, or an episode fails outside the environment (an
/// environment error ends that episode as a recorded failure instead).
pub fn evaluate_run(
    run: &RunFiles,
    episodes: Range<usize>,
) -> Result<Vec<ReplayedEpisode>, ReplayError> {
    run.task.on_robot(run.robot, Evaluate { run, episodes })
}

/// [`evaluate_run`] on the run's robot.
struct Evaluate<'a> {
    run: &'a RunFiles,
    episodes: Range<usize>,
}

impl OnRobot for Evaluate<'_> {
    type Output = Result<Vec<ReplayedEpisode>, ReplayError>;
    fn run<R: Robot>(
        self,
        make: &(dyn Fn() -> Result<TaskEnv<R>, TaskError> + Sync),
    ) -> Self::Output {
        evaluate_with(self.run, self.episodes, make)
    }
}

/// One replayed episode: its record, and the state after the reset and after every skill.
#[derive(Clone, Debug)]
pub struct ReplayedEpisode {
    /// What the episode did.
    pub record: EpisodeRecord,
    /// `states[0]` after the reset, `states[i]` after the `i`-th skill.
    pub states: Vec<AugmentedState>,
}

/// The hook that keeps every state of an episode.
struct StateLog(Vec<AugmentedState>);

impl<E> EpisodeHook<E> for StateLog {
    fn after_reset(&mut self, _: &mut E, z: &AugmentedState) -> Result<(), HookError> {
        self.0.push(z.clone());
        Ok(())
    }

    fn after_skill(&mut self, _: &mut E, _: &Skill, tr: &Transition) -> Result<(), HookError> {
        self.0.push(tr.next.clone());
        Ok(())
    }
}

fn evaluate_with<R: Robot>(
    run: &RunFiles,
    episodes: Range<usize>,
    factory: &(dyn Fn() -> Result<TaskEnv<R>, TaskError> + Sync),
) -> Result<Vec<ReplayedEpisode>, ReplayError> {
    episodes
        .into_par_iter()
        .map_init(
            || (factory(), run.library.clone()),
            |(env, library), e| {
                let env = env.as_mut().map_err(|err| ReplayError::Run {
                    run: run.dir.clone(),
                    message: crate::error_chain(err),
                })?;
                let mut log = StateLog(Vec::new());
                let record = run
                    .trainer
                    .replay_evaluation(env, &run.model, library, run.checkpoint, e, &mut log)
                    .map_err(|err| ReplayError::Episode {
                        run: run.dir.clone(),
                        episode: e,
                        message: crate::error_chain(&err),
                    })?;
                Ok(ReplayedEpisode {
                    record,
                    states: log.0,
                })
            },
        )
        .collect()
}

/// What `experiments evaluate` runs.
#[derive(Clone, Debug, Default)]
pub struct EvaluateOptions {
    /// The checkpoint (`None`: each run's last).
    pub checkpoint: Option<usize>,
    /// The first episode index: 0 replays the recorded episodes; an index at or beyond the
    /// run's `evaluation_episodes` starts fresh ones.
    pub first_episode: usize,
    /// How many episodes (`None`: the run's `evaluation_episodes`).
    pub episodes: Option<usize>,
    /// Rank the mean values, as the paper's greedy rule does, instead of the pessimistic
    /// ones ([`FunnelModel::without_greedy_prior`]): what the run would have evaluated with
    /// `funnel.greedy_prior_count: 0`.
    pub paper_greedy: bool,
    /// Another `funnel.greedy_prior_count` (`None`: the model's own): the greedy values are
    /// refitted on the run's experiences ([`FunnelModel::with_greedy_prior_count`]), what the
    /// run would have evaluated with that count.
    pub greedy_prior_count: Option<f64>,
    /// Another `funnel.greedy_retry_values` (`None`: the model's own), refitted on the
    /// run's experiences ([`FunnelModel::with_greedy_retry_values`]) after the options above.
    pub greedy_retry_values: Option<usize>,
    /// The task file the runs were made with (`None`: the shipped task their folder names).
    pub task: Option<PathBuf>,
}

/// One run's evaluation.
#[derive(Clone, Debug)]
pub struct RunEvaluation {
    /// The run folder's name, `TASK-ROBOT-CONDITION-runK`.
    pub run: String,
    /// The checkpoint evaluated.
    pub checkpoint: usize,
    /// The episodes, in order.
    pub episodes: Vec<ReplayedEpisode>,
}

/// The run folders of `dir`: `dir` itself if it holds a `state.ron`, else every folder in
/// `dir/runs` that does, by name.
///
/// # Errors
/// `dir` is neither a run nor a results folder.
pub fn run_folders(dir: &Path) -> Result<Vec<PathBuf>, ReplayError> {
    if dir.join(crate::layout::STATE).is_file() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let runs = dir.join(crate::layout::RUNS);
    let entries = std::fs::read_dir(&runs).map_err(|e| ReplayError::File {
        path: runs.clone(),
        message: format!("{e} (expected a run folder with state.ron, or a results folder)"),
    })?;
    let mut out: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join(crate::layout::STATE).is_file())
        .collect();
    out.sort();
    Ok(out)
}

/// The experiment of the results folder that holds run folder `run_dir`
/// (`RESULTS/runs/RUN`), `None` for a run outside a results folder.
fn results_experiment(run_dir: &Path) -> Result<Option<crate::protocol::Experiment>, ReplayError> {
    let Some(results) = run_dir.parent().and_then(Path::parent) else {
        return Ok(None);
    };
    if !results.join(crate::layout::EXPERIMENT).is_file() {
        return Ok(None);
    }
    crate::protocol::Experiment::read(results)
        .map(Some)
        .map_err(|e| ReplayError::Run {
            run: run_dir.to_path_buf(),
            message: crate::error_chain(&e),
        })
}

/// Refuses a run whose results folder's experiment `exp` recorded another fingerprint for
/// its task than the task it is about to be evaluated with: replaying a model in other
/// physics would not be the run's evaluation. Runs outside a results folder, or from one
/// written before fingerprints, are not checked.
fn check_fingerprint(
    run: &RunFiles,
    exp: Option<&crate::protocol::Experiment>,
) -> Result<(), ReplayError> {
    let name = run.task.name();
    let Some(recorded) = exp.and_then(|exp| {
        exp.tasks
            .iter()
            .position(|t| t == name)
            .and_then(|i| exp.task_fingerprints.get(i))
    }) else {
        return Ok(());
    };
    let now = run.task.fingerprint(run.robot)?;
    if &now == recorded {
        return Ok(());
    }
    Err(ReplayError::Run {
        run: run.dir.clone(),
        message: format!(
            "was run with another `{name}` task than {} (task_fingerprints: {recorded} in \
             experiment.ron, {now} now); pass the task file it ran with as --task",
            run.task.path().display()
        ),
    })
}

/// Refuses a run whose results folder (the folder above `runs/`) recorded another
/// fingerprint for the run's task than the task it was loaded with (see
/// [`crate::task::Task::fingerprint`]); a run outside a results folder is not checked.
///
/// # Errors
/// An unreadable `experiment.ron`, or a task that is not the one the run was made with.
pub fn check_task(run: &RunFiles) -> Result<(), ReplayError> {
    check_fingerprint(run, results_experiment(&run.dir)?.as_ref())
}

/// The run's frozen model with the greedy values `opts` asks for.
fn greedy_model(run: &RunFiles, opts: &EvaluateOptions) -> Result<FunnelModel, FunnelError> {
    let experiences = run.trainer.experiences();
    let mut model = if opts.paper_greedy {
        run.model.clone().without_greedy_prior()
    } else if let Some(count) = opts.greedy_prior_count {
        run.model.with_greedy_prior_count(count, experiences)?
    } else {
        run.model.clone()
    };
    if let Some(n) = opts.greedy_retry_values {
        model = model.with_greedy_retry_values(n, experiences)?;
    }
    Ok(model)
}

/// Evaluates every run in `dir` ([`run_folders`]) as `opts` says, one run after the other,
/// each run's episodes on the current rayon pool.
///
/// # Errors
/// As [`load_run`] and [`evaluate_run`]; an invalid setting names its field.
pub fn evaluate_folder(
    dir: &Path,
    opts: &EvaluateOptions,
) -> Result<Vec<RunEvaluation>, ReplayError> {
    let mut out = Vec::new();
    let folders = run_folders(dir)?;
    let task = opts.task.as_deref().map(Task::load).transpose()?;
    // Every folder of `run_folders` has the same parent, hence the same results folder.
    let exp = match folders.first() {
        Some(first) => results_experiment(first)?,
        None => None,
    };
    for folder in folders {
        let mut run = load_run(&folder, opts.checkpoint, task.clone())?;
        check_fingerprint(&run, exp.as_ref())?;
        run.model = greedy_model(&run, opts).map_err(|e| ReplayError::Run {
            run: folder.clone(),
            message: crate::error_chain(&e),
        })?;
        let count = opts
            .episodes
            .unwrap_or(run.trainer.config().evaluation_episodes);
        let range = opts.first_episode..opts.first_episode + count;
        let episodes = evaluate_run(&run, range)?;
        out.push(RunEvaluation {
            run: folder
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            checkpoint: run.checkpoint,
            episodes,
        });
    }
    Ok(out)
}

/// The episodes as CSV: `run,checkpoint,episode,end,success,skills`.
pub fn evaluations_csv(evals: &[RunEvaluation]) -> String {
    let mut s = String::from("run,checkpoint,episode,end,success,skills\n");
    for r in evals {
        for e in r.episodes.iter().map(|e| &e.record) {
            s.push_str(&format!(
                "{},{},{},{},{},{}\n",
                r.run,
                r.checkpoint,
                e.episode,
                crate::protocol::end_name(&e.end),
                e.success(),
                crate::protocol::skill_ids(&e.skills)
            ));
        }
    }
    s
}

/// Every state of every episode as CSV: `run,episode,step,skill,` then the state's pose,
/// object and mode parts (`pose.0, ..., object.0, ..., mode.0, ...`); step 0 is the reset
/// (no skill), step `i` the state after the `i`-th skill.
pub fn states_csv(evals: &[RunEvaluation]) -> String {
    let mut s = String::new();
    let header = |z: &AugmentedState| {
        let l = z.layout();
        let mut h = String::from("run,episode,step,skill");
        for (part, n) in [("pose", l.pose), ("object", l.object), ("mode", l.mode)] {
            for k in 0..n {
                h.push_str(&format!(",{part}.{k}"));
            }
        }
        h
    };
    for r in evals {
        for e in &r.episodes {
            if s.is_empty()
                && let Some(z) = e.states.first()
            {
                s.push_str(&header(z));
                s.push('\n');
            }
            for (i, z) in e.states.iter().enumerate() {
                let skill = i
                    .checked_sub(1)
                    .and_then(|k| e.record.skills.get(k))
                    .map_or(String::new(), |k| k.0.to_string());
                s.push_str(&format!("{},{},{i},{skill}", r.run, e.record.episode));
                for v in z.pose.iter().chain(&z.object).chain(&z.mode) {
                    s.push_str(&format!(",{v:.4}"));
                }
                s.push('\n');
            }
        }
    }
    s
}

/// Mean success and its standard error over the runs of each group (the run name without
/// its `-runK`), as a Markdown table.
pub fn evaluations_summary(evals: &[RunEvaluation]) -> String {
    let mut groups: Vec<(String, Vec<f64>)> = Vec::new();
    for r in evals {
        let group = r.run.rsplit_once("-run").map_or(r.run.as_str(), |g| g.0);
        let n = r.episodes.len().max(1) as f64;
        let rate = r.episodes.iter().filter(|e| e.record.success()).count() as f64 / n;
        match groups.iter_mut().find(|g| g.0 == group) {
            Some(g) => g.1.push(rate),
            None => groups.push((group.to_string(), vec![rate])),
        }
    }
    let mut s = String::from("| runs | n | success | s.e. |\n|---|---:|---:|---:|\n");
    for (g, rates) in &groups {
        let (mean, sd) = crate::report::mean_sd(rates);
        let se = sd / (rates.len() as f64).sqrt();
        s.push_str(&format!(
            "| {g} | {} | {:.3} | {:.3} |\n",
            rates.len(),
            mean,
            se
        ));
    }
    s
}
