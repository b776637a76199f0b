#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod baselines;
pub mod calibrate;
pub mod command;
pub mod figures;
pub mod filmstrip;
pub mod inspect;
pub mod layout;
pub mod log;
#[cfg(feature = "renderer")]
pub mod picture;
pub mod pictures;
pub mod protocol;
pub mod replay;
pub mod report;
pub mod run;
pub mod sweep;
pub mod task;

pub use funnel_core::error_chain;
