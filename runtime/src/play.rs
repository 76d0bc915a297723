//! `exo-run play`: a gait artifact walked in closed loop on the simulated
//! plant at 1 kHz — playback (§2.1.1, (2.12e)), estimator on the robot's
//! sensors, passive controller (§2.3) — judged on the simulator's ground
//! truth, with an optional MCAP log and PNG plots.

use std::path::{Path, PathBuf};
use std::time::Instant;

use exo_model::Model;
use exo_model::artifact::Artifact;

use crate::estimator::{Estimator, EstimatorSettings, Footprint};
use crate::fault_monitor::{FaultMonitor, FaultMonitorSettings, Signal};
use crate::passive_controller::{Measured, PassiveController, PassiveSettings};
use crate::plant::{FootSpec, Plant, PlantPerturbations};
use crate::playback::{LocalFrame, Playback};
use crate::rehabilitation_controller::{
    DoubleSupport, DoubleSupportRecord, RehabilitationController, RehabilitationSettings, ScheduleState, StepRecord,
    Synchronisation,
};
use crate::robot_description::RobotDescription;
use crate::run_log::scene::{RobotScene, SceneSole};
use crate::run_log::{
    BalanceRecord, BalanceSeries, EstimatorRecord, FaultRecord, FootContactRecord, RunLog, RunLogConfig, RunLogSinks,
    SotStatusRecord, TickRecord, VirtualGuidesRecord,
    plots::{StepSeries, write_balance_plots, write_step_plot},
};
use crate::simulated_patient::SimulatedPatient;

/// What to play and how.
#[derive(Clone, Debug)]
pub struct PlaySettings {
    /// Requested walk duration [s] (the walk is the longest that fits, see
    /// [`Playback::new`]).
    pub duration: f64,
    pub controller: PassiveSettings,
    /// Which controller: the passive one, or the split-leg rehabilitation controller with a
    /// synchronisation strategy (thesis chapter 3).
    pub kind: ControllerKind,
    /// The simulated patient of the rehabilitation controller (thesis §3.3.1).
    pub patient: SimulatedPatient,
    /// What drives its double supports: SoT₁ (default) or the whole-body Virtual Guides of
    /// thesis Appendix B, with the patient's double-support pace.
    pub double_support: DoubleSupport,
    /// Optimal Planning: the CoP handed to the admittance is the full body's `u^opt + r(σ)`
    /// (true, the default) or the thesis' LIP input `u^opt` (4.12)
    /// (`RehabilitationSettings::full_body_cop`).
    pub full_body_cop: bool,
    pub perturbations: PlantPerturbations,
    /// The robot-only model (exoskeleton masses), so that patient scaling
    /// applies to the patient's share of each body only (docs/plant.md);
    /// `None`: whole bodies are scaled.
    pub robot: Option<Model>,
    /// The robot description (IMU frame, plant geometry; its `[gains]` are already in
    /// `controller`): docs/your-robot.md. Default: everything derived from the model.
    pub robot_description: RobotDescription,
    /// MCAP log file.
    pub log: Option<PathBuf>,
    /// Stream the run to Foxglove live: the SDK's WebSocket server on this address and port
    /// (docs/run-log.md).
    pub live: Option<(String, u16)>,
    /// Pace the walk at real time (for `live`): each tick waits until its simulated time.
    pub realtime: bool,
    /// A video of the run (MP4) and an animated GIF, rendered by MuJoCo headless
    /// (`crate::video`, docs/run-log.md).
    pub video: Option<PathBuf>,
    pub gif: Option<PathBuf>,
    /// Directory of the PNG plots.
    pub plots: Option<PathBuf>,
    /// Keep every tick time in [`PlaySummary::tick_times_us`] (for `bench tick`); off, a run
    /// keeps constant memory whatever its duration.
    pub keep_tick_times: bool,
    /// Progress on standard error: `Some(true)` a line rewritten in place (a terminal),
    /// `Some(false)` a plain line every 10 % of the walk, `None` silent.
    pub progress: Option<bool>,
    /// Raised (e.g. by a Ctrl-C handler) to stop the walk at the next tick: the log and the
    /// summary are finished as for a complete run, with `stopped` saying so.
    pub interrupt: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// The longest walk `play` accepts [s]: a day. Beyond, a typo is more likely than a wish.
pub const MAX_DURATION_S: f64 = 86_400.0;

impl Default for PlaySettings {
    fn default() -> Self {
        PlaySettings {
            duration: 10.0,
            controller: PassiveSettings::default(),
            kind: ControllerKind::Passive,
            patient: SimulatedPatient::Nominal,
            double_support: DoubleSupport::StackOfTasks,
            full_body_cop: true,
            perturbations: PlantPerturbations::default(),
            robot: None,
            robot_description: RobotDescription::default(),
            log: None,
            live: None,
            realtime: false,
            video: None,
            gif: None,
            plots: None,
            keep_tick_times: false,
            progress: None,
            interrupt: None,
        }
    }
}

/// The horizontal distance between the CoM and its reference beyond which a run is reported as
/// diverged (`PlaySummary::diverged_at_s`) [m]: half a step, a quarter of the sole's diagonal
/// beyond its length.
pub const DIVERGENCE_M: f64 = 0.25;

/// Points of the swing foot's path in the log's 3D view, per single support.
const SWING_PATH_POINTS: usize = 40;

/// The controller of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The passive controller (SoT₁ throughout, thesis §2.3).
    Passive,
    /// The split-leg rehabilitation controller with Time Rescaling (thesis chapter 3).
    Tr,
    /// The same controller with Optimal Planning (thesis chapter 4, Fig. 4.1).
    Op,
}

impl ControllerKind {
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Passive => "passive",
            ControllerKind::Tr => "tr",
            ControllerKind::Op => "op",
        }
    }
}

/// Largest |q − q_ref| of the actuated joints of each group
/// ([`crate::robot_description::JointGroups`]) over a walk [rad], on the plant's true joints
/// against the reference of the instant; 0 for an empty group.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct JointGroupErrors {
    pub legs: f64,
    pub torso: f64,
    pub arms: f64,
}

/// Tick-time statistics [µs] of fault monitor + estimator + controller.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct TickStats {
    pub mean: f64,
    pub p99: f64,
    pub max: f64,
}

impl TickStats {
    /// Mean, 99th percentile and maximum of `times` (zeros when empty).
    pub fn of(times: &[f64]) -> TickStats {
        if times.is_empty() {
            return TickStats::default();
        }
        let mut sorted = times.to_vec();
        sorted.sort_by(f64::total_cmp);
        TickStats {
            mean: times.iter().sum::<f64>() / times.len() as f64,
            p99: sorted[((sorted.len() as f64 * 0.99) as usize).min(sorted.len() - 1)],
            max: sorted[sorted.len() - 1],
        }
    }
}

/// Streaming tick-time statistics: exact count, mean and maximum, and quantiles from a
/// histogram of fixed, logarithmically spaced bins (allocated once), so that a run of any length
/// (`--duration 3600`) keeps constant memory. A quantile is the geometric centre of the bin that
/// holds it: within [`TickHistogram::RELATIVE_RESOLUTION`] / 2 of the exact order statistic for
/// times in [[`TickHistogram::LOWEST_US`], [`TickHistogram::HIGHEST_US`]] (times outside are
/// counted in the end bins; the maximum stays exact).
#[derive(Clone, Debug)]
pub struct TickHistogram {
    counts: Vec<u64>,
    count: u64,
    sum: f64,
    max: f64,
}

impl Default for TickHistogram {
    fn default() -> TickHistogram {
        TickHistogram::new()
    }
}

impl TickHistogram {
    /// Lower edge of the first bin [µs].
    pub const LOWEST_US: f64 = 0.1;
    /// Upper edge of the last bin [µs] (10 s).
    pub const HIGHEST_US: f64 = 1e7;
    /// Ratio of a bin's upper to lower edge, minus one.
    pub const RELATIVE_RESOLUTION: f64 = 0.01;

    fn bins() -> usize {
        ((Self::HIGHEST_US / Self::LOWEST_US).ln() / Self::RELATIVE_RESOLUTION.ln_1p()).ceil() as usize
    }

    pub fn new() -> TickHistogram {
        TickHistogram { counts: vec![0; Self::bins()], count: 0, sum: 0.0, max: 0.0 }
    }

    /// Records one tick time [µs]; a non-finite or negative time is counted as 0 in the sum
    /// and the first bin (it cannot come from a clock, but must not poison the statistics).
    pub fn record(&mut self, us: f64) {
        let us = if us.is_finite() && us > 0.0 { us } else { 0.0 };
        let b = if us <= Self::LOWEST_US {
            0
        } else {
            ((us / Self::LOWEST_US).ln() / Self::RELATIVE_RESOLUTION.ln_1p()) as usize
        };
        let last = self.counts.len() - 1;
        self.counts[b.min(last)] += 1;
        self.count += 1;
        self.sum += us;
        self.max = self.max.max(us);
    }

    /// Ticks recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `q`-quantile (0 ≤ q ≤ 1), with the same rank as [`TickStats::of`]: the
    /// ⌊n q⌋-th smallest (0-based, capped at n − 1). Never above the exact maximum.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((self.count as f64 * q.clamp(0.0, 1.0)) as u64).min(self.count - 1);
        let mut seen = 0;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen > rank {
                let centre = Self::LOWEST_US * (Self::RELATIVE_RESOLUTION.ln_1p() * (b as f64 + 0.5)).exp();
                return centre.min(self.max);
            }
        }
        self.max
    }

    /// Mean, 99th percentile and maximum.
    pub fn stats(&self) -> TickStats {
        if self.count == 0 {
            return TickStats::default();
        }
        TickStats { mean: self.sum / self.count as f64, p99: self.quantile(0.99), max: self.max }
    }
}

/// The outcome of a run, judged on the simulator's ground truth.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PlaySummary {
    /// Base height below half its initial value, or a non-foot body on the ground.
    pub fell: bool,
    /// When it fell [s].
    pub fell_at_s: Option<f64>,
    /// Simulated time [s].
    pub duration_s: f64,
    /// Single-support segments completed.
    pub steps: usize,
    /// Base displacement along x [m].
    pub distance_m: f64,
    /// Largest horizontal distance between the CoM and its reference [m]. For the passive
    /// controller the reference is the plan in its local frame (thesis §2.1.1), re-anchored at
    /// every new support contact on the simulator's true footprint (see [`play`]): the CoM
    /// against where the plan puts it relative to the support foot.
    pub max_com_error_m: f64,
    /// Largest joint tracking error per joint group [rad].
    pub max_joint_error_rad: JointGroupErrors,
    /// When the CoM first strayed more than [`DIVERGENCE_M`] from its reference, if it did: the
    /// walk is no longer the planned one even if the robot is still up.
    pub diverged_at_s: Option<f64>,
    /// Largest distance of the measured CoP outside the support polygon [m] (for the passive
    /// controller, the polygon in the local frame of the true footprint, as the CoM reference).
    pub max_cop_excursion_m: f64,
    /// Passive controller: how far the walk turned and strayed from the plan's straight line,
    /// which re-anchoring the plan on the footprints does not correct: the largest |yaw| of a
    /// true support footprint relative to its planned one [rad], and the largest horizontal
    /// distance between them [m]. 0 for the rehabilitation controller (its plan is not
    /// re-anchored).
    pub max_heading_drift_rad: f64,
    pub max_footprint_drift_m: f64,
    /// Passive controller: the largest |yaw| between the estimator's footprint of a new support
    /// contact and the simulator's true one [rad]: how far the estimator's heading
    /// (`YawSource::SupportFoot`, integrated from footprint to footprint) drifted from the truth.
    /// The controller sees only the estimate; 0 for the rehabilitation controller.
    pub max_estimate_heading_error_rad: f64,
    pub tick_us: TickStats,
    /// Why the run stopped early, if it did for another reason than a fall.
    pub stopped: Option<String>,
    /// Ticks whose Stack of Tasks needed a fallback, and joint-limit bounds relaxed over the run
    /// (`passive_controller::SotFallback`, `joint_limit_bounds`).
    pub sot_fallbacks: usize,
    pub relaxed_bounds: usize,
    /// `passive` or `tr`, and the simulated patient.
    pub controller: &'static str,
    pub patient: String,
    /// Ticks with a joint torque clamped to its URDF effort limit, and with a non-finite torque
    /// replaced by zero (`PassiveOutput::torque_clamped`): no torque outside the limits, and no
    /// non-finite one, ever reaches the plant.
    pub torque_clamped_ticks: usize,
    pub torque_non_finite_ticks: usize,
    /// The sensor faults detected, each with its reaction (`fault_monitor`, docs/faults.md).
    pub faults: Vec<FaultSummary>,
    /// Fault episodes beyond `FaultMonitor::MAX_EVENTS`, counted, not listed.
    pub faults_not_listed: usize,
    /// The safe stop, when a fault outlasted what the reactions make up for (docs/faults.md).
    pub safe_stop: Option<SafeStop>,
    /// Per single-support step of the rehabilitation controller (empty for `passive`).
    pub per_step: Vec<StepRecord>,
    /// `sot` (SoT₁), `vg` or `vg_unsaturated` (thesis Appendix B), and per double support
    /// under the whole-body Virtual Guides (empty with SoT₁).
    pub double_support: &'static str,
    /// `--controller op`: the CoP reference, "full_body" (`u^opt + r(σ)`) or "lip" (`u^opt`,
    /// thesis (4.12)); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub op_cop: Option<&'static str>,
    /// `--controller op`: the steps Optimal Planning had no plan for (Time Rescaling instead),
    /// and, with the full-body CoP, the steps it planned on the LIP CoP instead
    /// (`StepRecord::op_lip_cop`); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub op_unplanned_steps: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub op_lip_cop_steps: Option<usize>,
    pub per_double_support: Vec<DoubleSupportRecord>,
    /// Duration of every tick [µs] (fault monitor + estimator + controller), for `bench tick`; empty unless
    /// [`PlaySettings::keep_tick_times`] (a run otherwise keeps constant memory).
    #[serde(skip)]
    pub tick_times_us: Vec<f64>,
}

/// A safe stop (docs/faults.md): the walk goes on to the next double support, where the
/// reference is frozen into a static one (zero velocities and accelerations, the CoP and the DCM
/// under the CoM) that SoT₁ holds to the end of the run.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SafeStop {
    pub reason: &'static str,
    pub triggered_at_s: f64,
    /// When the static reference started to be held (`None`: no double support reached).
    pub holding_from_s: Option<f64>,
}

/// One sensor fault episode of a run, as detected by the fault monitor.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FaultSummary {
    /// `imu`, `readings`, `encoder <joint>`, `force sensors <foot>`.
    pub signal: String,
    pub kind: crate::fault_monitor::FaultKind,
    pub detected_at_s: f64,
    /// When the signal was trusted again (`None`: still faulty when the run ended).
    pub recovered_at_s: Option<f64>,
    pub ticks: usize,
    pub reaction: &'static str,
}

/// `[contact] cop_margin` of the artifact's problem, `[0, 0]` when absent or unreadable.
fn exo_run_cop_margin(artifact: &Artifact) -> [f64; 2] {
    crate::optimal_planning::artifact_step::problem_cop_margin(artifact, "").unwrap_or([0.0; 2])
}

/// The controller of a run: the passive one, or the split-leg one that owns it.
enum Controller {
    Passive(Box<PassiveController>),
    Split(Box<RehabilitationController>),
}

/// Errors before the run can start.
#[derive(Debug, thiserror::Error)]
pub enum PlayError {
    #[error("{0}")]
    Setup(String),
}

/// The feet of the artifact's contact frames, in their order, from the embedded problem's
/// `[feet]` ([`exo_model::feet`]); the frames they define (sole offsets, force-sensor points)
/// are added to `model`, which is otherwise the artifact's.
pub fn feet_of(artifact: &Artifact, origin: &str, model: &mut Model) -> Result<Vec<FootSpec>, PlayError> {
    let bad = |m: String| PlayError::Setup(format!("{origin}: {m}"));
    let feet = artifact.feet(model).map_err(bad)?;
    let mut out = Vec::new();
    for frame in &artifact.contact_frames {
        let f = feet
            .iter()
            .find(|f| &f.frame == frame)
            .ok_or_else(|| bad(format!("embedded problem: no foot with frame `{frame}`")))?;
        out.push(FootSpec {
            name: f.name.clone(),
            frame: f.frame.clone(),
            length: f.length,
            width: f.width,
            sensor_frames: Some(f.sensor_frames.clone()),
        });
    }
    Ok(out)
}

/// Distance of `p` outside the convex polygon `poly` (counter-clockwise), 0 inside; for a
/// polygon of 2 points (a foot on one edge, §2.2.3) or 1, the distance to that segment or
/// point; 0 for an empty polygon (nothing to judge against).
fn outside(poly: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let n = poly.len();
    let to_segment = |a: [f64; 2], b: [f64; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy).max(1e-18)).clamp(0.0, 1.0);
        ((p[0] - a[0] - t * dx).powi(2) + (p[1] - a[1] - t * dy).powi(2)).sqrt()
    };
    match n {
        0 => return 0.0,
        1 => return to_segment(poly[0], poly[0]),
        2 => return to_segment(poly[0], poly[1]),
        _ => {}
    }
    let mut inside = true;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) < 0.0 {
            inside = false;
        }
    }
    if inside {
        return 0.0;
    }
    (0..n).map(|i| to_segment(poly[i], poly[(i + 1) % n])).fold(f64::INFINITY, f64::min)
}

/// The footprint (x, y, yaw) of the contact point `point` (sole frame) of the sole `sole` at the
/// configuration `q`: the point's horizontal position and the sole's yaw. Allocates nothing.
fn contact_footprint(
    model: &Model,
    data: &mut exo_model::Data<f64>,
    q: &[f64],
    sole: exo_model::FrameId,
    point: [f64; 3],
) -> [f64; 3] {
    exo_model::forward_kinematics(model, data, q);
    let x = exo_model::frame_placement(model, data, sole);
    let p = x.act_point(&exo_model::spatial::Vec3(point)).0;
    [p[0], p[1], x.rot.0[1][0].atan2(x.rot.0[0][0])]
}

/// Walks `artifact` (for `model`, which it must have been solved for) in
/// closed loop. `origin` names the artifact in messages.
pub fn play(
    artifact: Artifact,
    origin: &str,
    model: &Model,
    settings: &PlaySettings,
) -> Result<PlaySummary, PlayError> {
    let setup = |e: String| PlayError::Setup(e);
    if !(settings.duration.is_finite() && settings.duration > 0.0 && settings.duration <= MAX_DURATION_S) {
        return Err(setup(format!(
            "--duration {}: must be a finite number of seconds in (0, {MAX_DURATION_S}]",
            settings.duration
        )));
    }
    // The models with the frames the problem's feet define (a no-op when they have them).
    let mut with_feet = model.clone();
    let feet = feet_of(&artifact, origin, &mut with_feet)?;
    let model = &with_feet;
    let robot = match &settings.robot {
        Some(r) => {
            let mut r = r.clone();
            feet_of(&artifact, origin, &mut r)?;
            Some(r)
        }
        None => None,
    };
    if let Some(d) = artifact.domains.iter().find(|d| d.contacts.is_empty()) {
        return Err(setup(format!(
            "{origin}: domain `{}` has no contact: playing needs a support foot at every instant",
            d.name
        )));
    }
    let pb = Playback::new(artifact, settings.duration, origin).map_err(|e| setup(e.to_string()))?;
    let art = pb.artifact();
    let plant_settings = settings.robot_description.plant_settings(model, feet.clone()).map_err(setup)?;
    let mut plant = Plant::new(model, robot.as_ref(), plant_settings.clone(), settings.perturbations.clone())
        .map_err(|e| setup(format!("plant: {e}")))?;
    let mut estimator = Estimator::new(model, EstimatorSettings::from_plant(&plant_settings))
        .map_err(|e| setup(format!("estimator: {e}")))?;
    let frames: Vec<&str> = feet.iter().map(|f| f.frame.as_str()).collect();
    let mut passive = PassiveController::new(model, &frames, &plant_settings.imu_frame, settings.controller.clone())
        .map_err(|e| setup(format!("controller: {e}")))?;
    // The stack bounds every joint's acceleration (2.29), by `max_joint_acceleration` or the
    // joint's own cap (`joint_acceleration_caps`): a gait that needs more could not be followed
    // even on its nominal state.
    let caps = passive.acceleration_caps();
    for k in &art.knots {
        for (j, &a_max) in model.actuated().zip(caps) {
            if k.a[j.idx].abs() > a_max {
                let source = match passive.settings().max_joint_acceleration {
                    Some(_) => "max_joint_acceleration".to_owned(),
                    None => {
                        format!("acceleration bound (its effort limit {} over its drive's inertia)", j.limits.effort)
                    }
                };
                return Err(setup(format!(
                    "{origin}: the gait's acceleration of `{}` reaches {:.1} rad/s² at t = {:.3} s, above the \
                     controller's {source} = {a_max:.1} rad/s² (set max_joint_acceleration in the robot \
                     description's [gains] or with --gain max_joint_acceleration=…)",
                    j.name,
                    k.a[j.idx].abs(),
                    k.t
                )));
            }
        }
    }
    let groups = settings.robot_description.joint_groups(model, &frames, &plant_settings.imu_frame).map_err(setup)?;
    passive.hold_by_posture(&groups.arms).map_err(|e| setup(format!("controller: {e}")))?;
    let dt = passive.settings().dt;
    // For the log's metadata: the gains the walk runs with, given or derived (`TaskGains::derive`).
    let json = |v: serde_json::Result<String>| v.unwrap_or_else(|e| format!("unserializable: {e}"));
    let gains_metadata = [
        ("task_gains".to_owned(), json(serde_json::to_string(passive.task_gains()))),
        ("joint_acceleration_bounds".to_owned(), json(serde_json::to_string(passive.acceleration_caps()))),
    ];
    let mut ctl = match settings.kind {
        ControllerKind::Passive => Controller::Passive(Box::new(passive)),
        ControllerKind::Tr | ControllerKind::Op => Controller::Split(Box::new(
            RehabilitationController::new(
                model,
                robot.as_ref(),
                &pb,
                passive,
                settings.patient.clone(),
                feet.iter().map(|f| [0.5 * f.length, 0.5 * f.width]).collect(),
                RehabilitationSettings {
                    synchronisation: if settings.kind == ControllerKind::Op {
                        Synchronisation::OptimalPlanning
                    } else {
                        Synchronisation::TimeRescaling
                    },
                    double_support: settings.double_support.clone(),
                    full_body_cop: settings.full_body_cop,
                    ..RehabilitationSettings::default()
                },
            )
            .map_err(|e| setup(format!("controller: {e}")))?,
        )),
    };
    let mut r = pb.reference();
    pb.sample_into(0.0, &mut r);
    plant.reset(&r.q, &r.v).map_err(|e| setup(format!("plant: {e}")))?;
    // The walk starts on the reference's initial footprints: the estimator's first support
    // contact point is anchored where the reference puts it, on the ground (without it the
    // estimate would start from `initial_base_xy`, off by the artifact's initial base x-y).
    {
        let support = r.contacts[0];
        let support_frame = &feet[support].frame;
        let point = r.contact_kinds[0].point(feet[support].length);
        let sole = model
            .frame_id(support_frame)
            .ok_or_else(|| setup(format!("{origin}: contact frame `{support_frame}` is not a frame of the model")))?;
        let mut data = exo_model::Data::<f64>::new(model);
        exo_model::forward_kinematics(model, &mut data, &r.q);
        let x = exo_model::frame_placement(model, &data, sole);
        let p = x.act_point(&exo_model::spatial::Vec3(point)).0;
        let yaw = x.rot.0[1][0].atan2(x.rot.0[0][0]);
        estimator
            .set_anchor_at(support, point, Footprint { position: [p[0], p[1], 0.0], yaw })
            .map_err(|e| setup(format!("estimator: {e}")))?;
    }
    let actuated: Vec<usize> = model.actuated().map(|j| j.idx).collect();
    let mut log = if settings.log.is_some() || settings.live.is_some() {
        let robot = RobotScene {
            model: model.clone(),
            soles: feet
                .iter()
                .map(|f| SceneSole { frame: f.frame.clone(), length: f.length, width: f.width })
                .collect(),
        };
        let log = RunLog::open(
            &RunLogSinks { file: settings.log.clone(), live: settings.live.clone() },
            &RunLogConfig {
                joint_names: model.actuated_names(),
                foot_names: feet.iter().map(|f| f.name.clone()).collect(),
                sot_levels: vec!["feet".into(), "com".into(), "back".into(), "posture".into()],
                metadata: std::iter::once(("artifact".to_owned(), origin.to_owned()))
                    .chain(gains_metadata.iter().cloned())
                    .collect(),
                robot: Some((robot, art.model_urdf.clone())),
            },
        )
        .map_err(|e| setup(e.to_string()))?;
        if let Some(port) = log.live_port() {
            eprintln!(
                "live: Foxglove WebSocket server on ws://{}:{port}",
                settings.live.as_ref().map_or("", |l| l.0.as_str())
            );
        }
        // A live run with pacing waits for its first client, so that the walk is seen whole.
        if settings.live.is_some() && settings.realtime {
            log.wait_for_client(settings.interrupt.as_deref());
        }
        Some(log)
    } else {
        None
    };
    // The video: MuJoCo's renderer on the plant's configuration, a frame every 1/fps s.
    let video_settings = crate::video::VideoSettings::default();
    let mut video = None;
    if settings.video.is_some() || settings.gif.is_some() {
        let renderer = crate::video::Renderer::new(model, &plant_settings, &video_settings)
            .map_err(|e| setup(format!("video: {e}")))?;
        let mut encoders = Vec::new();
        for (path, format) in
            [(&settings.video, crate::video::VideoFormat::Mp4), (&settings.gif, crate::video::VideoFormat::Gif)]
        {
            if let Some(p) = path {
                encoders
                    .push(crate::video::Encoder::create(p, format, &video_settings).map_err(|e| setup(e.to_string()))?);
            }
        }
        video = Some((renderer, encoders));
    }
    let frame_period = 1.0 / f64::from(video_settings.fps);
    let mut next_frame = 0.0;
    // The swing foot's path along the segment being walked, for the log's 3D view.
    let mut swing_path: Vec<[f64; 3]> = Vec::new();
    let mut swing_path_segment: Option<usize> = None;
    let mut path_reference = pb.reference();
    let z0 = r.q[2];
    let x0 = plant.q()[0];
    let ticks = (pb.duration() / dt).round() as usize;
    let mut times = if settings.keep_tick_times { Vec::with_capacity(ticks) } else { Vec::new() };
    let mut histogram = TickHistogram::new();
    let mut last_tick_us;
    let mut s = PlaySummary {
        fell: false,
        fell_at_s: None,
        duration_s: 0.0,
        steps: 0,
        distance_m: 0.0,
        max_com_error_m: 0.0,
        max_joint_error_rad: JointGroupErrors::default(),
        diverged_at_s: None,
        max_cop_excursion_m: 0.0,
        max_heading_drift_rad: 0.0,
        max_footprint_drift_m: 0.0,
        max_estimate_heading_error_rad: 0.0,
        tick_us: TickStats::default(),
        stopped: None,
        sot_fallbacks: 0,
        relaxed_bounds: 0,
        controller: settings.kind.name(),
        patient: settings.patient.describe(),
        torque_clamped_ticks: 0,
        torque_non_finite_ticks: 0,
        faults: Vec::new(),
        faults_not_listed: 0,
        safe_stop: None,
        per_step: Vec::new(),
        double_support: match (&settings.kind, &settings.double_support) {
            (ControllerKind::Passive, _) | (_, DoubleSupport::StackOfTasks) => "sot",
            (_, DoubleSupport::VirtualGuides { saturation: true, .. }) => "vg",
            (_, DoubleSupport::VirtualGuides { saturation: false, .. }) => "vg_unsaturated",
        },
        op_cop: (settings.kind == ControllerKind::Op).then_some(if settings.full_body_cop {
            "full_body"
        } else {
            "lip"
        }),
        op_unplanned_steps: None,
        op_lip_cop_steps: None,
        per_double_support: Vec::new(),
        tick_times_us: Vec::new(),
    };
    let soles = feet
        .iter()
        .map(|f| model.frame_id(&f.frame).ok_or_else(|| setup(format!("no sole frame `{}`", f.frame))))
        .collect::<Result<Vec<_>, _>>()?;
    let mut monitor = FaultMonitor::new(
        model,
        feet.len(),
        dt,
        plant.total_mass() * exo_model::model::STANDARD_GRAVITY,
        FaultMonitorSettings::default(),
    )
    .with_leg_odometry(
        model,
        model
            .frame_id(&plant_settings.imu_frame)
            .ok_or_else(|| setup(format!("no IMU frame `{}`", plant_settings.imu_frame)))?,
        &soles,
    );
    let mut reference_load = vec![0.0; feet.len()];
    let mut hold = pb.reference();
    let mut safe_stop: Option<SafeStop> = None;
    let mut stop_segment = 0;
    let no_patient = vec![0.0; actuated.len()];
    let polygons: Vec<Vec<[f64; 2]>> = (0..pb.segments().len()).map(|k| pb.support_polygon(k)).collect();
    let mut q_joints = vec![0.0; actuated.len()];
    let mut v_joints = vec![0.0; actuated.len()];
    let mut series = BalanceSeries::default();
    // Per split step, for the view of thesis Fig. 3.19 (with --plots).
    let mut step_series: Vec<StepSeries> = Vec::new();
    let threshold = estimator.settings().contact_threshold;
    // The local frame of thesis §2.1.1 for the passive controller: at every new support contact
    // of the estimator (a touch-down; a foot rolling onto its toe or off its heel, §2.2.3) the
    // plan is moved on the ground so that its footprint of that contact lies on the estimated
    // one, and the controller tracks the plan relative to the support foot. Each step is then
    // planned from where the previous one landed (as the estimator has it), as the artifact's
    // steps are: a heading or lateral error left by a step is carried on, not fought against
    // (with the absolute plan the feet tasks pulled the stance foot towards its planned pose,
    // the support foot's yaw estimate parted from the truth and the flat-foot walk fell at
    // 180 s: docs/passive-controller.md, "Long walks"). The run is judged against the same plan
    // re-anchored on the simulator's true footprint. The rehabilitation controller samples the
    // plan itself: not re-anchored.
    let re_anchor = matches!(ctl, Controller::Passive(_));
    let mut local = LocalFrame::IDENTITY; // plan → the estimator's world, which the controller sees
    let mut to_judged = LocalFrame::IDENTITY; // the controller's reference → the simulator's world
    let mut judged = LocalFrame::IDENTITY; // plan → the simulator's world
    let mut anchored: Option<(usize, [f64; 3])> = None;
    let mut frame_data = exo_model::Data::<f64>::new(model);
    let mut judged_polygon: Vec<[f64; 2]> = Vec::with_capacity(polygons.iter().map(Vec::len).max().unwrap_or(0));
    let wall = Instant::now();
    let mut next_progress = 0.0;
    for i in 0..ticks {
        let t = i as f64 * dt;
        if let Some(flag) = &settings.interrupt
            && flag.load(std::sync::atomic::Ordering::Relaxed)
        {
            s.stopped = Some(format!("interrupted at t = {t:.3} s"));
            break;
        }
        if let Some(tty) = settings.progress
            && t >= next_progress
        {
            let total = ticks as f64 * dt;
            let rate = t / wall.elapsed().as_secs_f64().max(1e-9);
            if tty {
                eprint!("\r  walked {t:8.1} s of {total:.1} s ({:3.0} %, {rate:5.2}× real time)", 100.0 * t / total);
                next_progress = t + 1.0;
            } else {
                eprintln!("walked {t:.1} s of {total:.1} s ({:.0} %, {rate:.2}× real time)", 100.0 * t / total);
                next_progress = t + (0.1 * total).max(1.0);
            }
        }
        // The passive controller plays the walk at the real time; the split-leg controller keeps
        // its own clock (the nominal time its schedule reached), and `r` is its last reference.
        let mut sampled = false;
        if safe_stop.as_ref().is_some_and(|x| x.holding_from_s.is_some()) {
            r.copy_from(&hold);
        } else if matches!(ctl, Controller::Passive(_)) {
            pb.sample_into(t, &mut r);
            sampled = true;
        }
        // The support foot of §2.1.1 (the estimator's still contact) is the reference's first
        // contact, unless its force sensors say it is unloaded while another contact of the
        // reference is loaded (a trailing toe leaving before the plan): then that one. Its
        // contact point is the sole origin when flat, the edge centre when it rolls on its
        // heel or toe (§2.2.3). (`feet` is in contact-frame order: a contact's frame index is
        // its foot index.) Taking the most loaded contact instead (the leading heel in the
        // second half of CD) was measured worse on the foot-rolling gait (CoM error 13 cm
        // instead of 2 cm).
        // The fault monitor between the sensors and the estimator (docs/faults.md): what the
        // estimator and the controller see is finite and in range.
        let start = Instant::now();
        reference_load.fill(0.0);
        for &k in &r.contacts {
            reference_load[k] = 1.0 / r.contacts.len() as f64;
        }
        let flags = monitor.check(plant.sensors(), t, &reference_load, r.contacts[0], &r.q);
        let sensors = monitor.cleaned();
        let load = |k: usize| sensors.foot_forces[k].iter().sum::<f64>();
        let loaded = |k: usize| load(k) >= threshold;
        let mut c = 0;
        if !loaded(r.contacts[0])
            && let Some(k) = (1..r.contacts.len()).find(|&k| loaded(r.contacts[k]))
        {
            c = k;
        }
        let support = r.contacts[c];
        let point = r.contact_kinds[c].point(feet[support].length);
        let est = match estimator.update_at(sensors, support, point) {
            Ok(e) => e,
            Err(e) => {
                s.stopped = Some(format!("t = {t:.3} s: estimator: {e}"));
                break;
            }
        };
        // The local frame: re-anchored on a new support contact, then the plan moved into it.
        if re_anchor && sampled {
            if anchored != Some((support, point)) {
                let planned = contact_footprint(model, &mut frame_data, &r.q, soles[support], point);
                let estimated = [est.anchor.position[0], est.anchor.position[1], est.anchor.yaw];
                let truth = contact_footprint(model, &mut frame_data, plant.q(), soles[support], point);
                if let (Some(l), Some(j)) =
                    (LocalFrame::between(planned, estimated), LocalFrame::between(planned, truth))
                {
                    local = l;
                    judged = j;
                    to_judged = j.after(&l.inverse());
                    s.max_heading_drift_rad = s.max_heading_drift_rad.max(j.yaw.abs());
                    let drift = ((truth[0] - planned[0]).powi(2) + (truth[1] - planned[1]).powi(2)).sqrt();
                    s.max_footprint_drift_m = s.max_footprint_drift_m.max(drift);
                    let estimate_error = j.yaw - l.yaw;
                    let estimate_error =
                        estimate_error - std::f64::consts::TAU * (estimate_error / std::f64::consts::TAU).round();
                    s.max_estimate_heading_error_rad = s.max_estimate_heading_error_rad.max(estimate_error.abs());
                }
                anchored = Some((support, point));
            }
            r.move_by(&local);
        }
        // Without trustworthy foot force sensors the measured CoP is the reference's: the DCM
        // and admittance feedback (2.18)–(2.19) then act on the DCM error alone.
        let cop = if flags.cop_unreliable() { r.cop } else { est.cop.map_or(r.cop, |c| [c[0], c[1]]) };
        let measured_state = Measured { q: &est.q, v: &est.v, cop };
        // The safe stop: triggered once, held from the next double support on.
        if safe_stop.is_none()
            && let Some(reason) = flags.stop
        {
            safe_stop = Some(SafeStop { reason, triggered_at_s: t, holding_from_s: None });
            stop_segment = r.segment;
        }
        // Held from the next double support, or from the next segment boundary (a touch-down:
        // both feet are on the ground there, which is the only double support of a gait whose
        // supports are single but for an instant, such as the flat-foot one).
        let split_now = matches!(&ctl, Controller::Split(c) if c.in_single_support());
        if let Some(st) = safe_stop.as_mut()
            && st.holding_from_s.is_none()
            && ((r.contacts.len() >= 2 && !split_now) || r.segment != stop_segment)
        {
            hold.copy_from(&r);
            for k in 0..feet.len() {
                if !hold.contacts.contains(&k) {
                    hold.contacts.push(k);
                    hold.contact_kinds.push(exo_model::artifact::ContactKind::Flat);
                }
            }
            hold.v.fill(0.0);
            hold.a.fill(0.0);
            hold.com_vel = [0.0; 3];
            hold.com_acc = [0.0; 3];
            hold.dcm = [hold.com[0], hold.com[1]];
            hold.cop = [hold.com[0], hold.com[1]];
            st.holding_from_s = Some(t);
        }
        let holding = safe_stop.as_ref().is_some_and(|x| x.holding_from_s.is_some());
        let ticked = match (&mut ctl, holding) {
            (Controller::Passive(c), true) => c.tick(&hold, &measured_state).map(|_| ()).map_err(|e| e.to_string()),
            (Controller::Split(c), true) => {
                c.passive_mut().tick(&hold, &measured_state).map(|_| ()).map_err(|e| e.to_string())
            }
            (Controller::Passive(c), false) => c.tick(&r, &measured_state).map(|_| ()).map_err(|e| e.to_string()),
            (Controller::Split(c), false) => c.tick(&pb, t, &measured_state).map(|_| ()).map_err(|e| e.to_string()),
        };
        if let Err(e) = ticked {
            s.stopped = Some(format!("t = {t:.3} s: controller: {e}"));
            break;
        }
        if holding {
            r.copy_from(&hold);
        }
        let (out, schedule) = match &ctl {
            Controller::Passive(c) => (c.output(), None),
            Controller::Split(c) if holding => (c.passive().output(), None),
            Controller::Split(c) => {
                r.copy_from(c.reference());
                (c.passive().output(), Some(*c.state()))
            }
        };
        last_tick_us = start.elapsed().as_secs_f64() * 1e6;
        histogram.record(last_tick_us);
        if settings.keep_tick_times {
            times.push(last_tick_us);
        }
        s.sot_fallbacks = out.fallbacks;
        s.torque_clamped_ticks = out.torque_clamped_ticks;
        s.torque_non_finite_ticks = out.torque_non_finite_ticks;
        let fault_record = FaultRecord {
            stale: flags.stale,
            imu: flags.imu,
            encoders: flags.encoders,
            feet: flags.feet,
            torque_clamped: out.torque_clamped as u32,
            torque_non_finite: out.torque_non_finite as u32,
        };
        s.relaxed_bounds = out.relaxed_bounds_total;
        let tau = out.tau.clone();
        // Judge on the ground truth.
        let c = plant.com();
        let judged_com = to_judged.point([r.com[0], r.com[1]]);
        let com_error = ((c[0] - judged_com[0]).powi(2) + (c[1] - judged_com[1]).powi(2)).sqrt();
        s.max_com_error_m = s.max_com_error_m.max(com_error);
        {
            let q = plant.q();
            let worst = |g: &[usize], e: &mut f64| {
                for &j in g {
                    *e = e.max((q[j] - r.q[j]).abs());
                }
            };
            let e = &mut s.max_joint_error_rad;
            worst(&groups.legs, &mut e.legs);
            worst(&groups.torso, &mut e.torso);
            worst(&groups.arms, &mut e.arms);
        }
        if com_error > DIVERGENCE_M && s.diverged_at_s.is_none() {
            s.diverged_at_s = Some(t);
        }
        judged_polygon.clear();
        judged_polygon.extend(polygons[r.segment].iter().map(|&p| judged.point(p)));
        let excursion = plant.ground_truth_cop(1.0).map_or(0.0, |p| outside(&judged_polygon, p));
        s.max_cop_excursion_m = s.max_cop_excursion_m.max(excursion);
        let split_step = schedule.filter(|st: &ScheduleState| st.split).map(|st| st.step);
        if let (Some(k), Some(_)) = (split_step, &settings.plots) {
            if step_series.last().is_none_or(|x| x.step != k) {
                let poly = &polygons[r.segment];
                let lo = poly.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
                let hi = poly.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
                let m = exo_run_cop_margin(pb.artifact());
                step_series.push(StepSeries {
                    step: k,
                    polygon_y: (lo, hi),
                    cop_box_y: (lo + m[1], hi - m[1]),
                    ..StepSeries::default()
                });
                // Bounded memory: only the series the plot may pick are kept (steps 0 and 1, the
                // worst finished step so far, the current one).
                if let Controller::Split(c) = &ctl {
                    let worst = c
                        .steps()
                        .iter()
                        .filter(|x| x.step != k && x.reference_cop_box_excursion_m > 0.0)
                        .max_by(|a, b| a.reference_cop_box_excursion_m.total_cmp(&b.reference_cop_box_excursion_m))
                        .map(|x| x.step);
                    step_series.retain(|x| x.step <= 1 || x.step == k || Some(x.step) == worst);
                }
            }
            let st = step_series.last_mut().expect("just pushed");
            st.time.push(t);
            st.reference_cop_y.push(r.cop[1]);
            st.reference_com_y.push(r.com[1]);
            st.measured_com_y.push(c[1]);
        }
        let reference =
            BalanceRecord { com: r.com, com_velocity: r.com_vel, dcm: r.dcm, cop: [r.cop[0], r.cop[1], 0.0] };
        let measured = BalanceRecord {
            com: est.com,
            com_velocity: est.com_velocity,
            dcm: est.dcm,
            cop: est.cop.unwrap_or([f64::NAN; 3]),
        };
        if settings.plots.is_some() {
            series.push(t, &reference, &measured);
        }
        if let Some(log) = log.as_mut() {
            for (k, &j) in actuated.iter().enumerate() {
                q_joints[k] = est.q[j];
                v_joints[k] = est.v[j];
            }
            // The swing foot's path over this single-support segment: its sole along the
            // reference (the Virtual Guide path P(σ) under the split-leg controller, thesis §3.1).
            if r.contacts.len() == 1 && swing_path_segment != Some(r.segment) {
                swing_path_segment = Some(r.segment);
                swing_path.clear();
                if let Some(swing) = (0..soles.len()).find(|k| !r.contacts.contains(k)) {
                    let duration = pb.segments()[r.segment].duration;
                    for n in 0..=SWING_PATH_POINTS {
                        pb.sample_segment_into(
                            r.segment,
                            duration * n as f64 / SWING_PATH_POINTS as f64,
                            &mut path_reference,
                        );
                        exo_model::forward_kinematics(model, &mut frame_data, &path_reference.q);
                        let p = exo_model::frame_placement(model, &frame_data, soles[swing]).trans.0;
                        let [x, y] = judged.point([p[0], p[1]]);
                        swing_path.push([x, y, p[2]]);
                    }
                }
            } else if r.contacts.len() != 1 {
                swing_path.clear();
                swing_path_segment = None;
            }
            let forces = plant.foot_contact_forces();
            let foot_records: Vec<FootContactRecord> = est
                .feet
                .iter()
                .zip(&forces)
                .map(|(f, force)| FootContactRecord {
                    in_contact: f.loaded,
                    force: *force,
                    cop: f.cop.unwrap_or([f64::NAN; 3]),
                })
                .collect();
            let record = TickRecord {
                time_ns: (t * 1e9).round() as u64,
                reference,
                measured,
                q: &q_joints,
                v: &v_joints,
                joint_targets: &out.q_target,
                velocity_targets: &out.v_target,
                tau: &out.tau,
                contacts: &foot_records,
                task_errors: &out.task_errors,
                sot_status: SotStatusRecord { fallback: out.fallback as u8, relaxed_bounds: out.relaxed_bounds as u32 },
                estimator: EstimatorRecord {
                    base_position: [est.q[0], est.q[1], est.q[2]],
                    base_rpy: [est.q[3], est.q[4], est.q[5]],
                    base_linear_velocity: [est.v[0], est.v[1], est.v[2]],
                    base_angular_velocity: est.base_angular_velocity,
                    support_foot: support,
                    omega: est.omega,
                },
                tick_duration_us: last_tick_us,
                faults: fault_record,
                configuration: plant.q(),
                support_polygon: &judged_polygon,
                swing_path: &swing_path,
                virtual_guides: schedule.filter(|st| st.split).map_or(VirtualGuidesRecord::default(), |st| {
                    VirtualGuidesRecord {
                        split: true,
                        step: st.step as u32,
                        sigma: st.sigma,
                        sigma_dot: st.sigma_dot,
                        sigma_dot_patient: st.sigma_dot_patient,
                        length: st.length,
                        t_r: st.t_r,
                        rate: st.rate,
                        pulls_on_ground: st.pulls_on_ground,
                    }
                }),
            };
            if let Err(e) = log.tick(&record) {
                s.stopped = Some(e.to_string());
                break;
            }
        }
        if let Some((renderer, encoders)) = video.as_mut()
            && t + 1e-9 >= next_frame
        {
            next_frame += frame_period;
            let qpos = plant.mujoco_qpos();
            let c = plant.com();
            let judged_com = to_judged.point([r.com[0], r.com[1]]);
            let cop = plant.ground_truth_cop(1.0).unwrap_or([f64::NAN; 2]);
            let disc = |p: [f64; 2], radius: f64, rgba: [f32; 4]| crate::video::Marker {
                position: [p[0], p[1], 0.0],
                radius,
                flat: true,
                rgba,
            };
            let markers = [
                disc([c[0], c[1]], 0.05, [1.0, 0.5, 0.1, 1.0]),
                disc(judged_com, 0.035, [0.2, 0.5, 1.0, 1.0]),
                disc(cop, 0.03, [0.9, 0.1, 0.1, 1.0]),
            ];
            match renderer.render(qpos, &markers) {
                Ok(frame) => {
                    for e in encoders.iter_mut() {
                        if let Err(err) = e.frame(frame) {
                            s.stopped = Some(format!("t = {t:.3} s: video: {err}"));
                        }
                    }
                }
                Err(err) => s.stopped = Some(format!("t = {t:.3} s: video: {err}")),
            }
            if s.stopped.is_some() {
                break;
            }
        }
        if let (Some(k), Controller::Split(c)) = (split_step, &mut ctl)
            && let Some(rec) = c.steps_mut().iter_mut().rev().find(|x| x.step == k)
        {
            rec.cop_excursion_m = rec.cop_excursion_m.max(excursion);
        }
        // The simulated patient stops with the safe stop (its efforts follow the schedule).
        if let Controller::Split(c) = &ctl
            && let Err(e) = plant.set_patient_torques(if holding { &no_patient } else { c.patient_torques() })
        {
            s.stopped = Some(format!("t = {t:.3} s: plant: {e}"));
            break;
        }
        if let Err(e) = plant.step(&tau) {
            s.stopped = Some(format!("t = {t:.3} s: plant: {e}"));
            break;
        }
        s.duration_s = t + dt;
        if settings.realtime {
            let ahead = t + dt - wall.elapsed().as_secs_f64();
            if ahead > 0.0 {
                std::thread::sleep(std::time::Duration::from_secs_f64(ahead));
            }
        }
        if plant.q()[2] < 0.5 * z0 || plant.non_foot_ground_contact() {
            s.fell = true;
            s.fell_at_s = Some(t + dt);
            if let Controller::Split(c) = &mut ctl {
                if c.in_guided_double_support() {
                    if let Some(rec) = c.double_supports_mut().last_mut() {
                        rec.fell = true;
                    }
                } else if let Some(rec) = c.steps_mut().last_mut()
                    && !rec.completed
                {
                    rec.fell = true;
                }
            }
            break;
        }
    }
    if let Controller::Split(c) = &ctl {
        s.per_step = c.steps().to_vec();
        s.per_double_support = c.double_supports().to_vec();
        if settings.kind == ControllerKind::Op {
            s.op_unplanned_steps = Some(s.per_step.iter().filter(|r| !r.op_planned).count());
            s.op_lip_cop_steps = Some(s.per_step.iter().filter(|r| r.op_lip_cop).count());
        }
    }
    // Steps: single-support segments ended before the run did (for the split-leg controller,
    // the steps its schedule completed).
    s.safe_stop = safe_stop;
    s.steps = if let Controller::Split(c) = &ctl {
        c.steps().iter().filter(|x| x.completed).count()
    } else {
        pb.segments()
            .iter()
            .filter(|g| {
                let end = s.safe_stop.as_ref().and_then(|x| x.holding_from_s).unwrap_or(s.duration_s);
                art.domains[g.domain].contacts.len() == 1 && g.start + g.duration <= end + 1e-9
            })
            .count()
    };
    if settings.progress == Some(true) {
        eprintln!();
    }
    let joint_names: Vec<&str> = model.actuated().map(|j| j.name.as_str()).collect();
    s.faults = monitor
        .events()
        .iter()
        .map(|e| FaultSummary {
            signal: match e.signal {
                Signal::Readings => "readings".into(),
                Signal::Imu => "imu".into(),
                Signal::Encoder(k) => format!("encoder {}", joint_names.get(k).unwrap_or(&"?")),
                Signal::FootForces(k) => format!("force sensors {}", feet.get(k).map_or("?", |f| f.name.as_str())),
            },
            kind: e.kind,
            detected_at_s: e.start_s,
            recovered_at_s: e.end_s,
            ticks: e.ticks,
            reaction: e.reaction(),
        })
        .collect();
    s.faults_not_listed = monitor.dropped_events();
    s.distance_m = plant.q()[0] - x0;
    s.tick_us = histogram.stats();
    s.tick_times_us = times;
    if let Some(log) = log {
        log.finish().map_err(|e| setup(e.to_string()))?;
    }
    if let Some((renderer, encoders)) = video {
        drop(renderer);
        for e in encoders {
            e.finish().map_err(|e| setup(format!("video: {e}")))?;
        }
    }
    if let Some(dir) = &settings.plots {
        write_balance_plots(&series, dir).map_err(|e| setup(format!("{}: {e}", dir.display())))?;
        // The step whose reference CoP leaves its sole the most (the first step if none does).
        if let Controller::Split(c) = &ctl {
            let worst = c
                .steps()
                .iter()
                .max_by(|a, b| a.reference_cop_box_excursion_m.total_cmp(&b.reference_cop_box_excursion_m))
                .filter(|x| x.reference_cop_box_excursion_m > 0.0)
                .map_or(1.min(step_series.len().saturating_sub(1)), |x| x.step);
            if let Some(st) = step_series.iter().find(|x| x.step == worst).or(step_series.first()) {
                write_step_plot(st, dir).map_err(|e| setup(format!("{}: {e}", dir.display())))?;
            }
        }
    }
    Ok(s)
}

/// Reads `path` and checks it was solved for `model_urdf` (when given).
pub fn read_artifact(path: &Path, model_urdf: Option<&str>) -> Result<Artifact, PlayError> {
    let art = match model_urdf {
        Some(text) => Artifact::read_for_model(path, text.as_bytes()),
        None => Artifact::read(path),
    };
    art.map_err(|e| PlayError::Setup(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::outside;

    #[test]
    fn distance_outside_polygons_segments_and_points() {
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert_eq!(outside(&square, [0.5, 0.5]), 0.0);
        assert!((outside(&square, [1.5, 0.5]) - 0.5).abs() < 1e-15);
        assert!((outside(&square, [2.0, 2.0]) - 2f64.sqrt()).abs() < 1e-15);
        // A foot on one edge: the support polygon is the edge segment (thesis §2.2.3).
        let edge = [[0.15, -0.075], [0.15, 0.075]];
        assert!(outside(&edge, [0.15, 0.0]) < 1e-15);
        assert!((outside(&edge, [0.25, 0.0]) - 0.1).abs() < 1e-15);
        assert!((outside(&edge, [0.15, 0.175]) - 0.1).abs() < 1e-12);
        assert!((outside(&[[1.0, 1.0]], [1.0, 2.0]) - 1.0).abs() < 1e-15);
        assert_eq!(outside(&[], [5.0, 5.0]), 0.0);
    }
}
