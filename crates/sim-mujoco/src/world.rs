//! A MuJoCo world with one robot: reset, skills, probing, state in task-frame centimetres.

use std::path::Path;

use contact_probe::{Perturb, ProbeError, ProbeResult, Vec3};
use mujoco_rs::mujoco_c::{mjtIntegrator, mjtJoint, mjtWarning};
use mujoco_rs::prelude::{MjModel, MjModelError, MjSpec, MjtObjBase};
use mujoco_rs::wrappers::mj_auxiliary::MjVfs;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::config::{GripperParams, Integrator, SimConfig, SkillParams};
use crate::error::{Divergence, LoadError, SimError};
use crate::frame::TaskFrame;
use crate::linalg::{add, dist, dist2, dot, mat_t_mul, sub};
use crate::robot::{Data, EeState, Robot, Target, find_id};
use crate::walls::{WallBox, wall_geoms};

/// An end-effector pose in the task frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, cm.
    pub position_cm: [f64; 3],
    /// Yaw about the task z axis relative to the reset orientation, rad (ignored by robots
    /// without yaw).
    pub yaw_rad: f64,
}

impl Pose {
    /// A pose at `position_cm` with zero yaw.
    pub fn at(position_cm: [f64; 3]) -> Self {
        Self {
            position_cm,
            yaw_rad: 0.0,
        }
    }
}

/// A gripper command carried by a skill.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum GripperCommand {
    /// Open (the `open` control value).
    Open,
    /// Close (the `closed` control value).
    Close,
}

/// A skill: a straight-line move of the end-effector to `goal` (task frame), with an optional
/// gripper command applied at its start.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skill {
    /// Goal pose (before action noise).
    pub goal: Pose,
    /// Gripper command, if any.
    pub gripper: Option<GripperCommand>,
}

impl Skill {
    /// A move to `position_cm` without a gripper command.
    pub fn to(position_cm: [f64; 3]) -> Self {
        Self {
            goal: Pose::at(position_cm),
            gripper: None,
        }
    }
}

/// The quasi-static state: end-effector pose in the task frame plus object coordinates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// End-effector position, cm.
    pub position_cm: [f64; 3],
    /// End-effector yaw, rad (`None` for robots without yaw).
    pub yaw_rad: Option<f64>,
    /// Positions of `SimParams::object_joints`, in order: slide joints in cm, hinges in rad.
    pub objects: Vec<f64>,
    /// What the gripper reports of itself (`None` without a gripper). Not part of
    /// [`State::to_vec`]: a task chooses whether and how it joins `s`.
    #[serde(default)]
    pub gripper: Option<GripperReading>,
}

/// The gripper's proprioception, as a real parallel gripper reports it: its opening and the
/// effort of its drives (e.g. a Franka Hand's width and force, a Robotiq's position and
/// current). Means over the gripper's actuators.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GripperReading {
    /// Actuator length (joint position times gear) in cm: each finger's travel from its zero.
    pub opening_cm: f64,
    /// Magnitude of the actuator force, N: about zero when the fingers rest at their command,
    /// up to the force limit while they squeeze an object.
    pub effort_n: f64,
}

impl State {
    /// The state vector `s`: position (cm), then yaw if any, then the object coordinates.
    pub fn to_vec(&self) -> Vec<f64> {
        let mut v = self.position_cm.to_vec();
        v.extend(self.yaw_rad);
        v.extend_from_slice(&self.objects);
        v
    }
}

/// The augmented state `z = <s, o_m>` after a probe.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// The state `s` (before the probe; the probe goes back to it, in contact only
    /// approximately: docs/TASKS.md, "Not done yet").
    pub state: State,
    /// The contact-mode observation `o_m = diag(A)`, dimensionless.
    pub mode: Vec3,
    /// The whole probe: full `A`, residual, samples.
    pub probe: ProbeResult,
    /// Simulated time the probe took, s (counts toward the episode budget).
    pub probe_duration_s: f64,
}

impl Observation {
    /// `z` as one vector: `s` then `o_m`.
    pub fn to_vec(&self) -> Vec<f64> {
        let mut v = self.state.to_vec();
        v.extend_from_slice(&self.mode);
        v
    }
}

/// Why a skill ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Stop {
    /// The desired pose reached the goal and the end-effector settled (or its settle timeout
    /// passed). The end-effector may still be short of the goal if something blocks it.
    Settled,
    /// The end-effector stalled in contact before the desired pose reached the goal.
    Stalled,
    /// The time budget ran out.
    TimedOut,
}

/// Non-fatal MuJoCo warnings seen during a skill (fatal ones are [`SimError::Diverged`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Health {
    /// `mjWARN_CONTACTFULL` + `mjWARN_CNSTRFULL` counts (arena full: contacts dropped).
    pub arena_full: i32,
    /// `mjWARN_INERTIA` count.
    pub bad_inertia: i32,
}

impl Health {
    /// No warning at all.
    pub fn is_clean(&self) -> bool {
        self.arena_full == 0 && self.bad_inertia == 0
    }
}

/// What a skill execution returns.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SkillOutcome {
    /// The end state.
    pub state: State,
    /// The goal after action noise (task frame).
    pub noisy_goal: Pose,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Path length of the end-effector during the skill, cm (probing not included).
    pub distance_cm: f64,
    /// Why it ended.
    pub stop: Stop,
    /// Non-fatal warnings.
    pub health: Health,
    /// Physics steps taken.
    pub steps: u64,
}

/// A probe's result and cost.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeOutcome {
    /// The fit and samples.
    pub result: ProbeResult,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Physics steps taken.
    pub steps: u64,
}

/// Physics steps by what they were for, counted since the world was built (a reset does not
/// clear them): where the simulated time of a run goes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepTally {
    /// Steps moving along a skill's straight line (up to its end or a stall).
    pub motion: u64,
    /// Steps settling at the end of a skill.
    pub settle: u64,
    /// Steps inside the contact probe (each perturbation settled out and back).
    pub probe: u64,
}

impl StepTally {
    /// All steps.
    pub fn total(&self) -> u64 {
        self.motion + self.settle + self.probe
    }

    /// What `self` has on top of `earlier` (a tally taken before).
    pub fn since(&self, earlier: &StepTally) -> StepTally {
        StepTally {
            motion: self.motion.saturating_sub(earlier.motion),
            settle: self.settle.saturating_sub(earlier.settle),
            probe: self.probe.saturating_sub(earlier.probe),
        }
    }
}

/// What the steps being taken are for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum StepKind {
    Motion,
    Settle,
    Probe,
}

/// A skill's straight line in the world frame: the desired position moves from `start` by
/// `delta` and the yaw from `yaw0` by `dyaw`, in `steps` equal steps at velocity `vel`.
#[derive(Clone, Copy, Debug)]
struct Line {
    start: [f64; 3],
    delta: [f64; 3],
    yaw0: f64,
    dyaw: f64,
    steps: u64,
    vel: [f64; 3],
}

/// The stall rule in SI units and steps (from the skill settings): speed below `speed`
/// (m/s) and lag above `lag` (m) in contact, for `steps` steps in a row.
#[derive(Clone, Copy, Debug)]
struct Stall {
    speed: f64,
    lag: f64,
    steps: u64,
}

impl Stall {
    fn new(s: &SkillParams, dt: f64) -> Self {
        Self {
            speed: TaskFrame::cm_to_m(s.stall_speed_cm_s),
            lag: TaskFrame::cm_to_m(s.stall_lag_cm),
            steps: ((s.stall_window_s / dt).round() as u64).max(1),
        }
    }
}

/// How the motion along a line ended: why, after how many steps, the end-effector's path
/// length so far (m) and its position at the last step.
#[derive(Clone, Copy, Debug)]
struct Motion {
    stop: Stop,
    taken: u64,
    distance: f64,
    prev: [f64; 3],
}

/// The whole steps that fit in `budget_s`: none for a budget that is not positive, no
/// limit for an infinite one.
fn budget_steps(budget_s: f64, dt: f64) -> u64 {
    if budget_s.is_finite() && budget_s > 0.0 {
        (budget_s / dt).floor() as u64
    } else if budget_s > 0.0 {
        u64::MAX
    } else {
        0
    }
}

/// A MuJoCo model and data, one robot under impedance control, and the skill machinery.
///
/// Every random draw comes from the generator passed to [`World::execute`]; the world holds
/// no random state, so the same seed gives the same trajectory bit for bit, also after
/// [`World::reset`] (which restores all of MuJoCo's state, warm start included).
pub struct World<R: Robot> {
    data: Data,
    robot: R,
    config: SimConfig,
    frame: TaskFrame,
    frame_site: Option<usize>,
    keyframe: Option<usize>,
    robot_geom: Vec<bool>,
    /// Geom ids and names of the scene's walls ([`World::wall_boxes_cm`]).
    walls: Vec<(usize, String)>,
    objects: Vec<(usize, bool)>,
    gripper: Option<GripperBinding>,
    target: Target,
    ee: EeState,
    diverged: bool,
    steps: u64,
    tally: StepTally,
    kind: StepKind,
    record: Option<Vec<f64>>,
}

/// The gripper's actuators: control index and force-output address of each, and the two
/// control values.
#[derive(Clone, Debug)]
struct GripperBinding {
    ctrl: Vec<usize>,
    out: Vec<usize>,
    open: f64,
    closed: f64,
}

impl<R: Robot> std::fmt::Debug for World<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("robot", &R::KIND)
            .field("time_s", &self.data.time())
            .field("diverged", &self.diverged)
            .finish_non_exhaustive()
    }
}

fn load_error(source_name: String, e: MjModelError) -> LoadError {
    match e {
        MjModelError::LoadFailed(message) => LoadError::Mujoco {
            source_name,
            message,
        },
        MjModelError::AllocationFailed => LoadError::Allocation,
        other => LoadError::Mujoco {
            source_name,
            message: other.to_string(),
        },
    }
}

fn spec_error(source_name: String, message: String) -> LoadError {
    LoadError::Mujoco {
        source_name,
        message,
    }
}

/// Parses MJCF text into a spec the way [`MjModel::from_xml_string`] reads it: as a file
/// in a virtual file system (so any byte of the text, NUL included, is MuJoCo's to judge).
fn spec_from_str(xml: &str) -> Result<MjSpec, LoadError> {
    const NAME: &str = "model.xml";
    let fail = |message: String| spec_error("<string>".into(), message);
    let mut vfs = MjVfs::new();
    vfs.add_from_buffer(NAME, xml.as_bytes())
        .map_err(|e| fail(e.to_string()))?;
    MjSpec::from_xml_vfs(NAME, &vfs).map_err(|e| fail(e.to_string()))
}

/// The configuration's timestep and integrator, written into the model's options.
fn set_options(model: &mut MjModel, config: &SimConfig) {
    let opt = model.opt_mut();
    opt.timestep = config.timestep_s();
    opt.integrator = match config.params().integrator {
        Integrator::Euler => mjtIntegrator::mjINT_EULER,
        Integrator::ImplicitFast => mjtIntegrator::mjINT_IMPLICITFAST,
        Integrator::Implicit => mjtIntegrator::mjINT_IMPLICIT,
    } as i32;
}

/// The id of an optional named object (`None` when no name is configured).
fn optional_id(
    model: &MjModel,
    kind: MjtObjBase,
    name: Option<&str>,
    needed_by: &'static str,
) -> Result<Option<usize>, LoadError> {
    name.map(|name| find_id(model, kind, name, needed_by))
        .transpose()
}

/// The qpos address of each object joint and whether it slides (`false`: a hinge).
fn bind_objects(model: &MjModel, names: &[String]) -> Result<Vec<(usize, bool)>, LoadError> {
    let mut objects = Vec::with_capacity(names.len());
    for name in names {
        let j = find_id(
            model,
            MjtObjBase::mjOBJ_JOINT,
            name,
            "SimParams.object_joints",
        )?;
        let slide = match model.jnt_type()[j] {
            mjtJoint::mjJNT_SLIDE => true,
            mjtJoint::mjJNT_HINGE => false,
            _ => {
                return Err(LoadError::JointType {
                    name: name.clone(),
                    expected: "slide or hinge",
                    needed_by: "SimParams.object_joints",
                });
            }
        };
        objects.push((model.jnt_qposadr()[j] as usize, slide));
    }
    Ok(objects)
}

impl GripperBinding {
    /// Resolves the gripper's actuators in `model`.
    fn bind(model: &MjModel, g: &GripperParams) -> Result<Self, LoadError> {
        let mut ids = Vec::with_capacity(g.actuators.len());
        for a in &g.actuators {
            ids.push(find_id(
                model,
                MjtObjBase::mjOBJ_ACTUATOR,
                a,
                "SimParams.gripper.actuators",
            )?);
        }
        let out = ids
            .iter()
            .map(|&a| model.actuator_outadr()[a] as usize)
            .collect();
        Ok(Self {
            ctrl: ids,
            out,
            open: g.open,
            closed: g.closed,
        })
    }
}

/// Per geom, whether it belongs to the robot: its body is at or below a body that carries
/// one of the robot's `joints`.
fn robot_geoms(model: &MjModel, joints: &[usize]) -> Vec<bool> {
    let nbody = model.ffi().nbody as usize;
    let parent = model.body_parentid();
    let jnt_body = model.jnt_bodyid();
    let mut carries = vec![false; nbody];
    for &j in joints {
        carries[jnt_body[j] as usize] = true;
    }
    let robot_body: Vec<bool> = (0..nbody)
        .map(|mut b| {
            loop {
                if carries[b] {
                    break true;
                }
                if b == 0 {
                    break false;
                }
                b = parent[b] as usize;
            }
        })
        .collect();
    model
        .geom_bodyid()
        .iter()
        .map(|&b| robot_body[b as usize])
        .collect()
}

impl<R: Robot> World<R> {
    /// Loads an MJCF file (relative includes resolve against its directory). The file is
    /// parsed once more for its walls ([`World::wall_boxes_cm`]).
    pub fn from_xml_path(
        path: impl AsRef<Path>,
        robot: &R::Params,
        config: SimConfig,
    ) -> Result<Self, LoadError> {
        let path = path.as_ref();
        // MuJoCo takes a C string: no invalid UTF-8, no NUL (mujoco-rs would panic on it).
        if path.to_str().is_none_or(|p| p.contains('\0')) {
            return Err(LoadError::Path(path.to_path_buf()));
        }
        let source_name = || path.display().to_string();
        let model = MjModel::from_xml(path).map_err(|e| load_error(source_name(), e))?;
        let spec = MjSpec::from_xml(path).map_err(|e| spec_error(source_name(), e.to_string()))?;
        let walls = wall_geoms(&spec, &model);
        let mut world = Self::from_model(model, robot, config)?;
        world.walls = walls;
        Ok(world)
    }

    /// Loads MJCF from a string (it cannot include files). The text is parsed once more for
    /// its walls ([`World::wall_boxes_cm`]).
    pub fn from_xml_str(
        xml: &str,
        robot: &R::Params,
        config: SimConfig,
    ) -> Result<Self, LoadError> {
        let model = MjModel::from_xml_string(xml).map_err(|e| load_error("<string>".into(), e))?;
        let spec = spec_from_str(xml)?;
        let walls = wall_geoms(&spec, &model);
        let mut world = Self::from_model(model, robot, config)?;
        world.walls = walls;
        Ok(world)
    }

    /// Wraps a loaded model; the configuration's timestep and integrator replace the
    /// model's. The world starts reset. A compiled model keeps no default classes, so this
    /// world reports no walls ([`World::wall_boxes_cm`]); load the MJCF with
    /// [`World::from_xml_path`] or [`World::from_xml_str`] for them.
    pub fn from_model(
        mut model: MjModel,
        robot: &R::Params,
        config: SimConfig,
    ) -> Result<Self, LoadError> {
        set_options(&mut model, &config);
        let robot = R::bind(&model, robot, config.impedance())?;
        let p = config.params();
        let frame_site = optional_id(
            &model,
            MjtObjBase::mjOBJ_SITE,
            p.task_frame_site.as_deref(),
            "SimParams.task_frame_site",
        )?;
        let keyframe = optional_id(
            &model,
            MjtObjBase::mjOBJ_KEY,
            p.keyframe.as_deref(),
            "SimParams.keyframe",
        )?;
        let objects = bind_objects(&model, &p.object_joints)?;
        let gripper = match &p.gripper {
            Some(g) => Some(GripperBinding::bind(&model, g)?),
            None => None,
        };
        let robot_geom = robot_geoms(&model, robot.joints());

        let data = Data::try_new(Box::new(model)).map_err(|_| LoadError::Allocation)?;
        let mut world = Self {
            data,
            robot,
            config,
            frame: TaskFrame::world(),
            frame_site,
            keyframe,
            robot_geom,
            walls: Vec::new(),
            objects,
            gripper,
            target: Target {
                pos: [0.0; 3],
                vel: [0.0; 3],
                yaw: 0.0,
            },
            ee: EeState::default(),
            diverged: false,
            steps: 0,
            tally: StepTally::default(),
            kind: StepKind::Settle,
            record: None,
        };
        world.reset();
        Ok(world)
    }

    /// Restores the initial state: all of MuJoCo's data (time, warm start, warnings,
    /// contacts) from `mj_resetData` or the configured keyframe, the robot's home posture,
    /// and a hold target at the resulting end-effector pose. Clears a divergence.
    pub fn reset(&mut self) {
        match self.keyframe {
            Some(k) => {
                // The id was resolved against this model, so it is in range.
                let _ = self.data.reset_keyframe(k);
            }
            None => {
                self.data.reset();
                self.robot.set_home(self.data.qpos_mut());
            }
        }
        self.data.forward();
        if let Some(site) = self.frame_site {
            self.frame = TaskFrame::new(self.data.site_xpos()[site], self.data.site_xmat()[site]);
        }
        let r = self.frame.rotation();
        let x_axis = [r[0], r[3], r[6]];
        self.robot
            .set_reference(&self.data, self.frame.z_axis(), x_axis);
        self.ee = self.robot.sense(&self.data);
        self.target = Target {
            pos: self.ee.pos,
            vel: [0.0; 3],
            yaw: self.ee.yaw,
        };
        self.diverged = false;
        self.steps = 0;
        self.kind = StepKind::Settle;
    }

    /// The validated configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The task frame (fixed at reset).
    pub fn frame(&self) -> &TaskFrame {
        &self.frame
    }

    /// The robot.
    pub fn robot(&self) -> &R {
        &self.robot
    }

    /// The box, in task-frame cm (`(min, max)` per axis), that holds the end effector and
    /// every geom that is not part of the robot, each by its bounding sphere at the current
    /// state: the scene that skill goals are meant to lie in. A plane counts by its origin
    /// only (MuJoCo gives it no bounding radius).
    pub fn scene_box_cm(&self) -> ([f64; 3], [f64; 3]) {
        let ee = self.frame.point_to_task_cm(&self.ee.pos);
        let (mut lo, mut hi) = (ee, ee);
        let rbound = self.data.model().geom_rbound();
        for (g, c) in self.data.geom_xpos().iter().enumerate() {
            if self.robot_geom[g] {
                continue;
            }
            let c = self.frame.point_to_task_cm(c);
            let r = TaskFrame::m_to_cm(rbound[g]);
            for k in 0..3 {
                lo[k] = lo[k].min(c[k] - r);
                hi[k] = hi[k].max(c[k] + r);
            }
        }
        (lo, hi)
    }

    /// The scene's walls in the task frame, cm, in the MJCF's order: every box geom of
    /// default class `wall` placed directly in `<worldbody>` (so fixed in the world) and
    /// named. Each comes with its centre, half-sizes and orientation in the task frame (the
    /// frame fixed at the last reset); [`WallBox::bounds_cm`] gives its extent. Not
    /// reported: class-`wall` geoms inside a `<body>`, of another type, or without a name,
    /// and every wall of a world built by [`World::from_model`] (a compiled model keeps no
    /// default classes).
    pub fn wall_boxes_cm(&self) -> Vec<WallBox> {
        let size = self.data.model().geom_size();
        let (xpos, xmat) = (self.data.geom_xpos(), self.data.geom_xmat());
        self.walls
            .iter()
            .map(|(g, name)| WallBox {
                name: name.clone(),
                centre_cm: self.frame.point_to_task_cm(&xpos[*g]),
                half_size_cm: size[*g].map(TaskFrame::m_to_cm),
                rotation: mat_t_mul(self.frame.rotation(), &xmat[*g]),
            })
            .collect()
    }

    /// MuJoCo's data (read access for tasks: object poses, contacts).
    pub fn data(&self) -> &Data {
        &self.data
    }

    /// MuJoCo's data, mutable: an escape hatch for tasks (placing objects after a reset).
    /// Call [`World::refresh`] after changing positions.
    pub fn data_mut(&mut self) -> &mut Data {
        &mut self.data
    }

    /// Simulated time since the last reset, s.
    pub fn time_s(&self) -> f64 {
        self.data.time()
    }

    /// Physics steps since the last reset.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Physics steps by purpose since the world was built.
    pub fn step_tally(&self) -> StepTally {
        self.tally
    }

    /// Whether a divergence is waiting for a reset.
    pub fn is_diverged(&self) -> bool {
        self.diverged
    }

    /// Recomputes derived quantities (`mj_forward`) and re-reads the end-effector.
    pub fn refresh(&mut self) {
        self.data.forward();
        self.ee = self.robot.sense(&self.data);
    }

    /// Re-anchors the hold target at the current end-effector pose (releases any push).
    pub fn hold_here(&mut self) {
        self.target = Target {
            pos: self.ee.pos,
            vel: [0.0; 3],
            yaw: self.ee.yaw,
        };
    }

    /// The current state in task-frame units.
    pub fn state(&self) -> State {
        let qpos = self.data.qpos();
        State {
            position_cm: self.frame.point_to_task_cm(&self.ee.pos),
            yaw_rad: self.robot.has_yaw().then_some(self.ee.yaw),
            objects: self
                .objects
                .iter()
                .map(|&(adr, slide)| {
                    if slide {
                        TaskFrame::m_to_cm(qpos[adr])
                    } else {
                        qpos[adr]
                    }
                })
                .collect(),
            gripper: self.gripper_reading(),
        }
    }

    fn gripper_reading(&self) -> Option<GripperReading> {
        let g = self.gripper.as_ref()?;
        let (length, force) = (self.data.actuator_length(), self.data.actuator_force());
        let n = g.out.len() as f64;
        let opening: f64 = g.out.iter().map(|&k| length[k]).sum::<f64>() / n;
        let effort: f64 = g.out.iter().map(|&k| force[k].abs()).sum::<f64>() / n;
        Some(GripperReading {
            opening_cm: TaskFrame::m_to_cm(opening),
            effort_n: effort,
        })
    }

    /// The desired (hold) position in the task frame, cm.
    pub fn hold_position_cm(&self) -> [f64; 3] {
        self.frame.point_to_task_cm(&self.target.pos)
    }

    /// Starts (`true`) or stops recording `qfrc_applied` after every control update, for
    /// replaying the same trajectory with bare `mj_step` (the benchmark does this).
    pub fn record_forces(&mut self, on: bool) {
        self.record = on.then(|| Vec::with_capacity(1 << 20));
    }

    /// Takes the recorded forces (`nv` values per step, in order).
    pub fn take_recorded_forces(&mut self) -> Vec<f64> {
        self.record.as_mut().map(std::mem::take).unwrap_or_default()
    }

    fn divergence(&self) -> Option<Divergence> {
        let w = self.data.warning();
        if w[mjtWarning::mjWARN_BADQPOS as usize].number > 0 {
            Some(Divergence::BadQpos)
        } else if w[mjtWarning::mjWARN_BADQVEL as usize].number > 0 {
            Some(Divergence::BadQvel)
        } else if w[mjtWarning::mjWARN_BADQACC as usize].number > 0 {
            Some(Divergence::BadQacc)
        } else if !(self.ee.pos.iter().all(|v| v.is_finite())
            && self.ee.vel.iter().all(|v| v.is_finite()))
        {
            Some(Divergence::NonFinite)
        } else {
            None
        }
    }

    fn health(&self) -> Health {
        let w = self.data.warning();
        Health {
            arena_full: w[mjtWarning::mjWARN_CONTACTFULL as usize].number
                + w[mjtWarning::mjWARN_CNSTRFULL as usize].number,
            bad_inertia: w[mjtWarning::mjWARN_INERTIA as usize].number,
        }
    }

    /// One physics step under the controller. No allocation.
    fn step(&mut self) -> Result<(), SimError> {
        let time_s = self.data.time();
        self.data.step1();
        self.ee = self.robot.control(&mut self.data, &self.target);
        if let Some(rec) = &mut self.record {
            rec.extend_from_slice(self.data.qfrc_applied());
        }
        self.data.step2();
        self.steps += 1;
        match self.kind {
            StepKind::Motion => self.tally.motion += 1,
            StepKind::Settle => self.tally.settle += 1,
            StepKind::Probe => self.tally.probe += 1,
        }
        match self.divergence() {
            None => Ok(()),
            Some(kind) => {
                self.diverged = true;
                Err(SimError::Diverged { kind, time_s })
            }
        }
    }

    fn in_contact(&self) -> bool {
        self.data.contact().iter().any(|c| {
            [c.geom1, c.geom2]
                .iter()
                .any(|&g| g >= 0 && self.robot_geom.get(g as usize).copied().unwrap_or(false))
        })
    }

    /// Squared end-effector speed, (m/s)^2.
    fn speed2(&self) -> f64 {
        dot(&self.ee.vel, &self.ee.vel)
    }

    /// Largest squared speed of a gripper actuator, (m/s)^2; 0 without a gripper or when
    /// `skill.settle_gripper` is off.
    fn gripper_speed2(&self) -> f64 {
        match &self.gripper {
            Some(g) if self.config.skill().settle_gripper => {
                let v = self.data.actuator_velocity();
                g.out.iter().map(|&k| v[k] * v[k]).fold(0.0, f64::max)
            }
            _ => 0.0,
        }
    }

    /// Steps with a fixed target until the end-effector settles, the settle timeout passes,
    /// or `max_steps` are taken. Returns the steps taken and whether it settled.
    fn settle(&mut self, max_steps: u64) -> Result<(u64, bool), SimError> {
        let s = self.config.skill();
        let dt = self.config.timestep_s();
        let v_tol = TaskFrame::cm_to_m(s.settle_speed_cm_s);
        let window = (s.settle_window_s / dt).round() as u64;
        let limit = ((s.settle_timeout_s / dt).round() as u64).min(max_steps);
        self.target.vel = [0.0; 3];
        let mut calm = 0;
        let mut n = 0;
        let mut settled = false;
        while n < limit {
            self.step()?;
            n += 1;
            if self.speed2().max(self.gripper_speed2()) < v_tol * v_tol {
                calm += 1;
                if calm > window {
                    settled = true;
                    break;
                }
            } else {
                calm = 0;
            }
        }
        self.refresh();
        Ok((n, settled))
    }

    /// The goal after action noise: `N(0, sigma^2 I)` added to the position
    /// (`skill.noise_sigma_cm`), then, on robots with yaw, `N(0, sigma_yaw^2)` to the yaw.
    /// Draws three standard normals from `rng`, plus one on robots with yaw, in that order.
    pub fn noisy_goal<G: Rng + ?Sized>(&self, goal: &Pose, rng: &mut G) -> Pose {
        let s = self.config.skill();
        let mut goal = *goal;
        for p in goal.position_cm.iter_mut() {
            let n: f64 = StandardNormal.sample(rng);
            *p += s.noise_sigma_cm * n;
        }
        if self.robot.has_yaw() {
            let n: f64 = StandardNormal.sample(rng);
            goal.yaw_rad += s.noise_sigma_yaw_rad * n;
        }
        goal
    }

    /// Executes `skill` with action noise ([`World::noisy_goal`], drawn from `rng`): the
    /// desired pose moves from the current end-effector pose along a straight line at
    /// `skill.speed_cm_s` to the noisy goal, then the end-effector settles; the skill stops
    /// early when the end-effector stalls in contact, or when `budget_s` of simulated time
    /// is used up. Afterwards the controller holds the last desired pose.
    pub fn execute<G: Rng + ?Sized>(
        &mut self,
        skill: &Skill,
        rng: &mut G,
        budget_s: f64,
    ) -> Result<SkillOutcome, SimError> {
        let goal = self.noisy_goal(&skill.goal, rng);
        self.run(goal, skill.gripper, budget_s)
    }

    /// Executes `skill` exactly, without action noise (resets to a start pose, scripted
    /// moves).
    pub fn execute_exact(
        &mut self,
        skill: &Skill,
        budget_s: f64,
    ) -> Result<SkillOutcome, SimError> {
        self.run(skill.goal, skill.gripper, budget_s)
    }

    /// A skill to `goal`: the gripper command, the straight line, then the settle or the
    /// hold after a stall or a timeout.
    fn run(
        &mut self,
        goal: Pose,
        gripper: Option<GripperCommand>,
        budget_s: f64,
    ) -> Result<SkillOutcome, SimError> {
        self.start_skill(&goal, gripper)?;
        let s = self.config.skill().clone();
        let dt = self.config.timestep_s();
        let budget_steps = budget_steps(budget_s, dt);
        let line = self.plan_line(&goal, &s, dt);
        let stall = Stall::new(&s, dt);

        let t0 = self.data.time();
        let steps0 = self.steps;
        self.kind = StepKind::Motion;
        let motion = self.follow_line(&line, &stall, budget_steps)?;
        self.kind = StepKind::Settle;
        let (stop, taken) = self.end_line(&motion, budget_steps, &s, &stall, dt)?;
        let distance = motion.distance + dist(&motion.prev, &self.ee.pos);
        debug_assert_eq!(taken, self.steps - steps0);
        Ok(SkillOutcome {
            state: self.state(),
            noisy_goal: goal,
            duration_s: self.data.time() - t0,
            distance_cm: TaskFrame::m_to_cm(distance),
            stop,
            health: self.health(),
            steps: self.steps - steps0,
        })
    }

    /// Refuses a diverged world, a non-finite goal or a gripper command without a gripper;
    /// applies the gripper command.
    fn start_skill(
        &mut self,
        goal: &Pose,
        gripper: Option<GripperCommand>,
    ) -> Result<(), SimError> {
        if self.diverged {
            return Err(SimError::NeedsReset);
        }
        let g = [
            goal.position_cm[0],
            goal.position_cm[1],
            goal.position_cm[2],
            goal.yaw_rad,
        ];
        if g.iter().any(|v| !v.is_finite()) {
            return Err(SimError::NonFiniteGoal(g));
        }
        if let Some(cmd) = gripper {
            let Some(g) = &self.gripper else {
                return Err(SimError::NoGripper);
            };
            let value = match cmd {
                GripperCommand::Open => g.open,
                GripperCommand::Close => g.closed,
            };
            let ctrl = self.data.ctrl_mut();
            for &a in &g.ctrl {
                ctrl[a] = value;
            }
        }
        Ok(())
    }

    /// The straight line from the current end-effector pose to `goal`, at `skill.speed_cm_s`
    /// (or slower, when the yaw at `skill.yaw_speed_rad_s` takes longer), in whole steps.
    fn plan_line(&self, goal: &Pose, s: &SkillParams, dt: f64) -> Line {
        let start = self.ee.pos;
        let yaw0 = self.ee.yaw;
        let end = self.frame.point_to_world_m(&goal.position_cm);
        let dyaw = if self.robot.has_yaw() {
            goal.yaw_rad - yaw0
        } else {
            0.0
        };
        let delta = sub(&end, &start);
        let len = dot(&delta, &delta).sqrt();
        let t_line = (len / TaskFrame::cm_to_m(s.speed_cm_s)).max(dyaw.abs() / s.yaw_speed_rad_s);
        let steps = ((t_line / dt).ceil() as u64).max(1);
        let t_line = steps as f64 * dt;
        Line {
            start,
            delta,
            yaw0,
            dyaw,
            steps,
            vel: [delta[0] / t_line, delta[1] / t_line, delta[2] / t_line],
        }
    }

    /// Moves the desired pose along `line` until its end, a stall or the step budget.
    fn follow_line(
        &mut self,
        line: &Line,
        stall: &Stall,
        budget_steps: u64,
    ) -> Result<Motion, SimError> {
        let mut m = Motion {
            stop: Stop::Settled,
            taken: 0,
            distance: 0.0,
            prev: self.ee.pos,
        };
        let mut stalled_for = 0;
        for i in 1..=line.steps {
            if m.taken >= budget_steps {
                m.stop = Stop::TimedOut;
                break;
            }
            let f = i as f64 / line.steps as f64;
            for k in 0..3 {
                self.target.pos[k] = line.start[k] + f * line.delta[k];
            }
            self.target.vel = if i < line.steps { line.vel } else { [0.0; 3] };
            self.target.yaw = line.yaw0 + f * line.dyaw;
            self.step()?;
            m.taken += 1;
            m.distance += dist(&m.prev, &self.ee.pos);
            m.prev = self.ee.pos;
            if self.is_stalling(stall) {
                stalled_for += 1;
                if stalled_for >= stall.steps {
                    m.stop = Stop::Stalled;
                    break;
                }
            } else {
                stalled_for = 0;
            }
        }
        Ok(m)
    }

    /// Slow, lagging behind the desired position, and in contact.
    fn is_stalling(&self, stall: &Stall) -> bool {
        self.speed2() < stall.speed * stall.speed
            && dist2(&self.target.pos, &self.ee.pos) > stall.lag * stall.lag
            && self.in_contact()
    }

    /// After the line: a line run to its end settles (within the budget left), and an
    /// end-effector still blocked short of the goal is held with the bounded push; a stall
    /// is held with the push, a timeout where it is. Returns why the skill ended and the
    /// steps of the whole skill.
    fn end_line(
        &mut self,
        motion: &Motion,
        budget_steps: u64,
        s: &SkillParams,
        stall: &Stall,
        dt: f64,
    ) -> Result<(Stop, u64), SimError> {
        let mut stop = motion.stop;
        let mut taken = motion.taken;
        if stop == Stop::Settled {
            let left = budget_steps.saturating_sub(taken);
            let (n, settled) = self.settle(left)?;
            taken += n;
            let timeout_steps = (s.settle_timeout_s / dt).round() as u64;
            if !settled && n >= left && left < timeout_steps {
                // The budget, not the settle timeout, ended it.
                stop = Stop::TimedOut;
            }
            if s.press_when_settled_blocked
                && dist2(&self.target.pos, &self.ee.pos) > stall.lag * stall.lag
                && self.in_contact()
            {
                // Blocked short of the goal without a stall being detected (e.g. a slow
                // slide along a wall): hold it like a stall.
                self.bounded_press(s.stall_press_cm);
                self.refresh();
            }
        } else {
            if stop == Stop::Stalled {
                self.bounded_press(s.stall_press_cm);
            }
            self.target.vel = [0.0; 3];
            self.refresh();
        }
        Ok((stop, taken))
    }

    /// Holds the contact with a bounded push: the hold target becomes the actual position
    /// moved `press_cm` (less if the lag is smaller) along the lag (`skill.stall_press_cm`).
    fn bounded_press(&mut self, press_cm: f64) {
        let lag = sub(&self.target.pos, &self.ee.pos);
        let n = dot(&lag, &lag).sqrt();
        let press = TaskFrame::cm_to_m(press_cm).min(n);
        if n > 0.0 {
            for (k, l) in lag.iter().enumerate() {
                self.target.pos[k] = self.ee.pos[k] + l / n * press;
            }
        }
        self.target.vel = [0.0; 3];
    }

    /// Probes the local contact constraints at the current hold pose (perturbations from
    /// the configuration, each settled out and back) and fits `dx = A dx_d`.
    pub fn probe(&mut self) -> Result<ProbeOutcome, ProbeError<SimError>> {
        if self.diverged {
            return Err(ProbeError::Target {
                index: 0,
                dx_d: [0.0; 3],
                source: SimError::NeedsReset,
            });
        }
        let t0 = self.data.time();
        let steps0 = self.steps;
        let config = self.config.probe().clone();
        self.kind = StepKind::Probe;
        let result = contact_probe::probe(&mut Prober { world: self }, &config);
        self.kind = StepKind::Settle;
        let result = result?;
        Ok(ProbeOutcome {
            result,
            duration_s: self.data.time() - t0,
            steps: self.steps - steps0,
        })
    }

    /// The augmented state `z = <s, o_m>`: the state, then a probe.
    pub fn observe(&mut self) -> Result<Observation, ProbeError<SimError>> {
        let state = self.state();
        let probe = self.probe()?;
        Ok(Observation {
            state,
            mode: probe.result.mode(),
            probe: probe.result,
            probe_duration_s: probe.duration_s,
        })
    }
}

/// The world as a probe target: displace the hold target, settle, measure, go back, settle.
struct Prober<'a, R: Robot> {
    world: &'a mut World<R>,
}

impl<R: Robot> Perturb for Prober<'_, R> {
    type Error = SimError;

    fn perturb(&mut self, dx_d: Vec3) -> Result<Vec3, SimError> {
        let w = &mut *self.world;
        let hold = w.target;
        let x0 = w.ee.pos;
        let d = w.frame.vector_to_world_m(&dx_d);
        w.target.pos = add(&hold.pos, &d);
        w.settle(u64::MAX)?;
        let x1 = w.ee.pos;
        w.target = hold;
        w.settle(u64::MAX)?;
        let dx = sub(&x1, &x0);
        Ok(w.frame.vector_to_task_cm(&dx))
    }
}
