//! The baseline a roboticist writes instead of learning: the demonstration with retries.

use funnel_core::{Experience, Skill, SkillEnvironment};
use serde::{Deserialize, Serialize};

use crate::episode::{EpisodeRecord, StepOutcome, execute, reset};
use crate::{EpisodeEnd, EpisodeHook, MAX_COUNT, Phase, RecoveryError};

/// The retry rule of the demonstration-with-retries baseline: after each demonstrated
/// skill, while the end-effector's pose is farther than `tolerance` from the skill's goal,
/// the skill runs again, at most `retries` times, then the sequence goes on.
///
/// The distance is the Euclidean norm over the pose's entries, in the pose's units (cm for
/// positions; a yaw in radians adds its difference as it is). The default, 2 retries within
/// 3 cm, is three times the tasks' action noise of 1 cm: a goal missed by more than that is
/// missed through contact, not noise (the norm of 3-D Gaussian noise of sd 1 cm exceeds 3 cm
/// with probability 0.029). Zero retries is the demonstration open loop.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetryRule {
    /// Repeats of one skill at most.
    pub retries: usize,
    /// Distance from the goal within which a skill counts as reached, pose units.
    pub tolerance: f64,
}

impl Default for RetryRule {
    fn default() -> Self {
        Self {
            retries: 2,
            tolerance: 3.0,
        }
    }
}

impl RetryRule {
    /// The demonstration open loop: no retries.
    pub const NONE: RetryRule = RetryRule {
        retries: 0,
        tolerance: f64::INFINITY,
    };

    /// The rule, if `retries` is at most [`MAX_COUNT`] and `tolerance` positive (or infinite).
    ///
    /// # Errors
    /// [`RecoveryError::InvalidParam`] naming the field.
    pub fn check(self) -> Result<Self, RecoveryError> {
        if self.retries > MAX_COUNT {
            return Err(RecoveryError::InvalidParam {
                field: "retries",
                value: self.retries.to_string(),
                reason: "must be at most 1 000 000",
            });
        }
        if self.tolerance.is_nan() || self.tolerance <= 0.0 {
            return Err(RecoveryError::InvalidParam {
                field: "tolerance",
                value: self.tolerance.to_string(),
                reason: "must be a number > 0",
            });
        }
        Ok(self)
    }

    /// Whether `pose` is within the tolerance of `skill`'s goal.
    fn reached(&self, pose: &[f64], skill: &Skill) -> bool {
        let d2: f64 = pose
            .iter()
            .zip(&skill.goal)
            .map(|(a, b)| (a - b) * (a - b))
            .sum();
        d2.sqrt() <= self.tolerance
    }
}

/// Which episode of a run is executed: its phase, index and environment seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeSlot {
    /// Phase of the run (the record's).
    pub phase: Phase,
    /// Index of the episode within its phase.
    pub episode: usize,
    /// The seed given to [`SkillEnvironment::reset`].
    pub env_seed: u64,
}

/// Executes the demonstrated sequence once with `rule`'s retries; it continues after errors
/// and ends at the goal, at the time limit, or after its last skill. Fails only when `hook`
/// does. With [`RetryRule::NONE`] it is [`crate::run_demonstration`].
pub fn run_demonstration_with_retries<E, H>(
    env: &mut E,
    demonstration: &[Skill],
    rule: RetryRule,
    slot: EpisodeSlot,
    experiences: &mut Vec<Experience>,
    hook: &mut H,
) -> Result<EpisodeRecord, RecoveryError>
where
    E: SkillEnvironment,
    H: EpisodeHook<E> + ?Sized,
{
    let layout = env.layout();
    let mut record = EpisodeRecord::new(slot.phase, slot.episode);
    let Some(mut z) = reset(env, layout, slot.env_seed, &mut record, hook)? else {
        return Ok(record);
    };
    for skill in demonstration {
        for _ in 0..=rule.retries {
            match execute(env, layout, z, skill, &mut record, experiences, hook)? {
                StepOutcome::Continue(next) => z = next,
                StepOutcome::Ended => return Ok(record),
            }
            if rule.reached(&z.pose, skill) {
                break;
            }
        }
    }
    record.end = EpisodeEnd::SequenceEnd;
    Ok(record)
}
