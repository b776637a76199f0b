//! `DIR/report.md`: our success rates beside the paper's, from `summary.csv`.

use std::collections::BTreeMap;

/// The paper's figures (Sec. V-B): demonstration and with recovery skills, per task.
pub const PAPER: [(&str, f64, f64); 3] = [
    ("maze", 70.0, 96.1),
    ("keyhole", 62.0, 94.6),
    ("drawer", 78.0, 95.1),
];

/// One parsed row of `summary.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Task.
    pub task: String,
    /// Robot.
    pub robot: String,
    /// Condition.
    pub condition: String,
    /// `demo`, `demo_retry`, `expert`, `mdp`, `mdp_recovery` or `validation`.
    pub policy: String,
    /// Training episodes done.
    pub checkpoint: usize,
    /// Run index.
    pub run: usize,
    /// Evaluation episodes.
    pub episodes: usize,
    /// Success rate.
    pub success_rate: f64,
    /// The swept parameters' values, in the order of the header's extra columns (empty for a
    /// plain run).
    pub setting: Vec<String>,
    /// What the robot executed to get there; `None` in a summary written before it was
    /// counted.
    pub cost: Option<RowCost>,
}

/// The robot-cost columns of a row ([`recovery::RobotCost`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowCost {
    /// Exploration, training and validation episodes.
    pub episodes: [usize; 3],
    /// Probes.
    pub probes: usize,
    /// Robot time, hours.
    pub robot_time_h: f64,
}

impl RowCost {
    /// Episodes in all.
    pub fn total(&self) -> usize {
        self.episodes.iter().sum()
    }
}

/// Parses `summary.csv` text (the header of [`crate::protocol::SUMMARY_HEADER`], plus a
/// sweep's parameter columns).
pub fn parse_summary(text: &str) -> Result<Vec<Row>, String> {
    Ok(parse_summary_with_params(text)?.0)
}

/// [`parse_summary`], also returning the names of the swept parameters' columns.
pub fn parse_summary_with_params(text: &str) -> Result<(Vec<Row>, Vec<String>), String> {
    use crate::protocol::{SUMMARY_HEADER, SUMMARY_HEADER_V0};
    let mut lines = text.lines();
    let (params, fixed): (Vec<String>, usize) = match lines.next() {
        Some(h) if h.starts_with(SUMMARY_HEADER) => (extra_columns(&h[SUMMARY_HEADER.len()..]), 15),
        Some(h) if h.starts_with(SUMMARY_HEADER_V0) => {
            (extra_columns(&h[SUMMARY_HEADER_V0.len()..]), 10)
        }
        other => return Err(format!("summary.csv: unexpected header {other:?}")),
    };
    if params.iter().any(String::is_empty) {
        return Err("summary.csv: an empty parameter column in the header".into());
    }
    let n = fixed + params.len();
    let rows = lines
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let f: Vec<&str> = l.split(',').collect();
            let bad = |what: &str| format!("summary.csv:{}: {what}", i + 2);
            if f.len() != n {
                return Err(bad(&format!("expected {n} fields")));
            }
            Ok(Row {
                task: f[0].into(),
                robot: f[1].into(),
                condition: f[2].into(),
                policy: f[3].into(),
                checkpoint: f[4].parse().map_err(|_| bad("checkpoint"))?,
                run: f[5].parse().map_err(|_| bad("run"))?,
                episodes: f[6].parse().map_err(|_| bad("episodes"))?,
                success_rate: f[8].parse().map_err(|_| bad("success_rate"))?,
                setting: f[fixed..].iter().map(|v| v.to_string()).collect(),
                cost: (fixed == 15)
                    .then(|| parse_cost(&f[10..15], &bad))
                    .transpose()?,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((rows, params))
}

/// The sweep's parameter columns after the fixed header (`,a,b` gives `a`, `b`).
fn extra_columns(rest: &str) -> Vec<String> {
    rest.split(',').skip(1).map(String::from).collect()
}

/// The robot-cost columns of a row.
fn parse_cost(f: &[&str], bad: &dyn Fn(&str) -> String) -> Result<RowCost, String> {
    let count = |i: usize, name: &str| f[i].parse::<usize>().map_err(|_| bad(name));
    let robot_time_h = f[4]
        .parse::<f64>()
        .ok()
        .filter(|h| h.is_finite() && *h >= 0.0)
        .ok_or_else(|| bad("robot_time_h"))?;
    Ok(RowCost {
        episodes: [
            count(0, "exploration")?,
            count(1, "training")?,
            count(2, "validation")?,
        ],
        probes: count(3, "probes")?,
        robot_time_h,
    })
}

/// Mean and sample standard deviation (0 for fewer than two values).
pub fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n.max(1.0);
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

/// What the command that wrote a report cost: wall time, and the CPU time of the process
/// (all threads, user and system).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CommandTime {
    /// Wall time, s.
    pub wall_s: f64,
    /// CPU time, s.
    pub cpu_s: f64,
    /// Worker threads.
    pub threads: usize,
}

impl CommandTime {
    /// CPU time / (wall time x threads): 1 when every worker thread was busy throughout.
    pub fn utilisation(&self) -> f64 {
        self.cpu_s / (self.wall_s * self.threads.max(1) as f64).max(1e-9)
    }
}

/// The CPU time of this process so far (every thread, user and system), s; `None` where the
/// operating system does not say.
pub fn process_cpu_s() -> Option<f64> {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage writes a whole `rusage` into the pointer it is given, which points to
    // memory of that type and size; it is read only when the call reports success.
    let usage = unsafe {
        if libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr()) != 0 {
            return None;
        }
        usage.assume_init()
    };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    Some(secs(usage.ru_utime) + secs(usage.ru_stime))
}

/// (task, robot, condition) of a group of rows.
type Key = (String, String, String);

/// The report: per task and condition, the demonstration, the initial model and the final
/// model with recovery skills (mean ± sd over runs, in %), the paper's figures beside them,
/// the paired effect of contact modes, and the mean failure rates; with `time`, what
/// the command cost.
pub fn report(rows: &[Row], time: Option<CommandTime>) -> String {
    let mut s = String::from("# Results: ours beside the paper's\n\n");
    s.push_str("Success rates in %, mean ± sd over runs; each evaluation has the number of episodes shown.\n\n");
    let expert = rows.iter().any(|r| r.policy == "expert");
    s.push_str(&format!(
        "| task | robot | condition | runs | eval episodes | demo | demo + retries |{} initial MDP | MDP + recovery (final) | paper demo | paper MDP + recovery |\n|---|---|---|---|---|---|---|{}---|---|---|---|\n",
        if expert { " expert |" } else { "" },
        if expert { "---|" } else { "" },
    ));
    let mut finals: BTreeMap<Key, BTreeMap<usize, f64>> = BTreeMap::new();
    let mut fail = (Vec::new(), Vec::new());
    let mut against = String::new();
    for (key, rs) in &group_rows(rows) {
        let g = GroupRates::of(rs);
        s.push_str(&g.table_row(key, rs, expert));
        against.push_str(&g.against_baselines(key, rs));
        if key.2 == "contact_modes" && !g.demo.is_empty() && !g.final_rates.is_empty() {
            fail.0.push(1.0 - mean_sd(&g.demo).0);
            fail.1.push(1.0 - mean_sd(&g.final_rates).0);
        }
        finals.insert(key.clone(), g.finals);
    }
    if !fail.0.is_empty() {
        s.push_str(&format!(
            "\nMean failure rate over the tasks with contact modes: demonstration {:.1} % → with recovery skills {:.1} % (paper: 30.0 % → 4.7 %).\n",
            100.0 * mean_sd(&fail.0).0,
            100.0 * mean_sd(&fail.1).0
        ));
    }
    if !against.is_empty() {
        s.push_str(BASELINES_SECTION);
        s.push_str(&against);
    }
    s.push_str(&paired_section(&finals));
    s.push_str(&executions_section(rows));
    let count = |validation: bool| -> usize {
        rows.iter()
            .filter(|r| (r.policy == "validation") == validation)
            .map(|r| r.episodes)
            .sum()
    };
    s.push_str(&format!(
        "\nEvaluation episodes in this summary: {}.\n",
        count(false)
    ));
    let validation = count(true);
    if validation > 0 {
        s.push_str(&format!(
            "Validation episodes (which decide each checkpoint's deployed model, on a stream of \
             their own): {validation}.\n"
        ));
    }
    if let Some(t) = time {
        s.push_str(&format!(
            "Wall time of the command that wrote this report: {:.0} s; CPU time {:.0} s on {} \
             worker threads, {:.0} % of wall time x threads.\n",
            t.wall_s,
            t.cpu_s,
            t.threads,
            100.0 * t.utilisation()
        ));
    }
    s
}

/// The heading of the section on the paired differences from the baselines.
const BASELINES_SECTION: &str = "\n## Against the baselines: paired difference, final checkpoint\n\nThe final model with recovery skills minus each baseline, per run, on the same evaluation episodes (environment seeds), in points; s.e. = sd / sqrt(runs). demo + retries: the demonstration, each skill run again (at most 2 more times) while the end-effector ends farther than 3 times the task's action noise from its goal.\n\n| task | robot | condition | baseline | runs | mean difference (points) | sd | standard error |\n|---|---|---|---|---|---|---|---|\n";

/// The rows by (task, robot, condition), in key order.
fn group_rows(rows: &[Row]) -> BTreeMap<Key, Vec<&Row>> {
    let mut groups: BTreeMap<Key, Vec<&Row>> = BTreeMap::new();
    for r in rows {
        groups
            .entry((r.task.clone(), r.robot.clone(), r.condition.clone()))
            .or_default()
            .push(r);
    }
    groups
}

/// The success rates of one group of rows.
struct GroupRates {
    /// The demonstration's, one per row.
    demo: Vec<f64>,
    /// The demonstration with retries' (policy `demo_retry`), one per row.
    demo_retry: Vec<f64>,
    /// The scripted expert's (policy `expert`, Meta-World), one per row.
    expert: Vec<f64>,
    /// The initial model's (policy `mdp`), one per row.
    mdp: Vec<f64>,
    /// The model with recovery skills at the group's last checkpoint, by run.
    finals: BTreeMap<usize, f64>,
    /// The values of `finals`, in run order.
    final_rates: Vec<f64>,
}

impl GroupRates {
    fn of(rs: &[&Row]) -> Self {
        let pick = |policy: &str| -> Vec<f64> {
            rs.iter()
                .filter(|r| r.policy == policy)
                .map(|r| r.success_rate)
                .collect()
        };
        let last = rs
            .iter()
            .filter(|r| r.policy == "mdp_recovery")
            .map(|r| r.checkpoint)
            .max();
        let finals: BTreeMap<usize, f64> = rs
            .iter()
            .filter(|r| r.policy == "mdp_recovery" && Some(r.checkpoint) == last)
            .map(|r| (r.run, r.success_rate))
            .collect();
        Self {
            demo: pick("demo"),
            demo_retry: pick(crate::baselines::DEMO_RETRY),
            expert: pick("expert"),
            mdp: pick("mdp"),
            final_rates: finals.values().copied().collect(),
            finals,
        }
    }

    /// The lines of the baselines' section: the final model minus each baseline, paired by
    /// run.
    fn against_baselines(&self, (task, robot, cond): &Key, rs: &[&Row]) -> String {
        let mut s = String::new();
        for (policy, name) in [
            ("demo", "demo"),
            (crate::baselines::DEMO_RETRY, "demo + retries"),
            ("expert", "expert"),
            ("mdp", "initial MDP"),
        ] {
            let diffs: Vec<f64> = rs
                .iter()
                .filter(|r| r.policy == policy)
                .filter_map(|r| {
                    self.finals
                        .get(&r.run)
                        .map(|f| 100.0 * (f - r.success_rate))
                })
                .collect();
            if diffs.is_empty() {
                continue;
            }
            let (m, sd) = mean_sd(&diffs);
            s.push_str(&format!(
                "| {task} | {robot} | {cond} | {name} | {} | {m:+.1} | {sd:.1} | {:.1} |\n",
                diffs.len(),
                sd / (diffs.len() as f64).sqrt()
            ));
        }
        s
    }

    /// The group's line of the results table, the paper's figures beside ours.
    fn table_row(&self, (task, robot, cond): &Key, rs: &[&Row], expert: bool) -> String {
        let fmt = |v: &[f64]| {
            if v.is_empty() {
                "-".to_string()
            } else {
                let (m, sd) = mean_sd(v);
                format!("{:.1} ± {:.1}", 100.0 * m, 100.0 * sd)
            }
        };
        let paper = PAPER.iter().find(|p| p.0 == task);
        let eval = rs.first().map_or(0, |r| r.episodes);
        let expert = if expert {
            format!(" {} |", fmt(&self.expert))
        } else {
            String::new()
        };
        format!(
            "| {task} | {robot} | {cond} | {} | {eval} | {} | {} |{expert} {} | {} | {} | {} |\n",
            self.demo.len(),
            fmt(&self.demo),
            fmt(&self.demo_retry),
            fmt(&self.mdp),
            fmt(&self.final_rates),
            paper.map_or("-".into(), |p| format!("{:.1}", p.1)),
            paper.map_or("-".into(), |p| if cond == "contact_modes" {
                format!("{:.1}", p.2)
            } else {
                "-".into()
            }),
        )
    }
}

/// The section on what the robot executed while it learned: per group, the mean over runs of
/// the final checkpoint's robot cost, and the first checkpoint whose mean success reached
/// 95 % with the executions it had cost. Empty for summaries without the cost columns.
fn executions_section(rows: &[Row]) -> String {
    let mut body = String::new();
    for ((task, robot, cond), rs) in &group_rows(rows) {
        let by_checkpoint = learned_costs(rs.iter().copied());
        let Some((_, last)) = by_checkpoint.last_key_value() else {
            continue;
        };
        let mean = |v: &[(f64, RowCost)], f: &dyn Fn(&(f64, RowCost)) -> f64| {
            v.iter().map(f).sum::<f64>() / v.len() as f64
        };
        let reached = by_checkpoint
            .iter()
            .find(|(_, v)| mean(v, &|x| x.0) >= 0.95)
            .map_or("-".to_string(), |(c, v)| {
                format!("{c} ({:.0})", mean(v, &|x| x.1.total() as f64))
            });
        let part = |i: usize| mean(last, &|x| x.1.episodes[i] as f64);
        body.push_str(&format!(
            "| {task} | {robot} | {cond} | {} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.2} | {:.1} | {reached} |\n",
            last.len(),
            part(0),
            part(1),
            part(2),
            mean(last, &|x| x.1.total() as f64),
            mean(last, &|x| x.1.probes as f64),
            mean(last, &|x| x.1.robot_time_h),
            100.0 * mean(last, &|x| x.0),
        ));
    }
    if body.is_empty() {
        return body;
    }
    format!("{EXECUTIONS_SECTION}{body}")
}

/// The learned policy's rows (`mdp`, `mdp_recovery`) that have the cost columns, by
/// checkpoint: each run's success rate and robot cost.
pub(crate) fn learned_costs<'a>(
    rows: impl Iterator<Item = &'a Row>,
) -> BTreeMap<usize, Vec<(f64, RowCost)>> {
    let mut by_checkpoint: BTreeMap<usize, Vec<(f64, RowCost)>> = BTreeMap::new();
    for r in rows {
        if let (Some(cost), "mdp" | "mdp_recovery") = (r.cost, r.policy.as_str()) {
            let at = by_checkpoint.entry(r.checkpoint).or_default();
            at.push((r.success_rate, cost));
        }
    }
    by_checkpoint
}

/// The heading of the section on the robot's executions.
const EXECUTIONS_SECTION: &str = "\n## What the robot executed while it learned\n\nMeans over runs at the final checkpoint: the episodes the robot ran to learn and deploy the model (exploration, training, validation; the evaluation episodes are the protocol's measurement and are not counted), the probes of the contact constraints in them, and their simulated robot time (skills and probes, resets not). Last column: the first checkpoint (training episodes) whose mean success reached 95 %, with the episodes it had cost.\n\n| task | robot | condition | runs | exploration | training | validation | episodes | probes | robot time (h) | final success (%) | 95 % reached at (episodes) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n";

/// The section on the paired effect of contact modes: per (task, robot) with both
/// conditions, the final success rates' differences over the runs in both.
fn paired_section(finals: &BTreeMap<Key, BTreeMap<usize, f64>>) -> String {
    let mut s = String::from(
        "\n## Contact modes: paired difference (with − without), final checkpoint\n\nSame run seeds, hence the same exploration data and evaluation episodes, in both conditions.\n\n| task | robot | runs | mean difference (points) | sd | standard error |\n|---|---|---|---|---|---|\n",
    );
    for ((task, robot, cond), with) in finals {
        if cond != "contact_modes" {
            continue;
        }
        let Some(without) = finals.get(&(task.clone(), robot.clone(), "no_contact_modes".into()))
        else {
            continue;
        };
        let diffs: Vec<f64> = with
            .iter()
            .filter_map(|(run, a)| without.get(run).map(|b| 100.0 * (a - b)))
            .collect();
        if diffs.is_empty() {
            continue;
        }
        let (m, sd) = mean_sd(&diffs);
        s.push_str(&format!(
            "| {task} | {robot} | {} | {m:+.1} | {sd:.1} | {:.1} |\n",
            diffs.len(),
            sd / (diffs.len() as f64).sqrt()
        ));
    }
    s
}

/// Where the runs' time went, from every `DIR/runs/*/timing.ron`: per group of runs (task,
/// robot, condition), the summed wall time, the time inside the simulator, and its share.
/// With several worker threads the simulator time is summed over threads (evaluation
/// episodes run in parallel), so the share is exact only for runs made with `--threads 1`.
pub fn timing_report(dir: &std::path::Path) -> Result<String, crate::protocol::ProtocolError> {
    use crate::protocol::{Timing, io_at};
    let runs = dir.join(crate::layout::RUNS);
    let entries = std::fs::read_dir(&runs).map_err(|e| io_at(&runs, e))?;
    let mut groups: BTreeMap<String, (usize, Timing)> = BTreeMap::new();
    for entry in entries {
        let entry = entry.map_err(|e| io_at(&runs, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let t = Timing::read(&entry.path())?;
        if t == Timing::default() {
            continue;
        }
        let group = name
            .rsplit_once("-run")
            .map_or(name.as_str(), |(g, _)| g)
            .to_string();
        let (n, g) = groups.entry(group).or_default();
        *n += 1;
        g.wall_s += t.wall_s;
        g.physics_s += t.physics_s;
        g.threads = g.threads.max(t.threads);
        g.motion_steps += t.motion_steps;
        g.settle_steps += t.settle_steps;
        g.probe_steps += t.probe_steps;
    }
    let mut s = String::from(
        "\n## Where the time went\n\nSummed over runs (`runs/*/timing.ron`): wall time, time inside MuJoCo (resets, skills, probes; summed over worker threads), and the rest (model fits, value iteration, the heuristic, files); then the physics steps by purpose: moving along the skills' lines, settling at their ends, and probing.\n\n| runs | count | wall (s) | simulator (s) | simulator / wall | threads | steps | motion | settle | probe |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (g, (n, t)) in &groups {
        let steps = t.motion_steps + t.settle_steps + t.probe_steps;
        let share = |k: u64| {
            if steps == 0 {
                "-".to_string()
            } else {
                format!("{:.0} %", 100.0 * k as f64 / steps as f64)
            }
        };
        s.push_str(&format!(
            "| {g} | {n} | {:.0} | {:.0} | {:.0} % | {} | {steps} | {} | {} | {} |\n",
            t.wall_s,
            t.physics_s,
            100.0 * t.physics_s / t.wall_s.max(1e-9),
            t.threads,
            share(t.motion_steps),
            share(t.settle_steps),
            share(t.probe_steps),
        ));
    }
    if groups.is_empty() {
        s.push_str("| (no timing.ron) | 0 | - | - | - | - | - | - | - | - |\n");
    }
    Ok(s)
}
