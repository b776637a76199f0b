//! Simulation parameters: [`SimParams`] (serde, defaults documented) -> [`SimParams::check`]
//! -> [`SimConfig`] (validated, private fields). Units: time in seconds; lengths and speeds in
//! centimetres (task frame), like the rest of the crate's API; gains as closed-loop natural
//! frequencies (rad/s) and damping ratios, so both robots share one set of defaults.

use contact_probe::{ProbeConfig, ProbeParams};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// MuJoCo integrator used for every world (overrides the model's `<option integrator>`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Integrator {
    /// Semi-implicit Euler.
    Euler,
    /// Implicit in velocity, with the Coriolis terms dropped (MuJoCo's recommended default).
    ImplicitFast,
    /// Fully implicit in velocity.
    Implicit,
}

/// Cartesian impedance gains, written as the closed-loop behaviour of the end-effector.
///
/// The controller is operational-space: `F = Lambda (w^2 e - 2 zeta w (v - v_d))`, with
/// `Lambda` the end-effector inertia, so the response is the same second-order system on
/// either robot whatever its mass. The force is then mapped by `tau = J^T F + bias`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImpedanceParams {
    /// Translational natural frequency, rad/s. Default 60 (our choice: a 0.5 cm probe step
    /// settles to 1% in about 0.11 s, and `w dt = 0.12` keeps the explicit force update
    /// stable; 40 made every probe about 30% slower for no gain in accuracy).
    pub omega: f64,
    /// Translational damping ratio. Default 1 (critical: no overshoot into walls).
    pub zeta: f64,
    /// Rotational natural frequency, rad/s (orientation hold / yaw). Default 60.
    pub omega_rot: f64,
    /// Rotational damping ratio. Default 1.
    pub zeta_rot: f64,
    /// Largest translational force the controller applies, N. Default 40 (our choice: caps
    /// the push into a wall to that of a gentle Sawyer in its force-limited mode). Beyond
    /// it, or beyond `max_moment_nm`, the whole wrench is scaled down.
    pub max_force_n: f64,
    /// Largest moment the controller applies, N m. Default 20.
    pub max_moment_nm: f64,
    /// Null-space posture stiffness of the arm, N m/rad. Default 10 (weak: holds the elbow,
    /// never fights the task).
    pub posture_stiffness: f64,
    /// Null-space posture damping of the arm, N m s/rad. Default 2.
    pub posture_damping: f64,
    /// Recompute the end-effector Jacobian and inertia `Lambda` (`mj_jacSite`, an
    /// `mj_solveM` and a Cholesky factor) every this many steps; 1 = every step. Position and
    /// orientation errors are read fresh every step. Default 4 (our choice: 8 ms, during
    /// which a 5 cm/s move changes the configuration by 0.4 mm; it roughly halves our
    /// per-step cost on top of MuJoCo's).
    pub inertia_update_steps: u32,
}

impl Default for ImpedanceParams {
    fn default() -> Self {
        Self {
            omega: 60.0,
            zeta: 1.0,
            omega_rot: 60.0,
            zeta_rot: 1.0,
            max_force_n: 40.0,
            max_moment_nm: 20.0,
            posture_stiffness: 10.0,
            posture_damping: 2.0,
            inertia_update_steps: 4,
        }
    }
}

/// Skill execution: speed, action noise, settle and stall criteria.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SkillParams {
    /// Speed of the desired pose along the straight line, cm/s. Default 5 (our choice: a
    /// 10 cm skill takes 2 s, gentle enough that contacts stall rather than bounce).
    pub speed_cm_s: f64,
    /// Yaw speed of the desired pose, rad/s (robots with a yaw degree of freedom). Default 1.
    pub yaw_speed_rad_s: f64,
    /// Standard deviation of the zero-mean Gaussian noise added to each goal position, cm.
    /// Default 1 (paper, Sec. V-A).
    pub noise_sigma_cm: f64,
    /// Standard deviation of the goal-yaw noise, rad. Default 0 (the paper perturbs positions).
    pub noise_sigma_yaw_rad: f64,
    /// Settled: end-effector speed below this, cm/s ... Default 0.2 (moves at most 0.004 cm
    /// over the window).
    pub settle_speed_cm_s: f64,
    /// ... for this long, s. Default 0.02 (10 steps at 2 ms).
    pub settle_window_s: f64,
    /// Give up settling after this long, s (the state is then taken as it is). Default 0.3
    /// (a free-space settle takes about 0.12 s; in frictional contact the end-effector can
    /// creep for seconds, and waiting for it would make every probe there cost 6 s).
    pub settle_timeout_s: f64,
    /// Stalled: in contact, speed below this, cm/s ... Default 0.5 (a tenth of the speed).
    pub stall_speed_cm_s: f64,
    /// ... for this long, s ... Default 0.1.
    pub stall_window_s: f64,
    /// ... while the desired position leads the actual one by more than this, cm. Default 0.3.
    pub stall_lag_cm: f64,
    /// After a stall the controller holds the actual position pushed this far further along
    /// the lag (less if the lag is smaller), cm. Default 0.5 (our choice: equal to the probe
    /// size, so a probe of the blocked axis reads about 0 whatever the stall timing; the lag
    /// itself depends on the speed and the stall window).
    pub stall_press_cm: f64,
    /// Also hold with the bounded push when the skill ran its whole line and settled while
    /// still blocked in contact short of its goal (lag above `stall_lag_cm`). Default true.
    /// With `false` such a skill keeps pulling towards its goal at the controller's full
    /// force, and the probe's small perturbations can free the end-effector after its state
    /// was recorded: the next skill then starts centimetres away from it (up to 9.6 cm seen
    /// in a Maze filmstrip, docs/DECISIONS.md, section 15).
    #[serde(default = "yes")]
    pub press_when_settled_blocked: bool,
    /// A skill (and each settle of the probe) also waits for the gripper's fingers to come
    /// to rest below `settle_speed_cm_s`, as a real gripper's blocking command does, so that
    /// the state after a grasp is read with the fingers closed, not on their way. Default
    /// true; `false` settles on the end-effector alone, so after a grasp without palm
    /// motion the state is read with the fingers still 0.9 cm short of the bar
    /// (docs/DECISIONS.md, section 16).
    #[serde(default = "yes")]
    pub settle_gripper: bool,
}

fn yes() -> bool {
    true
}

impl Default for SkillParams {
    fn default() -> Self {
        Self {
            speed_cm_s: 5.0,
            yaw_speed_rad_s: 1.0,
            noise_sigma_cm: 1.0,
            noise_sigma_yaw_rad: 0.0,
            settle_speed_cm_s: 0.2,
            settle_window_s: 0.02,
            settle_timeout_s: 0.3,
            stall_speed_cm_s: 0.5,
            stall_window_s: 0.1,
            stall_lag_cm: 0.3,
            stall_press_cm: 0.5,
            press_when_settled_blocked: true,
            settle_gripper: true,
        }
    }
}

/// A gripper driven by position actuators of the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperParams {
    /// Actuator names; every one gets the same control value.
    pub actuators: Vec<String>,
    /// Control value for "open".
    pub open: f64,
    /// Control value for "closed".
    pub closed: f64,
}

/// Everything a world needs besides the model and the robot binding.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    /// Physics timestep, s. Default 0.002 (MuJoCo's default; measured stable in contact).
    pub timestep_s: f64,
    /// Integrator. Default `ImplicitFast`.
    pub integrator: Integrator,
    /// Cartesian impedance gains.
    pub impedance: ImpedanceParams,
    /// Skill execution.
    pub skill: SkillParams,
    /// Contact probe (perturbation set and size, cm). Default: +/- 0.5 cm along x, y, z.
    pub probe: ProbeParams,
    /// Site whose pose at reset defines the task frame; `None`: the world frame.
    pub task_frame_site: Option<String>,
    /// Keyframe to reset to; `None`: the model's `qpos0` plus the robot's home posture.
    pub keyframe: Option<String>,
    /// Joints whose positions join the state after the end-effector pose (task object
    /// coordinates, e.g. a drawer's opening): slide joints in cm, hinge joints in rad.
    pub object_joints: Vec<String>,
    /// Optional gripper.
    pub gripper: Option<GripperParams>,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            timestep_s: 0.002,
            integrator: Integrator::ImplicitFast,
            impedance: ImpedanceParams::default(),
            skill: SkillParams::default(),
            probe: ProbeParams::default(),
            task_frame_site: None,
            keyframe: None,
            object_joints: Vec::new(),
            gripper: None,
        }
    }
}

fn positive(field: &'static str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ConfigError::OutOfRange {
            field,
            value,
            expected: "finite and > 0",
        })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ConfigError::OutOfRange {
            field,
            value,
            expected: "finite and >= 0",
        })
    }
}

impl SimParams {
    /// Validates every field; the error names the first offending one (timestep, then
    /// impedance, skill, probe and gripper, each in field order).
    pub fn check(&self) -> Result<SimConfig, ConfigError> {
        let dt = check_timestep(self.timestep_s)?;
        check_impedance(&self.impedance, dt)?;
        check_skill(&self.skill)?;
        let probe = self.probe.check().map_err(ConfigError::Probe)?;
        if let Some(g) = &self.gripper {
            check_gripper(g)?;
        }
        Ok(SimConfig {
            params: self.clone(),
            probe,
        })
    }
}

/// The timestep: positive and at most 10 ms.
fn check_timestep(timestep_s: f64) -> Result<f64, ConfigError> {
    let dt = positive("timestep_s", timestep_s)?;
    if dt > 0.01 {
        return Err(ConfigError::OutOfRange {
            field: "timestep_s",
            value: dt,
            expected: "<= 0.01 s (contacts need small steps)",
        });
    }
    Ok(dt)
}

/// The gains: natural frequencies positive and stable with timestep `dt`, damping ratios in
/// `(0, 5]`, force and moment limits positive, posture gains non-negative, the inertia
/// update period 1 to 100 steps.
fn check_impedance(i: &ImpedanceParams, dt: f64) -> Result<(), ConfigError> {
    for (field, omega) in [
        ("impedance.omega", i.omega),
        ("impedance.omega_rot", i.omega_rot),
    ] {
        positive(field, omega)?;
        if omega * dt > 0.5 {
            return Err(ConfigError::Unstable {
                field,
                omega,
                timestep_s: dt,
            });
        }
    }
    for (field, zeta) in [
        ("impedance.zeta", i.zeta),
        ("impedance.zeta_rot", i.zeta_rot),
    ] {
        positive(field, zeta)?;
        if zeta > 5.0 {
            return Err(ConfigError::OutOfRange {
                field,
                value: zeta,
                expected: "<= 5",
            });
        }
    }
    positive("impedance.max_force_n", i.max_force_n)?;
    positive("impedance.max_moment_nm", i.max_moment_nm)?;
    non_negative("impedance.posture_stiffness", i.posture_stiffness)?;
    non_negative("impedance.posture_damping", i.posture_damping)?;
    if i.inertia_update_steps == 0 || i.inertia_update_steps > 100 {
        return Err(ConfigError::OutOfRange {
            field: "impedance.inertia_update_steps",
            value: f64::from(i.inertia_update_steps),
            expected: "1 ..= 100 steps",
        });
    }
    Ok(())
}

/// The skill settings: speeds, timeouts and windows positive or non-negative as each needs,
/// and the settle window shorter than the settle timeout.
fn check_skill(s: &SkillParams) -> Result<(), ConfigError> {
    positive("skill.speed_cm_s", s.speed_cm_s)?;
    positive("skill.yaw_speed_rad_s", s.yaw_speed_rad_s)?;
    non_negative("skill.noise_sigma_cm", s.noise_sigma_cm)?;
    non_negative("skill.noise_sigma_yaw_rad", s.noise_sigma_yaw_rad)?;
    positive("skill.settle_speed_cm_s", s.settle_speed_cm_s)?;
    non_negative("skill.settle_window_s", s.settle_window_s)?;
    positive("skill.settle_timeout_s", s.settle_timeout_s)?;
    positive("skill.stall_speed_cm_s", s.stall_speed_cm_s)?;
    positive("skill.stall_window_s", s.stall_window_s)?;
    non_negative("skill.stall_lag_cm", s.stall_lag_cm)?;
    non_negative("skill.stall_press_cm", s.stall_press_cm)?;
    if s.settle_window_s >= s.settle_timeout_s {
        return Err(ConfigError::OutOfRange {
            field: "skill.settle_window_s",
            value: s.settle_window_s,
            expected: "< skill.settle_timeout_s",
        });
    }
    Ok(())
}

/// The gripper: at least one actuator, finite control values.
fn check_gripper(g: &GripperParams) -> Result<(), ConfigError> {
    if g.actuators.is_empty() {
        return Err(ConfigError::Empty {
            field: "gripper.actuators",
        });
    }
    for (field, v) in [("gripper.open", g.open), ("gripper.closed", g.closed)] {
        if !v.is_finite() {
            return Err(ConfigError::OutOfRange {
                field,
                value: v,
                expected: "finite",
            });
        }
    }
    Ok(())
}

/// Validated simulation settings (only from [`SimParams::check`]).
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    params: SimParams,
    probe: ProbeConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimParams::default()
            .check()
            .expect("the default simulation parameters are valid")
    }
}

impl SimConfig {
    /// The parameters this configuration was validated from.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// The validated probe configuration.
    pub fn probe(&self) -> &ProbeConfig {
        &self.probe
    }

    /// Timestep, s.
    pub fn timestep_s(&self) -> f64 {
        self.params.timestep_s
    }

    /// Impedance gains.
    pub fn impedance(&self) -> &ImpedanceParams {
        &self.params.impedance
    }

    /// Skill settings.
    pub fn skill(&self) -> &SkillParams {
        &self.params.skill
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(p: &SimParams) -> &'static str {
        match p.check() {
            Err(ConfigError::OutOfRange { field, .. })
            | Err(ConfigError::Unstable { field, .. })
            | Err(ConfigError::Empty { field }) => field,
            Err(ConfigError::Probe(_)) => "probe",
            Ok(_) => "ok",
        }
    }

    #[test]
    fn defaults_are_valid() {
        let c = SimConfig::default();
        assert_eq!(c.timestep_s(), 0.002);
        assert_eq!(c.skill().noise_sigma_cm, 1.0);
        assert_eq!(c.probe().perturbations().len(), 6);
    }

    #[test]
    fn each_rule_names_its_field() {
        let d = SimParams::default;
        let cases: Vec<(SimParams, &str)> = vec![
            (
                SimParams {
                    timestep_s: 0.0,
                    ..d()
                },
                "timestep_s",
            ),
            (
                SimParams {
                    timestep_s: 0.02,
                    ..d()
                },
                "timestep_s",
            ),
            (
                SimParams {
                    timestep_s: f64::NAN,
                    ..d()
                },
                "timestep_s",
            ),
            (
                SimParams {
                    impedance: ImpedanceParams {
                        omega: 300.0,
                        ..Default::default()
                    },
                    ..d()
                },
                "impedance.omega",
            ),
            (
                SimParams {
                    impedance: ImpedanceParams {
                        omega_rot: -1.0,
                        ..Default::default()
                    },
                    ..d()
                },
                "impedance.omega_rot",
            ),
            (
                SimParams {
                    impedance: ImpedanceParams {
                        zeta: 6.0,
                        ..Default::default()
                    },
                    ..d()
                },
                "impedance.zeta",
            ),
            (
                SimParams {
                    impedance: ImpedanceParams {
                        max_force_n: 0.0,
                        ..Default::default()
                    },
                    ..d()
                },
                "impedance.max_force_n",
            ),
            (
                SimParams {
                    impedance: ImpedanceParams {
                        posture_damping: -1.0,
                        ..Default::default()
                    },
                    ..d()
                },
                "impedance.posture_damping",
            ),
            (
                SimParams {
                    skill: SkillParams {
                        speed_cm_s: 0.0,
                        ..Default::default()
                    },
                    ..d()
                },
                "skill.speed_cm_s",
            ),
            (
                SimParams {
                    skill: SkillParams {
                        noise_sigma_cm: -0.1,
                        ..Default::default()
                    },
                    ..d()
                },
                "skill.noise_sigma_cm",
            ),
            (
                SimParams {
                    skill: SkillParams {
                        settle_window_s: 0.5,
                        ..Default::default()
                    },
                    ..d()
                },
                "skill.settle_window_s",
            ),
            (
                SimParams {
                    skill: SkillParams {
                        stall_press_cm: -1.0,
                        ..Default::default()
                    },
                    ..d()
                },
                "skill.stall_press_cm",
            ),
            (
                SimParams {
                    probe: ProbeParams::default().size_cm(0.0),
                    ..d()
                },
                "probe",
            ),
            (
                SimParams {
                    gripper: Some(GripperParams {
                        actuators: vec![],
                        open: 0.0,
                        closed: 1.0,
                    }),
                    ..d()
                },
                "gripper.actuators",
            ),
            (
                SimParams {
                    gripper: Some(GripperParams {
                        actuators: vec!["g".into()],
                        open: 0.0,
                        closed: f64::INFINITY,
                    }),
                    ..d()
                },
                "gripper.closed",
            ),
        ];
        for (p, field) in cases {
            assert_eq!(field_of(&p), field, "{p:?}");
        }
        // The instability rule is its own variant.
        let p = SimParams {
            impedance: ImpedanceParams {
                omega: 300.0,
                ..Default::default()
            },
            ..d()
        };
        assert!(matches!(p.check(), Err(ConfigError::Unstable { .. })));
    }

    #[test]
    fn params_round_trip_through_ron_and_fill_defaults() {
        let p = SimParams {
            task_frame_site: Some("task".into()),
            ..SimParams::default()
        };
        let text = ron::to_string(&p).unwrap();
        assert_eq!(ron::from_str::<SimParams>(&text).unwrap(), p);
        let partial: SimParams = ron::from_str("(skill: (speed_cm_s: 8.0))").unwrap();
        assert_eq!(partial.skill.speed_cm_s, 8.0);
        assert_eq!(partial.skill.noise_sigma_cm, 1.0);
        assert!(ron::from_str::<SimParams>("(skil: ())").is_err());
    }
}
