//! Plant perturbations, all off by default: patient mass and inertia scaling, sensor noise,
//! actuation and sensing delays, external pushes.
//!
//! They perturb the *plant* only: the controller keeps its nominal model, as on the real robot
//! where the patient model is an estimate (thesis §2.1.3) and the sensors are noisy (§2.1.2).
//!
//! From a TOML file and/or command-line overrides (`key=value`, TOML syntax with dotted keys,
//! applied over the file), e.g.
//!
//! ```toml
//! [patient]
//! mass_scale = 1.1      # patient share of every body's mass (and, with it, inertia)
//! inertia_scale = 1.0   # extra factor on the patient share's rotational inertia about its CoM
//!
//! [noise]
//! seed = 7
//! encoder = 1e-4        # rad, on each encoder position
//! gyro = 0.01           # rad/s
//! accelerometer = 0.05  # m/s²
//! orientation = 0.002   # rad, a random rotation of the IMU orientation
//! force = 2.0           # N, on each foot force sensor
//!
//! [actuation]
//! delay_ticks = 2       # the torques act this many control ticks late
//!
//! [sensing]
//! delay_ticks = 1       # the controller reads the sensors this many ticks late
//!
//! [[push]]
//! force = [60.0, 0.0, 0.0]   # N, world axes, at the body's CoM
//! body = "back"
//! start = 1.0                # s
//! duration = 0.2             # s
//!
//!
//! [[fault]]                  # sensor and actuator faults (docs/faults.md)
//! kind = "force_sensor_dead" # imu_nan, imu_frozen, force_sensor_stuck, force_sensor_dead,
//!                            # encoder_jump, encoder_nan, dropped_tick, weak_actuator
//! start = 2.0                # s, simulation time
//! duration = 0.5             # s
//! foot = "left"              # force_sensor_*: the foot (problem `[feet.<name>]`)
//! # joint = "left_knee"      # encoder_jump, encoder_nan, weak_actuator: the actuated joint
//! # magnitude = 0.1          # encoder_jump: rad added to the encoder reading
//! # fraction = 0.3           # weak_actuator: fraction of the torque the drive delivers
//! ```
//!
//! and `--perturb noise.gyro=0.02 --perturb 'push=[{force=[0,40,0],body="back",start=2,duration=0.1}]'`.

use std::path::Path;

use exo_model::Model;
use exo_model::spatial::{Inertia, Mat3};
use serde::Deserialize;

use super::PlantError;
use super::mjcf::inertia_at_com;

/// Patient mass and inertia scaling.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PatientScaling {
    /// Factor on the patient share of each body's mass; the share's CoM stays, its rotational
    /// inertia scales with it (a denser patient of the same shape).
    pub mass_scale: f64,
    /// Extra factor on the patient share's rotational inertia about its own CoM.
    pub inertia_scale: f64,
}

impl Default for PatientScaling {
    fn default() -> Self {
        PatientScaling { mass_scale: 1.0, inertia_scale: 1.0 }
    }
}

/// Zero-mean Gaussian sensor noise (standard deviations, SI), from a seeded generator: the same
/// seed gives the same run.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorNoise {
    pub seed: u64,
    /// rad, added to each encoder position (the finite-difference velocity sees it too).
    pub encoder: f64,
    /// rad/s, each gyro axis.
    pub gyro: f64,
    /// m/s², each accelerometer axis.
    pub accelerometer: f64,
    /// rad, each component of a rotation vector applied to the IMU orientation.
    pub orientation: f64,
    /// N, each foot force sensor.
    pub force: f64,
}

/// Actuation delay.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuationDelay {
    /// The torques passed to [`super::Plant::step`] act this many control ticks later (zero
    /// torques meanwhile after a reset).
    pub delay_ticks: usize,
}

/// Sensing delay: measurement to controller.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensingDelay {
    /// [`super::Plant::sensors`] returns the readings of this many control ticks ago (the
    /// readings of the reset meanwhile).
    pub delay_ticks: usize,
}

/// An external push: a constant force at a body's centre of mass during `[start, start + duration)`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    /// N, world axes.
    pub force: [f64; 3],
    /// A body (URDF link name of a moving body).
    pub body: String,
    /// s, simulation time.
    pub start: f64,
    /// s.
    pub duration: f64,
}

impl Push {
    /// Whether the push acts at time `t`.
    pub fn active(&self, t: f64) -> bool {
        t >= self.start && t < self.start + self.duration
    }
}

/// Largest start time and duration of a push or a fault (s): a million seconds, beyond any walk
/// (`play::MAX_DURATION_S` is a day), and small enough that `start + duration` is exact to the
/// tick (found by fuzzing: a fault starting at 1e308 s had an empty window).
pub const MAX_TIME_S: f64 = 1e6;

/// The kinds of sensor and actuator fault (docs/faults.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Every IMU value (orientation, angular velocity, acceleration) reads NaN.
    ImuNan,
    /// The IMU repeats its last reading before the fault.
    ImuFrozen,
    /// The 4 force sensors of `foot` repeat their last reading before the fault.
    ForceSensorStuck,
    /// The 4 force sensors of `foot` read 0 N.
    ForceSensorDead,
    /// The encoder of `joint` reads `magnitude` rad more than the joint's position.
    EncoderJump,
    /// The encoder of `joint` reads NaN.
    EncoderNan,
    /// The controller gets no new readings: the last ones again (time included).
    DroppedTick,
    /// The drive of `joint` delivers only `fraction` of the commanded torque.
    WeakActuator,
}

impl FaultKind {
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::ImuNan => "imu_nan",
            FaultKind::ImuFrozen => "imu_frozen",
            FaultKind::ForceSensorStuck => "force_sensor_stuck",
            FaultKind::ForceSensorDead => "force_sensor_dead",
            FaultKind::EncoderJump => "encoder_jump",
            FaultKind::EncoderNan => "encoder_nan",
            FaultKind::DroppedTick => "dropped_tick",
            FaultKind::WeakActuator => "weak_actuator",
        }
    }
}

/// A sensor or actuator fault during `[start, start + duration)` (simulation time).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    pub kind: FaultKind,
    /// s.
    pub start: f64,
    /// s.
    pub duration: f64,
    /// The foot of a force-sensor fault (a `[feet.<name>]` of the problem).
    #[serde(default)]
    pub foot: Option<String>,
    /// The actuated joint of an encoder or actuator fault.
    #[serde(default)]
    pub joint: Option<String>,
    /// `encoder_jump`: rad added to the reading.
    #[serde(default)]
    pub magnitude: f64,
    /// `weak_actuator`: fraction of the commanded torque delivered, in [0, 1].
    #[serde(default)]
    pub fraction: f64,
}

impl Fault {
    /// Whether the fault acts at time `t`.
    pub fn active(&self, t: f64) -> bool {
        t >= self.start && t < self.start + self.duration
    }

    fn validate(&self, i: usize) -> Result<(), String> {
        let k = self.kind.name();
        if !(self.start.is_finite() && (0.0..=MAX_TIME_S).contains(&self.start)) {
            return Err(format!("fault[{i}] ({k}).start = {} must be in [0, {MAX_TIME_S}] s", self.start));
        }
        if !(self.duration.is_finite() && (1e-6..=MAX_TIME_S).contains(&self.duration)) {
            return Err(format!("fault[{i}] ({k}).duration = {} must be in [1e-6, {MAX_TIME_S}] s", self.duration));
        }
        let needs_foot = matches!(self.kind, FaultKind::ForceSensorStuck | FaultKind::ForceSensorDead);
        let needs_joint = matches!(self.kind, FaultKind::EncoderJump | FaultKind::EncoderNan | FaultKind::WeakActuator);
        match (&self.foot, needs_foot) {
            (None, true) => return Err(format!("fault[{i}] ({k}) needs `foot`")),
            (Some(_), false) => return Err(format!("fault[{i}] ({k}) takes no `foot`")),
            _ => {}
        }
        match (&self.joint, needs_joint) {
            (None, true) => return Err(format!("fault[{i}] ({k}) needs `joint`")),
            (Some(_), false) => return Err(format!("fault[{i}] ({k}) takes no `joint`")),
            _ => {}
        }
        if self.kind == FaultKind::EncoderJump && !(self.magnitude.is_finite() && self.magnitude.abs() <= 10.0) {
            return Err(format!("fault[{i}] ({k}).magnitude = {} must be finite, |·| ≤ 10 rad", self.magnitude));
        }
        if self.kind != FaultKind::EncoderJump && self.magnitude != 0.0 {
            return Err(format!("fault[{i}] ({k}) takes no `magnitude`"));
        }
        if self.kind == FaultKind::WeakActuator && !(0.0..=1.0).contains(&self.fraction) {
            return Err(format!("fault[{i}] ({k}).fraction = {} must be in [0, 1]", self.fraction));
        }
        if self.kind != FaultKind::WeakActuator && self.fraction != 0.0 {
            return Err(format!("fault[{i}] ({k}) takes no `fraction`"));
        }
        Ok(())
    }
}

/// Every plant perturbation; the default is none.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantPerturbations {
    pub patient: PatientScaling,
    pub noise: SensorNoise,
    pub actuation: ActuationDelay,
    pub sensing: SensingDelay,
    pub push: Vec<Push>,
    pub fault: Vec<Fault>,
}

impl PlantPerturbations {
    /// From TOML text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, PlantError> {
        let p: PlantPerturbations = toml::from_str(text)
            .map_err(|e| PlantError::Perturbation(format!("{origin}: {}", e.to_string().trim_end())))?;
        p.validate().map_err(|m| PlantError::Perturbation(format!("{origin}: {m}")))?;
        Ok(p)
    }

    /// From an optional TOML file and command-line overrides `key=value` (TOML syntax, dotted
    /// keys), each applied over the file in order.
    pub fn load(file: Option<&Path>, overrides: &[String]) -> Result<Self, PlantError> {
        let (table, origin) =
            crate::toml_layers::load(file, overrides, "perturbations").map_err(PlantError::Perturbation)?;
        let text = toml::to_string(&table).map_err(|e| PlantError::Perturbation(format!("{origin}: {e}")))?;
        Self::from_toml_str(&text, &origin)
    }

    /// Checks the values (not the body names: [`super::Plant::new`] does).
    pub fn validate(&self) -> Result<(), String> {
        let p = &self.patient;
        for (k, v) in [("patient.mass_scale", p.mass_scale), ("patient.inertia_scale", p.inertia_scale)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{k} = {v} must be positive"));
            }
        }
        let n = &self.noise;
        for (k, v) in [
            ("noise.encoder", n.encoder),
            ("noise.gyro", n.gyro),
            ("noise.accelerometer", n.accelerometer),
            ("noise.orientation", n.orientation),
            ("noise.force", n.force),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{k} = {v} must be ≥ 0"));
            }
        }
        for (i, push) in self.push.iter().enumerate() {
            if push.force.iter().any(|f| !f.is_finite()) {
                return Err(format!("push[{i}].force must be finite"));
            }
            if !(push.start.is_finite() && (0.0..=MAX_TIME_S).contains(&push.start)) {
                return Err(format!("push[{i}].start = {} must be in [0, {MAX_TIME_S}] s", push.start));
            }
            if !(push.duration.is_finite() && (0.0..=MAX_TIME_S).contains(&push.duration)) {
                return Err(format!("push[{i}].duration = {} must be in [0, {MAX_TIME_S}] s", push.duration));
            }
        }
        for (i, f) in self.fault.iter().enumerate() {
            f.validate(i)?;
        }
        Ok(())
    }

    /// Whether the patient scaling changes anything.
    pub fn scales_patient(&self) -> bool {
        self.patient.mass_scale != 1.0 || self.patient.inertia_scale != 1.0
    }

    /// The plant's model: `model` with the patient share of each body scaled. The patient share
    /// is `model − robot` body by body when the robot-only model (same kinematics and names, the
    /// exoskeleton's masses only: `atalante_patient_robot.urdf`) is given; without it every body
    /// is scaled whole.
    pub fn scaled_model(&self, model: &Model, robot: Option<&Model>) -> Result<Model, PlantError> {
        let mut out = model.clone();
        if !self.scales_patient() {
            return Ok(out);
        }
        let (sm, si) = (self.patient.mass_scale, self.patient.inertia_scale);
        for (k, j) in out.joints.iter_mut().enumerate() {
            let robot_share = match robot {
                Some(r) => {
                    let rj = r.joints.get(k).filter(|rj| rj.name == j.name && rj.link == j.link).ok_or_else(|| {
                        PlantError::Model(format!(
                            "the robot-only model does not match the plant model at joint `{}`",
                            j.name
                        ))
                    })?;
                    rj.inertia
                }
                None => Inertia::zeros(),
            };
            let share = Inertia {
                mass: j.inertia.mass - robot_share.mass,
                h: j.inertia.h - robot_share.h,
                i_o: j.inertia.i_o.add_mat(&robot_share.i_o.scale(-1.0)),
            };
            if share.mass < -1e-9 {
                return Err(PlantError::Model(format!(
                    "body `{}`: the robot-only model is heavier ({} kg) than the full model ({} kg)",
                    j.link, robot_share.mass, j.inertia.mass
                )));
            }
            if share.mass <= 1e-9 {
                continue; // no patient share on this body
            }
            let (m, c, i_c) = inertia_at_com(&share).expect("positive mass");
            let scaled = Inertia::from_com(m * sm, c, Mat3::scale(&i_c, sm * si));
            j.inertia = robot_share + scaled;
        }
        out.mass = out.joints.iter().map(|j| j.inertia.mass).sum();
        Ok(out)
    }
}

/// A small deterministic Gaussian generator (SplitMix64 + Box–Muller), so that noise needs no
/// dependency and a seed reproduces a run exactly.
#[derive(Clone, Debug)]
pub struct NoiseRng {
    state: u64,
    spare: Option<f64>,
}

impl NoiseRng {
    pub fn new(seed: u64) -> Self {
        NoiseRng { state: seed ^ 0x9E37_79B9_7F4A_7C15, spare: None }
    }
    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in (0, 1].
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }
    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
    /// `sigma · N(0, 1)`, drawing nothing when `sigma` is 0.
    pub fn gauss(&mut self, sigma: f64) -> f64 {
        if sigma == 0.0 { 0.0 } else { sigma * self.normal() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_off_and_empty_toml_is_default() {
        let p = PlantPerturbations::from_toml_str("", "t").unwrap();
        assert_eq!(p, PlantPerturbations::default());
        assert!(!p.scales_patient());
        assert!(p.push.is_empty());
        assert_eq!(p.actuation.delay_ticks, 0);
    }

    #[test]
    fn overrides_apply_over_the_file() {
        let dir = std::env::temp_dir().join(format!("exo-plant-pert-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("p.toml");
        std::fs::write(&f, "[noise]\nseed = 3\ngyro = 0.1\n[patient]\nmass_scale = 1.2\n").unwrap();
        let p = PlantPerturbations::load(
            Some(&f),
            &["noise.gyro=0.5".into(), "push=[{force=[1,2,3],body=\"back\",start=1,duration=0.5}]".into()],
        )
        .unwrap();
        assert_eq!(p.noise.seed, 3);
        assert_eq!(p.noise.gyro, 0.5);
        assert_eq!(p.patient.mass_scale, 1.2);
        assert_eq!(p.push.len(), 1);
        assert!(p.push[0].active(1.2) && !p.push[0].active(1.5));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn malformed_perturbations_are_errors() {
        for (text, needle) in [
            ("[noise]\ngyro = -1.0\n", "noise.gyro"),
            ("[patient]\nmass_scale = 0.0\n", "mass_scale"),
            ("[patient]\nmas_scale = 1.0\n", "mas_scale"),
            ("[[push]]\nforce = [1, 2]\nbody = \"back\"\nstart = 0\nduration = 1\n", "force"),
            ("[[push]]\nforce = [1, 2, 3]\nbody = \"back\"\nstart = -1\nduration = 1\n", "start"),
            ("[actuation]\ndelay_ticks = -2\n", "delay_ticks"),
            ("not toml", "t"),
        ] {
            let e = PlantPerturbations::from_toml_str(text, "t").unwrap_err().to_string();
            assert!(e.contains(needle), "{text:?}: {e}");
        }
        assert!(PlantPerturbations::load(None, &["noise.gyro".into()]).is_err());
        assert!(PlantPerturbations::load(None, &["noise.gyro=[".into()]).is_err());
        assert!(PlantPerturbations::load(Some(Path::new("/nonexistent/p.toml")), &[]).is_err());
    }

    #[test]
    fn noise_is_deterministic_and_standard() {
        let (mut a, mut b) = (NoiseRng::new(5), NoiseRng::new(5));
        let xs: Vec<f64> = (0..20000).map(|_| a.normal()).collect();
        let ys: Vec<f64> = (0..20000).map(|_| b.normal()).collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "{mean} {var}");
        assert_ne!(NoiseRng::new(6).normal(), NoiseRng::new(5).normal());
    }
}
