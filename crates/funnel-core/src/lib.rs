#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod algorithm1;
pub mod chi2;
pub mod dbscan;
mod env;
mod error;
pub mod features;
mod gaussian;
mod greedy;
pub mod migrate;
mod model;
mod params;
mod policy;
mod qfit;
mod state;
pub mod synthetic;
mod weights;

pub use env::{SkillEnvironment, Transition};
pub use error::{FunnelError, error_chain};
pub use gaussian::{Gaussian, GaussianData};
pub use model::{
    FitReport, Funnel, FunnelModel, MODEL_FORMAT_VERSION, QueryScratch, Region, RegionOrigin,
    softmax_draw,
};
pub use params::{
    FunnelConfig, FunnelParams, QUpdate, RETIRED_FUNNEL_FIELDS, SkillGate, WEIGHT_FLOOR,
};
pub use policy::GreedyPolicy;
pub use qfit::QFitReport;
pub use state::{
    AugmentedState, Experience, MAX_STATE_DIM, Skill, SkillId, StateLayout, Terminal,
    validate_experiences,
};
