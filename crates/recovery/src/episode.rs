//! Running one episode: the demonstrated sequence, or a policy with optional skill
//! generation.

use funnel_core::{
    AugmentedState, Experience, FunnelModel, GreedyPolicy, QueryScratch, Skill, SkillEnvironment,
    SkillId, StateLayout, Terminal, Transition,
};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::baseline::{EpisodeSlot, RetryRule, run_demonstration_with_retries};
use crate::heuristic::{CandidateReport, propose};
use crate::{Phase, RecoveryError, SkillLibrary, SuccessorGraph};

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

    pub(crate) fn new(phase: Phase, episode: usize) -> Self {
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

/// The error a hook returns: anything, kept as the source of [`RecoveryError::Hook`].
pub type HookError = Box<dyn std::error::Error + Send + Sync>;

/// Sees an episode step by step, with the environment in hand: after the reset and after
/// every skill (e.g. to take a picture, or to read what the state vector does not hold).
/// Both methods default to doing nothing; `()` is the hook that does nothing.
pub trait EpisodeHook<E> {
    /// Called after the reset, with the initial state.
    fn after_reset(&mut self, env: &mut E, z: &AugmentedState) -> Result<(), HookError> {
        let _ = (env, z);
        Ok(())
    }

    /// Called after every skill that the environment executed and whose transition is
    /// valid, before the episode's record and experiences take it in.
    fn after_skill(
        &mut self,
        env: &mut E,
        skill: &Skill,
        transition: &Transition,
    ) -> Result<(), HookError> {
        let _ = (env, skill, transition);
        Ok(())
    }
}

impl<E> EpisodeHook<E> for () {}

fn hook_error(step: usize, e: HookError) -> RecoveryError {
    RecoveryError::Hook { step, source: e }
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
pub(crate) enum StepOutcome {
    Continue(AugmentedState),
    Ended,
}

/// Why a transition cannot be used, if it cannot.
fn bad_transition(tr: &Transition, layout: StateLayout) -> Option<String> {
    if let Some(msg) = bad_state(&tr.next, layout) {
        return Some(msg);
    }
    if !tr.reward.is_finite() || !tr.duration.is_finite() || tr.duration < 0.0 {
        return Some(format!(
            "reward {} / duration {} not finite and non-negative",
            tr.reward, tr.duration
        ));
    }
    None
}

/// Executes `skill` from `z`, shows the transition to `hook`, records the experience and
/// updates the record; ends the record on a terminal transition or an environment error.
pub(crate) fn execute<E: SkillEnvironment, H: EpisodeHook<E> + ?Sized>(
    env: &mut E,
    layout: StateLayout,
    z: AugmentedState,
    skill: &Skill,
    record: &mut EpisodeRecord,
    experiences: &mut Vec<Experience>,
    hook: &mut H,
) -> Result<StepOutcome, RecoveryError> {
    record.skills.push(skill.id);
    let tr = match env.execute(skill) {
        Ok(tr) => tr,
        Err(e) => {
            record.end = EpisodeEnd::EnvironmentError {
                message: format!("skill {}: {}", skill.id, funnel_core::error_chain(&e)),
            };
            return Ok(StepOutcome::Ended);
        }
    };
    if let Some(msg) = bad_transition(&tr, layout) {
        record.end = EpisodeEnd::EnvironmentError {
            message: format!("skill {}: {msg}", skill.id),
        };
        return Ok(StepOutcome::Ended);
    }
    hook.after_skill(env, skill, &tr)
        .map_err(|e| hook_error(record.skills.len(), e))?;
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
    Ok(match tr.terminal {
        Some(Terminal::Goal) => {
            record.end = EpisodeEnd::Goal;
            StepOutcome::Ended
        }
        Some(Terminal::Timeout) => {
            record.end = EpisodeEnd::Timeout;
            StepOutcome::Ended
        }
        None => StepOutcome::Continue(tr.next),
    })
}

/// Resets the environment and shows the initial state to `hook`; `None` (with the record
/// ended) when the reset failed or its state is unusable.
pub(crate) fn reset<E: SkillEnvironment, H: EpisodeHook<E> + ?Sized>(
    env: &mut E,
    layout: StateLayout,
    seed: u64,
    record: &mut EpisodeRecord,
    hook: &mut H,
) -> Result<Option<AugmentedState>, RecoveryError> {
    let z = match env.reset(seed) {
        Ok(z) => z,
        Err(e) => {
            record.end = EpisodeEnd::EnvironmentError {
                message: format!("reset: {}", funnel_core::error_chain(&e)),
            };
            return Ok(None);
        }
    };
    if let Some(msg) = bad_state(&z, layout) {
        record.end = EpisodeEnd::EnvironmentError {
            message: format!("reset: {msg}"),
        };
        return Ok(None);
    }
    hook.after_reset(env, &z).map_err(|e| hook_error(0, e))?;
    Ok(Some(z))
}

/// Executes the demonstrated sequence once; it continues after errors and ends at the goal,
/// at the time limit, or after its last skill. Fails only when `hook` does.
pub fn run_demonstration<E, H>(
    env: &mut E,
    demonstration: &[Skill],
    phase: Phase,
    episode: usize,
    env_seed: u64,
    experiences: &mut Vec<Experience>,
    hook: &mut H,
) -> Result<EpisodeRecord, RecoveryError>
where
    E: SkillEnvironment,
    H: EpisodeHook<E> + ?Sized,
{
    let slot = EpisodeSlot {
        phase,
        episode,
        env_seed,
    };
    run_demonstration_with_retries(env, demonstration, RetryRule::NONE, slot, experiences, hook)
}

/// Skill generation inside a training episode.
pub(crate) struct Generation<'a> {
    pub graph: &'a SuccessorGraph,
    pub p_gen: f64,
    /// Execute an existing skill within this distance of a proposal instead of adding one.
    pub reuse_radius: Option<f64>,
    /// Receives the report of every proposal that was turned into a skill.
    pub reports: &'a mut Vec<CandidateReport>,
}

/// How a policy episode selects skills.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Selection {
    /// The deployed policy, [`GreedyPolicy`]: the greedy values over the skills the model's
    /// gate allows, a skill already executed from the current region in this episode valued
    /// by its retry value.
    Greedy,
    /// The model's softmax over the skills its gate allows (training).
    Softmax,
}

/// One policy episode: the model, its selection and generation, and where it stands in the
/// run.
pub(crate) struct PolicyEpisode<'a> {
    pub model: &'a FunnelModel,
    /// Skill generation (training episodes only).
    pub generation: Option<Generation<'a>>,
    pub selection: Selection,
    /// `TrainerParams::max_steps`.
    pub max_steps: usize,
    pub phase: Phase,
    pub episode: usize,
    pub env_seed: u64,
}

/// The heuristic's proposal from the current region of `z`: an existing skill within
/// `reuse_radius` of it, or a new recovery skill added to `library` (named in `record`, its
/// report kept). `None` when the heuristic proposes nothing.
fn generate(
    g: &mut Generation<'_>,
    model: &FunnelModel,
    library: &mut SkillLibrary,
    z: &AugmentedState,
    episode: usize,
    record: &mut EpisodeRecord,
    scratch: &mut QueryScratch,
) -> Result<Option<SkillId>, RecoveryError> {
    let current = model.current_region(z, scratch)?;
    let (proposal, report) = propose(model, g.graph, library, current);
    let existing = proposal.as_ref().and_then(|p| {
        g.reuse_radius
            .and_then(|r| library.find_similar(&p.goal, p.gripper, r))
    });
    if existing.is_some() {
        return Ok(existing);
    }
    let Some(p) = proposal else {
        return Ok(None);
    };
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
    Ok(Some(id))
}

/// The skill the policy `selection` picks at `z` (`policy` is the greedy one, with its
/// episode's memory).
fn select(
    policy: &mut GreedyPolicy<&FunnelModel>,
    selection: Selection,
    z: &AugmentedState,
    rng: &mut ChaCha8Rng,
    scratch: &mut QueryScratch,
) -> Result<SkillId, RecoveryError> {
    let pick = match selection {
        Selection::Greedy => policy.select(z)?,
        Selection::Softmax => policy.model().sample(z, rng, scratch)?,
    };
    pick.ok_or_else(|| RecoveryError::Invalid {
        what: "model",
        reason: "the model has no funnels, so no skill can be selected".into(),
    })
}

/// Runs a policy episode: each step, with probability `p_gen` (when the episode has
/// generation) the heuristic proposes a recovery skill which is added to `library` and
/// executed; otherwise, or when it proposes nothing, the policy selects a skill. `hook` sees
/// every step; the episode fails with [`RecoveryError::Hook`] when it does.
pub(crate) fn run_policy<E: SkillEnvironment, H: EpisodeHook<E> + ?Sized>(
    env: &mut E,
    mut ep: PolicyEpisode<'_>,
    library: &mut SkillLibrary,
    rng: &mut ChaCha8Rng,
    scratch: &mut QueryScratch,
    experiences: &mut Vec<Experience>,
    hook: &mut H,
) -> Result<EpisodeRecord, RecoveryError> {
    let layout = env.layout();
    let start = experiences.len();
    let mut record = EpisodeRecord::new(ep.phase, ep.episode);
    let mut policy = ep.model.policy();
    let Some(mut z) = reset(env, layout, ep.env_seed, &mut record, hook)? else {
        return Ok(record);
    };
    for _ in 0..ep.max_steps {
        let chosen = match ep.generation.as_mut() {
            Some(g) if rng.random::<f64>() < g.p_gen => {
                generate(g, ep.model, library, &z, ep.episode, &mut record, scratch)?
            }
            _ => None,
        };
        let id = match chosen {
            Some(id) => id,
            None => select(&mut policy, ep.selection, &z, rng, scratch)?,
        };
        let skill = library.get(id).ok_or_else(|| RecoveryError::Invalid {
            what: "model",
            reason: format!("the model selected skill {id}, which is not in the library"),
        })?;
        match execute(env, layout, z, skill, &mut record, experiences, hook)? {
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
