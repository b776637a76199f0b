//! Pictures of the tasks, like the paper's Fig. 4 (feature `renderer`).

use std::path::{Path, PathBuf};

use sim_mujoco::render::{Camera, Picture, RenderError, Snapshotter};

use crate::task::{Task, TaskError};

/// What can go wrong drawing a task.
#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    /// The task could not be built.
    #[error(transparent)]
    Task(#[from] TaskError),
    /// Rendering or writing failed.
    #[error(transparent)]
    Render(#[from] RenderError),
}

/// A camera that shows the whole task from above and in front: looking at `lookat_cm`.
fn camera(lookat_cm: [f64; 3], distance_m: f64, azimuth_deg: f64) -> Camera {
    Camera {
        lookat_cm,
        distance_m,
        azimuth_deg,
        elevation_deg: -50.0,
    }
}

/// Writes `DIR/TASK_floating.png` (and `DIR/TASK_sawyer.png` where the task has a Sawyer
/// model) showing the scene at its initial state. Returns the files written.
pub fn task_pictures(task: &Task, dir: &Path) -> Result<Vec<PathBuf>, PictureError> {
    std::fs::create_dir_all(dir).map_err(|e| RenderError::Write {
        path: dir.display().to_string(),
        message: e.to_string(),
    })?;
    let view = task.file().picture.clone().unwrap_or_default();
    let mut written = Vec::new();
    {
        let mut env = task.floating_env()?;
        env.reset_world();
        let mut snap = Snapshotter::new(env.world(), 640, 480)?;
        let pic = snap.capture(
            env.world_mut(),
            &camera(view.lookat_cm, view.distance_m, 90.0),
        )?;
        let path = dir.join(format!("{}_floating.png", task.name()));
        pic.save_png(&path)?;
        written.push(path);
    }
    if task.file().sawyer_mjcf.is_some() {
        let mut env = task.sawyer_env()?;
        env.reset_world();
        let mut snap = Snapshotter::new(env.world(), 640, 480)?;
        let pic = snap.capture(
            env.world_mut(),
            &camera(view.lookat_cm, view.distance_m * 1.8, 160.0),
        )?;
        let path = dir.join(format!("{}_sawyer.png", task.name()));
        pic.save_png(&path)?;
        written.push(path);
    }
    Ok(written)
}

/// Side-by-side pictures as one filmstrip.
pub fn filmstrip(pictures: &[Picture]) -> Option<Picture> {
    Picture::filmstrip(pictures, 8)
}
