//! Experience logs on disk: CSV with a documented header, or RON (`Vec<Experience>`).
//!
//! CSV format (one experience per line; blank lines and lines starting with `#` ignored):
//!
//! ```text
//! skill,reward,duration,terminal,z.pose.0,z.pose.1,z.mode.0,z.mode.1,z_next.pose.0,z_next.pose.1,z_next.mode.0,z_next.mode.1
//! 0,-12.3,2.1,,0.0,0.0,1.0,1.0,10.2,0.1,1.0,0.98
//! 1,-8.0,1.9,goal,10.2,0.1,1.0,0.98,20.0,0.0,1.0,1.0
//! ```
//!
//! - `skill`: non-negative integer id; `reward`; `duration` in seconds; `terminal`: empty,
//!   `goal` or `timeout`.
//! - State columns `z.PART.K` and `z_next.PART.K` with PART in `pose`, `object`, `mode` and
//!   K = 0, 1, ... without gaps; each PART has the same width in `z` and `z_next`, at most
//!   [`MAX_PART_WIDTH`] entries (far beyond what the clustering can use: every region holds
//!   a full covariance of the state's size). Any column order. Positions in cm in the task
//!   frame, modes dimensionless.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use funnel_core::{AugmentedState, Experience, SkillId, Terminal, validate_experiences};

/// The most entries a state part (`pose`, `object`, `mode`) may have in a CSV log.
pub const MAX_PART_WIDTH: usize = 256;

/// What can go wrong reading or writing a log or model file.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be read or written.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The CSV header is malformed.
    #[error("{path}: header: {message}")]
    Header {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A CSV cell is malformed.
    #[error("{path}:{line}: column {column} (`{name}`): {message}")]
    Cell {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// Column name from the header.
        name: String,
        /// What is wrong.
        message: String,
    },
    /// A RON log failed to parse.
    #[error("{path}:{line}:{col}: {message}")]
    Ron {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        col: usize,
        /// The parser's message.
        message: String,
    },
    /// The experiences parsed but are not usable (NaN, inconsistent dimensions, empty).
    #[error("{path}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The cause, naming the experience index.
        #[source]
        source: funnel_core::FunnelError,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
enum Col {
    Skill,
    Reward,
    Duration,
    Terminal,
    State { next: bool, part: u8, k: usize },
}

fn parse_header(path: &Path, header: &str) -> Result<(Vec<Col>, [usize; 3]), LogError> {
    let err = |message: String| LogError::Header {
        path: path.to_path_buf(),
        message,
    };
    let mut cols = Vec::new();
    let mut seen = HashMap::new();
    let mut width = [[0usize; 3]; 2];
    for (i, name) in header.split(',').map(str::trim).enumerate() {
        let col = parse_column(name, &mut width)
            .map_err(|m| err(format!("column {} `{name}`{m}", i + 1)))?;
        if seen.insert(col, i).is_some() {
            return Err(err(format!("column {} `{name}` appears twice", i + 1)));
        }
        cols.push(col);
    }
    check_columns(&seen, &width).map_err(err)?;
    Ok((cols, width[0]))
}

/// One header cell as a column, widening `width` (per `z`/`z_next` and part) for a state
/// column; on error the message's tail after the column's number and name.
fn parse_column(name: &str, width: &mut [[usize; 3]; 2]) -> Result<Col, String> {
    match name {
        "skill" => return Ok(Col::Skill),
        "reward" => return Ok(Col::Reward),
        "duration" => return Ok(Col::Duration),
        "terminal" => return Ok(Col::Terminal),
        _ => {}
    }
    let mut it = name.split('.');
    let (Some(which), Some(part), Some(k), None) = (it.next(), it.next(), it.next(), it.next())
    else {
        return Err(" is not a known column".into());
    };
    let next = match which {
        "z" => false,
        "z_next" => true,
        _ => return Err(": expected `z.` or `z_next.`".into()),
    };
    let part = match part {
        "pose" => 0,
        "object" => 1,
        "mode" => 2,
        _ => return Err(": part must be pose, object or mode".into()),
    };
    let k: usize = k
        .parse()
        .map_err(|_| ": index is not a number".to_string())?;
    if k >= MAX_PART_WIDTH {
        return Err(format!(
            ": index {k} is beyond the limit of {MAX_PART_WIDTH} entries per state part"
        ));
    }
    let w = &mut width[next as usize][part as usize];
    *w = (*w).max(k + 1);
    Ok(Col::State { next, part, k })
}

/// Every required column is there, and every state part has columns `0..width` in both `z`
/// and `z_next`, at least one of `z.pose`.
fn check_columns(seen: &HashMap<Col, usize>, width: &[[usize; 3]; 2]) -> Result<(), String> {
    for c in [Col::Skill, Col::Reward, Col::Duration, Col::Terminal] {
        if !seen.contains_key(&c) {
            return Err(format!("missing column `{c:?}`").to_lowercase());
        }
    }
    let names = ["pose", "object", "mode"];
    for part in 0..3 {
        if width[0][part] != width[1][part] {
            return Err(format!(
                "z.{0} has {1} columns but z_next.{0} has {2}",
                names[part], width[0][part], width[1][part]
            ));
        }
        for next in [false, true] {
            for k in 0..width[next as usize][part] {
                let part = part as u8;
                if !seen.contains_key(&Col::State { next, part, k }) {
                    let w = if next { "z_next" } else { "z" };
                    return Err(format!("missing column `{w}.{}.{k}`", names[part as usize]));
                }
            }
        }
    }
    if width[0][0] == 0 {
        return Err("no `z.pose.K` columns".into());
    }
    Ok(())
}

/// Parses CSV text (see the module docs); `path` is used in error messages.
pub fn parse_csv(path: &Path, text: &str) -> Result<Vec<Experience>, LogError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let Some((_, header)) = lines.next() else {
        return Err(LogError::Header {
            path: path.to_path_buf(),
            message: "file is empty".into(),
        });
    };
    // A byte-order mark (spreadsheets write one) is not part of the first column's name.
    let header = header.strip_prefix('\u{feff}').unwrap_or(header);
    let (cols, width) = parse_header(path, header)?;
    let header_names: Vec<&str> = header.split(',').map(str::trim).collect();
    let mut out = Vec::new();
    for (ln, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let cell_err = |column: usize, message: String| LogError::Cell {
            path: path.to_path_buf(),
            line: ln + 1,
            column: column + 1,
            name: header_names.get(column).unwrap_or(&"").to_string(),
            message,
        };
        if cells.len() != cols.len() {
            return Err(cell_err(
                cells.len().min(cols.len()),
                format!("{} cells, header has {}", cells.len(), cols.len()),
            ));
        }
        let row = parse_row(&cols, &cells, width).map_err(|(i, m)| cell_err(i, m))?;
        out.push(row);
    }
    validate_experiences(&out, None).map_err(|source| LogError::Invalid {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(out)
}

/// One data row as an experience; on error the cell's index and the message.
fn parse_row(
    cols: &[Col],
    cells: &[&str],
    width: [usize; 3],
) -> Result<Experience, (usize, String)> {
    let mut z = AugmentedState::new(
        vec![0.0; width[0]],
        vec![0.0; width[1]],
        vec![0.0; width[2]],
    );
    let mut zn = z.clone();
    let (mut skill, mut reward, mut duration, mut terminal) = (0u32, 0.0, 0.0, None);
    for (i, (col, &cell)) in cols.iter().zip(cells).enumerate() {
        let at = |m: String| (i, m);
        match *col {
            Col::Skill => {
                skill = cell
                    .parse()
                    .map_err(|_| at(format!("`{cell}` is not a skill id (0, 1, ...)")))?
            }
            Col::Reward => reward = parse_number(cell).map_err(at)?,
            Col::Duration => duration = parse_number(cell).map_err(at)?,
            Col::Terminal => terminal = parse_terminal(cell).map_err(at)?,
            Col::State { next, part, k } => {
                let s = if next { &mut zn } else { &mut z };
                let v = parse_number(cell).map_err(at)?;
                match part {
                    0 => s.pose[k] = v,
                    1 => s.object[k] = v,
                    _ => s.mode[k] = v,
                }
            }
        }
    }
    Ok(Experience {
        z,
        skill: SkillId(skill),
        reward,
        z_next: zn,
        duration,
        terminal,
    })
}

/// A finite number.
fn parse_number(cell: &str) -> Result<f64, String> {
    let v: f64 = cell
        .parse()
        .map_err(|_| format!("`{cell}` is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("`{cell}` is not finite"))
    }
}

/// An empty cell (the episode goes on), `goal` or `timeout`.
fn parse_terminal(cell: &str) -> Result<Option<Terminal>, String> {
    match cell {
        "" => Ok(None),
        "goal" => Ok(Some(Terminal::Goal)),
        "timeout" => Ok(Some(Terminal::Timeout)),
        _ => Err(format!("`{cell}`: expected empty, `goal` or `timeout`")),
    }
}

/// Writes experiences as CSV text in the format [`parse_csv`] reads.
pub fn to_csv(experiences: &[Experience]) -> String {
    let Some(first) = experiences.first() else {
        return "skill,reward,duration,terminal,z.pose.0,z_next.pose.0\n".into();
    };
    let l = first.z.layout();
    let mut cols = vec![
        "skill".to_string(),
        "reward".into(),
        "duration".into(),
        "terminal".into(),
    ];
    for w in ["z", "z_next"] {
        for (part, n) in [("pose", l.pose), ("object", l.object), ("mode", l.mode)] {
            cols.extend((0..n).map(|k| format!("{w}.{part}.{k}")));
        }
    }
    let mut s = cols.join(",");
    s.push('\n');
    for e in experiences {
        let t = match e.terminal {
            None => "",
            Some(Terminal::Goal) => "goal",
            Some(Terminal::Timeout) => "timeout",
        };
        let mut row = vec![
            e.skill.0.to_string(),
            e.reward.to_string(),
            e.duration.to_string(),
            t.to_string(),
        ];
        for z in [&e.z, &e.z_next] {
            row.extend(
                z.pose
                    .iter()
                    .chain(&z.object)
                    .chain(&z.mode)
                    .map(|v| v.to_string()),
            );
        }
        s.push_str(&row.join(","));
        s.push('\n');
    }
    s
}

/// Reads an experience log: RON if the file name ends in `.ron`, CSV otherwise.
pub fn read_experiences(path: &Path) -> Result<Vec<Experience>, LogError> {
    let text = std::fs::read_to_string(path).map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if path.extension().is_some_and(|e| e == "ron") {
        let v: Vec<Experience> = ron::from_str(&text).map_err(|e| LogError::Ron {
            path: path.to_path_buf(),
            line: e.span.start.line,
            col: e.span.start.col,
            message: e.code.to_string(),
        })?;
        validate_experiences(&v, None).map_err(|source| LogError::Invalid {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(v)
    } else {
        parse_csv(path, &text)
    }
}

/// Writes `contents` to `path` atomically: a temporary file in the same folder, flushed to
/// disk, then renamed over the target. A crash leaves either the old file or the new one.
/// Writers in several processes (on several machines sharing the folder, even with equal
/// process ids) or threads may replace the same file at once: each writes its own temporary
/// file, and the file holds one writer's whole contents.
pub fn write_atomic(path: &Path, contents: &str) -> Result<(), LogError> {
    let tmp = write_temp(path, contents)?;
    let result = std::fs::rename(&tmp, path);
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Creates `path` with `contents` unless it exists, atomically: readers see no file or the
/// whole file, and of several writers at once exactly one creates it. Returns whether this
/// call created it (`false`: the file was there, and is unchanged). On a filesystem without
/// hard links it falls back to a rename, where writers at the same instant may both create it.
pub fn write_new(path: &Path, contents: &str) -> Result<bool, LogError> {
    let tmp = write_temp(path, contents)?;
    // A hard link fails if the target exists, so it creates the file at most once.
    let result = match std::fs::hard_link(&tmp, path) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        Err(_) if !path.exists() => std::fs::rename(&tmp, path).map(|()| true),
        Err(e) => Err(e),
    };
    let _ = std::fs::remove_file(&tmp);
    result.map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `contents` to a new temporary file beside `path`, flushed to disk, and returns its
/// name: `.NAME.PID-K.tmp`, created exclusively (a name another writer holds is skipped).
fn write_temp(path: &Path, contents: &str) -> Result<PathBuf, LogError> {
    use std::io::Write;
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let io = |source| LogError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let (tmp, mut file) = loop {
        let k = NEXT.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".{name}.{}-{k}.tmp", std::process::id()));
        match std::fs::File::create_new(&tmp) {
            Ok(f) => break (tmp, f),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io(e)),
        }
    };
    let written = file
        .write_all(contents.as_bytes())
        .and_then(|()| file.sync_all());
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(e));
    }
    Ok(tmp)
}
