//! The environment trait: how the learning loop talks to a robot or a simulator.

use crate::{AugmentedState, Skill, StateLayout, Terminal};

/// What executing one skill produced.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// The augmented state after the skill (pose, object coordinates and the probe's `o_m`).
    pub next: AugmentedState,
    /// Reward `r = -d - [s' not in G] dt` (Sec. V-A).
    pub reward: f64,
    /// Time the skill took, probing included, seconds.
    pub duration: f64,
    /// Distance the end-effector travelled, cm.
    pub distance: f64,
    /// `Some` when the episode ended: goal reached or time limit.
    pub terminal: Option<Terminal>,
}

/// A robot (real or simulated) that executes skills and probes its contact mode.
///
/// Implement this for your own hardware or simulator; the `recovery` crate's trainer needs
/// nothing else. Every random draw inside an episode (action noise, initial state) must come
/// from the seed given to [`SkillEnvironment::reset`], so that an episode can be replayed.
pub trait SkillEnvironment {
    /// The error a failed skill or reset reports (e.g. a diverging simulation).
    type Error: std::error::Error + Send + Sync + 'static;

    /// Dimensions of the states this environment produces.
    fn layout(&self) -> StateLayout;

    /// Starts a new episode whose random draws all come from `seed`, and returns its initial
    /// augmented state (probed).
    fn reset(&mut self, seed: u64) -> Result<AugmentedState, Self::Error>;

    /// Executes `skill` from the current state (with the environment's action noise), probes
    /// the contact mode at the end, and reports the transition.
    fn execute(&mut self, skill: &Skill) -> Result<Transition, Self::Error>;
}
