//! The sweep figure: per task, the paired contact-mode effect (with − without contact modes,
//! points, ± 2 standard errors) against the swept setting.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{BLUE, Chart, DrawError, FigureError};
use crate::protocol::Experiment;
use crate::sweep::{finals, label, paired};

/// One point: the setting's label, the effect and its standard error (points).
type Point = (String, f64, f64);

fn effects(exp: &Experiment, summary: &str, task: &str) -> Result<Vec<Point>, String> {
    let settings = exp.settings();
    let f = finals(&settings, summary)?;
    let key = |i: usize, c: &str| (task.to_string(), i, c.to_string());
    Ok(settings
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let a = f.get(&key(i, "contact_modes"))?;
            let b = f.get(&key(i, "no_contact_modes"))?;
            let (m, se, _) = paired(a, b);
            Some((label(s), 100.0 * m, 100.0 * se))
        })
        .collect())
}

/// The sweep figure: a chart with a setting per x position, a zero line, and every
/// setting's effect as a point with ± 2 standard error bars.
fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    points: &[Point],
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let reach = points
        .iter()
        .map(|(_, m, se)| m.abs() + 2.0 * se)
        .fold(2.0, f64::max)
        * 1.2;
    let n = points.len();
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), -reach..reach)
        .map_err(DrawError::from)?;
    draw_axes(&mut chart, points)?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(-0.5, 0.0), (n as f64 - 0.5, 0.0)],
            BLACK.stroke_width(1),
        )))
        .map_err(DrawError::from)?;
    draw_error_bars(&mut chart, points)?;
    chart
        .draw_series(
            points
                .iter()
                .enumerate()
                .map(|(i, (_, m, _))| Circle::new((i as f64, *m), 4, BLUE.filled())),
        )
        .map_err(DrawError::from)?;
    Ok(())
}

/// The axes, each setting's label under its whole-number x position.
fn draw_axes<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    points: &[Point],
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let labels: Vec<String> = points.iter().map(|p| p.0.clone()).collect();
    chart
        .configure_mesh()
        .x_labels(points.len())
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_desc("setting")
        .y_desc("with − without contact modes (points)")
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(DrawError::from)
}

/// Error bars: a vertical line with caps 0.1 wide, from -2 to +2 standard errors.
fn draw_error_bars<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    points: &[Point],
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    for (i, (_, m, se)) in points.iter().enumerate() {
        let x = i as f64;
        let (lo, hi) = (m - 2.0 * se, m + 2.0 * se);
        let lines = [
            vec![(x, lo), (x, hi)],
            vec![(x - 0.05, lo), (x + 0.05, lo)],
            vec![(x - 0.05, hi), (x + 0.05, hi)],
        ];
        chart
            .draw_series(
                lines
                    .into_iter()
                    .map(|l| PathElement::new(l, BLUE.stroke_width(2))),
            )
            .map_err(DrawError::from)?;
    }
    Ok(())
}

/// Draws `fig_sweep_TASK_ROBOT.png` and `.svg` into `out` for every task of a sweep folder
/// that ran both conditions; nothing for a plain run.
pub fn fig_sweep(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let read = |p: PathBuf| {
        std::fs::read_to_string(&p).map_err(|e| FigureError::Input(format!("{}: {e}", p.display())))
    };
    let path = dir.join(crate::layout::EXPERIMENT);
    let exp: Experiment = ron::from_str(&read(path.clone())?).map_err(|e| FigureError::File {
        path: path.clone(),
        message: e.to_string(),
    })?;
    if exp.sweep.is_empty() || exp.conditions.len() < 2 {
        return Ok(Vec::new());
    }
    let summary = read(dir.join(crate::layout::SUMMARY))?;
    let mut written = Vec::new();
    for task in &exp.tasks {
        let points = effects(&exp, &summary, task).map_err(FigureError::Input)?;
        if points.is_empty() {
            continue;
        }
        let title = format!(
            "{task} ({}): contact-mode effect, ± 2 s.e.",
            exp.robot.name()
        );
        let width = (200 + 140 * points.len() as u32).max(480);
        written.extend(png_and_svg!(
            &out.join(format!("fig_sweep_{task}_{}", exp.robot.name())),
            (width, 380),
            draw(&title, &points)
        ));
    }
    Ok(written)
}
