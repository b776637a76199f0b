//! `experiments filmstrip`: the paper's Fig. 7 of one run, with the camera and frame size
//! given on the command line, and a description of the episode shown.

use std::path::PathBuf;

use crate::command::BoxError;

/// What `experiments filmstrip` draws, as given on its command line.
#[derive(Clone, Debug)]
pub struct FilmstripRequest {
    /// The run folder, `DIR/runs/TASK-ROBOT-CONDITION-runK`.
    pub run: PathBuf,
    /// The checkpoint whose frozen model and evaluation episodes are used (`None`: the last).
    pub checkpoint: Option<usize>,
    /// Replay this evaluation episode instead of searching for one.
    pub episode: Option<usize>,
    /// Replay at most this many candidate episodes while searching.
    pub max_search: usize,
    /// The task file (or shipped task name), if the run's task is not `assets/tasks/TASK.ron`.
    pub task: Option<String>,
    /// Camera elevation, degrees (negative looks down).
    pub elevation: f64,
    /// Camera azimuth, degrees (MuJoCo's convention).
    pub azimuth: f64,
    /// Camera distance, m (`None`: the task's picture view).
    pub distance: Option<f64>,
    /// Point the camera looks at, task-frame cm, three numbers (`None`: the task's picture
    /// view).
    pub lookat: Option<Vec<f64>>,
    /// Size of one frame, pixels, `WxH`.
    pub frame: String,
    /// The PNG to write (`None`: RUN/filmstrip-checkpoint-C.png).
    pub out: Option<PathBuf>,
}

#[cfg(feature = "renderer")]
pub use drawn::filmstrip;

/// Without the renderer: an error saying how to build with it.
#[cfg(not(feature = "renderer"))]
pub fn filmstrip(_: FilmstripRequest) -> Result<(), BoxError> {
    Err(crate::command::NO_RENDERER.into())
}

#[cfg(feature = "renderer")]
mod drawn {
    use sim_mujoco::render::Camera;

    use super::{BoxError, FilmstripRequest};
    use crate::command::load_task;
    use crate::picture::{FilmStep, FilmstripEpisode, FilmstripOptions, filmstrip_from_run};
    use crate::task::Task;

    /// Draws the filmstrip `req` asks for ([`filmstrip_from_run`]), writes it as PNG and prints
    /// the episode shown, skill by skill, and the file written.
    pub fn filmstrip(req: FilmstripRequest) -> Result<(), BoxError> {
        let task = req.task.as_deref().map(load_task).transpose()?;
        let camera = camera(&req, task.as_ref())?;
        let opts = FilmstripOptions {
            checkpoint: req.checkpoint,
            frame_size: frame_size(&req.frame)?,
            episode: req.episode,
            max_search: req.max_search,
            camera,
            task,
        };
        let (picture, ep) = filmstrip_from_run(&req.run, &opts)?;
        let out = req.out.unwrap_or_else(|| {
            req.run
                .join(format!("filmstrip-checkpoint-{}.png", ep.checkpoint))
        });
        picture.save_png(&out)?;
        println!("{}", episode_line(&ep));
        for (k, s) in ep.steps.iter().enumerate() {
            println!("{}", step_line(k, s));
        }
        println!("wrote {}", out.display());
        Ok(())
    }

    /// The camera of the command line: the task's picture view (of `task`, or else of the
    /// shipped task the run folder's name starts with) with the given angles, and the given
    /// distance and point looked at in its place; `None` when no task's view is known.
    fn camera(req: &FilmstripRequest, task: Option<&Task>) -> Result<Option<Camera>, BoxError> {
        let view = |t: &Task| t.file().picture.clone().unwrap_or_default();
        // The camera needs the task's view; without --task it is resolved from the run's name.
        let base = match task {
            Some(t) => Some(view(t)),
            None => req
                .run
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| n.split('-').next())
                .and_then(|t| Task::named(t).ok())
                .map(|t| view(&t)),
        };
        let lookat = match req.lookat.as_deref() {
            Some(&[x, y, z]) => Some([x, y, z]),
            Some(_) => return Err("--lookat: expected X,Y,Z".into()),
            None => None,
        };
        Ok(base.map(|v| Camera {
            lookat_cm: lookat.unwrap_or(v.lookat_cm),
            distance_m: req.distance.unwrap_or(v.distance_m),
            azimuth_deg: req.azimuth,
            elevation_deg: req.elevation,
        }))
    }

    /// `WxH` as (width, height) in pixels.
    fn frame_size(frame: &str) -> Result<(u32, u32), BoxError> {
        frame
            .split_once('x')
            .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)))
            .ok_or_else(|| format!("--frame {frame}: expected WxH, e.g. 240x420").into())
    }

    /// A skill's id with its marks: `*` generated, `!` ended in an error state, `~` moved
    /// during the probe.
    fn marked_skill(s: &FilmStep) -> String {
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
    }

    /// The line that says which episode is shown, how it was found and what it shows.
    fn episode_line(ep: &FilmstripEpisode) -> String {
        let skills: Vec<String> = ep.steps.iter().map(marked_skill).collect();
        format!(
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
        )
    }

    /// The line of the `k`-th skill (from 0): what it reached, and how far from its goal.
    fn step_line(k: usize, s: &FilmStep) -> String {
        let pose: Vec<String> = s.pose.iter().map(|v| format!("{v:.1}")).collect();
        format!(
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
        )
    }
}
