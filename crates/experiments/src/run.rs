//! The commands that run a grid or work on its results folder: `run`, `sweep`, `paper`,
//! `summarize` and `figures`. They print what they did, as the command line shows it.

use std::path::{Path, PathBuf};

use crate::command::{BoxError, TASKS, check_threads, load_task, read, read_ron, warn_far_goals};
use crate::layout;
use crate::protocol::{self, Cell, Condition, Experiment};
use crate::report::{self, CommandTime};
use crate::sweep::{self, SweepParam};
use crate::task::{RobotKind, Task};

/// A grid of (task, condition, run) and how to run it: the options of `experiments run`.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Task name or `all`.
    pub task: String,
    /// Robot.
    pub robot: RobotKind,
    /// Only the ablation without contact modes.
    pub no_contact_modes: bool,
    /// Both conditions, with and without contact modes (paired runs).
    pub both_conditions: bool,
    /// Runs per (task, condition); `None`: 10, or 2 with `quick`.
    pub runs: Option<usize>,
    /// Base seed; run k uses seed + k.
    pub seed: u64,
    /// Trainer parameters (RON, any subset of `recovery::TrainerParams`).
    pub config: Option<PathBuf>,
    /// Training episodes for every task; `None`: the paper's.
    pub training: Option<usize>,
    /// Results folder.
    pub out: PathBuf,
    /// Fewer runs (2) and evaluation episodes (30).
    pub quick: bool,
    /// Only the I-th of N slices of the grid, `I/N` (1-based).
    pub shard: Option<String>,
    /// Worker threads (0: one per core).
    pub threads: usize,
}

/// `experiments run` (and the grid of `sweep` and `paper`): checks the grid, claims the
/// results folder, runs this shard's cells with a progress bar and writes the summary.
/// Returns the experiment.
pub fn run_protocol(args: RunOptions, sweep: Vec<SweepParam>) -> Result<Experiment, BoxError> {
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

/// `experiments sweep`: the grid of `args` in every setting of the `--set` arguments `set`,
/// then prints the report of paired differences (also written to `DIR/report.md`).
pub fn sweep(args: RunOptions, set: &[String]) -> Result<(), BoxError> {
    let out = args.out.clone();
    let sweep = set
        .iter()
        .map(|a| sweep::parse_set(a))
        .collect::<Result<Vec<_>, _>>()?;
    let exp = run_protocol(args, sweep)?;
    print!("{}", write_report(&exp, &out, None)?);
    Ok(())
}

/// The experiment `args` describe, with its tasks loaded; the sweep and every cell's
/// parameters are checked (and far goals warned about) before anything runs.
fn grid(args: &RunOptions, sweep: Vec<SweepParam>) -> Result<(Experiment, Vec<Task>), BoxError> {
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
        conditions: conditions(args),
        runs: args.runs.unwrap_or(if args.quick { 2 } else { 10 }),
        seed: args.seed,
        params,
        sweep,
        task_fingerprints: loaded
            .iter()
            .map(|t| t.fingerprint(args.robot))
            .collect::<Result<_, _>>()?,
    };
    check_grid(&exp, &loaded, args.config.as_deref())?;
    warn_far_goals(&loaded, args.robot)?;
    Ok((exp, loaded))
}

/// The conditions `args` ask for: with contact modes unless told otherwise.
fn conditions(args: &RunOptions) -> Vec<Condition> {
    if args.both_conditions {
        vec![Condition::ContactModes, Condition::NoContactModes]
    } else if args.no_contact_modes {
        vec![Condition::NoContactModes]
    } else {
        vec![Condition::ContactModes]
    }
}

/// Checks the sweep against every task's parameters and every cell's parameters; errors
/// name `config` (the trainer parameters' file) when there is one.
fn check_grid(exp: &Experiment, loaded: &[Task], config: Option<&Path>) -> Result<(), BoxError> {
    for t in loaded {
        sweep::validate(&exp.sweep, &exp.params, &t.skill_params())?;
    }
    for c in exp.cells() {
        exp.cell_params(&c)?.check().map_err(|e| {
            let where_ = config.map_or("parameters".to_string(), |p| p.display().to_string());
            format!("{where_}: {}", crate::error_chain(&e))
        })?;
    }
    Ok(())
}

/// The cells of `shard` (`I/N`), or all of them; a shard with none is an error.
fn shard_cells(exp: &Experiment, shard: Option<&str>) -> Result<Vec<Cell>, BoxError> {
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
    cells: &[Cell],
    loaded: &[Task],
    out: &Path,
    threads: usize,
) -> Result<(), BoxError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let bar = progress_bar(exp, cells)?;
    let started = std::time::Instant::now();
    let cpu0 = report::process_cpu_s();
    let order = protocol::longest_first(exp, cells, loaded)?;
    let results: Vec<Result<protocol::CellOutcome, protocol::ProtocolError>> = pool.install(|| {
        protocol::run_in_order(&order, |i| {
            let c = &cells[i];
            let task = exp.cell_task(c, &loaded[c.task])?;
            protocol::run_cell(exp, c, &task, out, &|_, _| bar.inc(1))
        })
    });
    bar.finish_and_clear();
    warn_locked(exp, cells, results)?;
    let finished = protocol::write_summary(exp, out)?;
    let wall_s = started.elapsed().as_secs_f64();
    let busy = cpu0
        .zip(report::process_cpu_s())
        .map_or(String::new(), |(a, b)| {
            let t = CommandTime {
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
        out.join(layout::SUMMARY).display()
    );
    Ok(())
}

/// A progress bar over the physics steps of `cells`.
fn progress_bar(exp: &Experiment, cells: &[Cell]) -> Result<indicatif::ProgressBar, BoxError> {
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(indicatif::ProgressStyle::with_template(
        "{elapsed_precise} [{bar:40}] {pos}/{len} steps {msg}",
    )?);
    let mut total = 0;
    for c in cells {
        total += exp.cell_params(c)?.check()?.total_steps();
    }
    bar.set_length(total as u64);
    bar.set_message(format!("{} runs", cells.len()));
    Ok(bar)
}

/// The first error among `results` (one per cell), or else a warning naming the cells
/// another process was writing.
fn warn_locked(
    exp: &Experiment,
    cells: &[Cell],
    results: Vec<Result<protocol::CellOutcome, protocol::ProtocolError>>,
) -> Result<(), BoxError> {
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
    Ok(())
}

/// Writes `DIR/report.md` from `DIR/summary.csv` and returns it: a sweep's paired
/// differences, or the report beside the paper's figures with where the time went
/// (`time`: what the command cost, when it ran the grid).
pub fn write_report(
    exp: &Experiment,
    dir: &Path,
    time: Option<CommandTime>,
) -> Result<String, BoxError> {
    let summary = dir.join(layout::SUMMARY);
    let text = read(&summary)?;
    let report = if exp.sweep.is_empty() {
        let rows = report::parse_summary(&text).map_err(|e| format!("{}: {e}", dir.display()))?;
        let mut report = report::report(&rows, time);
        report.push_str(&report::timing_report(dir)?);
        report
    } else {
        sweep::report(exp, &text).map_err(|e| format!("{}: {e}", dir.display()))?
    };
    crate::log::write_atomic(&dir.join(layout::REPORT), &report)?;
    Ok(report)
}

/// `experiments summarize`: the summary and report of the finished runs, and the others named.
pub fn summarize(dir: &Path) -> Result<(), BoxError> {
    let exp = Experiment::read(dir)?;
    let cells = exp.cells();
    let done = |c: &Cell| {
        let run = dir.join(layout::RUNS).join(exp.cell_name(c));
        run.join(layout::DONE).exists()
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
        dir.join(layout::SUMMARY).display(),
        dir.join(layout::REPORT).display()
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
pub fn paper(
    robot: RobotKind,
    quick: bool,
    runs: Option<usize>,
    out: &Path,
    threads: usize,
) -> Result<(), BoxError> {
    let started = std::time::Instant::now();
    let cpu0 = report::process_cpu_s();
    let args = RunOptions {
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
    let time = cpu0.zip(report::process_cpu_s()).map(|(a, b)| CommandTime {
        wall_s: started.elapsed().as_secs_f64(),
        cpu_s: b - a,
        threads: crate::command::worker_threads(threads),
    });
    print!("{}", write_report(&exp, out, time)?);
    print_written(&figures(out)?);
    Ok(())
}

/// `experiments figures`: draws the figures of the results in `dir` into `DIR/figures` and
/// prints the files written.
pub fn draw_figures(dir: &Path) -> Result<(), BoxError> {
    print_written(&figures(dir)?);
    Ok(())
}

/// Prints `wrote PATH` for every file.
fn print_written(paths: &[PathBuf]) {
    for path in paths {
        println!("wrote {}", path.display());
    }
}

/// The figures of the results in `dir`, drawn into `DIR/figures`: a sweep's figure, or
/// Fig. 5, Fig. 6 and Fig. 3. Returns the files written.
fn figures(dir: &Path) -> Result<Vec<PathBuf>, BoxError> {
    // Not a results folder: say so before making DIR/figures in it.
    Experiment::read(dir)?;
    let out = dir.join(layout::FIGURES);
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    // A sweep's folder gets the sweep figure; Fig. 5 and 6 would mix its settings.
    let swept = crate::figures::fig_sweep(dir, &out)?;
    if !swept.is_empty() {
        return Ok(swept);
    }
    let mut written = crate::figures::fig5(dir, &out)?;
    written.extend(crate::figures::fig6(dir, &out)?);
    written.extend(crate::figures::fig_executions(dir, &out)?);
    written.extend(crate::figures::fig3_results(dir, &out)?);
    Ok(written)
}
