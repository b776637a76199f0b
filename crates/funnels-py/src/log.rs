//! Experiences from numpy arrays, and from the CSV / RON logs the command line reads
//! (`experiments fit --experiences`; the format is documented in `crates/experiments/src/log.rs`).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use funnel_core::{Experience, SkillId, StateLayout, Terminal, validate_experiences};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{Kind, finite, flags, matrix, to_numpy, to_numpy_shaped, vector};
use crate::errors::{self, value};
use crate::types::{PyStateLayout, dim, split, terminal_name};

/// The array arguments of `FunnelModel.fit` / `update`.
pub struct Arrays<'a, 'py> {
    /// States before, `(n, dim)`.
    pub z: &'a Bound<'py, PyAny>,
    /// Skill ids, `(n,)`.
    pub a: &'a Bound<'py, PyAny>,
    /// Rewards, `(n,)`.
    pub r: &'a Bound<'py, PyAny>,
    /// States after, `(n, dim)`.
    pub z_next: &'a Bound<'py, PyAny>,
    /// Goal reached, `(n,)`.
    pub done: &'a Bound<'py, PyAny>,
    /// Time limit reached, `(n,)`, optional.
    pub timeout: Option<&'a Bound<'py, PyAny>>,
    /// Durations, `(n,)`, optional (0).
    pub duration: Option<&'a Bound<'py, PyAny>>,
}

fn skill_ids(a: &[f64]) -> PyResult<Vec<SkillId>> {
    a.iter()
        .enumerate()
        .map(|(i, &v)| {
            if v >= 0.0 && v <= f64::from(u32::MAX) && v.fract() == 0.0 {
                Ok(SkillId(v as u32))
            } else {
                Err(value(format!(
                    "`a`[{i}] = {v}: skill ids are integers 0 .. 2^32-1"
                )))
            }
        })
        .collect()
}

fn terminals(done: &[bool], timeout: &[bool]) -> PyResult<Vec<Option<Terminal>>> {
    done.iter()
        .zip(timeout)
        .enumerate()
        .map(|(i, (&d, &t))| match (d, t) {
            (true, true) => Err(value(format!(
                "experience {i}: `done` and `timeout` are both set; a goal ends it as `done` only"
            ))),
            (true, false) => Ok(Some(Terminal::Goal)),
            (false, true) => Ok(Some(Terminal::Timeout)),
            (false, false) => Ok(None),
        })
        .collect()
}

/// Experiences from arrays, validated (shapes, dtypes, NaN, skill ids).
pub fn from_arrays(x: &Arrays<'_, '_>, layout: StateLayout) -> PyResult<Vec<Experience>> {
    let d = dim(layout);
    let (z, n) = matrix(x.z, "z", None, d)?;
    if n == 0 {
        return Err(errors::funnel(funnel_core::FunnelError::EmptyExperiences));
    }
    let (z_next, _) = matrix(x.z_next, "z_next", Some(n), d)?;
    let a = skill_ids(&vector(x.a, "a", Some(n), Kind::Integer)?)?;
    let r = vector(x.r, "r", Some(n), Kind::Real)?;
    finite("r", &r)?;
    let done = flags(x.done, "done", n)?;
    let timeout = match x.timeout {
        Some(t) => flags(t, "timeout", n)?,
        None => vec![false; n],
    };
    let duration = match x.duration {
        Some(t) => vector(t, "duration", Some(n), Kind::Real)?,
        None => vec![0.0; n],
    };
    let terminal = terminals(&done, &timeout)?;
    let out: Vec<Experience> = (0..n)
        .map(|i| Experience {
            z: split(&z[i * d..(i + 1) * d], layout),
            skill: a[i],
            reward: r[i],
            z_next: split(&z_next[i * d..(i + 1) * d], layout),
            duration: duration[i],
            terminal: terminal[i],
        })
        .collect();
    validate_experiences(&out, Some(layout)).map_err(errors::funnel)?;
    Ok(out)
}

/// Reads a log: RON (`Vec<Experience>`) if the name ends in `.ron`, CSV otherwise.
pub fn read(path: &Path) -> PyResult<Vec<Experience>> {
    let text = errors::read_text(path)?;
    let experiences = if path.extension().is_some_and(|e| e == "ron") {
        ron::from_str::<Vec<Experience>>(&text).map_err(|e| {
            value(format!(
                "{}:{}:{}: {}",
                path.display(),
                e.span.start.line,
                e.span.start.col,
                e.code
            ))
        })?
    } else {
        parse_csv(&text).map_err(|m| value(format!("{}:{m}", path.display())))?
    };
    validate_experiences(&experiences, None)
        .map_err(|e| value(format!("{}: {e}", path.display())))?;
    Ok(experiences)
}

#[derive(Clone, Copy, PartialEq, Eq, Hash)]
enum Col {
    Skill,
    Reward,
    Duration,
    Terminal,
    /// (z_next?, part 0 pose / 1 object / 2 mode, index)
    State(bool, usize, usize),
}

fn column(name: &str) -> Result<Col, String> {
    Ok(match name {
        "skill" => Col::Skill,
        "reward" => Col::Reward,
        "duration" => Col::Duration,
        "terminal" => Col::Terminal,
        _ => {
            let parts: Vec<&str> = name.split('.').collect();
            let [which, part, k] = parts[..] else {
                return Err(format!("`{name}` is not a known column"));
            };
            let next = match which {
                "z" => false,
                "z_next" => true,
                _ => return Err(format!("`{name}`: expected z.PART.K or z_next.PART.K")),
            };
            let part = ["pose", "object", "mode"]
                .iter()
                .position(|p| *p == part)
                .ok_or_else(|| format!("`{name}`: PART must be pose, object or mode"))?;
            let k = k
                .parse()
                .map_err(|_| format!("`{name}`: K is not an index"))?;
            Col::State(next, part, k)
        }
    })
}

/// Header columns and the widths of (pose, object, mode).
fn header(line: &str) -> Result<(Vec<Col>, [usize; 3]), String> {
    let mut cols = Vec::new();
    let mut seen = HashMap::new();
    for (i, name) in line.split(',').map(str::trim).enumerate() {
        let col = column(name).map_err(|m| format!("1: header column {}: {m}", i + 1))?;
        if seen.insert(col, i).is_some() {
            return Err(format!("1: header column `{name}` appears twice"));
        }
        cols.push(col);
    }
    for c in [Col::Skill, Col::Reward, Col::Duration, Col::Terminal] {
        if !seen.contains_key(&c) {
            return Err("1: header needs skill, reward, duration and terminal".into());
        }
    }
    let mut width = [0; 3];
    for c in &cols {
        if let Col::State(_, part, k) = *c {
            width[part] = width[part].max(k + 1);
        }
    }
    for (part, &w) in width.iter().enumerate() {
        for k in 0..w {
            for next in [false, true] {
                if !seen.contains_key(&Col::State(next, part, k)) {
                    return Err(format!("1: header lacks a column of part {part} index {k}"));
                }
            }
        }
    }
    if width[0] == 0 {
        return Err("1: header has no z.pose.K columns".into());
    }
    Ok((cols, width))
}

fn row(cols: &[Col], width: [usize; 3], line: &str) -> Result<Experience, String> {
    let cells: Vec<&str> = line.split(',').map(str::trim).collect();
    if cells.len() != cols.len() {
        return Err(format!(
            "{} cells, the header has {}",
            cells.len(),
            cols.len()
        ));
    }
    let l = StateLayout {
        pose: width[0],
        object: width[1],
        mode: width[2],
    };
    let mut flat = [vec![0.0; dim(l)], vec![0.0; dim(l)]];
    let offset = [0, width[0], width[0] + width[1]];
    let mut e = Experience {
        z: Default::default(),
        skill: SkillId(0),
        reward: 0.0,
        z_next: Default::default(),
        duration: 0.0,
        terminal: None,
    };
    for (c, cell) in cols.iter().zip(&cells) {
        let num = || -> Result<f64, String> {
            cell.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("`{cell}` is not a finite number"))
        };
        match *c {
            Col::Skill => {
                e.skill = SkillId(
                    cell.parse()
                        .map_err(|_| format!("`{cell}` is not a skill id"))?,
                )
            }
            Col::Reward => e.reward = num()?,
            Col::Duration => e.duration = num()?,
            Col::Terminal => {
                e.terminal = match *cell {
                    "" => None,
                    "goal" => Some(Terminal::Goal),
                    "timeout" => Some(Terminal::Timeout),
                    _ => {
                        return Err(format!(
                            "terminal `{cell}`: expected empty, goal or timeout"
                        ));
                    }
                }
            }
            Col::State(next, part, k) => flat[next as usize][offset[part] + k] = num()?,
        }
    }
    e.z = split(&flat[0], l);
    e.z_next = split(&flat[1], l);
    Ok(e)
}

fn parse_csv(text: &str) -> Result<Vec<Experience>, String> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (_, first) = lines.next().ok_or("1: the file is empty")?;
    let (cols, width) = header(first)?;
    lines
        .map(|(n, line)| row(&cols, width, line).map_err(|m| format!("{}: {m}", n + 1)))
        .collect()
}

/// Experiences as a dict of arrays (the arguments of `FunnelModel.fit`) plus `layout`.
pub fn to_arrays<'py>(py: Python<'py>, ex: &[Experience]) -> PyResult<Bound<'py, PyDict>> {
    let layout = ex.first().map(|e| e.z.layout()).unwrap_or_default();
    let d = dim(layout);
    let mut z = Vec::with_capacity(ex.len() * d);
    let mut zn = Vec::with_capacity(ex.len() * d);
    for e in ex {
        z.extend(e.z.pose.iter().chain(&e.z.object).chain(&e.z.mode));
        zn.extend(
            e.z_next
                .pose
                .iter()
                .chain(&e.z_next.object)
                .chain(&e.z_next.mode),
        );
    }
    let col = |f: &dyn Fn(&Experience) -> f64| -> Vec<f64> { ex.iter().map(f).collect() };
    let out = PyDict::new(py);
    out.set_item("z", to_numpy_shaped(py, &z, (ex.len(), d))?)?;
    let a = to_numpy(py, &col(&|e| f64::from(e.skill.0)))?;
    out.set_item("a", a.call_method1("astype", ("int64",))?)?;
    out.set_item("r", to_numpy(py, &col(&|e| e.reward))?)?;
    out.set_item("z_next", to_numpy_shaped(py, &zn, (ex.len(), d))?)?;
    let flag = |t: &str| -> Vec<f64> {
        ex.iter()
            .map(|e| f64::from(u8::from(terminal_name(e.terminal) == Some(t))))
            .collect()
    };
    out.set_item(
        "done",
        to_numpy(py, &flag("goal"))?.call_method1("astype", ("bool",))?,
    )?;
    out.set_item(
        "timeout",
        to_numpy(py, &flag("timeout"))?.call_method1("astype", ("bool",))?,
    )?;
    out.set_item("duration", to_numpy(py, &col(&|e| e.duration))?)?;
    out.set_item("layout", PyStateLayout(layout))?;
    Ok(out)
}

/// Reads an experience log the command line reads (CSV with the documented header, or RON
/// holding a list of experiences) into a dict of arrays: `z`, `a`, `r`, `z_next`, `done`,
/// `timeout`, `duration` and `layout`, the arguments of `FunnelModel.fit`.
#[pyfunction]
pub fn load_experiences(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyDict>> {
    to_arrays(py, &read(&path)?)
}
