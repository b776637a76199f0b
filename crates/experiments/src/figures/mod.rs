//! The paper's figures from a results folder (`experiments figures DIR`): Fig. 3 (the Maze's
//! experience poses coloured by contact mode, and the learned regions), Fig. 5 (success rate
//! per checkpoint, with and without contact modes), Fig. 6 (cumulative success over time) and
//! success against the robot's executions, as PNG and SVG.
//!
//! One submodule per figure; this module holds what they share: the error type, the colours,
//! the line panel of Fig. 5 and Fig. 6, and the macro that draws a figure as PNG and SVG.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::report::{Row, parse_summary};

/// What can go wrong drawing figures.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// A results file is missing or malformed.
    #[error("{0}")]
    Input(String),
    /// A file is missing, unreadable or malformed.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A file could not be read or parsed.
    #[error("{path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Drawing failed (e.g. no usable font for the labels).
    #[error("drawing {path}")]
    Draw {
        /// The figure.
        path: PathBuf,
        /// The backend's error.
        source: DrawError,
    },
}

/// The error of a drawing step: the backend's error, whichever backend drew.
pub type DrawError = Box<dyn std::error::Error + Send + Sync>;

const RED: RGBColor = RGBColor(214, 39, 40);
const GREEN: RGBColor = RGBColor(44, 160, 44);
const BLUE: RGBColor = RGBColor(31, 119, 180);
const ORANGE: RGBColor = RGBColor(255, 127, 14);
const GREY: RGBColor = RGBColor(127, 127, 127);

/// A chart with `f64` axes, as every figure draws.
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One line of a panel: points (x, mean, sd).
struct Series {
    label: String,
    color: RGBColor,
    points: Vec<(f64, f64, f64)>,
    markers: bool,
}

/// The frame of a line panel: its title, the x axis from 0 to `x_max`, the axis labels,
/// where the legend goes, and dashed vertical lines at `verticals` (x values).
struct Axes<'a> {
    title: &'a str,
    x_max: f64,
    x_label: &'a str,
    y_label: &'a str,
    legend: SeriesLabelPosition,
    verticals: &'a [f64],
}

/// A line panel (Fig. 5, Fig. 6, the robot's executions): `series` as lines with ±1 sd
/// bands on `axes`, y from 0 to 1.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    axes: Axes<'_>,
    series: &[Series],
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(area)
        .caption(axes.title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(0.0..axes.x_max.max(1.0), 0.0..1.02)
        .map_err(DrawError::from)?;
    chart
        .configure_mesh()
        .x_desc(axes.x_label)
        .y_desc(axes.y_label)
        .x_label_formatter(&|x| tick_label(*x))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(DrawError::from)?;
    for s in series {
        draw_series(&mut chart, s)?;
    }
    for &x in axes.verticals {
        chart
            .draw_series(DashedLineSeries::new(
                [(x, 0.0), (x, 1.02)],
                6,
                4,
                BLACK.mix(0.6).stroke_width(1),
            ))
            .map_err(DrawError::from)?;
    }
    chart
        .configure_series_labels()
        .position(axes.legend)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(DrawError::from)?;
    Ok(())
}

/// The rows of `dir`'s summary.csv; errors name the file.
fn read_summary(dir: &Path) -> Result<Vec<Row>, FigureError> {
    let path = dir.join(crate::layout::SUMMARY);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| FigureError::Input(format!("{}: {e}", path.display())))?;
    parse_summary(&text).map_err(FigureError::Input)
}

/// The conditions `rows` hold, with contact modes first: a figure's panels.
fn conditions_present(rows: &[Row]) -> Vec<&'static str> {
    ["contact_modes", "no_contact_modes"]
        .into_iter()
        .filter(|c| rows.iter().any(|r| r.condition == *c))
        .collect()
}

/// A tick label: whole numbers without decimals (episodes, seconds), others with one.
fn tick_label(x: f64) -> String {
    if (x - x.round()).abs() < 1e-9 {
        format!("{x:.0}")
    } else {
        format!("{x:.1}")
    }
}

/// The mean ± sd band of `points` as a closed outline, clamped to [0, 1]: the upper edge
/// left to right, then the lower edge back.
fn sd_band(points: &[(f64, f64, f64)]) -> Vec<(f64, f64)> {
    points
        .iter()
        .map(|&(x, m, sd)| (x, (m + sd).min(1.0)))
        .chain(
            points
                .iter()
                .rev()
                .map(|&(x, m, sd)| (x, (m - sd).max(0.0))),
        )
        .collect()
}

/// One series of a panel: its band, its line (with a legend entry) and, if asked, a marker
/// at every point.
fn draw_series<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, s: &Series) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let color = s.color;
    chart
        .draw_series(std::iter::once(Polygon::new(
            sd_band(&s.points),
            color.mix(0.15),
        )))
        .map_err(DrawError::from)?;
    chart
        .draw_series(LineSeries::new(
            s.points.iter().map(|&(x, m, _)| (x, m)),
            color.stroke_width(2),
        ))
        .map_err(DrawError::from)?
        .label(s.label.as_str())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
    if s.markers {
        chart
            .draw_series(
                s.points
                    .iter()
                    .map(|&(x, m, _)| Circle::new((x, m), 3, color.filled())),
            )
            .map_err(DrawError::from)?;
    }
    Ok(())
}

/// Draws one figure twice, as `stem.png` and `stem.svg`, with `draw` generic over the backend.
macro_rules! png_and_svg {
    ($stem:expr, $size:expr, $draw:ident ( $($arg:expr),* )) => {{
        let stem: &std::path::Path = $stem;
        let png = stem.with_extension("png");
        let svg = stem.with_extension("svg");
        let err = |path: &std::path::Path, source: $crate::figures::DrawError| {
            $crate::figures::FigureError::Draw {
                path: path.to_path_buf(),
                source,
            }
        };
        {
            let root = BitMapBackend::new(&png, $size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| err(&png, e.into()))?;
            $draw(&root, $($arg),*).map_err(|m| err(&png, m))?;
            root.present().map_err(|e| err(&png, e.into()))?;
        }
        {
            let root = SVGBackend::new(&svg, $size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| err(&svg, e.into()))?;
            $draw(&root, $($arg),*).map_err(|m| err(&svg, m))?;
            root.present().map_err(|e| err(&svg, e.into()))?;
        }
        vec![png, svg]
    }};
}

/// The task-aligned extent of a wall of a task in the task frame's x-y plane (cm), drawn in Fig. 3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wall {
    /// Extent along x (min, max), cm.
    pub x_cm: (f64, f64),
    /// Extent along y (min, max), cm.
    pub y_cm: (f64, f64),
}

mod executions;
mod fig3;
mod fig3_plot;
mod fig5;
mod fig6;
mod sweep;

pub use crate::layout::last_checkpoint;
pub use executions::fig_executions;
pub use fig3::{
    BLOCKED_BELOW, FIG3_SIZE, contact_class, contact_class_label, fig3, fig3_draw, fig3_results,
};
pub use fig5::fig5;
pub use fig6::fig6;
pub use sweep::fig_sweep;
