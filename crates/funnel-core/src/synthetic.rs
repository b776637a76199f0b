//! Synthetic chain tasks: experiences with known structure for tests, benchmarks and
//! examples, generated without any simulator.
//!
//! The chain has `skills` nodes 10 cm apart along x. Skill `k` moves from node `k` to node
//! `k + 1` with 1 cm Gaussian noise; with probability `error_rate` it ends instead at an
//! error state: same pose as the nominal end but blocked contact (`o_m = 0.1` along x), from
//! which skill `k` (re-executed) leaves it stuck. The last skill reaches the goal.

use rand::{Rng, RngExt};

use crate::{AugmentedState, Experience, SkillId, Terminal};

/// Shape of a synthetic chain task.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainSpec {
    /// Number of skills (nodes of the chain).
    pub skills: usize,
    /// End-effector pose coordinates (at least 1).
    pub pose_dim: usize,
    /// Object coordinates.
    pub object_dim: usize,
    /// Contact-mode entries (at least 1).
    pub mode_dim: usize,
    /// Chance that a skill ends in the blocked error state.
    pub error_rate: f64,
    /// Standard deviation of the pose noise, cm.
    pub noise: f64,
}

impl Default for ChainSpec {
    /// 10 skills, 8-dimensional `z` (pose 4, object 1, mode 3), 20% errors, 1 cm noise.
    fn default() -> Self {
        Self {
            skills: 10,
            pose_dim: 4,
            object_dim: 1,
            mode_dim: 3,
            error_rate: 0.2,
            noise: 1.0,
        }
    }
}

fn gauss<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // Box-Muller; avoids a dependency on rand_distr in the library.
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl ChainSpec {
    fn state<R: Rng + ?Sized>(&self, node: usize, blocked: bool, rng: &mut R) -> AugmentedState {
        let pose = (0..self.pose_dim)
            .map(|k| if k == 0 { 10.0 * node as f64 } else { 0.0 } + self.noise * gauss(rng))
            .collect();
        let object = (0..self.object_dim).map(|_| 0.1 * gauss(rng)).collect();
        let mode = (0..self.mode_dim)
            .map(|k| if blocked && k == 0 { 0.1 } else { 1.0 } + 0.03 * gauss(rng))
            .collect();
        AugmentedState::new(pose, object, mode)
    }

    /// `n` experiences, spread evenly over the skills, from the random stream `rng`.
    pub fn experiences<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Vec<Experience> {
        (0..n)
            .map(|t| {
                let k = t % self.skills;
                let from_error = rng.random::<f64>() < self.error_rate;
                let z = self.state(k, from_error && k > 0, rng);
                let (z_next, reward, terminal) = if from_error && k > 0 {
                    (self.state(k, true, rng), -3.0, None)
                } else if rng.random::<f64>() < self.error_rate {
                    (self.state(k + 1, true, rng), -2.0, None)
                } else if k + 1 == self.skills {
                    (self.state(k + 1, false, rng), -1.0, Some(Terminal::Goal))
                } else {
                    (self.state(k + 1, false, rng), -1.0, None)
                };
                Experience {
                    z,
                    skill: SkillId(k as u32),
                    reward,
                    z_next,
                    duration: 1.0,
                    terminal,
                }
            })
            .collect()
    }
}
