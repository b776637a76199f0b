//! The command line's commands that are not a module's own job (`fit`, `calibrate`,
//! `evaluate`, `inspect`), and what the commands share: their error type, reading files,
//! loading tasks by name, and checking `--threads`.

use std::path::{Path, PathBuf};

use funnel_core::{FunnelConfig, FunnelModel, FunnelParams};

use crate::replay::EvaluateOptions;
use crate::task::{RobotKind, Task};
use crate::{calibrate, inspect, log, replay};

/// A command's error: any error, shown with its chain of causes.
pub type BoxError = Box<dyn std::error::Error>;

/// The shipped tasks, in the paper's order.
pub const TASKS: [&str; 3] = ["maze", "keyhole", "drawer"];

/// The most worker threads `--threads` accepts.
pub const MAX_THREADS: usize = 256;

/// A file a command could not use, and why.
#[derive(Debug, thiserror::Error)]
#[error("{}", path.display())]
pub struct FileError {
    /// The file.
    pub path: PathBuf,
    /// Why.
    #[source]
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

impl FileError {
    /// `source` at `path`.
    pub fn new(path: &Path, source: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        Self {
            path: path.to_path_buf(),
            source: source.into(),
        }
    }
}

/// The text of the file at `path`; the error names it.
pub fn read(path: &Path) -> Result<String, BoxError> {
    std::fs::read_to_string(path).map_err(|e| FileError::new(path, e).into())
}

/// The RON file at `path` as a `T`; the error names the file, line and column.
pub fn read_ron<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, BoxError> {
    ron::from_str::<T>(&read(path)?).map_err(|e| {
        format!(
            "{}:{}:{}: {}",
            path.display(),
            e.span.start.line,
            e.span.start.col,
            e.code
        )
        .into()
    })
}

/// The worker threads `--threads N` gives (0: one per core).
pub fn worker_threads(threads: usize) -> usize {
    if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
}

/// An error if `--threads` asks for more than [`MAX_THREADS`].
pub fn check_threads(threads: usize) -> Result<(), BoxError> {
    if threads > MAX_THREADS {
        return Err(format!(
            "--threads {threads}: at most {MAX_THREADS} (0 = one per core; results do not \
             depend on it)"
        )
        .into());
    }
    Ok(())
}

/// Prints a warning for every demonstrated goal far outside its task's scene.
pub fn warn_far_goals(tasks: &[Task], robot: RobotKind) -> Result<(), BoxError> {
    for t in tasks {
        for w in t.far_goals(robot)? {
            eprintln!("warning: {w}");
        }
    }
    Ok(())
}

/// The task `name` names: a path to a task file ending in `.ron`, or a shipped task
/// (`assets/tasks/NAME.ron`); anything else is an error listing the shipped tasks.
pub fn load_task(name: &str) -> Result<Task, BoxError> {
    let as_path = Path::new(name);
    Ok(if as_path.extension().is_some_and(|e| e == "ron") {
        Task::load(as_path)?
    } else if crate::task::tasks_dir()
        .join(format!("{name}.ron"))
        .exists()
    {
        Task::named(name)?
    } else {
        return Err(format!(
            "unknown task `{name}`: the shipped tasks are {} (or `all`, or a path to a task \
             file ending in .ron)",
            TASKS.join(", ")
        )
        .into());
    })
}

/// The error of the drawing commands in a build without the `renderer` feature.
pub const NO_RENDERER: &str = "this build has no renderer: rebuild with `--features renderer` \
                               (after scripts/install-system-deps)";

/// [`FunnelParams`] as `fit --config` reads them: the fields that moved to the trainer's
/// parameters are refused with where they are now ([`recovery::funnel_without_moved`]).
struct FunnelFile(FunnelParams);

impl<'de> serde::Deserialize<'de> for FunnelFile {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        recovery::funnel_without_moved(d).map(Self)
    }
}

/// The checked model parameters of `fit`: the file at `path` (the paper's defaults
/// without one), without contact modes if `no_modes`.
fn load_config(path: Option<&Path>, no_modes: bool) -> Result<FunnelConfig, BoxError> {
    let mut params = match path {
        Some(p) => read_ron::<FunnelFile>(p)?.0,
        None => FunnelParams::default(),
    };
    if no_modes {
        params.use_contact_modes = false;
    }
    let where_ = path.map_or("command line".to_string(), |p| p.display().to_string());
    params.check().map_err(|e| format!("{where_}: {e}").into())
}

/// `experiments fit`: learns a model from the experience log at `experiences` and writes it
/// to `out` (atomically).
pub fn fit(
    experiences: &Path,
    out: &Path,
    config: Option<&Path>,
    no_contact_modes: bool,
) -> Result<(), BoxError> {
    let config = load_config(config, no_contact_modes)?;
    let data = log::read_experiences(experiences)?;
    let (model, report) = FunnelModel::fit(&data, &config)?;
    log::write_atomic(out, &model.to_ron()?)?;
    println!(
        "{} experiences -> {} regions ({} novel), {} funnels; Q {} after {} sweeps; wrote {}",
        data.len(),
        report.regions,
        report.novel_regions,
        report.funnels,
        if report.q_fit.converged {
            "converged"
        } else {
            "did NOT converge"
        },
        report.q_fit.sweeps,
        out.display()
    );
    for w in report.warnings() {
        eprintln!("warning: {w}");
    }
    Ok(())
}

/// What `experiments calibrate` is asked to do.
#[derive(Clone, Debug)]
pub struct CalibrateRequest {
    /// Task name or path to a task file ([`load_task`]).
    pub task: String,
    /// Robot.
    pub robot: RobotKind,
    /// Number of episodes.
    pub episodes: usize,
    /// Run seed.
    pub seed: u64,
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// Where to write every episode's steps as CSV, if anywhere.
    pub dump: Option<PathBuf>,
    /// Also print the contact states.
    pub contacts: bool,
}

/// `experiments calibrate`: runs the demonstration and prints the outcomes.
pub fn calibrate(a: CalibrateRequest) -> Result<(), BoxError> {
    if a.episodes == 0 {
        return Err("--episodes 0: calibrate at least one episode".into());
    }
    check_threads(a.threads)?;
    let task = load_task(&a.task)?;
    warn_far_goals(std::slice::from_ref(&task), a.robot)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads)
        .build()?;
    let outcomes =
        pool.install(|| calibrate::calibrate_task(&task, a.robot, a.episodes, a.seed))?;
    if let Some(path) = a.dump {
        log::write_atomic(&path, &calibrate::steps_csv(&outcomes))?;
    }
    print!("{}", calibrate::report(&task, a.robot.name(), &outcomes));
    if a.contacts {
        print!("{}", calibrate::contact_analysis(&task, &outcomes));
    }
    Ok(())
}

/// What `experiments evaluate` is asked to do.
#[derive(Clone, Debug)]
pub struct EvaluateRequest {
    /// A run folder or a results folder.
    pub dir: PathBuf,
    /// What to evaluate and how.
    pub options: EvaluateOptions,
    /// The CSV to write (one row per episode).
    pub out: PathBuf,
    /// Where to write every state of every episode as CSV, if anywhere.
    pub states: Option<PathBuf>,
    /// Worker threads (0: one per core).
    pub threads: usize,
}

/// `experiments evaluate`: evaluates the runs' checkpoints again, writes the CSVs and prints
/// the summary.
pub fn evaluate(a: EvaluateRequest) -> Result<(), BoxError> {
    check_threads(a.threads)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads)
        .build()?;
    let evals = pool.install(|| replay::evaluate_folder(&a.dir, &a.options))?;
    log::write_atomic(&a.out, &replay::evaluations_csv(&evals))?;
    if let Some(path) = a.states {
        log::write_atomic(&path, &replay::states_csv(&evals))?;
    }
    print!("{}", replay::evaluations_summary(&evals));
    Ok(())
}

/// `experiments inspect`: a model's text summary, Graphviz DOT (with the experiences of the
/// log at `experiences`, if given), or what it makes of one state (`state`, as `--state`
/// takes it).
pub fn inspect(
    model: &Path,
    dot: bool,
    experiences: Option<&Path>,
    state: Option<&str>,
) -> Result<(), BoxError> {
    let text = read(model)?;
    let m = FunnelModel::from_ron(&text).map_err(|e| FileError::new(model, e))?;
    if let Some(state) = state {
        let z = inspect::parse_state(state, m.layout())?;
        print!("{}", inspect::at_state(&m, &z)?);
    } else if dot {
        let exps = experiences.map(log::read_experiences).transpose()?;
        print!("{}", inspect::dot(&m, exps.as_deref())?);
    } else {
        print!("{}", inspect::summary(&m));
    }
    Ok(())
}
