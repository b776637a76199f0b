//! The paper's figures from a results folder (`experiments figures DIR`): Fig. 5 (success
//! rate per checkpoint, with and without contact modes) and Fig. 6 (cumulative success over
//! time), as PNG and SVG.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::report::{Row, mean_sd, parse_summary};

/// What can go wrong drawing figures.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// A results file is missing or malformed.
    #[error("{0}")]
    Input(String),
    /// Drawing failed (e.g. no usable font for the labels).
    #[error("drawing {path}: {message}")]
    Draw {
        /// The figure.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
}

const RED: RGBColor = RGBColor(214, 39, 40);
const GREEN: RGBColor = RGBColor(44, 160, 44);
const BLUE: RGBColor = RGBColor(31, 119, 180);

/// One line of a panel: points (x, mean, sd).
struct Series {
    label: &'static str,
    color: RGBColor,
    points: Vec<(f64, f64, f64)>,
    markers: bool,
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    x_max: f64,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    legend: SeriesLabelPosition,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(0.0..x_max.max(1.0), 0.0..1.02)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| e.to_string())?;
    for s in series {
        let color = s.color;
        let band: Vec<(f64, f64)> = s
            .points
            .iter()
            .map(|&(x, m, sd)| (x, (m + sd).min(1.0)))
            .chain(
                s.points
                    .iter()
                    .rev()
                    .map(|&(x, m, sd)| (x, (m - sd).max(0.0))),
            )
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, color.mix(0.15))))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(
                s.points.iter().map(|&(x, m, _)| (x, m)),
                color.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(s.label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
            });
        if s.markers {
            chart
                .draw_series(
                    s.points
                        .iter()
                        .map(|&(x, m, _)| Circle::new((x, m), 3, color.filled())),
                )
                .map_err(|e| e.to_string())?;
        }
    }
    chart
        .configure_series_labels()
        .position(legend)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Draws one figure twice, as `stem.png` and `stem.svg`, with `draw` generic over the backend.
macro_rules! png_and_svg {
    ($stem:expr, $size:expr, $draw:ident ( $($arg:expr),* )) => {{
        let stem: &Path = $stem;
        let png = stem.with_extension("png");
        let svg = stem.with_extension("svg");
        let err = |path: &Path, message: String| FigureError::Draw { path: path.to_path_buf(), message };
        {
            let root = BitMapBackend::new(&png, $size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| err(&png, e.to_string()))?;
            $draw(&root, $($arg),*).map_err(|m| err(&png, m))?;
            root.present().map_err(|e| err(&png, e.to_string()))?;
        }
        {
            let root = SVGBackend::new(&svg, $size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| err(&svg, e.to_string()))?;
            $draw(&root, $($arg),*).map_err(|m| err(&svg, m))?;
            root.present().map_err(|e| err(&svg, e.to_string()))?;
        }
        vec![png, svg]
    }};
}

type Group = BTreeMap<String, Vec<Row>>;

fn fig5_series(rows: &[&Row]) -> (Vec<Series>, f64) {
    let x_max = rows.iter().map(|r| r.checkpoint as f64).fold(0.0, f64::max);
    let at = |policy: &str| -> BTreeMap<usize, Vec<f64>> {
        let mut m: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
        for r in rows.iter().filter(|r| r.policy == policy) {
            m.entry(r.checkpoint).or_default().push(r.success_rate);
        }
        m
    };
    let flat = |v: Option<&Vec<f64>>| {
        v.map(|v| {
            let (m, sd) = mean_sd(v);
            vec![(0.0, m, sd), (x_max, m, sd)]
        })
        .unwrap_or_default()
    };
    let demo = at("demo");
    let mdp = at("mdp");
    let mut recovery: Vec<(f64, f64, f64)> = mdp
        .iter()
        .map(|(&c, v)| {
            let (m, sd) = mean_sd(v);
            (c as f64, m, sd)
        })
        .collect();
    recovery.extend(at("mdp_recovery").iter().map(|(&c, v)| {
        let (m, sd) = mean_sd(v);
        (c as f64, m, sd)
    }));
    (
        vec![
            Series {
                label: "demonstration",
                color: RED,
                points: flat(demo.get(&0)),
                markers: false,
            },
            Series {
                label: "initial MDP",
                color: GREEN,
                points: flat(mdp.get(&0)),
                markers: false,
            },
            Series {
                label: "MDP + recovery skills",
                color: BLUE,
                points: recovery,
                markers: true,
            },
        ],
        x_max,
    )
}

fn draw_fig5<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    key: &str,
    rows: &[Row],
    present: &[&str],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let runs = rows.iter().map(|r| r.run).max().map_or(0, |m| m + 1);
    let areas = root.split_evenly((1, present.len().max(1)));
    for (area, cond) in areas.iter().zip(present) {
        let sel: Vec<&Row> = rows.iter().filter(|r| r.condition == *cond).collect();
        let (series, x_max) = fig5_series(&sel);
        let title = format!("{key}: {} ({runs} runs)", cond.replace('_', " "));
        panel(
            area,
            &title,
            x_max,
            "training episodes",
            "success rate",
            &series,
            SeriesLabelPosition::LowerLeft,
        )?;
    }
    Ok(())
}

/// Fig. 5: one PNG and one SVG per (task, robot), two panels (with / without contact modes):
/// the demonstration, the initial model and the model with recovery skills at every
/// checkpoint; mean over runs with a ±1 sd band.
pub fn fig5(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let path = dir.join("summary.csv");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| FigureError::Input(format!("{}: {e}", path.display())))?;
    let rows = parse_summary(&text).map_err(FigureError::Input)?;
    let mut groups: Group = BTreeMap::new();
    for r in rows {
        groups
            .entry(format!("{}_{}", r.task, r.robot))
            .or_default()
            .push(r);
    }
    let mut written = Vec::new();
    for (key, rows) in &groups {
        let present: Vec<&str> = ["contact_modes", "no_contact_modes"]
            .into_iter()
            .filter(|c| rows.iter().any(|r| r.condition == *c))
            .collect();
        let width = 480 * present.len().max(1) as u32;
        written.extend(png_and_svg!(
            &out.join(format!("fig5_{key}")),
            (width, 380),
            draw_fig5(key, rows, &present)
        ));
    }
    Ok(written)
}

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
) -> Result<(), String>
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
            label,
            color,
            points,
            markers: false,
        }
    })
    .collect();
    panel(
        root,
        &format!("{key}: solved before time t"),
        limit,
        "time (s)",
        "share of episodes",
        &series,
        SeriesLabelPosition::UpperLeft,
    )
}

/// Fig. 6: cumulative success over time (share of evaluation episodes solved before `t`), per
/// (task, robot) with contact modes, pooled over runs: the demonstration, the initial model
/// and the final model with recovery skills.
pub fn fig6(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let runs = dir.join("runs");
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
            || !runs.join(&name).join("done").exists()
        {
            continue;
        }
        let eps = read_episodes(&runs.join(&name).join("episodes.csv"))?;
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
