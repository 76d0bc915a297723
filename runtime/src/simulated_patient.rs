//! Simulated patients (thesis §3.3.1): what drives the swing leg's schedule in a simulation.
//!
//! Two kinds, from one TOML file (`exo-run play … --patient FILE`, docs/rehabilitation-controller.md):
//!
//! - **`[velocity]`**, the thesis' (3.42): the patient's phase `ηᵘ(t)` of each single-support
//!   step, `σᵘ(t) = s ∘ ηᵘ(t)`. Its velocity `η̇ᵘ` is 1 (nominal), then `η̄` for `Δτ` seconds
//!   from `t_η` after lift-off, then 1 again, smoothed by a Gaussian of standard deviation
//!   `smoothing` (closed form with erf, so η, η̇ and η̈ are exact). The step ends when `ηᵘ`
//!   reaches the step's nominal duration. A profile whose change is not over when that happens
//!   cannot reach `L_max` at nominal velocity: it is refused (thesis Fig. 4.7 footnote).
//! - **`[torque]`** (beyond the thesis): joint torques on the swing leg applied **in the plant**,
//!   never seen by the controller. The patient walks: at the point of the path the leg is at
//!   (nominal time `t_r = s⁻¹(σ)`), the nominal swing torques beyond the exoskeleton's gravity
//!   compensation, and a drive `drive_damping · (𝒯̇(t_r) − q̇)` towards the nominal velocity
//!   there; plus the profile `magnitude · w(t) · q̇ˢʷ / max(‖q̇ˢʷ‖, v_min)` along the leg's own
//!   motion (negative: the patient holds the leg back; positive: pushes it on), `w` a window
//!   rising and falling with raised-cosine ramps of `ramp` seconds, from `onset` after lift-off
//!   for `duration` seconds. The schedule then comes from (3.14) on the measured state.
//!
//! With a velocity profile (or the nominal patient) the simulated patient supplies, in the
//! plant, the efforts that move the leg on its schedule: the inverse dynamics of the scheduled
//! motion beyond the exoskeleton's gravity compensation.
//!
//! Both kinds apply to every single-support step, or to the steps listed in `steps` (0 for the
//! first single support of the walk).
//!
//! A `[double_support]` table, with the fields of `[velocity]`, is the patient's pace in the
//! double-support phases, its times from the start of each phase and `steps` the double supports
//! it applies to (0 = the first of the walk). It is read only by the double-support Virtual
//! Guides of thesis Appendix B (`--double-support vg`): with the default SoT₁ the double
//! supports keep the nominal pace whatever the patient.

use std::path::Path;

/// A simulated patient.
#[derive(Clone, Debug, PartialEq, Default)]
pub enum SimulatedPatient {
    /// Nominal velocity: the schedule is the nominal one, `σ(t) = s(t)` (3.39).
    #[default]
    Nominal,
    Velocity(VelocityProfile),
    /// A phase velocity oscillating about the nominal one (thesis Fig. 4.6's ±50 % target).
    Oscillation(OscillationProfile),
    Torque(TorqueProfile),
}

/// `η̇ᵘ = 1 + amplitude · sin(2π t / period)` from lift-off: the patient speeds up and slows down
/// in turn (thesis Fig. 4.6, ±50 % with `amplitude = 0.5`).
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct OscillationProfile {
    /// Relative amplitude, in [0, 1).
    pub amplitude: f64,
    /// Period [s].
    pub period: f64,
    #[serde(default)]
    pub steps: Option<Vec<usize>>,
}

impl OscillationProfile {
    /// `(ηᵘ, η̇ᵘ, η̈ᵘ)` at `t` after lift-off.
    pub fn phase(&self, t: f64) -> [f64; 3] {
        let w = 2.0 * std::f64::consts::PI / self.period;
        let a = self.amplitude;
        [t + a / w * (1.0 - (w * t).cos()), 1.0 + a * (w * t).sin(), a * w * (w * t).cos()]
    }

    /// The time after lift-off at which ηᵘ reaches `nominal` (η̇ᵘ ≥ 1 − amplitude > 0: Newton,
    /// bounded).
    pub fn step_end(&self, nominal: f64) -> f64 {
        let mut t = nominal;
        for _ in 0..50 {
            let [eta, eta_dot, _] = self.phase(t);
            let step = (eta - nominal) / eta_dot;
            t -= step;
            if step.abs() < 1e-12 {
                break;
            }
        }
        t
    }
}

/// The η̇ᵘ profile of (3.42) and thesis Fig. 3.15.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityProfile {
    /// η̄, the non-nominal phase velocity (1 = nominal), ≥ 0.
    pub eta_bar: f64,
    /// t_η, start of the change after lift-off [s].
    pub t_eta: f64,
    /// Δτ, duration of the change [s].
    pub delta_tau: f64,
    /// Standard deviation of the Gaussian filter [s] (0: the piecewise-affine profile).
    #[serde(default = "default_smoothing")]
    pub smoothing: f64,
    /// Single-support steps the profile applies to (0 = the first); all when absent.
    #[serde(default)]
    pub steps: Option<Vec<usize>>,
}

fn default_smoothing() -> f64 {
    0.05
}

/// A patient's torques on the swing leg, applied in the plant.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueProfile {
    /// Peak torque along the leg's motion [N m] (negative: holding the leg back).
    pub magnitude: f64,
    /// Start after lift-off [s].
    pub onset: f64,
    /// Duration [s], ramps included.
    pub duration: f64,
    /// Raised-cosine ramp at each end [s].
    #[serde(default = "default_ramp")]
    pub ramp: f64,
    /// Below this joint speed [rad/s] the torque scales down with the speed (no direction to
    /// push along at rest).
    #[serde(default = "default_v_min")]
    pub v_min: f64,
    /// The patient's drive towards the nominal velocity of the point of the path the leg is at
    /// [N m s/rad] (the patient walks at the nominal pace unless held back).
    #[serde(default = "default_drive_damping")]
    pub drive_damping: f64,
    #[serde(default)]
    pub steps: Option<Vec<usize>>,
}

fn default_ramp() -> f64 {
    0.05
}
fn default_v_min() -> f64 {
    0.2
}
fn default_drive_damping() -> f64 {
    20.0
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct PatientFile {
    velocity: Option<VelocityProfile>,
    oscillation: Option<OscillationProfile>,
    torque: Option<TorqueProfile>,
    double_support: Option<VelocityProfile>,
}

impl SimulatedPatient {
    /// From the text of a patient file; `origin` names it in errors. An empty file is the
    /// nominal patient; `[velocity]` and `[torque]` are exclusive.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<SimulatedPatient, String> {
        let f: PatientFile = toml::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
        let given =
            usize::from(f.velocity.is_some()) + usize::from(f.oscillation.is_some()) + usize::from(f.torque.is_some());
        if given > 1 {
            return Err(format!("{origin}: [velocity], [oscillation] and [torque] cannot both be given"));
        }
        let p = match (f.velocity, f.oscillation, f.torque) {
            (Some(v), _, _) => SimulatedPatient::Velocity(v),
            (_, Some(o), _) => SimulatedPatient::Oscillation(o),
            (_, _, Some(t)) => SimulatedPatient::Torque(t),
            _ => SimulatedPatient::Nominal,
        };
        p.validate().map_err(|e| format!("{origin}: {e}"))?;
        Ok(p)
    }

    pub fn load(path: &Path) -> Result<SimulatedPatient, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The `[double_support]` pace of a patient file's text, if it has one (thesis Appendix B;
    /// validated as a `[velocity]` profile, errors naming `double_support.<field>`).
    pub fn double_support_from_toml_str(text: &str, origin: &str) -> Result<Option<VelocityProfile>, String> {
        let f: PatientFile = toml::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
        match f.double_support {
            None => Ok(None),
            Some(v) => {
                SimulatedPatient::Velocity(v.clone())
                    .validate()
                    .map_err(|e| format!("{origin}: {}", e.replacen("velocity.", "double_support.", 1)))?;
                Ok(Some(v))
            }
        }
    }

    /// [`SimulatedPatient::double_support_from_toml_str`] of a file.
    pub fn load_double_support(path: &Path) -> Result<Option<VelocityProfile>, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Self::double_support_from_toml_str(&text, &path.display().to_string())
    }

    /// Every number finite, durations and the smoothing non-negative, η̄ ≥ 0.
    pub fn validate(&self) -> Result<(), String> {
        let check = |fields: &[(&str, f64)]| -> Result<(), String> {
            for (k, v) in fields {
                if !v.is_finite() {
                    return Err(format!("{k} = {v} must be finite"));
                }
            }
            Ok(())
        };
        match self {
            SimulatedPatient::Nominal => Ok(()),
            SimulatedPatient::Velocity(v) => {
                check(&[
                    ("velocity.eta_bar", v.eta_bar),
                    ("velocity.t_eta", v.t_eta),
                    ("velocity.delta_tau", v.delta_tau),
                    ("velocity.smoothing", v.smoothing),
                ])?;
                for (k, x) in
                    [("eta_bar", v.eta_bar), ("t_eta", v.t_eta), ("delta_tau", v.delta_tau), ("smoothing", v.smoothing)]
                {
                    if x < 0.0 {
                        return Err(format!("velocity.{k} = {x} must not be negative"));
                    }
                }
                if v.eta_bar > 10.0 {
                    return Err(format!("velocity.eta_bar = {} is more than 10 times the nominal velocity", v.eta_bar));
                }
                Ok(())
            }
            SimulatedPatient::Oscillation(o) => {
                check(&[("oscillation.amplitude", o.amplitude), ("oscillation.period", o.period)])?;
                if !(0.0..1.0).contains(&o.amplitude) {
                    return Err(format!("oscillation.amplitude = {} must be in [0, 1)", o.amplitude));
                }
                if o.period <= 0.0 {
                    return Err(format!("oscillation.period = {} must be positive", o.period));
                }
                Ok(())
            }
            SimulatedPatient::Torque(t) => {
                check(&[
                    ("torque.magnitude", t.magnitude),
                    ("torque.onset", t.onset),
                    ("torque.duration", t.duration),
                    ("torque.ramp", t.ramp),
                    ("torque.v_min", t.v_min),
                ])?;
                check(&[("torque.drive_damping", t.drive_damping)])?;
                for (k, x) in
                    [("onset", t.onset), ("duration", t.duration), ("ramp", t.ramp), ("drive_damping", t.drive_damping)]
                {
                    if x < 0.0 {
                        return Err(format!("torque.{k} = {x} must not be negative"));
                    }
                }
                if t.v_min <= 0.0 {
                    return Err(format!("torque.v_min = {} must be positive", t.v_min));
                }
                if 2.0 * t.ramp > t.duration {
                    return Err(format!(
                        "torque.ramp = {} is more than half of torque.duration = {}",
                        t.ramp, t.duration
                    ));
                }
                Ok(())
            }
        }
    }

    /// A one-line description for summaries.
    pub fn describe(&self) -> String {
        match self {
            SimulatedPatient::Nominal => "nominal".into(),
            SimulatedPatient::Velocity(v) => format!(
                "velocity: eta_bar {} from {} s for {} s (smoothing {} s)",
                v.eta_bar, v.t_eta, v.delta_tau, v.smoothing
            ),
            SimulatedPatient::Oscillation(o) => {
                format!("oscillation: ±{:.0} % with a period of {} s", 100.0 * o.amplitude, o.period)
            }
            SimulatedPatient::Torque(t) => {
                format!("torque: {} N m along the motion from {} s for {} s", t.magnitude, t.onset, t.duration)
            }
        }
    }

    /// Whether the profile applies to single-support step `k` (0 = the first).
    pub fn applies_to(&self, k: usize) -> bool {
        let steps = match self {
            SimulatedPatient::Nominal => return false,
            SimulatedPatient::Velocity(v) => &v.steps,
            SimulatedPatient::Oscillation(o) => &o.steps,
            SimulatedPatient::Torque(t) => &t.steps,
        };
        steps.as_ref().is_none_or(|s| s.contains(&k))
    }
}

impl SimulatedPatient {
    /// The patient's phase `(ηᵘ, η̇ᵘ, η̈ᵘ)` at `t` after lift-off, for the patients that prescribe
    /// one (velocity and oscillation profiles); `None` otherwise.
    pub fn phase(&self, t: f64) -> Option<[f64; 3]> {
        match self {
            SimulatedPatient::Velocity(v) => Some(v.phase(t)),
            SimulatedPatient::Oscillation(o) => Some(o.phase(t)),
            _ => None,
        }
    }

    /// When a prescribed phase reaches `nominal` (the step's nominal duration), or the reason it
    /// cannot; `None` for the patients without a prescribed phase.
    pub fn step_end(&self, nominal: f64) -> Option<Result<f64, String>> {
        match self {
            SimulatedPatient::Velocity(v) => Some(v.step_end(nominal)),
            SimulatedPatient::Oscillation(o) => Some(Ok(o.step_end(nominal))),
            _ => None,
        }
    }
}

impl VelocityProfile {
    /// Whether the profile applies to phase `k` (0 = the first of its kind).
    pub fn applies_to(&self, k: usize) -> bool {
        self.steps.as_ref().is_none_or(|s| s.contains(&k))
    }

    /// `(ηᵘ, η̇ᵘ, η̈ᵘ)` at `t` seconds after lift-off (the nominal step time reached, its rate,
    /// its acceleration), thesis (3.42) and Fig. 3.15. Exact: the Gaussian-smoothed box in
    /// closed form.
    pub fn phase(&self, t: f64) -> [f64; 3] {
        let (a, b, k) = (self.t_eta, self.t_eta + self.delta_tau, 0.5 * (self.eta_bar - 1.0));
        let s = self.smoothing;
        if s <= 0.0 {
            let box_int = |x: f64| x.clamp(a, b) - a; // ∫₀ˣ 1_[a,b]
            let inside = if t >= a && t < b { 1.0 } else { 0.0 };
            return [t + 2.0 * k * box_int(t), 1.0 + 2.0 * k * inside, 0.0];
        }
        let r2 = std::f64::consts::SQRT_2 * s;
        // ∫ erf(x / (√2 s)) dx = x erf(x/(√2 s)) + s √(2/π) exp(−x²/(2s²)).
        let prim =
            |x: f64| x * erf(x / r2) + s * (2.0 / std::f64::consts::PI).sqrt() * (-(x * x) / (2.0 * s * s)).exp();
        let g = |t: f64| prim(t - a) - prim(t - b);
        let gauss = |x: f64| (-(x * x) / (2.0 * s * s)).exp() * (2.0 / std::f64::consts::PI).sqrt() / s;
        [t + k * (g(t) - g(0.0)), 1.0 + k * (erf((t - a) / r2) - erf((t - b) / r2)), k * (gauss(t - a) - gauss(t - b))]
    }

    /// The time after lift-off at which ηᵘ reaches `nominal` (the step's nominal duration), or
    /// an error if the change is not over by then (the profile cannot reach L_max at nominal
    /// velocity: thesis Fig. 4.7 footnote) or never gets there.
    pub fn step_end(&self, nominal: f64) -> Result<f64, String> {
        let over = self.t_eta + self.delta_tau + 3.0 * self.smoothing;
        let eta_over = self.phase(over)[0];
        if eta_over >= nominal {
            return Err(format!(
                "the velocity change (eta_bar {} from t_eta {} s for delta_tau {} s) is not over when the step of {:.3} s ends: its phase reaches the end of the step during the change (thesis Fig. 4.7: sigma < L_max)",
                self.eta_bar, self.t_eta, self.delta_tau, nominal
            ));
        }
        // After the change η̇ ≈ 1 (within the Gaussian's tails): start there, then Newton on
        // η(t) = nominal (η̇ > 0 past the change), a bounded number of steps.
        let mut t = over + (nominal - eta_over);
        for _ in 0..20 {
            let [eta, eta_dot, _] = self.phase(t);
            let step = (eta - nominal) / eta_dot.max(1e-3);
            t = (t - step).max(over);
            if step.abs() < 1e-12 {
                break;
            }
        }
        Ok(t)
    }
}

impl TorqueProfile {
    /// The window `w(t)` ∈ [0, 1], `t` after lift-off.
    pub fn window(&self, t: f64) -> f64 {
        let (t0, t1) = (self.onset, self.onset + self.duration);
        if t < t0 || t > t1 {
            return 0.0;
        }
        let ramp = |x: f64| {
            if self.ramp > 0.0 { 0.5 - 0.5 * (std::f64::consts::PI * (x / self.ramp).min(1.0)).cos() } else { 1.0 }
        };
        ramp(t - t0).min(ramp(t1 - t))
    }

    /// The patient's torques on the swing joints at `t` after lift-off, given their velocity `v`,
    /// into `out`.
    pub fn torques(&self, t: f64, v: &[f64], out: &mut [f64]) {
        let w = self.window(t);
        let speed = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let scale = self.magnitude * w / speed.max(self.v_min);
        for (o, x) in out.iter_mut().zip(v) {
            *o = scale * x;
        }
    }
}

/// The error function, fractional error below 1.2·10⁻⁷ everywhere (the Chebyshev fit of
/// Numerical Recipes §6.2 for erfc).
pub fn erf(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let p = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98 + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let erfc = t * p.exp();
    if x >= 0.0 { 1.0 - erfc } else { erfc - 1.0 }
}
