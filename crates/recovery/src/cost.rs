//! What the robot executed while it learned: the cost of a run in robot time.

use serde::{Deserialize, Serialize};

use crate::{EpisodeEnd, EpisodeRecord, Trainer};

/// The robot's executions while learning, up to a checkpoint: the exploration, the training
/// episodes before it and every validation up to and including its own. The evaluations
/// (the protocol's measurement, not the robot's learning) are not counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotCost {
    /// Exploration episodes (the demonstration).
    pub exploration: usize,
    /// Training episodes.
    pub training: usize,
    /// Validation episodes.
    pub validation: usize,
    /// Skill executions that did not end their episode: each is followed by a probe of the
    /// contact constraints (docs/YOUR_ROBOT.md, the timing rules).
    pub probes: usize,
    /// Simulated (or real) robot time of those episodes: the skills' durations, probes
    /// included, resets not, seconds.
    pub robot_time_s: f64,
}

impl RobotCost {
    /// Episodes in all: exploration, training and validation.
    pub fn episodes(&self) -> usize {
        self.exploration + self.training + self.validation
    }

    fn add(&mut self, records: &[EpisodeRecord]) {
        for r in records {
            let last_ends = matches!(r.end, EpisodeEnd::Goal | EpisodeEnd::Timeout);
            self.probes += r.skills.len().saturating_sub(usize::from(last_ends));
            self.robot_time_s += r.duration;
        }
    }
}

impl Trainer {
    /// What the robot executed to learn the model of checkpoint `checkpoint` and decide its
    /// deployment; `None` for a checkpoint not yet evaluated.
    pub fn robot_cost(&self, checkpoint: usize) -> Option<RobotCost> {
        let c = self.checkpoints().get(checkpoint)?;
        let training = &self.training()[..c.training_episodes.min(self.training().len())];
        let mut cost = RobotCost {
            exploration: self.exploration().len(),
            training: training.len(),
            ..RobotCost::default()
        };
        cost.add(self.exploration());
        cost.add(training);
        for v in self.checkpoints()[..=checkpoint]
            .iter()
            .filter_map(|c| c.validation.as_ref())
        {
            cost.validation += v.episodes.len();
            cost.add(&v.episodes);
        }
        Some(cost)
    }
}
