//! The split-leg rehabilitation controller (thesis chapter 3, Fig. 3.11): in single support the
//! patient sets the pace of the swing leg through Virtual Guides while the support leg keeps
//! the balance; in double support it is the passive controller (SoT₁).
//!
//! The tick reads top-down like Fig. 3.11:
//!
//! 1. **patient** → the schedule of the swing leg: the simulated patient's `σᵘ = s ∘ ηᵘ` (3.42)
//!    with a velocity profile (or the nominal `σ = s(t)` (3.39)); with a torque patient (in the
//!    plant) `σ̇` of (3.14) on the measured swing leg, clamped to
//!    `[0, max_rate · ṡ]` and σ kept in [0, L_max];
//! 2. **synchronisation** → the support leg's references at the nominal time reached,
//!    `t_r = s⁻¹(σ)`: Time Rescaling (3.33)–(3.34), [`Synchronisation::TimeRescaling`] — the
//!    only strategy that differs between `tr` and `op`;
//! 3. **Virtual Guides** → the swing set-point `P(σ)`, `T(σ) σ̇` (3.4), (3.7), the swing torque
//!    (3.12): the path PD (3.8) plus gravity compensation (3.9)–(3.11) of the robot-only model;
//! 4. **SoT₂** (§3.2.1) → the support leg's targets and the PD (3.32)
//!    ([`PassiveController::tick_with_swing`]).
//!
//! The walk clock is the nominal time of the playback: it runs at the real rate in double
//! support and at `ṫ_r` in single support, so a slowed step lasts longer in real time and the
//! next domain starts when the schedule reaches L_max (the end of the step in nominal time).
//!
//! The path of each step is built at lift-off from the playback's swing-joint trajectory,
//! blended from the last swing targets (§3.2.3), into storage allocated at start-up.
//!
//! Gravity compensation (3.9): with the support foot held and no velocity, the torques that keep
//! every joint still are, on the swing leg, the gravity torques of the bodies beyond each swing
//! joint: the swing rows of `G_R(q)`. That closed form is used every tick;
//! [`gravity_compensation_projected`] evaluates (3.9)–(3.11) literally, and the tests check that
//! they agree.

use exo_model::{
    Data, FrameId, Model, ReferenceFrame, center_of_mass, center_of_mass_velocity, crba, forward_kinematics,
    forward_kinematics_velocity, frame_jacobian, gravity,
};

use crate::lip::{AxisState, LipState};

use crate::optimal_planning::artifact_step::nominal_step_of_segment;
use crate::optimal_planning::{FreeFinalTimePlanner, NominalStep, PlanSource, PlannerSettings};
use crate::passive_controller::{Measured, PassiveController, PassiveError, PassiveOutput, SwingCommand};
use crate::playback::{Playback, Reference};
use crate::simulated_patient::{SimulatedPatient, VelocityProfile};
use crate::time_rescaling::TimeRescaling;
use crate::virtual_guides::{LiftOffBlend, SwingPath, path_pd, schedule_velocity};
use crate::whole_body_guides::NextStepFeasibility;
use exo_model::artifact::ContactKind;

/// How the two legs are synchronised (thesis §3.2.2, §4.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Synchronisation {
    /// Time Rescaling (3.33)–(3.34).
    TimeRescaling,
    /// Optimal Planning (thesis §4.1.3, Algorithm 1, Fig. 4.1): the free-final-time LIP planner
    /// filters the patient's velocity; the swing leg follows σ^opt, the support leg ξ^opt, p^OP.
    OptimalPlanning,
}

/// What drives the double-support phases.
#[derive(Clone, Debug, PartialEq, Default)]
pub enum DoubleSupport {
    /// SoT₁ on the nominal reference at the nominal pace (thesis §3.2: "keeping [SoT₁] during the
    /// double support phases is the safest approach, using all DoF to stabilize the CoM").
    #[default]
    StackOfTasks,
    /// The opposite approach of thesis Appendix B: whole-body Virtual Guides (B.1)–(B.5) on the
    /// patient's schedule (`patient`, the `[double_support]` pace of the patient file; the
    /// nominal pace without it, (B.5) on the measured joints for a torque patient), saturated by
    /// the next step's feasibility (§B.2, [`NextStepFeasibility`]) when `saturation`.
    VirtualGuides { saturation: bool, patient: Option<VelocityProfile> },
}

/// Settings of the split-leg controller (the support leg's are the passive controller's).
#[derive(Clone, Debug, PartialEq)]
pub struct RehabilitationSettings {
    /// The synchronisation strategy.
    pub synchronisation: Synchronisation,
    /// The double-support phases (SoT₁ by default).
    pub double_support: DoubleSupport,
    /// Time intervals of each step's path grid.
    pub path_intervals: usize,
    /// Upper bound of σ̇ from (3.14), as a multiple of the nominal ṡ.
    pub max_rate: f64,
    /// Duration of the lift-off blend of the targets' acceleration [s] (`LiftOffBlend`).
    pub acceleration_window: f64,
    /// Optimal Planning: plan the LIP with the full-body CoP residual of the nominal motion
    /// (`FreeFinalTimePlanner::set_cop_residual`), so that the CoP handed to the admittance is
    /// the full body's `u^opt + r(σ)`, in the polygon by construction; `false`: the thesis'
    /// `p* = u^opt` (4.12).
    pub full_body_cop: bool,
}

/// Samples of the CoP residual over a step.
const RESIDUAL_SAMPLES_USED: usize = 41;

impl Default for RehabilitationSettings {
    fn default() -> Self {
        RehabilitationSettings {
            synchronisation: Synchronisation::TimeRescaling,
            double_support: DoubleSupport::StackOfTasks,
            path_intervals: 100,
            max_rate: 3.0,
            acceleration_window: 0.05,
            full_body_cop: true,
        }
    }
}

/// The schedule at a tick, for logs and summaries.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct ScheduleState {
    /// In single support (the legs split).
    pub split: bool,
    /// Single-support step index (0 = the first), valid when `split`.
    pub step: usize,
    /// σ, σ̇, and the patient's σ̇ᵘ (equal to σ̇ with a velocity patient).
    pub sigma: f64,
    pub sigma_dot: f64,
    pub sigma_dot_patient: f64,
    /// L_max of the step's path.
    pub length: f64,
    /// The nominal ṡ at the nominal time reached.
    pub nominal_rate: f64,
    /// Nominal walk time reached `t_r`, its rate and acceleration.
    pub t_r: f64,
    pub rate: f64,
    pub rate_dot: f64,
    /// The inverse dynamics of the rescaled motion need the ground to pull.
    pub pulls_on_ground: bool,
}

/// Per-step figures of a run.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StepRecord {
    pub step: usize,
    /// Real time of lift-off and duration of the single support [s].
    pub start_s: f64,
    pub duration_s: f64,
    /// Nominal duration of the step [s].
    pub nominal_duration_s: f64,
    /// σ when the single support ended (L_max if the schedule completed it).
    pub sigma_end: f64,
    pub length: f64,
    /// min / mean / max of σ̇ / ṡ over the step.
    pub rate_min: f64,
    pub rate_mean: f64,
    pub rate_max: f64,
    /// Ticks where the rescaled motion needed the ground to pull.
    pub pulls_on_ground_ticks: usize,
    /// Largest distance of the reference CoP (p^TR, or p^OP) outside the support foot's sole
    /// [m], and outside the CoP box the gait was planned in (the sole shrunk by the problem's
    /// `[contact] cop_margin`: the support polygon of Optimal Planning (4.14)) [m].
    pub reference_cop_excursion_m: f64,
    pub reference_cop_box_excursion_m: f64,
    /// Largest distance of the measured CoP (ground truth) outside the support polygon [m]
    /// (filled by `play`).
    pub cop_excursion_m: f64,
    pub fell: bool,
    /// The schedule completed the step (σ reached L_max) before the run ended.
    pub completed: bool,
    /// Largest jump of the joint targets at the switches SoT₁ → SoT₂ (lift-off: over the swing
    /// leg's joints, whose path starts there) and SoT₂ → SoT₁ (or the next SoT₂, at touch-down:
    /// over every actuated joint): `|q_t(k) − q_t(k−1) − q̇_t(k−1) dt|` [rad],
    /// `|q̇_t(k) − q̇_t(k−1)|` [rad/s], and the change of the targets' acceleration (finite
    /// differences of q̇_t) [rad/s²].
    pub lift_off_jump: [f64; 3],
    pub touch_down_jump: [f64; 3],
    /// The largest change of the targets' acceleration from one tick to the next over the
    /// step's other ticks [rad/s²], to compare the switches with.
    pub acceleration_change_max: f64,
    /// Optimal Planning: ticks where T^opt ≠ Tᵗ, the largest |T^opt − Tᵗ| [s], ticks without a
    /// better feasible time than the last plan (kept), and whether the step was planned at all
    /// (false: no LIP plan from the measured or the nominal state, Time Rescaling instead).
    pub op_retimed_ticks: usize,
    pub op_max_time_change_s: f64,
    pub op_empty_set_ticks: usize,
    pub op_planned: bool,
    /// Optimal Planning with the full-body CoP (`RehabilitationSettings::full_body_cop`): the
    /// step was planned on the thesis' LIP CoP (4.12) instead, its nominal motion not being
    /// LIP-feasible once shifted by the full-body residual r(σ) (a robot whose legs swing the
    /// CoP far from the pendulum's, e.g. the small biped of docs/your-robot.md).
    pub op_lip_cop: bool,
}

/// Per double-support phase under the whole-body Virtual Guides (thesis Appendix B).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct DoubleSupportRecord {
    /// Index among the walk's double supports (0 = the first) and the playback segment.
    pub phase: usize,
    pub segment: usize,
    /// Real time of its start and its duration [s]; its nominal duration [s].
    pub start_s: f64,
    pub duration_s: f64,
    pub nominal_duration_s: f64,
    /// Whether the whole-body path could be built (false: SoT₁ played the phase) and whether its
    /// schedule was saturated (§B.2: false when the saturation is off or the nominal CoM does
    /// not move along a segment the polygon's chord contains).
    pub guided: bool,
    pub saturated: bool,
    /// The patient's rate η̇ᵘ and the rate followed η̇ (min, max), and η̇ at the end.
    pub patient_rate_min: f64,
    pub patient_rate_max: f64,
    pub rate_min: f64,
    pub rate_max: f64,
    pub rate_end: f64,
    /// Ticks where the saturation changed the patient's rate; where the bounds excluded the
    /// nominal rate 1 (the LIP's bounds are not the full body's); where no rate reached the
    /// final state.
    pub saturated_ticks: usize,
    pub nominal_outside_ticks: usize,
    pub unreachable_ticks: usize,
    /// The CoP chord of the LIP along the CoM segment, `[u₋, u₊]`, and the segment's length [m].
    pub cop_chord_m: [f64; 2],
    pub segment_length_m: f64,
    /// Ticks of the phase with a joint torque clamped to its effort limit.
    pub torque_clamped_ticks: usize,
    pub completed: bool,
    pub fell: bool,
}

/// Errors of the split-leg controller.
#[derive(Debug, thiserror::Error)]
pub enum RehabilitationError {
    #[error("{0}")]
    Setup(String),
    #[error(transparent)]
    Controller(#[from] PassiveError),
    #[error("step {step}: {message}")]
    Step { step: usize, message: String },
}

/// The Optimal Planning strategy's state: one planner per distinct LIP (ω, support polygon) of
/// the walk's single-support steps, built at start-up.
struct OptimalPlanningState {
    planners: Vec<FreeFinalTimePlanner>,
    /// The planner of the current step, and the step's support-foot frame origin (world x-y).
    active: Option<usize>,
    origin: [f64; 2],
    margin: [f64; 2],
    last_sigma_dot: f64,
    /// The step's CoP residual r(σ) (`RehabilitationSettings::full_body_cop`), sampled at
    /// lift-off.
    residual: Vec<[f64; 2]>,
    full_body_cop: bool,
}

struct Split {
    step: usize,
    segment: usize,
    foot: usize,
    /// Real time of lift-off.
    t_lift: f64,
    /// Nominal duration of the step.
    duration: f64,
    sigma: f64,
    /// The step's profile applies (velocity patient).
    profiled: bool,
    rates: (f64, f64, f64, usize),
}

/// A double-support phase under the whole-body Virtual Guides.
#[derive(Clone, Copy)]
struct GuidedPhase {
    segment: usize,
    /// Real time of the phase's start; the nominal time reached in it, its rate and duration.
    t_start: f64,
    eta: f64,
    rate: f64,
    duration: f64,
    feasibility: Option<NextStepFeasibility>,
    profiled: bool,
}

/// The whole-body Virtual Guides of the double supports (thesis Appendix B), allocated at
/// start-up.
struct WholeBodyGuides {
    saturation: bool,
    patient: Option<VelocityProfile>,
    path: SwingPath,
    blend: LiftOffBlend,
    /// Velocity index of every actuated joint (actuated order).
    joints: Vec<usize>,
    q: Vec<f64>,
    v: Vec<f64>,
    p: Vec<f64>,
    t: Vec<f64>,
    c: Vec<f64>,
    tau: Vec<f64>,
    mq: Vec<f64>,
    mv: Vec<f64>,
    /// Corners of the feet's admissible CoP regions (world x-y), at most four per foot.
    polygon: Vec<[f64; 2]>,
    phase: Option<GuidedPhase>,
    phases_started: usize,
}

/// The split-leg rehabilitation controller.
pub struct RehabilitationController {
    passive: PassiveController,
    synchronisation: Synchronisation,
    settings: RehabilitationSettings,
    patient: SimulatedPatient,
    tr: TimeRescaling,
    path: SwingPath,
    /// Gravity compensation model (robot-only when given) and its workspace.
    gc_model: Model,
    gc_data: Data<f64>,
    /// Velocity indices of the actuated joints moving each foot.
    leg_joints: Vec<Vec<usize>>,
    /// Sole half-lengths and half-widths, for the reference CoP's excursion.
    soles: Vec<[f64; 2]>,
    /// `[contact] cop_margin` of the artifact's problem (0 without it).
    cop_margin: [f64; 2],
    feet_frames: Vec<FrameId>,
    model: Model,
    fk_data: Data<f64>,
    /// Walk clock (nominal time) and the split state.
    clock: f64,
    split: Option<Split>,
    steps_started: usize,
    reference: Reference,
    scratch: Reference,
    state: ScheduleState,
    records: Vec<StepRecord>,
    // Swing buffers (leg length at most).
    sw_q: Vec<f64>,
    sw_v: Vec<f64>,
    sw_a: Vec<f64>,
    sw_p: Vec<f64>,
    sw_t: Vec<f64>,
    sw_c: Vec<f64>,
    sw_tau: Vec<f64>,
    sw_mq: Vec<f64>,
    sw_mv: Vec<f64>,
    kp: Vec<f64>,
    kd: Vec<f64>,
    blend: LiftOffBlend,
    /// Position in the actuated order of each velocity index (`usize::MAX` for the base).
    actuated_pos: Vec<usize>,
    /// The simulated patient's joint torques (actuated order), for the plant.
    patient_tau: Vec<f64>,
    /// Real time at which the next single support starts, when the last one ended between
    /// ticks.
    next_lift: Option<f64>,
    op: Option<OptimalPlanningState>,
    /// The joint targets of the previous tick, and whether this tick follows a switch.
    prev_q_t: Vec<f64>,
    prev_v_t: Vec<f64>,
    /// The target velocities two ticks ago (for the targets' acceleration at lift-off).
    prev2_v_t: Vec<f64>,
    touched_down: bool,
    pending_touch_down: bool,
    whole_body: Option<WholeBodyGuides>,
    ds_records: Vec<DoubleSupportRecord>,
}

/// Whether a prescribed patient phase fits every single-support step of the walk it applies to:
/// its velocity change must be over before the step's nominal end (σ < L_max, thesis Fig. 4.7
/// footnote); the error names the first step that it does not fit. Patients without a
/// prescribed phase always fit.
pub fn patient_fits(pb: &Playback, patient: &SimulatedPatient) -> Result<(), String> {
    if patient.phase(0.0).is_none() {
        return Ok(());
    }
    let mut step = 0;
    for seg in pb.segments() {
        if pb.artifact().domains[seg.domain].contacts.len() == 1 {
            if patient.applies_to(step)
                && let Some(Err(e)) = patient.step_end(seg.duration)
            {
                return Err(format!("patient: step {step}: {e}"));
            }
            step += 1;
        }
    }
    Ok(())
}

impl RehabilitationController {
    /// The controller for `model` playing `pb`: `passive` is the support-leg controller (its
    /// gains give the swing PD (3.8) too), `robot` the robot-only model of (3.9) (the full model
    /// when `None`), `soles` the half-length and half-width of each contact's sole.
    pub fn new(
        model: &Model,
        robot: Option<&Model>,
        pb: &Playback,
        passive: PassiveController,
        patient: SimulatedPatient,
        soles: Vec<[f64; 2]>,
        settings: RehabilitationSettings,
    ) -> Result<RehabilitationController, RehabilitationError> {
        let setup = RehabilitationError::Setup;
        let art = pb.artifact();
        let gc_model = match robot {
            Some(r) => {
                let names = |m: &Model| m.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>();
                if r.nv() != model.nv() || names(r) != names(model) {
                    return Err(setup(format!(
                        "the robot-only model `{}` does not have the joints of `{}` (thesis (3.9) needs the same kinematics)",
                        r.name, model.name
                    )));
                }
                r.clone()
            }
            None => model.clone(),
        };
        let mut feet_frames = Vec::new();
        let mut leg_joints = Vec::new();
        for f in &art.contact_frames {
            let id = model.frame_id(f).ok_or_else(|| setup(format!("no frame `{f}` in model {}", model.name)))?;
            let body = model.frames[id].parent.ok_or_else(|| setup(format!("frame `{f}` is not on a body")))?;
            let joints: Vec<usize> =
                model.supports[body].iter().map(|&j| &model.joints[j]).filter(|j| !j.is_base).map(|j| j.idx).collect();
            if joints.is_empty() {
                return Err(setup(format!("no actuated joint moves the foot `{f}`")));
            }
            feet_frames.push(id);
            leg_joints.push(joints);
        }
        if soles.len() != feet_frames.len() {
            return Err(setup(format!("{} soles for {} feet", soles.len(), feet_frames.len())));
        }
        // Optimal Planning: a planner per distinct LIP of the walk's single-support steps (§4.1.1:
        // each nominal step must be LIP-feasible over its nominal duration).
        let op = if settings.synchronisation == Synchronisation::OptimalPlanning {
            let margin = crate::optimal_planning::artifact_step::problem_cop_margin(art, "the artifact")
                .map_err(|e| setup(e.to_string()))?;
            let mut planners: Vec<FreeFinalTimePlanner> = Vec::new();
            let mut scratch = pb.reference();
            for (k, seg) in pb.segments().iter().enumerate() {
                if art.domains[seg.domain].contacts.len() != 1 {
                    continue;
                }
                let (step, _) = nominal_step_of_segment(pb, k, margin, 1.0, 50, &mut scratch).map_err(|e| {
                    setup(format!("optimal planning: segment {k} ({}): {e}", art.domains[seg.domain].name))
                })?;
                if planners.iter().any(|p| same_lip(p.step(), &step)) {
                    continue;
                }
                let ps = PlannerSettings { dt: passive.settings().dt, ..PlannerSettings::default() };
                planners.push(FreeFinalTimePlanner::new(step, ps).map_err(|e| {
                    setup(format!("optimal planning: segment {k} ({}): {e}", art.domains[seg.domain].name))
                })?);
            }
            Some(OptimalPlanningState {
                planners,
                active: None,
                origin: [0.0; 2],
                margin,
                last_sigma_dot: 0.0,
                residual: vec![[0.0; 2]; RESIDUAL_SAMPLES_USED],
                full_body_cop: settings.full_body_cop,
            })
        } else {
            None
        };
        let cop_margin = crate::optimal_planning::artifact_step::problem_cop_margin(art, "the artifact")
            .map_err(|e| setup(e.to_string()))?;
        let leg = leg_joints[0].len();
        if leg_joints.iter().any(|l| l.len() != leg) {
            return Err(setup(format!(
                "the feet are moved by different numbers of joints ({:?}): the swing path needs legs of one size",
                leg_joints.iter().map(Vec::len).collect::<Vec<_>>()
            )));
        }
        patient_fits(pb, &patient).map_err(setup)?;
        let actuated_pos: Vec<usize> = {
            let act: Vec<usize> = model.actuated().map(|j| j.idx).collect();
            let mut pos = vec![usize::MAX; model.nv()];
            for (k, &j) in act.iter().enumerate() {
                pos[j] = k;
            }
            pos
        };
        let mut tr = TimeRescaling::new(model, &art.contact_frames).map_err(setup)?;
        let half_lengths: Vec<f64> = soles.iter().map(|s| s[0]).collect();
        tr.set_sole_half_lengths(&half_lengths);
        let whole_body = match &settings.double_support {
            DoubleSupport::StackOfTasks => None,
            DoubleSupport::VirtualGuides { saturation, patient: ds_patient } => {
                // A pace must fit every double support it applies to (as a step's, Fig. 4.7).
                if let Some(p) = ds_patient {
                    let mut phase = 0;
                    for seg in pb.segments() {
                        if art.domains[seg.domain].contacts.len() == 2 && seg.duration > 0.0 {
                            if p.applies_to(phase)
                                && let Err(e) = p.step_end(seg.duration)
                            {
                                return Err(setup(format!(
                                    "patient: double support {phase} ({}): {e}",
                                    art.domains[seg.domain].name
                                )));
                            }
                            phase += 1;
                        }
                    }
                }
                let joints: Vec<usize> = model.actuated().map(|j| j.idx).collect();
                let nu = joints.len();
                Some(WholeBodyGuides {
                    saturation: *saturation,
                    patient: ds_patient.clone(),
                    path: SwingPath::new(nu, settings.path_intervals),
                    blend: LiftOffBlend {
                        dq: vec![0.0; nu],
                        dv: vec![0.0; nu],
                        da: vec![0.0; nu],
                        acceleration_window: settings.acceleration_window,
                    },
                    joints,
                    q: vec![0.0; nu],
                    v: vec![0.0; nu],
                    p: vec![0.0; nu],
                    t: vec![0.0; nu],
                    c: vec![0.0; nu],
                    tau: vec![0.0; nu],
                    mq: vec![0.0; nu],
                    mv: vec![0.0; nu],
                    polygon: Vec::with_capacity(4 * art.contact_frames.len()),
                    phase: None,
                    phases_started: 0,
                })
            }
        };
        let ds_phases = pb.segments().iter().filter(|g| art.domains[g.domain].contacts.len() == 2).count();
        Ok(RehabilitationController {
            synchronisation: settings.synchronisation,
            settings: settings.clone(),
            patient,
            tr,
            path: SwingPath::new(leg, settings.path_intervals),
            gc_data: Data::new(&gc_model),
            gc_model,
            leg_joints,
            soles,
            cop_margin,
            feet_frames,
            model: model.clone(),
            fk_data: Data::new(model),
            clock: 0.0,
            split: None,
            steps_started: 0,
            reference: pb.reference(),
            scratch: pb.reference(),
            state: ScheduleState::default(),
            records: Vec::with_capacity(pb.steps() + 1),
            sw_q: vec![0.0; leg],
            sw_v: vec![0.0; leg],
            sw_a: vec![0.0; leg],
            sw_p: vec![0.0; leg],
            sw_t: vec![0.0; leg],
            sw_c: vec![0.0; leg],
            sw_tau: vec![0.0; leg],
            sw_mq: vec![0.0; leg],
            sw_mv: vec![0.0; leg],
            kp: vec![0.0; leg],
            kd: vec![0.0; leg],
            blend: LiftOffBlend {
                dq: vec![0.0; leg],
                dv: vec![0.0; leg],
                da: vec![0.0; leg],
                acceleration_window: settings.acceleration_window,
            },
            prev2_v_t: vec![0.0; model.nv() - model.n_base()],
            actuated_pos,
            patient_tau: vec![0.0; model.nv() - model.n_base()],
            next_lift: None,
            op,
            prev_q_t: vec![0.0; model.nv() - model.n_base()],
            prev_v_t: vec![0.0; model.nv() - model.n_base()],
            touched_down: false,
            pending_touch_down: false,
            whole_body,
            ds_records: Vec::with_capacity(ds_phases + 1),
            passive,
        })
    }

    pub fn synchronisation(&self) -> Synchronisation {
        self.synchronisation
    }
    pub fn passive(&self) -> &PassiveController {
        &self.passive
    }
    /// The passive controller it owns, for a safe stop that holds a static reference with SoT₁
    /// in double support (`play`, docs/faults.md).
    pub fn passive_mut(&mut self) -> &mut PassiveController {
        &mut self.passive
    }
    /// Whether the legs are split (a single support under Virtual Guides).
    pub fn in_single_support(&self) -> bool {
        self.split.is_some()
    }
    /// The reference of the last tick (the rescaled one in single support).
    pub fn reference(&self) -> &Reference {
        &self.reference
    }
    pub fn state(&self) -> &ScheduleState {
        &self.state
    }
    /// The steps begun so far (the last one possibly still running).
    pub fn steps(&self) -> &[StepRecord] {
        &self.records
    }
    pub fn steps_mut(&mut self) -> &mut [StepRecord] {
        &mut self.records
    }
    /// The double supports begun so far under the whole-body Virtual Guides (empty with SoT₁).
    pub fn double_supports(&self) -> &[DoubleSupportRecord] {
        &self.ds_records
    }
    pub fn double_supports_mut(&mut self) -> &mut [DoubleSupportRecord] {
        &mut self.ds_records
    }
    /// Whether a double support is played by the whole-body Virtual Guides at this tick.
    pub fn in_guided_double_support(&self) -> bool {
        self.whole_body.as_ref().is_some_and(|w| w.phase.is_some())
    }
    /// The swing foot and its joints' velocity indices, when the legs are split.
    pub fn swing_leg(&self) -> Option<(usize, &[usize])> {
        self.split.as_ref().map(|s| (s.foot, self.leg_joints[s.foot].as_slice()))
    }
    /// The simulated patient's joint torques at this tick (actuated order), to apply in the
    /// plant ([`crate::plant::Plant::set_patient_torques`]); zero in double support.
    pub fn patient_torques(&self) -> &[f64] {
        &self.patient_tau
    }

    /// The walk clock: the nominal time reached [s].
    pub fn clock(&self) -> f64 {
        self.clock
    }

    /// One tick at real time `t` (the tick's period is the passive controller's).
    pub fn tick(&mut self, pb: &Playback, t: f64, m: &Measured<'_>) -> Result<&PassiveOutput, RehabilitationError> {
        let dt = self.passive.settings().dt;
        let was_split = self.split.as_ref().map(|s| s.step);
        let had_targets = self.passive.started();
        {
            let out = self.passive.output();
            std::mem::swap(&mut self.prev2_v_t, &mut self.prev_v_t);
            self.prev_q_t.copy_from_slice(&out.q_target);
            self.prev_v_t.copy_from_slice(&out.v_target);
        }
        self.touched_down = std::mem::take(&mut self.pending_touch_down);
        self.tick_inner(pb, t, m)?;
        // The targets' jump at a switch (thesis §3.2.3).
        let now = self.split.as_ref().map(|s| s.step);
        let lifted = had_targets && now.is_some() && now != was_split;
        let touched = std::mem::take(&mut self.touched_down);
        if had_targets {
            let out = self.passive.output();
            // Over every actuated joint, and over the swing leg's joints alone.
            let (mut jq, mut jv, mut ja) = (0.0f64, 0.0f64, 0.0f64);
            let (mut sq, mut sv, mut sa) = (0.0f64, 0.0f64, 0.0f64);
            let swing = self.split.as_ref().map(|sp| sp.foot);
            for k in 0..out.q_target.len() {
                let eq = (out.q_target[k] - self.prev_q_t[k] - self.prev_v_t[k] * dt).abs();
                let ev = (out.v_target[k] - self.prev_v_t[k]).abs();
                let (a_now, a_before) =
                    ((out.v_target[k] - self.prev_v_t[k]) / dt, (self.prev_v_t[k] - self.prev2_v_t[k]) / dt);
                let ea = (a_now - a_before).abs();
                jq = jq.max(eq);
                jv = jv.max(ev);
                ja = ja.max(ea);
                if swing.is_some_and(|f| self.leg_joints[f].iter().any(|&j| self.actuated_pos[j] == k)) {
                    sq = sq.max(eq);
                    sv = sv.max(ev);
                    sa = sa.max(ea);
                }
            }
            let n = self.records.len();
            if touched && n >= 1 {
                // The step that ended is the last one, or the one before when the next began.
                let k = if lifted && n >= 2 { n - 2 } else { n - 1 };
                self.records[k].touch_down_jump = [jq, jv, ja];
            }
            if lifted && let Some(r) = self.records.last_mut() {
                r.lift_off_jump = [sq, sv, sa];
            }
            if !lifted
                && !touched
                && now.is_some()
                && let Some(r) = self.records.last_mut()
            {
                r.acceleration_change_max = r.acceleration_change_max.max(ja);
            }
        }
        Ok(self.passive.output())
    }

    fn tick_inner(&mut self, pb: &Playback, t: f64, m: &Measured<'_>) -> Result<(), RehabilitationError> {
        let dt = self.passive.settings().dt;
        // 1. Patient → schedule.
        if self.split.is_none() {
            let k = pb.segment_at(self.clock);
            let seg = pb.segments()[k];
            let single = pb.artifact().domains[seg.domain].contacts.len() == 1;
            // A single support starts: lift-off (unless the clock is at its very end).
            if single && self.clock < seg.start + seg.duration - 1e-9 {
                self.lift_off(pb, k, t, m)?;
            }
        }
        if let Some(sp) = &mut self.split {
            let seg = pb.segments()[sp.segment];
            let elapsed = (t - sp.t_lift).max(0.0);
            let op_active = self.op.as_ref().is_some_and(|o| o.active.is_some());
            let prescribed = if sp.profiled { self.patient.phase(elapsed) } else { None };
            let (t_l, rate, rate_dot, sigma_dot_u) = match (&self.patient, prescribed) {
                (_, Some([eta, eta_dot, eta_ddot])) => {
                    let (_, sd) = self.path.arc_length(eta);
                    (eta, eta_dot, eta_ddot, sd * eta_dot)
                }
                (SimulatedPatient::Torque(_), _) => {
                    // (3.14) on the measured swing leg.
                    let joints = &self.leg_joints[sp.foot];
                    for (i, &j) in joints.iter().enumerate() {
                        self.sw_mq[i] = m.q[j];
                        self.sw_mv[i] = m.v[j];
                    }
                    let n = joints.len();
                    self.path.eval(sp.sigma, &mut self.sw_p[..n], &mut self.sw_t[..n], &mut self.sw_c[..n]);
                    let raw = schedule_velocity(
                        &self.sw_p[..n],
                        &self.sw_t[..n],
                        &self.sw_mq[..n],
                        &self.sw_mv[..n],
                        &self.kp[..n],
                        &self.kd[..n],
                    );
                    let t_now = self.path.time_at(sp.sigma);
                    let (_, sd) = self.path.arc_length(t_now);
                    let sdot = raw.clamp(0.0, self.settings.max_rate * sd);
                    if !op_active {
                        sp.sigma = (sp.sigma + sdot * dt).clamp(0.0, self.path.length());
                    }
                    let t_l = self.path.time_at(sp.sigma);
                    let (_, sd) = self.path.arc_length(t_l);
                    let rate = if sd > 1e-9 { (sdot / sd).min(self.settings.max_rate) } else { 1.0 };
                    (t_l, rate, 0.0, raw)
                }
                _ => {
                    let (_, sd) = self.path.arc_length(elapsed);
                    (elapsed, 1.0, 0.0, sd)
                }
            };
            // Optimal Planning (Algorithm 1): the patient's σ̇ᵗ is the planner's target; the legs
            // follow σ^opt.
            let mut plan_out = None;
            let (t_l, rate, rate_dot) = match self.op.as_mut() {
                Some(op) if op.active.is_some() => {
                    let planner = &mut op.planners[op.active.unwrap_or(0)];
                    // The planner's path parameter is the step's nominal time (L = T_nom, σ̇ᵗ the
                    // patient's rate ṫ): the target time (4.9) is then the remaining nominal time
                    // at the patient's current relative pace, exact at the nominal pace
                    // (docs/rehabilitation-controller.md: with the arc length the nominal patient
                    // was retimed at every tick).
                    let out = if planner.is_finished() { None } else { planner.tick(rate).ok() };
                    let (t_opt, rate_opt) = match out {
                        Some(o) => (o.sigma, o.sigma_dot),
                        None => (sp.duration, 0.0),
                    };
                    plan_out = out;
                    let rate_opt = rate_opt.clamp(0.0, self.settings.max_rate);
                    let rate_dot = ((rate_opt - op.last_sigma_dot) / dt).clamp(-50.0, 50.0);
                    op.last_sigma_dot = rate_opt;
                    (t_opt, rate_opt, rate_dot)
                }
                _ => (t_l, rate, rate_dot),
            };
            let t_l = t_l.min(sp.duration);
            let [sigma, sd, sdd] = self.path.arc_length_derivatives(t_l);
            sp.sigma = sigma;
            let sigma_dot = sd * rate;
            let sigma_ddot = sdd * rate * rate + sd * rate_dot;
            self.clock = seg.start + t_l;
            // 2. Synchronisation → the support leg's references.
            // The kinematic references of every task by Time Rescaling at the time reached; with
            // Optimal Planning the CoM, DCM and CoP references are the plan's (4.12).
            let info = self.tr.segment_reference_into(pb, sp.segment, t_l, rate, rate_dot, &mut self.reference);
            if let (Some(op), Some(o)) = (self.op.as_ref(), plan_out) {
                let omega = op.planners[op.active.unwrap_or(0)].step().omega;
                for a in 0..2 {
                    let (c, cd) = (o.state.axis(a).pos, o.state.axis(a).vel);
                    let p = o.cop[a];
                    self.reference.com[a] = c + op.origin[a];
                    self.reference.com_vel[a] = cd;
                    self.reference.com_acc[a] = omega * omega * (c - p);
                    // p^OP: the LIP input plus the full-body residual (zero without it).
                    self.reference.cop[a] = p + o.cop_offset[a] + op.origin[a];
                    self.reference.dcm[a] = c + cd / omega + op.origin[a];
                }
                if let Some(rec) = self.records.last_mut() {
                    let target = o.target_time;
                    if target.is_finite() && (o.optimal_time - target).abs() > 1e-6 {
                        rec.op_retimed_ticks += 1;
                        rec.op_max_time_change_s = rec.op_max_time_change_s.max((o.optimal_time - target).abs());
                    }
                    if o.source == PlanSource::PreviousPlan {
                        rec.op_empty_set_ticks += 1;
                    }
                }
            }
            // 3. Virtual Guides → the swing set-point and torques (3.8)–(3.12).
            let joints = &self.leg_joints[sp.foot];
            let n = joints.len();
            self.path.eval(sigma, &mut self.sw_p[..n], &mut self.sw_t[..n], &mut self.sw_c[..n]);
            for (i, &j) in joints.iter().enumerate() {
                self.sw_mq[i] = m.q[j];
                self.sw_mv[i] = m.v[j];
                self.sw_q[i] = self.sw_p[i];
                self.sw_v[i] = self.sw_t[i] * sigma_dot;
                self.sw_a[i] = self.sw_c[i] * sigma_dot * sigma_dot + self.sw_t[i] * sigma_ddot;
            }
            path_pd(
                &self.sw_p[..n],
                &self.sw_t[..n],
                sigma_dot,
                &self.sw_mq[..n],
                &self.sw_mv[..n],
                &self.kp[..n],
                &self.kd[..n],
                &mut self.sw_tau[..n],
            );
            let g = gravity(&self.gc_model, &mut self.gc_data, m.q);
            // The simulated patient's torques (in the plant): the efforts that move the leg along
            // its schedule, i.e. the swing rows of the inverse dynamics of the scheduled motion
            // (TR's τ) beyond the exoskeleton's gravity compensation; for a torque patient, those
            // of the nominal motion on the patient's own clock plus the profile's torque.
            self.patient_tau.fill(0.0);
            for (i, &j) in joints.iter().enumerate() {
                self.sw_tau[i] += g[j];
                let a = self.actuated_pos[j];
                self.patient_tau[a] = match &self.patient {
                    SimulatedPatient::Torque(_) => 0.0,
                    _ => self.reference.tau[a] - g[j],
                };
            }
            if let SimulatedPatient::Torque(tp) = &self.patient {
                // The torque patient walks at the nominal pace from wherever the leg is along its
                // path (the guide's t_r = s⁻¹(σ)): the nominal torques there, a drive towards the
                // nominal velocity there, and the profile's torque on top.
                pb.sample_segment_into(sp.segment, t_l, &mut self.scratch);
                if sp.profiled {
                    tp.torques(elapsed, &self.sw_mv[..n], &mut self.sw_c[..n]);
                } else {
                    self.sw_c[..n].fill(0.0);
                }
                for (i, &j) in joints.iter().enumerate() {
                    let a = self.actuated_pos[j];
                    self.patient_tau[a] = self.scratch.tau[a] - g[j]
                        + tp.drive_damping * (self.scratch.v[j] - self.sw_mv[i])
                        + self.sw_c[i];
                }
            }
            // Records.
            let rate_now = rate;
            let r = &mut sp.rates;
            if r.3 == 0 {
                *r = (rate_now, rate_now, rate_now, 1);
            } else {
                *r = (r.0.min(rate_now), r.1 + rate_now, r.2.max(rate_now), r.3 + 1);
            }
            let support = self.reference.contacts[0];
            // The reference CoP against the support sole and the CoP box (one kinematic pass).
            let [hl, hw] = self.soles[support];
            let cop_box = [(hl - self.cop_margin[0]).max(0.0), (hw - self.cop_margin[1]).max(0.0)];
            let [excursion, box_excursion] = sole_excursions(
                &self.model,
                &mut self.fk_data,
                &self.reference,
                self.feet_frames[support],
                [self.soles[support], cop_box],
            );
            if let Some(rec) = self.records.last_mut() {
                rec.duration_s = elapsed;
                rec.sigma_end = sigma;
                rec.rate_min = r.0;
                rec.rate_mean = r.1 / r.3 as f64;
                rec.rate_max = r.2;
                rec.pulls_on_ground_ticks += usize::from(info.pulls_on_ground);
                rec.reference_cop_excursion_m = rec.reference_cop_excursion_m.max(excursion);
                rec.reference_cop_box_excursion_m = rec.reference_cop_box_excursion_m.max(box_excursion);
            }
            self.state = ScheduleState {
                split: true,
                step: sp.step,
                sigma,
                sigma_dot,
                sigma_dot_patient: sigma_dot_u,
                length: self.path.length(),
                nominal_rate: sd,
                t_r: self.clock,
                rate,
                rate_dot,
                pulls_on_ground: info.pulls_on_ground,
            };
            let command = SwingCommand {
                foot: sp.foot,
                joints,
                q: &self.sw_q[..n],
                v: &self.sw_v[..n],
                a: &self.sw_a[..n],
                kp: self.passive.task_gains().feet_kp,
                kd: self.passive.task_gains().feet_kd,
                tau: &self.sw_tau[..n],
            };
            // 4. SoT₂ → the support leg.
            self.passive.tick_with_swing(&self.reference, m, Some(&command))?;
            // Touch-down in schedule terms: the step's nominal time is reached.
            if t_l >= sp.duration - 1e-12
                || self.op.as_ref().is_some_and(|o| o.active.is_some_and(|i| o.planners[i].is_finished()))
            {
                if let Some(rec) = self.records.last_mut() {
                    rec.completed = true;
                }
                // The step ended at `t_lift + end` in real time (the profile's own end when it
                // is known), somewhere in this tick: the next phase starts there.
                let planned = self.op.as_ref().and_then(|o| o.active.map(|i| o.planners[i].elapsed()));
                let end = match (&self.patient, sp.profiled, planned) {
                    // Optimal Planning: the plan's own duration.
                    (_, _, Some(e)) => e.min(elapsed + dt),
                    (p, true, None) if p.phase(0.0).is_some() => {
                        p.step_end(sp.duration).and_then(Result::ok).unwrap_or(elapsed)
                    }
                    (SimulatedPatient::Torque(_), _, None) => elapsed,
                    _ => sp.duration,
                };
                self.next_lift = Some(sp.t_lift + end);
                if let Some(rec) = self.records.last_mut() {
                    rec.duration_s = end;
                }
                self.clock = seg.start + seg.duration + (t + dt - sp.t_lift - end).clamp(0.0, dt);
                self.split = None;
                self.pending_touch_down = true;
                if let Some(op) = self.op.as_mut() {
                    op.active = None;
                }
            }
            return Ok(());
        }
        // Double support under the whole-body Virtual Guides (Appendix B), unless the walk is over.
        if self.whole_body.is_some() {
            let k = pb.segment_at(self.clock);
            let seg = pb.segments()[k];
            let double = pb.artifact().domains[seg.domain].contacts.len() == 2;
            if double && seg.duration > 0.0 && self.clock < seg.start + seg.duration - 1e-9 {
                let mut wb = self.whole_body.take().expect("checked above");
                let r = self.whole_body_tick(&mut wb, pb, k, t, m);
                self.whole_body = Some(wb);
                if r? {
                    return Ok(());
                }
            }
        }
        // Double support: SoT₁ on the nominal reference, the clock at the real rate.
        self.patient_tau.fill(0.0);
        pb.sample_into(self.clock, &mut self.reference);
        self.state = ScheduleState { split: false, t_r: self.clock, rate: 1.0, ..ScheduleState::default() };
        self.clock += dt;
        self.passive.tick(&self.reference, m)?;
        Ok(())
    }

    /// One tick of double-support segment `k` under the whole-body Virtual Guides (thesis
    /// Appendix B): the patient's rate, saturated by the next step's feasibility (§B.2), the
    /// references by Time Rescaling at the nominal time reached, every actuated joint on the path
    /// (B.2) with the torque (B.3)–(B.4). `false` when the phase cannot be guided (its path could
    /// not be built): SoT₁ plays it.
    fn whole_body_tick(
        &mut self,
        wb: &mut WholeBodyGuides,
        pb: &Playback,
        k: usize,
        t: f64,
        m: &Measured<'_>,
    ) -> Result<bool, RehabilitationError> {
        let dt = self.passive.settings().dt;
        let seg = pb.segments()[k];
        if wb.phase.map(|p| p.segment) != Some(k) {
            self.enter_whole_body(wb, pb, k, t)?;
        }
        let Some(mut ph) = wb.phase else {
            return Ok(false);
        };

        let elapsed = (t - ph.t_start).max(0.0);
        let max_rate = self.settings.max_rate;
        // 1. Patient → the raw rate η̇ᵘ: the phase's pace, or (B.5) on the measured joints.
        let (_, sd_now) = wb.path.arc_length(ph.eta);
        let sigma_now = wb.path.arc_length(ph.eta).0;
        let raw = match (&wb.patient, &self.patient) {
            (Some(p), _) if ph.profiled => p.phase(elapsed)[1],
            (_, SimulatedPatient::Torque(_)) => {
                for (i, &j) in wb.joints.iter().enumerate() {
                    wb.mq[i] = m.q[j];
                    wb.mv[i] = m.v[j];
                }
                wb.path.eval(sigma_now, &mut wb.p, &mut wb.t, &mut wb.c);
                let (kp, kd) = self.passive.joint_gains();
                let s_dot = schedule_velocity(&wb.p, &wb.t, &wb.mq, &wb.mv, kp, kd);
                if sd_now > 1e-9 { s_dot / sd_now } else { 1.0 }
            }
            _ => 1.0,
        };
        let raw = if raw.is_finite() { raw.clamp(0.0, max_rate) } else { 1.0 };
        // 2. Next-step feasibility (§B.2) at the nominal CoM of the time reached (B.8)–(B.9).
        pb.sample_segment_into(k, ph.eta, &mut self.scratch);
        let bounds = ph.feasibility.map(|f| {
            f.rate_bounds(
                [self.scratch.com[0], self.scratch.com[1]],
                [self.scratch.com_vel[0], self.scratch.com_vel[1]],
                max_rate,
            )
        });
        // The rate within the bounds, reached with an acceleration that keeps the LIP's CoP on
        // the chord (the derivative of (B.9) in (2.17)); the bounds of the rate first.
        let rate = match (bounds, ph.feasibility) {
            (Some(b), Some(f)) if wb.saturation => {
                let a = f.acceleration_bounds(
                    [self.scratch.com[0], self.scratch.com[1]],
                    [self.scratch.com_vel[0], self.scratch.com_vel[1]],
                    [self.scratch.com_acc[0], self.scratch.com_acc[1]],
                    ph.rate,
                );
                let wanted = raw.clamp(b.lo, b.hi);
                let eta_ddot = ((wanted - ph.rate) / dt).clamp(a.lo.min(0.0), a.hi.max(0.0));
                (ph.rate + eta_ddot * dt).clamp(b.lo, b.hi)
            }
            _ => raw,
        };
        let rate_dot = ((rate - ph.rate) / dt).clamp(-50.0, 50.0);
        ph.rate = rate;
        if let Some(rec) = self.ds_records.last_mut() {
            let first = rec.rate_max == 0.0 && rec.rate_min == 0.0;
            let (lo, hi) = if first { (rate, rate) } else { (rec.rate_min.min(rate), rec.rate_max.max(rate)) };
            rec.rate_min = lo;
            rec.rate_max = hi;
            let (plo, phi) =
                if first { (raw, raw) } else { (rec.patient_rate_min.min(raw), rec.patient_rate_max.max(raw)) };
            rec.patient_rate_min = plo;
            rec.patient_rate_max = phi;
            rec.rate_end = rate;
            rec.saturated_ticks += usize::from((rate - raw).abs() > 1e-12);
            if let Some(b) = bounds {
                rec.nominal_outside_ticks += usize::from(!(b.lo..=b.hi).contains(&1.0));
                rec.unreachable_ticks += usize::from(!b.reachable);
            }
            rec.duration_s = elapsed;
        }
        // 3. The references of the time reached, by Time Rescaling (the logs', the patient's).
        let info = self.tr.segment_reference_into(pb, k, ph.eta, rate, rate_dot, &mut self.reference);
        // 4. Whole-body Virtual Guides (B.2)–(B.4): σ = s(η), the path's set-point and the PD,
        // plus the feed-forward of the scheduled motion: its inverse dynamics on the two feet
        // (Time Rescaling's, the artifact's torques at the nominal pace), the feed-forward SoT₁
        // has in double support. (B.3) has the static gravity compensation instead; on two
        // rolling edges the static torques were measured up to 270 N m away from the moving
        // robot's at the rear ankle, beyond the drives' limits (docs/rehabilitation-controller.md).
        let [sigma, sd, _] = wb.path.arc_length_derivatives(ph.eta);
        let sigma_dot = sd * rate;
        wb.path.eval(sigma, &mut wb.p, &mut wb.t, &mut wb.c);
        for (i, &j) in wb.joints.iter().enumerate() {
            wb.mq[i] = m.q[j];
            wb.mv[i] = m.v[j];
            wb.q[i] = wb.p[i];
            wb.v[i] = wb.t[i] * sigma_dot;
        }
        {
            let (kp, kd) = self.passive.joint_gains();
            path_pd(&wb.p, &wb.t, sigma_dot, &wb.mq, &wb.mv, kp, kd, &mut wb.tau);
        }
        for (tau, ff) in wb.tau.iter_mut().zip(&self.reference.tau) {
            *tau += ff;
        }
        // In double support the simulated patient is carried, as with SoT₁: no effort.
        self.patient_tau.fill(0.0);
        let clamped = self.passive.tick_joint_space(&self.reference, m, &wb.q, &wb.v, &wb.tau)?.torque_clamped;
        if let Some(rec) = self.ds_records.last_mut() {
            rec.torque_clamped_ticks += usize::from(clamped > 0);
        }
        self.state = ScheduleState {
            split: false,
            step: wb.phases_started.saturating_sub(1),
            sigma,
            sigma_dot,
            sigma_dot_patient: raw * sd,
            length: wb.path.length(),
            nominal_rate: sd,
            t_r: seg.start + ph.eta,
            rate,
            rate_dot,
            pulls_on_ground: info.pulls_on_ground,
        };
        // The schedule advances; the phase ends when η reaches its nominal duration, somewhere
        // in this tick: the next one starts there.
        let next = ph.eta + rate * dt;
        if next >= ph.duration - 1e-12 {
            if let Some(rec) = self.ds_records.last_mut() {
                rec.completed = true;
                rec.duration_s = elapsed + (ph.duration - ph.eta) / rate.max(1e-9);
            }
            self.clock = seg.start + seg.duration + (next - ph.duration).min(dt);
            wb.phase = None;
        } else {
            ph.eta = next;
            self.clock = seg.start + next;
            wb.phase = Some(ph);
        }
        Ok(true)
    }

    /// The start of double-support segment `k` under the whole-body Virtual Guides: the path of
    /// every actuated joint from the playback's trajectory, blended from the last targets
    /// (§3.2.3), and the LIP of §B.2. Allocates nothing but the phase's record.
    fn enter_whole_body(
        &mut self,
        wb: &mut WholeBodyGuides,
        pb: &Playback,
        k: usize,
        t: f64,
    ) -> Result<(), RehabilitationError> {
        let seg = pb.segments()[k];
        let dt = self.passive.settings().dt;
        let eta0 = (self.clock - seg.start).clamp(0.0, seg.duration);
        let index = wb.phases_started;
        wb.phases_started += 1;
        // The path, from the last targets once the controller has run.
        pb.sample_segment_into(k, 0.0, &mut self.scratch);
        let started = self.passive.started();
        {
            let out = self.passive.output();
            for (i, &j) in wb.joints.iter().enumerate() {
                let a_t = (out.v_target[i] - self.prev2_v_t[i]) / dt;
                let (dq, dv, da) = if started {
                    (out.q_target[i] - self.scratch.q[j], out.v_target[i] - self.scratch.v[j], a_t - self.scratch.a[j])
                } else {
                    (0.0, 0.0, 0.0)
                };
                wb.blend.dq[i] = dq;
                wb.blend.dv[i] = dv;
                wb.blend.da[i] = da;
            }
        }
        let built = {
            let (path, scratch, joints, blend) = (&mut wb.path, &mut self.scratch, &wb.joints, &wb.blend);
            let mut sample = |u: f64, q: &mut [f64], v: &mut [f64], a: &mut [f64]| {
                pb.sample_segment_into(k, u, scratch);
                for (i, &j) in joints.iter().enumerate() {
                    q[i] = scratch.q[j];
                    v[i] = scratch.v[j];
                    a[i] = scratch.a[j];
                }
            };
            path.build(seg.duration, &mut sample, Some(blend)).is_ok()
        };
        // §B.2: the nominal CoM segment, ω, and the chord of the double-support polygon.
        let feasibility = if built { self.double_support_lip(wb, pb, k) } else { None };
        let profiled = wb.patient.as_ref().is_some_and(|p| p.applies_to(index));
        self.ds_records.push(DoubleSupportRecord {
            phase: index,
            segment: k,
            start_s: t - eta0,
            nominal_duration_s: seg.duration,
            guided: built,
            saturated: built && wb.saturation && feasibility.is_some(),
            cop_chord_m: feasibility.map_or([0.0; 2], |f| f.cop),
            segment_length_m: feasibility.map_or(0.0, |f| f.x_f),
            ..DoubleSupportRecord::default()
        });
        wb.phase = built.then_some(GuidedPhase {
            segment: k,
            t_start: t - eta0,
            eta: eta0,
            rate: 1.0,
            duration: seg.duration,
            feasibility,
            profiled,
        });
        Ok(())
    }

    /// The one-axis LIP of §B.2 for double-support segment `k`: the nominal CoM from its first
    /// to its last point, ω from the mean nominal CoM height, and the polygon of the feet's
    /// admissible CoP regions at the phase's start (each sole shrunk by the problem's
    /// `cop_margin`; a rolling foot's edge, shrunk at its ends). `None` when the CoM does not
    /// move along a line through the polygon.
    fn double_support_lip(&mut self, wb: &mut WholeBodyGuides, pb: &Playback, k: usize) -> Option<NextStepFeasibility> {
        let seg = pb.segments()[k];
        let g = exo_model::model::STANDARD_GRAVITY;
        let mut z = 0.0;
        const N: usize = 10;
        for i in 0..=N {
            pb.sample_segment_into(k, seg.duration * i as f64 / N as f64, &mut self.scratch);
            z += self.scratch.com[2] / (N + 1) as f64;
        }
        pb.sample_segment_into(k, seg.duration, &mut self.scratch);
        let cf = [self.scratch.com[0], self.scratch.com[1]];
        let vf = [self.scratch.com_vel[0], self.scratch.com_vel[1]];
        pb.sample_segment_into(k, 0.0, &mut self.scratch);
        let c0 = [self.scratch.com[0], self.scratch.com[1]];
        forward_kinematics(&self.model, &mut self.fk_data, &self.scratch.q);
        wb.polygon.clear();
        for (&contact, &kind) in self.scratch.contacts.iter().zip(&self.scratch.contact_kinds) {
            let x = exo_model::frame_placement(&self.model, &self.fk_data, self.feet_frames[contact]);
            let [hl, hw] = self.soles[contact];
            let (lx, ly) = ((hl - self.cop_margin[0]).max(0.0), (hw - self.cop_margin[1]).max(0.0));
            let corners: [[f64; 2]; 4] = match kind {
                ContactKind::HeelEdge => [[-hl, ly], [-hl, -ly], [-hl, ly], [-hl, -ly]],
                ContactKind::ToeEdge => [[hl, ly], [hl, -ly], [hl, ly], [hl, -ly]],
                _ => [[lx, ly], [lx, -ly], [-lx, -ly], [-lx, ly]],
            };
            for p in corners {
                let r = &x.rot.0;
                let w =
                    [r[0][0] * p[0] + r[0][1] * p[1] + x.trans.0[0], r[1][0] * p[0] + r[1][1] * p[1] + x.trans.0[1]];
                if wb.polygon.len() < wb.polygon.capacity() {
                    wb.polygon.push(w);
                }
            }
        }
        NextStepFeasibility::new((g / z.max(1e-3)).sqrt(), c0, cf, vf, &wb.polygon).ok()
    }

    /// Lift-off at real time `t` into single-support segment `k`: builds the step's path from
    /// the playback's swing trajectory, blended from the last swing targets (§3.2.3).
    /// Allocates nothing but the step's record.
    fn lift_off(&mut self, pb: &Playback, k: usize, t: f64, m: &Measured<'_>) -> Result<(), RehabilitationError> {
        let seg = pb.segments()[k];
        // A step that follows another one at once starts where that one ended.
        let t = match self.next_lift.take() {
            Some(tl) if (t - tl).abs() <= self.passive.settings().dt => tl,
            _ => t - (self.clock - seg.start).max(0.0),
        };
        pb.sample_segment_into(k, 0.0, &mut self.scratch);
        let support = self.scratch.contacts[0];
        let foot = (0..self.leg_joints.len()).find(|&f| f != support).unwrap_or(0);
        let step = self.steps_started;
        self.steps_started += 1;
        // The path covers the whole single support: the step's local time is `t − t_lift`.
        let local0 = 0.0;
        // Blend from the last targets (the passive controller's) once it has run.
        pb.sample_segment_into(k, local0, &mut self.scratch);
        let out = self.passive.output();
        let have_targets = self.passive.started();
        for (i, &j) in self.leg_joints[foot].iter().enumerate() {
            let a = self.actuated_pos[j];
            // The targets' position, velocity and acceleration (finite difference of the last two
            // target velocities) at lift-off; the acceleration is blended out within
            // `acceleration_window` (`LiftOffBlend`).
            let a_t = (out.v_target[a] - self.prev2_v_t[a]) / self.passive.settings().dt;
            let (dq, dv, da) = if have_targets {
                (out.q_target[a] - self.scratch.q[j], out.v_target[a] - self.scratch.v[j], a_t - self.scratch.a[j])
            } else {
                (0.0, 0.0, 0.0)
            };
            self.blend.dq[i] = dq;
            self.blend.dv[i] = dv;
            self.blend.da[i] = da;
            // The swing leg's path PD (3.8) uses the joint PD's gains (2.46), from the model.
            let (kp, kd) = self.passive.joint_gains();
            self.kp[i] = kp[a];
            self.kd[i] = kd[a];
        }
        let duration = seg.duration - local0;
        let (path, scratch, joints, blend) = (&mut self.path, &mut self.scratch, &self.leg_joints[foot], &self.blend);
        let mut sample = |u: f64, q: &mut [f64], v: &mut [f64], a: &mut [f64]| {
            pb.sample_segment_into(k, local0 + u, scratch);
            for (i, &j) in joints.iter().enumerate() {
                q[i] = scratch.q[j];
                v[i] = scratch.v[j];
                a[i] = scratch.a[j];
            }
        };
        path.build(duration, &mut sample, Some(blend))
            .map_err(|e| RehabilitationError::Step { step, message: e.to_string() })?;
        let profiled = self.patient.applies_to(step);
        // Optimal Planning: the step's LIP problem from the estimator's CoM at lift-off (then
        // propagated by the plan, Algorithm 1); from the nominal state if that is not feasible;
        // Time Rescaling for the step if neither is.
        let mut op_planned = false;
        let mut op_lip_cop = false;
        if let Some(op) = self.op.as_mut() {
            op.active = None;
            if let Ok((nominal, origin)) =
                nominal_step_of_segment(pb, k, op.margin, pb.segments()[k].duration, 50, &mut self.scratch)
            {
                forward_kinematics_velocity(&self.model, &mut self.fk_data, m.q, m.v);
                let c = center_of_mass(&self.model, &mut self.fk_data).0;
                let cd = center_of_mass_velocity(&self.model, &mut self.fk_data).0;
                let measured =
                    LipState::new(AxisState::new(c[0] - origin[0], cd[0]), AxisState::new(c[1] - origin[1], cd[1]));
                if let Some(i) = op.planners.iter().position(|p| same_lip(p.step(), &nominal)) {
                    let own = *op.planners[i].step();
                    let step = NominalStep { omega: own.omega, polygon: own.polygon, ..nominal };
                    // The full-body CoP residual of the nominal motion along the step,
                    // r(σ) = p* − (c* − c̈*/ω²), σ the step's nominal time.
                    let n = op.residual.len();
                    for (j, r) in op.residual.iter_mut().enumerate() {
                        let sigma = step.path_length * j as f64 / (n - 1) as f64;
                        pb.sample_segment_into(k, sigma, &mut self.scratch);
                        let w2 = step.omega * step.omega;
                        *r = [0, 1].map(|a| self.scratch.cop[a] - (self.scratch.com[a] - self.scratch.com_acc[a] / w2));
                    }
                    let planner = &mut op.planners[i];
                    let residual: &[[f64; 2]] = if op.full_body_cop { &op.residual } else { &[] };
                    // A residual the planner refuses (a non-finite sample) leaves none, not the
                    // previous step's: the thesis' LIP CoP for this step.
                    if planner.set_cop_residual(residual).is_err() {
                        let _ = planner.set_cop_residual(&[]);
                    }
                    let r1 = planner.restart(NominalStep { initial: measured, ..step });
                    let mut r2 = if r1.is_err() { planner.restart(step) } else { Ok(()) };
                    // Neither is feasible with the full-body residual: the thesis' LIP CoP.
                    if r1.is_err() && r2.is_err() && !residual.is_empty() && planner.set_cop_residual(&[]).is_ok() {
                        r2 = planner.restart(NominalStep { initial: measured, ..step });
                        if r2.is_err() {
                            r2 = planner.restart(step);
                        }
                        op_lip_cop = r2.is_ok();
                    }
                    if r1.is_ok() || r2.is_ok() {
                        op.active = Some(i);
                        op.origin = origin;
                        op.last_sigma_dot = 1.0;
                        op_planned = true;
                    }
                }
            }
        }
        self.records.push(StepRecord {
            step,
            start_s: t,
            nominal_duration_s: duration,
            length: self.path.length(),
            op_planned,
            op_lip_cop,
            ..StepRecord::default()
        });
        self.split = Some(Split {
            step,
            segment: k,
            foot,
            t_lift: t,
            duration,
            sigma: 0.0,
            profiled,
            rates: (0.0, 0.0, 0.0, 0),
        });
        Ok(())
    }
}

/// Whether two steps have the same LIP (ω and support polygon, within rounding).
fn same_lip(a: &NominalStep, b: &NominalStep) -> bool {
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * (1.0 + x.abs());
    close(a.omega, b.omega)
        && close(a.polygon.x.lo, b.polygon.x.lo)
        && close(a.polygon.x.hi, b.polygon.x.hi)
        && close(a.polygon.y.lo, b.polygon.y.lo)
        && close(a.polygon.y.hi, b.polygon.y.hi)
}

/// Distances of the reference CoP outside two rectangles centred on the support foot's sole
/// frame (yawed with it; half-length, half-width), at the reference configuration.
pub fn sole_excursions(
    model: &Model,
    data: &mut Data<f64>,
    r: &Reference,
    frame: FrameId,
    boxes: [[f64; 2]; 2],
) -> [f64; 2] {
    forward_kinematics(model, data, &r.q);
    let x = exo_model::frame_placement(model, data, frame);
    let d = [r.cop[0] - x.trans.0[0], r.cop[1] - x.trans.0[1]];
    let (c, s) = (x.rot.0[0][0], x.rot.0[1][0]);
    let n = (c * c + s * s).sqrt().max(1e-9);
    let (c, s) = (c / n, s / n);
    let local = [c * d[0] + s * d[1], -s * d[0] + c * d[1]];
    boxes.map(|b| ((local[0].abs() - b[0]).max(0.0)).hypot((local[1].abs() - b[1]).max(0.0)))
}

/// Thesis (3.9)–(3.11) literally: `τ_GC = H^sw (H_M [I − J_M] Hᵀ)⁺ H_M [I − J_M] C_R(q, 0)`,
/// `J_M = Jᵀ (J M_R⁻¹ Jᵀ)⁻¹ J M_R⁻¹`, `H_M = H M_R⁻¹`, with `J` the support foot's Jacobian and
/// H the actuated rows: the actuated torques that give no actuated acceleration under gravity
/// with the support foot held. Returns all actuated torques (actuated order). For tests and
/// documentation: the tick uses the closed form (the swing rows of `G_R(q)`).
pub fn gravity_compensation_projected(model: &Model, q: &[f64], support: FrameId) -> Vec<f64> {
    use nalgebra::DMatrix;
    let nv = model.nv();
    let mut data = Data::<f64>::new(model);
    crba(model, &mut data, q);
    let m = data.m.clone();
    let c = gravity(model, &mut data, q).clone();
    forward_kinematics(model, &mut data, q);
    let j = frame_jacobian(model, &mut data, support, ReferenceFrame::LocalWorldAligned).clone();
    let minv = m.clone().cholesky().expect("M is positive definite").inverse();
    let jm = j.transpose() * (&j * &minv * j.transpose()).try_inverse().expect("J M⁻¹ Jᵀ invertible") * &j * &minv;
    let actuated: Vec<usize> = model.actuated().map(|j| j.idx).collect();
    let nu = actuated.len();
    let mut h = DMatrix::<f64>::zeros(nu, nv);
    for (r, &a) in actuated.iter().enumerate() {
        h[(r, a)] = 1.0;
    }
    let hm = &h * &minv;
    let p = DMatrix::<f64>::identity(nv, nv) - jm;
    let lhs = &hm * &p * h.transpose();
    let rhs = &hm * &p * c;
    let tau = lhs.pseudo_inverse(1e-12).expect("SVD") * rhs;
    tau.iter().copied().collect()
}
