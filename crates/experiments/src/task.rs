//! Task definitions (RON files in `assets/tasks/`) and the environment that runs a task in
//! MuJoCo through `sim-mujoco`, as a [`funnel_core::SkillEnvironment`].

use std::path::{Path, PathBuf};

use funnel_core::{
    AugmentedState, Skill, SkillEnvironment, SkillId, StateLayout, Terminal, Transition,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sim_mujoco::{
    DistanceUnit, FloatingEe, FloatingParams, GripperCommand, GripperParams, GripperReading, Pose,
    ProbeError, Robot, Sawyer, SawyerParams, SimError, SimParams, SkillParams, World,
};

/// Which robot runs a task.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum RobotKind {
    /// A floating end-effector under the impedance law (fast; the default).
    Floating,
    /// The Sawyer arm under operational-space impedance control.
    Sawyer,
}

impl RobotKind {
    /// Lower-case name, as on the command line and in results files.
    pub fn name(self) -> &'static str {
        match self {
            RobotKind::Floating => "floating",
            RobotKind::Sawyer => "sawyer",
        }
    }

    /// The kind of sim-mujoco's robot type `R` (by its [`Robot::KIND`]).
    pub fn of<R: Robot>() -> Self {
        if R::KIND == RobotKind::Sawyer.name() {
            RobotKind::Sawyer
        } else {
            RobotKind::Floating
        }
    }
}

/// A bound on one coordinate of the state vector `s` (position, then yaw if the task has one,
/// then objects; the same on every robot, see [`Task::has_yaw`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bound {
    /// Index into `s`.
    pub index: usize,
    /// Inclusive lower bound, if any.
    #[serde(default)]
    pub min: Option<f64>,
    /// Inclusive upper bound, if any.
    #[serde(default)]
    pub max: Option<f64>,
}

impl Bound {
    fn holds(&self, s: &[f64]) -> bool {
        let v = s[self.index];
        self.min.is_none_or(|m| v >= m) && self.max.is_none_or(|m| v <= m)
    }
}

/// A named box in state space, used for the goal region and for naming failure modes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateBox {
    /// Name (a failure mode's label, or "goal").
    pub name: String,
    /// All bounds must hold (indices into `s`).
    pub bounds: Vec<Bound>,
    /// Bounds on the contact-mode observation `o_m` (indices 0, 1, 2); not allowed on the goal.
    #[serde(default)]
    pub mode_bounds: Vec<Bound>,
}

impl StateBox {
    /// Whether the state `s` with contact mode `mode` lies in the box.
    pub fn contains(&self, s: &[f64], mode: &[f64]) -> bool {
        self.bounds.iter().all(|b| b.holds(s)) && self.mode_bounds.iter().all(|b| b.holds(mode))
    }
}

/// One demonstrated skill.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemoSkill {
    /// Goal position in the task frame, cm.
    pub goal_cm: [f64; 3],
    /// Goal yaw, rad (robots with yaw only).
    #[serde(default)]
    pub yaw_rad: Option<f64>,
    /// Gripper command applied at the start of the skill.
    #[serde(default)]
    pub gripper: Option<GripperCommand>,
}

/// A task as written in `assets/tasks/NAME.ron`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFile {
    /// Task name (`maze`, `keyhole`, `drawer`).
    pub name: String,
    /// MJCF for the floating end-effector, relative to the task file.
    pub floating_mjcf: String,
    /// MJCF for the Sawyer arm, relative to the task file (if the task supports it).
    #[serde(default)]
    pub sawyer_mjcf: Option<String>,
    /// How the floating end-effector binds to its model.
    #[serde(default)]
    pub floating: FloatingParams,
    /// How the Sawyer binds to its model (the end-effector site of the task's tool).
    #[serde(default)]
    pub sawyer: SawyerParams,
    /// Joints whose positions join the state (drawer opening, handle angle).
    #[serde(default)]
    pub object_joints: Vec<String>,
    /// Factor applied to each object joint's coordinate in `s` (empty: all 1), so that every
    /// entry of `s` is in comparable units for the clustering radius `eps_s` (cm): e.g. a
    /// hinge's radius in cm reports its angle as the arc length travelled at that radius.
    #[serde(default)]
    pub object_scale: Vec<f64>,
    /// Skill execution (speed, action noise, settle and stall rules) if not sim-mujoco's
    /// defaults, any subset of fields, e.g. `skill: Some((press_when_settled_blocked: false))`
    /// to hold a skill that settled while blocked at its goal, at full force
    /// (docs/DECISIONS.md, section 15).
    #[serde(default)]
    pub skill: Option<SkillParams>,
    /// Physics timestep, s, if not sim-mujoco's default (0.002). The shipped tasks set 0.004,
    /// measured against 2 and 5 ms in docs/SIMULATION.md ("The timestep").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timestep_s: Option<f64>,
    /// Physics timestep on the Sawyer, s, where it differs from `timestep_s` (the Drawer: 2 ms,
    /// docs/SIMULATION.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sawyer_timestep_s: Option<f64>,
    /// Gripper, for tasks that have one.
    #[serde(default)]
    pub gripper: Option<GripperParams>,
    /// The gripper's proprioception in `s`, after the object joints (needs `gripper`).
    #[serde(default)]
    pub gripper_sense: Option<GripperSense>,
    /// Episode time limit, s. Paper: 60.
    pub time_limit_s: f64,
    /// Unit of the distance `d` in the reward `r = -d - [s not in G] dt`.
    pub reward_distance: DistanceUnit,
    /// The goal region G.
    pub goal: StateBox,
    /// Named failure modes, tested in order on the final state of a failed episode.
    #[serde(default)]
    pub failure_modes: Vec<StateBox>,
    /// The demonstrated skill sequence.
    pub demonstration: Vec<DemoSkill>,
    /// The demonstration on the Sawyer, where it differs (the arm follows straight lines less
    /// stiffly than the floating end-effector, so a demonstrator would aim differently).
    #[serde(default)]
    pub sawyer_demonstration: Option<Vec<DemoSkill>>,
    /// Camera for pictures of the task.
    #[serde(default)]
    pub picture: Option<PictureView>,
}

/// Which of the gripper's own readings join `s`, each with the factor that makes it
/// comparable to the palm's centimetres for the clustering radius `eps_s`
/// (docs/DECISIONS.md section 16 states the rule the shipped tasks use).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperSense {
    /// The fingers' opening (cm per finger, from each finger's zero), times this factor.
    #[serde(default)]
    pub opening_scale: Option<f64>,
    /// The fingers' drive effort (N), times this factor (cm per N).
    #[serde(default)]
    pub effort_scale: Option<f64>,
}

impl GripperSense {
    /// Number of entries it adds to `s`.
    pub fn len(&self) -> usize {
        usize::from(self.opening_scale.is_some()) + usize::from(self.effort_scale.is_some())
    }

    /// Whether it adds nothing.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Appends the chosen readings, scaled, to `out`.
    pub fn extend(&self, reading: &GripperReading, out: &mut Vec<f64>) {
        out.extend(self.opening_scale.map(|k| k * reading.opening_cm));
        out.extend(self.effort_scale.map(|k| k * reading.effort_n));
    }
}

/// Where the camera of a task's picture looks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PictureView {
    /// Point looked at, task frame, cm.
    pub lookat_cm: [f64; 3],
    /// Camera distance, m.
    pub distance_m: f64,
}

impl Default for PictureView {
    fn default() -> Self {
        Self {
            lookat_cm: [0.0, 0.0, 0.0],
            distance_m: 0.6,
        }
    }
}

/// What can go wrong loading a task.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// The task file could not be read.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The task file did not parse.
    #[error("{path}:{line}:{col}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        col: usize,
        /// Parser message.
        message: String,
    },
    /// A field is out of range.
    #[error("{path}: `{field}`: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Field path.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// The simulator refused the model or configuration.
    #[error("{path}")]
    Sim {
        /// The file.
        path: PathBuf,
        /// The simulator's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// A checked task: the file's content plus resolved paths.
#[derive(Clone, Debug)]
pub struct Task {
    file: TaskFile,
    dir: PathBuf,
    path: PathBuf,
    noise_sigma_cm: f64,
}

/// Entries of `s` after the pose: the object joints, then the gripper's readings.
fn object_dim(file: &TaskFile) -> usize {
    file.object_joints.len() + file.gripper_sense.map_or(0, |g| g.len())
}

/// A task file's field that fails a check, and why.
type Invalid = (String, String);

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Invalid {
    (field.into(), reason.into())
}

fn check_name_and_limit(file: &TaskFile) -> Result<(), Invalid> {
    if file.name.is_empty()
        || !file
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_')
    {
        return Err(invalid(
            "name",
            format!(
                "`{}`: a task name is a non-empty word of letters, digits and `_` (it names \
                 results folders)",
                file.name
            ),
        ));
    }
    if !(file.time_limit_s.is_finite() && file.time_limit_s > 0.0) {
        return Err(invalid("time_limit_s", "must be finite and > 0"));
    }
    Ok(())
}

fn check_demonstrations(file: &TaskFile) -> Result<(), Invalid> {
    if file.demonstration.is_empty() {
        return Err(invalid("demonstration", "needs at least one skill"));
    }
    if file
        .sawyer_demonstration
        .as_ref()
        .is_some_and(Vec::is_empty)
    {
        return Err(invalid(
            "sawyer_demonstration",
            "needs at least one skill (or leave it out)",
        ));
    }
    let demos = std::iter::once(("demonstration", &file.demonstration)).chain(
        file.sawyer_demonstration
            .iter()
            .map(|d| ("sawyer_demonstration", d)),
    );
    for (field, demo) in demos {
        for (i, d) in demo.iter().enumerate() {
            if d.goal_cm.iter().chain(&d.yaw_rad).any(|v| !v.is_finite()) {
                return Err(invalid(format!("{field}[{i}]"), "goal is not finite"));
            }
        }
    }
    Ok(())
}

fn check_object_scale(file: &TaskFile) -> Result<(), Invalid> {
    if file.object_scale.is_empty() {
        return Ok(());
    }
    if file.object_scale.len() != file.object_joints.len() {
        return Err(invalid(
            "object_scale",
            format!(
                "has {} entries, object_joints has {}",
                file.object_scale.len(),
                file.object_joints.len()
            ),
        ));
    }
    match file
        .object_scale
        .iter()
        .position(|v| !(v.is_finite() && *v > 0.0))
    {
        Some(k) => Err(invalid(
            format!("object_scale[{k}]"),
            "must be finite and > 0",
        )),
        None => Ok(()),
    }
}

/// The goal and failure boxes: indices inside `s` and `o_m`, finite, non-empty bounds; the
/// goal has at least one bound.
fn check_boxes(file: &TaskFile) -> Result<(), Invalid> {
    let n_s = 3 + usize::from(file.floating.yaw_hinge.is_some()) + object_dim(file);
    for (what, b) in std::iter::once(("goal", &file.goal))
        .chain(file.failure_modes.iter().map(|m| ("failure_modes", m)))
    {
        for (k, bound) in b.mode_bounds.iter().enumerate() {
            if bound.index >= 3 {
                return Err(invalid(
                    format!("{what} `{}`.mode_bounds[{k}].index", b.name),
                    format!("{} is outside o_m (dimension 3)", bound.index),
                ));
            }
        }
        for (k, bound) in b.bounds.iter().enumerate() {
            let field = || format!("{what} `{}`.bounds[{k}]", b.name);
            if bound.index >= n_s {
                return Err(invalid(
                    format!("{}.index", field()),
                    format!("{} is outside the state (dimension {n_s})", bound.index),
                ));
            }
            if bound.min.iter().chain(&bound.max).any(|v| !v.is_finite()) {
                return Err(invalid(field(), "bound is not finite"));
            }
            if let (Some(lo), Some(hi)) = (bound.min, bound.max)
                && lo > hi
            {
                return Err(invalid(
                    field(),
                    format!("min {lo} > max {hi}: the box is empty"),
                ));
            }
        }
    }
    if file.goal.bounds.is_empty() {
        return Err(invalid("goal.bounds", "needs at least one bound"));
    }
    Ok(())
}

/// The skill parameters and the timesteps, checked by sim-mujoco's own rules.
fn check_sim_params(file: &TaskFile) -> Result<(), Invalid> {
    SimParams {
        skill: file.skill.clone().unwrap_or_default(),
        ..SimParams::default()
    }
    .check()
    .map_err(|e| invalid("skill", crate::error_chain(&e)))?;
    for (field, dt) in [
        ("timestep_s", file.timestep_s),
        ("sawyer_timestep_s", file.sawyer_timestep_s),
    ] {
        if let Some(dt) = dt {
            SimParams {
                timestep_s: dt,
                ..SimParams::default()
            }
            .check()
            .map_err(|e| invalid(field, crate::error_chain(&e)))?;
        }
    }
    Ok(())
}

fn check_gripper_sense(file: &TaskFile) -> Result<(), Invalid> {
    let Some(sense) = file.gripper_sense else {
        return Ok(());
    };
    if file.gripper.is_none() {
        return Err(invalid("gripper_sense", "needs a `gripper` to read"));
    }
    if sense.is_empty() {
        return Err(invalid(
            "gripper_sense",
            "chooses no reading: give `opening_scale` or `effort_scale` (or leave it out)",
        ));
    }
    for (field, v) in [
        ("opening_scale", sense.opening_scale),
        ("effort_scale", sense.effort_scale),
    ] {
        if let Some(k) = v
            && !(k.is_finite() && k > 0.0)
        {
            return Err(invalid(
                format!("gripper_sense.{field}"),
                format!("is {k}, must be finite and > 0"),
            ));
        }
    }
    Ok(())
}

/// The folder with the shipped task files.
pub fn tasks_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/tasks")
}

impl Task {
    /// Loads and checks `assets/tasks/NAME.ron`.
    pub fn named(name: &str) -> Result<Self, TaskError> {
        Self::load(&tasks_dir().join(format!("{name}.ron")))
    }

    /// Loads and checks a task file.
    pub fn load(path: &Path) -> Result<Self, TaskError> {
        let text = std::fs::read_to_string(path).map_err(|source| TaskError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text)
    }

    /// Parses and checks task text; `path` names the file in errors and anchors the MJCF paths.
    pub fn parse(path: &Path, text: &str) -> Result<Self, TaskError> {
        let file: TaskFile = ron::from_str(text).map_err(|e| TaskError::Parse {
            path: path.to_path_buf(),
            line: e.span.start.line,
            col: e.span.start.col,
            message: e.code.to_string(),
        })?;
        let invalid = |(field, reason): Invalid| TaskError::Invalid {
            path: path.to_path_buf(),
            field,
            reason,
        };
        check_name_and_limit(&file).map_err(invalid)?;
        check_demonstrations(&file).map_err(invalid)?;
        check_object_scale(&file).map_err(invalid)?;
        check_gripper_sense(&file).map_err(invalid)?;
        check_boxes(&file).map_err(invalid)?;
        check_sim_params(&file).map_err(invalid)?;
        let noise_sigma_cm = file.skill.clone().unwrap_or_default().noise_sigma_cm;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(Self {
            file,
            dir,
            path: path.to_path_buf(),
            noise_sigma_cm,
        })
    }

    /// The action noise of this task's skills, cm (the file's `skill.noise_sigma_cm`, 1 by
    /// default, or what [`Task::with_noise`] set).
    pub fn noise_sigma_cm(&self) -> f64 {
        self.noise_sigma_cm
    }

    /// The same task with another action-noise level (cm; paper: 1). Zero gives the
    /// noise-free demonstration.
    ///
    /// # Errors
    /// If `sigma_cm` is negative or not finite.
    pub fn with_noise(mut self, sigma_cm: f64) -> Result<Self, TaskError> {
        if !(sigma_cm.is_finite() && sigma_cm >= 0.0) {
            return Err(TaskError::Invalid {
                path: self.path.clone(),
                field: "noise_sigma_cm".into(),
                reason: format!("{sigma_cm} must be finite and >= 0"),
            });
        }
        self.noise_sigma_cm = sigma_cm;
        Ok(self)
    }

    /// The skill-execution parameters its environments use (the file's `skill` over
    /// sim-mujoco's defaults, with this task's action noise).
    pub fn skill_params(&self) -> SkillParams {
        let mut p = self.file.skill.clone().unwrap_or_default();
        p.noise_sigma_cm = self.noise_sigma_cm;
        p
    }

    /// The same task with other skill-execution parameters (the action noise stays this
    /// task's; [`Task::with_noise`] sets it). They are checked when an environment is built.
    pub fn with_skill(mut self, skill: SkillParams) -> Self {
        self.file.skill = Some(skill);
        self
    }

    /// The task's content.
    pub fn file(&self) -> &TaskFile {
        &self.file
    }

    /// The task's name.
    pub fn name(&self) -> &str {
        &self.file.name
    }

    /// The task file it was loaded from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the task's state `s` and skill goals include the yaw: when its floating
    /// end-effector has a yaw hinge. The layout of `s` is the task's, the same on every robot,
    /// so that the goal and failure-mode bounds index the same entries: the Sawyer, which
    /// always controls its full orientation, holds the home orientation (yaw goal 0) in a task
    /// without yaw, and its yaw is then not part of `s`.
    pub fn has_yaw(&self) -> bool {
        self.file.floating.yaw_hinge.is_some()
    }

    /// The demonstration (the floating end-effector's) as skills `a0, a1, ...` of the learning
    /// code; see [`Task::demonstration_for`].
    pub fn demonstration(&self) -> Vec<Skill> {
        self.demonstration_for(RobotKind::Floating)
    }

    /// The demonstrated skills on `robot`: `sawyer_demonstration` on the Sawyer if the task
    /// gives one, else `demonstration`.
    pub fn demonstration_for(&self, robot: RobotKind) -> Vec<Skill> {
        let demo = match (robot, &self.file.sawyer_demonstration) {
            (RobotKind::Sawyer, Some(d)) => d,
            _ => &self.file.demonstration,
        };
        demo.iter()
            .enumerate()
            .map(|(i, d)| {
                let mut goal = d.goal_cm.to_vec();
                if self.has_yaw() {
                    goal.push(d.yaw_rad.unwrap_or(0.0));
                }
                Skill {
                    id: SkillId(i as u32),
                    goal,
                    gripper: d.gripper.map(|g| match g {
                        GripperCommand::Open => 0.0,
                        GripperCommand::Close => 1.0,
                    }),
                }
            })
            .collect()
    }

    /// The failure mode of a final state `s` with contact mode `mode` (first matching box),
    /// or `other`.
    pub fn classify(&self, s: &[f64], mode: &[f64]) -> &str {
        self.file
            .failure_modes
            .iter()
            .find(|m| m.contains(s, mode))
            .map_or("other", |m| m.name.as_str())
    }

    /// The physics timestep on `robot`, s.
    pub fn timestep_s(&self, robot: RobotKind) -> f64 {
        self.timestep_override(robot)
            .unwrap_or(SimParams::default().timestep_s)
    }

    /// The task file's timestep on `robot`: `sawyer_timestep_s` on the Sawyer if set, else
    /// `timestep_s`.
    fn timestep_override(&self, robot: RobotKind) -> Option<f64> {
        match robot {
            RobotKind::Sawyer => self.file.sawyer_timestep_s.or(self.file.timestep_s),
            RobotKind::Floating => self.file.timestep_s,
        }
    }

    fn sim_params(&self, robot: RobotKind) -> SimParams {
        let mut p = SimParams {
            task_frame_site: Some("task".into()),
            object_joints: self.file.object_joints.clone(),
            gripper: self.file.gripper.clone(),
            skill: self.file.skill.clone().unwrap_or_default(),
            ..SimParams::default()
        };
        p.skill.noise_sigma_cm = self.noise_sigma_cm;
        if let Some(dt) = self.timestep_override(robot) {
            p.timestep_s = dt;
        }
        p
    }

    /// A fingerprint of what this task is on `robot`: a 64-bit FNV-1a hash, in hex, of the
    /// task as parsed (written back as RON, so comments and layout do not count) and of the
    /// robot's MJCF file's bytes (not of files it includes). Two task files with the same
    /// name and different content have different fingerprints.
    ///
    /// # Errors
    /// The task has no model for `robot`, or its MJCF cannot be read.
    pub fn fingerprint(&self, robot: RobotKind) -> Result<String, TaskError> {
        let path = self.mjcf(robot)?;
        let mjcf = std::fs::read(&path).map_err(|source| TaskError::Io {
            path: path.clone(),
            source,
        })?;
        let text = ron::to_string(&self.file).map_err(|e| TaskError::Invalid {
            path: self.path.clone(),
            field: "name".into(),
            reason: format!("cannot be written back as RON: {e}"),
        })?;
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in text.as_bytes().iter().chain([0u8].iter()).chain(&mjcf) {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        Ok(format!("{h:016x}"))
    }

    fn mjcf(&self, robot: RobotKind) -> Result<PathBuf, TaskError> {
        let rel = match robot {
            RobotKind::Floating => Some(&self.file.floating_mjcf),
            RobotKind::Sawyer => self.file.sawyer_mjcf.as_ref(),
        };
        rel.map(|r| self.dir.join(r))
            .ok_or_else(|| TaskError::Invalid {
                path: self.path.clone(),
                field: "sawyer_mjcf".into(),
                reason: format!(
                    "task `{}` has no model for the {} robot",
                    self.file.name,
                    robot.name()
                ),
            })
    }

    /// Runs `job` with a factory of this task's environments on `robot`: the one place where
    /// a [`RobotKind`] becomes a robot type.
    pub fn on_robot<J: OnRobot>(&self, robot: RobotKind, job: J) -> J::Output {
        match robot {
            RobotKind::Floating => job.run(&|| self.floating_env()),
            RobotKind::Sawyer => job.run(&|| self.sawyer_env()),
        }
    }

    /// A floating-end-effector environment for this task.
    pub fn floating_env(&self) -> Result<TaskEnv<FloatingEe>, TaskError> {
        self.env(RobotKind::Floating, &self.file.floating)
    }

    /// A Sawyer environment for this task.
    pub fn sawyer_env(&self) -> Result<TaskEnv<Sawyer>, TaskError> {
        self.env(RobotKind::Sawyer, &self.file.sawyer)
    }

    fn env<R: Robot>(&self, robot: RobotKind, params: &R::Params) -> Result<TaskEnv<R>, TaskError> {
        let path = self.mjcf(robot)?;
        let sim = |source: Box<dyn std::error::Error + Send + Sync>| TaskError::Sim {
            path: path.clone(),
            source,
        };
        let config = self.sim_params(robot).check().map_err(|e| sim(e.into()))?;
        let world = World::<R>::from_xml_path(&path, params, config).map_err(|e| sim(e.into()))?;
        Ok(TaskEnv {
            world,
            task: self.clone(),
            rng: ChaCha8Rng::seed_from_u64(0),
            elapsed_s: 0.0,
            s: Vec::new(),
            mode: Vec::new(),
        })
    }
}

/// Why a skill or reset failed in a task environment.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The simulation failed (diverged, refused a goal).
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The contact probe failed.
    #[error("contact probe failed")]
    Probe(#[source] ProbeError<SimError>),
    /// The task reads the gripper (`gripper_sense`) but the world has none.
    #[error("contact probe failed: gripper_sense: the world has no gripper to read")]
    NoGripper,
    /// The environment could not be built (a task file or MJCF changed or vanished while
    /// a run was using it).
    #[error("building the task's environment failed")]
    Build(#[from] Box<TaskError>),
}

impl From<TaskError> for EnvError {
    fn from(e: TaskError) -> Self {
        EnvError::Build(Box::new(e))
    }
}

/// Work on a task's environments that is generic over the robot ([`Task::on_robot`]).
pub trait OnRobot {
    /// What the work returns.
    type Output;
    /// Does the work; `make` builds an environment of the task on robot `R`.
    fn run<R: Robot>(
        self,
        make: &(dyn Fn() -> Result<TaskEnv<R>, TaskError> + Sync),
    ) -> Self::Output;
}

impl Task {
    /// The scene's walls for `robot` in the task frame, cm, as the loaded model has them
    /// (`sim_mujoco::World::wall_boxes_cm`: the named box geoms of class `wall` in the world
    /// body). Empty for a task without walls.
    ///
    /// # Errors
    /// The task's world cannot be built for `robot`.
    pub fn walls_cm(&self, robot: RobotKind) -> Result<Vec<sim_mujoco::WallBox>, TaskError> {
        struct Walls;
        impl OnRobot for Walls {
            type Output = Result<Vec<sim_mujoco::WallBox>, TaskError>;
            fn run<R: Robot>(
                self,
                make: &(dyn Fn() -> Result<TaskEnv<R>, TaskError> + Sync),
            ) -> Self::Output {
                Ok(make()?.world().wall_boxes_cm())
            }
        }
        self.on_robot(robot, Walls)
    }

    /// The demonstrated skills on `robot` whose goal lies farther outside the scene (the box
    /// of the fixtures and the start pose, [`World::scene_box_cm`]) than the scene's own
    /// largest side, on some axis: more likely a typo or a wrong unit than a motion the task
    /// needs (objects that move, like a drawer, take goals a little outside the box). One
    /// message each, for a warning before a run; the skill still runs as written.
    ///
    /// # Errors
    /// The task's environment cannot be built.
    pub fn far_goals(&self, robot: RobotKind) -> Result<Vec<String>, TaskError> {
        struct Scene;
        impl OnRobot for Scene {
            type Output = Result<([f64; 3], [f64; 3]), TaskError>;
            fn run<R: Robot>(
                self,
                make: &(dyn Fn() -> Result<TaskEnv<R>, TaskError> + Sync),
            ) -> Self::Output {
                Ok(make()?.world().scene_box_cm())
            }
        }
        let (lo, hi) = self.on_robot(robot, Scene)?;
        let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
        let mut out = Vec::new();
        for (i, skill) in self.demonstration_for(robot).iter().enumerate() {
            let outside = (0..3)
                .map(|k| (lo[k] - skill.goal[k]).max(skill.goal[k] - hi[k]))
                .fold(0.0, f64::max);
            if outside > size {
                out.push(format!(
                    "task `{}` ({}): skill {i}'s goal ({:.1}, {:.1}, {:.1}) cm lies \
                     {outside:.0} cm outside the scene, which spans x {:.1}..{:.1}, \
                     y {:.1}..{:.1}, z {:.1}..{:.1} cm",
                    self.name(),
                    robot.name(),
                    skill.goal[0],
                    skill.goal[1],
                    skill.goal[2],
                    lo[0],
                    hi[0],
                    lo[1],
                    hi[1],
                    lo[2],
                    hi[2]
                ));
            }
        }
        Ok(out)
    }
}

/// A task running in MuJoCo: the [`SkillEnvironment`] the trainer and the calibration use.
///
/// Time accounting: every skill's motion and the probe after it count toward the episode's
/// time limit, and `dt` in the reward is their sum. The probe at reset is free. An episode's
/// time never passes the limit: the motion stops there, a probe that would run past it is
/// charged only up to it, and the probe after a motion that ended in the goal is not charged
/// (the episode ended with the motion).
pub struct TaskEnv<R: Robot> {
    world: World<R>,
    task: Task,
    rng: ChaCha8Rng,
    elapsed_s: f64,
    s: Vec<f64>,
    mode: Vec<f64>,
}

impl<R: Robot> TaskEnv<R> {
    /// The state vector `s` after the last reset or skill.
    pub fn state_vector(&self) -> &[f64] {
        &self.s
    }

    /// The contact-mode observation `o_m` after the last reset or skill.
    pub fn mode(&self) -> &[f64] {
        &self.mode
    }

    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// Simulated time used in this episode, s.
    pub fn elapsed_s(&self) -> f64 {
        self.elapsed_s
    }

    /// Physics steps by purpose (motion, settling, probing) since this environment was
    /// built.
    pub fn step_tally(&self) -> sim_mujoco::StepTally {
        self.world.step_tally()
    }

    /// The MuJoCo world (for pictures and inspection).
    pub fn world(&self) -> &World<R> {
        &self.world
    }

    /// The MuJoCo world, mutable (pictures need it).
    pub fn world_mut(&mut self) -> &mut World<R> {
        &mut self.world
    }

    /// Resets the world to the task's initial state without probing.
    pub fn reset_world(&mut self) {
        self.world.reset();
        self.elapsed_s = 0.0;
    }

    fn observe(&mut self) -> Result<(AugmentedState, f64), EnvError> {
        let o = self.world.observe().map_err(EnvError::Probe)?;
        let mut pose = o.state.position_cm.to_vec();
        if self.task.has_yaw() {
            pose.extend(o.state.yaw_rad);
        }
        self.s.clear();
        self.s.extend_from_slice(&pose);
        let mut objects = o.state.objects.clone();
        for (v, k) in objects.iter_mut().zip(&self.task.file.object_scale) {
            *v *= k;
        }
        if let Some(sense) = &self.task.file.gripper_sense {
            let reading = o.state.gripper.ok_or(EnvError::NoGripper)?;
            sense.extend(&reading, &mut objects);
        }
        self.s.extend_from_slice(&objects);
        self.mode.clear();
        self.mode.extend_from_slice(&o.mode);
        Ok((
            AugmentedState::new(pose, objects, o.mode.to_vec()),
            o.probe_duration_s,
        ))
    }
}

/// The episode time a skill charges: its motion and the probe after it, but never past the
/// time limit (`budget_s` is what was left when the skill started; the motion stops there), and
/// without the probe when the motion ended in the goal: the episode ended with the motion, the
/// probe only confirmed it. So every episode's time is at most the limit, and a success is a
/// goal reached within it. The reward still charges a failed skill's probe in full.
fn charged_time(motion_s: f64, probe_s: f64, budget_s: f64, in_goal: bool) -> f64 {
    if in_goal {
        motion_s.min(budget_s)
    } else {
        (motion_s + probe_s).min(budget_s)
    }
}

impl<R: Robot> SkillEnvironment for TaskEnv<R> {
    type Error = EnvError;

    fn layout(&self) -> StateLayout {
        StateLayout {
            pose: 3 + usize::from(self.task.has_yaw()),
            object: object_dim(&self.task.file),
            mode: 3,
        }
    }

    fn reset(&mut self, seed: u64) -> Result<AugmentedState, EnvError> {
        self.world.reset();
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.elapsed_s = 0.0;
        Ok(self.observe()?.0)
    }

    fn execute(&mut self, skill: &Skill) -> Result<Transition, EnvError> {
        let goal = Pose {
            position_cm: [skill.goal[0], skill.goal[1], skill.goal[2]],
            yaw_rad: skill.goal.get(3).copied().unwrap_or(0.0),
        };
        let gripper = skill.gripper.map(|g| {
            if g > 0.5 {
                GripperCommand::Close
            } else {
                GripperCommand::Open
            }
        });
        let limit = self.task.file.time_limit_s;
        let budget = (limit - self.elapsed_s).max(0.0);
        let out =
            self.world
                .execute(&sim_mujoco::Skill { goal, gripper }, &mut self.rng, budget)?;
        let (next, probe_s) = self.observe()?;
        let dt = out.duration_s + probe_s;
        let f = &self.task.file;
        let in_goal = f.goal.contains(&self.s, &self.mode);
        let reward = sim_mujoco::reward(out.distance_cm, dt, in_goal, f.reward_distance);
        let terminal = Terminal::after(in_goal, self.elapsed_s + dt, limit);
        let charged = charged_time(out.duration_s, probe_s, budget, in_goal);
        self.elapsed_s += charged;
        Ok(Transition {
            next,
            reward,
            duration: charged,
            distance: out.distance_cm,
            terminal,
        })
    }
}
