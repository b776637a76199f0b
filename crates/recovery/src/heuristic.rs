//! The skill-generation heuristic (Sec. IV-B): backtrack to a predecessor, or skip to a
//! successor's successor.

use funnel_core::{FunnelModel, SkillId};
use serde::{Deserialize, Serialize};

use crate::{Node, RecoveryRule, SkillLibrary, SuccessorGraph};

/// A region the heuristic considered as a target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Target region.
    pub region: usize,
    /// Which rule proposed it (a region that is both a predecessor and a successor's
    /// successor counts as a backtrack).
    pub rule: RecoveryRule,
    /// Its value `max_i q_i` over its funnels, `None` if it has no funnel.
    pub value: Option<f64>,
}

/// Why a candidate was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Rejection {
    /// An existing skill with a funnel in the current region already moves there
    /// (`P(c | current, a) > h`).
    Reachable {
        /// That skill.
        skill: SkillId,
    },
    /// A recovery skill from the current region to this one was generated before (it may not
    /// have data yet, or may have failed to get there: it is not generated twice).
    AlreadyGenerated {
        /// That skill.
        skill: SkillId,
    },
    /// The candidate has no funnel, hence no value.
    NoValue,
    /// The value filter: the candidate is not valuable enough.
    NotValuable {
        /// Value of the current region.
        current: f64,
        /// Value of the candidate.
        candidate: f64,
    },
}

/// Every candidate of one skill selection, kept or dropped, and the chosen target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateReport {
    /// The current region `argmax_i phi_i(z)`.
    pub current: usize,
    /// Its value, `None` if it has no funnel (then no candidate is dropped for value).
    pub current_value: Option<f64>,
    /// Candidates that passed every filter, ascending by region.
    pub kept: Vec<Candidate>,
    /// Candidates that were dropped, with the first filter that dropped them.
    pub rejected: Vec<(Candidate, Rejection)>,
}

impl CandidateReport {
    /// The chosen target: the kept candidate with the highest value (ties: lowest region).
    pub fn best(&self) -> Option<Candidate> {
        let mut best: Option<Candidate> = None;
        for c in &self.kept {
            let v = c.value.unwrap_or(f64::NEG_INFINITY);
            if best.is_none_or(|b| v > b.value.unwrap_or(f64::NEG_INFINITY)) {
                best = Some(*c);
            }
        }
        best
    }
}

/// A recovery skill the heuristic wants to create.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    /// The current region.
    pub from_region: usize,
    /// The target region `tau`.
    pub to_region: usize,
    /// Which rule proposed the target.
    pub rule: RecoveryRule,
    /// Goal `g = mu(phi_tau)`, pose part.
    pub goal: Vec<f64>,
    /// Gripper command: that of the skill whose experiences most often ended in the target
    /// region, so the generated skill recreates the target's gripper state.
    pub gripper: Option<f64>,
}

/// Builds the candidate set of region `current` and applies the filters, in this order:
/// reachable by an existing skill, already generated, no value, value filter.
///
/// Candidates are the current region's predecessors and its successors' successors (regions
/// only: the goal has no input region to aim at), without the current region itself.
///
/// # Panics
/// If `current` is not a region of the graph (a caller bug).
#[track_caller]
pub fn candidates(
    model: &FunnelModel,
    graph: &SuccessorGraph,
    library: &SkillLibrary,
    current: usize,
) -> CandidateReport {
    let nr = graph.regions();
    assert!(current < nr, "region {current} of {nr}");
    let mut rule: Vec<Option<RecoveryRule>> = vec![None; nr];
    for p in graph.predecessors(current) {
        rule[p] = Some(RecoveryRule::Backtrack);
    }
    for s in graph.successors(current) {
        if let Node::Region(s) = s {
            for ss in graph.successors(s) {
                if let Node::Region(ss) = ss {
                    rule[ss].get_or_insert(RecoveryRule::Skip);
                }
            }
        }
    }
    rule[current] = None;

    let gamma = model.config().gamma;
    let current_value = model.region_value(current);
    let mut report = CandidateReport {
        current,
        current_value,
        kept: Vec::new(),
        rejected: Vec::new(),
    };
    for (region, rule) in rule.into_iter().enumerate() {
        let Some(rule) = rule else { continue };
        let candidate = Candidate {
            region,
            rule,
            value: model.region_value(region),
        };
        let rejection =
            if let Some(skill) = graph.skills_reaching(current, Node::Region(region)).next() {
                Some(Rejection::Reachable { skill })
            } else if let Some(skill) = library.recovery_between(current, region) {
                Some(Rejection::AlreadyGenerated { skill })
            } else {
                match (current_value, candidate.value) {
                    (_, None) => Some(Rejection::NoValue),
                    (None, Some(_)) => None,
                    // The paper's filter: drop `c` when `q_current > gamma * q_c`. With
                    // negative rewards candidates up to `1/gamma - 1` (5 % at 0.95) worse
                    // than the current region still pass (docs/DECISIONS.md, section 6).
                    (Some(q), Some(qc)) => (q > gamma * qc).then_some(Rejection::NotValuable {
                        current: q,
                        candidate: qc,
                    }),
                }
            };
        match rejection {
            Some(r) => report.rejected.push((candidate, r)),
            None => report.kept.push(candidate),
        }
    }
    report
}

/// The heuristic's proposal for region `current`, if any candidate survives the filters.
pub fn propose(
    model: &FunnelModel,
    graph: &SuccessorGraph,
    library: &SkillLibrary,
    current: usize,
) -> (Option<Proposal>, CandidateReport) {
    let report = candidates(model, graph, library, current);
    let proposal = report.best().map(|c| {
        let pose = model.layout().pose;
        let goal = model.regions()[c.region].gaussian.mean()[..pose].to_vec();
        let gripper = graph
            .entering_skill(c.region)
            .and_then(|s| library.get(s))
            .and_then(|s| s.gripper);
        Proposal {
            from_region: current,
            to_region: c.region,
            rule: c.rule,
            goal,
            gripper,
        }
    });
    (proposal, report)
}
