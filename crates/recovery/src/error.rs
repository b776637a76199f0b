//! The one error type of this crate.

use funnel_core::FunnelError;
use thiserror::Error;

/// Everything that can go wrong in `recovery`, with enough context to fix it.
///
/// A skill that fails inside the environment (a diverged simulation, a robot fault) is *not*
/// an error of the loop: it ends that episode as a recorded failure
/// ([`crate::EpisodeEnd::EnvironmentError`]). These variants are for problems that make the
/// run itself impossible to continue.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RecoveryError {
    /// A trainer parameter is outside its valid range.
    #[error("invalid parameter `{field}` = {value}: {reason}")]
    InvalidParam {
        /// Name of the field, as spelled in a config file.
        field: &'static str,
        /// The offending value, formatted.
        value: String,
        /// What the valid range is.
        reason: &'static str,
    },
    /// The demonstrated skill sequence is unusable.
    #[error("invalid demonstration, skill {index}: {reason}")]
    InvalidDemonstration {
        /// Position of the offending skill in the demonstration.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// Learning or querying the funnel model failed (the source says which parameter to
    /// change).
    #[error("funnel model")]
    Model(#[from] FunnelError),
    /// Exploration produced no experience at all (every reset or first skill failed).
    #[error(
        "exploration produced no experiences: every episode failed at reset or at its first \
         skill; check the environment (see the recorded episode ends)"
    )]
    NoExperiences,
    /// A saved run or skill library could not be parsed.
    #[error("{what}, line {line}, column {col}: {message}")]
    Parse {
        /// What was being read (`run state`, `skill library`).
        what: &'static str,
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        col: usize,
        /// The parser's message.
        message: String,
    },
    /// The environment factory could not build an environment (for an evaluation worker, or
    /// the one [`crate::Trainer::run`] uses).
    #[error("the environment factory failed")]
    Factory {
        /// The factory's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// An [`crate::EpisodeHook`] failed; the episode was abandoned.
    #[error("episode hook failed at step {step} (0 = after the reset)")]
    Hook {
        /// Skills executed when it failed.
        step: usize,
        /// The hook's error.
        source: crate::HookError,
    },
    /// A saved run or skill library parsed but is inconsistent.
    #[error("invalid {what}: {reason}")]
    Invalid {
        /// What was being read.
        what: &'static str,
        /// What is inconsistent.
        reason: String,
    },
    /// Serialising a run or a library failed.
    #[error("could not serialise {what}: {message}")]
    Serialise {
        /// What was being written.
        what: &'static str,
        /// The serialiser's message.
        message: String,
    },
}

pub(crate) fn parse_error(what: &'static str, e: ron::error::SpannedError) -> RecoveryError {
    RecoveryError::Parse {
        what,
        line: e.span.start.line,
        col: e.span.start.col,
        message: e.code.to_string(),
    }
}

pub(crate) fn ser_error(what: &'static str, e: ron::Error) -> RecoveryError {
    RecoveryError::Serialise {
        what,
        message: e.to_string(),
    }
}
