//! Atalante's passive walking controller, thesis §2.3 (Figure 2.8): the
//! offline trajectory stabilized by DCM feedback (2.18) and admittance
//! control (2.19) inside the hierarchical inverse kinematics SoT₁
//! (2.38)–(2.45), whose joint accelerations are integrated twice into joint
//! targets tracked by a high-gain PD (2.46).
//!
//! Everything is expressed in the world frame. The thesis writes the CoM
//! quantities in the local frame under the support foot (§2.1.1); the two
//! differ by a translation along the ground and a yaw that the feet tasks
//! keep at its nominal value, and every quantity below is a difference or a
//! derivative, so the laws are the same.
//!
//! [`PassiveController::tick`] allocates nothing once built.

use num_dual::Dual64;

use exo_model::spatial::Mat3;
use exo_model::{
    Data, FrameId, Model, ReferenceFrame, center_of_mass, center_of_mass_velocity, com_jacobian,
    forward_kinematics_acceleration, forward_kinematics_velocity, frame_classical_acceleration, frame_jacobian,
    frame_jacobian_drift, frame_placement, frame_velocity,
};

use crate::playback::Reference;
use crate::stack_of_tasks::{
    HardConstraints, HierarchicalSolver, Level, SotDims, SotSettings, SotStatus, StackProblem,
};

/// Gains and limits of the passive controller. From TOML ([`PassiveSettings::load`], `exo-run
/// play --gains FILE --gain key=value`): every field optional, the defaults below, unknown keys
/// refused.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PassiveSettings {
    /// Control period [s].
    pub dt: f64,
    /// DCM feedback (2.18): `k_p`, `k_i`, `k_d` per horizontal axis; `k_p` derived when absent
    /// ([`TaskGains::derive`]).
    pub dcm_kp: Option<[f64; 2]>,
    pub dcm_ki: [f64; 2],
    pub dcm_kd: [f64; 2],
    /// Bound on `|∫(ξ* − ξ)|` per axis [m s] (anti wind-up).
    pub dcm_integral_limit: f64,
    /// Cut-off [Hz] of the low-pass on the finite difference of ξ (for k_d).
    pub dcm_velocity_cutoff: f64,
    /// Admittance gain A of (2.19) per axis [1/s²].
    pub admittance: Option<[f64; 2]>,
    /// Feet pose tasks (2.38)–(2.40): stiffness [1/s²] and damping [1/s].
    pub feet_kp: Option<f64>,
    pub feet_kd: Option<f64>,
    /// Back orientation task (2.43)–(2.44).
    pub back_kp: Option<f64>,
    pub back_kd: Option<f64>,
    /// Joint posture task (2.45).
    pub posture_kp: Option<f64>,
    pub posture_kd: Option<f64>,
    /// One bound on every actuated joint's target acceleration [rad/s²] (2.29) instead of the
    /// model's ([`joint_acceleration_caps`]).
    pub max_joint_acceleration: Option<f64>,
    /// Horizon [s] over which the position limits are kept (2.29).
    pub bound_horizon: f64,
    /// PD (2.46) on the actuated joints, from the model ([`joint_pd_gains`]): joint j's
    /// stiffness is its effort limit over `pd_saturation_error` [rad] (the tracking error at which
    /// the PD alone asks the whole effort), at most `I_j pd_max_bandwidth²` [rad/s]; its damping
    /// `2 ζ √(K_p J_j)` with `ζ = pd_damping_ratio` and `J_j` the drive's reflected inertia.
    pub pd_saturation_error: f64,
    pub pd_max_bandwidth: f64,
    pub pd_damping_ratio: f64,
    /// Cut-off [Hz] of the first-order low-pass on the measured joint velocity of the PD's
    /// damping term, as a drive filters its encoder's difference; 0: unfiltered.
    pub pd_velocity_cutoff: f64,
    /// One stiffness and one damping for every joint instead of the model's (optional).
    pub pd_kp: Option<f64>,
    pub pd_kd: Option<f64>,
    /// Add the nominal torques τ* of the artifact to the PD (feed-forward).
    pub feedforward: bool,
    /// Time constant [s] with which the integrated joint targets return to
    /// the nominal joints (0: no leak, the pure double integration of q̈ₜ,
    /// which winds up when the PD saturates: the robot then falls within
    /// 2 s on the flat-foot gait; 5 ms walks it, see docs/passive-controller.md).
    pub target_leak: f64,
    /// Time constant [s] with which the joint offsets of the CoM correction return to the
    /// reference. The correction is the joint motion that (2.18)–(2.19) ask for beyond the
    /// reference CoM acceleration (the stack solved a second time with c̈* instead of c̈^d: the
    /// difference, in the null space of the feet tasks), integrated twice into the targets as in
    /// thesis §2.3 but leaking at this slower rate instead of `target_leak`: it is what gives the
    /// DCM feedback its authority (docs/passive-controller.md). 50 ms: at 0.3 s it winds up and
    /// the flat-foot walk drifts 23 cm; at 30 ms the foot-rolling gait tracks best (1.2 cm) but
    /// pushes are absorbed as well.
    pub com_correction_leak: f64,
}

/// Default [`PassiveSettings::pd_saturation_error`] [rad].
pub const PD_SATURATION_ERROR: f64 = 0.04;
/// Default [`PassiveSettings::pd_max_bandwidth`] [rad/s].
pub const PD_MAX_BANDWIDTH: f64 = 150.0;
/// Default damping ratio of the joint PD.
pub const PD_DAMPING_RATIO: f64 = 0.7;
/// Default [`PassiveSettings::pd_velocity_cutoff`] [Hz].
pub const PD_VELOCITY_CUTOFF: f64 = 0.0;

/// Joint PD gains (2.46) from the model, in actuated order. `I_j = M_jj(q = 0)` is the joint's
/// reflected inertia (CRBA: the actuator's armature, [`exo_model::model::Joint::armature`], plus
/// the composite inertia of the bodies the joint moves);
/// `K_p = min(effort_j / pd_saturation_error, I_j pd_max_bandwidth²)`, `K_d = 2 ζ √(K_p J_j)` with
/// `J_j` the drive's reflected inertia alone (the armature; `I_j` for a joint without one): the
/// part of the joint's inertia present in every phase, where the link side ranges from a swing
/// foot's 0.05 to a stance ankle's 122 kg m². Damping on the whole `I_j` (10 kg m² at a hip)
/// tracked the foot-rolling gait worse (docs/passive-controller.md).
/// `pd_kp` / `pd_kd`, when set, replace the stiffness / damping of every joint.
pub fn joint_pd_gains(model: &Model, s: &PassiveSettings) -> (Vec<f64>, Vec<f64>) {
    let mut data = Data::new(model);
    let m = exo_model::crba(model, &mut data, &vec![0.0; model.nq()]);
    model
        .actuated()
        .map(|j| {
            let i = m[(j.idx, j.idx)];
            let w = s.pd_max_bandwidth;
            let kp = s.pd_kp.unwrap_or((j.limits.effort / s.pd_saturation_error).min(i * w * w));
            let id = if j.armature > 0.0 { j.armature } else { i };
            let kd = s.pd_kd.unwrap_or(2.0 * s.pd_damping_ratio * (kp * id).sqrt());
            (kp, kd)
        })
        .unzip()
}

/// Task bandwidths in units of the LIP's natural frequency ω₀ ([`lip_frequency`]), by which
/// [`TaskGains::derive`] scales the task gains to a robot's size (dynamic similarity: a biped
/// half as tall falls √2 times faster, and its tasks must track √2 times faster). They are the
/// gains tuned by hand on the 155 kg exoskeleton of the committed gaits, written in units of its
/// ω₀ = 3.31 rad/s and rounded (docs/your-robot.md, "Gains").
/// DCM feedback (2.18): `k_p = 0.9 ω₀`.
pub const DCM_KP_PER_OMEGA: f64 = 0.9;
/// Admittance (2.19): `A = 2.75 ω₀²`.
pub const ADMITTANCE_PER_OMEGA2: f64 = 2.75;
/// Feet pose tasks (2.38)–(2.40): natural frequency `6 ω₀`, critically damped.
pub const FEET_BANDWIDTH_PER_OMEGA: f64 = 6.0;
/// Back orientation (2.43)–(2.44) and joint posture (2.45): natural frequency `3 ω₀`, critically
/// damped.
pub const BACK_POSTURE_BANDWIDTH_PER_OMEGA: f64 = 3.0;

/// The natural frequency `ω₀ = √(g / z₀)` of the robot's Linear Inverted Pendulum (2.17), with
/// `z₀` the height of the CoM above the mean height of the `feet` frames in the model's neutral
/// configuration (legs straight for the committed robots). An error when there are no feet or
/// `z₀` is not above 0.1 m (no pendulum to scale the gains by).
pub fn lip_frequency(model: &Model, feet: &[FrameId]) -> Result<f64, String> {
    if feet.is_empty() {
        return Err("no feet frames: the LIP height the task gains are derived from is undefined".into());
    }
    let mut data = Data::new(model);
    exo_model::forward_kinematics(model, &mut data, &model.neutral());
    let com = center_of_mass(model, &mut data).0[2];
    let soles = feet.iter().map(|&f| frame_placement(model, &data, f).trans.0[2]).sum::<f64>() / feet.len() as f64;
    let z0 = com - soles;
    if !(z0.is_finite() && z0 > 0.1) {
        return Err(format!(
            "the CoM of model `{}` is {z0} m above its feet frames in the neutral pose: the task gains cannot be \
             derived from a LIP that low; set dcm_kp, admittance, feet_kp/kd, back_kp/kd and posture_kp/kd",
            model.name
        ));
    }
    Ok((exo_model::model::STANDARD_GRAVITY / z0).sqrt())
}

/// The task gains the controller runs with: each one the settings give, else derived from the
/// LIP frequency ω₀ of the model ([`lip_frequency`], the constants above): `k_p = 0.9 ω₀` (2.18),
/// `A = 2.75 ω₀²` (2.19), the feet tasks (2.38)–(2.40) at `6 ω₀` and the back (2.43) and
/// posture (2.45) tasks at `3 ω₀`, critically damped (`K_p = ω_n²`, `K_d = 2 ω_n`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TaskGains {
    /// ω₀ [rad/s] the derived gains come from (NaN when every gain is given).
    pub omega0: f64,
    pub dcm_kp: [f64; 2],
    pub admittance: [f64; 2],
    pub feet_kp: f64,
    pub feet_kd: f64,
    pub back_kp: f64,
    pub back_kd: f64,
    pub posture_kp: f64,
    pub posture_kd: f64,
}

impl TaskGains {
    /// The settings' gains, the missing ones derived from ω₀ of `model` with its `feet`
    /// ([`lip_frequency`], whose error is returned when a gain must be derived).
    pub fn derive(model: &Model, feet: &[FrameId], s: &PassiveSettings) -> Result<TaskGains, String> {
        let given = s.dcm_kp.is_some()
            && s.admittance.is_some()
            && [s.feet_kp, s.feet_kd, s.back_kp, s.back_kd, s.posture_kp, s.posture_kd].iter().all(Option::is_some);
        let w = if given { f64::NAN } else { lip_frequency(model, feet)? };
        let (wf, wb) = (FEET_BANDWIDTH_PER_OMEGA * w, BACK_POSTURE_BANDWIDTH_PER_OMEGA * w);
        Ok(TaskGains {
            omega0: w,
            dcm_kp: s.dcm_kp.unwrap_or([DCM_KP_PER_OMEGA * w; 2]),
            admittance: s.admittance.unwrap_or([ADMITTANCE_PER_OMEGA2 * w * w; 2]),
            feet_kp: s.feet_kp.unwrap_or(wf * wf),
            feet_kd: s.feet_kd.unwrap_or(2.0 * wf),
            back_kp: s.back_kp.unwrap_or(wb * wb),
            back_kd: s.back_kd.unwrap_or(2.0 * wb),
            posture_kp: s.posture_kp.unwrap_or(wb * wb),
            posture_kd: s.posture_kd.unwrap_or(2.0 * wb),
        })
    }
}

/// The bound on each actuated joint's target acceleration (2.29) [rad/s²], in actuated order:
/// `max_joint_acceleration` when the settings give one, else the joint's effort limit over its
/// drive's reflected inertia (the armature, from the URDF's transmission), the acceleration the
/// drive's whole torque gives its own rotor and so the most it can give the joint under any
/// load. A joint without a transmission says nothing of its drive: its bound is then the effort
/// over the inertia, about its axis, of the one link it carries, the lightest load it ever moves
/// (generous; not the whole subtree's `M_jj`, which a stance joint's acceleration can exceed, the
/// ground pushing). A joint without an effort limit gets an infinite bound, which
/// [`PassiveController::new`] refuses.
pub fn joint_acceleration_caps(model: &Model, s: &PassiveSettings) -> Vec<f64> {
    model
        .actuated()
        .map(|j| {
            s.max_joint_acceleration.unwrap_or_else(|| {
                let inertia = if j.armature > 0.0 {
                    j.armature
                } else {
                    let axis = j.motion_subspace();
                    axis.dot(&j.inertia.mul_motion(&axis))
                };
                j.limits.effort / inertia
            })
        })
        .collect()
}

/// Gain `α = dt / (dt + 1/(2π f_c))` of the first-order low-pass `y += α (x − y)` sampled at
/// `dt` (backward Euler of `ẏ = 2π f_c (x − y)`); 1 (no filter) for `f_c = 0`.
pub fn velocity_filter_gain(cutoff_hz: f64, dt: f64) -> f64 {
    if cutoff_hz > 0.0 { dt / (dt + 1.0 / (2.0 * std::f64::consts::PI * cutoff_hz)) } else { 1.0 }
}

impl Default for PassiveSettings {
    fn default() -> Self {
        PassiveSettings {
            dt: 1e-3,
            dcm_kp: None,
            dcm_ki: [0.0, 0.0],
            dcm_kd: [0.0, 0.0],
            dcm_integral_limit: 0.1,
            dcm_velocity_cutoff: 20.0,
            admittance: None,
            feet_kp: None,
            feet_kd: None,
            back_kp: None,
            back_kd: None,
            posture_kp: None,
            posture_kd: None,
            max_joint_acceleration: None,
            bound_horizon: 0.05,
            pd_saturation_error: PD_SATURATION_ERROR,
            pd_max_bandwidth: PD_MAX_BANDWIDTH,
            pd_damping_ratio: PD_DAMPING_RATIO,
            pd_velocity_cutoff: PD_VELOCITY_CUTOFF,
            pd_kp: None,
            pd_kd: None,
            feedforward: true,
            target_leak: 0.005,
            com_correction_leak: 0.05,
        }
    }
}

impl PassiveSettings {
    /// From an optional TOML file and overrides `key=value` (TOML dotted keys, e.g.
    /// `pd_kp=4000`), each applied over the file; the values checked. Errors name the file (or
    /// the override) and the field.
    pub fn load(file: Option<&std::path::Path>, overrides: &[String]) -> Result<PassiveSettings, String> {
        PassiveSettings::load_over(toml::Table::new(), file, overrides)
    }

    /// [`PassiveSettings::load`] over `base` (a robot description's `[gains]`).
    pub fn load_over(
        base: toml::Table,
        file: Option<&std::path::Path>,
        overrides: &[String],
    ) -> Result<PassiveSettings, String> {
        let (table, origin) = crate::toml_layers::load_over(base, file, overrides, "controller gains")?;
        let s: PassiveSettings =
            table.try_into().map_err(|e: toml::de::Error| format!("{origin}: {}", e.to_string().trim_end()))?;
        s.validate().map_err(|m| format!("{origin}: {m}"))?;
        Ok(s)
    }

    /// Every gain finite and ≥ 0; the period, the acceleration bound and the horizon positive.
    pub fn validate(&self) -> Result<(), String> {
        let named = [
            ("dt", self.dt),
            ("dcm_kp[0]", self.dcm_kp.map_or(0.0, |k| k[0])),
            ("dcm_kp[1]", self.dcm_kp.map_or(0.0, |k| k[1])),
            ("dcm_ki[0]", self.dcm_ki[0]),
            ("dcm_ki[1]", self.dcm_ki[1]),
            ("dcm_kd[0]", self.dcm_kd[0]),
            ("dcm_kd[1]", self.dcm_kd[1]),
            ("dcm_integral_limit", self.dcm_integral_limit),
            ("dcm_velocity_cutoff", self.dcm_velocity_cutoff),
            ("admittance[0]", self.admittance.map_or(0.0, |a| a[0])),
            ("admittance[1]", self.admittance.map_or(0.0, |a| a[1])),
            ("feet_kp", self.feet_kp.unwrap_or(0.0)),
            ("feet_kd", self.feet_kd.unwrap_or(0.0)),
            ("back_kp", self.back_kp.unwrap_or(0.0)),
            ("back_kd", self.back_kd.unwrap_or(0.0)),
            ("posture_kp", self.posture_kp.unwrap_or(0.0)),
            ("posture_kd", self.posture_kd.unwrap_or(0.0)),
            ("max_joint_acceleration", self.max_joint_acceleration.unwrap_or(1.0)),
            ("bound_horizon", self.bound_horizon),
            ("pd_saturation_error", self.pd_saturation_error),
            ("pd_max_bandwidth", self.pd_max_bandwidth),
            ("pd_damping_ratio", self.pd_damping_ratio),
            ("pd_velocity_cutoff", self.pd_velocity_cutoff),
            ("pd_kp", self.pd_kp.unwrap_or(0.0)),
            ("pd_kd", self.pd_kd.unwrap_or(0.0)),
            ("target_leak", self.target_leak),
            ("com_correction_leak", self.com_correction_leak),
        ];
        for (k, v) in named {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{k} = {v} must be finite and ≥ 0"));
            }
        }
        for (k, v) in [
            ("dt", self.dt),
            ("max_joint_acceleration", self.max_joint_acceleration.unwrap_or(1.0)),
            ("bound_horizon", self.bound_horizon),
            ("dcm_velocity_cutoff", self.dcm_velocity_cutoff),
            ("com_correction_leak", self.com_correction_leak),
        ] {
            if v <= 0.0 {
                return Err(format!("{k} = {v} must be positive"));
            }
        }
        Ok(())
    }
}

/// The measured state the controller runs on (from the estimator, or the
/// simulator's ground truth in tests).
#[derive(Clone, Copy, Debug)]
pub struct Measured<'a> {
    pub q: &'a [f64],
    pub v: &'a [f64],
    /// Measured CoP (2.9), world x-y.
    pub cop: [f64; 2],
}

/// The swing leg of a single-support step under Virtual Guides (thesis §3.1, §3.2.1): given, the
/// tick builds SoT₂ instead of SoT₁, and the swing joints get `tau` instead of the PD (2.46).
#[derive(Clone, Copy, Debug)]
pub struct SwingCommand<'a> {
    /// The swing foot (index in the controller's feet): its pose task leaves level 0.
    pub foot: usize,
    /// Velocity indices of the swing leg's joints.
    pub joints: &'a [usize],
    /// The guide's set-point `P(σ)`, its velocity `T(σ) σ̇` and acceleration
    /// `dT/dσ σ̇² + T σ̈` (swing-joint order).
    pub q: &'a [f64],
    pub v: &'a [f64],
    pub a: &'a [f64],
    /// Gains of the swing-joint task (3.30).
    pub kp: f64,
    pub kd: f64,
    /// The swing torques (3.12).
    pub tau: &'a [f64],
}

/// What the controller computed at a tick.
#[derive(Clone, Debug, Default)]
pub struct PassiveOutput {
    /// Actuated joint torques (2.46), clamped to the effort limits.
    pub tau: Vec<f64>,
    /// Joint targets `(q_t, q̇_t)` (actuated joints).
    pub q_target: Vec<f64>,
    pub v_target: Vec<f64>,
    /// SoT₁ solution q̈ₜ (all nv coordinates).
    pub qdd: Vec<f64>,
    /// Desired CoP p^d (2.18) and desired CoM acceleration c̈^d (2.19).
    pub cop_desired: [f64; 2],
    pub com_acc_desired: [f64; 2],
    /// Measured and reference CoM, DCM.
    pub com: [f64; 3],
    pub dcm: [f64; 2],
    /// Task error `‖J q̈ − b‖` of each SoT₁ level at the solution.
    pub task_errors: [f64; 4],
    pub status: Option<SotStatus>,
    /// Joint-limit bounds relaxed at this tick, and since the start (`joint_limit_bounds`).
    pub relaxed_bounds: usize,
    pub relaxed_bounds_total: usize,
    /// How q̈ was obtained at this tick, and the ticks since the start that needed a fallback.
    pub fallback: SotFallback,
    pub fallbacks: usize,
    /// Joint torques clamped to their URDF effort limit at this tick, and ticks since the start
    /// with at least one.
    pub torque_clamped: usize,
    pub torque_clamped_ticks: usize,
    /// Non-finite joint torques replaced by zero at this tick, and ticks since the start with at
    /// least one: a safety net (never seen), so that no non-finite torque reaches a drive.
    pub torque_non_finite: usize,
    pub torque_non_finite_ticks: usize,
}

/// How SoT₁'s q̈ was obtained at a tick; the discriminant is the code logged on `/sot/status`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[repr(u8)]
pub enum SotFallback {
    /// The stack with every joint-limit bound (the normal case).
    #[default]
    None = 0,
    /// The stack failed with the joint-limit bounds: solved again with `|q̈| ≤ a_max` only.
    AccelerationBoundOnly = 1,
    /// The stack failed again: q̈ is the posture task (2.45) clipped to the bounds.
    PostureTask = 2,
}

/// Bounds on one actuated joint's q̈ (thesis (2.29)) at position `q` and velocity `v`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointBounds {
    pub lower: f64,
    pub upper: f64,
    /// The velocity bound, or the position bound, could not hold with the ones before it.
    pub relaxed_velocity: bool,
    pub relaxed_position: bool,
}

/// The bounds on an actuated joint's q̈ from its limits, thesis (2.29): the acceleration limit
/// `|q̈| ≤ a_max`; the accelerations that bring the velocity within its limit after one tick `dt`;
/// those that keep the position within its range over the horizon `h` (`q + v h + q̈ h²/2`).
/// Where they cannot all hold (a joint already past a limit, or too fast to stop in time) they
/// are relaxed in a fixed order, each kept only as far as the ones before it allow:
/// acceleration (never relaxed: it is the drive's), then velocity, then position. A bound that
/// cannot hold is replaced by the end of the interval kept so far nearest to it (the strongest
/// braking the higher bounds allow), and reported. The interval is never empty.
pub fn joint_limit_bounds(q: f64, v: f64, lim: &exo_model::JointLimits, a_max: f64, dt: f64, h: f64) -> JointBounds {
    // [lo, hi] ∩ [l, u]; if empty, the end of [lo, hi] nearest to [l, u], twice.
    let restrict = |lo: f64, hi: f64, l: f64, u: f64| -> (f64, f64, bool) {
        let (nl, nu) = (lo.max(l), hi.min(u));
        if nl <= nu {
            (nl, nu, false)
        } else if l > hi {
            (hi, hi, true)
        } else {
            (lo, lo, true)
        }
    };
    let (lo, hi, relaxed_velocity) = restrict(-a_max, a_max, (-lim.velocity - v) / dt, (lim.velocity - v) / dt);
    let (lower, upper, relaxed_position) =
        restrict(lo, hi, 2.0 * (lim.lower - q - v * h) / (h * h), 2.0 * (lim.upper - q - v * h) / (h * h));
    JointBounds { lower, upper, relaxed_velocity, relaxed_position }
}

/// Errors of a tick.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PassiveError {
    #[error("the measured {0} is not finite")]
    NonFinite(&'static str),
    #[error("the SoT solver failed: {0:?}")]
    Solver(SotStatus),
}

const LEVELS: usize = 4;

/// The passive walking controller of thesis §2.3.
pub struct PassiveController {
    model: Model,
    settings: PassiveSettings,
    feet: Vec<FrameId>,
    back: FrameId,
    /// Velocity index of each actuated joint.
    actuated: Vec<usize>,
    data: Data<f64>,
    dual: Data<Dual64>,
    qd: Vec<Dual64>,
    vd: Vec<Dual64>,
    zero: Vec<f64>,
    solver: HierarchicalSolver,
    /// Row-major task matrices and right-hand sides per level.
    a: [Vec<f64>; LEVELS],
    b: [Vec<f64>; LEVELS],
    lower: Vec<f64>,
    upper: Vec<f64>,
    integral: [f64; 2],
    xi_prev: [f64; 2],
    xi_dot: [f64; 2],
    /// Joint (index in `Model::joints`) of each velocity coordinate.
    joint_of: Vec<usize>,
    /// Joint PD gains (2.46) in actuated order ([`joint_pd_gains`]).
    kp: Vec<f64>,
    kd: Vec<f64>,
    /// The measured joint velocities low-passed for the PD's damping (`pd_velocity_cutoff`).
    v_filtered: Vec<f64>,
    /// Integrated deviation of the joint targets from the nominal joints.
    dev_q: Vec<f64>,
    dev_v: Vec<f64>,
    b1_nom: Vec<f64>,
    zero_rhs: Vec<f64>,
    com_qdd: Vec<f64>,
    com_dev_q: Vec<f64>,
    com_dev_v: Vec<f64>,
    started: bool,
    /// Joints held by the posture task (2.45) alone, at the top level of the stack
    /// ([`PassiveController::hold_by_posture`]).
    posture_held: Vec<usize>,
    /// The task gains, given or derived ([`TaskGains::derive`]).
    gains: TaskGains,
    /// The bound on each actuated joint's target acceleration ([`joint_acceleration_caps`]).
    acceleration_caps: Vec<f64>,
    out: PassiveOutput,
    /// Nominal feet poses, velocities, accelerations; back orientation.
    nominal: Nominal,
}

#[derive(Clone, Debug)]
struct Nominal {
    feet_pos: Vec<[f64; 3]>,
    feet_rot: Vec<Mat3<f64>>,
    feet_vel: Vec<[f64; 6]>,
    feet_acc: Vec<[f64; 6]>,
    back_rot: Mat3<f64>,
    back_omega: [f64; 3],
    back_alpha: [f64; 3],
}

impl PassiveController {
    /// A controller for `model` (the one the artifact was solved for) with
    /// the given feet frames (the artifact's contact frames) and back frame.
    pub fn new(
        model: &Model,
        feet: &[&str],
        back: &str,
        settings: PassiveSettings,
    ) -> Result<PassiveController, String> {
        settings.validate().map_err(|m| format!("controller settings: {m}"))?;
        let frame =
            |name: &str| model.frame_id(name).ok_or_else(|| format!("no frame `{name}` in model {}", model.name));
        let feet: Vec<FrameId> = feet.iter().map(|f| frame(f)).collect::<Result<_, _>>()?;
        let back = frame(back)?;
        let nv = model.nv();
        let actuated: Vec<usize> = model.actuated().map(|j| j.idx).collect();
        let rows = [6 * feet.len() + nv, 2, 3, nv];
        let dims = SotDims {
            n: nv,
            max_levels: LEVELS,
            max_eq_rows: *rows.iter().max().expect("four levels"),
            max_ineq_rows: 0,
            max_hard_rows: 0,
        };
        let nu = actuated.len();
        let (kp, kd) = joint_pd_gains(model, &settings);
        let gains = TaskGains::derive(model, &feet, &settings)?;
        let acceleration_caps = joint_acceleration_caps(model, &settings);
        for (j, &a) in model.actuated().zip(&acceleration_caps) {
            if !(a.is_finite() && a > 0.0) {
                return Err(format!(
                    "joint `{}`: its effort limit {} over its drive's inertia gives no finite acceleration bound \
                     ({a}); set max_joint_acceleration",
                    j.name, j.limits.effort
                ));
            }
        }
        Ok(PassiveController {
            gains,
            acceleration_caps,
            kp,
            kd,
            v_filtered: vec![0.0; nu],
            model: model.clone(),
            settings,
            data: Data::new(model),
            dual: Data::new(model),
            qd: vec![Dual64::from(0.0); nv],
            vd: vec![Dual64::from(0.0); nv],
            zero: vec![0.0; nv],
            solver: HierarchicalSolver::new(dims, SotSettings::default()),
            a: rows.map(|r| vec![0.0; r * nv]),
            b: rows.map(|r| vec![0.0; r]),
            lower: vec![f64::NEG_INFINITY; nv],
            upper: vec![f64::INFINITY; nv],
            integral: [0.0; 2],
            xi_prev: [0.0; 2],
            xi_dot: [0.0; 2],
            joint_of: {
                let mut j = vec![0; nv];
                for (k, joint) in model.joints.iter().enumerate() {
                    j[joint.idx] = k;
                }
                j
            },
            dev_q: vec![0.0; nu],
            dev_v: vec![0.0; nu],
            b1_nom: vec![0.0; 2],
            zero_rhs: vec![0.0; 6 * feet.len() + nv],
            com_qdd: vec![0.0; nv],
            com_dev_q: vec![0.0; nu],
            com_dev_v: vec![0.0; nu],
            started: false,
            posture_held: Vec::new(),
            out: PassiveOutput {
                tau: vec![0.0; nu],
                q_target: vec![0.0; nu],
                v_target: vec![0.0; nu],
                qdd: vec![0.0; nv],
                ..PassiveOutput::default()
            },
            nominal: Nominal {
                feet_pos: vec![[0.0; 3]; feet.len()],
                feet_rot: vec![Mat3::identity(); feet.len()],
                feet_vel: vec![[0.0; 6]; feet.len()],
                feet_acc: vec![[0.0; 6]; feet.len()],
                back_rot: Mat3::identity(),
                back_omega: [0.0; 3],
                back_alpha: [0.0; 3],
            },
            feet,
            back,
            actuated,
        })
    }

    pub fn settings(&self) -> &PassiveSettings {
        &self.settings
    }

    /// The task gains it runs with, given or derived ([`TaskGains::derive`]).
    pub fn task_gains(&self) -> &TaskGains {
        &self.gains
    }

    /// The bound on each actuated joint's target acceleration [rad/s²], in actuated order
    /// ([`joint_acceleration_caps`]).
    pub fn acceleration_caps(&self) -> &[f64] {
        &self.acceleration_caps
    }

    /// Holds the actuated joints `joints` (velocity indices; the arms of
    /// [`crate::robot_description::JointGroups`]) by the posture task (2.45) alone, at the top
    /// level of the stack beside the feet tasks: the CoM and back tasks below do not move them and
    /// account for their motion. A joint that is not actuated, or given twice, is refused.
    pub fn hold_by_posture(&mut self, joints: &[usize]) -> Result<(), String> {
        let mut held = Vec::with_capacity(joints.len());
        for &j in joints {
            if !self.actuated.contains(&j) {
                return Err(format!("coordinate {j} is not an actuated joint of the model `{}`", self.model.name));
            }
            if held.contains(&j) {
                return Err(format!("coordinate {j} is held twice"));
            }
            held.push(j);
        }
        self.posture_held = held;
        Ok(())
    }

    /// The joints held by the posture task alone ([`PassiveController::hold_by_posture`]).
    pub fn posture_held(&self) -> &[usize] {
        &self.posture_held
    }

    /// Joint PD stiffness and damping (2.46), in actuated order ([`joint_pd_gains`]).
    pub fn joint_gains(&self) -> (&[f64], &[f64]) {
        (&self.kp, &self.kd)
    }

    /// The output of the last tick.
    pub fn output(&self) -> &PassiveOutput {
        &self.out
    }

    /// Whether a tick has run since the start (or the last reset): the targets are then set.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Restarts the joint-target integrator and the DCM integral.
    pub fn reset(&mut self) {
        self.started = false;
        self.integral = [0.0; 2];
        self.xi_dot = [0.0; 2];
    }

    /// One control tick: reference `r` at this instant, measured state `m`.
    pub fn tick(&mut self, r: &Reference, m: &Measured<'_>) -> Result<&PassiveOutput, PassiveError> {
        self.tick_with_swing(r, m, None)
    }

    /// One control tick; with `swing`, the single-support stack SoT₂ of thesis §3.2.1: level 0
    /// is the support foot's pose and the swing joints' task (3.29)–(3.31), whose reference
    /// acceleration `q̈^sw* = a + K_p (P(σ) − q_t) + K_d (T σ̇ − q̇_t)` is on the previous targets;
    /// levels 1–3 as in SoT₁; the swing joints' torques are `swing.tau` and the support leg's
    /// the PD (3.32) on the integrated targets.
    pub fn tick_with_swing(
        &mut self,
        r: &Reference,
        m: &Measured<'_>,
        swing: Option<&SwingCommand<'_>>,
    ) -> Result<&PassiveOutput, PassiveError> {
        let nv = self.model.nv();
        if let Some(sw) = swing
            && (sw.foot >= self.feet.len()
                || sw.q.len() != sw.joints.len()
                || sw.v.len() != sw.joints.len()
                || sw.a.len() != sw.joints.len()
                || sw.tau.len() != sw.joints.len()
                || sw.joints.iter().any(|&j| j >= nv))
        {
            return Err(PassiveError::NonFinite("swing command (inconsistent sizes)"));
        }
        if let Some(sw) = swing
            && !(sw.q.iter().chain(sw.v).chain(sw.a).chain(sw.tau).all(|x| x.is_finite()))
        {
            return Err(PassiveError::NonFinite("swing command"));
        }
        if m.q.iter().any(|x| !x.is_finite()) {
            return Err(PassiveError::NonFinite("q"));
        }
        if m.v.iter().any(|x| !x.is_finite()) {
            return Err(PassiveError::NonFinite("v"));
        }
        if !(m.cop[0].is_finite() && m.cop[1].is_finite()) {
            return Err(PassiveError::NonFinite("CoP"));
        }
        let s = self.settings.clone();
        let tg = self.gains;
        self.nominal_tasks(r);
        // Measured kinematics.
        forward_kinematics_acceleration(&self.model, &mut self.data, m.q, m.v, &self.zero);
        let c = center_of_mass(&self.model, &mut self.data).0;
        let cv = center_of_mass_velocity(&self.model, &mut self.data).0;
        // DCM feedback (2.18), with ω from the reference CoM height (2.17).
        let g = exo_model::model::STANDARD_GRAVITY;
        let omega = (g / r.com[2].max(0.1)).sqrt();
        let xi = [c[0] + cv[0] / omega, c[1] + cv[1] / omega];
        let mut p_d = [0.0; 2];
        let mut cdd_d = [0.0; 2];
        // ξ̇ by a first-order low-pass on the finite difference of ξ; ξ̇* of
        // the reference from its CoM velocity and acceleration.
        let alpha = {
            let rc = 1.0 / (2.0 * std::f64::consts::PI * s.dcm_velocity_cutoff.max(1e-3));
            s.dt / (rc + s.dt)
        };
        for i in 0..2 {
            let e = r.dcm[i] - xi[i];
            self.integral[i] = (self.integral[i] + e * s.dt).clamp(-s.dcm_integral_limit, s.dcm_integral_limit);
            let raw = if self.started { (xi[i] - self.xi_prev[i]) / s.dt } else { 0.0 };
            self.xi_dot[i] += alpha * (raw - self.xi_dot[i]);
            self.xi_prev[i] = xi[i];
            let xi_dot_ref = r.com_vel[i] + r.com_acc[i] / omega;
            p_d[i] = r.cop[i] - (1.0 + tg.dcm_kp[i] / omega) * e - s.dcm_ki[i] / omega * self.integral[i]
                + s.dcm_kd[i] * (xi_dot_ref - self.xi_dot[i]);
            // Admittance (2.19): c̈^d = c̈* + A (p − p^d).
            cdd_d[i] = r.com_acc[i] + tg.admittance[i] * (m.cop[i] - p_d[i]);
        }
        // Level 0: feet poses (2.38)–(2.40); with a swing command, the swing foot's rows are the
        // swing joints' instead (3.29)–(3.31).
        let mut rows0 = 0;
        for (k, &f) in self.feet.iter().enumerate() {
            if let Some(sw) = swing
                && sw.foot == k
            {
                continue;
            }
            let x = frame_placement(&self.model, &self.data, f);
            let vel = frame_velocity(&self.model, &self.data, f, ReferenceFrame::LocalWorldAligned);
            let drift = frame_jacobian_drift(&self.model, &self.data, f, ReferenceFrame::LocalWorldAligned);
            let ep = sub3(self.nominal.feet_pos[k], x.trans.0);
            let er = log3(&self.nominal.feet_rot[k].mul_mat(&x.rot.transpose()));
            let nv6 = self.nominal.feet_vel[k];
            let na6 = self.nominal.feet_acc[k];
            let cur = [vel.lin.0[0], vel.lin.0[1], vel.lin.0[2], vel.ang.0[0], vel.ang.0[1], vel.ang.0[2]];
            let d6 = [drift.lin.0[0], drift.lin.0[1], drift.lin.0[2], drift.ang.0[0], drift.ang.0[1], drift.ang.0[2]];
            let jac = frame_jacobian(&self.model, &mut self.data, f, ReferenceFrame::LocalWorldAligned);
            for i in 0..6 {
                let e = if i < 3 { ep[i] } else { er[i - 3] };
                let target = na6[i] + tg.feet_kp * e + tg.feet_kd * (nv6[i] - cur[i]);
                self.b[0][rows0 + i] = target - d6[i];
                for j in 0..nv {
                    self.a[0][(rows0 + i) * nv + j] = jac[(i, j)];
                }
            }
            rows0 += 6;
        }
        // The joints held by the posture task alone (the arms of `JointGroups`), above the balance
        // tasks, which account for their motion.
        for &j in &self.posture_held {
            let row = &mut self.a[0][rows0 * nv..(rows0 + 1) * nv];
            row.fill(0.0);
            row[j] = 1.0;
            self.b[0][rows0] = r.a[j] + tg.posture_kp * (r.q[j] - m.q[j]) + tg.posture_kd * (r.v[j] - m.v[j]);
            rows0 += 1;
        }
        if let Some(sw) = swing {
            for (i, &j) in sw.joints.iter().enumerate() {
                let k = self.actuated.iter().position(|&a| a == j).unwrap_or(0);
                let row = &mut self.a[0][(rows0 + i) * nv..(rows0 + i + 1) * nv];
                row.fill(0.0);
                row[j] = 1.0;
                let (q_t, v_t) =
                    if self.started { (self.out.q_target[k], self.out.v_target[k]) } else { (m.q[j], m.v[j]) };
                self.b[0][rows0 + i] = sw.a[i] + sw.kp * (sw.q[i] - q_t) + sw.kd * (sw.v[i] - v_t);
            }
            rows0 += sw.joints.len();
        }
        // Level 2 first (it needs the data of the measured state before
        // the CoM Jacobian overwrites data.j): back orientation (2.43)–(2.44).
        {
            let x = frame_placement(&self.model, &self.data, self.back);
            let vel = frame_velocity(&self.model, &self.data, self.back, ReferenceFrame::LocalWorldAligned);
            let drift = frame_jacobian_drift(&self.model, &self.data, self.back, ReferenceFrame::LocalWorldAligned);
            let er = log3(&self.nominal.back_rot.mul_mat(&x.rot.transpose()));
            let jac = frame_jacobian(&self.model, &mut self.data, self.back, ReferenceFrame::LocalWorldAligned);
            for i in 0..3 {
                let target = self.nominal.back_alpha[i]
                    + tg.back_kp * er[i]
                    + tg.back_kd * (self.nominal.back_omega[i] - vel.ang.0[i]);
                self.b[2][i] = target - drift.ang.0[i];
                for j in 0..nv {
                    self.a[2][i * nv + j] = jac[(3 + i, j)];
                }
            }
        }
        // Level 1: horizontal CoM acceleration (2.41)–(2.42); the drift
        // J̇_c v by one dual pass along v.
        let jc = com_jacobian(&self.model, &mut self.data);
        for i in 0..2 {
            for j in 0..nv {
                self.a[1][i * nv + j] = jc[(i, j)];
            }
        }
        for j in 0..nv {
            self.qd[j] = Dual64::new(m.q[j], m.v[j]);
            self.vd[j] = Dual64::from(m.v[j]);
        }
        forward_kinematics_velocity(&self.model, &mut self.dual, &self.qd, &self.vd);
        let cdrift = center_of_mass_velocity(&self.model, &mut self.dual);
        for (b, (c, d)) in self.b[1].iter_mut().zip(cdd_d.iter().zip(&cdrift.0)) {
            *b = c - d.eps;
        }
        // Level 3: posture (2.45).
        for i in 0..nv {
            for j in 0..nv {
                self.a[3][i * nv + j] = if i == j { 1.0 } else { 0.0 };
            }
            self.b[3][i] = r.a[i] + tg.posture_kp * (r.q[i] - m.q[i]) + tg.posture_kd * (r.v[i] - m.v[i]);
        }
        // Joint position, velocity and acceleration limits of the actuated joints as bounds on
        // q̈ (2.29), relaxed in a fixed order where they cannot all hold (`joint_limit_bounds`).
        let h = s.bound_horizon.max(s.dt);
        let mut relaxed = 0;
        for (&j, &a_max) in self.actuated.iter().zip(&self.acceleration_caps) {
            let lim = &self.model.joints[self.joint_of[j]].limits;
            let b = joint_limit_bounds(m.q[j], m.v[j], lim, a_max, s.dt, h);
            self.lower[j] = b.lower;
            self.upper[j] = b.upper;
            relaxed += usize::from(b.relaxed_velocity) + usize::from(b.relaxed_position);
        }
        self.out.relaxed_bounds = relaxed;
        self.out.relaxed_bounds_total += relaxed;
        let levels = [
            Level::equalities(&self.a[0][..rows0 * nv], &self.b[0][..rows0]),
            Level::equalities(&self.a[1], &self.b[1]),
            Level::equalities(&self.a[2], &self.b[2]),
            Level::equalities(&self.a[3], &self.b[3]),
        ];
        // The stack never fails at run time. Should the solver return no solution with the
        // bounds (a non-empty box, so it should not), it is solved again with `|q̈| ≤ a_max` only;
        // failing that, q̈ is the posture task (2.45) clipped to the bounds, finite and bounded.
        // Each fallback is counted (`PassiveOutput::fallback`, `fallbacks`).
        let mut status = SotStatus::NotSolved;
        let mut fallback = SotFallback::None;
        for attempt in [SotFallback::None, SotFallback::AccelerationBoundOnly] {
            if attempt == SotFallback::AccelerationBoundOnly {
                for (&j, &a) in self.actuated.iter().zip(&self.acceleration_caps) {
                    self.lower[j] = -a;
                    self.upper[j] = a;
                }
            }
            let problem = StackProblem {
                n: nv,
                hard: HardConstraints { lower: &self.lower, upper: &self.upper, ..HardConstraints::default() },
                levels: &levels,
            };
            status = self.solver.solve(&problem);
            fallback = attempt;
            if matches!(status, SotStatus::Solved | SotStatus::ProximalLimit) {
                break;
            }
        }
        self.out.status = Some(status);
        if matches!(status, SotStatus::Solved | SotStatus::ProximalLimit) {
            self.out.qdd.copy_from_slice(self.solver.solution());
        } else {
            fallback = SotFallback::PostureTask;
            for i in 0..nv {
                self.out.qdd[i] = self.b[3][i].clamp(self.lower[i], self.upper[i]);
            }
        }
        self.out.fallback = fallback;
        if fallback != SotFallback::None {
            self.out.fallbacks += 1;
        }
        if !self.out.qdd.iter().all(|x| x.is_finite()) {
            return Err(PassiveError::Solver(status));
        }
        {
            // The joint motion of the CoM correction (2.18)–(2.19) beyond the reference c̈*: the
            // least-norm Δq̈ with `J_feet Δq̈ = 0` and `J_c Δq̈ = c̈^d − c̈*` (the same Jacobians,
            // a two-level stack without bounds) (`com_correction_leak`): thesis (2.36) in the
            // basis the stack just built for the same two levels; by the two-level stack itself
            // should that solve not have got past them.
            for (b, (d, a)) in self.b1_nom.iter_mut().zip(cdd_d.iter().zip(&r.com_acc)) {
                *b = d - a;
            }
            let com_level = Level::equalities(&self.a[1], &self.b1_nom);
            if !self.solver.level_step(1, &com_level, &mut self.com_qdd) {
                self.zero_rhs[..rows0].fill(0.0);
                let levels_corr = [Level::equalities(&self.a[0][..rows0 * nv], &self.zero_rhs[..rows0]), com_level];
                let problem = StackProblem { n: nv, hard: HardConstraints::default(), levels: &levels_corr };
                let st = self.solver.solve(&problem);
                if matches!(st, SotStatus::Solved | SotStatus::ProximalLimit) {
                    self.com_qdd.copy_from_slice(self.solver.solution());
                } else {
                    self.com_qdd.fill(0.0);
                }
            }
        }
        let qdd = &self.out.qdd;
        for (l, (a, b)) in self.a.iter().zip(&self.b).enumerate() {
            let rows = if l == 0 { rows0 } else { b.len() };
            let mut e2 = 0.0;
            for i in 0..rows {
                let r: f64 = (0..nv).map(|j| a[i * nv + j] * qdd[j]).sum::<f64>() - b[i];
                e2 += r * r;
            }
            self.out.task_errors[l] = e2.sqrt();
        }
        // Joint targets: q̈ₜ integrated twice (as deviations from the
        // nominal joints, which leak back to them with `target_leak`); then
        // the PD (2.46).
        if !self.started {
            for (k, &j) in self.actuated.iter().enumerate() {
                self.dev_q[k] = m.q[j] - r.q[j];
                self.dev_v[k] = m.v[j] - r.v[j];
                self.v_filtered[k] = m.v[j];
            }
            self.started = true;
        }
        let alpha = velocity_filter_gain(s.pd_velocity_cutoff, s.dt);
        let keep = if s.target_leak > 0.0 { 1.0 - s.dt / s.target_leak } else { 1.0 };
        let (mut clamped, mut non_finite) = (0, 0);
        for (k, &j) in self.actuated.iter().enumerate() {
            self.dev_v[k] = keep * self.dev_v[k] + (qdd[j] - r.a[j]) * s.dt;
            self.dev_q[k] = keep * self.dev_q[k] + self.dev_v[k] * s.dt;
            self.out.q_target[k] = r.q[j] + self.dev_q[k];
            self.out.v_target[k] = r.v[j] + self.dev_v[k];
            {
                let leak = s.dt / s.com_correction_leak.max(s.dt);
                self.com_dev_v[k] += self.com_qdd[j] * s.dt - leak * self.com_dev_v[k];
                self.com_dev_q[k] += self.com_dev_v[k] * s.dt - leak * self.com_dev_q[k];
                self.out.q_target[k] += self.com_dev_q[k];
                self.out.v_target[k] += self.com_dev_v[k];
            }
            let joint = &self.model.joints[self.joint_of[j]];
            self.v_filtered[k] += alpha * (m.v[j] - self.v_filtered[k]);
            let ff = if s.feedforward { r.tau[k] } else { 0.0 };
            let tau = match swing.and_then(|sw| sw.joints.iter().position(|&x| x == j).map(|i| sw.tau[i])) {
                Some(t) => t,
                None => {
                    ff + self.kp[k] * (self.out.q_target[k] - m.q[j])
                        + self.kd[k] * (self.out.v_target[k] - self.v_filtered[k])
                }
            };
            let lim = joint.limits.effort;
            self.out.tau[k] = if !tau.is_finite() {
                non_finite += 1;
                0.0
            } else if tau.abs() > lim {
                clamped += 1;
                tau.clamp(-lim, lim)
            } else {
                tau
            };
        }
        self.out.torque_clamped = clamped;
        self.out.torque_non_finite = non_finite;
        self.out.torque_clamped_ticks += usize::from(clamped > 0);
        self.out.torque_non_finite_ticks += usize::from(non_finite > 0);
        self.out.cop_desired = p_d;
        self.out.com_acc_desired = cdd_d;
        self.out.com = c;
        self.out.dcm = xi;
        Ok(&self.out)
    }

    /// One tick in joint space, the stack not solved: every actuated joint follows the targets
    /// `q`, `v` (actuated order) with the torques `tau` — the whole-body Virtual Guides of thesis
    /// Appendix B, (B.3)–(B.4). The torques are clamped to the URDF effort limits (non-finite
    /// ones replaced by zero) and counted as on every tick; the targets become the integrator's,
    /// so that the next stack tick continues from them; the DCM filter sees the measured state
    /// (`com`, `dcm` of the output, for logs). `r` is the reference of the instant (the logs'
    /// CoP and CoM references). Allocates nothing.
    pub fn tick_joint_space(
        &mut self,
        r: &Reference,
        m: &Measured<'_>,
        q: &[f64],
        v: &[f64],
        tau: &[f64],
    ) -> Result<&PassiveOutput, PassiveError> {
        let nu = self.actuated.len();
        if q.len() != nu || v.len() != nu || tau.len() != nu {
            return Err(PassiveError::NonFinite("joint-space command (inconsistent sizes)"));
        }
        if !q.iter().chain(v).all(|x| x.is_finite()) {
            return Err(PassiveError::NonFinite("joint-space command"));
        }
        if m.q.iter().any(|x| !x.is_finite()) {
            return Err(PassiveError::NonFinite("q"));
        }
        if m.v.iter().any(|x| !x.is_finite()) {
            return Err(PassiveError::NonFinite("v"));
        }
        let s = &self.settings;
        forward_kinematics_velocity(&self.model, &mut self.data, m.q, m.v);
        let c = center_of_mass(&self.model, &mut self.data).0;
        let cv = center_of_mass_velocity(&self.model, &mut self.data).0;
        let g = exo_model::model::STANDARD_GRAVITY;
        let omega = (g / r.com[2].max(0.1)).sqrt();
        let xi = [c[0] + cv[0] / omega, c[1] + cv[1] / omega];
        let alpha_xi = {
            let rc = 1.0 / (2.0 * std::f64::consts::PI * s.dcm_velocity_cutoff.max(1e-3));
            s.dt / (rc + s.dt)
        };
        for ((x, prev), xd) in xi.iter().zip(&self.xi_prev).zip(self.xi_dot.iter_mut()) {
            let raw = if self.started { (x - prev) / s.dt } else { 0.0 };
            *xd += alpha_xi * (raw - *xd);
        }
        self.xi_prev = xi;
        let alpha = velocity_filter_gain(s.pd_velocity_cutoff, s.dt);
        let (mut clamped, mut non_finite) = (0, 0);
        for (k, &j) in self.actuated.iter().enumerate() {
            self.v_filtered[k] += alpha * (m.v[j] - self.v_filtered[k]);
            self.out.qdd[j] = if self.started { (v[k] - self.out.v_target[k]) / s.dt } else { 0.0 };
            self.out.q_target[k] = q[k];
            self.out.v_target[k] = v[k];
            self.dev_q[k] = q[k] - r.q[j];
            self.dev_v[k] = v[k] - r.v[j];
            self.com_dev_q[k] = 0.0;
            self.com_dev_v[k] = 0.0;
            let lim = self.model.joints[self.joint_of[j]].limits.effort;
            self.out.tau[k] = if !tau[k].is_finite() {
                non_finite += 1;
                0.0
            } else if tau[k].abs() > lim {
                clamped += 1;
                tau[k].clamp(-lim, lim)
            } else {
                tau[k]
            };
        }
        self.started = true;
        self.out.status = None;
        self.out.fallback = SotFallback::None;
        self.out.relaxed_bounds = 0;
        self.out.task_errors = [0.0; 4];
        self.out.torque_clamped = clamped;
        self.out.torque_non_finite = non_finite;
        self.out.torque_clamped_ticks += usize::from(clamped > 0);
        self.out.torque_non_finite_ticks += usize::from(non_finite > 0);
        self.out.cop_desired = r.cop;
        self.out.com_acc_desired = [r.com_acc[0], r.com_acc[1]];
        self.out.com = c;
        self.out.dcm = xi;
        Ok(&self.out)
    }

    /// Feet and back of the nominal trajectory at this instant, by forward
    /// kinematics of the reference (q*, v*, a*).
    fn nominal_tasks(&mut self, r: &Reference) {
        forward_kinematics_acceleration(&self.model, &mut self.data, &r.q, &r.v, &r.a);
        for (k, &f) in self.feet.iter().enumerate() {
            let x = frame_placement(&self.model, &self.data, f);
            let v = frame_velocity(&self.model, &self.data, f, ReferenceFrame::LocalWorldAligned);
            let a = frame_classical_acceleration(&self.model, &self.data, f, ReferenceFrame::LocalWorldAligned);
            self.nominal.feet_pos[k] = x.trans.0;
            self.nominal.feet_rot[k] = x.rot;
            self.nominal.feet_vel[k] = [v.lin.0[0], v.lin.0[1], v.lin.0[2], v.ang.0[0], v.ang.0[1], v.ang.0[2]];
            self.nominal.feet_acc[k] = [a.lin.0[0], a.lin.0[1], a.lin.0[2], a.ang.0[0], a.ang.0[1], a.ang.0[2]];
        }
        let x = frame_placement(&self.model, &self.data, self.back);
        let v = frame_velocity(&self.model, &self.data, self.back, ReferenceFrame::LocalWorldAligned);
        let a = frame_classical_acceleration(&self.model, &self.data, self.back, ReferenceFrame::LocalWorldAligned);
        self.nominal.back_rot = x.rot;
        self.nominal.back_omega = v.ang.0;
        self.nominal.back_alpha = a.ang.0;
    }
}

fn sub3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `log₃` of a rotation matrix: the rotation vector (axis × angle), as in
/// the orientation errors (2.39), (2.44).
pub fn log3(r: &Mat3<f64>) -> [f64; 3] {
    let m = &r.0;
    let cos = ((m[0][0] + m[1][1] + m[2][2] - 1.0) / 2.0).clamp(-1.0, 1.0);
    let angle = cos.acos();
    let w = [m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]];
    // θ / (2 sin θ), with its series near 0.
    let k = if angle < 1e-6 { 0.5 + angle * angle / 12.0 } else { angle / (2.0 * angle.sin()) };
    [k * w[0], k * w[1], k * w[2]]
}
