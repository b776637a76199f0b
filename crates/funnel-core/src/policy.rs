//! The deployed policy: the greedy choice over a model's greedy values, with the episode's
//! memory of what it executed ([`GreedyPolicy`]).

use std::borrow::Borrow;

use crate::model::best_skill;
use crate::{AugmentedState, FunnelError, FunnelModel, QueryScratch, SkillId};

/// The policy the trainer evaluates, validates and deploys, for a robot to run: at each
/// state the skill of the largest greedy value among those the model's gate allows (ties:
/// the lowest id), where a skill this episode already executed from the current region is
/// valued by that funnel's retry value ([`crate::Funnel::q_retries`],
/// `FunnelParams::greedy_retry_values`). It remembers, per (region, skill), how often it
/// chose the skill in the current episode; [`GreedyPolicy::reset`] starts a new one.
///
/// `M` is the model or a reference to it: `GreedyPolicy<&FunnelModel>` borrows
/// ([`FunnelModel::policy`]), `GreedyPolicy<FunnelModel>` owns.
///
/// ```
/// # use funnel_core::{FunnelModel, GreedyPolicy};
/// # fn run(model: &FunnelModel, start: funnel_core::AugmentedState) -> Result<(), funnel_core::FunnelError> {
/// let mut policy = model.policy();
/// policy.reset(); // a new episode
/// let skill = policy.select(&start)?; // execute it, probe, select again from the new state
/// # let _ = skill; Ok(()) }
/// ```
#[derive(Clone, Debug)]
pub struct GreedyPolicy<M: Borrow<FunnelModel> = FunnelModel> {
    model: M,
    /// (region, skill, times chosen from that region) in this episode.
    tries: Vec<(usize, SkillId, usize)>,
    scratch: QueryScratch,
}

impl<M: Borrow<FunnelModel>> GreedyPolicy<M> {
    /// The policy of `model`, at the start of an episode.
    pub fn new(model: M) -> Self {
        Self {
            model,
            tries: Vec::new(),
            scratch: QueryScratch::default(),
        }
    }

    /// The model it ranks skills with.
    pub fn model(&self) -> &FunnelModel {
        self.model.borrow()
    }

    /// Forgets the episode's tries: call it before every episode.
    pub fn reset(&mut self) {
        self.tries.clear();
    }

    /// How often this episode chose `skill` from `region`.
    pub fn tries(&self, region: usize, skill: SkillId) -> usize {
        tries_of(&self.tries, region, skill)
    }

    /// The values [`GreedyPolicy::select`] ranks at `z`, for every skill the gate allows,
    /// ascending by skill id (the episode's tries are not changed).
    ///
    /// # Errors
    /// A state of another layout or with a non-finite entry.
    pub fn values(&mut self, z: &AugmentedState) -> Result<&[(SkillId, f64)], FunnelError> {
        let Self {
            model,
            tries,
            scratch,
        } = self;
        let tries = &*tries;
        let model: &FunnelModel = (*model).borrow();
        model.greedy_values_after(z, |r, s| tries_of(tries, r, s), scratch)
    }

    /// The skill to execute at `z`, counted as one more try of it from `z`'s region; `None`
    /// if the model has no funnels.
    ///
    /// # Errors
    /// A state of another layout or with a non-finite entry.
    pub fn select(&mut self, z: &AugmentedState) -> Result<Option<SkillId>, FunnelError> {
        let pick = best_skill(self.values(z)?);
        let region = self.scratch.last_region();
        if let Some(skill) = pick {
            match self
                .tries
                .iter_mut()
                .find(|(r, s, _)| *r == region && *s == skill)
            {
                Some(entry) => entry.2 += 1,
                None => self.tries.push((region, skill, 1)),
            }
        }
        Ok(pick)
    }
}

fn tries_of(tries: &[(usize, SkillId, usize)], region: usize, skill: SkillId) -> usize {
    tries
        .iter()
        .find(|(r, s, _)| *r == region && *s == skill)
        .map_or(0, |t| t.2)
}

impl FunnelModel {
    /// The deployed policy over this model, borrowing it ([`GreedyPolicy`]).
    pub fn policy(&self) -> GreedyPolicy<&FunnelModel> {
        GreedyPolicy::new(self)
    }
}
