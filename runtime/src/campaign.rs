//! `exo-run campaign`: thesis §3.3.2 and §4.2.3 as campaigns of simulated patients. A campaign
//! file (TOML, docs/campaigns.md) names an artifact, the controllers and the grids of the
//! velocity profiles of (3.42) / Fig. 3.15 (η̄, Δτ, t_η); every profile that fits the walk's steps
//! (σ < L_max, Fig. 4.7 footnote) is walked for 10 s by each controller, and its time-rescaled
//! trajectory q^TR (3.33) is checked against the unilateral contact force by inverse dynamics
//! (Fig. 3.17). Profiles that do not fit are listed as infeasible cells, not run.
//!
//! The runs are independent and deterministic: a run's result depends on the campaign and its
//! index only, whatever the number of workers or the sharding. Results are appended to
//! `DIR/runs.jsonl` one line per run as they finish (one `write` of the whole line, flushed), so
//! that a killed campaign loses at most its runs in flight and `--resume` skips what is done; a
//! completed directory holds them sorted by run index. [`report`] draws Figs 3.16/4.7 and 3.17
//! and the falls against t_η from the directory alone.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use exo_model::Model;
use exo_model::artifact::Artifact;
use serde::{Deserialize, Serialize};

use crate::plant::PlantPerturbations;
use crate::play::{ControllerKind, PlaySettings, play};
use crate::playback::Playback;
use crate::rehabilitation_controller::{patient_fits, sole_excursions};
use crate::simulated_patient::{SimulatedPatient, VelocityProfile};
use crate::time_rescaling::TimeRescaling;

/// The most values of one grid axis.
pub const MAX_AXIS_VALUES: usize = 1000;
/// The most runs of one campaign.
pub const MAX_RUNS: usize = 1_000_000;
/// Sampling period of the q^TR check (Fig. 3.17) [s].
pub const INVERSE_DYNAMICS_DT: f64 = 2e-3;
/// How far p^TR may leave the sole before q^TR counts as violating the contact (the artifact's
/// own CoP meets its bounds to the solver's tolerance) [m].
pub const COP_TOLERANCE_M: f64 = 1e-4;

/// Why a campaign could not be set up, run, merged or reported.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error("{0}")]
    Setup(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
}

fn file_error(path: &Path, message: impl std::fmt::Display) -> CampaignError {
    CampaignError::File { path: path.display().to_string(), message: message.to_string() }
}

/// A grid axis: a list of values, or a range by step or by count.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Axis {
    Values(Vec<f64>),
    Step { from: f64, to: f64, step: f64 },
    Count { from: f64, to: f64, count: usize },
}

impl Axis {
    /// The axis' values, in order, rounded to 1e-9 (a range's steps do not accumulate
    /// round-off); `name` names it in errors.
    pub fn values(&self, name: &str) -> Result<Vec<f64>, String> {
        let round = |v: f64| (v * 1e9).round() / 1e9;
        let values: Vec<f64> = match *self {
            Axis::Values(ref v) => v.clone(),
            Axis::Step { from, to, step } => {
                if !(from.is_finite() && to.is_finite() && step.is_finite() && step > 0.0 && to >= from) {
                    return Err(format!("{name}: a range needs finite from ≤ to and step > 0"));
                }
                let n = ((to - from) / step + 1e-9).floor();
                if n >= MAX_AXIS_VALUES as f64 {
                    return Err(format!("{name}: more than {MAX_AXIS_VALUES} values"));
                }
                (0..=n as usize).map(|k| round(from + k as f64 * step)).collect()
            }
            Axis::Count { from, to, count } => {
                if !(from.is_finite() && to.is_finite() && to >= from) || count == 0 || count > MAX_AXIS_VALUES {
                    return Err(format!("{name}: a range needs finite from ≤ to and 1 to {MAX_AXIS_VALUES} values"));
                }
                if count == 1 {
                    vec![round(from)]
                } else {
                    (0..count).map(|k| round(from + (to - from) * k as f64 / (count - 1) as f64)).collect()
                }
            }
        };
        if values.is_empty() || values.len() > MAX_AXIS_VALUES {
            return Err(format!("{name}: 1 to {MAX_AXIS_VALUES} values"));
        }
        if let Some(v) = values.iter().find(|v| !v.is_finite()) {
            return Err(format!("{name}: value {v} is not finite"));
        }
        if values.windows(2).any(|w| w[1] <= w[0]) {
            return Err(format!("{name}: values must increase"));
        }
        Ok(values)
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileFile {
    eta_bar: Axis,
    delta_tau: Axis,
    t_eta: Axis,
    #[serde(default = "default_smoothing")]
    smoothing: f64,
    #[serde(default)]
    steps: Option<Vec<usize>>,
}

fn default_smoothing() -> f64 {
    0.05
}
fn default_duration() -> f64 {
    10.0
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CampaignFile {
    name: String,
    artifact: PathBuf,
    #[serde(default)]
    robot_model: Option<PathBuf>,
    #[serde(default)]
    robot: Option<PathBuf>,
    controllers: Vec<String>,
    #[serde(default = "default_duration")]
    duration: f64,
    #[serde(default)]
    seed: u64,
    profile: ProfileFile,
    #[serde(default)]
    perturbations: Option<toml::Table>,
}

/// A campaign, parsed and checked: what to run, not yet how.
#[derive(Clone, Debug)]
pub struct Campaign {
    pub name: String,
    /// Resolved against the campaign file's directory.
    pub artifact: PathBuf,
    pub robot_model: Option<PathBuf>,
    /// The robot description (`robot = FILE`, docs/your-robot.md); when absent, the artifact's
    /// own (a `[robot]` table of its problem), else derived.
    pub robot_description: Option<crate::robot_description::RobotDescription>,
    pub controllers: Vec<ControllerKind>,
    pub duration: f64,
    pub seed: u64,
    pub eta_bar: Vec<f64>,
    pub delta_tau: Vec<f64>,
    pub t_eta: Vec<f64>,
    pub smoothing: f64,
    /// The single-support steps the profile applies to (all when `None`).
    pub steps: Option<Vec<usize>>,
    pub perturbations: PlantPerturbations,
    /// The file's text (kept in the output directory: the campaign's identity).
    pub text: String,
}

/// A velocity profile of the grid (thesis Fig. 3.15's three parameters).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub eta_bar: f64,
    pub delta_tau: f64,
    pub t_eta: f64,
}

/// What a run does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Job {
    /// A closed-loop walk with the passive controller (once per campaign: it ignores the patient).
    Passive,
    /// A closed-loop walk with Time Rescaling (thesis chapter 3).
    Tr,
    /// A closed-loop walk with Optimal Planning (thesis chapter 4).
    Op,
    /// The time-rescaled trajectory q^TR (3.33) of the profile against the unilateral contact
    /// force, by inverse dynamics (Fig. 3.17; no simulation).
    QTr,
}

impl Job {
    pub fn name(self) -> &'static str {
        match self {
            Job::Passive => "passive",
            Job::Tr => "tr",
            Job::Op => "op",
            Job::QTr => "q_tr",
        }
    }
}

/// One run of the campaign's plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Run {
    pub index: usize,
    pub job: Job,
    /// `None` for the passive walk.
    pub cell: Option<Cell>,
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Walked the whole duration without falling (a q^TR: respects the unilateral force).
    Walked,
    Fell,
    /// Stopped early for another reason than a fall (a safe stop).
    Stopped,
    /// q^TR: the rescaled motion needs the ground to pull.
    PullsOnGround,
    /// q^TR: its CoP p^TR (3.34) leaves the support sole (more than [`COP_TOLERANCE_M`]).
    CopOutsideSole,
    /// The run failed to run (an error or a panic, `error` says which).
    Error,
}

/// One line of `runs.jsonl`: deterministic (no wall time), so that two directories of the
/// same campaign compare byte for byte.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    pub run: usize,
    pub job: Job,
    pub eta_bar: Option<f64>,
    pub delta_tau: Option<f64>,
    pub t_eta: Option<f64>,
    pub outcome: Outcome,
    pub fell_at_s: Option<f64>,
    pub diverged_at_s: Option<f64>,
    /// Single-support steps begun (walks).
    pub steps: Option<usize>,
    pub max_com_error_m: Option<f64>,
    /// q^TR: the least normal force on the ground along the rescaled steps [N], and the
    /// farthest its CoP p^TR leaves the support sole [m].
    pub min_normal_force_n: Option<f64>,
    pub cop_outside_sole_m: Option<f64>,
    /// Why a walk stopped early without a fall (a safe stop).
    pub stopped: Option<String>,
    pub error: Option<String>,
}

impl RunRow {
    fn of(run: &Run, outcome: Outcome) -> RunRow {
        RunRow {
            run: run.index,
            job: run.job,
            eta_bar: run.cell.map(|c| c.eta_bar),
            delta_tau: run.cell.map(|c| c.delta_tau),
            t_eta: run.cell.map(|c| c.t_eta),
            outcome,
            fell_at_s: None,
            diverged_at_s: None,
            steps: None,
            max_com_error_m: None,
            min_normal_force_n: None,
            cop_outside_sole_m: None,
            stopped: None,
            error: None,
        }
    }
}

/// The plan of a campaign: its runs, in order, and the cells left out.
#[derive(Clone, Debug)]
pub struct Plan {
    pub runs: Vec<Run>,
    pub feasible: Vec<Cell>,
    pub infeasible: Vec<Cell>,
}

/// `DIR/campaign.json`: the campaign's identity and plan, written when a directory starts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub name: String,
    /// The campaign file's text.
    pub campaign: String,
    /// FNV-1a 64 of the artifact's bytes, hex.
    pub artifact_fnv64: String,
    /// FNV-1a 64 of the robot description file's text the campaign names (`robot = FILE`), hex;
    /// none when it names none (the artifact's own, or derived, which the artifact fixes).
    #[serde(default)]
    pub robot_description_fnv64: Option<String>,
    pub controllers: Vec<Job>,
    pub eta_bar: Vec<f64>,
    pub delta_tau: Vec<f64>,
    pub t_eta: Vec<f64>,
    pub runs: usize,
    pub infeasible: Vec<Cell>,
    /// The shard this directory holds (`None`: the whole campaign).
    pub shard: Option<Shard>,
}

/// `--shard I/N`: the runs whose index is `I` modulo `N` (0 ≤ I < N).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Shard, String> {
        let bad = || format!("`{s}`: a shard is I/N with 0 ≤ I < N (e.g. 0/4)");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) =
            (i.trim().parse::<usize>().map_err(|_| bad())?, n.trim().parse::<usize>().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl Shard {
    pub fn holds(&self, run: usize) -> bool {
        run % self.count == self.index
    }
}

/// Per controller, in `summary.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControllerSummary {
    pub runs: usize,
    pub fell: usize,
    pub errors: usize,
    /// Walked the whole duration but strayed from the reference (`diverged_at_s`).
    pub diverged: usize,
    pub stopped: usize,
    /// `fell / runs`.
    pub fall_rate: f64,
}

/// `DIR/summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub name: String,
    pub controllers: BTreeMap<String, ControllerSummary>,
    /// Profiles of the grid that cannot reach L_max (Fig. 4.7 footnote): not run.
    pub infeasible_cells: usize,
    pub feasible_cells: usize,
    /// q^TR (Fig. 3.17): profiles checked and those respecting the unilateral force.
    pub q_tr_profiles: usize,
    pub q_tr_respecting: usize,
    pub q_tr_errors: usize,
    /// Runs of the plan (of the shard) and runs done.
    pub planned_runs: usize,
    pub done_runs: usize,
    pub complete: bool,
    /// Wall time of the invocation that wrote this summary, and its runs per second (the only
    /// fields that differ between two directories of the same campaign).
    pub wall_s: f64,
    pub runs_per_s: f64,
}

impl Campaign {
    /// Reads and checks a campaign file.
    pub fn load(path: &Path) -> Result<Campaign, CampaignError> {
        let text = std::fs::read_to_string(path).map_err(|e| file_error(path, format!("cannot read: {e}")))?;
        Campaign::from_toml_str(&text, path)
    }

    /// Parses `text`; relative paths are taken from `path`'s directory, which names the file in
    /// errors.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Campaign, CampaignError> {
        let bad = |m: String| file_error(path, m);
        let f: CampaignFile = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let resolve = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { dir.join(p) };
        if f.name.trim().is_empty() || f.name.len() > 200 {
            return Err(bad("name: 1 to 200 characters".into()));
        }
        let mut controllers = Vec::new();
        for c in &f.controllers {
            let kind = match c.as_str() {
                "passive" => ControllerKind::Passive,
                "tr" => ControllerKind::Tr,
                "op" => ControllerKind::Op,
                other => return Err(bad(format!("controllers: `{other}` is not passive, tr or op"))),
            };
            if controllers.contains(&kind) {
                return Err(bad(format!("controllers: `{c}` twice")));
            }
            controllers.push(kind);
        }
        if controllers.is_empty() {
            return Err(bad("controllers: at least one of passive, tr, op".into()));
        }
        if !(f.duration.is_finite() && f.duration > 0.0 && f.duration <= crate::play::MAX_DURATION_S) {
            return Err(bad(format!("duration: {} s is not in (0, {}]", f.duration, crate::play::MAX_DURATION_S)));
        }
        let eta_bar = f.profile.eta_bar.values("profile.eta_bar").map_err(bad)?;
        let delta_tau = f.profile.delta_tau.values("profile.delta_tau").map_err(bad)?;
        let t_eta = f.profile.t_eta.values("profile.t_eta").map_err(bad)?;
        if eta_bar.iter().any(|&v| v < 0.0) {
            return Err(bad("profile.eta_bar: values must be ≥ 0".into()));
        }
        if delta_tau.iter().chain(&t_eta).any(|&v| v < 0.0) {
            return Err(bad("profile.delta_tau, profile.t_eta: values must be ≥ 0".into()));
        }
        if !(f.profile.smoothing.is_finite() && f.profile.smoothing >= 0.0) {
            return Err(bad("profile.smoothing: must be finite and ≥ 0".into()));
        }
        let cells = eta_bar.len() * delta_tau.len() * t_eta.len();
        if cells.saturating_mul(controllers.len() + 1) > MAX_RUNS {
            return Err(bad(format!("more than {MAX_RUNS} runs")));
        }
        let perturbations = match &f.perturbations {
            None => PlantPerturbations::default(),
            Some(t) => {
                let text = toml::to_string(t).map_err(|e| bad(format!("perturbations: {e}")))?;
                PlantPerturbations::from_toml_str(&text, &format!("{} [perturbations]", path.display()))
                    .map_err(|e| bad(e.to_string()))?
            }
        };
        let campaign = Campaign {
            name: f.name,
            artifact: resolve(&f.artifact),
            robot_model: f.robot_model.as_deref().map(resolve),
            robot_description: match f.robot.as_deref().map(resolve) {
                Some(p) => Some(crate::robot_description::RobotDescription::load(&p).map_err(bad)?),
                None => None,
            },
            controllers,
            duration: f.duration,
            seed: f.seed,
            eta_bar,
            delta_tau,
            t_eta,
            smoothing: f.profile.smoothing,
            steps: f.profile.steps,
            perturbations,
            text: text.to_string(),
        };
        // Every profile must be a valid patient (η̄ ≥ 0, …): checked once here.
        campaign
            .patient(&Cell { eta_bar: campaign.eta_bar[0], delta_tau: campaign.delta_tau[0], t_eta: campaign.t_eta[0] })
            .validate()
            .map_err(|e| bad(format!("profile: {e}")))?;
        Ok(campaign)
    }

    /// The simulated patient of a cell.
    pub fn patient(&self, cell: &Cell) -> SimulatedPatient {
        SimulatedPatient::Velocity(VelocityProfile {
            eta_bar: cell.eta_bar,
            t_eta: cell.t_eta,
            delta_tau: cell.delta_tau,
            smoothing: self.smoothing,
            steps: self.steps.clone(),
        })
    }

    /// The cells in grid order (η̄, then Δτ, then t_η).
    pub fn cells(&self) -> Vec<Cell> {
        let mut out = Vec::with_capacity(self.eta_bar.len() * self.delta_tau.len() * self.t_eta.len());
        for &eta_bar in &self.eta_bar {
            for &delta_tau in &self.delta_tau {
                for &t_eta in &self.t_eta {
                    out.push(Cell { eta_bar, delta_tau, t_eta });
                }
            }
        }
        out
    }

    /// The jobs of the walks, in the file's order of controllers.
    pub fn walk_jobs(&self) -> Vec<Job> {
        self.controllers
            .iter()
            .map(|c| match c {
                ControllerKind::Passive => Job::Passive,
                ControllerKind::Tr => Job::Tr,
                ControllerKind::Op => Job::Op,
            })
            .collect()
    }

    /// The plan on the walk `pb` (the artifact played for the campaign's duration): the passive
    /// walk once, then per controller every feasible cell, then the q^TR checks of the feasible
    /// cells.
    pub fn plan(&self, pb: &Playback) -> Plan {
        let (mut feasible, mut infeasible) = (Vec::new(), Vec::new());
        for cell in self.cells() {
            if patient_fits(pb, &self.patient(&cell)).is_ok() {
                feasible.push(cell);
            } else {
                infeasible.push(cell);
            }
        }
        let mut runs = Vec::new();
        for job in self.walk_jobs() {
            if job == Job::Passive {
                runs.push(Run { index: runs.len(), job, cell: None });
                continue;
            }
            for &cell in &feasible {
                runs.push(Run { index: runs.len(), job, cell: Some(cell) });
            }
        }
        for &cell in &feasible {
            runs.push(Run { index: runs.len(), job: Job::QTr, cell: Some(cell) });
        }
        Plan { runs, feasible, infeasible }
    }
}

/// FNV-1a, 64 bits.
pub fn fnv64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

/// Everything a worker needs to run any run of the plan.
pub struct Runner<'a> {
    pub campaign: &'a Campaign,
    pub artifact: &'a Artifact,
    /// The artifact's model, with the frames its problem's feet define.
    pub model: &'a Model,
    /// The artifact's feet ([`crate::play::feet_of`]), in contact-frame order.
    pub feet: &'a [crate::plant::FootSpec],
    pub robot: Option<&'a Model>,
    /// The campaign's robot description, else the artifact's, else derived.
    pub robot_description: crate::robot_description::RobotDescription,
    /// The controller's gains from it.
    pub controller: crate::passive_controller::PassiveSettings,
    pub origin: &'a str,
}

impl Runner<'_> {
    /// Runs one run of the plan. Deterministic: the result depends on the campaign and the run
    /// only (a noise seed is derived from the campaign's seed and the run's index).
    pub fn run(&self, run: &Run) -> RunRow {
        match run.job {
            Job::QTr => self.q_tr(run),
            job => self.walk(run, job),
        }
    }

    fn walk(&self, run: &Run, job: Job) -> RunRow {
        let mut perturbations = self.campaign.perturbations.clone();
        // The noise of a run: the file's seed mixed with the campaign's and the run's index.
        perturbations.noise.seed ^=
            self.campaign.seed.wrapping_add((run.index as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let kind = match job {
            Job::Passive => ControllerKind::Passive,
            Job::Tr => ControllerKind::Tr,
            _ => ControllerKind::Op,
        };
        let settings = PlaySettings {
            duration: self.campaign.duration,
            kind,
            patient: run.cell.map_or(SimulatedPatient::Nominal, |c| self.campaign.patient(&c)),
            perturbations,
            robot: self.robot.cloned(),
            robot_description: self.robot_description.clone(),
            controller: self.controller.clone(),
            log: None,
            plots: None,
            progress: None,
            ..PlaySettings::default()
        };
        match play(self.artifact.clone(), self.origin, self.model, &settings) {
            Ok(s) => {
                let outcome = if s.fell {
                    Outcome::Fell
                } else if s.stopped.is_some() {
                    Outcome::Stopped
                } else {
                    Outcome::Walked
                };
                RunRow {
                    fell_at_s: s.fell_at_s,
                    diverged_at_s: s.diverged_at_s,
                    steps: Some(s.steps),
                    max_com_error_m: Some(s.max_com_error_m),
                    stopped: s.stopped,
                    ..RunRow::of(run, outcome)
                }
            }
            Err(e) => RunRow { error: Some(e.to_string()), ..RunRow::of(run, Outcome::Error) },
        }
    }

    /// Fig. 3.17: q^TR of the profile along every distinct single-support step of the walk,
    /// sampled every [`INVERSE_DYNAMICS_DT`] from lift-off to the step's rescaled end, against
    /// the unilateral contact (§2.2): the normal force of its inverse dynamics (3.34) ≥ 0 and its
    /// CoP p^TR within the support sole. (Friction is not checked.)
    fn q_tr(&self, run: &Run) -> RunRow {
        let Some(cell) = run.cell else {
            return RunRow { error: Some("a q^TR check needs a profile".into()), ..RunRow::of(run, Outcome::Error) };
        };
        let result = (|| -> Result<(f64, f64), String> {
            let pb =
                Playback::new(self.artifact.clone(), self.campaign.duration, self.origin).map_err(|e| e.to_string())?;
            let art = pb.artifact();
            let (model, feet) = (self.model, self.feet);
            let mut tr = TimeRescaling::new(model, &art.contact_frames)?;
            let frames = feet
                .iter()
                .map(|f| model.frame_id(&f.frame).ok_or_else(|| format!("no sole frame `{}`", f.frame)))
                .collect::<Result<Vec<_>, _>>()?;
            let mut data = exo_model::Data::<f64>::new(model);
            let mut outside = 0.0f64;
            let patient = self.campaign.patient(&cell);
            let mut reference = pb.reference();
            let mut seen: Vec<(usize, bool)> = Vec::new();
            let mut least = f64::INFINITY;
            let mut step = 0;
            for (k, seg) in pb.segments().iter().enumerate() {
                if art.domains[seg.domain].contacts.len() != 1 {
                    continue;
                }
                let this = step;
                step += 1;
                if !patient.applies_to(this) || seen.contains(&(seg.domain, seg.mirrored)) {
                    continue;
                }
                seen.push((seg.domain, seg.mirrored));
                let end = match patient.step_end(seg.duration) {
                    Some(Ok(t)) => t,
                    Some(Err(e)) => return Err(e),
                    None => seg.duration,
                };
                let n = (end / INVERSE_DYNAMICS_DT).ceil().min(1e6) as usize;
                for i in 0..=n {
                    let t = (i as f64 * INVERSE_DYNAMICS_DT).min(end);
                    let [eta, eta_dot, eta_ddot] = patient.phase(t).unwrap_or([t, 1.0, 0.0]);
                    let info = tr.segment_reference_into(
                        &pb,
                        k,
                        eta.clamp(0.0, seg.duration),
                        eta_dot,
                        eta_ddot,
                        &mut reference,
                    );
                    if info.normal_force.is_finite() {
                        least = least.min(info.normal_force);
                    }
                    if info.pulls_on_ground {
                        least = least.min(0.0);
                    } else if let Some(&c) = reference.contacts.first() {
                        let sole = [0.5 * feet[c].length, 0.5 * feet[c].width];
                        let [e, _] = sole_excursions(model, &mut data, &reference, frames[c], [sole, sole]);
                        outside = outside.max(e);
                    }
                }
            }
            Ok((least, outside))
        })();
        match result {
            Ok((least, outside)) => RunRow {
                min_normal_force_n: least.is_finite().then_some(least),
                cop_outside_sole_m: Some(outside),
                ..RunRow::of(
                    run,
                    if least < 0.0 {
                        Outcome::PullsOnGround
                    } else if outside > COP_TOLERANCE_M {
                        Outcome::CopOutsideSole
                    } else {
                        Outcome::Walked
                    },
                )
            },
            Err(e) => RunRow { error: Some(e), ..RunRow::of(run, Outcome::Error) },
        }
    }
}

/// How to run a campaign.
#[derive(Clone, Debug)]
pub struct RunSettings {
    /// Worker threads (at least 1).
    pub jobs: usize,
    pub shard: Option<Shard>,
    /// Continue a directory: skip the runs it holds.
    pub resume: bool,
}

impl Default for RunSettings {
    fn default() -> Self {
        RunSettings { jobs: std::thread::available_parallelism().map_or(1, |n| n.get()), shard: None, resume: false }
    }
}

/// Progress of a campaign, for a progress bar.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Runs done in this invocation, and to do in all (skipped ones excluded).
    pub done: usize,
    pub total: usize,
    pub elapsed_s: f64,
    pub fell: usize,
    pub errors: usize,
}

fn read_rows(path: &Path) -> Result<Vec<RunRow>, CampaignError> {
    read_rows_and_tail(path).map(|(rows, _)| rows)
}

/// The complete rows of `path`, and whether a partial last line (a run the campaign was killed
/// while writing) follows them.
fn read_rows_and_tail(path: &Path) -> Result<(Vec<RunRow>, bool), CampaignError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), false)),
        Err(e) => return Err(file_error(path, format!("cannot read: {e}"))),
    };
    let mut rows = Vec::new();
    for (i, line) in text.split_inclusive('\n').enumerate() {
        if !line.ends_with('\n') {
            return Ok((rows, true));
        }
        let row: RunRow =
            serde_json::from_str(line.trim_end()).map_err(|e| file_error(path, format!("line {}: {e}", i + 1)))?;
        rows.push(row);
    }
    Ok((rows, false))
}

/// Writes `text` to `path` atomically (`exo_model::artifact::write_atomic`: a temporary file in
/// the same directory, fsync, rename).
pub fn write_atomic(path: &Path, text: &[u8]) -> Result<(), CampaignError> {
    exo_model::artifact::write_atomic(path, text).map_err(|(step, e)| file_error(path, format!("cannot {step}: {e}")))
}

fn sorted_rows_text(rows: &[RunRow]) -> Result<String, CampaignError> {
    let mut out = String::new();
    for r in rows {
        out.push_str(&serde_json::to_string(r).map_err(|e| CampaignError::Setup(e.to_string()))?);
        out.push('\n');
    }
    Ok(out)
}

/// The summary of `rows` for the plan of `manifest`.
pub fn summarize(manifest: &Manifest, rows: &[RunRow], wall_s: f64, runs_this_time: usize) -> Summary {
    let mut controllers: BTreeMap<String, ControllerSummary> = BTreeMap::new();
    for j in &manifest.controllers {
        controllers.insert(j.name().to_string(), ControllerSummary::default());
    }
    let (mut q_tr_profiles, mut q_tr_respecting, mut q_tr_errors) = (0, 0, 0);
    for r in rows {
        if r.job == Job::QTr {
            q_tr_profiles += 1;
            q_tr_respecting += usize::from(r.outcome == Outcome::Walked);
            q_tr_errors += usize::from(r.outcome == Outcome::Error);
            continue;
        }
        let c = controllers.entry(r.job.name().to_string()).or_default();
        c.runs += 1;
        c.fell += usize::from(r.outcome == Outcome::Fell);
        c.errors += usize::from(r.outcome == Outcome::Error);
        c.stopped += usize::from(r.outcome == Outcome::Stopped);
        c.diverged += usize::from(r.outcome == Outcome::Walked && r.diverged_at_s.is_some());
    }
    for c in controllers.values_mut() {
        c.fall_rate = if c.runs > 0 { c.fell as f64 / c.runs as f64 } else { 0.0 };
    }
    let planned = match manifest.shard {
        Some(s) => (0..manifest.runs).filter(|&i| s.holds(i)).count(),
        None => manifest.runs,
    };
    let cells = manifest.eta_bar.len() * manifest.delta_tau.len() * manifest.t_eta.len();
    Summary {
        name: manifest.name.clone(),
        controllers,
        infeasible_cells: manifest.infeasible.len(),
        feasible_cells: cells - manifest.infeasible.len(),
        q_tr_profiles,
        q_tr_respecting,
        q_tr_errors,
        planned_runs: planned,
        done_runs: rows.len(),
        complete: rows.len() == planned,
        wall_s,
        runs_per_s: if wall_s > 0.0 { runs_this_time as f64 / wall_s } else { 0.0 },
    }
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), CampaignError> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| CampaignError::Setup(e.to_string()))?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

fn read_manifest(dir: &Path) -> Result<Manifest, CampaignError> {
    let path = dir.join("campaign.json");
    let text = std::fs::read_to_string(&path).map_err(|e| file_error(&path, format!("cannot read: {e}")))?;
    serde_json::from_str(&text).map_err(|e| file_error(&path, e))
}

/// Runs the plan's runs (of `settings.shard`) into `dir`, with `runner` for each run (the
/// plant's closed loop in `exo-run`; anything in tests). A run that panics is recorded as an
/// error with its message. `stop` ends the campaign after the runs in flight. Returns the
/// summary, also written to `DIR/summary.json`.
pub fn run_campaign(
    dir: &Path,
    manifest: &Manifest,
    plan: &[Run],
    settings: &RunSettings,
    runner: &(dyn Fn(&Run) -> RunRow + Sync),
    progress: &(dyn Fn(Progress) + Sync),
    stop: Option<&AtomicBool>,
) -> Result<Summary, CampaignError> {
    let start = Instant::now();
    if manifest.shard != settings.shard {
        return Err(CampaignError::Setup("run_campaign: the manifest's shard is not the settings' shard".into()));
    }
    std::fs::create_dir_all(dir).map_err(|e| file_error(dir, format!("cannot create: {e}")))?;
    let manifest_path = dir.join("campaign.json");
    let runs_path = dir.join("runs.jsonl");
    if manifest_path.exists() || runs_path.exists() {
        if !settings.resume {
            return Err(file_error(
                dir,
                "already holds a campaign: pass --resume to continue it, or another directory",
            ));
        }
        let old = read_manifest(dir)?;
        if old != *manifest {
            let what = if old.campaign != manifest.campaign {
                "another campaign file"
            } else if old.artifact_fnv64 != manifest.artifact_fnv64 {
                "another artifact"
            } else if old.robot_description_fnv64 != manifest.robot_description_fnv64 {
                "another robot description (its gains)"
            } else {
                "another shard or plan"
            };
            return Err(file_error(dir, format!("holds {what} than the one resumed: refusing to mix their results")));
        }
    } else {
        write_json(&manifest_path, manifest)?;
    }
    let (mut rows, partial) = read_rows_and_tail(&runs_path)?;
    // Drop a partial last line (a kill mid-write) before appending.
    if partial {
        write_atomic(&runs_path, sorted_rows_text(&rows)?.as_bytes())?;
    }
    let mut done = vec![false; manifest.runs];
    for r in &rows {
        if r.run >= manifest.runs || plan.get(r.run).is_none_or(|p| p.job != r.job) {
            return Err(file_error(&runs_path, format!("run {} is not the campaign's", r.run)));
        }
        if done[r.run] {
            return Err(file_error(&runs_path, format!("run {} twice", r.run)));
        }
        done[r.run] = true;
    }
    let todo: Vec<&Run> =
        plan.iter().filter(|r| settings.shard.is_none_or(|s| s.holds(r.index)) && !done[r.index]).collect();
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&runs_path)
        .map_err(|e| file_error(&runs_path, format!("cannot open: {e}")))?;
    let sink = Mutex::new((file, Vec::<RunRow>::new(), None::<String>, 0usize, 0usize));
    let next = AtomicUsize::new(0);
    let total = todo.len();
    std::thread::scope(|scope| {
        for _ in 0..settings.jobs.clamp(1, total.max(1)) {
            scope.spawn(|| {
                loop {
                    if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= total {
                        break;
                    }
                    let run = todo[i];
                    let row = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| runner(run))) {
                        Ok(row) => row,
                        Err(p) => {
                            let why = p
                                .downcast_ref::<&str>()
                                .map(|s| s.to_string())
                                .or_else(|| p.downcast_ref::<String>().cloned())
                                .unwrap_or_else(|| "a panic".into());
                            RunRow { error: Some(format!("panicked: {why}")), ..RunRow::of(run, Outcome::Error) }
                        }
                    };
                    let mut line = serde_json::to_string(&row).unwrap_or_default();
                    line.push('\n');
                    let mut s = sink.lock().unwrap_or_else(|e| e.into_inner());
                    let written = s.0.write_all(line.as_bytes()).and_then(|()| s.0.flush());
                    if let Err(e) = written {
                        s.2.get_or_insert_with(|| format!("cannot append to {}: {e}", runs_path.display()));
                        if let Some(f) = stop {
                            f.store(true, Ordering::Relaxed);
                        }
                    }
                    s.3 += usize::from(row.outcome == Outcome::Fell);
                    s.4 += usize::from(row.outcome == Outcome::Error);
                    s.1.push(row);
                    let p = Progress {
                        done: s.1.len(),
                        total,
                        elapsed_s: start.elapsed().as_secs_f64(),
                        fell: s.3,
                        errors: s.4,
                    };
                    drop(s);
                    progress(p);
                }
            });
        }
    });
    let (file, new_rows, write_error, _, _) = sink.into_inner().unwrap_or_else(|e| e.into_inner());
    drop(file);
    if let Some(e) = write_error {
        return Err(CampaignError::Setup(e));
    }
    let this_time = new_rows.len();
    rows.extend(new_rows);
    rows.sort_by_key(|r| r.run);
    let summary = summarize(manifest, &rows, start.elapsed().as_secs_f64(), this_time);
    if summary.complete {
        // Complete: the rows in run order, so that equal campaigns give equal files.
        write_atomic(&runs_path, sorted_rows_text(&rows)?.as_bytes())?;
    }
    write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}

/// The plan of `campaign` on its artifact.
pub fn plan_file(campaign: &Campaign) -> Result<Plan, CampaignError> {
    let origin = campaign.artifact.display().to_string();
    let artifact =
        crate::play::read_artifact(&campaign.artifact, None).map_err(|e| CampaignError::Setup(e.to_string()))?;
    let pb = Playback::new(artifact, campaign.duration, &origin)
        .map_err(|e| CampaignError::Setup(format!("{origin}: {e}")))?;
    Ok(campaign.plan(&pb))
}

/// Sets up and runs `campaign` into `dir` on the plant (`exo-run campaign`).
pub fn run_file(
    campaign: &Campaign,
    dir: &Path,
    settings: &RunSettings,
    progress: &(dyn Fn(Progress) + Sync),
    stop: Option<&AtomicBool>,
) -> Result<Summary, CampaignError> {
    let setup = |m: String| CampaignError::Setup(m);
    let bytes =
        std::fs::read(&campaign.artifact).map_err(|e| file_error(&campaign.artifact, format!("cannot read: {e}")))?;
    let origin = campaign.artifact.display().to_string();
    let artifact = crate::play::read_artifact(&campaign.artifact, None).map_err(|e| setup(e.to_string()))?;
    let mut model = exo_model::parse_urdf(
        &artifact.model_urdf,
        &format!("{origin} (embedded model)"),
        exo_model::BaseKind::Floating,
    )
    .map_err(|e| setup(e.to_string()))?;
    // The frames the problem's feet define, added once for every run.
    let feet = crate::play::feet_of(&artifact, &origin, &mut model).map_err(|e| setup(e.to_string()))?;
    let robot = match &campaign.robot_model {
        Some(p) => Some(exo_model::load_urdf(p, exo_model::BaseKind::Floating).map_err(|e| file_error(p, e))?),
        None => None,
    };
    let pb =
        Playback::new(artifact.clone(), campaign.duration, &origin).map_err(|e| setup(format!("{origin}: {e}")))?;
    let plan = campaign.plan(&pb);
    let manifest = Manifest {
        name: campaign.name.clone(),
        campaign: campaign.text.clone(),
        artifact_fnv64: format!("{:016x}", fnv64(&bytes)),
        robot_description_fnv64: campaign
            .robot_description
            .as_ref()
            .map(|d| format!("{:016x}", fnv64(d.text.as_bytes()))),
        controllers: campaign.walk_jobs(),
        eta_bar: campaign.eta_bar.clone(),
        delta_tau: campaign.delta_tau.clone(),
        t_eta: campaign.t_eta.clone(),
        runs: plan.runs.len(),
        infeasible: plan.infeasible.clone(),
        shard: settings.shard,
    };
    let robot_description = match &campaign.robot_description {
        Some(d) => d.clone(),
        None => crate::robot_description::RobotDescription::of_artifact(&artifact, &origin)
            .map_err(setup)?
            .unwrap_or_default(),
    };
    let controller = robot_description.passive_settings(None, &[]).map_err(setup)?;
    let runner = Runner {
        campaign,
        artifact: &artifact,
        model: &model,
        feet: &feet,
        robot: robot.as_ref(),
        robot_description,
        controller,
        origin: &origin,
    };
    let summary = run_campaign(dir, &manifest, &plan.runs, settings, &|r| runner.run(r), progress, stop)?;
    if summary.complete && settings.shard.is_none() {
        report(dir)?;
    }
    Ok(summary)
}

/// Merges shard directories of one campaign into `out` (rows by run index, each once; the
/// shards must hold the same campaign and artifact), writes its summary and report.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Summary, CampaignError> {
    let start = Instant::now();
    let first = dirs.first().ok_or_else(|| CampaignError::Setup("merge: no directory".into()))?;
    let mut manifest = read_manifest(first)?;
    let mut rows: BTreeMap<usize, RunRow> = BTreeMap::new();
    for d in dirs {
        let m = read_manifest(d)?;
        if m.campaign != manifest.campaign
            || m.artifact_fnv64 != manifest.artifact_fnv64
            || m.robot_description_fnv64 != manifest.robot_description_fnv64
            || m.runs != manifest.runs
        {
            return Err(file_error(
                d,
                format!("holds another campaign, artifact or robot description than {}", first.display()),
            ));
        }
        for r in read_rows(&d.join("runs.jsonl"))? {
            if r.run >= manifest.runs {
                return Err(file_error(&d.join("runs.jsonl"), format!("run {} is not the campaign's", r.run)));
            }
            match rows.get(&r.run) {
                Some(old) if *old != r => {
                    return Err(file_error(
                        &d.join("runs.jsonl"),
                        format!("run {} differs from another shard's", r.run),
                    ));
                }
                _ => {
                    rows.insert(r.run, r);
                }
            }
        }
    }
    manifest.shard = None;
    std::fs::create_dir_all(out).map_err(|e| file_error(out, format!("cannot create: {e}")))?;
    write_json(&out.join("campaign.json"), &manifest)?;
    let rows: Vec<RunRow> = rows.into_values().collect();
    write_atomic(&out.join("runs.jsonl"), sorted_rows_text(&rows)?.as_bytes())?;
    let summary = summarize(&manifest, &rows, start.elapsed().as_secs_f64(), 0);
    write_json(&out.join("summary.json"), &summary)?;
    report(out)?;
    Ok(summary)
}

/// A success rate per (Δτ, η̄) cell, aggregated over t_η: (successes, runs).
type RateGrid = BTreeMap<(usize, usize), (usize, usize)>;

fn index_of(values: &[f64], v: Option<f64>) -> Option<usize> {
    let v = v?;
    values.iter().position(|&x| (x - v).abs() < 1e-9)
}

fn rate_grid(manifest: &Manifest, rows: &[RunRow], job: Job) -> RateGrid {
    let mut grid = RateGrid::new();
    for r in rows.iter().filter(|r| r.job == job && r.outcome != Outcome::Error) {
        if let (Some(i), Some(j)) = (index_of(&manifest.delta_tau, r.delta_tau), index_of(&manifest.eta_bar, r.eta_bar))
        {
            let e = grid.entry((i, j)).or_default();
            e.0 += usize::from(r.outcome == Outcome::Walked);
            e.1 += 1;
        }
    }
    grid
}

/// The thesis' bins (Figs 3.16, 3.17, 4.7): ≥ 90 %, 35–90 %, < 35 %.
fn bin_color(rate: f64) -> exo_plot::RGBColor {
    if rate >= 0.9 {
        exo_plot::RGBColor(26, 152, 80)
    } else if rate >= 0.35 {
        exo_plot::RGBColor(253, 174, 97)
    } else {
        exo_plot::RGBColor(215, 48, 39)
    }
}

fn edges(values: &[f64]) -> Vec<(f64, f64)> {
    let n = values.len();
    (0..n)
        .map(|i| {
            let half = |a: f64, b: f64| 0.5 * (b - a);
            let lo = if i > 0 {
                values[i] - half(values[i - 1], values[i])
            } else if n > 1 {
                values[0] - half(values[0], values[1])
            } else {
                values[0] - 0.05
            };
            let hi = if i + 1 < n {
                values[i] + half(values[i], values[i + 1])
            } else if n > 1 {
                values[i] + half(values[i - 1], values[i])
            } else {
                values[0] + 0.05
            };
            (lo, hi)
        })
        .collect()
}

fn heatmap_panel(manifest: &Manifest, grid: &RateGrid, title: &str, binned: bool) -> exo_plot::Panel {
    let (xs, ys) = (edges(&manifest.delta_tau), edges(&manifest.eta_bar));
    let mut cells = Vec::new();
    for (&(i, j), &(ok, n)) in grid {
        if n == 0 {
            continue;
        }
        let rate = ok as f64 / n as f64;
        cells.push(exo_plot::Cell {
            x: xs[i],
            y: ys[j],
            color: if binned { bin_color(rate) } else { exo_plot::rate_color(rate) },
            text: format!("{:.0}", 100.0 * rate),
        });
    }
    // Cells without a feasible profile stay white; the extent keeps the whole grid in view.
    let extent = exo_plot::Series::Extent {
        x: (xs.first().map_or(0.0, |e| e.0), xs.last().map_or(1.0, |e| e.1)),
        y: (ys.first().map_or(0.0, |e| e.0), ys.last().map_or(1.0, |e| e.1)),
    };
    exo_plot::Panel {
        title: title.to_string(),
        x_label: "velocity change duration Δτ [s]".into(),
        y_label: "custom velocity η̄".into(),
        y_range: Some((ys.first().map_or(0.0, |e| e.0), ys.last().map_or(1.0, |e| e.1))),
        series: vec![extent, exo_plot::Series::Cells { cells }],
    }
}

fn table(manifest: &Manifest, grid: &RateGrid) -> String {
    let mut s = String::from("| η̄ \\ Δτ [s] |");
    for d in &manifest.delta_tau {
        let _ = write!(s, " {d} |");
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(manifest.delta_tau.len()));
    s.push('\n');
    for (j, e) in manifest.eta_bar.iter().enumerate().rev() {
        let _ = write!(s, "| {e} |");
        for i in 0..manifest.delta_tau.len() {
            match grid.get(&(i, j)) {
                Some(&(ok, n)) if n > 0 => {
                    let _ = write!(s, " {:.0} % ({ok}/{n}) |", 100.0 * ok as f64 / n as f64);
                }
                _ => s.push_str(" – |"),
            }
        }
        s.push('\n');
    }
    s
}

/// Draws the campaign's figures and `report.md` from `dir` alone (`campaign.json`,
/// `runs.jsonl`): Fig. 3.16/4.7 binned and continuous (`success_binned.png`,
/// `success_continuous.png`), Fig. 3.17 (`q_tr_unilateral.png`), falls against t_η
/// (`falls_t_eta.png`).
pub fn report(dir: &Path) -> Result<(), CampaignError> {
    let manifest = read_manifest(dir)?;
    let rows = read_rows(&dir.join("runs.jsonl"))?;
    let plot_err = |e: anyhow::Error| CampaignError::Setup(format!("{}: {e:#}", dir.display()));
    let walks: Vec<Job> = manifest.controllers.iter().copied().filter(|j| *j != Job::Passive).collect();
    let label = |j: Job| j.name().to_uppercase();
    let summary = summarize(&manifest, &rows, 0.0, 0);
    if !walks.is_empty() {
        for (binned, file, what) in [
            (true, "success_binned.png", "≥ 90 / 35–90 / < 35 %"),
            (false, "success_continuous.png", "0 red → 100 green"),
        ] {
            let panels: Vec<exo_plot::Panel> = walks
                .iter()
                .map(|&j| {
                    heatmap_panel(
                        &manifest,
                        &rate_grid(&manifest, &rows, j),
                        &format!("{}: walks without a fall [%] ({what})", label(j)),
                        binned,
                    )
                })
                .collect();
            exo_plot::write_png_atomic_grid(&dir.join(file), &panels, walks.len(), 720 * walks.len() as u32, 620)
                .map_err(plot_err)?;
        }
    }
    let q_tr = rate_grid(&manifest, &rows, Job::QTr);
    if !q_tr.is_empty() {
        let panel = heatmap_panel(&manifest, &q_tr, "q^TR (3.33) respecting the unilateral contact [%]", true);
        exo_plot::write_png_atomic(&dir.join("q_tr_unilateral.png"), &[panel], 760, 620).map_err(plot_err)?;
    }
    // Falls against t_η.
    let mut falls_lines = Vec::new();
    let mut falls_table = String::from("| t_η [s] |");
    for &j in &walks {
        let _ = write!(falls_table, " {} falls |", label(j));
    }
    falls_table.push_str("\n|---|");
    falls_table.push_str(&"---|".repeat(walks.len()));
    falls_table.push('\n');
    let mut per_t: Vec<Vec<(usize, usize)>> = vec![vec![(0, 0); manifest.t_eta.len()]; walks.len()];
    for (w, &j) in walks.iter().enumerate() {
        for r in rows.iter().filter(|r| r.job == j && r.outcome != Outcome::Error) {
            if let Some(k) = index_of(&manifest.t_eta, r.t_eta) {
                per_t[w][k].0 += usize::from(r.outcome == Outcome::Fell);
                per_t[w][k].1 += 1;
            }
        }
        let points: Vec<(f64, f64)> = manifest
            .t_eta
            .iter()
            .zip(&per_t[w])
            .filter(|(_, c)| c.1 > 0)
            .map(|(&t, c)| (t, 100.0 * c.0 as f64 / c.1 as f64))
            .collect();
        falls_lines.push(exo_plot::Series::Line {
            label: label(j),
            points,
            color: exo_plot::colors::PALETTE[w % 10],
            dashed: false,
        });
    }
    for (k, t) in manifest.t_eta.iter().enumerate() {
        let _ = write!(falls_table, "| {t} |");
        for counts in &per_t {
            let (f, n) = counts[k];
            if n > 0 {
                let _ = write!(falls_table, " {:.0} % ({f}/{n}) |", 100.0 * f as f64 / n as f64);
            } else {
                falls_table.push_str(" – |");
            }
        }
        falls_table.push('\n');
    }
    if !walks.is_empty() {
        let panel = exo_plot::Panel {
            title: "Falls against the start of the velocity change t_η (all η̄, Δτ)".into(),
            x_label: "t_η [s]".into(),
            y_label: "walks that fell [%]".into(),
            y_range: Some((0.0, 100.0)),
            series: falls_lines,
        };
        exo_plot::write_png_atomic(&dir.join("falls_t_eta.png"), &[panel], 900, 500).map_err(plot_err)?;
    }
    // report.md
    let mut md = format!("# Campaign `{}`\n\n", manifest.name);
    let _ = writeln!(
        md,
        "{} velocity profiles in the grid ({} η̄ × {} Δτ × {} t_η): {} feasible, {} infeasible (they cannot reach L_max, thesis Fig. 4.7 footnote; not run).{}\n",
        manifest.eta_bar.len() * manifest.delta_tau.len() * manifest.t_eta.len(),
        manifest.eta_bar.len(),
        manifest.delta_tau.len(),
        manifest.t_eta.len(),
        summary.feasible_cells,
        summary.infeasible_cells,
        if summary.complete { "" } else { " **Incomplete: not every run is done.**" }
    );
    md.push_str("## Headline\n\n");
    for (name, c) in summary.controllers.iter().filter(|(n, _)| n.as_str() != "passive") {
        let _ = writeln!(
            md,
            "- **{}**: {} of {} considered velocity profiles fail ({:.1} %){}{}.",
            name.to_uppercase(),
            c.fell,
            c.runs,
            100.0 * c.fall_rate,
            if c.errors > 0 { format!(", {} runs in error", c.errors) } else { String::new() },
            if c.diverged > 0 {
                format!(", {} walked but strayed from the reference", c.diverged)
            } else {
                String::new()
            },
        );
    }
    let _ = writeln!(
        md,
        "- q^TR (3.33): {} of {} profiles respect the unilateral contact force ({:.1} %).\n\nThe thesis (§4.2.3, 2917 simulations): less than 8 % of the profiles fail with OP, more than 30 % with TR.\n",
        summary.q_tr_respecting,
        summary.q_tr_profiles,
        if summary.q_tr_profiles > 0 {
            100.0 * summary.q_tr_respecting as f64 / summary.q_tr_profiles as f64
        } else {
            0.0
        }
    );
    for &j in &walks {
        let _ = writeln!(
            md,
            "## {}: success rate per (Δτ, η̄), over t_η (Figs 3.16, 4.7; `success_binned.png`, `success_continuous.png`)\n\n{}",
            label(j),
            table(&manifest, &rate_grid(&manifest, &rows, j))
        );
    }
    if !q_tr.is_empty() {
        let _ = writeln!(
            md,
            "## q^TR respecting the unilateral contact force (Fig. 3.17, `q_tr_unilateral.png`)\n\n{}",
            table(&manifest, &q_tr)
        );
    }
    if !walks.is_empty() {
        let _ = writeln!(md, "## Falls against t_η (`falls_t_eta.png`)\n\n{falls_table}");
    }
    if let Some(p) = rows.iter().find(|r| r.job == Job::Passive) {
        let _ = writeln!(md, "Passive controller (nominal walk, no patient): {:?}.\n", p.outcome);
    }
    let errors: Vec<&RunRow> = rows.iter().filter(|r| r.outcome == Outcome::Error).collect();
    if !errors.is_empty() {
        let _ = writeln!(md, "## Runs in error\n");
        for r in errors.iter().take(50) {
            let _ = writeln!(md, "- run {} ({}): {}", r.run, r.job.name(), r.error.as_deref().unwrap_or(""));
        }
        md.push('\n');
    }
    write_atomic(&dir.join("report.md"), md.as_bytes())
}

/// `--emit-slurm DIR`: an `sbatch` array script (one shard per task) and the merge job that
/// depends on it, plus `submit.sh` that submits both. Returns the files written.
pub fn emit_slurm(
    campaign_path: &Path,
    out: &Path,
    shards: usize,
    exo_run: &Path,
    jobs_per_task: usize,
) -> Result<Vec<PathBuf>, CampaignError> {
    if shards == 0 || shards > 10_000 {
        return Err(CampaignError::Setup("--shards: 1 to 10000".into()));
    }
    std::fs::create_dir_all(out).map_err(|e| file_error(out, format!("cannot create: {e}")))?;
    let abs = |p: &Path| std::fs::canonicalize(p).map_err(|e| file_error(p, e));
    let (campaign, exe, dir) = (abs(campaign_path)?, abs(exo_run)?, abs(out)?);
    let q = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', "'\\''"));
    let array = format!(
        "#!/bin/bash\n#SBATCH --job-name=exo-campaign\n#SBATCH --array=0-{last}\n#SBATCH --cpus-per-task={jobs}\n#SBATCH --output={dir}/shard-%a.log\n# One shard of the campaign per array task (docs/campaigns.md).\nset -euo pipefail\nexec {exe} campaign {campaign} -o {dir}/shard-$SLURM_ARRAY_TASK_ID --shard $SLURM_ARRAY_TASK_ID/{shards} --jobs {jobs} --resume\n",
        last = shards - 1,
        jobs = jobs_per_task.max(1),
        dir = dir.display(),
        exe = q(&exe),
        campaign = q(&campaign),
    );
    let shard_dirs: Vec<String> = (0..shards).map(|i| format!("{}/shard-{i}", dir.display())).collect();
    let merge = format!(
        "#!/bin/bash\n#SBATCH --job-name=exo-campaign-merge\n#SBATCH --output={dir}/merge.log\nset -euo pipefail\nexec {exe} campaign merge {dirs} -o {dir}/merged\n",
        dir = dir.display(),
        exe = q(&exe),
        dirs = shard_dirs.join(" "),
    );
    let submit = format!(
        "#!/bin/bash\n# Submits the array, then the merge once every task succeeded.\nset -euo pipefail\ncd {dir}\narray=$(sbatch --parsable array.sbatch)\nmerge=$(sbatch --parsable --dependency=afterok:${{array%%;*}} merge.sbatch)\necho \"array job $array, merge job $merge\"\n",
        dir = q(&dir),
    );
    let mut written = Vec::new();
    for (name, text) in [("array.sbatch", array), ("merge.sbatch", merge), ("submit.sh", submit)] {
        let p = out.join(name);
        write_atomic(&p, text.as_bytes())?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755));
        }
        written.push(p);
    }
    Ok(written)
}
