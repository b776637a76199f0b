//! The paper's figures from a results folder (`experiments figures DIR`): Fig. 3 (the Maze's
//! experience poses coloured by contact mode, and the learned regions), Fig. 5 (success rate
//! per checkpoint, with and without contact modes) and Fig. 6 (cumulative success over time),
//! as PNG and SVG.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use funnel_core::{Experience, FunnelModel};

use crate::report::{Row, mean_sd, parse_summary};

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

#[path = "figures_sweep.rs"]
mod sweep;
pub use sweep::fig_sweep;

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
    let path = dir.join(crate::layout::SUMMARY);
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

// ---------------------------------------------------------------------------------------------
// Fig. 3: experience poses coloured by contact mode, and the learned regions.

/// An axis-aligned wall of a task in the task frame's x-y plane (cm), drawn in Fig. 3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wall {
    /// Extent along x (min, max), cm.
    pub x_cm: (f64, f64),
    /// Extent along y (min, max), cm.
    pub y_cm: (f64, f64),
}

/// The value of attribute `name` in the text of one XML tag.
fn xml_attr<'t>(tag: &'t str, name: &str) -> Option<&'t str> {
    let key = format!("{name}=\"");
    let mut from = 0;
    while let Some(i) = tag[from..].find(&key) {
        let at = from + i;
        let preceded_by_space = tag[..at].chars().last().is_some_and(char::is_whitespace);
        let start = at + key.len();
        if preceded_by_space {
            let end = tag[start..].find('"')?;
            return Some(&tag[start..start + end]);
        }
        from = start;
    }
    None
}

fn xml_vec3(tag: &str, name: &str) -> Option<[f64; 3]> {
    let v: Vec<f64> = xml_attr(tag, name)?
        .split_whitespace()
        .map(|x| x.parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()?;
    match v[..] {
        [a, b, c] => Some([a, b, c]),
        _ => None,
    }
}

/// The walls of an MJCF file: every box `<geom class="wall" pos=".." size=".."/>` placed
/// directly in `<worldbody>`, in the task frame of the site `task` (which must also sit in
/// `<worldbody>`, unrotated), converted from m to cm.
///
/// # Errors
/// [`FigureError::File`] naming the file: unreadable, no site `task`, a rotated task site, or
/// a wall or the site inside a `<body>` (positions relative to a body are not resolved).
pub fn mjcf_walls(path: &Path) -> Result<Vec<Wall>, FigureError> {
    let bad = |message: String| FigureError::File {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let mut depth = 0usize;
    let mut origin: Option<[f64; 3]> = None;
    let mut boxes: Vec<([f64; 3], [f64; 3])> = Vec::new();
    for chunk in text.split('<').skip(1) {
        let tag = chunk.split('>').next().unwrap_or("");
        let name = tag.split_whitespace().next().unwrap_or("");
        let self_closing = tag.trim_end().ends_with('/');
        match name {
            "body" if !self_closing => depth += 1,
            "/body" => depth = depth.saturating_sub(1),
            "site" if xml_attr(tag, "name") == Some("task") => {
                if depth > 0 {
                    return Err(bad("the site `task` is inside a <body>".into()));
                }
                if ["quat", "euler", "axisangle", "xyaxes", "zaxis"]
                    .iter()
                    .any(|a| xml_attr(tag, a).is_some())
                {
                    return Err(bad("the site `task` is rotated".into()));
                }
                origin = Some(xml_vec3(tag, "pos").unwrap_or([0.0; 3]));
            }
            "geom" if xml_attr(tag, "class") == Some("wall") => {
                if xml_attr(tag, "type").is_some_and(|t| t != "box") {
                    continue;
                }
                if depth > 0 {
                    return Err(bad(format!(
                        "wall `{}` is inside a <body>",
                        xml_attr(tag, "name").unwrap_or("?")
                    )));
                }
                let (Some(pos), Some(size)) = (xml_vec3(tag, "pos"), xml_vec3(tag, "size")) else {
                    return Err(bad(format!(
                        "wall `{}` lacks a three-number pos or size",
                        xml_attr(tag, "name").unwrap_or("?")
                    )));
                };
                boxes.push((pos, size));
            }
            _ => {}
        }
    }
    let o = origin.ok_or_else(|| bad("no site `task` (the task frame)".into()))?;
    Ok(boxes
        .into_iter()
        .map(|(p, s)| Wall {
            x_cm: (100.0 * (p[0] - s[0] - o[0]), 100.0 * (p[0] + s[0] - o[0])),
            y_cm: (100.0 * (p[1] - s[1] - o[1]), 100.0 * (p[1] + s[1] - o[1])),
        })
        .collect())
}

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

/// One region of Fig. 3: its 2-sigma ellipse in x-y.
struct Ellipse {
    outline: Vec<(f64, f64)>,
    centre: (f64, f64),
    /// The contact class of the mean's `o_m` part (`None` without contact modes).
    class: Option<u32>,
    novel: bool,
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
struct Fig3Data {
    title: String,
    /// (x, y, contact class) of every distinct experience pose.
    points: Vec<(f64, f64, u32)>,
    ellipses: Vec<Ellipse>,
    walls: Vec<Wall>,
    with_modes: bool,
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

fn fig3_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    data: &Fig3Data,
    regions: bool,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    // A font that fits the title in the panel's width (about 0.55 em a character).
    let chars = title.chars().count().max(1) as f64;
    let font = (f64::from(area.dim_in_pixel().0) / (0.58 * chars)).clamp(9.0, 15.0);
    let area = area
        .titled(title, ("sans-serif", font))
        .map_err(|e| e.to_string())?;
    let (margin, x_label, y_label) = (10u32, 36u32, 44u32);
    let (w, h) = area.dim_in_pixel();
    let plot = (
        w.saturating_sub(2 * margin + y_label),
        h.saturating_sub(2 * margin + x_label),
    );
    let (xr, yr) = equal_aspect(data, plot);
    let mut chart = ChartBuilder::on(&area)
        .margin(margin)
        .x_label_area_size(x_label)
        .y_label_area_size(y_label)
        .build_cartesian_2d(xr, yr)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("x (cm)")
        .y_desc("y (cm)")
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(data.walls.iter().map(|w| {
            Rectangle::new(
                [(w.x_cm.0, w.y_cm.0), (w.x_cm.1, w.y_cm.1)],
                WALL_FILL.filled(),
            )
        }))
        .map_err(|e| e.to_string())?;
    if !data.walls.is_empty() {
        // An empty series for the legend entry.
        chart
            .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
            .map_err(|e| e.to_string())?
            .label("walls")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], WALL_FILL.filled()));
    }
    if regions {
        chart
            .draw_series(
                data.points
                    .iter()
                    .map(|&(x, y, _)| Circle::new((x, y), 2, GREY.filled())),
            )
            .map_err(|e| e.to_string())?;
        let color = |e: &Ellipse| e.class.map_or(BLACK, class_color);
        for e in &data.ellipses {
            let style = color(e).stroke_width(if e.novel { 1 } else { 2 });
            if e.novel {
                chart
                    .draw_series(std::iter::once(DashedPathElement::new(
                        e.outline.clone(),
                        4,
                        3,
                        style,
                    )))
                    .map_err(|e| e.to_string())?;
            } else {
                chart
                    .draw_series(std::iter::once(PathElement::new(e.outline.clone(), style)))
                    .map_err(|e| e.to_string())?;
            }
        }
        chart
            .draw_series(
                data.ellipses
                    .iter()
                    .map(|e| Cross::new(e.centre, 3, color(e).stroke_width(1))),
            )
            .map_err(|e| e.to_string())?;
        let clustered = data.ellipses.iter().filter(|e| !e.novel).count();
        let novel = data.ellipses.len() - clustered;
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
            .map_err(|e| e.to_string())?
            .label(format!("Algorithm 1 region ({clustered})"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.stroke_width(2)));
        if novel > 0 {
            chart
                .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                .map_err(|e| e.to_string())?
                .label(format!("novelty region ({novel})"))
                .legend(|(x, y)| {
                    DashedPathElement::new(vec![(x, y), (x + 16, y)], 4, 3, BLACK.stroke_width(1))
                });
        }
    } else {
        let mut classes: BTreeMap<u32, usize> = BTreeMap::new();
        for p in &data.points {
            *classes.entry(p.2).or_default() += 1;
        }
        for (&class, &n) in &classes {
            let c = class_color(class);
            chart
                .draw_series(
                    data.points
                        .iter()
                        .filter(|p| p.2 == class)
                        .map(|&(x, y, _)| Circle::new((x, y), 3, c.filled())),
                )
                .map_err(|e| e.to_string())?
                .label(format!("{} ({n})", contact_class_label(class)))
                .legend(move |(x, y)| Circle::new((x + 7, y), 4, c.filled()));
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

fn draw_fig3<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &Fig3Data,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let root = root
        .titled(&data.title, ("sans-serif", 17))
        .map_err(|e| e.to_string())?;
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
    let file = |message: String| FigureError::File {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| file(e.to_string()))?;
    let is_log = path.extension().is_some_and(|e| e == "csv") || text.trim_start().starts_with('[');
    if is_log {
        return crate::log::read_experiences(path)
            .map_err(|e| FigureError::Input(crate::error_chain(&e)));
    }
    let trainer = recovery::Trainer::load(&text).map_err(|e| file(crate::error_chain(&e)))?;
    Ok(trainer.experiences().to_vec())
}

fn read_model(path: &Path) -> Result<FunnelModel, FigureError> {
    let file = |message: String| FigureError::File {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| file(e.to_string()))?;
    FunnelModel::from_ron(&text).map_err(|e| file(e.to_string()))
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

pub use crate::layout::last_checkpoint;

/// Fig. 3 for every robot with a Maze run with contact modes in `dir/runs`: the lowest-numbered
/// such run (run0 normally) that has a `state.ron` and a model checkpoint, at its last
/// checkpoint, written as `out/fig3_maze_ROBOT.png` and `.svg`. The Maze's walls come from the
/// shipped task's MJCF; they are left out if it cannot be read. Nothing is written without
/// such a run.
pub fn fig3_results(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let runs = dir.join(crate::layout::RUNS);
    let entries = std::fs::read_dir(&runs).map_err(|e| FigureError::File {
        path: runs.clone(),
        message: e.to_string(),
    })?;
    // robot -> (run index, folder)
    let mut chosen: BTreeMap<String, (usize, PathBuf)> = BTreeMap::new();
    for e in entries.filter_map(|e| e.ok()) {
        let name = e.file_name().to_string_lossy().into_owned();
        let parts: Vec<&str> = name.split('-').collect();
        let [task, robot, condition, run] = parts[..] else {
            continue;
        };
        let Some(k) = run
            .strip_prefix("run")
            .and_then(|k| k.parse::<usize>().ok())
        else {
            continue;
        };
        let path = e.path();
        if task != "maze"
            || condition != "contact_modes"
            || !path.join(crate::layout::STATE).exists()
            || last_checkpoint(&path).is_none()
        {
            continue;
        }
        let better = chosen.get(robot).is_none_or(|(best, _)| k < *best);
        if better {
            chosen.insert(robot.to_string(), (k, path));
        }
    }
    let mut written = Vec::new();
    for (robot, (k, path)) in &chosen {
        let Some(c) = last_checkpoint(path) else {
            continue;
        };
        let walls = crate::task::Task::named("maze")
            .ok()
            .and_then(|t| {
                let rel = if robot == "sawyer" {
                    t.file().sawyer_mjcf.clone()?
                } else {
                    t.file().floating_mjcf.clone()
                };
                mjcf_walls(&crate::task::tasks_dir().join(rel)).ok()
            })
            .unwrap_or_default();
        let model_path = crate::layout::model_checkpoint(path, c);
        let state_path = path.join(crate::layout::STATE);
        let model = read_model(&model_path)?;
        let text = std::fs::read_to_string(&state_path).map_err(|e| FigureError::File {
            path: state_path.clone(),
            message: e.to_string(),
        })?;
        let trainer = recovery::Trainer::load(&text).map_err(|e| FigureError::File {
            path: state_path.clone(),
            message: e.to_string(),
        })?;
        check_seen(&model, &model_path, trainer.experiences(), &state_path)?;
        let title = format!(
            "Fig. 3: Maze ({robot}), run{k}, model of checkpoint {c} (after {} training \
             episodes)",
            trainer.config().checkpoint_episodes(c)
        );
        written.extend(fig3_draw(
            &model,
            trainer.experiences(),
            &walls,
            &title,
            &out.join(format!("fig3_maze_{robot}")),
            FIG3_SIZE,
        )?);
    }
    Ok(written)
}
