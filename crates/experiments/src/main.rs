//! The `experiments` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use experiments::command::{self, BoxError, CalibrateRequest, EvaluateRequest};
use experiments::filmstrip::FilmstripRequest;
use experiments::replay::EvaluateOptions;
use experiments::run::RunOptions;
use experiments::task::RobotKind;
use experiments::{filmstrip, pictures, run as grid};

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
        /// Instead, the region and the skills' values at this state: comma-separated
        /// numbers, pose then object then mode entries (as in `evaluate --states`).
        #[arg(long, allow_hyphen_values = true)]
        state: Option<String>,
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
    /// Rank the mean values (the paper's greedy rule), not the pessimistic ones of
    /// `funnel.greedy_prior_count`.
    #[arg(long, conflicts_with = "greedy_prior_count")]
    paper_greedy: bool,
    /// Pessimistic greedy values with this `funnel.greedy_prior_count`, refitted on the
    /// run's experiences (default: the run's own).
    #[arg(long)]
    greedy_prior_count: Option<f64>,
    /// Greedy values and a greedy policy with this many retry values per funnel
    /// (`funnel.greedy_retry_values`; 0: a retry is valued like a first try), refitted on
    /// the run's experiences (default: the run's own).
    #[arg(long)]
    greedy_retry_values: Option<usize>,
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

impl From<RunArgs> for RunOptions {
    fn from(a: RunArgs) -> Self {
        Self {
            task: a.task,
            robot: a.robot,
            no_contact_modes: a.no_contact_modes,
            both_conditions: a.both_conditions,
            runs: a.runs,
            seed: a.seed,
            config: a.config,
            training: a.training,
            out: a.out,
            quick: a.quick,
            shard: a.shard,
            threads: a.threads,
        }
    }
}

impl From<FilmstripArgs> for FilmstripRequest {
    fn from(a: FilmstripArgs) -> Self {
        Self {
            run: a.run,
            checkpoint: a.checkpoint,
            episode: a.episode,
            max_search: a.max_search,
            task: a.task,
            elevation: a.elevation,
            azimuth: a.azimuth,
            distance: a.distance,
            lookat: a.lookat,
            frame: a.frame,
            out: a.out,
        }
    }
}

fn run(cli: Cli) -> Result<(), BoxError> {
    match cli.command {
        Command::Fit {
            experiences,
            out,
            config,
            no_contact_modes,
        } => command::fit(&experiences, &out, config.as_deref(), no_contact_modes),
        Command::Calibrate(args) => command::calibrate(args.into()),
        Command::Evaluate(args) => command::evaluate(args.try_into()?),
        Command::Pictures { task, out } => pictures::pictures(&task, &out),
        Command::Filmstrip(args) => filmstrip::filmstrip(args.into()),
        Command::Figures { dir } => grid::draw_figures(&dir),
        Command::Run(args) => grid::run_protocol(args.into(), Vec::new()).map(drop),
        Command::Summarize { dir } => grid::summarize(&dir),
        Command::Sweep { run, set } => grid::sweep(run.into(), &set),
        Command::Paper {
            robot,
            quick,
            runs,
            out,
            threads,
        } => grid::paper(robot, quick, runs, &out, threads),
        Command::Inspect {
            model,
            dot,
            experiences,
            state,
        } => command::inspect(&model, dot, experiences.as_deref(), state.as_deref()),
    }
}

impl From<CalibrateArgs> for CalibrateRequest {
    fn from(a: CalibrateArgs) -> Self {
        Self {
            task: a.task,
            robot: a.robot,
            episodes: a.episodes,
            seed: a.seed,
            threads: a.threads,
            dump: a.dump,
            contacts: a.contacts,
        }
    }
}

impl TryFrom<EvaluateArgs> for EvaluateRequest {
    type Error = BoxError;

    fn try_from(a: EvaluateArgs) -> Result<Self, BoxError> {
        let options = EvaluateOptions {
            checkpoint: a.checkpoint,
            first_episode: a.first_episode,
            episodes: a.episodes,
            paper_greedy: a.paper_greedy,
            greedy_prior_count: a.greedy_prior_count,
            greedy_retry_values: a.greedy_retry_values,
            task: a.task,
        };
        Ok(Self {
            dir: a.dir,
            options,
            out: a.out,
            states: a.states,
            threads: a.threads,
        })
    }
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
