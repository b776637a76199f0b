//! Reward and time accounting of the paper (Sec. V-A): `r = -d - [s not in G] dt`, and the
//! episode's time limit, which probing counts toward.

use serde::{Deserialize, Serialize};

/// The unit `d` is expressed in before it enters the reward (the paper does not say).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum DistanceUnit {
    /// Metres: `d` and `dt` are then of similar size (5 cm/s moves), time dominates.
    Metre,
    /// Centimetres, the learning code's length unit: distance dominates (5 per second).
    Centimetre,
}

/// The reward of one skill execution: `-d - [not in goal] dt`, with the distance travelled
/// `distance_cm` converted to `unit`, and `duration_s` the skill's duration (pass the probe's
/// time in too if it should be penalised; see docs/SIMULATION.md).
pub fn reward(distance_cm: f64, duration_s: f64, in_goal: bool, unit: DistanceUnit) -> f64 {
    let d = match unit {
        DistanceUnit::Metre => distance_cm / 100.0,
        DistanceUnit::Centimetre => distance_cm,
    };
    -d - if in_goal { 0.0 } else { duration_s }
}

/// An episode's simulated-time budget (paper: 60 s). Skills and probes both charge it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimeBudget {
    limit_s: f64,
    used_s: f64,
}

impl TimeBudget {
    /// The paper's limit, 60 s.
    pub const PAPER_LIMIT_S: f64 = 60.0;

    /// A fresh budget of `limit_s` seconds.
    pub fn new(limit_s: f64) -> Self {
        Self {
            limit_s,
            used_s: 0.0,
        }
    }

    /// Charges `seconds` (a skill's or a probe's duration).
    pub fn charge(&mut self, seconds: f64) {
        self.used_s += seconds;
    }

    /// Seconds used so far.
    pub fn used_s(&self) -> f64 {
        self.used_s
    }

    /// Seconds left (never negative); pass it as the next skill's budget.
    pub fn remaining_s(&self) -> f64 {
        (self.limit_s - self.used_s).max(0.0)
    }

    /// Whether the limit is reached (the episode ends).
    pub fn is_exhausted(&self) -> bool {
        self.used_s >= self.limit_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reward_by_hand() {
        // 10 cm in 2 s, not in the goal: -0.1 - 2 in metres, -10 - 2 in centimetres.
        assert!((reward(10.0, 2.0, false, DistanceUnit::Metre) + 2.1).abs() < 1e-12);
        assert!((reward(10.0, 2.0, false, DistanceUnit::Centimetre) + 12.0).abs() < 1e-12);
        assert!((reward(10.0, 2.0, true, DistanceUnit::Metre) + 0.1).abs() < 1e-12);
    }

    #[test]
    fn budget_counts_skills_and_probes() {
        let mut b = TimeBudget::new(TimeBudget::PAPER_LIMIT_S);
        b.charge(2.5);
        b.charge(1.5);
        assert_eq!(b.remaining_s(), 56.0);
        b.charge(100.0);
        assert!(b.is_exhausted() && b.remaining_s() == 0.0);
    }
}
