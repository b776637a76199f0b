#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod calibrate;
pub mod inspect;
pub mod log;
pub mod task;
