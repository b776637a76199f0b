//! Fig. 5: success rate per checkpoint, with and without contact modes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    Axes, BLUE, DrawError, FigureError, GREEN, GREY, ORANGE, RED, Series, conditions_present,
    panel, read_summary,
};
use crate::report::{Row, mean_sd};

/// The rows of `summary.csv` by `TASK_ROBOT`.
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
    let mut series = vec![Series {
        label: "demonstration".into(),
        color: RED,
        points: flat(demo.get(&0)),
        markers: false,
    }];
    // The baselines, where the summary has them.
    for (policy, label, color) in [
        (
            crate::baselines::DEMO_RETRY,
            "demonstration + retries",
            ORANGE,
        ),
        ("expert", "scripted expert", GREY),
    ] {
        if let Some(v) = at(policy).get(&0) {
            series.push(Series {
                label: label.into(),
                color,
                points: flat(Some(v)),
                markers: false,
            });
        }
    }
    series.extend([
        Series {
            label: "initial MDP".into(),
            color: GREEN,
            points: flat(mdp.get(&0)),
            markers: false,
        },
        Series {
            label: "MDP + recovery skills".into(),
            color: BLUE,
            points: recovery,
            markers: true,
        },
    ]);
    (series, x_max)
}

fn draw_fig5<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    key: &str,
    rows: &[Row],
    present: &[&str],
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let runs = rows.iter().map(|r| r.run).max().map_or(0, |m| m + 1);
    let areas = root.split_evenly((1, present.len().max(1)));
    for (area, cond) in areas.iter().zip(present) {
        let sel: Vec<&Row> = rows.iter().filter(|r| r.condition == *cond).collect();
        let (series, x_max) = fig5_series(&sel);
        let title = format!("{key}: {} ({runs} runs)", cond.replace('_', " "));
        let axes = Axes {
            title: &title,
            x_max,
            x_label: "training episodes",
            y_label: "success rate",
            legend: SeriesLabelPosition::LowerLeft,
            verticals: &[],
        };
        panel(area, axes, &series)?;
    }
    Ok(())
}

/// Fig. 5: one PNG and one SVG per (task, robot), two panels (with / without contact modes):
/// the demonstration, the baselines in the summary (the demonstration with retries, the
/// scripted expert), the initial model and the model with recovery skills at every
/// checkpoint; mean over runs with a ±1 sd band.
pub fn fig5(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let rows = read_summary(dir)?;
    let mut groups: Group = BTreeMap::new();
    for r in rows {
        groups
            .entry(format!("{}_{}", r.task, r.robot))
            .or_default()
            .push(r);
    }
    let mut written = Vec::new();
    for (key, rows) in &groups {
        let present = conditions_present(rows);
        let width = 480 * present.len().max(1) as u32;
        written.extend(png_and_svg!(
            &out.join(format!("fig5_{key}")),
            (width, 380),
            draw_fig5(key, rows, &present)
        ));
    }
    Ok(written)
}
