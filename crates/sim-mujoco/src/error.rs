//! Errors of sim-mujoco: one enum per failure domain, each with the context to fix it.

use std::path::PathBuf;

/// Invalid simulation parameters (from [`crate::SimParams::check`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A scalar outside its range.
    #[error("sim parameter `{field}` = {value} is out of range: expected {expected}")]
    OutOfRange {
        /// Field path, e.g. `skill.speed_cm_s`.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// What is accepted.
        expected: &'static str,
    },
    /// A gain too high for the timestep: the explicit force update would diverge.
    #[error(
        "sim parameter `{field}` = {omega} rad/s is unstable with timestep {timestep_s} s: \
         keep omega * timestep <= 0.5 (lower the gain or the timestep)"
    )]
    Unstable {
        /// The gain field.
        field: &'static str,
        /// The gain.
        omega: f64,
        /// The timestep.
        timestep_s: f64,
    },
    /// A list that must not be empty.
    #[error("sim parameter `{field}` must not be empty")]
    Empty {
        /// The field.
        field: &'static str,
    },
    /// Invalid probe parameters.
    #[error("sim parameter `probe` is invalid")]
    Probe(#[source] contact_probe::ConfigError),
}

/// A model that could not be loaded, or does not fit the robot or the configuration.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// MuJoCo rejected the MJCF; the message is MuJoCo's own.
    #[error("MuJoCo could not load {source_name}: {message}")]
    Mujoco {
        /// The file path, or `<string>`.
        source_name: String,
        /// MuJoCo's error message.
        message: String,
    },
    /// A file path that is not valid UTF-8 or contains NUL (MuJoCo takes C strings).
    #[error("model path {0:?} is not valid UTF-8 or contains NUL")]
    Path(PathBuf),
    /// A name the robot or the configuration refers to is not in the model.
    #[error("the model has no {kind} named `{name}` (needed by {needed_by})")]
    MissingName {
        /// `site`, `joint`, `actuator`, `keyframe`.
        kind: &'static str,
        /// The name looked up.
        name: String,
        /// Which parameter named it.
        needed_by: &'static str,
    },
    /// A joint of the wrong type.
    #[error("joint `{name}` must be a {expected} joint (needed by {needed_by})")]
    JointType {
        /// Joint name.
        name: String,
        /// Expected type.
        expected: &'static str,
        /// Which parameter named it.
        needed_by: &'static str,
    },
    /// MuJoCo could not allocate the simulation data.
    #[error("MuJoCo could not allocate mjData for this model")]
    Allocation,
}

/// Which kind of divergence MuJoCo (or our check) saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Divergence {
    /// MuJoCo's `mjWARN_BADQPOS`: position NaN or beyond 1e10.
    BadQpos,
    /// MuJoCo's `mjWARN_BADQVEL`: velocity NaN or beyond 1e10.
    BadQvel,
    /// MuJoCo's `mjWARN_BADQACC`: acceleration NaN or beyond 1e10.
    BadQacc,
    /// The end-effector position or the controller force is not finite.
    NonFinite,
}

/// A skill, a probe or a reset that could not complete. The world needs a
/// [`crate::World::reset`] after [`SimError::Diverged`]; nothing panics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The simulation diverged; the world refuses to step until reset.
    #[error(
        "simulation diverged ({kind:?}) at t = {time_s:.3} s: reset the world; if it repeats, \
         lower the impedance gains or the timestep"
    )]
    Diverged {
        /// What was detected.
        kind: Divergence,
        /// Simulation time at the start of the step that diverged, s (MuJoCo resets the
        /// data when it detects a bad value, so the clock of the data is lost).
        time_s: f64,
    },
    /// A previous divergence has not been cleared by a reset.
    #[error("the world diverged earlier and has not been reset")]
    NeedsReset,
    /// A goal with NaN or infinite components.
    #[error("skill goal {0:?} is not finite")]
    NonFiniteGoal([f64; 4]),
    /// A gripper command on a world without a gripper.
    #[error("the skill commands the gripper but the world has none: set `gripper` in SimParams")]
    NoGripper,
}
