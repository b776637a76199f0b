#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod baseline;
mod config;
mod cost;
mod episode;
mod error;
pub mod formats;
mod graph;
pub mod heuristic;
mod library;
mod seed;
pub mod toy;
mod trainer;

pub use baseline::{EpisodeSlot, RetryRule, run_demonstration_with_retries};
pub use config::{
    MAX_COUNT, MOVED_FROM_FUNNEL, RETIRED_TRAINER_FIELDS, TrainerConfig, TrainerParams,
    funnel_without_moved, moved_message,
};
pub use cost::RobotCost;
pub use episode::{EpisodeEnd, EpisodeHook, EpisodeRecord, HookError, run_demonstration};
pub use error::RecoveryError;
pub use formats::RUN_FORMAT_VERSION;
pub use graph::{Node, SuccessorGraph};
pub use heuristic::{Candidate, CandidateReport, Proposal, Rejection};
pub use library::{LIBRARY_FORMAT_VERSION, RecoveryRule, SkillLibrary, SkillOrigin};
pub use seed::{Phase, environment_seed};
pub use trainer::{Checkpoint, Evaluation, Event, NoObserver, Observer, Step, Trainer};
