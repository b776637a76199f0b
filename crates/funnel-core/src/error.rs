//! The one error type of this crate.

use thiserror::Error;

/// Everything that can go wrong in `funnel-core`, with enough context to fix it.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum FunnelError {
    /// A hyperparameter is outside its valid range.
    #[error("invalid parameter `{field}` = {value}: {reason}")]
    InvalidParam {
        /// Name of the field, as spelled in a config file.
        field: &'static str,
        /// The offending value, formatted.
        value: String,
        /// What the valid range is.
        reason: &'static str,
    },
    /// A model was asked to learn from no experiences.
    #[error("no experiences to learn from: run at least one episode first")]
    EmptyExperiences,
    /// An experience holds a NaN or infinite number.
    #[error("experience {index}: `{field}` is not finite (NaN or infinite)")]
    NonFiniteExperience {
        /// Index of the experience in the slice that was passed in.
        index: usize,
        /// Which part of the experience (`z.pose`, `z_next.mode`, `reward`, ...).
        field: &'static str,
    },
    /// An experience's skill took a negative time.
    #[error("experience {index}: `duration` is {duration} s; a skill's duration is >= 0")]
    NegativeDuration {
        /// Index of the experience in the slice that was passed in.
        index: usize,
        /// The duration given.
        duration: f64,
    },
    /// The augmented state has more entries than the model can use.
    #[error(
        "the state has {pose} pose, {object} object and {mode} contact-mode entries, {} in all; \
         the limit is {limit} (every region holds a full covariance of the state's size)",
        pose + object + mode
    )]
    StateTooLarge {
        /// Pose entries.
        pose: usize,
        /// Object entries.
        object: usize,
        /// Contact-mode entries.
        mode: usize,
        /// [`crate::MAX_STATE_DIM`].
        limit: usize,
    },
    /// An experience's vectors do not have the dimensions of the first experience (or the model).
    #[error("experience {index}: `{field}` has {found} entries, expected {expected}")]
    DimensionMismatch {
        /// Index of the experience in the slice that was passed in.
        index: usize,
        /// Which part of the experience.
        field: &'static str,
        /// Dimension the model or the first experience uses.
        expected: usize,
        /// Dimension found.
        found: usize,
    },
    /// A query state does not have the layout of the model's experiences.
    #[error(
        "query state: {} pose, {} object and {} contact-mode entries; the model was learned on \
         {} pose, {} object and {} (a model of another task?)",
        found.pose, found.object, found.mode, expected.pose, expected.object, expected.mode
    )]
    StateLayoutMismatch {
        /// The query state's layout.
        found: crate::StateLayout,
        /// The model's layout.
        expected: crate::StateLayout,
    },
    /// A state handed to a query holds a NaN or infinite number.
    #[error("query state: `{field}` is not finite (NaN or infinite)")]
    NonFiniteState {
        /// Which part of the state.
        field: &'static str,
    },
    /// A covariance matrix could not be factored.
    #[error(
        "covariance of {context} is not positive definite: raise `cov_floor_pose` / `cov_floor_mode`"
    )]
    NotPositiveDefinite {
        /// What the covariance belongs to.
        context: String,
    },
    /// Gaussian samples or parameters are unusable.
    #[error("invalid Gaussian: {reason}")]
    InvalidGaussian {
        /// What is wrong.
        reason: String,
    },
    /// The Q update produced a non-finite value.
    #[error(
        "Q fitting diverged at sweep {sweep} (non-finite value): lower `alpha` or use `q_update: BatchAverage`"
    )]
    QDiverged {
        /// Sweep at which the first non-finite value appeared.
        sweep: usize,
    },
    /// A model file could not be parsed.
    #[error("model file, line {line}, column {col}: {message}")]
    ModelParse {
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        col: usize,
        /// The parser's message.
        message: String,
    },
    /// A model file was written by an incompatible (newer) version of this crate.
    #[error(
        "model file has format version {found}, this build reads versions 1 to {expected}: \
         written by a newer build, read it with that build"
    )]
    UnsupportedVersion {
        /// Version found in the file.
        found: u32,
        /// Newest version this build reads.
        expected: u32,
    },
    /// A model file parsed but its content is inconsistent.
    #[error("invalid model: {reason}")]
    InvalidModel {
        /// What is inconsistent.
        reason: String,
    },
    /// Writing a model failed to serialise.
    #[error("could not serialise model: {message}")]
    Serialise {
        /// The serialiser's message.
        message: String,
    },
}

/// `e` and its sources on one line, each joined by `: ` (a source whose text the message
/// before it already ends with is left out, so nothing is said twice): how the command line
/// and the Python package report an error.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let part = s.to_string();
        if !text.ends_with(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
        source = s.source();
    }
    text
}
