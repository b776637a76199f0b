//! Human-readable summaries of a learned model, and Graphviz DOT of its structure.

use std::fmt::Write;

use funnel_core::{
    AugmentedState, Experience, FunnelError, FunnelModel, QueryScratch, RegionOrigin, SkillId,
    StateLayout,
};

fn fmt_vec(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.2}")).collect();
    format!("[{}]", parts.join(", "))
}

/// A text summary: parameters, regions (origin, mean), funnels (reward, value).
pub fn summary(model: &FunnelModel) -> String {
    let mut s = String::new();
    let l = model.layout();
    let p = model.config();
    let _ = writeln!(
        s,
        "model: {} regions, {} funnels, {} skills; layout pose {} object {} mode {}; contact modes {}",
        model.regions().len(),
        model.funnels().len(),
        model.skills().count(),
        l.pose,
        l.object,
        l.mode,
        if p.use_contact_modes { "on" } else { "off" }
    );
    let _ = writeln!(
        s,
        "params: eps_s {} eps_phi {} min_samples {} gamma {} gate {:?} novelty {} q_update {:?}",
        p.eps_s, p.eps_phi, p.min_samples, p.gamma, p.gate, p.novelty, p.q_update
    );
    let _ = writeln!(s, "\nregions:");
    for (r, region) in model.regions().iter().enumerate() {
        let origin = match region.origin {
            RegionOrigin::Clustered { samples } => format!("Algorithm 1, {samples} samples"),
            RegionOrigin::Novel { experience } => format!("novel, experience {experience}"),
        };
        let value = model
            .region_value(r)
            .map_or("-".to_string(), |v| format!("{v:.3}"));
        let _ = writeln!(
            s,
            "  R{r:<3} value {value:>9}  mean {}  ({origin})",
            fmt_vec(region.gaussian.mean())
        );
    }
    let _ = writeln!(s, "\nfunnels:");
    for (i, f) in model.funnels().iter().enumerate() {
        let mut greedy = f
            .q_greedy
            .map_or(String::new(), |g| format!("  greedy {g:>9.3}"));
        if !f.q_retries.is_empty() {
            let tries: Vec<String> = f.q_retries.iter().map(|v| format!("{v:.3}")).collect();
            greedy.push_str(&format!("  retries {}", tries.join(" ")));
        }
        let _ = writeln!(
            s,
            "  F{i:<3} R{:<3} {:<4} r {:>9.3}  q {:>9.3}{greedy}",
            f.region, f.skill, f.reward, f.q
        );
    }
    s
}

/// Graphviz DOT in the spirit of the paper's Fig. 1: regions are circles, funnels diamonds
/// (region -> skill). With experiences, each funnel also points at the regions its next
/// states fall into (argmax region), labelled with the share of its experiences; transitions
/// into the goal point at a `goal` node.
pub fn dot(
    model: &FunnelModel,
    experiences: Option<&[Experience]>,
) -> Result<String, funnel_core::FunnelError> {
    let mut s =
        String::from("digraph funnels {\n  rankdir=LR;\n  node [fontname=\"Helvetica\"];\n");
    for (r, _) in model.regions().iter().enumerate() {
        let value = model
            .region_value(r)
            .map_or("-".to_string(), |v| format!("{v:.2}"));
        let _ = writeln!(s, "  R{r} [shape=circle, label=\"R{r}\\nV={value}\"];");
    }
    for (i, f) in model.funnels().iter().enumerate() {
        let _ = writeln!(
            s,
            "  F{i} [shape=diamond, label=\"{}\\nq={:.2}\"];",
            f.skill, f.q
        );
        let _ = writeln!(s, "  R{} -> F{i};", f.region);
    }
    if let Some(exps) = experiences {
        let counts = transition_counts(model, exps)?;
        write_transitions(&mut s, &counts);
    }
    s.push_str("}\n");
    Ok(s)
}

/// Per funnel, how many of its experiences ended in each region (argmax region of the next
/// state) and, in the last entry, in the goal.
fn transition_counts(
    model: &FunnelModel,
    exps: &[Experience],
) -> Result<Vec<Vec<usize>>, funnel_core::FunnelError> {
    let mut scratch = QueryScratch::default();
    let nr = model.regions().len();
    let mut counts = vec![vec![0usize; nr + 1]; model.funnels().len()];
    // Every state must have the model's layout (the queries below assume it).
    funnel_core::validate_experiences(exps, Some(model.layout()))?;
    for e in exps {
        let r = model.current_region(&e.z, &mut scratch)?;
        let Some(i) = model
            .funnels()
            .iter()
            .position(|f| f.region == r && f.skill == e.skill)
        else {
            continue;
        };
        let to = if e.terminal == Some(funnel_core::Terminal::Goal) {
            nr
        } else {
            model.current_region(&e.z_next, &mut scratch)?
        };
        counts[i][to] += 1;
    }
    Ok(counts)
}

/// The DOT edges from each funnel to the regions (and the goal) its experiences ended in,
/// labelled with their shares, and the goal node if any edge reaches it.
fn write_transitions(s: &mut String, counts: &[Vec<usize>]) {
    let mut goal = false;
    for (i, row) in counts.iter().enumerate() {
        let nr = row.len() - 1;
        let total: usize = row.iter().sum();
        for (to, &c) in row.iter().enumerate() {
            if c == 0 {
                continue;
            }
            let p = c as f64 / total as f64;
            let target = if to == nr {
                goal = true;
                "goal".to_string()
            } else {
                format!("R{to}")
            };
            let _ = writeln!(
                s,
                "  F{i} -> {target} [label=\"{p:.2}\", penwidth={:.1}];",
                0.5 + 3.0 * p
            );
        }
    }
    if goal {
        s.push_str("  goal [shape=doublecircle];\n");
    }
}

/// What the model makes of one state `z`: its current region, and for every skill the gate
/// allows there the mean value `Q(z, a)` and the value the greedy policy ranks, best first by
/// the latter.
pub fn at_state(model: &FunnelModel, z: &AugmentedState) -> Result<String, FunnelError> {
    let mut scratch = QueryScratch::default();
    let region = model.current_region(z, &mut scratch)?;
    let q: Vec<(SkillId, f64)> = model.q_values(z, &mut scratch)?.to_vec();
    let mut greedy: Vec<(SkillId, f64)> = model.greedy_values(z, &mut scratch)?.to_vec();
    greedy.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut s = String::new();
    let mut all = Vec::new();
    z.features_into(true, &mut all);
    let _ = writeln!(s, "state {}: region R{region}", fmt_vec(&all));
    for (skill, g) in greedy {
        let mean = q
            .iter()
            .find(|(k, _)| *k == skill)
            .map_or(f64::NAN, |p| p.1);
        let _ = writeln!(s, "  a{:<3} greedy {g:>10.3}  q {mean:>10.3}", skill.0);
    }
    Ok(s)
}

/// Parses `--state`: comma-separated numbers, the pose, object and mode entries in the
/// model's layout order.
pub fn parse_state(text: &str, layout: StateLayout) -> Result<AugmentedState, String> {
    let values: Vec<f64> = text
        .split(',')
        .enumerate()
        .map(|(i, v)| {
            v.trim()
                .parse::<f64>()
                .map_err(|e| format!("--state entry {i} `{}`: {e}", v.trim()))
        })
        .collect::<Result<_, _>>()?;
    let want = layout.feature_dim(true);
    if values.len() != want {
        return Err(format!(
            "--state has {} entries; the model's states have {want} (pose {}, object {}, mode {})",
            values.len(),
            layout.pose,
            layout.object,
            layout.mode
        ));
    }
    let (pose, rest) = values.split_at(layout.pose);
    let (object, mode) = rest.split_at(layout.object);
    Ok(AugmentedState::new(
        pose.to_vec(),
        object.to_vec(),
        mode.to_vec(),
    ))
}
