//! Helpers shared by the hand-made-experience tests.

/// Deterministic jitter in [-0.1, 0.1] cm.
pub fn jit(k: usize, i: usize) -> f64 {
    ((k * 7 + i * 3) % 5) as f64 * 0.05 - 0.1
}

/// The 2-D pose `p` with jitter.
pub fn jittered(p: [f64; 2], k: usize, i: usize) -> Vec<f64> {
    vec![p[0] + jit(k, i), p[1] + jit(k, i + 1)]
}

/// A demonstration of skills to `goals` (skill `k` goes to `goals[k]`, no gripper).
pub fn library(goals: &[[f64; 2]]) -> recovery::SkillLibrary {
    use funnel_core::{Skill, SkillId};
    recovery::SkillLibrary::from_demonstration(
        goals
            .iter()
            .enumerate()
            .map(|(k, g)| Skill {
                id: SkillId(k as u32),
                goal: g.to_vec(),
                gripper: None,
            })
            .collect(),
    )
    .expect("a demonstration of distinct ids")
}
