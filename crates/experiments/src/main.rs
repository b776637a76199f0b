//! The `experiments` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use experiments::protocol::{self, Condition, Experiment};
use experiments::sweep::{self, SweepParam};
use experiments::task::{RobotKind, Task};
use experiments::{calibrate, inspect, log};
use funnel_core::{FunnelConfig, FunnelModel, FunnelParams, GreedyCap, GreedyPrior};

#[derive(Parser)]
#[command(
    name = "experiments",
    version,
    about = "Funnels, contact modes and recovery skills: experiments and tools"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Learn a model from a logged experience file (CSV with the documented header, or RON).
    Fit {
        /// The experience log (`.csv`, or `.ron` holding a list of experiences).
        #[arg(long)]
        experiences: PathBuf,
        /// Where to write the model (RON), atomically.
        #[arg(long)]
        out: PathBuf,
        /// Hyperparameters (RON, any subset of `FunnelParams` fields); paper defaults otherwise.
        #[arg(long)]
        config: Option<PathBuf>,
        /// The paper's ablation: ignore the contact-mode observation.
        #[arg(long)]
        no_contact_modes: bool,
    },
    /// The paper's protocol on a grid of (task, condition, run): exploration, the initial
    /// model, training with recovery skills, frozen evaluations; results in DIR.
    Run(RunArgs),
    /// `run` over a grid of parameter settings: every option of `run`, plus `--set
    /// PATH=V1,V2,...` (repeatable; the settings are the cross product), paired (the same
    /// seeds in every setting); `DIR/summary.csv` gets a column per swept parameter and
    /// `DIR/report.md` the paired differences (docs/RESULTS.md, the contact-mode study).
    Sweep {
        /// The grid, as for `run`.
        #[command(flatten)]
        run: RunArgs,
        /// A swept parameter and its values, e.g. `funnel.mode_distance_weight=1,3,10`;
        /// paths name fields of the trainer (`reuse_radius`), the model (`funnel.eps_s`) or
        /// the skills (`skill.speed_cm_s`); values are written as in a RON config.
        #[arg(long = "set", required = true)]
        set: Vec<String>,
    },
    /// Every task, both conditions, the paper's episode counts and 10 runs (2 with --quick),
    /// then `DIR/summary.csv` and `DIR/report.md`.
    Paper {
        /// Robot.
        #[arg(long, value_enum, default_value = "floating")]
        robot: RobotKind,
        /// Fewer runs (2) and evaluation episodes (30).
        #[arg(long)]
        quick: bool,
        /// Runs per (task, condition) (default: the paper's 10, or 2 with --quick).
        #[arg(long)]
        runs: Option<usize>,
        /// Results folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Worker threads (0: one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// Rebuild `DIR/summary.csv` and `DIR/report.md` from the finished runs in DIR (all
    /// shards), without running anything: the last step of a sharded grid (docs/CLUSTER.md).
    /// Prints how many runs of the grid are finished and names the others.
    Summarize {
        /// The results folder (of `run`, `sweep` or `paper`).
        dir: PathBuf,
    },
    /// Execute a task's demonstration with action noise; print outcomes by failure mode and
    /// `success_rate: X.XXX`.
    Calibrate(CalibrateArgs),
    /// Evaluate the frozen models of runs again: a checkpoint's evaluation episodes as
    /// recorded, fresh ones (`--first-episode` at or beyond the run's count), or under
    /// another greedy repeat limit; writes every episode to OUT (CSV) and prints the mean
    /// success per task, robot and condition.
    Evaluate(EvaluateArgs),
    /// (Re)draw the figures (Fig. 5 and Fig. 6, PNG and SVG; Fig. 3 when DIR has a Maze run
    /// with contact modes) from the results in DIR (all shards merged) into DIR/figures; for
    /// a sweep's folder, the contact-mode effect per setting (`fig_sweep_TASK_ROBOT`).
    Figures {
        /// The results folder.
        dir: PathBuf,
    },
    /// Draw each task's scene (the paper's Fig. 4) as PNG into DIR: needs the `renderer`
    /// feature (`cargo run --release -p experiments --features renderer -- pictures`).
    Pictures {
        /// Task name, or `all`.
        #[arg(long, default_value = "all")]
        task: String,
        /// Output folder.
        #[arg(long, default_value = "results/pictures")]
        out: PathBuf,
    },
    /// Draw a filmstrip (the paper's Fig. 7) of an evaluation episode of one run that reaches
    /// the goal after a generated recovery skill got it out of an error state: replayed in
    /// MuJoCo, a frame after every skill. Needs the `renderer` feature.
    Filmstrip(FilmstripArgs),
    /// Print a model's regions, funnels and values, or Graphviz DOT of its structure.
    Inspect {
        /// The model file.
        model: PathBuf,
        /// Print Graphviz DOT instead of text.
        #[arg(long)]
        dot: bool,
        /// Experiences to draw transitions from (with `--dot`).
        #[arg(long)]
        experiences: Option<PathBuf>,
    },
}

#[derive(clap::Args, Clone)]
struct RunArgs {
    /// Task name or `all`.
    #[arg(long, default_value = "all")]
    task: String,
    /// Robot.
    #[arg(long, value_enum, default_value = "floating")]
    robot: RobotKind,
    /// Only the ablation without contact modes.
    #[arg(long, conflicts_with = "both_conditions")]
    no_contact_modes: bool,
    /// Both conditions, with and without contact modes (paired runs).
    #[arg(long)]
    both_conditions: bool,
    /// Runs per (task, condition). Paper: 10. Default 10, or 2 with --quick.
    #[arg(long)]
    runs: Option<usize>,
    /// Base seed; run k uses seed + k.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Trainer parameters (RON, any subset of `recovery::TrainerParams`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Training episodes for every task (default: the paper's 40 / 100 / 100).
    #[arg(long)]
    training: Option<usize>,
    /// Results folder.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Fewer runs (2) and evaluation episodes (30): minutes instead of hours.
    #[arg(long)]
    quick: bool,
    /// Run only the I-th of N slices of the grid (1-based), e.g. for a Slurm array.
    #[arg(long)]
    shard: Option<String>,
    /// Worker threads (0: one per core). Results do not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

type BoxError = Box<dyn std::error::Error>;

fn read(path: &std::path::Path) -> Result<String, BoxError> {
    std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()).into())
}

fn read_ron<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T, BoxError> {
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

fn load_config(path: Option<&PathBuf>, no_modes: bool) -> Result<FunnelConfig, BoxError> {
    let mut params = match path {
        Some(p) => read_ron::<FunnelParams>(p)?,
        None => FunnelParams::default(),
    };
    if no_modes {
        params.use_contact_modes = false;
    }
    let where_ = path.map_or("command line".to_string(), |p| p.display().to_string());
    params.check().map_err(|e| format!("{where_}: {e}").into())
}

/// `--greedy-prior`'s values.
#[derive(Clone, Copy, clap::ValueEnum)]
enum GreedyPriorArg {
    /// `GreedyPrior::Chain`.
    Chain,
    /// `GreedyPrior::Once`.
    Once,
    /// `GreedyPrior::Returns`.
    Returns,
}

/// `funnel.greedy_cap` on the command line.
#[derive(Clone, Copy, clap::ValueEnum)]
enum GreedyCapArg {
    /// `GreedyCap::None`.
    None,
    /// `GreedyCap::RealisedReturns`.
    RealisedReturns,
}

impl From<GreedyCapArg> for GreedyCap {
    fn from(a: GreedyCapArg) -> Self {
        match a {
            GreedyCapArg::None => Self::None,
            GreedyCapArg::RealisedReturns => Self::RealisedReturns,
        }
    }
}

impl From<GreedyPriorArg> for GreedyPrior {
    fn from(a: GreedyPriorArg) -> Self {
        match a {
            GreedyPriorArg::Chain => Self::Chain,
            GreedyPriorArg::Once => Self::Once,
            GreedyPriorArg::Returns => Self::Returns,
        }
    }
}

/// `--greedy-repeat-limit`: `none` or a count >= 1.
fn parse_repeat_limit(s: &str) -> Result<Option<usize>, BoxError> {
    if s == "none" {
        return Ok(None);
    }
    match s.parse::<usize>() {
        Ok(k) if k >= 1 => Ok(Some(k)),
        _ => {
            Err(format!("--greedy-repeat-limit {s}: expected `none` or a whole number >= 1").into())
        }
    }
}

/// The most worker threads `--threads` accepts.
const MAX_THREADS: usize = 256;

/// The worker threads `--threads N` gives (0: one per core).
fn worker_threads(threads: usize) -> usize {
    if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
}

fn check_threads(threads: usize) -> Result<(), BoxError> {
    if threads > MAX_THREADS {
        return Err(format!(
            "--threads {threads}: at most {MAX_THREADS} (0 = one per core; results do not \
             depend on it)"
        )
        .into());
    }
    Ok(())
}

/// The shipped tasks, in the paper's order.
const TASKS: [&str; 3] = ["maze", "keyhole", "drawer"];

#[cfg(feature = "renderer")]
fn pictures(task: &str, out: &std::path::Path) -> Result<(), BoxError> {
    let names: Vec<&str> = if task == "all" {
        TASKS.to_vec()
    } else {
        vec![task]
    };
    for name in names {
        let t = load_task(name)?;
        for path in experiments::picture::task_pictures(&t, out)? {
            println!("wrote {}", path.display());
        }
    }
    Ok(())
}

#[cfg(not(feature = "renderer"))]
fn pictures(_task: &str, _out: &std::path::Path) -> Result<(), BoxError> {
    Err(
        "this build has no renderer: rebuild with `--features renderer` (after \
         scripts/install-system-deps)"
            .into(),
    )
}

/// The `calibrate` subcommand's arguments.
#[derive(clap::Args)]
struct CalibrateArgs {
    /// Task name (a file `assets/tasks/NAME.ron`) or a path to a task file.
    #[arg(long)]
    task: String,
    /// Robot.
    #[arg(long, value_enum, default_value = "floating")]
    robot: RobotKind,
    /// Number of episodes.
    #[arg(long, default_value_t = 200)]
    episodes: usize,
    /// Run seed (episode seeds derive from it).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (0: one per core). Results do not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Also print every episode's steps (state, o_m) as CSV to this file.
    #[arg(long)]
    dump: Option<PathBuf>,
    /// Also print the contact states: nominal o_m per skill, and how close each failure
    /// mode lies to a nominal state in pose and in o_m.
    #[arg(long)]
    contacts: bool,
}

/// The `evaluate` subcommand's arguments.
#[derive(clap::Args)]
struct EvaluateArgs {
    /// A run folder (`DIR/runs/TASK-ROBOT-CONDITION-runK`) or a results folder (every
    /// run in `DIR/runs`).
    dir: PathBuf,
    /// The checkpoint (default: each run's last).
    #[arg(long)]
    checkpoint: Option<usize>,
    /// The first evaluation episode; the run's recorded episodes are 0 to M-1.
    #[arg(long, default_value_t = 0)]
    first_episode: usize,
    /// Episodes per run (default: the run's M).
    #[arg(long)]
    episodes: Option<usize>,
    /// The greedy policy's repeat limit, a number or `none` (default: the run's own).
    #[arg(long)]
    greedy_repeat_limit: Option<String>,
    /// Rank the mean values (the paper's greedy rule), not the pessimistic ones of
    /// `funnel.greedy_prior_count`.
    #[arg(long, conflicts_with_all = ["greedy_prior_count", "greedy_prior"])]
    paper_greedy: bool,
    /// Pessimistic greedy values with this `funnel.greedy_prior_count`, refitted on the
    /// run's experiences (default: the run's own).
    #[arg(long)]
    greedy_prior_count: Option<f64>,
    /// Pessimistic greedy values formed by this `funnel.greedy_prior` rule, refitted on
    /// the run's experiences (default: the run's own).
    #[arg(long, value_enum)]
    greedy_prior: Option<GreedyPriorArg>,
    /// Greedy values bounded by this `funnel.greedy_cap`, refitted on the run's
    /// experiences (default: the run's own).
    #[arg(long, value_enum)]
    greedy_cap: Option<GreedyCapArg>,
    /// The task file the runs were made with (default: the shipped task their folder
    /// names; a run whose results folder recorded another task is refused).
    #[arg(long)]
    task: Option<PathBuf>,
    /// The CSV to write (one row per episode).
    #[arg(long)]
    out: PathBuf,
    /// Also write every state of every episode (after the reset and after each skill)
    /// to this CSV.
    #[arg(long)]
    states: Option<PathBuf>,
    /// Worker threads (0: one per core). Results do not depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

/// The `filmstrip` subcommand's arguments.
#[derive(clap::Args)]
#[cfg_attr(not(feature = "renderer"), allow(dead_code))]
struct FilmstripArgs {
    /// The run folder, `DIR/runs/TASK-ROBOT-CONDITION-runK`.
    run: PathBuf,
    /// The checkpoint whose frozen model and evaluation episodes are used (default: the
    /// last).
    #[arg(long)]
    checkpoint: Option<usize>,
    /// Replay this evaluation episode instead of searching for one.
    #[arg(long)]
    episode: Option<usize>,
    /// Replay at most this many candidate episodes while searching.
    #[arg(long, default_value_t = 30)]
    max_search: usize,
    /// The task file, if the run's task is not `assets/tasks/TASK.ron`.
    #[arg(long)]
    task: Option<String>,
    /// Camera elevation, degrees (negative looks down).
    #[arg(long, default_value_t = -75.0, allow_negative_numbers = true)]
    elevation: f64,
    /// Camera azimuth, degrees (MuJoCo's convention).
    #[arg(long, default_value_t = 90.0, allow_negative_numbers = true)]
    azimuth: f64,
    /// Camera distance, m (default: the task's picture view).
    #[arg(long)]
    distance: Option<f64>,
    /// Point the camera looks at, task-frame cm, `X,Y,Z` (default: the task's picture
    /// view).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    lookat: Option<Vec<f64>>,
    /// Size of one frame, pixels, `WxH` (at most 640x480).
    #[arg(long, default_value = "240x420")]
    frame: String,
    /// The PNG to write (default: RUN/filmstrip-checkpoint-C.png).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[cfg(feature = "renderer")]
fn filmstrip(a: FilmstripArgs) -> Result<(), BoxError> {
    use experiments::picture::{FilmstripOptions, filmstrip_from_run};
    use sim_mujoco::render::Camera;
    let task = a.task.as_deref().map(load_task).transpose()?;
    let view = |t: &Task| t.file().picture.clone().unwrap_or_default();
    // The camera needs the task's view; without --task it is resolved from the run's name.
    let base = match &task {
        Some(t) => Some(view(t)),
        None => a
            .run
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.split('-').next())
            .and_then(|t| Task::named(t).ok())
            .map(|t| view(&t)),
    };
    let lookat = match a.lookat.as_deref() {
        Some(&[x, y, z]) => Some([x, y, z]),
        Some(_) => return Err("--lookat: expected X,Y,Z".into()),
        None => None,
    };
    let camera = base.map(|v| Camera {
        lookat_cm: lookat.unwrap_or(v.lookat_cm),
        distance_m: a.distance.unwrap_or(v.distance_m),
        azimuth_deg: a.azimuth,
        elevation_deg: a.elevation,
    });
    let frame_size = a
        .frame
        .split_once('x')
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)))
        .ok_or_else(|| format!("--frame {}: expected WxH, e.g. 240x420", a.frame))?;
    let opts = FilmstripOptions {
        checkpoint: a.checkpoint,
        frame_size,
        episode: a.episode,
        max_search: a.max_search,
        camera,
        task,
    };
    let (picture, ep) = filmstrip_from_run(&a.run, &opts)?;
    let out = a.out.unwrap_or_else(|| {
        a.run
            .join(format!("filmstrip-checkpoint-{}.png", ep.checkpoint))
    });
    picture.save_png(&out)?;
    let skills: Vec<String> = ep
        .steps
        .iter()
        .map(|s| {
            let mut t = s.skill.0.to_string();
            if s.is_generated() {
                t.push('*');
            }
            if s.is_error() {
                t.push('!');
            }
            if s.drifted() {
                t.push('~');
            }
            t
        })
        .collect();
    println!(
        "checkpoint {}, evaluation episode {} (environment seed {}), {} after {} replays: \
         skills {} (* generated, ! ended in an error state, ~ moved during the probe); {}",
        ep.checkpoint,
        ep.episode,
        ep.env_seed,
        if ep.success { "goal" } else { "no goal" },
        ep.replayed,
        skills.join(" "),
        if ep.recovers_from_error {
            "a generated skill ran right after an error state"
        } else {
            "no generated skill right after an error state in the episodes searched"
        }
    );
    for (k, s) in ep.steps.iter().enumerate() {
        let pose: Vec<String> = s.pose.iter().map(|v| format!("{v:.1}")).collect();
        println!(
            "  {}. skill {} ({:?}): reached ({}), {:.1} cm from its goal{}{}",
            k + 1,
            s.skill.0,
            s.origin,
            pose.join(", "),
            s.miss_cm,
            if s.is_error() { ": error state" } else { "" },
            if s.drifted() {
                format!(
                    "; moved {:.1} cm during the contact probe, to ({:.1}, {:.1}, {:.1})",
                    s.drift_cm,
                    s.world_position_cm[0],
                    s.world_position_cm[1],
                    s.world_position_cm[2]
                )
            } else {
                String::new()
            }
        );
    }
    println!("wrote {}", out.display());
    Ok(())
}

#[cfg(not(feature = "renderer"))]
fn filmstrip(_: FilmstripArgs) -> Result<(), BoxError> {
    Err(
        "this build has no renderer: rebuild with `--features renderer` (after \
         scripts/install-system-deps)"
            .into(),
    )
}

fn run_protocol(args: RunArgs, sweep: Vec<SweepParam>) -> Result<Experiment, BoxError> {
    if args.runs == Some(0) {
        return Err("--runs 0: a grid needs at least one run".into());
    }
    check_threads(args.threads)?;
    let (exp, loaded) = grid(&args, sweep)?;
    let cells = shard_cells(&exp, args.shard.as_deref())?;
    exp.claim(&args.out)?;
    run_cells(&exp, &cells, &loaded, &args.out, args.threads)?;
    Ok(exp)
}

/// The experiment `args` describe, with its tasks loaded; the sweep and every cell's
/// parameters are checked (and far goals warned about) before anything runs.
fn grid(args: &RunArgs, sweep: Vec<SweepParam>) -> Result<(Experiment, Vec<Task>), BoxError> {
    let names: Vec<String> = if args.task == "all" {
        TASKS.iter().map(|s| s.to_string()).collect()
    } else {
        vec![args.task.clone()]
    };
    let loaded = names
        .iter()
        .map(|t| load_task(t))
        .collect::<Result<Vec<_>, _>>()?;
    // A task given as a file path is named by its file's `name` (results folders, figures).
    let tasks: Vec<String> = loaded.iter().map(|t| t.name().to_string()).collect();
    let mut params = match &args.config {
        Some(p) => read_ron::<recovery::TrainerParams>(p)?,
        None => recovery::TrainerParams::default(),
    };
    if args.quick {
        params.evaluation_episodes = 30;
    }
    let conditions = if args.both_conditions {
        vec![Condition::ContactModes, Condition::NoContactModes]
    } else if args.no_contact_modes {
        vec![Condition::NoContactModes]
    } else {
        vec![Condition::ContactModes]
    };
    let exp = Experiment {
        training_episodes: tasks
            .iter()
            .map(|t| {
                args.training
                    .unwrap_or_else(|| protocol::paper_training_episodes(t))
            })
            .collect(),
        tasks,
        robot: args.robot,
        conditions,
        runs: args.runs.unwrap_or(if args.quick { 2 } else { 10 }),
        seed: args.seed,
        params,
        sweep,
        task_fingerprints: loaded
            .iter()
            .map(|t| t.fingerprint(args.robot))
            .collect::<Result<_, _>>()?,
    };
    for t in &loaded {
        sweep::validate(&exp.sweep, &exp.params, &t.skill_params())?;
    }
    for c in exp.cells() {
        exp.cell_params(&c)?.check().map_err(|e| {
            let where_ = args
                .config
                .as_ref()
                .map_or("parameters".to_string(), |p| p.display().to_string());
            format!("{where_}: {}", experiments::error_chain(&e))
        })?;
    }
    warn_far_goals(&loaded, args.robot)?;
    Ok((exp, loaded))
}

/// The cells of `shard` (`I/N`), or all of them; a shard with none is an error.
fn shard_cells(exp: &Experiment, shard: Option<&str>) -> Result<Vec<protocol::Cell>, BoxError> {
    let Some(s) = shard else {
        return Ok(exp.cells());
    };
    let (i, n) = protocol::parse_shard(s)?;
    let cells = exp.shard(i, n);
    if cells.is_empty() {
        return Err(format!(
            "--shard {s}: this shard has no runs (the grid has {}; use N <= {0})",
            exp.cells().len()
        )
        .into());
    }
    Ok(cells)
}

/// Runs `cells` longest first on `threads` workers with a progress bar, then writes the
/// summary and says what this process did.
fn run_cells(
    exp: &Experiment,
    cells: &[protocol::Cell],
    loaded: &[Task],
    out: &std::path::Path,
    threads: usize,
) -> Result<(), BoxError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} steps {msg}",
        )
        .map_err(|e| e.to_string())?,
    );
    let mut total = 0;
    for c in cells {
        total += exp.cell_params(c)?.check()?.total_steps();
    }
    bar.set_length(total as u64);
    bar.set_message(format!("{} runs", cells.len()));
    let started = std::time::Instant::now();
    let cpu0 = experiments::report::process_cpu_s();
    let order = protocol::longest_first(exp, cells, loaded)?;
    let results: Vec<Result<protocol::CellOutcome, protocol::ProtocolError>> = pool.install(|| {
        protocol::run_in_order(&order, |i| {
            let c = &cells[i];
            let task = exp.cell_task(c, &loaded[c.task])?;
            protocol::run_cell(exp, c, &task, out, &|_, _| bar.inc(1))
        })
    });
    bar.finish_and_clear();
    let mut locked = Vec::new();
    for (c, r) in cells.iter().zip(results) {
        if r? == protocol::CellOutcome::Locked {
            locked.push(exp.cell_name(c));
        }
    }
    if !locked.is_empty() {
        eprintln!(
            "left alone, another process is writing them (runs/NAME/run.lock): {}",
            locked.join(", ")
        );
    }
    let finished = protocol::write_summary(exp, out)?;
    let wall_s = started.elapsed().as_secs_f64();
    let busy = cpu0
        .zip(experiments::report::process_cpu_s())
        .map_or(String::new(), |(a, b)| {
            let t = experiments::report::CommandTime {
                wall_s,
                cpu_s: b - a,
                threads: pool.current_num_threads(),
            };
            format!(
                " (CPU {:.0} % of {} threads)",
                100.0 * t.utilisation(),
                t.threads
            )
        });
    println!(
        "{} runs of this shard done in {wall_s:.0} s{busy}; {finished} finished runs in {}",
        cells.len(),
        out.join(experiments::layout::SUMMARY).display()
    );
    Ok(())
}

/// Writes `DIR/report.md` from `DIR/summary.csv` and returns it: a sweep's paired
/// differences, or the report beside the paper's figures with where the time went
/// (`time`: what the command cost, when it ran the grid).
fn write_report(
    exp: &Experiment,
    dir: &std::path::Path,
    time: Option<experiments::report::CommandTime>,
) -> Result<String, BoxError> {
    let summary = dir.join(experiments::layout::SUMMARY);
    let text = read(&summary)?;
    let report = if exp.sweep.is_empty() {
        let rows = experiments::report::parse_summary(&text)
            .map_err(|e| format!("{}: {e}", dir.display()))?;
        let mut report = experiments::report::report(&rows, time);
        report.push_str(&experiments::report::timing_report(dir)?);
        report
    } else {
        sweep::report(exp, &text).map_err(|e| format!("{}: {e}", dir.display()))?
    };
    log::write_atomic(&dir.join(experiments::layout::REPORT), &report)?;
    Ok(report)
}

fn figures(dir: &std::path::Path) -> Result<Vec<PathBuf>, BoxError> {
    // Not a results folder: say so before making DIR/figures in it.
    experiments::protocol::Experiment::read(dir)?;
    let out = dir.join(experiments::layout::FIGURES);
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    // A sweep's folder gets the sweep figure; Fig. 5 and 6 would mix its settings.
    let swept = experiments::figures::fig_sweep(dir, &out)?;
    if !swept.is_empty() {
        return Ok(swept);
    }
    let mut written = experiments::figures::fig5(dir, &out)?;
    written.extend(experiments::figures::fig6(dir, &out)?);
    written.extend(experiments::figures::fig3_results(dir, &out)?);
    Ok(written)
}

/// Prints a warning for every demonstrated goal far outside its task's scene.
fn warn_far_goals(tasks: &[Task], robot: RobotKind) -> Result<(), BoxError> {
    for t in tasks {
        for w in t.far_goals(robot)? {
            eprintln!("warning: {w}");
        }
    }
    Ok(())
}

fn load_task(name: &str) -> Result<Task, BoxError> {
    let as_path = std::path::Path::new(name);
    Ok(if as_path.extension().is_some_and(|e| e == "ron") {
        Task::load(as_path)?
    } else if experiments::task::tasks_dir()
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

fn run(cli: Cli) -> Result<(), BoxError> {
    match cli.command {
        Command::Fit {
            experiences,
            out,
            config,
            no_contact_modes,
        } => fit(&experiences, &out, config.as_ref(), no_contact_modes),
        Command::Calibrate(args) => calibrate_cmd(args),
        Command::Evaluate(args) => evaluate(args),
        Command::Pictures { task, out } => pictures(&task, &out),
        Command::Filmstrip(args) => filmstrip(args),
        Command::Figures { dir } => {
            for path in figures(&dir)? {
                println!("wrote {}", path.display());
            }
            Ok(())
        }
        Command::Run(args) => run_protocol(args, Vec::new()).map(drop),
        Command::Summarize { dir } => summarize(&dir),
        Command::Sweep { run, set } => {
            let out = run.out.clone();
            let sweep = set
                .iter()
                .map(|a| sweep::parse_set(a))
                .collect::<Result<Vec<_>, _>>()?;
            let exp = run_protocol(run, sweep)?;
            print!("{}", write_report(&exp, &out, None)?);
            Ok(())
        }
        Command::Paper {
            robot,
            quick,
            runs,
            out,
            threads,
        } => paper(robot, quick, runs, &out, threads),
        Command::Inspect {
            model,
            dot,
            experiences,
        } => inspect_model(&model, dot, experiences.as_deref()),
    }
}

/// `experiments fit`.
fn fit(
    experiences: &std::path::Path,
    out: &std::path::Path,
    config: Option<&PathBuf>,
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
    Ok(())
}

/// `experiments calibrate`.
fn calibrate_cmd(a: CalibrateArgs) -> Result<(), BoxError> {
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

/// `experiments evaluate`.
fn evaluate(a: EvaluateArgs) -> Result<(), BoxError> {
    let opts = experiments::replay::EvaluateOptions {
        checkpoint: a.checkpoint,
        first_episode: a.first_episode,
        episodes: a.episodes,
        greedy_repeat_limit: a
            .greedy_repeat_limit
            .as_deref()
            .map(parse_repeat_limit)
            .transpose()?,
        paper_greedy: a.paper_greedy,
        greedy_prior_count: a.greedy_prior_count,
        greedy_prior: a.greedy_prior.map(GreedyPrior::from),
        greedy_cap: a.greedy_cap.map(GreedyCap::from),
        task: a.task,
    };
    check_threads(a.threads)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads)
        .build()?;
    let evals = pool.install(|| experiments::replay::evaluate_folder(&a.dir, &opts))?;
    log::write_atomic(&a.out, &experiments::replay::evaluations_csv(&evals))?;
    if let Some(path) = a.states {
        log::write_atomic(&path, &experiments::replay::states_csv(&evals))?;
    }
    print!("{}", experiments::replay::evaluations_summary(&evals));
    Ok(())
}

/// `experiments summarize`: the summary and report of the finished runs, and the others named.
fn summarize(dir: &std::path::Path) -> Result<(), BoxError> {
    let exp = Experiment::read(dir)?;
    let cells = exp.cells();
    let done = |c: &protocol::Cell| {
        let run = dir.join(experiments::layout::RUNS).join(exp.cell_name(c));
        run.join(experiments::layout::DONE).exists()
    };
    if !cells.iter().any(done) {
        return Err(format!(
            "{}: none of the {} runs is finished yet (no runs/*/done)",
            dir.display(),
            cells.len()
        )
        .into());
    }
    let finished = protocol::write_summary(&exp, dir)?;
    write_report(&exp, dir, None)?;
    println!(
        "{finished} of {} runs finished; wrote {} and {}",
        cells.len(),
        dir.join(experiments::layout::SUMMARY).display(),
        dir.join(experiments::layout::REPORT).display()
    );
    let missing: Vec<String> = cells
        .iter()
        .filter(|c| !done(c))
        .map(|c| exp.cell_name(c))
        .collect();
    if !missing.is_empty() {
        println!("not finished (rerun their shards): {}", missing.join(" "));
    }
    Ok(())
}

/// `experiments paper`: every task, both conditions, then the report (with the command's own
/// wall and CPU time) and the figures.
fn paper(
    robot: RobotKind,
    quick: bool,
    runs: Option<usize>,
    out: &std::path::Path,
    threads: usize,
) -> Result<(), BoxError> {
    let started = std::time::Instant::now();
    let cpu0 = experiments::report::process_cpu_s();
    let args = RunArgs {
        task: "all".into(),
        robot,
        no_contact_modes: false,
        both_conditions: true,
        runs,
        seed: 0,
        config: None,
        training: None,
        out: out.to_path_buf(),
        quick,
        shard: None,
        threads,
    };
    let exp = run_protocol(args, Vec::new())?;
    let time = cpu0
        .zip(experiments::report::process_cpu_s())
        .map(|(a, b)| experiments::report::CommandTime {
            wall_s: started.elapsed().as_secs_f64(),
            cpu_s: b - a,
            threads: worker_threads(threads),
        });
    print!("{}", write_report(&exp, out, time)?);
    for path in figures(out)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `experiments inspect`: a model's text summary, or Graphviz DOT.
fn inspect_model(
    model: &std::path::Path,
    dot: bool,
    experiences: Option<&std::path::Path>,
) -> Result<(), BoxError> {
    let text = read(model)?;
    let m = FunnelModel::from_ron(&text).map_err(|e| format!("{}: {e}", model.display()))?;
    if dot {
        let exps = experiences.map(log::read_experiences).transpose()?;
        print!("{}", inspect::dot(&m, exps.as_deref())?);
    } else {
        print!("{}", inspect::summary(&m));
    }
    Ok(())
}

/// Where MuJoCo's log file goes: `OUT/MUJOCO_LOG.TXT` for the commands that write a results
/// folder, no file for the others (MuJoCo still prints its warnings); never the working
/// directory, MuJoCo's own default.
fn mujoco_log_file(command: &Command) -> Option<PathBuf> {
    let out = match command {
        Command::Run(args) | Command::Sweep { run: args, .. } => &args.out,
        Command::Paper { out, .. } => out,
        _ => return None,
    };
    std::path::absolute(out)
        .ok()
        .map(|o| o.join(experiments::layout::MUJOCO_LOG))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let log = mujoco_log_file(&cli.command);
    // SAFETY: no thread has started and no MuJoCo object exists yet.
    if !unsafe { sim_mujoco::route_mujoco_log(log.as_deref()) } {
        // A path MuJoCo cannot hold: no log file rather than one in the working directory.
        // SAFETY: as above.
        unsafe { sim_mujoco::route_mujoco_log(None) };
    }
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", experiments::error_chain(&*e));
            ExitCode::FAILURE
        }
    }
}
