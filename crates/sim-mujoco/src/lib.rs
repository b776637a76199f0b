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
mod walls;
pub mod world;

pub use config::{GripperParams, ImpedanceParams, Integrator, SimConfig, SimParams, SkillParams};
pub use contact_probe::{ProbeError, ProbeParams, ProbeResult};
pub use error::{ConfigError, Divergence, LoadError, SimError};
pub use frame::TaskFrame;
pub use reward::{DistanceUnit, TimeBudget, reward};
pub use robot::{FloatingEe, FloatingParams, Robot, Sawyer, SawyerParams};
pub use walls::WallBox;
pub use world::{
    GripperCommand, GripperReading, Health, Observation, Pose, ProbeOutcome, Skill, SkillOutcome,
    State, StepTally, Stop, World,
};

/// MuJoCo's version string (the linked library's).
pub fn mujoco_version() -> &'static str {
    mujoco_rs::mujoco_version()
}

/// Where MuJoCo's default log handler writes the warnings and errors it also prints: to
/// `file`, or to no file at all with `None` (they are still printed). MuJoCo's own default
/// is `MUJOCO_LOG.TXT` in the working directory, wherever the program was started. Returns
/// `false`, changing nothing, when `file` is not ASCII or does not fit MuJoCo's 1024-byte
/// path buffer.
///
/// # Safety
/// The setting is process-global MuJoCo state: call this before any thread uses MuJoCo (at
/// the start of `main`), never while a model, data or world exists on another thread.
pub unsafe fn route_mujoco_log(file: Option<&std::path::Path>) -> bool {
    let mut config = mujoco_rs::wrappers::mj_logging::log_config();
    match file {
        None => config.set_logto_file(false),
        Some(path) => {
            let Some(text) = path
                .to_str()
                .filter(|t| t.is_ascii() && t.len() < 1000 && !t.contains('\0'))
            else {
                return false;
            };
            config.set_logto_file(true);
            config.set_logfile(text);
        }
    }
    // SAFETY: the caller guarantees that no other thread uses MuJoCo meanwhile.
    unsafe { mujoco_rs::wrappers::mj_logging::set_log_config(config) };
    true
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
