//! Success against the robot's executions: what a run cost the robot to reach its success.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    Axes, BLUE, DrawError, FigureError, GREEN, GREY, ORANGE, RED, Series, conditions_present,
    panel, read_summary,
};
use crate::report::{Row, learned_costs, mean_sd};

/// The paper's exploration episodes (Sec. V-A), the same on every task.
const PAPER_EXPLORATION: usize = 50;

/// A task's curve: its name and the points (x, mean, sd).
type Curve = (String, Vec<(f64, f64, f64)>);

/// A task's colour: the three tasks of this project fixed, others in turn.
fn task_color(task: &str, k: usize) -> RGBColor {
    match task {
        "maze" => BLUE,
        "keyhole" => GREEN,
        "drawer" => ORANGE,
        _ => [RED, GREY, BLUE, GREEN, ORANGE][k % 5],
    }
}

/// One task's curve: per checkpoint, the mean robot episodes so far (x), the mean success
/// and its sd over runs. Rows without the cost columns are left out.
fn task_curve(rows: &[&Row]) -> Vec<(f64, f64, f64)> {
    learned_costs(rows.iter().copied())
        .values()
        .map(|at| {
            let x: Vec<f64> = at.iter().map(|(_, c)| c.total() as f64).collect();
            let y: Vec<f64> = at.iter().map(|(rate, _)| *rate).collect();
            let (m, sd) = mean_sd(&y);
            (mean_sd(&x).0, m, sd)
        })
        .collect()
}

/// The paper's budgets (exploration plus training episodes) of the paper's tasks among
/// `curves`, each once.
fn paper_budgets(curves: &[Curve]) -> Vec<f64> {
    let mut budgets: Vec<usize> = curves
        .iter()
        .filter(|(task, _)| crate::report::PAPER.iter().any(|p| p.0 == task))
        .map(|(task, _)| PAPER_EXPLORATION + crate::protocol::paper_training_episodes(task))
        .collect();
    budgets.sort_unstable();
    budgets.dedup();
    budgets.into_iter().map(|b| b as f64).collect()
}

/// One panel: every task's curve and a dashed line at each of the paper's budgets.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    curves: &[Curve],
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let x_max = curves
        .iter()
        .flat_map(|(_, c)| c.iter().map(|p| p.0))
        .fold(200.0, f64::max)
        * 1.05;
    let series: Vec<Series> = curves
        .iter()
        .enumerate()
        .map(|(k, (task, points))| Series {
            label: task.clone(),
            color: task_color(task, k),
            points: points.clone(),
            markers: true,
        })
        .collect();
    let axes = Axes {
        title,
        x_max,
        x_label: "robot episodes (exploration + training + validation); dashed: the paper's",
        y_label: "success rate",
        legend: SeriesLabelPosition::LowerRight,
        verticals: &paper_budgets(curves),
    };
    panel(area, axes, &series)
}

/// The figure of one robot: a panel per condition present.
fn draw_robot<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    robot: &str,
    rows: &[Row],
    present: &[&str],
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let areas = root.split_evenly((1, present.len().max(1)));
    for (area, cond) in areas.iter().zip(present) {
        let mut tasks: BTreeMap<&str, Vec<&Row>> = BTreeMap::new();
        for r in rows.iter().filter(|r| r.condition == *cond) {
            tasks.entry(r.task.as_str()).or_default().push(r);
        }
        let curves: Vec<Curve> = tasks
            .iter()
            .map(|(t, rs)| (t.to_string(), task_curve(rs)))
            .filter(|(_, c)| !c.is_empty())
            .collect();
        let title = format!("{robot}: {}", cond.replace('_', " "));
        draw_panel(area, &title, &curves)?;
    }
    Ok(())
}

/// Success against the robot's executions: one PNG and one SVG per robot
/// (`fig_executions_ROBOT`), a panel per condition, per task the mean success at every
/// checkpoint (±1 sd over runs) against the mean episodes the robot had run to get there
/// (exploration, training, validation; evaluations not counted), and the paper's budget
/// dashed. Nothing for a summary without the cost columns.
pub fn fig_executions(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let rows = read_summary(dir)?;
    let mut robots: BTreeMap<String, Vec<Row>> = BTreeMap::new();
    for r in rows.into_iter().filter(|r| r.cost.is_some()) {
        robots.entry(r.robot.clone()).or_default().push(r);
    }
    let mut written = Vec::new();
    for (robot, rows) in &robots {
        let present = conditions_present(rows);
        let width = 560 * present.len().max(1) as u32;
        written.extend(png_and_svg!(
            &out.join(format!("fig_executions_{robot}")),
            (width, 400),
            draw_robot(robot, rows, &present)
        ));
    }
    Ok(written)
}
