//! States, experiences and skills: the data that flows between the crates.

use serde::{Deserialize, Serialize};

use crate::FunnelError;

/// The augmented state `z = <s, o_m>` of the paper (Sec. III-A).
///
/// `s` is split into `pose` (the end-effector pose in the task frame, the space a skill's goal
/// lives in) and `object` (object coordinates the quasi-static state needs, such as a drawer's
/// opening). `mode` is the contact-mode observation `o_m = diag(A)`. Positions are in
/// centimetres in the task frame; `mode` is dimensionless (about 1 free, about 0 blocked).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct AugmentedState {
    /// End-effector pose in the task frame (cm; angles in radians where a task has them).
    pub pose: Vec<f64>,
    /// Object coordinates of the quasi-static state (cm or radians), possibly empty.
    pub object: Vec<f64>,
    /// Contact-mode observation `o_m = diag(A)`, dimensionless.
    pub mode: Vec<f64>,
}

impl AugmentedState {
    /// A state from its three parts.
    pub fn new(pose: Vec<f64>, object: Vec<f64>, mode: Vec<f64>) -> Self {
        Self { pose, object, mode }
    }

    /// The dimensions of this state's parts.
    pub fn layout(&self) -> StateLayout {
        StateLayout {
            pose: self.pose.len(),
            object: self.object.len(),
            mode: self.mode.len(),
        }
    }

    /// Returns the name of the first part holding a NaN or infinite value, if any.
    pub fn first_non_finite(&self) -> Option<&'static str> {
        let parts = [&self.pose, &self.object, &self.mode];
        let bad = parts.iter().position(|p| p.iter().any(|v| !v.is_finite()));
        bad.map(|k| ["pose", "object", "mode"][k])
    }

    /// Writes the feature vector used by the model into `out`: `[pose, object]`, followed by
    /// `mode` when `with_mode` is true. `out` is cleared first.
    pub fn features_into(&self, with_mode: bool, out: &mut Vec<f64>) {
        out.clear();
        out.extend_from_slice(&self.pose);
        out.extend_from_slice(&self.object);
        if with_mode {
            out.extend_from_slice(&self.mode);
        }
    }
}

/// Dimensions of the parts of an [`AugmentedState`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct StateLayout {
    /// Number of end-effector pose coordinates (the skill-goal space).
    pub pose: usize,
    /// Number of object coordinates.
    pub object: usize,
    /// Number of contact-mode entries.
    pub mode: usize,
}

impl StateLayout {
    /// Dimension of `s = [pose, object]`.
    pub fn s_dim(&self) -> usize {
        self.pose + self.object
    }

    /// Dimension of the model's feature vector (`s`, plus `o_m` when modes are used).
    pub fn feature_dim(&self, with_mode: bool) -> usize {
        self.s_dim() + if with_mode { self.mode } else { 0 }
    }
}

/// Why an episode ended after an experience.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Terminal {
    /// The next state is in the goal region G.
    Goal,
    /// The episode's time limit (60 s in the paper) ran out; the state itself is not terminal.
    Timeout,
}

impl Terminal {
    /// How an episode stands after a skill: `Goal` if the new state is in the goal region,
    /// else `Timeout` once `elapsed_s` reached `limit_s`, else `None` (it goes on).
    pub fn after(in_goal: bool, elapsed_s: f64, limit_s: f64) -> Option<Terminal> {
        if in_goal {
            Some(Terminal::Goal)
        } else if elapsed_s >= limit_s {
            Some(Terminal::Timeout)
        } else {
            None
        }
    }
}

/// Identifier of a skill (an action of the MDP). Demonstrated skills come first.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, Default,
)]
pub struct SkillId(pub u32);

impl std::fmt::Display for SkillId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "a{}", self.0)
    }
}

/// One experience `e_t = <z_t, a_t, r_t, z'_t>` plus the skill's duration and whether the
/// episode ended (Sec. III-A). Experiences are append-only; everything else is derived.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Experience {
    /// State before the skill.
    pub z: AugmentedState,
    /// Skill executed.
    pub skill: SkillId,
    /// Reward `r = -d - [s' not in G] dt`.
    pub reward: f64,
    /// State after the skill.
    pub z_next: AugmentedState,
    /// Duration of the skill including probing, seconds.
    pub duration: f64,
    /// Whether and why the episode ended with this experience.
    pub terminal: Option<Terminal>,
}

/// The most entries an augmented state (pose, object and contact-mode parts together) may
/// have. Every region holds a mean and a full covariance of the state's size, fitted from the
/// experiences in it, so a model's size grows with the square of the dimension and its regions
/// need at least as many samples as dimensions; the shipped tasks use 7 to 9.
pub const MAX_STATE_DIM: usize = 64;

/// Checks a slice of experiences: all finite, all with the same layout (the first one's, or
/// `expected` when given), at most [`MAX_STATE_DIM`] entries per state. Returns that layout.
pub fn validate_experiences(
    experiences: &[Experience],
    expected: Option<StateLayout>,
) -> Result<StateLayout, FunnelError> {
    let first = experiences.first().ok_or(FunnelError::EmptyExperiences)?;
    let layout = expected.unwrap_or_else(|| first.z.layout());
    if layout.s_dim() + layout.mode > MAX_STATE_DIM {
        return Err(FunnelError::StateTooLarge {
            pose: layout.pose,
            object: layout.object,
            mode: layout.mode,
            limit: MAX_STATE_DIM,
        });
    }
    for (index, e) in experiences.iter().enumerate() {
        for (state, names) in [
            (&e.z, ["z.pose", "z.object", "z.mode"]),
            (&e.z_next, ["z_next.pose", "z_next.object", "z_next.mode"]),
        ] {
            let dims = [
                (state.pose.len(), layout.pose),
                (state.object.len(), layout.object),
                (state.mode.len(), layout.mode),
            ];
            for ((found, expected), field) in dims.into_iter().zip(names) {
                if found != expected {
                    return Err(FunnelError::DimensionMismatch {
                        index,
                        field,
                        expected,
                        found,
                    });
                }
            }
            if let Some(part) = state.first_non_finite() {
                let field = match part {
                    "pose" => names[0],
                    "object" => names[1],
                    _ => names[2],
                };
                return Err(FunnelError::NonFiniteExperience { index, field });
            }
        }
        for (field, v) in [("reward", e.reward), ("duration", e.duration)] {
            if !v.is_finite() {
                return Err(FunnelError::NonFiniteExperience { index, field });
            }
        }
        if e.duration < 0.0 {
            return Err(FunnelError::NegativeDuration {
                index,
                duration: e.duration,
            });
        }
    }
    Ok(layout)
}

/// A straight-line Cartesian skill: a goal pose in the task frame, plus an optional gripper
/// command (Sec. III-A).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skill {
    /// The skill's identifier.
    pub id: SkillId,
    /// Goal pose `g` in the task frame, same units and order as [`AugmentedState::pose`].
    pub goal: Vec<f64>,
    /// Gripper command (task-defined, e.g. 0 open, 1 closed), or `None` to keep it as it is.
    pub gripper: Option<f64>,
}
