//! The robots: a floating end-effector and the Sawyer arm, behind one [`Robot`] trait, and
//! the operational-space Cartesian impedance law they share.
//!
//! Law (world frame, SI), evaluated after `mj_step1` every step:
//! `a = [w^2 (x_d - x) + 2 zeta w (v_d - v);  w_r^2 e_r - 2 zeta_r w_r omega]` (task-space
//! acceleration, translation plus the controlled rotation rows), `F = Lambda a` with
//! `Lambda = (J M^-1 J^T)^-1` (translational part clamped to `max_force_n`), and
//! `qfrc_applied = qfrc_bias + J^T F + (I - J^T Lambda J M^-1) (K_n (q_0 - q) - D_n qdot)`
//! on the robot's own degrees of freedom (the null-space posture term only for the arm).

use mujoco_rs::mujoco_c::{mj_jacSite, mj_solveM};
use mujoco_rs::prelude::{MjData, MjModel, MjtJoint, MjtObjBase};
use serde::{Deserialize, Serialize};

use crate::config::ImpedanceParams;
use crate::error::LoadError;
use crate::linalg::{
    axis_angle, chol_solve, cholesky, cross, dot, mat_mul, mat_mul_bt, mat_vec, rotation_error,
};

/// The simulation data type of every world (the data owns its model).
pub type Data = MjData<Box<MjModel>>;

/// The controller's reference, in the world frame, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Desired end-effector position, m.
    pub pos: [f64; 3],
    /// Desired end-effector velocity (feed-forward), m/s.
    pub vel: [f64; 3],
    /// Desired yaw about the task z axis relative to the reference orientation, rad.
    pub yaw: f64,
}

/// The end-effector as the controller saw it this step (world frame, SI).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct EeState {
    /// Position, m.
    pub pos: [f64; 3],
    /// Linear velocity, m/s.
    pub vel: [f64; 3],
    /// Yaw about the task z axis relative to the reference orientation, rad (0 without yaw;
    /// NaN from [`Robot::control`], which skips the trigonometry: use [`Robot::sense`]).
    pub yaw: f64,
}

/// A robot driven by the Cartesian impedance law.
///
/// Implementations bind names of a loaded model to indices once ([`Robot::bind`]); the
/// per-step [`Robot::control`] must not allocate.
pub trait Robot: Sized {
    /// Names and settings that bind the robot to a model.
    type Params: Clone + std::fmt::Debug;

    /// Short name for messages and benchmark labels.
    const KIND: &'static str;

    /// Resolves the robot's joints and end-effector site in `model`.
    fn bind(
        model: &MjModel,
        params: &Self::Params,
        gains: &ImpedanceParams,
    ) -> Result<Self, LoadError>;

    /// Writes the robot's home posture into `qpos` (called after `mj_resetData`, unless a
    /// keyframe is used).
    fn set_home(&self, qpos: &mut [f64]);

    /// Whether the robot controls yaw about the task z axis.
    fn has_yaw(&self) -> bool;

    /// The end-effector site id.
    fn site(&self) -> usize;

    /// The robot's joint ids (used to find its bodies for contact detection).
    fn joints(&self) -> &[usize];

    /// Sets the task frame's yaw axis (world) and the reference orientation (the
    /// end-effector's current orientation), after a reset and `mj_forward`.
    fn set_reference(&mut self, data: &Data, yaw_axis: [f64; 3], x_axis: [f64; 3]);

    /// Reads the end-effector state and writes `qfrc_applied` for `target`. Call between
    /// `mj_step1` and `mj_step2`.
    fn control(&mut self, data: &mut Data, target: &Target) -> EeState;

    /// Reads the end-effector state only (after `mj_forward` or `mj_kinematics`).
    fn sense(&mut self, data: &Data) -> EeState;
}

/// Which rotation rows the task space has.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Rotation {
    /// Translation only (the orientation is fixed by the joints).
    None,
    /// Yaw about the task z axis only.
    Yaw,
    /// Full orientation: held at the reference, turned by the desired yaw.
    Full,
}

/// Scratch and gains of the operational-space impedance law (shared by both robots).
#[derive(Debug)]
struct Impedance {
    nv: usize,
    site: usize,
    rotation: Rotation,
    /// Robot degrees of freedom (dof indices) and their qpos addresses.
    dofs: Vec<usize>,
    qpos_adr: Vec<usize>,
    /// Posture target per robot dof (empty: no posture term).
    posture: Vec<f64>,
    /// Joint torque limits per robot dof, applied to the total (empty: none).
    torque_limits: Vec<f64>,
    gains: ImpedanceParams,
    yaw_axis: [f64; 3],
    x_axis: [f64; 3],
    /// Reference orientation (row-major), yaw 0.
    r_ref: [f64; 9],
    /// Desired orientation for `rd_yaw` (recomputed only when the desired yaw changes).
    rd: [f64; 9],
    rd_yaw: f64,
    // scratch
    jacp: Vec<f64>,
    jacr: Vec<f64>,
    j: Vec<f64>,
    x: Vec<f64>,
    tau: Vec<f64>,
    y: Vec<f64>,
    lam_inv: [f64; 36],
    /// Steps since `x` and the factor of `lam_inv` were computed; `chol_ok` of that factor.
    age: u32,
    chol_ok: bool,
}

impl Impedance {
    fn new(
        model: &MjModel,
        site: usize,
        joints: &[usize],
        rotation: Rotation,
        gains: &ImpedanceParams,
    ) -> Self {
        let nv = model.ffi().nv as usize;
        let dofadr = model.jnt_dofadr();
        let qposadr = model.jnt_qposadr();
        let dofs: Vec<usize> = joints.iter().map(|&j| dofadr[j] as usize).collect();
        let qpos_adr = joints.iter().map(|&j| qposadr[j] as usize).collect();
        let k = 3 + match rotation {
            Rotation::None => 0,
            Rotation::Yaw => 1,
            Rotation::Full => 3,
        };
        Self {
            nv,
            site,
            rotation,
            dofs,
            qpos_adr,
            posture: Vec::new(),
            torque_limits: Vec::new(),
            gains: gains.clone(),
            yaw_axis: [0.0, 0.0, 1.0],
            x_axis: [1.0, 0.0, 0.0],
            r_ref: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            rd: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            rd_yaw: 0.0,
            jacp: vec![0.0; 3 * nv],
            jacr: vec![0.0; 3 * nv],
            j: vec![0.0; k * nv],
            x: vec![0.0; k * nv],
            tau: vec![0.0; nv],
            y: vec![0.0; nv],
            lam_inv: [0.0; 36],
            age: u32::MAX,
            chol_ok: false,
        }
    }

    fn k(&self) -> usize {
        self.j.len() / self.nv.max(1)
    }

    fn set_reference(&mut self, data: &Data, yaw_axis: [f64; 3], x_axis: [f64; 3]) {
        self.age = u32::MAX;
        self.yaw_axis = yaw_axis;
        self.x_axis = x_axis;
        self.r_ref = data.site_xmat()[self.site];
        self.rd = self.r_ref;
        self.rd_yaw = 0.0;
    }

    fn jacobian(&mut self, data: &Data) {
        let jacr = if self.rotation == Rotation::None {
            std::ptr::null_mut()
        } else {
            self.jacr.as_mut_ptr()
        };
        // SAFETY: model and data belong together; the buffers hold 3 * nv values each (or
        // jacr is null, which MuJoCo skips) and `site` was checked at bind time.
        unsafe {
            mj_jacSite(
                data.model().ffi(),
                data.ffi(),
                self.jacp.as_mut_ptr(),
                jacr,
                self.site as i32,
            );
        }
    }

    fn yaw_of(&self, r: &[f64; 9]) -> f64 {
        // R_rel = R R_ref^T, applied to the task x axis, read in the task xy plane.
        let rel = mat_mul_bt(r, &self.r_ref);
        let v = mat_vec(&rel, &self.x_axis);
        let ey = cross(&self.yaw_axis, &self.x_axis);
        dot(&v, &ey).atan2(dot(&v, &self.x_axis))
    }

    /// Position and velocity; the yaw (trigonometry) only when `with_yaw`.
    fn state(&self, data: &Data, with_yaw: bool) -> EeState {
        let nv = self.nv;
        let qvel = data.qvel();
        let mut vel = [0.0; 3];
        for (r, v) in vel.iter_mut().enumerate() {
            let row = &self.jacp[r * nv..(r + 1) * nv];
            *v = row.iter().zip(qvel).map(|(a, b)| a * b).sum();
        }
        let yaw = match self.rotation {
            Rotation::None => 0.0,
            _ if with_yaw => self.yaw_of(&data.site_xmat()[self.site]),
            _ => f64::NAN,
        };
        EeState {
            pos: data.site_xpos()[self.site],
            vel,
            yaw,
        }
    }

    fn sense(&mut self, data: &Data) -> EeState {
        self.jacobian(data);
        self.state(data, true)
    }

    /// One step of the law: reads the end-effector, writes `qfrc_applied` on the robot's
    /// dofs. The Jacobian and the inertia are refreshed every `inertia_update_steps` steps;
    /// position and orientation are read fresh every step.
    fn control(&mut self, data: &mut Data, target: &Target) -> EeState {
        let refresh = self.age >= self.gains.inertia_update_steps;
        if refresh {
            self.jacobian(data);
        }
        let ee = self.state(data, false);
        let mut acc = self.translation_rows(target, &ee, refresh);
        if self.rotation != Rotation::None {
            self.rotation_rows(data, target, refresh, &mut acc);
        }
        if refresh {
            self.refresh_inertia(data);
        }
        self.age += 1;
        let force = self.wrench(acc);
        self.task_torques(&force);
        if !self.posture.is_empty() && self.chol_ok {
            self.null_space_posture(data);
        }
        self.apply_torques(data);
        ee
    }

    /// The translational task Jacobian rows (copied on `refresh`) and the desired
    /// translational acceleration `w^2 (x_d - x) + 2 zeta w (v_d - v)`.
    fn translation_rows(&mut self, target: &Target, ee: &EeState, refresh: bool) -> [f64; 6] {
        let nv = self.nv;
        let g = &self.gains;
        let mut acc = [0.0; 6];
        if refresh {
            self.j[..3 * nv].copy_from_slice(&self.jacp);
        }
        for (i, a) in acc.iter_mut().take(3).enumerate() {
            *a = g.omega * g.omega * (target.pos[i] - ee.pos[i])
                + 2.0 * g.zeta * g.omega * (target.vel[i] - ee.vel[i]);
        }
        acc
    }

    /// The rotational task Jacobian rows (on `refresh`) and the desired rotational
    /// acceleration `w_r^2 e_r - 2 zeta_r w_r omega` in `acc[3..]`: the yaw component only,
    /// or all three.
    fn rotation_rows(&mut self, data: &Data, target: &Target, refresh: bool, acc: &mut [f64; 6]) {
        let nv = self.nv;
        let r = data.site_xmat()[self.site];
        if target.yaw != self.rd_yaw {
            self.rd = mat_mul(&axis_angle(&self.yaw_axis, target.yaw), &self.r_ref);
            self.rd_yaw = target.yaw;
        }
        let e = rotation_error(&self.rd, &r);
        let mut omega = [0.0; 3];
        let qvel = data.qvel();
        for (i, w) in omega.iter_mut().enumerate() {
            let row = &self.jacr[i * nv..(i + 1) * nv];
            *w = row.iter().zip(qvel).map(|(a, b)| a * b).sum();
        }
        let (wr, zr) = (self.gains.omega_rot, self.gains.zeta_rot);
        match self.rotation {
            Rotation::Yaw => {
                let u = self.yaw_axis;
                if refresh {
                    for c in 0..nv {
                        self.j[3 * nv + c] = u[0] * self.jacr[c]
                            + u[1] * self.jacr[nv + c]
                            + u[2] * self.jacr[2 * nv + c];
                    }
                }
                acc[3] = wr * wr * dot(&u, &e) - 2.0 * zr * wr * dot(&u, &omega);
            }
            Rotation::Full => {
                if refresh {
                    self.j[3 * nv..6 * nv].copy_from_slice(&self.jacr);
                }
                for i in 0..3 {
                    acc[3 + i] = wr * wr * e[i] - 2.0 * zr * wr * omega[i];
                }
            }
            Rotation::None => {}
        }
    }

    /// `X = M^-1 J^T` (as rows) and `Lambda^-1 = J X^T`, factored (the inertia changes with
    /// the configuration only, so this runs every `inertia_update_steps` steps).
    fn refresh_inertia(&mut self, data: &mut Data) {
        let nv = self.nv;
        let k = self.k();
        // SAFETY: `x` and `j` hold k * nv values; mj_step1 has factored M for this state.
        unsafe {
            mj_solveM(
                data.model().ffi(),
                data.ffi_mut(),
                self.x.as_mut_ptr(),
                self.j.as_ptr(),
                k as i32,
            );
        }
        for a in 0..k {
            for b in 0..=a {
                let ja = &self.j[a * nv..(a + 1) * nv];
                let xb = &self.x[b * nv..(b + 1) * nv];
                let v: f64 = ja.iter().zip(xb).map(|(p, q)| p * q).sum();
                self.lam_inv[a * 6 + b] = v;
                self.lam_inv[b * 6 + a] = v;
            }
            // Tiny regularisation against singular poses.
            self.lam_inv[a * 6 + a] += 1e-9;
        }
        self.chol_ok = cholesky(&mut self.lam_inv, k);
        self.age = 0;
    }

    /// The task-space wrench `F = Lambda a` (zero when `Lambda^-1` could not be factored),
    /// saturated.
    ///
    /// Saturation scales the whole wrench (not each part), so the achieved task-space
    /// acceleration keeps the commanded direction (`s F = Lambda (s a)`); clamping the force
    /// alone breaks the translation-rotation decoupling and destabilised the arm.
    fn wrench(&self, acc: [f64; 6]) -> [f64; 6] {
        let k = self.k();
        let g = &self.gains;
        let mut force = acc;
        if self.chol_ok {
            chol_solve(&self.lam_inv, k, &mut force);
        } else {
            force = [0.0; 6];
        }
        let fn2 = force[0] * force[0] + force[1] * force[1] + force[2] * force[2];
        let mn2: f64 = force[3..k].iter().map(|m| m * m).sum();
        let mut scale: f64 = 1.0;
        if fn2 > g.max_force_n * g.max_force_n {
            scale = scale.min(g.max_force_n / fn2.sqrt());
        }
        if mn2 > g.max_moment_nm * g.max_moment_nm {
            scale = scale.min(g.max_moment_nm / mn2.sqrt());
        }
        if scale < 1.0 {
            for f in force.iter_mut().take(k) {
                *f *= scale;
            }
        }
        force
    }

    /// `tau = J^T F`, over all dofs.
    fn task_torques(&mut self, force: &[f64; 6]) {
        let nv = self.nv;
        let k = self.k();
        self.tau.fill(0.0);
        for (r, f) in force.iter().take(k).enumerate() {
            let row = &self.j[r * nv..(r + 1) * nv];
            for (t, jv) in self.tau.iter_mut().zip(row) {
                *t += jv * f;
            }
        }
    }

    /// Adds the null-space posture term `y - J^T Lambda (X y)` to `tau`, with
    /// `y = K_n (q_0 - q) - D_n qdot` on the robot's dofs.
    fn null_space_posture(&mut self, data: &Data) {
        let nv = self.nv;
        let k = self.k();
        let g = &self.gains;
        self.y.fill(0.0);
        let qpos = data.qpos();
        let qvel = data.qvel();
        for (i, (&d, &a)) in self.dofs.iter().zip(&self.qpos_adr).enumerate() {
            self.y[d] =
                g.posture_stiffness * (self.posture[i] - qpos[a]) - g.posture_damping * qvel[d];
        }
        let mut w = [0.0; 6];
        for (r, wr) in w.iter_mut().take(k).enumerate() {
            let xr = &self.x[r * nv..(r + 1) * nv];
            *wr = xr.iter().zip(&self.y).map(|(p, q)| p * q).sum();
        }
        chol_solve(&self.lam_inv, k, &mut w);
        for (d, t) in self.tau.iter_mut().enumerate() {
            let mut jt = 0.0;
            for (r, wr) in w.iter().take(k).enumerate() {
                jt += self.j[r * nv + d] * wr;
            }
            *t += self.y[d] - jt;
        }
    }

    /// Adds the bias forces, clamps to the torque limits and writes `qfrc_applied`, on the
    /// robot's own dofs only: the task's objects keep their physics.
    fn apply_torques(&mut self, data: &mut Data) {
        let bias = data.qfrc_bias();
        for &d in &self.dofs {
            self.tau[d] += bias[d];
        }
        for (&d, &limit) in self.dofs.iter().zip(&self.torque_limits) {
            self.tau[d] = self.tau[d].clamp(-limit, limit);
        }
        let applied = data.qfrc_applied_mut();
        for &d in &self.dofs {
            applied[d] = self.tau[d];
        }
    }
}

fn find(
    model: &MjModel,
    kind: MjtObjBase,
    name: &str,
    needed_by: &'static str,
) -> Result<usize, LoadError> {
    let kind_name = match kind {
        MjtObjBase::mjOBJ_SITE => "site",
        MjtObjBase::mjOBJ_JOINT => "joint",
        MjtObjBase::mjOBJ_ACTUATOR => "actuator",
        MjtObjBase::mjOBJ_KEY => "keyframe",
        _ => "object",
    };
    // mj_name2id takes a C string; a name with NUL cannot exist in a model.
    if name.contains('\0') {
        return Err(LoadError::MissingName {
            kind: kind_name,
            name: name.to_owned(),
            needed_by,
        });
    }
    model
        .name_to_id(kind, name)
        .ok_or_else(|| LoadError::MissingName {
            kind: kind_name,
            name: name.to_owned(),
            needed_by,
        })
}

pub(crate) fn find_id(
    model: &MjModel,
    kind: MjtObjBase,
    name: &str,
    needed_by: &'static str,
) -> Result<usize, LoadError> {
    find(model, kind, name, needed_by)
}

fn joint_of_type(
    model: &MjModel,
    name: &str,
    ty: MjtJoint,
    needed_by: &'static str,
) -> Result<usize, LoadError> {
    let id = find(model, MjtObjBase::mjOBJ_JOINT, name, needed_by)?;
    if model.jnt_type()[id] != ty {
        return Err(LoadError::JointType {
            name: name.to_owned(),
            expected: match ty {
                MjtJoint::mjJNT_SLIDE => "slide",
                MjtJoint::mjJNT_HINGE => "hinge",
                _ => "other",
            },
            needed_by,
        });
    }
    Ok(id)
}

/// Names that bind a [`FloatingEe`] to a model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FloatingParams {
    /// The end-effector site. Default `ee`.
    pub site: String,
    /// Three slide joints (any axes spanning 3-D). Default `ee_x`, `ee_y`, `ee_z`.
    pub slides: [String; 3],
    /// Optional hinge joint about the task z axis for yaw. Default `None`.
    pub yaw_hinge: Option<String>,
}

impl Default for FloatingParams {
    fn default() -> Self {
        Self {
            site: "ee".into(),
            slides: ["ee_x".into(), "ee_y".into(), "ee_z".into()],
            yaw_hinge: None,
        }
    }
}

/// A floating end-effector: a body on three slide joints (plus an optional yaw hinge),
/// driven by the impedance law with gravity compensation. The fast default for tests.
#[derive(Debug)]
pub struct FloatingEe {
    ctl: Impedance,
    joints: Vec<usize>,
}

impl Robot for FloatingEe {
    type Params = FloatingParams;
    const KIND: &'static str = "floating";

    fn bind(
        model: &MjModel,
        p: &FloatingParams,
        gains: &ImpedanceParams,
    ) -> Result<Self, LoadError> {
        let site = find(
            model,
            MjtObjBase::mjOBJ_SITE,
            &p.site,
            "FloatingParams.site",
        )?;
        let mut joints = Vec::with_capacity(4);
        for s in &p.slides {
            joints.push(joint_of_type(
                model,
                s,
                MjtJoint::mjJNT_SLIDE,
                "FloatingParams.slides",
            )?);
        }
        let rotation = match &p.yaw_hinge {
            Some(h) => {
                joints.push(joint_of_type(
                    model,
                    h,
                    MjtJoint::mjJNT_HINGE,
                    "FloatingParams.yaw_hinge",
                )?);
                Rotation::Yaw
            }
            None => Rotation::None,
        };
        Ok(Self {
            ctl: Impedance::new(model, site, &joints, rotation, gains),
            joints,
        })
    }

    fn set_home(&self, _qpos: &mut [f64]) {}

    fn has_yaw(&self) -> bool {
        self.ctl.rotation != Rotation::None
    }

    fn site(&self) -> usize {
        self.ctl.site
    }

    fn joints(&self) -> &[usize] {
        &self.joints
    }

    fn set_reference(&mut self, data: &Data, yaw_axis: [f64; 3], x_axis: [f64; 3]) {
        self.ctl.set_reference(data, yaw_axis, x_axis);
    }

    fn control(&mut self, data: &mut Data, target: &Target) -> EeState {
        self.ctl.control(data, target)
    }

    fn sense(&mut self, data: &Data) -> EeState {
        self.ctl.sense(data)
    }
}

/// Names and posture that bind a [`Sawyer`] to a model (defaults match
/// `assets/sawyer/sawyer.xml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SawyerParams {
    /// The end-effector site. Default `attachment_site` (the flange).
    pub site: String,
    /// The seven arm joints, base to wrist. Default `right_j0` .. `right_j6`.
    pub joints: [String; 7],
    /// Home posture, rad (Menagerie's `home` keyframe); also the null-space posture target.
    pub home: [f64; 7],
    /// Optional joint torque limits, N m, applied to the total torque (gravity compensation
    /// included). Default `None`: Menagerie's actuator force ranges (80, 80, 40, 40, 9, 9, 9)
    /// saturate the wrist under the model's armature of 1 kg m^2 at the default gains, and
    /// the arm then loses its orientation.
    pub torque_limits: Option<[f64; 7]>,
}

impl Default for SawyerParams {
    fn default() -> Self {
        Self {
            site: "attachment_site".into(),
            joints: std::array::from_fn(|i| format!("right_j{i}")),
            home: [0.0, -1.18, 0.0, 2.18, 0.0, 0.57, 3.3161],
            torque_limits: None,
        }
    }
}

/// The Sawyer arm under operational-space impedance control: position and full
/// orientation (held, turned by the desired yaw), null-space posture control toward home.
#[derive(Debug)]
pub struct Sawyer {
    ctl: Impedance,
    joints: Vec<usize>,
    home: [f64; 7],
}

impl Robot for Sawyer {
    type Params = SawyerParams;
    const KIND: &'static str = "sawyer";

    fn bind(model: &MjModel, p: &SawyerParams, gains: &ImpedanceParams) -> Result<Self, LoadError> {
        let site = find(model, MjtObjBase::mjOBJ_SITE, &p.site, "SawyerParams.site")?;
        let mut joints = Vec::with_capacity(7);
        for j in &p.joints {
            joints.push(joint_of_type(
                model,
                j,
                MjtJoint::mjJNT_HINGE,
                "SawyerParams.joints",
            )?);
        }
        let mut ctl = Impedance::new(model, site, &joints, Rotation::Full, gains);
        ctl.posture = p.home.to_vec();
        ctl.torque_limits = p.torque_limits.map(|l| l.to_vec()).unwrap_or_default();
        Ok(Self {
            ctl,
            joints,
            home: p.home,
        })
    }

    fn set_home(&self, qpos: &mut [f64]) {
        for (&a, &h) in self.ctl.qpos_adr.iter().zip(&self.home) {
            qpos[a] = h;
        }
    }

    fn has_yaw(&self) -> bool {
        true
    }

    fn site(&self) -> usize {
        self.ctl.site
    }

    fn joints(&self) -> &[usize] {
        &self.joints
    }

    fn set_reference(&mut self, data: &Data, yaw_axis: [f64; 3], x_axis: [f64; 3]) {
        self.ctl.set_reference(data, yaw_axis, x_axis);
    }

    fn control(&mut self, data: &mut Data, target: &Target) -> EeState {
        self.ctl.control(data, target)
    }

    fn sense(&mut self, data: &Data) -> EeState {
        self.ctl.sense(data)
    }
}
