//! What the command line's commands share: their error type, reading files, loading tasks by
//! name, and checking `--threads`.

use std::path::Path;

use crate::task::{RobotKind, Task};

/// A command's error: any error, shown with its chain of causes.
pub type BoxError = Box<dyn std::error::Error>;

/// The shipped tasks, in the paper's order.
pub const TASKS: [&str; 3] = ["maze", "keyhole", "drawer"];

/// The most worker threads `--threads` accepts.
pub const MAX_THREADS: usize = 256;

/// The text of the file at `path`; the error names it.
pub fn read(path: &Path) -> Result<String, BoxError> {
    std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()).into())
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
