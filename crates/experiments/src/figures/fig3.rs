//! Fig. 3: experience poses coloured by contact mode, and the learned regions.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;

use funnel_core::{Experience, FunnelModel};

use super::FigureError;
use super::Wall;
use super::fig3_plot::draw_fig3;
use crate::layout::last_checkpoint;
use crate::task::{RobotKind, Task};

/// `o_m` entries below this count as a blocked axis in Fig. 3's contact classes: the robot
/// moved less than half of the probe's commanded displacement.
pub const BLOCKED_BELOW: f64 = 0.5;

/// The contact class of a contact-mode observation: bit `k` set when axis `k` is blocked
/// (`o_m[k] <` [`BLOCKED_BELOW`]); 0 is free motion. Only the first 8 entries count.
pub fn contact_class(mode: &[f64]) -> u32 {
    mode.iter()
        .take(8)
        .enumerate()
        .filter(|(_, v)| **v < BLOCKED_BELOW)
        .fold(0, |m, (k, _)| m | (1 << k))
}

/// A reader's name of a contact class: `free`, or `blocked in x, y`.
pub fn contact_class_label(class: u32) -> String {
    if class == 0 {
        return "free".into();
    }
    let axes: Vec<String> = (0..8)
        .filter(|k| class & (1 << k) != 0)
        .map(|k| match k {
            0 => "x".to_string(),
            1 => "y".to_string(),
            2 => "z".to_string(),
            k => format!("o_m[{k}]"),
        })
        .collect();
    format!("blocked in {}", axes.join(", "))
}

/// One region of Fig. 3: its 2-sigma ellipse in x-y.
pub(super) struct Ellipse {
    /// The ellipse, a closed polyline.
    pub(super) outline: Vec<(f64, f64)>,
    /// The mean (x, y).
    pub(super) centre: (f64, f64),
    /// The contact class of the mean's `o_m` part (`None` without contact modes).
    pub(super) class: Option<u32>,
    /// Whether it is a novelty region (not found by Algorithm 1).
    pub(super) novel: bool,
}

/// The 2-sigma ellipse of a 2-D Gaussian, as a closed polyline; `None` if not finite.
fn ellipse_2sigma(mean: (f64, f64), a: f64, b: f64, c: f64) -> Option<Vec<(f64, f64)>> {
    let half_tr = 0.5 * (a + c);
    let r = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let (l1, l2) = ((half_tr + r).max(0.0), (half_tr - r).max(0.0));
    let th = 0.5 * (2.0 * b).atan2(a - c);
    let (ct, st) = (th.cos(), th.sin());
    let (r1, r2) = (2.0 * l1.sqrt(), 2.0 * l2.sqrt());
    let pts: Vec<(f64, f64)> = (0..=72)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / 72.0;
            let (u, v) = (r1 * t.cos(), r2 * t.sin());
            (mean.0 + u * ct - v * st, mean.1 + u * st + v * ct)
        })
        .collect();
    pts.iter()
        .all(|p| p.0.is_finite() && p.1.is_finite())
        .then_some(pts)
}

/// What Fig. 3 draws, resolved from a model and its experiences.
pub(super) struct Fig3Data {
    /// The figure's title.
    pub(super) title: String,
    /// (x, y, contact class) of every distinct experience pose.
    pub(super) points: Vec<(f64, f64, u32)>,
    /// Every region's ellipse.
    pub(super) ellipses: Vec<Ellipse>,
    /// The task's walls.
    pub(super) walls: Vec<Wall>,
    /// Whether the model observes contact modes.
    pub(super) with_modes: bool,
}

fn fig3_data(
    model: &FunnelModel,
    experiences: &[Experience],
    walls: &[Wall],
    title: &str,
) -> Result<Fig3Data, String> {
    let layout = model.layout();
    if layout.pose < 2 {
        return Err(format!(
            "Fig. 3 draws poses in x-y; the model's pose has {} coordinate(s)",
            layout.pose
        ));
    }
    let mut points = Vec::with_capacity(experiences.len() + 64);
    let mut push = |z: &funnel_core::AugmentedState| {
        if let [x, y, ..] = z.pose[..] {
            points.push((x, y, contact_class(&z.mode)));
        }
    };
    for (i, e) in experiences.iter().enumerate() {
        // The input state of an episode's first skill (later ones repeat the previous
        // experience's next state).
        if i == 0 || experiences[i - 1].z_next != e.z {
            push(&e.z);
        }
        push(&e.z_next);
    }
    let with_modes = model.config().use_contact_modes;
    let mode_at = layout.s_dim();
    let mut ellipses = Vec::new();
    for region in model.regions() {
        let g = &region.gaussian;
        let d = g.dim();
        let (mu, cov) = (g.mean(), g.cov());
        if d < 2 || cov.len() != d * d {
            continue;
        }
        let Some(outline) = ellipse_2sigma((mu[0], mu[1]), cov[0], cov[1], cov[d + 1]) else {
            continue;
        };
        let class = (with_modes && d >= mode_at + layout.mode)
            .then(|| contact_class(&mu[mode_at..mode_at + layout.mode]));
        ellipses.push(Ellipse {
            outline,
            centre: (mu[0], mu[1]),
            class,
            novel: matches!(region.origin, funnel_core::RegionOrigin::Novel { .. }),
        });
    }
    Ok(Fig3Data {
        title: title.to_string(),
        points,
        ellipses,
        walls: walls.to_vec(),
        with_modes,
    })
}

/// Fig. 3 from a model and the experiences it was fitted on (the first
/// `model.experiences_seen()` of `experiences` are drawn): left, every experience pose in x-y
/// (task-frame cm) coloured by its contact class ([`contact_class`]); right, every region's
/// 2-sigma ellipse in x-y (pose dimensions 0 and 1 of its mean and covariance) over the same
/// poses in grey, coloured by the contact class of the region mean's `o_m` part, novelty
/// regions dashed. `walls` are drawn in both panels. Writes `stem.png` and `stem.svg` of
/// `size` pixels and returns them.
pub fn fig3_draw(
    model: &FunnelModel,
    experiences: &[Experience],
    walls: &[Wall],
    title: &str,
    stem: &Path,
    size: (u32, u32),
) -> Result<Vec<PathBuf>, FigureError> {
    let seen = model.experiences_seen().min(experiences.len());
    let data = fig3_data(model, &experiences[..seen], walls, title).map_err(FigureError::Input)?;
    Ok(png_and_svg!(stem, size, draw_fig3(&data)))
}

/// The experiences of a trainer state (`state.ron` of a run) or of an experience log (`.csv`,
/// or `.ron` holding a list of experiences).
fn load_experiences(path: &Path) -> Result<Vec<Experience>, FigureError> {
    let text = std::fs::read_to_string(path).map_err(|e| read_error(path, e))?;
    let is_log = path.extension().is_some_and(|e| e == "csv") || text.trim_start().starts_with('[');
    if is_log {
        return crate::log::read_experiences(path)
            .map_err(|e| FigureError::Input(crate::error_chain(&e)));
    }
    let trainer = recovery::Trainer::load(&text).map_err(|e| read_error(path, e))?;
    Ok(trainer.experiences().to_vec())
}

/// [`FigureError::Read`] of the file at `path`.
fn read_error(path: &Path, e: impl std::error::Error + Send + Sync + 'static) -> FigureError {
    FigureError::Read {
        path: path.to_path_buf(),
        source: Box::new(e),
    }
}

fn read_model(path: &Path) -> Result<FunnelModel, FigureError> {
    let text = std::fs::read_to_string(path).map_err(|e| read_error(path, e))?;
    FunnelModel::from_ron(&text).map_err(|e| read_error(path, e))
}

fn check_seen(
    model: &FunnelModel,
    model_path: &Path,
    experiences: &[Experience],
    experiences_path: &Path,
) -> Result<(), FigureError> {
    if experiences.len() < model.experiences_seen() {
        return Err(FigureError::File {
            path: experiences_path.to_path_buf(),
            message: format!(
                "holds {} experiences; the model {} was fitted on {}",
                experiences.len(),
                model_path.display(),
                model.experiences_seen()
            ),
        });
    }
    Ok(())
}

/// [`fig3_draw`] from files: a model (`model-checkpoint-C.ron`, [`FunnelModel::to_ron`]) and
/// its experiences (the run's `state.ron`, or an experience log: `.csv`, or `.ron` holding a
/// list).
///
/// # Errors
/// [`FigureError::File`] naming the file that is missing or malformed, or that holds fewer
/// experiences than the model was fitted on.
pub fn fig3(
    model_path: &Path,
    experiences_path: &Path,
    walls: &[Wall],
    title: &str,
    stem: &Path,
    size: (u32, u32),
) -> Result<Vec<PathBuf>, FigureError> {
    let model = read_model(model_path)?;
    let experiences = load_experiences(experiences_path)?;
    check_seen(&model, model_path, &experiences, experiences_path)?;
    fig3_draw(&model, &experiences, walls, title, stem, size)
}

/// The size of Fig. 3 written by [`fig3_results`], pixels.
pub const FIG3_SIZE: (u32, u32) = (1000, 860);

/// Fig. 3 for every robot with a Maze run with contact modes in `dir/runs`: the lowest-numbered
/// such run (run0 normally) that has a `state.ron` and a model checkpoint, at its last
/// checkpoint, written as `out/fig3_maze_ROBOT.png` and `.svg`. The Maze's walls come from the
/// shipped task's MJCF; they are left out if it cannot be read. Nothing is written without
/// such a run.
pub fn fig3_results(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let mut written = Vec::new();
    for (robot, (k, path)) in &maze_runs(dir)? {
        let Some(c) = last_checkpoint(path) else {
            continue;
        };
        written.extend(fig3_of_run(robot, *k, path, c, out)?);
    }
    Ok(written)
}

/// Per robot, the lowest-numbered Maze run with contact modes in `dir/runs` that has a
/// `state.ron` and a model checkpoint: (run index, run folder).
fn maze_runs(dir: &Path) -> Result<BTreeMap<String, (usize, PathBuf)>, FigureError> {
    let runs = dir.join(crate::layout::RUNS);
    let entries = std::fs::read_dir(&runs).map_err(|e| read_error(&runs, e))?;
    let mut chosen: BTreeMap<String, (usize, PathBuf)> = BTreeMap::new();
    for e in entries.filter_map(|e| e.ok()) {
        let name = e.file_name().to_string_lossy().into_owned();
        let path = e.path();
        let Some((robot, k)) = maze_run_name(&name) else {
            continue;
        };
        if !path.join(crate::layout::STATE).exists() || last_checkpoint(&path).is_none() {
            continue;
        }
        let better = chosen.get(robot).is_none_or(|(best, _)| k < *best);
        if better {
            chosen.insert(robot.to_string(), (k, path));
        }
    }
    Ok(chosen)
}

/// The robot and run index of a run folder named `maze-ROBOT-contact_modes-runK`; `None` for
/// any other name.
fn maze_run_name(name: &str) -> Option<(&str, usize)> {
    let parts: Vec<&str> = name.split('-').collect();
    let [task, robot, condition, run] = parts[..] else {
        return None;
    };
    let k = run.strip_prefix("run")?.parse::<usize>().ok()?;
    (task == "maze" && condition == "contact_modes").then_some((robot, k))
}

/// The walls of the shipped Maze for `robot`, from its loaded model; none if it cannot be
/// loaded.
fn maze_walls(robot: &str) -> Vec<Wall> {
    let kind = [RobotKind::Floating, RobotKind::Sawyer]
        .into_iter()
        .find(|k| k.name() == robot);
    let walls = kind.and_then(|k| Task::named("maze").ok()?.walls_cm(k).ok());
    walls
        .unwrap_or_default()
        .iter()
        .map(|w| {
            let (lo, hi) = w.bounds_cm();
            Wall {
                x_cm: (lo[0], hi[0]),
                y_cm: (lo[1], hi[1]),
            }
        })
        .collect()
}

/// Fig. 3 of run `k` of `robot` in `run` at checkpoint `c`, as `out/fig3_maze_ROBOT.png` and
/// `.svg`.
fn fig3_of_run(
    robot: &str,
    k: usize,
    run: &Path,
    c: usize,
    out: &Path,
) -> Result<Vec<PathBuf>, FigureError> {
    let walls = maze_walls(robot);
    let model_path = crate::layout::model_checkpoint(run, c);
    let state_path = run.join(crate::layout::STATE);
    let model = read_model(&model_path)?;
    let text = std::fs::read_to_string(&state_path).map_err(|e| read_error(&state_path, e))?;
    let trainer = recovery::Trainer::load(&text).map_err(|e| read_error(&state_path, e))?;
    check_seen(&model, &model_path, trainer.experiences(), &state_path)?;
    let title = format!(
        "Fig. 3: Maze ({robot}), run{k}, model of checkpoint {c} (after {} training \
         episodes)",
        trainer.config().checkpoint_episodes(c)
    );
    fig3_draw(
        &model,
        trainer.experiences(),
        &walls,
        &title,
        &out.join(format!("fig3_maze_{robot}")),
        FIG3_SIZE,
    )
}
