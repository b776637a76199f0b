//! Fig. 6: cumulative success over time, pooled over runs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Axes, BLUE, DrawError, FigureError, GREEN, RED, Series, panel};

/// An evaluation episode from a run's `episodes.csv`.
struct Ep {
    policy: &'static str,
    success: bool,
    duration: f64,
}

fn read_episodes(path: &Path) -> Result<Vec<Ep>, FigureError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| FigureError::Input(format!("{}: {e}", path.display())))?;
    let mut rows: Vec<(String, Option<usize>, bool, f64)> = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || FigureError::Input(format!("{}:{}: malformed row", path.display(), i + 1));
        if f.len() < 7 {
            return Err(bad());
        }
        let checkpoint = if f[1].is_empty() {
            None
        } else {
            Some(f[1].parse().map_err(|_| bad())?)
        };
        rows.push((
            f[0].to_string(),
            checkpoint,
            f[5] == "true",
            f[6].parse().map_err(|_| bad())?,
        ));
    }
    let last = rows
        .iter()
        .filter(|r| r.0 == "evaluation")
        .filter_map(|r| r.1)
        .max();
    Ok(rows
        .into_iter()
        .filter_map(|(phase, c, success, duration)| {
            let policy = match (phase.as_str(), c) {
                ("demonstration", _) => "demonstration",
                ("evaluation", Some(0)) => "initial MDP",
                ("evaluation", c) if c == last && last != Some(0) => "MDP + recovery skills",
                _ => return None,
            };
            Some(Ep {
                policy,
                success,
                duration,
            })
        })
        .collect())
}

fn draw_fig6<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    key: &str,
    eps: &[Ep],
    limit: f64,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let series: Vec<Series> = [
        ("demonstration", RED),
        ("initial MDP", GREEN),
        ("MDP + recovery skills", BLUE),
    ]
    .into_iter()
    .map(|(label, color)| {
        let sel: Vec<&Ep> = eps.iter().filter(|e| e.policy == label).collect();
        let n = sel.len().max(1) as f64;
        let points = (0..=120)
            .map(|k| {
                let t = limit * k as f64 / 120.0;
                let share = sel.iter().filter(|e| e.success && e.duration <= t).count() as f64 / n;
                (t, share, 0.0)
            })
            .collect();
        Series {
            label: label.into(),
            color,
            points,
            markers: false,
        }
    })
    .collect();
    let axes = Axes {
        title: &format!("{key}: solved before time t"),
        x_max: limit,
        x_label: "time (s)",
        y_label: "share of episodes",
        legend: SeriesLabelPosition::UpperLeft,
        verticals: &[],
    };
    panel(root, axes, &series)
}

/// Fig. 6: cumulative success over time (share of evaluation episodes solved before `t`), per
/// (task, robot) with contact modes, pooled over runs: the demonstration, the initial model
/// and the final model with recovery skills.
pub fn fig6(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let runs = dir.join(crate::layout::RUNS);
    let mut groups: BTreeMap<String, Vec<Ep>> = BTreeMap::new();
    let entries = std::fs::read_dir(&runs)
        .map_err(|e| FigureError::Input(format!("{}: {e}", runs.display())))?;
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    for name in names {
        // TASK-ROBOT-CONDITION-runK
        let parts: Vec<&str> = name.split('-').collect();
        if parts.len() != 4
            || parts[2] != "contact_modes"
            || !runs.join(&name).join(crate::layout::DONE).exists()
        {
            continue;
        }
        let eps = read_episodes(&runs.join(&name).join(crate::layout::EPISODES))?;
        groups
            .entry(format!("{}_{}", parts[0], parts[1]))
            .or_default()
            .extend(eps);
    }
    let mut written = Vec::new();
    for (key, eps) in &groups {
        written.extend(png_and_svg!(
            &out.join(format!("fig6_{key}")),
            (560, 380),
            draw_fig6(key, eps, 60.0)
        ));
    }
    Ok(written)
}
