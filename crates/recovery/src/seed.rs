//! Seeded random streams per (run, phase, episode) (docs/DECISIONS.md, section 10).
//!
//! Every random draw of a run comes from a stream whose seed is a hash of the run seed, the
//! phase, the episode and the purpose of the stream. Nothing depends on the order in which
//! episodes are run, so results are identical on any number of threads, and any episode can
//! be replayed on its own.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The phase of a run an episode belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Phase {
    /// Executing the demonstrated sequence to collect the exploratory data set.
    Exploration,
    /// Policy episodes with skill generation, the model updated after each.
    Training,
    /// Frozen evaluation at checkpoint `checkpoint` (0 = right after the initial model).
    Evaluation {
        /// Index of the checkpoint.
        checkpoint: usize,
    },
    /// Frozen evaluation of the demonstrated sequence (the baseline).
    DemoBaseline,
    /// Validation episodes of the model fitted by checkpoint `checkpoint`, which decide the
    /// model the checkpoint deploys ([`crate::TrainerParams::validation_episodes`]). Their
    /// environment stream is their own, so they never repeat an evaluation episode.
    Validation {
        /// Index of the checkpoint.
        checkpoint: usize,
    },
}

/// What a stream is used for inside one episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Stream {
    /// The seed handed to [`funnel_core::SkillEnvironment::reset`].
    Environment,
    /// The policy's draws (softmax, skill generation).
    Policy,
}

/// SplitMix64 finaliser: a well-mixed 64-bit hash step.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn combine(h: u64, v: u64) -> u64 {
    mix(h ^ mix(v))
}

/// The seed of one stream.
///
/// The environment seed of an evaluation episode does not depend on the checkpoint, so every
/// checkpoint (and the demonstration baseline) faces the same initial states and noise
/// streams (common random numbers: checkpoint differences are paired). The same holds for
/// validation episodes, on a stream of their own.
pub(crate) fn stream_seed(run: u64, phase: Phase, episode: usize, stream: Stream) -> u64 {
    let (tag, sub) = match (phase, stream) {
        (Phase::Exploration, _) => (1, 0),
        (Phase::Training, _) => (2, 0),
        (Phase::Evaluation { .. } | Phase::DemoBaseline, Stream::Environment) => (3, 0),
        (Phase::Evaluation { checkpoint }, Stream::Policy) => (4, checkpoint as u64),
        (Phase::DemoBaseline, Stream::Policy) => (5, 0),
        (Phase::Validation { .. }, Stream::Environment) => (6, 0),
        (Phase::Validation { checkpoint }, Stream::Policy) => (7, checkpoint as u64),
    };
    let s = match stream {
        Stream::Environment => 11,
        Stream::Policy => 12,
    };
    let mut h = mix(run);
    for v in [tag, sub, episode as u64, s] {
        h = combine(h, v);
    }
    h
}

/// The seed handed to [`funnel_core::SkillEnvironment::reset`] for episode `episode` of
/// `phase` in the run with seed `run`: the same value the trainer uses, so a tool that runs
/// episodes on its own (a calibration of the demonstration, a replay) sees the very same
/// initial states and noise.
pub fn environment_seed(run: u64, phase: Phase, episode: usize) -> u64 {
    stream_seed(run, phase, episode, Stream::Environment)
}

/// The environment seed and policy generator of one episode.
pub(crate) fn episode_streams(run: u64, phase: Phase, episode: usize) -> (u64, ChaCha8Rng) {
    (
        stream_seed(run, phase, episode, Stream::Environment),
        ChaCha8Rng::seed_from_u64(stream_seed(run, phase, episode, Stream::Policy)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_by_phase_episode_and_purpose() {
        let a = stream_seed(7, Phase::Training, 3, Stream::Policy);
        assert_ne!(a, stream_seed(7, Phase::Training, 4, Stream::Policy));
        assert_ne!(a, stream_seed(7, Phase::Training, 3, Stream::Environment));
        assert_ne!(a, stream_seed(7, Phase::Exploration, 3, Stream::Policy));
        assert_ne!(a, stream_seed(8, Phase::Training, 3, Stream::Policy));
        assert_eq!(a, stream_seed(7, Phase::Training, 3, Stream::Policy));
    }

    #[test]
    fn evaluation_environments_are_shared_across_checkpoints() {
        let e0 = stream_seed(
            1,
            Phase::Evaluation { checkpoint: 0 },
            5,
            Stream::Environment,
        );
        let e2 = stream_seed(
            1,
            Phase::Evaluation { checkpoint: 2 },
            5,
            Stream::Environment,
        );
        let demo = stream_seed(1, Phase::DemoBaseline, 5, Stream::Environment);
        assert_eq!(e0, e2);
        assert_eq!(e0, demo);
        let p0 = stream_seed(1, Phase::Evaluation { checkpoint: 0 }, 5, Stream::Policy);
        let p2 = stream_seed(1, Phase::Evaluation { checkpoint: 2 }, 5, Stream::Policy);
        assert_ne!(p0, p2);
    }
}
