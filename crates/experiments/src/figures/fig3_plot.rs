//! Fig. 3's drawing: the two panels over the data of [`Fig3Data`], one cm as long in x as
//! in y.

use std::collections::BTreeMap;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::Wall;
use super::fig3::{Ellipse, Fig3Data, contact_class_label};
use super::{Chart, DrawError};

fn class_color(class: u32) -> RGBColor {
    const PALETTE: [RGBColor; 8] = [
        RGBColor(31, 119, 180),  // free: blue
        RGBColor(255, 127, 14),  // x: orange
        RGBColor(44, 160, 44),   // y: green
        RGBColor(214, 39, 40),   // x, y: red
        RGBColor(148, 103, 189), // z: purple
        RGBColor(140, 86, 75),   // x, z: brown
        RGBColor(227, 119, 194), // y, z: pink
        RGBColor(50, 50, 50),    // x, y, z: near black
    ];
    PALETTE[(class % 8) as usize]
}

const WALL_FILL: RGBColor = RGBColor(205, 190, 170);
const GREY: RGBColor = RGBColor(190, 190, 190);

/// Ranges of the data with a margin, widened so that one cm has the same length in x and in
/// y on a plot of `pixels` (width, height).
fn equal_aspect(
    data: &Fig3Data,
    pixels: (u32, u32),
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let xs = data
        .points
        .iter()
        .map(|p| p.0)
        .chain(data.walls.iter().flat_map(|w| [w.x_cm.0, w.x_cm.1]))
        .chain(data.ellipses.iter().map(|e| e.centre.0))
        .filter(|v| v.is_finite());
    let ys = data
        .points
        .iter()
        .map(|p| p.1)
        .chain(data.walls.iter().flat_map(|w| [w.y_cm.0, w.y_cm.1]))
        .chain(data.ellipses.iter().map(|e| e.centre.1))
        .filter(|v| v.is_finite());
    let span = |it: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = it.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        if lo.is_finite() {
            (lo - 2.0, hi + 2.0)
        } else {
            (-10.0, 10.0)
        }
    };
    let (x0, x1) = span(&mut { xs });
    let (y0, y1) = span(&mut { ys });
    let (pw, ph) = (f64::from(pixels.0.max(1)), f64::from(pixels.1.max(1)));
    let scale = ((x1 - x0) / pw).max((y1 - y0) / ph);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (hx, hy) = (0.5 * scale * pw, 0.5 * scale * ph);
    (cx - hx..cx + hx, cy - hy..cy + hy)
}

/// One panel of Fig. 3 in `area`: the walls and, with `regions`, the poses in grey under the
/// regions' ellipses, else the poses coloured by contact class; a legend at the upper right.
fn fig3_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    data: &Fig3Data,
    regions: bool,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let area = titled_to_fit(area, title)?;
    let mut chart = fig3_chart(&area, data)?;
    draw_walls(&mut chart, &data.walls)?;
    if regions {
        draw_regions(&mut chart, data)?;
    } else {
        draw_poses_by_class(&mut chart, &data.points)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(DrawError::from)?;
    Ok(())
}

/// `area` below `title`, in a font that fits the title in the area's width (about 0.55 em a
/// character).
fn titled_to_fit<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, DrawError>
where
    DB::ErrorType: 'static,
{
    let chars = title.chars().count().max(1) as f64;
    let font = (f64::from(area.dim_in_pixel().0) / (0.58 * chars)).clamp(9.0, 15.0);
    area.titled(title, ("sans-serif", font))
        .map_err(DrawError::from)
}

/// The x-y chart of a Fig. 3 panel, with equal lengths of a cm in x and y, and its axes.
fn fig3_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    data: &Fig3Data,
) -> Result<Chart<'a, DB>, DrawError>
where
    DB::ErrorType: 'static,
{
    let (margin, x_label, y_label) = (10u32, 36u32, 44u32);
    let (w, h) = area.dim_in_pixel();
    let plot = (
        w.saturating_sub(2 * margin + y_label),
        h.saturating_sub(2 * margin + x_label),
    );
    let (xr, yr) = equal_aspect(data, plot);
    let mut chart = ChartBuilder::on(area)
        .margin(margin)
        .x_label_area_size(x_label)
        .y_label_area_size(y_label)
        .build_cartesian_2d(xr, yr)
        .map_err(DrawError::from)?;
    chart
        .configure_mesh()
        .x_desc("x (cm)")
        .y_desc("y (cm)")
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(DrawError::from)?;
    Ok(chart)
}

/// The walls as filled rectangles, with a legend entry when there are any.
fn draw_walls<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    walls: &[Wall],
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    chart
        .draw_series(walls.iter().map(|w| {
            Rectangle::new(
                [(w.x_cm.0, w.y_cm.0), (w.x_cm.1, w.y_cm.1)],
                WALL_FILL.filled(),
            )
        }))
        .map_err(DrawError::from)?;
    if !walls.is_empty() {
        // An empty series for the legend entry.
        chart
            .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
            .map_err(DrawError::from)?
            .label("walls")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], WALL_FILL.filled()));
    }
    Ok(())
}

/// The right panel's content: the poses in grey, every region's ellipse (dashed for novelty
/// regions) and centre in its contact class's colour, and the legend entries of both kinds
/// of region.
fn draw_regions<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    data: &Fig3Data,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    chart
        .draw_series(
            data.points
                .iter()
                .map(|&(x, y, _)| Circle::new((x, y), 2, GREY.filled())),
        )
        .map_err(DrawError::from)?;
    for e in &data.ellipses {
        draw_ellipse(chart, e)?;
    }
    chart
        .draw_series(
            data.ellipses
                .iter()
                .map(|e| Cross::new(e.centre, 3, ellipse_color(e).stroke_width(1))),
        )
        .map_err(DrawError::from)?;
    region_legend(chart, &data.ellipses)
}

/// A region's colour: its contact class's, black without contact modes.
fn ellipse_color(e: &Ellipse) -> RGBColor {
    e.class.map_or(BLACK, class_color)
}

/// One region's outline: solid and 2 px for a region of Algorithm 1, dashed and 1 px for a
/// novelty region.
fn draw_ellipse<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, e: &Ellipse) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let style = ellipse_color(e).stroke_width(if e.novel { 1 } else { 2 });
    if e.novel {
        chart
            .draw_series(std::iter::once(DashedPathElement::new(
                e.outline.clone(),
                4,
                3,
                style,
            )))
            .map_err(DrawError::from)?;
    } else {
        chart
            .draw_series(std::iter::once(PathElement::new(e.outline.clone(), style)))
            .map_err(DrawError::from)?;
    }
    Ok(())
}

/// Legend entries (empty series) for the regions of Algorithm 1 and, if any, the novelty
/// regions, with their counts.
fn region_legend<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    ellipses: &[Ellipse],
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let clustered = ellipses.iter().filter(|e| !e.novel).count();
    let novel = ellipses.len() - clustered;
    chart
        .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
        .map_err(DrawError::from)?
        .label(format!("Algorithm 1 region ({clustered})"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.stroke_width(2)));
    if novel > 0 {
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
            .map_err(DrawError::from)?
            .label(format!("novelty region ({novel})"))
            .legend(|(x, y)| {
                DashedPathElement::new(vec![(x, y), (x + 16, y)], 4, 3, BLACK.stroke_width(1))
            });
    }
    Ok(())
}

/// The left panel's content: the poses, one series per contact class (in class order) with
/// a legend entry naming the class and its count.
fn draw_poses_by_class<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    points: &[(f64, f64, u32)],
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let mut classes: BTreeMap<u32, usize> = BTreeMap::new();
    for p in points {
        *classes.entry(p.2).or_default() += 1;
    }
    for (&class, &n) in &classes {
        let c = class_color(class);
        chart
            .draw_series(
                points
                    .iter()
                    .filter(|p| p.2 == class)
                    .map(|&(x, y, _)| Circle::new((x, y), 3, c.filled())),
            )
            .map_err(DrawError::from)?
            .label(format!("{} ({n})", contact_class_label(class)))
            .legend(move |(x, y)| Circle::new((x + 7, y), 4, c.filled()));
    }
    Ok(())
}

/// The whole of Fig. 3 in `root`: its title over the poses by contact class (left) and the
/// regions (right).
pub(super) fn draw_fig3<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &Fig3Data,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    let root = root
        .titled(&data.title, ("sans-serif", 17))
        .map_err(DrawError::from)?;
    let areas = root.split_evenly((1, 2));
    let right = if data.with_modes {
        "regions (2-sigma in x-y), coloured by the contact class of the mean"
    } else {
        "learned regions: 2-sigma in x-y (model without contact modes)"
    };
    fig3_panel(
        &areas[0],
        &format!(
            "{} experience poses, colour = contact class of o_m",
            data.points.len()
        ),
        data,
        false,
    )?;
    fig3_panel(&areas[1], right, data, true)
}
