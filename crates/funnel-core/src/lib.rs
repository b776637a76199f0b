#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod algorithm1;
pub mod chi2;
pub mod dbscan;
mod env;
mod error;
pub mod features;
mod gaussian;
pub mod migrate;
mod model;
mod params;
pub mod qfit;
mod state;
pub mod synthetic;

pub use env::{SkillEnvironment, Transition};
pub use error::{FunnelError, error_chain};
pub use gaussian::{Gaussian, GaussianData};
pub use model::{
    FitReport, Funnel, FunnelModel, MODEL_FORMAT_VERSION, QueryScratch, Region, RegionOrigin,
    softmax_draw,
};
pub use params::{
    FAIL_TIMEOUTS_FIELD, FunnelConfig, FunnelParams, GreedyCap, GreedyPrior, GreedyTimeouts,
    QUpdate, RETRY_VALUES_FIELD, SkillGate, WRITTEN_FIELDS, set_written_fields,
};
pub use state::{
    AugmentedState, Experience, MAX_STATE_DIM, Skill, SkillId, StateLayout, Terminal,
    validate_experiences,
};
