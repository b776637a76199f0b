//! The layout of a results folder, in one place:
//!
//! ```text
//! DIR/experiment.ron                the resolved grid and parameters; a rerun must match it
//! DIR/summary.csv                   one row per (task, robot, condition, policy, checkpoint, run)
//! DIR/report.md                     written by `paper`, `sweep` and `summarize`
//! DIR/figures/                      written by `figures`
//! DIR/MUJOCO_LOG.TXT                MuJoCo's own warnings, if it had any (`run`, `sweep`, `paper`)
//! DIR/runs/TASK-ROBOT-CONDITION-runK/
//!     state.ron                     the trainer's whole state, after every step (resume)
//!     model-checkpoint-C.ron        the frozen model of checkpoint C
//!     timing.ron                    wall time, simulator time and physics steps of the run
//!     run.lock                      held (flock) by the process writing the run
//!     library.ron, episodes.csv     when the run is done
//!     done                          marker: the run is complete
//! ```
//!
//! Every file is written atomically (temporary file, then rename), so an interrupted run
//! (Ctrl-C, a crash) leaves the last complete state and a rerun resumes from it.

use std::path::{Path, PathBuf};

/// The grid and its parameters.
pub const EXPERIMENT: &str = "experiment.ron";
/// One row per (task, robot, condition, policy, checkpoint, run).
pub const SUMMARY: &str = "summary.csv";
/// The report.
pub const REPORT: &str = "report.md";
/// MuJoCo's log file, which MuJoCo appends to when it warns.
pub const MUJOCO_LOG: &str = "MUJOCO_LOG.TXT";
/// The figures' folder.
pub const FIGURES: &str = "figures";
/// The runs' folder.
pub const RUNS: &str = "runs";
/// A run's whole trainer state.
pub const STATE: &str = "state.ron";
/// A run's time and steps.
pub const TIMING: &str = "timing.ron";
/// A run's lock.
pub const LOCK: &str = "run.lock";
/// A finished run's skill library.
pub const LIBRARY: &str = "library.ron";
/// A finished run's episodes.
pub const EPISODES: &str = "episodes.csv";
/// The marker of a finished run.
pub const DONE: &str = "done";

/// `DIR/runs`.
pub fn runs(dir: &Path) -> PathBuf {
    dir.join(RUNS)
}

/// `DIR/runs/NAME`.
pub fn run(dir: &Path, name: &str) -> PathBuf {
    runs(dir).join(name)
}

/// `RUN/model-checkpoint-C.ron`.
pub fn model_checkpoint(run: &Path, checkpoint: usize) -> PathBuf {
    run.join(format!("model-checkpoint-{checkpoint}.ron"))
}

/// The highest `C` of the `model-checkpoint-C.ron` files in a run folder.
pub fn last_checkpoint(run: &Path) -> Option<usize> {
    std::fs::read_dir(run)
        .ok()?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            e.file_name()
                .to_str()?
                .strip_prefix("model-checkpoint-")?
                .strip_suffix(".ron")?
                .parse::<usize>()
                .ok()
        })
        .max()
}
