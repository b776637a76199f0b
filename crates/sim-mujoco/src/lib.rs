#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod config;
pub mod error;
pub mod frame;
mod linalg;
#[cfg(feature = "renderer")]
pub mod render;
pub mod reward;
pub mod robot;
pub mod world;

pub use config::{GripperParams, ImpedanceParams, Integrator, SimConfig, SimParams, SkillParams};
pub use contact_probe::{ProbeParams, ProbeResult};
pub use error::{ConfigError, Divergence, LoadError, SimError};
pub use frame::TaskFrame;
pub use reward::{DistanceUnit, TimeBudget, reward};
pub use robot::{FloatingEe, FloatingParams, Robot, Sawyer, SawyerParams};
pub use world::{
    GripperCommand, GripperReading, Health, Observation, Pose, ProbeOutcome, Skill, SkillOutcome,
    State, StepTally, Stop, World,
};

/// MuJoCo's version string (the linked library's).
pub fn mujoco_version() -> &'static str {
    mujoco_rs::mujoco_version()
}

/// Path of the collision-only Sawyer model shipped in `assets/sawyer/` (absolute, from this
/// crate's location in the workspace).
pub fn sawyer_xml_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/sawyer/sawyer.xml")
}

#[cfg(test)]
mod tests {
    #[test]
    fn linked_mujoco_is_the_pinned_version() {
        assert_eq!(super::mujoco_version(), "3.17.0");
    }
}
