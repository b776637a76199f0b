//! Parameter sweeps: `--set PATH=V1,V2,...` over the trainer's, the model's and the skills'
//! parameters, crossed with the protocol's grid (docs/RESULTS.md, the contact-mode study).
//!
//! A path names one field: `reuse_radius` or `evaluation_episodes` (trainer), `funnel.eps_s`
//! (the model, `recovery::TrainerParams::funnel`), `skill.speed_cm_s` (the simulator's skill
//! execution, on top of the task file's `skill`). A value is written as in a RON config file:
//! `3`, `0.5`, `true`, `BatchAverage`, `None`, `Some(0.5)`. Every path and value is checked
//! against the real parameter types before anything runs.

use std::fmt::Write;

use recovery::TrainerParams;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use sim_mujoco::SkillParams;

/// One swept parameter and the values it takes, in order.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SweepParam {
    /// Its path, e.g. `funnel.mode_distance_weight`.
    pub path: String,
    /// Its values, as written on the command line.
    pub values: Vec<String>,
}

/// One setting of a sweep: a value for every swept parameter, in the sweep's order.
pub type Setting = Vec<(String, String)>;

/// What is wrong with a `--set`.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum SweepError {
    /// Not of the form `PATH=V1,V2,...`.
    #[error("--set {arg}: expected PATH=V1,V2,... (e.g. funnel.eps_s=1,2)")]
    Syntax {
        /// The argument.
        arg: String,
    },
    /// The same path given twice.
    #[error("--set {path}: given twice; list all its values in one --set")]
    Repeated {
        /// The path.
        path: String,
    },
    /// The path names no field.
    #[error("--set {path}: no field `{field}` in {within}; its fields: {fields}")]
    UnknownPath {
        /// The path.
        path: String,
        /// The first part that is not a field.
        field: String,
        /// Where it was looked for.
        within: String,
        /// The fields there.
        fields: String,
    },
    /// The path names a field that moved out of `funnel` (see [`current_path`]).
    #[error(
        "--set {path}: `{field}` is no longer a funnel parameter; it is at the top level of \
         the trainer parameters now: use --set {field}=..."
    )]
    Moved {
        /// The path.
        path: String,
        /// The field, where it is now.
        field: &'static str,
    },
    /// The path names a field that the grid itself sets.
    #[error("--set {path}: {why}")]
    Reserved {
        /// The path.
        path: String,
        /// Why it cannot be swept.
        why: &'static str,
    },
    /// The path names a whole group of fields.
    #[error("--set {path}: is a group of fields ({fields}); sweep one of them")]
    NotAField {
        /// The path.
        path: String,
        /// Its fields.
        fields: String,
    },
    /// A value does not fit the field.
    #[error("--set {path}={value}: {reason}")]
    BadValue {
        /// The path.
        path: String,
        /// The value.
        value: String,
        /// Why.
        reason: String,
    },
}

/// Parses one `--set PATH=V1,V2,...` (values split at commas outside parentheses).
pub fn parse_set(arg: &str) -> Result<SweepParam, SweepError> {
    let syntax = || SweepError::Syntax { arg: arg.into() };
    let (path, values) = arg.split_once('=').ok_or_else(syntax)?;
    let path = path.trim();
    let values = split_values(values);
    if path.is_empty() || values.is_empty() || values.iter().any(String::is_empty) {
        return Err(syntax());
    }
    Ok(SweepParam {
        path: path.into(),
        values,
    })
}

fn split_values(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth) = (Vec::new(), String::new(), 0i32);
    for ch in s.chars() {
        match ch {
            '(' => depth += 1,
            ')' => depth -= 1,
            ',' if depth == 0 => {
                out.push(cur.trim().to_string());
                cur.clear();
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    out.push(cur.trim().to_string());
    out
}

/// Checks a whole sweep against the parameters it will modify: no path twice, every path a
/// field, every value valid for it (each applied alone to `base` and `skill`, then checked
/// by `TrainerParams::check` and sim-mujoco's `SimParams::check`).
pub fn validate(
    sweep: &[SweepParam],
    base: &TrainerParams,
    skill: &SkillParams,
) -> Result<(), SweepError> {
    for (i, p) in sweep.iter().enumerate() {
        if sweep[..i].iter().any(|q| q.path == p.path) {
            return Err(SweepError::Repeated {
                path: p.path.clone(),
            });
        }
        for v in &p.values {
            let (mut t, mut s) = (base.clone(), skill.clone());
            apply(&mut t, &mut s, &p.path, v)?;
            if let Err(e) = t.check() {
                return Err(bad_value(&p.path, v, crate::error_chain(&e)));
            }
            let sim = sim_mujoco::SimParams {
                skill: s,
                ..sim_mujoco::SimParams::default()
            };
            if let Err(e) = sim.check() {
                return Err(bad_value(&p.path, v, crate::error_chain(&e)));
            }
        }
    }
    Ok(())
}

/// Number of settings of a sweep: the product of its value counts (1 when nothing is swept).
pub fn setting_count(sweep: &[SweepParam]) -> usize {
    sweep.iter().map(|p| p.values.len()).product()
}

/// Setting `index` of a sweep, the last parameter varying fastest.
pub fn setting(sweep: &[SweepParam], index: usize) -> Setting {
    let mut rest = index;
    let mut out: Setting = sweep
        .iter()
        .rev()
        .map(|p| {
            let v = &p.values[rest % p.values.len()];
            rest /= p.values.len();
            (p.path.clone(), v.clone())
        })
        .collect();
    out.reverse();
    out
}

/// Every setting of a sweep, in index order; one empty setting when nothing is swept.
pub fn settings(sweep: &[SweepParam]) -> Vec<Setting> {
    (0..setting_count(sweep))
        .map(|i| setting(sweep, i))
        .collect()
}

/// The path of a swept field today: `funnel.p_gen` and `funnel.successor_threshold` (where
/// older builds kept them) are `p_gen` and `successor_threshold`; any other path is itself.
pub fn current_path(path: &str) -> &str {
    moved_field(path).unwrap_or(path)
}

/// The field a `funnel.FIELD` path names if it moved out of `funnel`.
fn moved_field(path: &str) -> Option<&'static str> {
    let field = path.strip_prefix("funnel.")?;
    recovery::MOVED_FROM_FUNNEL
        .iter()
        .map(|k| k.name)
        .find(|m| *m == field)
}

/// Sets `path` to `value` in the trainer's parameters or, for `skill.*`, in `skill`.
pub fn apply(
    trainer: &mut TrainerParams,
    skill: &mut SkillParams,
    path: &str,
    value: &str,
) -> Result<(), SweepError> {
    let reserved = |why| {
        Err(SweepError::Reserved {
            path: path.into(),
            why,
        })
    };
    match path {
        "seed" => return reserved("the grid sets it (run k has --seed + k)"),
        "training_episodes" => return reserved("the grid sets it; use --training"),
        "funnel.use_contact_modes" => {
            return reserved("the grid's conditions set it; use --both-conditions");
        }
        "skill.noise_sigma_cm" => return reserved("the task's action noise is not swept here"),
        _ => {}
    }
    if let Some(field) = moved_field(path) {
        return Err(SweepError::Moved {
            path: path.into(),
            field,
        });
    }
    if let Some(rest) = path.strip_prefix("skill.") {
        *skill = set_field(skill, path, rest, "the skill parameters", value)?;
    } else {
        *trainer = set_field(trainer, path, path, "the trainer parameters", value)?;
    }
    Ok(())
}

fn bad_value(path: &str, value: &str, reason: String) -> SweepError {
    SweepError::BadValue {
        path: path.into(),
        value: value.into(),
        reason,
    }
}

fn field_names(v: &Value) -> String {
    match v {
        Value::Object(m) => m.keys().cloned().collect::<Vec<_>>().join(", "),
        _ => String::new(),
    }
}

/// `params` with the field at `rel` (dot-separated, inside `params`) set to `value`.
fn set_field<T: Serialize + serde::de::DeserializeOwned>(
    params: &T,
    path: &str,
    rel: &str,
    root: &str,
    value: &str,
) -> Result<T, SweepError> {
    let mut tree =
        serde_json::to_value(params).map_err(|e| bad_value(path, value, e.to_string()))?;
    let mut slot = &mut tree;
    let mut within = root.to_string();
    for part in rel.split('.') {
        let fields = field_names(slot);
        let next = match slot {
            Value::Object(m) => m.get_mut(part),
            _ => None,
        };
        slot = next.ok_or_else(|| SweepError::UnknownPath {
            path: path.into(),
            field: part.into(),
            within: within.clone(),
            fields,
        })?;
        within = format!("`{part}`");
    }
    if let Value::Object(_) = slot {
        return Err(SweepError::NotAField {
            path: path.into(),
            fields: field_names(slot),
        });
    }
    *slot = typed_value(slot, value).map_err(|r| bad_value(path, value, r))?;
    serde_json::from_value(tree).map_err(|e| bad_value(path, value, e.to_string()))
}

/// `text` as a JSON value of the kind `current` has (numbers stay numbers, unit enum
/// variants are names, `None` / `Some(x)` / `x` for options).
fn typed_value(current: &Value, text: &str) -> Result<Value, String> {
    let text = text.trim();
    if text == "None" {
        return Ok(Value::Null);
    }
    let inner = text
        .strip_prefix("Some(")
        .and_then(|t| t.strip_suffix(')'))
        .map(str::trim);
    let t = inner.unwrap_or(text);
    match current {
        Value::Bool(_) => t
            .parse::<bool>()
            .map(Value::Bool)
            .map_err(|_| "expected true or false".into()),
        Value::String(_) => Ok(Value::String(t.into())),
        Value::Number(n) if n.is_u64() => t
            .parse::<u64>()
            .map(Value::from)
            .map_err(|_| "expected a whole number >= 0".into()),
        Value::Number(_) | Value::Null => {
            let x: f64 = t.parse().map_err(|_| "expected a number".to_string())?;
            serde_json::Number::from_f64(x)
                .map(Value::Number)
                .ok_or_else(|| "expected a finite number".into())
        }
        _ => Err("this field cannot be swept".into()),
    }
}

/// Final success per run, keyed by (task, setting index, condition), from `summary.csv` rows.
pub type Finals =
    std::collections::BTreeMap<(String, usize, String), std::collections::BTreeMap<usize, f64>>;

/// The final checkpoint's success of every run in a sweep's `summary.csv`, by (task, setting,
/// condition); the setting index is the position of the row's values in `settings`.
pub fn finals(settings: &[Setting], text: &str) -> Result<Finals, String> {
    let (rows, params) = crate::report::parse_summary_with_params(text)?;
    let want: Vec<&String> = settings
        .first()
        .map(|s| s.iter().map(|(p, _)| p).collect())
        .unwrap_or_default();
    if params.iter().collect::<Vec<_>>() != want {
        return Err(format!(
            "summary.csv: parameter columns {params:?}, the experiment sweeps {want:?}"
        ));
    }
    // Per key, the highest checkpoint seen so far and its runs' success.
    let mut last: std::collections::BTreeMap<_, (usize, std::collections::BTreeMap<usize, f64>)> =
        Default::default();
    for r in rows.iter().filter(|r| r.policy == "mdp_recovery") {
        let setting = settings
            .iter()
            .position(|s| s.iter().map(|(_, v)| v).eq(r.setting.iter()))
            .ok_or_else(|| {
                format!(
                    "summary.csv: a row with setting {:?} not in the sweep",
                    r.setting
                )
            })?;
        let (checkpoint, runs) = last
            .entry((r.task.clone(), setting, r.condition.clone()))
            .or_default();
        if r.checkpoint > *checkpoint {
            *checkpoint = r.checkpoint;
            runs.clear();
        }
        if r.checkpoint == *checkpoint {
            runs.insert(r.run, r.success_rate);
        }
    }
    Ok(last.into_iter().map(|(k, (_, runs))| (k, runs)).collect())
}

/// Mean and standard error of `a - b` over the runs both have, and their number.
pub fn paired(
    a: &std::collections::BTreeMap<usize, f64>,
    b: &std::collections::BTreeMap<usize, f64>,
) -> (f64, f64, usize) {
    let d: Vec<f64> = a
        .iter()
        .filter_map(|(run, x)| b.get(run).map(|y| x - y))
        .collect();
    let (m, sd) = crate::report::mean_sd(&d);
    (m, sd / (d.len() as f64).sqrt().max(1.0), d.len())
}

/// The setting whose values leave the experiment's parameters (and sim-mujoco's default
/// skill parameters) unchanged, if the sweep has one.
pub fn default_setting(exp: &crate::protocol::Experiment) -> Option<usize> {
    let base_skill = SkillParams::default();
    exp.settings().iter().position(|s| {
        let (mut t, mut k) = (exp.params.clone(), base_skill.clone());
        s.iter().all(|(p, v)| apply(&mut t, &mut k, p, v).is_ok())
            && t == exp.params
            && k == base_skill
    })
}

/// A short label of a setting: `path=value, ...` with the paths' last parts.
pub fn label(setting: &Setting) -> String {
    setting
        .iter()
        .map(|(p, v)| format!("{}={v}", p.rsplit('.').next().unwrap_or(p)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `DIR/report.md` of a sweep: per task and setting, the final success of each condition
/// (mean ± standard error over runs, %), the paired contact-mode effect, and the paired
/// difference of each setting from the default one.
pub fn report(exp: &crate::protocol::Experiment, summary: &str) -> Result<String, String> {
    let settings = exp.settings();
    let finals = finals(&settings, summary)?;
    let default = default_setting(exp);
    let mut s = report_intro(exp, &settings, default);
    let conds: Vec<&str> = exp.conditions.iter().map(|c| c.name()).collect();
    for task in &exp.tasks {
        let _ = writeln!(s, "## {task}\n");
        let _ = writeln!(s, "{}", table_head(&conds));
        for (i, set) in settings.iter().enumerate() {
            let _ = writeln!(
                s,
                "{}",
                setting_row(&finals, task, (i, set), &conds, default)
            );
        }
        s.push('\n');
    }
    Ok(s)
}

/// The title and the paragraph of a sweep's report.
fn report_intro(
    exp: &crate::protocol::Experiment,
    settings: &[Setting],
    default: Option<usize>,
) -> String {
    let mut s = String::from("# Sweep: final success and paired differences\n\n");
    let _ = writeln!(
        s,
        "Robot {}, {} runs per cell (seeds {}-{}, the same in every setting and condition), \
         the last checkpoint of each run. Success in %, mean ± standard error over runs; \
         differences are paired by run. Default setting: {}.\n",
        exp.robot.name(),
        exp.runs,
        exp.seed,
        exp.seed + exp.runs.saturating_sub(1) as u64,
        default.map_or("none of them".into(), |d| format!(
            "set{d} ({})",
            label(&settings[d])
        ))
    );
    s
}

/// The header of a task's table (with its separator line) for the conditions `conds`.
fn table_head(conds: &[&str]) -> String {
    let mut head = String::from("| setting |");
    for c in conds {
        let _ = write!(head, " {c} |");
    }
    if conds.len() == 2 {
        head.push_str(" contact-mode effect (points) |");
    }
    for c in conds {
        let _ = write!(head, " {c} − default (points) |");
    }
    format!(
        "{head}\n|{}",
        "---|".repeat(1 + 2 * conds.len() + usize::from(conds.len() == 2))
    )
}

/// The row of setting `i` (`set`) in `task`'s table: each condition's final success, the
/// contact-mode effect (with two conditions) and each condition's difference from the
/// `default` setting.
fn setting_row(
    finals: &Finals,
    task: &str,
    (i, set): (usize, &Setting),
    conds: &[&str],
    default: Option<usize>,
) -> String {
    let pct = |m: f64, se: f64| format!("{:+.1} ± {:.1}", 100.0 * m, 100.0 * se);
    let get = |i: usize, c: &str| finals.get(&(task.to_string(), i, c.to_string()));
    let mut row = format!("| set{i}: {} |", label(set));
    for c in conds {
        let cell = get(i, c).map_or("-".into(), |f| {
            let v: Vec<f64> = f.values().copied().collect();
            let (m, sd) = crate::report::mean_sd(&v);
            format!(
                "{:.1} ± {:.1} (n {})",
                100.0 * m,
                100.0 * sd / (v.len() as f64).sqrt(),
                v.len()
            )
        });
        let _ = write!(row, " {cell} |");
    }
    if conds.len() == 2 {
        let e = match (get(i, conds[0]), get(i, conds[1])) {
            (Some(a), Some(b)) => {
                let (m, se, n) = paired(a, b);
                format!("{} (n {n})", pct(m, se))
            }
            _ => "-".into(),
        };
        let _ = write!(row, " {e} |");
    }
    for c in conds {
        let d = match (default, get(i, c)) {
            (Some(d), Some(a)) if d != i => get(d, c).map_or("-".into(), |b| {
                let (m, se, n) = paired(a, b);
                format!("{} (n {n})", pct(m, se))
            }),
            _ => "-".into(),
        };
        let _ = write!(row, " {d} |");
    }
    row
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(arg: &str) -> Result<SweepParam, SweepError> {
        let p = parse_set(arg)?;
        validate(
            std::slice::from_ref(&p),
            &TrainerParams::default(),
            &SkillParams::default(),
        )?;
        Ok(p)
    }

    #[test]
    fn parses_paths_and_values() {
        let p = one("funnel.mode_distance_weight=1,3,10").unwrap();
        assert_eq!(p.values, ["1", "3", "10"]);
        assert_eq!(
            one("reuse_radius=None,Some(0.5),0.7").unwrap().values.len(),
            3
        );
        assert!(one("funnel.q_update=PerSample,TargetAverage").is_ok());
        assert!(one("skill.speed_cm_s=5,10").is_ok());
        assert!(one("evaluation_episodes=30").is_ok());
        let mut t = TrainerParams::default();
        let mut s = SkillParams::default();
        apply(&mut t, &mut s, "funnel.eps_s", "1.5").unwrap();
        apply(&mut t, &mut s, "reuse_radius", "None").unwrap();
        apply(&mut t, &mut s, "skill.press_when_settled_blocked", "false").unwrap();
        assert_eq!((t.funnel.eps_s, t.reuse_radius), (1.5, None));
        assert!(!s.press_when_settled_blocked);
    }

    #[test]
    fn bad_sets_name_the_problem() {
        let err = |arg: &str| one(arg).unwrap_err().to_string();
        assert!(err("funnel.eps_s").contains("expected PATH=V1"));
        assert!(err("funnel.eps_s=1,,2").contains("expected PATH=V1"));
        let e = err("funnel.eps=1");
        assert!(e.contains("no field `eps`") && e.contains("eps_s"), "{e}");
        assert!(err("nope.x=1").contains("no field `nope`"));
        assert!(err("funnel=1").contains("group of fields"));
        assert!(err("funnel.eps_s=abc").contains("expected a number"));
        assert!(
            err("funnel.eps_s=-1").contains("eps_s"),
            "checked by FunnelParams"
        );
        assert!(
            err("skill.speed_cm_s=-1").contains("speed_cm_s"),
            "checked by SimParams"
        );
        assert!(err("funnel.min_samples=2.5").contains("whole number"));
        assert!(err("funnel.q_update=Fast").contains("unknown variant"));
        assert!(err("funnel.novelty=yes").contains("true or false"));
        assert!(err("seed=1,2").contains("the grid sets it"));
        assert!(err("funnel.use_contact_modes=false").contains("--both-conditions"));
        for field in recovery::MOVED_FROM_FUNNEL.iter().map(|k| k.name) {
            let e = err(&format!("funnel.{field}=0.5"));
            assert!(e.contains(&format!("use --set {field}=...")), "{e}");
            assert!(one(&format!("{field}=0.5")).is_ok());
            assert_eq!(current_path(&format!("funnel.{field}")), field);
        }
        assert_eq!(current_path("funnel.eps_s"), "funnel.eps_s");
        let twice = [
            parse_set("funnel.eps_s=1").unwrap(),
            parse_set("funnel.eps_s=2").unwrap(),
        ];
        let e = validate(&twice, &TrainerParams::default(), &SkillParams::default());
        assert!(matches!(e, Err(SweepError::Repeated { .. })));
    }

    #[test]
    fn settings_cross_every_value() {
        let sweep = [parse_set("a=1,2").unwrap(), parse_set("b=x,y,z").unwrap()];
        let s = settings(&sweep);
        assert_eq!(s.len(), 6);
        assert_eq!(
            s[0],
            vec![("a".into(), "1".into()), ("b".into(), "x".into())]
        );
        assert_eq!(
            s[5],
            vec![("a".into(), "2".into()), ("b".into(), "z".into())]
        );
        assert_eq!(settings(&[]), vec![Vec::new()]);
    }
}
