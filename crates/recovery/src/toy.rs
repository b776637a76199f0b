//! A pure-Rust toy environment with a known task graph (no simulator needed).
//!
//! A point end-effector moves in a plane (cm) along straight lines towards each skill's goal
//! plus 1 cm Gaussian action noise, and stops at the first wall it meets. After every skill
//! it "probes" its contact mode: `o_m = (o_x, o_y)`, about 1 along an axis that is free and
//! about 0.05 along one blocked by a touching wall (Sec. III-A's `diag(A)`).
//!
//! ```text
//!   y
//!  15 |                                              * (33, 15) goal G: x >= 28, y >= 8
//!  10 A (detour)
//!   9 |           +-----------------------+
//!     |           |    block x 12..31     |
//!   5 |           +-----------------------+          |
//!   0 S ----------------- B ------d2------|------->  | C      wall x = 35, y -5..5
//!     |                            post P |E         |
//!  -5 |                      x = 25, y -5..-0.6      |
//!     0           12      15         25          31  35
//! ```
//!
//! The demonstration is `d0: S -> A (0, 10)`, `d1: A -> B (15, 0)`, `d2: B -> C` (aimed at
//! (40, 0), stopped by the wall at x = 35), `d3: C -> (33, 15)` into the goal. Its known
//! structure:
//!
//! - **Redundant step.** The detour through A is unnecessary: a skill from S straight to B
//!   (a *skip* to S's successor's successor) does the same in half the time.
//! - **Error branch.** When `d2` passes below y = -0.6 at x = 25 (about one time in five) it
//!   catches on the post P and stops at E, pressed against it. From E every demonstrated skill
//!   that moves in +x is blocked, so the demonstration fails; a skill back to B (a *backtrack*
//!   to E's predecessor) frees the robot, and `d2` can be retried.
//!
//! The block over the corridor leaves no straight line from S or B into the goal (a skill
//! fired from the wrong place gets stuck under it), so a policy that selects skills where
//! they were never tried fails, as in the paper's maze.
//!
//! Reward `r = -d - [s' not in G] dt` with `d` in metres and `dt` in seconds; a skill moves
//! at 10 cm/s, a blocked skill pushes for 2 s before it settles, every probe takes 1 s, and
//! the episode ends after 30 s.

use funnel_core::{
    AugmentedState, Skill, SkillEnvironment, SkillId, StateLayout, Terminal, Transition,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// An axis-aligned wall segment (the point robot cannot cross it).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Wall {
    /// `x = at` for `y` in `[from, to]`.
    Vertical {
        /// Its x coordinate, cm.
        at: f64,
        /// Lower end, cm.
        from: f64,
        /// Upper end, cm.
        to: f64,
    },
    /// `y = at` for `x` in `[from, to]`.
    Horizontal {
        /// Its y coordinate, cm.
        at: f64,
        /// Left end, cm.
        from: f64,
        /// Right end, cm.
        to: f64,
    },
}

/// Parameters of the toy task (defaults: the task described in the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ToyParams {
    /// Standard deviation of the Gaussian noise added to each goal coordinate, cm.
    pub action_noise: f64,
    /// Standard deviation of the initial position around the origin, cm.
    pub start_noise: f64,
    /// Standard deviation of the noise on each contact-mode entry.
    pub mode_noise: f64,
    /// Speed of a straight-line move, cm/s.
    pub speed: f64,
    /// Time a blocked move pushes before it settles, s.
    pub stuck_time: f64,
    /// Duration of the contact probe after every skill, s.
    pub probe_time: f64,
    /// Episode time limit, s.
    pub time_limit: f64,
    /// The walls.
    pub walls: Vec<Wall>,
    /// The goal region: `x >= goal_min[0]` and `y >= goal_min[1]`.
    pub goal_min: [f64; 2],
}

impl Default for ToyParams {
    fn default() -> Self {
        Self {
            action_noise: 1.0,
            start_noise: 0.3,
            mode_noise: 0.02,
            speed: 10.0,
            stuck_time: 2.0,
            probe_time: 1.0,
            time_limit: 30.0,
            walls: vec![
                // The post that catches d2 (the error branch).
                Wall::Vertical {
                    at: 25.0,
                    from: -5.0,
                    to: -0.6,
                },
                // The wall that stops d2 at C.
                Wall::Vertical {
                    at: 35.0,
                    from: -5.0,
                    to: 5.0,
                },
                // A block over the corridor, x in [12, 31], y in [5, 9]: no straight line
                // from S or B into the goal.
                Wall::Horizontal {
                    at: 5.0,
                    from: 12.0,
                    to: 31.0,
                },
                Wall::Horizontal {
                    at: 9.0,
                    from: 12.0,
                    to: 31.0,
                },
                Wall::Vertical {
                    at: 12.0,
                    from: 5.0,
                    to: 9.0,
                },
                Wall::Vertical {
                    at: 31.0,
                    from: 5.0,
                    to: 9.0,
                },
            ],
            goal_min: [28.0, 8.0],
        }
    }
}

/// How far from a wall a stopped robot rests, cm.
const STANDOFF: f64 = 0.05;
/// A wall within this distance blocks the probe along its normal, cm.
const TOUCH: f64 = 2.0 * STANDOFF;

/// The toy task's demonstrated sequence (4 skills: detour, to B, to C, into the goal).
pub fn demonstration() -> Vec<Skill> {
    [[0.0, 10.0], [15.0, 0.0], [40.0, 0.0], [33.0, 15.0]]
        .into_iter()
        .enumerate()
        .map(|(k, g)| Skill {
            id: SkillId(k as u32),
            goal: g.to_vec(),
            gripper: None,
        })
        .collect()
}

/// The toy environment: implements [`SkillEnvironment`] (it never fails).
#[derive(Clone, Debug)]
pub struct ToyEnv {
    params: ToyParams,
    rng: ChaCha8Rng,
    pos: [f64; 2],
    elapsed: f64,
}

impl Default for ToyEnv {
    fn default() -> Self {
        Self::new(ToyParams::default())
    }
}

/// The toy environment never fails; the type exists for the trait (tests construct it to
/// stand for a failing factory).
#[derive(Debug, thiserror::Error)]
#[error("the toy environment cannot fail")]
pub struct ToyError;

impl ToyEnv {
    /// A factory for the trainer: a default toy environment (never fails).
    pub fn factory() -> Result<ToyEnv, ToyError> {
        Ok(ToyEnv::default())
    }

    /// A toy environment with the given parameters.
    pub fn new(params: ToyParams) -> Self {
        Self {
            params,
            rng: ChaCha8Rng::seed_from_u64(0),
            pos: [0.0, 0.0],
            elapsed: 0.0,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &ToyParams {
        &self.params
    }

    /// Current position, cm.
    pub fn position(&self) -> [f64; 2] {
        self.pos
    }

    /// Whether a position is in the goal region.
    pub fn in_goal(&self, p: [f64; 2]) -> bool {
        p[0] >= self.params.goal_min[0] && p[1] >= self.params.goal_min[1]
    }

    fn normal(&mut self, sd: f64) -> f64 {
        match Normal::new(0.0, sd) {
            Ok(n) => n.sample(&mut self.rng),
            Err(_) => 0.0,
        }
    }

    /// Moves from the current position towards `target`, stopping at the first wall.
    /// Returns the distance travelled and whether a wall stopped the move.
    fn move_to(&mut self, target: [f64; 2]) -> (f64, bool) {
        let p = self.pos;
        let d = [target[0] - p[0], target[1] - p[1]];
        let mut first: Option<(f64, [f64; 2])> = None;
        for w in &self.params.walls {
            // (axis of the wall normal, its coordinate, extent along the other axis)
            let (axis, at, from, to) = match *w {
                Wall::Vertical { at, from, to } => (0, at, from, to),
                Wall::Horizontal { at, from, to } => (1, at, from, to),
            };
            let other = 1 - axis;
            if d[axis] == 0.0 {
                continue;
            }
            let s = (at - p[axis]) / d[axis];
            if !(0.0..=1.0).contains(&s) {
                continue;
            }
            let c = p[other] + s * d[other];
            if c < from || c > to {
                continue;
            }
            if first.is_none_or(|(f, _)| s < f) {
                let mut stop = [0.0; 2];
                if (p[axis] - at).abs() <= TOUCH {
                    // Already pressed against this wall: friction holds the robot in place.
                    stop = p;
                } else {
                    stop[axis] = at - STANDOFF * d[axis].signum();
                    stop[other] = c;
                }
                first = Some((s, stop));
            }
        }
        let (end, blocked) = match first {
            Some((_, stop)) => (stop, true),
            None => (target, false),
        };
        let dist = ((end[0] - p[0]).powi(2) + (end[1] - p[1]).powi(2)).sqrt();
        self.pos = end;
        (dist, blocked)
    }

    /// The probed contact mode at the current position.
    fn probe(&mut self) -> Vec<f64> {
        let mut mode = vec![1.0, 1.0];
        for w in &self.params.walls {
            let (axis, at, from, to) = match *w {
                Wall::Vertical { at, from, to } => (0, at, from, to),
                Wall::Horizontal { at, from, to } => (1, at, from, to),
            };
            let c = self.pos[1 - axis];
            if (self.pos[axis] - at).abs() <= TOUCH && c >= from && c <= to {
                mode[axis] = 0.05;
            }
        }
        let sd = self.params.mode_noise;
        for m in &mut mode {
            *m += self.normal(sd);
        }
        mode
    }

    fn state(&mut self) -> AugmentedState {
        let mode = self.probe();
        AugmentedState::new(self.pos.to_vec(), Vec::new(), mode)
    }
}

impl SkillEnvironment for ToyEnv {
    type Error = ToyError;

    fn layout(&self) -> StateLayout {
        StateLayout {
            pose: 2,
            object: 0,
            mode: 2,
        }
    }

    fn reset(&mut self, seed: u64) -> Result<AugmentedState, ToyError> {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        let sd = self.params.start_noise;
        self.pos = [self.normal(sd), self.normal(sd)];
        self.elapsed = 0.0;
        Ok(self.state())
    }

    fn execute(&mut self, skill: &Skill) -> Result<Transition, ToyError> {
        let sd = self.params.action_noise;
        let gx = skill.goal.first().copied().unwrap_or(0.0) + self.normal(sd);
        let gy = skill.goal.get(1).copied().unwrap_or(0.0) + self.normal(sd);
        let (distance, blocked) = self.move_to([gx, gy]);
        let mut duration = distance / self.params.speed + self.params.probe_time;
        if blocked {
            duration += self.params.stuck_time;
        }
        self.elapsed += duration;
        let next = self.state();
        let goal = self.in_goal(self.pos);
        let reward = -distance / 100.0 - if goal { 0.0 } else { duration };
        let terminal = Terminal::after(goal, self.elapsed, self.params.time_limit);
        Ok(Transition {
            next,
            reward,
            duration,
            distance,
            terminal,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_demo(seed: u64) -> (bool, [f64; 2]) {
        let mut env = ToyEnv::default();
        env.reset(seed).unwrap();
        for s in demonstration() {
            let t = env.execute(&s).unwrap();
            if t.terminal == Some(Terminal::Goal) {
                return (true, env.position());
            }
        }
        (false, env.position())
    }

    #[test]
    fn demonstration_succeeds_most_of_the_time_and_fails_at_the_post() {
        let results: Vec<_> = (0..400).map(run_demo).collect();
        let ok = results.iter().filter(|r| r.0).count() as f64 / 400.0;
        assert!((0.65..0.9).contains(&ok), "demo success {ok}");
        // Most failures end pressed against the post.
        let at_post = results
            .iter()
            .filter(|r| !r.0 && (r.1[0] - 24.95).abs() < 1e-9)
            .count();
        let failures = results.iter().filter(|r| !r.0).count();
        assert!(
            at_post * 10 >= failures * 7,
            "{at_post} of {failures} at the post"
        );
    }

    #[test]
    fn blocked_moves_stop_at_the_wall_and_probe_contact() {
        let mut env = ToyEnv::new(ToyParams {
            action_noise: 0.0,
            start_noise: 0.0,
            mode_noise: 0.0,
            ..ToyParams::default()
        });
        env.reset(1).unwrap();
        let go = |g: [f64; 2]| Skill {
            id: SkillId(0),
            goal: g.to_vec(),
            gripper: None,
        };
        let t = env.execute(&go([40.0, -2.0])).unwrap();
        assert!((env.position()[0] - 24.95).abs() < 1e-12);
        assert_eq!(t.next.mode, vec![0.05, 1.0]);
        // Pushing on in +x does not move at all; backing off does.
        let before = env.position();
        let t = env.execute(&go([40.0, 10.0])).unwrap();
        assert_eq!(t.distance, 0.0);
        assert_eq!(env.position(), before);
        env.execute(&go([15.0, 0.0])).unwrap();
        assert_eq!(env.position(), [15.0, 0.0]);
    }

    #[test]
    fn reset_seed_determines_the_episode() {
        assert_eq!(run_demo(42), run_demo(42));
        assert_ne!(run_demo(42).1, run_demo(43).1);
    }
}
