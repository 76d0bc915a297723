//! `exo-run sweep`: the robustness figures of a controller on one gait, as closed-loop walks of
//! `exo-run play` (docs/passive-controller.md):
//!
//! - the nominal walk;
//! - lateral pushes of a given force and duration on a body, at evenly spaced instants and
//!   to either side (by default 150 N for 0.1 s on `back` at 4.6, 4.7, …, 5.4 s: the 18 pushes
//!   of docs/passive-controller.md);
//! - the patient's mass (and with it inertia) scaled, by default × 0.7 … × 1.3 (the patient's
//!   share of each body with the robot-only model, the whole bodies without it);
//!
//! each over the plant perturbations given (e.g. delays and noise), which every case adds
//! to. The walks are independent and run on a pool of threads; the result is in case order
//! whatever the scheduling.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use exo_model::Model;
use exo_model::artifact::Artifact;

use crate::plant::{PlantPerturbations, Push};
use crate::play::{PlayError, PlaySettings, play};

/// What to sweep.
#[derive(Clone, Debug)]
pub struct SweepSettings {
    /// Push force magnitude [N] (lateral, ± y), duration [s] and body.
    pub push_force: f64,
    pub push_duration: f64,
    /// The body pushed; `None`: the model's root link (the pelvis or back of a biped).
    pub push_body: Option<String>,
    /// Push start instants [s].
    pub push_times: Vec<f64>,
    /// Patient mass scales.
    pub mass_scales: Vec<f64>,
    /// Worker threads (at least 1).
    pub threads: usize,
}

impl Default for SweepSettings {
    fn default() -> Self {
        SweepSettings {
            push_force: 150.0,
            push_duration: 0.1,
            push_body: None,
            push_times: (0..9).map(|k| 4.6 + 0.1 * k as f64).collect(),
            mass_scales: vec![0.7, 0.8, 0.9, 1.1, 1.2, 1.3],
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        }
    }
}

/// One closed-loop walk of the sweep.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SweepCase {
    /// `nominal`, `push +y at 4.60 s`, `patient mass × 1.30`.
    pub name: String,
    pub kind: CaseKind,
    pub walked: bool,
    pub fell_at_s: Option<f64>,
    pub stopped: Option<String>,
    pub max_com_error_m: f64,
    pub sot_fallbacks: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CaseKind {
    Nominal,
    Push { start_s: f64, side: f64 },
    PatientMass { scale: f64 },
}

/// Every case, and the counts.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SweepReport {
    pub cases: Vec<SweepCase>,
    pub pushes_walked: usize,
    pub pushes: usize,
    pub masses_walked: usize,
    pub masses: usize,
}

/// Runs the sweep of `artifact` (for `model`) on the base `play` settings, whose perturbations
/// every case adds to. `progress` is called after each finished walk with (done, total).
pub fn sweep(
    artifact: &Artifact,
    origin: &str,
    model: &Model,
    base: &PlaySettings,
    settings: &SweepSettings,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<SweepReport, PlayError> {
    if !(settings.push_force.is_finite() && settings.push_duration.is_finite() && settings.push_duration >= 0.0) {
        return Err(PlayError::Setup("sweep: push force and duration must be finite, the duration ≥ 0".into()));
    }
    if let Some(s) = settings.mass_scales.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(PlayError::Setup(format!("sweep: mass scale {s} must be positive")));
    }
    let mut kinds = vec![CaseKind::Nominal];
    for &start_s in &settings.push_times {
        for side in [1.0, -1.0] {
            kinds.push(CaseKind::Push { start_s, side });
        }
    }
    kinds.extend(settings.mass_scales.iter().map(|&scale| CaseKind::PatientMass { scale }));
    let total = kinds.len();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<SweepCase, PlayError>>>> = Mutex::new((0..total).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..settings.threads.clamp(1, total.max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= total {
                        break;
                    }
                    let case = run_case(artifact, origin, model, base, settings, kinds[i]);
                    results.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(case);
                    progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                }
            });
        }
    });
    let mut cases = Vec::with_capacity(total);
    for r in results.into_inner().unwrap_or_else(|e| e.into_inner()) {
        cases.push(r.ok_or_else(|| PlayError::Setup("sweep: a walk did not run".into()))??);
    }
    let count = |f: &dyn Fn(&CaseKind) -> bool| {
        let of: Vec<&SweepCase> = cases.iter().filter(|c| f(&c.kind)).collect();
        (of.iter().filter(|c| c.walked).count(), of.len())
    };
    let (pushes_walked, pushes) = count(&|k| matches!(k, CaseKind::Push { .. }));
    let (masses_walked, masses) = count(&|k| matches!(k, CaseKind::PatientMass { .. }));
    Ok(SweepReport { cases, pushes_walked, pushes, masses_walked, masses })
}

fn run_case(
    artifact: &Artifact,
    origin: &str,
    model: &Model,
    base: &PlaySettings,
    settings: &SweepSettings,
    kind: CaseKind,
) -> Result<SweepCase, PlayError> {
    let mut perturbations: PlantPerturbations = base.perturbations.clone();
    let name = match kind {
        CaseKind::Nominal => "nominal".to_string(),
        CaseKind::Push { start_s, side } => {
            perturbations.push.push(Push {
                force: [0.0, side * settings.push_force, 0.0],
                body: settings.push_body.clone().unwrap_or_else(|| model.root_link.clone()),
                start: start_s,
                duration: settings.push_duration,
            });
            format!("push {}y at {start_s:.2} s", if side > 0.0 { '+' } else { '-' })
        }
        CaseKind::PatientMass { scale } => {
            perturbations.patient.mass_scale *= scale;
            format!("patient mass × {scale:.2}")
        }
    };
    let play_settings = PlaySettings { perturbations, log: None, plots: None, ..base.clone() };
    let s = play(artifact.clone(), origin, model, &play_settings)?;
    Ok(SweepCase {
        name,
        kind,
        walked: !s.fell && s.stopped.is_none(),
        fell_at_s: s.fell_at_s,
        stopped: s.stopped,
        max_com_error_m: s.max_com_error_m,
        sot_fallbacks: s.sot_fallbacks,
    })
}
