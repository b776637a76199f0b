//! The walls of a task's MJCF, drawn in Fig. 3.

use std::path::Path;

use super::FigureError;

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
