//! Running one episode: the demonstrated sequence, or a policy with optional skill
//! generation.

use funnel_core::{
    AugmentedState, Experience, FunnelModel, QueryScratch, Skill, SkillEnvironment, SkillGate,
    SkillId, StateLayout, Terminal,
};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::heuristic::{CandidateReport, propose};
use crate::{CandidateFilter, Phase, RecoveryError, SkillLibrary, SuccessorGraph};

/// How an episode ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum EpisodeEnd {
    /// The goal was reached: the only success.
    Goal,
    /// The environment's time limit ran out.
    Timeout,
    /// The demonstrated sequence was executed to its end without reaching the goal.
    SequenceEnd,
    /// The trainer's `max_steps` cap was reached.
    StepLimit,
    /// The environment failed (reset or skill error, e.g. a diverged simulation, or a state
    /// with a NaN or the wrong dimensions). The episode counts as a failure; the experiences
    /// before the failing skill are kept.
    EnvironmentError {
        /// The error, formatted with its sources.
        message: String,
    },
}

/// What one episode did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Phase of the run.
    pub phase: Phase,
    /// Index of the episode within its phase.
    pub episode: usize,
    /// How it ended.
    pub end: EpisodeEnd,
    /// Skills executed, in order (a generated skill appears under its new id).
    pub skills: Vec<SkillId>,
    /// Skills generated during the episode.
    pub generated: Vec<SkillId>,
    /// Sum of rewards.
    pub total_reward: f64,
    /// Sum of skill durations, seconds.
    pub duration: f64,
}

impl EpisodeRecord {
    /// Whether the episode reached the goal.
    pub fn success(&self) -> bool {
        self.end == EpisodeEnd::Goal
    }

    fn new(phase: Phase, episode: usize) -> Self {
        Self {
            phase,
            episode,
            end: EpisodeEnd::StepLimit,
            skills: Vec::new(),
            generated: Vec::new(),
            total_reward: 0.0,
            duration: 0.0,
        }
    }
}

fn error_message(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

fn bad_state(z: &AugmentedState, layout: StateLayout) -> Option<String> {
    if z.layout() != layout {
        return Some(format!(
            "state has layout {:?}, the environment declared {layout:?}",
            z.layout()
        ));
    }
    z.first_non_finite()
        .map(|part| format!("state `{part}` is not finite"))
}

/// Outcome of one skill execution inside an episode.
enum StepOutcome {
    Continue(AugmentedState),
    Ended,
}

/// Executes `skill` from `z`, records the experience and updates the record; ends the
/// record on a terminal transition or an environment error.
fn execute<E: SkillEnvironment>(
    env: &mut E,
    layout: StateLayout,
    z: AugmentedState,
    skill: &Skill,
    record: &mut EpisodeRecord,
    experiences: &mut Vec<Experience>,
) -> StepOutcome {
    record.skills.push(skill.id);
    let tr = match env.execute(skill) {
        Ok(tr) => tr,
        Err(e) => {
            record.end = EpisodeEnd::EnvironmentError {
                message: format!("skill {}: {}", skill.id, error_message(&e)),
            };
            return StepOutcome::Ended;
        }
    };
    if let Some(msg) = bad_state(&tr.next, layout) {
        record.end = EpisodeEnd::EnvironmentError {
            message: format!("skill {}: {msg}", skill.id),
        };
        return StepOutcome::Ended;
    }
    if !tr.reward.is_finite() || !tr.duration.is_finite() || tr.duration < 0.0 {
        record.end = EpisodeEnd::EnvironmentError {
            message: format!(
                "skill {}: reward {} / duration {} not finite and non-negative",
                skill.id, tr.reward, tr.duration
            ),
        };
        return StepOutcome::Ended;
    }
    record.total_reward += tr.reward;
    record.duration += tr.duration;
    experiences.push(Experience {
        z,
        skill: skill.id,
        reward: tr.reward,
        z_next: tr.next.clone(),
        duration: tr.duration,
        terminal: tr.terminal,
    });
    match tr.terminal {
        Some(Terminal::Goal) => {
            record.end = EpisodeEnd::Goal;
            StepOutcome::Ended
        }
        Some(Terminal::Timeout) => {
            record.end = EpisodeEnd::Timeout;
            StepOutcome::Ended
        }
        None => StepOutcome::Continue(tr.next),
    }
}

fn reset<E: SkillEnvironment>(
    env: &mut E,
    layout: StateLayout,
    seed: u64,
    record: &mut EpisodeRecord,
) -> Option<AugmentedState> {
    match env.reset(seed) {
        Ok(z) => match bad_state(&z, layout) {
            None => Some(z),
            Some(msg) => {
                record.end = EpisodeEnd::EnvironmentError {
                    message: format!("reset: {msg}"),
                };
                None
            }
        },
        Err(e) => {
            record.end = EpisodeEnd::EnvironmentError {
                message: format!("reset: {}", error_message(&e)),
            };
            None
        }
    }
}

/// Executes the demonstrated sequence once; it continues after errors and ends at the goal,
/// at the time limit, or after its last skill.
pub(crate) fn run_demonstration<E: SkillEnvironment>(
    env: &mut E,
    demonstration: &[Skill],
    phase: Phase,
    episode: usize,
    env_seed: u64,
    experiences: &mut Vec<Experience>,
) -> EpisodeRecord {
    let layout = env.layout();
    let mut record = EpisodeRecord::new(phase, episode);
    let Some(mut z) = reset(env, layout, env_seed, &mut record) else {
        return record;
    };
    for skill in demonstration {
        match execute(env, layout, z, skill, &mut record, experiences) {
            StepOutcome::Continue(next) => z = next,
            StepOutcome::Ended => return record,
        }
    }
    record.end = EpisodeEnd::SequenceEnd;
    record
}

/// Skill generation inside a training episode.
pub(crate) struct Generation<'a> {
    pub graph: &'a SuccessorGraph,
    pub filter: CandidateFilter,
    pub p_gen: f64,
    /// Execute an existing skill within this distance of a proposal instead of adding one.
    pub reuse_radius: Option<f64>,
    /// Receives the report of every proposal that was turned into a skill.
    pub reports: &'a mut Vec<CandidateReport>,
}

/// How a policy episode selects skills.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Selection {
    /// `argmax_a Q(z, a)` over the skills the model's gate allows.
    Greedy,
    /// The model's softmax over the skills its gate allows.
    Softmax,
    /// Softmax over every skill with a funnel, each valued with the paper's normalised
    /// weights (`FunnelModel::q_values_with` and `SkillGate::Literal`), whatever the gate.
    SoftmaxAll,
}

/// Runs a policy episode: each step, with probability `p_gen` (when `generation` is given)
/// the heuristic proposes a recovery skill which is added to `library` and executed;
/// otherwise, or when it proposes nothing, the policy selects a skill.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_policy<E: SkillEnvironment>(
    env: &mut E,
    model: &FunnelModel,
    library: &mut SkillLibrary,
    mut generation: Option<Generation<'_>>,
    selection: Selection,
    max_steps: usize,
    phase: Phase,
    episode: usize,
    env_seed: u64,
    rng: &mut ChaCha8Rng,
    scratch: &mut QueryScratch,
    experiences: &mut Vec<Experience>,
) -> Result<EpisodeRecord, RecoveryError> {
    let layout = env.layout();
    let start = experiences.len();
    let mut record = EpisodeRecord::new(phase, episode);
    let Some(mut z) = reset(env, layout, env_seed, &mut record) else {
        return Ok(record);
    };
    for _ in 0..max_steps {
        let mut chosen: Option<SkillId> = None;
        if let Some(g) = generation.as_mut() {
            let u: f64 = rng.random();
            if u < g.p_gen {
                let current = model.current_region(&z, scratch)?;
                let (proposal, report) = propose(model, g.graph, library, current, g.filter);
                let existing = proposal.as_ref().and_then(|p| {
                    g.reuse_radius
                        .and_then(|r| library.find_similar(&p.goal, p.gripper, r))
                });
                if let Some(id) = existing {
                    chosen = Some(id);
                } else if let Some(p) = proposal {
                    let id = library.add_recovery(
                        p.goal,
                        p.gripper,
                        p.from_region,
                        p.to_region,
                        p.rule,
                        episode,
                    );
                    record.generated.push(id);
                    g.reports.push(report);
                    chosen = Some(id);
                }
            }
        }
        let id = match chosen {
            Some(id) => id,
            None => {
                let pick = match selection {
                    Selection::Greedy => model.greedy(&z, scratch)?,
                    Selection::Softmax => model.sample(&z, rng, scratch)?,
                    Selection::SoftmaxAll => {
                        let values = model.q_values_with(&z, SkillGate::Literal, scratch)?;
                        funnel_core::softmax_draw(values, model.config().temperature, rng)
                    }
                };
                pick.ok_or_else(|| RecoveryError::Invalid {
                    what: "model",
                    reason: "the model has no funnels, so no skill can be selected".into(),
                })?
            }
        };
        let skill = library.get(id).ok_or_else(|| RecoveryError::Invalid {
            what: "model",
            reason: format!("the model selected skill {id}, which is not in the library"),
        })?;
        match execute(env, layout, z, skill, &mut record, experiences) {
            StepOutcome::Continue(next) => z = next,
            StepOutcome::Ended => return Ok(record),
        }
    }
    // Cut by the step cap: the episode ended without reaching the goal.
    if experiences.len() > start
        && let Some(last) = experiences.last_mut()
    {
        last.terminal.get_or_insert(Terminal::Timeout);
    }
    record.end = EpisodeEnd::StepLimit;
    Ok(record)
}
