#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod calibrate;
pub mod figures;
pub mod inspect;
pub mod log;
#[cfg(feature = "renderer")]
pub mod picture;
pub mod protocol;
pub mod report;
pub mod sweep;
pub mod task;
