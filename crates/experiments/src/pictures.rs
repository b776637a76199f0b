//! `experiments pictures`: each task's scene (the paper's Fig. 4) as PNG.

use std::path::Path;

use crate::command::BoxError;

/// Draws the scene of task `task` (a name or a task file), or of every shipped task for
/// `all`, into `out` ([`crate::picture::task_pictures`]) and prints the files written.
#[cfg(feature = "renderer")]
pub fn pictures(task: &str, out: &Path) -> Result<(), BoxError> {
    use crate::command::{TASKS, load_task};
    let names: Vec<&str> = if task == "all" {
        TASKS.to_vec()
    } else {
        vec![task]
    };
    for name in names {
        let t = load_task(name)?;
        for path in crate::picture::task_pictures(&t, out)? {
            println!("wrote {}", path.display());
        }
    }
    Ok(())
}

/// Without the renderer: an error saying how to build with it.
#[cfg(not(feature = "renderer"))]
pub fn pictures(_task: &str, _out: &Path) -> Result<(), BoxError> {
    Err(crate::command::NO_RENDERER.into())
}
