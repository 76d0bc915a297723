//! State estimator (thesis §1.2.1, §2.1.1–2.1.3): the floating-base pose and velocity, the
//! centre of mass, the DCM (2.8) and the measured CoP (2.9), from the robot's sensors only —
//! joint encoders, the IMU on the back and the 4 force sensors under each foot — and the known
//! support foot (docs/estimator.md).
//!
//! Every tick, [`Estimator::update`]:
//!
//! 1. checks every sensor value is finite (else [`EstimatorError::NonFinite`] naming the signal);
//! 2. runs forward kinematics with the base at the identity, giving the IMU, soles and force
//!    sensors in the base frame;
//! 3. base orientation `R_base = R_imu · (base_R_imu)ᵀ` (roll and pitch from the IMU's gravity
//!    reference; yaw per [`YawSource`]);
//! 4. base position from the support foot's contact point, assumed still at its anchor (its
//!    footprint): `p_base = p_anchor − R_base · base_p_contact`. The contact point is given in
//!    the sole frame: the sole origin for a flat foot, the centre of the heel or toe edge for a
//!    foot rolling on it (thesis §2.2.3: the edge is still, the foot pitches about it; the pitch
//!    comes from the IMU and the encoders like every other angle);
//! 5. base angular velocity from the gyro, `ω = R_imu ω_imu`, and linear velocity from the
//!    zero-velocity constraint of the contact point, `(J_lin + [J_ang] × r) v = 0` with
//!    `r = R_sole p_contact` (the point's velocity `v_sole + ω_sole × r`), solved for `ṗ_base`
//!    given the joint velocities and the rpy rates, optionally low-pass filtered;
//! 6. CoM, CoM velocity (exo-model), DCM `ξ = c + ċ / ω`, `ω = √(g / (c_z − ground))` (2.8);
//! 7. CoP per foot and total, `p = Σ pᵢ fᵢ / Σ fᵢ` over the sensors of the loaded feet (2.9),
//!    sensor positions by forward kinematics at the estimated configuration. The single-axis
//!    sensors measure along the sole normal: on a foot rolling on an edge (tilted sole) each
//!    foot's CoP is still its contact point, but the total weights the feet by their normal
//!    rather than vertical forces (docs/estimator.md: weighting by `Σ fᵢ / n_z` was measured
//!    closer to the truth and left out).
//!
//! When the support foot or its contact point changes, the new contact point's anchor is its
//! current estimated position (and the sole's yaw), so the estimate is continuous; only its
//! height is projected on the ground plane ([`EstimatorSettings::ground_height`]), which keeps
//! the height from drifting.
//!
//! Work per tick is bounded (three kinematic passes, one Jacobian, fixed loops) and
//! [`Estimator::update`] does not allocate: every buffer lives in the estimator.

use exo_model::spatial::{Mat3, Vec3};
use exo_model::{
    Data, FrameId, Model, ReferenceFrame, center_of_mass, center_of_mass_velocity, forward_kinematics,
    forward_kinematics_velocity, frame_jacobian, frame_placement,
};

use crate::plant::convert::{quat_to_mat, rpy_rate_matrix_world, unwrap_near};
use crate::plant::{FootSpec, SensorReadings};

/// Errors of building or updating the estimator. Errors of [`Estimator::update`] leave the
/// previous estimate in place; the controller decides what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimatorError {
    #[error("estimator settings: {0}")]
    Settings(String),
    #[error("estimator model: {0}")]
    Model(String),
    /// A sensor value is NaN or infinite. `signal` is the [`SensorReadings`] field.
    #[error("non-finite sensor input `{signal}[{index}]` = {value}")]
    NonFinite { signal: &'static str, index: usize, value: f64 },
    /// A sensor vector has the wrong length.
    #[error("sensor input `{signal}` has {got} entries, expected {expected}")]
    Length { signal: &'static str, got: usize, expected: usize },
    /// The IMU quaternion has (almost) zero norm.
    #[error("sensor input `imu_orientation` is not a rotation (norm {0})")]
    BadQuaternion(f64),
    /// The support foot index is not one of the feet.
    #[error("support foot {support} out of range ({n_feet} feet)")]
    Support { support: usize, n_feet: usize },
    /// The support contact point (sole frame) is not finite.
    #[error("support contact point {0:?} (sole frame) is not finite")]
    SupportPoint([f64; 3]),
}

/// Where the base yaw comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum YawSource {
    /// The IMU's yaw. Exact in simulation; a real IMU's yaw (gyro integration, magnetometer)
    /// drifts.
    Imu,
    /// Anchored by the support foot (default): the base yaw is the one that gives the support
    /// sole the yaw of its anchor, with roll and pitch from the IMU. The yaw is then relative to
    /// the footprints, like the local frame of §2.1.1, and does not drift while the foot does
    /// not slip.
    SupportFoot,
}

/// Settings of the estimator.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimatorSettings {
    /// The feet (the sole frames and their 4 force-sensor frames), in the order of
    /// [`SensorReadings::foot_forces`] and of the `support` argument.
    pub feet: Vec<FootSpec>,
    /// The IMU frame (a model frame). Default empty: the one the model implies
    /// ([`crate::robot_description::derived_imu_frame`]).
    pub imu_frame: String,
    /// Gravity (m/s²), for ω of (2.8). Default 9.81.
    pub gravity: f64,
    /// Height of the ground plane (m): the support footprints lie on it. Default 0.
    /// `None`: a new anchor keeps its estimated height (the estimate is then exactly
    /// continuous across support switches, but the height may drift over steps).
    pub ground_height: Option<f64>,
    /// A foot whose sensors sum to less than this (N) is unloaded: no CoP for it. Default 20 N.
    pub contact_threshold: f64,
    /// Cut-off (Hz) of a first-order low-pass on the base linear velocity; `None` (default):
    /// unfiltered.
    pub velocity_cutoff: Option<f64>,
    /// Yaw source. Default [`YawSource::SupportFoot`].
    pub yaw: YawSource,
    /// Base position (x, y) assumed at the first update, when no anchor was set with
    /// [`Estimator::set_anchor`]: the support foot's anchor is then put where that base position
    /// puts it, on the ground. Default (0, 0).
    pub initial_base_xy: [f64; 2],
}

impl EstimatorSettings {
    /// Default settings with the given feet.
    pub fn new(feet: Vec<FootSpec>) -> EstimatorSettings {
        EstimatorSettings {
            feet,
            imu_frame: String::new(),
            gravity: 9.81,
            ground_height: Some(0.0),
            contact_threshold: 20.0,
            velocity_cutoff: None,
            yaw: YawSource::SupportFoot,
            initial_base_xy: [0.0, 0.0],
        }
    }
    /// The feet and IMU of a plant's settings, the rest default.
    pub fn from_plant(plant: &crate::plant::PlantSettings) -> EstimatorSettings {
        EstimatorSettings { imu_frame: plant.imu_frame.clone(), ..EstimatorSettings::new(plant.feet.clone()) }
    }
}

/// A support foot's anchor: where its contact point is assumed still — the footprint of a flat
/// sole, or the edge line a rolling foot pitches about (thesis §2.2.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    /// Position of the contact point (world, m): the sole frame origin for a flat contact, the
    /// centre of the edge for an edge contact.
    pub position: [f64; 3],
    /// Yaw of the sole frame (rad); an edge contact keeps it too (the edge stays horizontal
    /// with a fixed yaw).
    pub yaw: f64,
}

/// Force sensors of one foot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootMeasurement {
    /// Sum of the 4 normal forces (N).
    pub normal_force: f64,
    /// `normal_force ≥ contact_threshold`.
    pub loaded: bool,
    /// CoP of this foot (2.9) (world, m; z is the weighted sensor height), when loaded.
    pub cop: Option<[f64; 3]>,
}

/// The estimate of a tick (world frame, SI).
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// Time of the sensor readings (s).
    pub time: f64,
    /// Configuration, exo convention (docs/model.md): base from the estimator, joints from the
    /// encoders.
    pub q: Vec<f64>,
    /// `v = q̇`: base from the estimator, joints from the encoder velocities.
    pub v: Vec<f64>,
    /// Base angular velocity (world axes, rad/s), from the gyro.
    pub base_angular_velocity: [f64; 3],
    /// The support foot of this tick, its contact point (sole frame, m) and the anchor of that
    /// point.
    pub support: usize,
    pub support_point: [f64; 3],
    pub anchor: Footprint,
    /// Centre of mass (2.7) and its velocity.
    pub com: [f64; 3],
    pub com_velocity: [f64; 3],
    /// ω = √(g / (c_z − ground)) (rad/s).
    pub omega: f64,
    /// DCM (2.8).
    pub dcm: [f64; 2],
    /// Per foot, in settings order.
    pub feet: Vec<FootMeasurement>,
    /// Total normal force (N).
    pub normal_force: f64,
    /// CoP (2.9) of all the loaded feet; `None` when no foot is loaded.
    pub cop: Option<[f64; 3]>,
}

struct FootRt {
    sole: FrameId,
    sensors: [FrameId; 4],
}

/// The state estimator. Build once, then [`Estimator::update`] every tick.
pub struct Estimator {
    model: Model,
    settings: EstimatorSettings,
    imu: FrameId,
    feet: Vec<FootRt>,
    /// `q` index of each actuated joint, encoder order.
    act_idx: Vec<usize>,
    data: Data<f64>,
    q: Vec<f64>,
    v: Vec<f64>,
    estimate: Estimate,
    /// The support foot, its contact point (sole frame) and the point's anchor.
    anchor: Option<(usize, [f64; 3], Footprint)>,
    /// Whether an update succeeded since the construction or [`Estimator::reset`].
    initialized: bool,
    last_time: f64,
}

fn vec3(a: [f64; 3]) -> Vec3<f64> {
    Vec3(a)
}

fn yaw_of(r: &Mat3<f64>) -> f64 {
    r.0[1][0].atan2(r.0[0][0])
}

fn wrap(a: f64) -> f64 {
    unwrap_near(a, 0.0)
}

/// Solves the 3 × 3 system `a x = b` (Cramer); `None` when singular.
fn solve3(a: &[[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    if d.abs() < 1e-12 {
        return None;
    }
    let mut x = [0.0; 3];
    for (c, xc) in x.iter_mut().enumerate() {
        let mut m = *a;
        for r in 0..3 {
            m[r][c] = b[r];
        }
        *xc = det(&m) / d;
    }
    Some(x)
}

impl Estimator {
    /// The estimator of `model` (floating base) with the given settings. Allocates everything
    /// [`Estimator::update`] needs.
    pub fn new(model: &Model, settings: EstimatorSettings) -> Result<Estimator, EstimatorError> {
        let bad = |m: String| Err(EstimatorError::Settings(m));
        if model.n_base() != 6 {
            return Err(EstimatorError::Model("the estimator needs a floating-base model".into()));
        }
        if settings.feet.is_empty() {
            return bad("no feet".into());
        }
        if !(settings.gravity.is_finite() && settings.gravity > 0.0) {
            return bad(format!("gravity {} must be positive", settings.gravity));
        }
        if !(settings.contact_threshold.is_finite() && settings.contact_threshold > 0.0) {
            return bad(format!("contact_threshold {} N must be positive", settings.contact_threshold));
        }
        if let Some(fc) = settings.velocity_cutoff
            && !(fc.is_finite() && fc > 0.0)
        {
            return bad(format!("velocity_cutoff {fc} Hz must be positive"));
        }
        if settings.ground_height.is_some_and(|h| !h.is_finite())
            || settings.initial_base_xy.iter().any(|x| !x.is_finite())
        {
            return bad("ground_height and initial_base_xy must be finite".into());
        }
        let frame = |name: &str| {
            model.frame_id(name).ok_or_else(|| EstimatorError::Settings(format!("no frame `{name}` in the model")))
        };
        let imu = frame(&crate::robot_description::imu_frame_or_derived(model, &settings.imu_frame))?;
        let mut feet = Vec::with_capacity(settings.feet.len());
        for f in &settings.feet {
            let names = f.sensor_frame_names();
            feet.push(FootRt {
                sole: frame(&f.frame)?,
                sensors: [frame(&names[0])?, frame(&names[1])?, frame(&names[2])?, frame(&names[3])?],
            });
        }
        let act_idx: Vec<usize> = model.actuated().map(|j| j.idx).collect();
        let nq = model.nq();
        let estimate = Estimate {
            time: 0.0,
            q: model.neutral(),
            v: vec![0.0; model.nv()],
            base_angular_velocity: [0.0; 3],
            support: 0,
            support_point: [0.0; 3],
            anchor: Footprint { position: [0.0; 3], yaw: 0.0 },
            com: [0.0; 3],
            com_velocity: [0.0; 3],
            omega: 0.0,
            dcm: [0.0; 2],
            feet: vec![FootMeasurement { normal_force: 0.0, loaded: false, cop: None }; feet.len()],
            normal_force: 0.0,
            cop: None,
        };
        Ok(Estimator {
            data: Data::new(model),
            model: model.clone(),
            settings,
            imu,
            feet,
            act_idx,
            q: vec![0.0; nq],
            v: vec![0.0; model.nv()],
            estimate,
            anchor: None,
            initialized: false,
            last_time: 0.0,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &EstimatorSettings {
        &self.settings
    }
    /// The last estimate (meaningless before the first successful [`Estimator::update`]).
    pub fn estimate(&self) -> &Estimate {
        &self.estimate
    }
    /// The current support foot and its anchor (of the sole origin, or of the contact point of
    /// the last [`Estimator::update_at`]), if any.
    pub fn anchor(&self) -> Option<(usize, Footprint)> {
        self.anchor.map(|(foot, _, a)| (foot, a))
    }

    /// Sets the anchor of `foot`'s sole origin (the next [`Estimator::update`] with this support
    /// foot uses it; an update with another support foot or contact point re-anchors that one
    /// at its estimated position).
    pub fn set_anchor(&mut self, foot: usize, footprint: Footprint) -> Result<(), EstimatorError> {
        self.set_anchor_at(foot, [0.0; 3], footprint)
    }

    /// Sets the anchor of the contact point `point` (sole frame, m; see
    /// [`Estimator::update_at`]) of `foot`.
    pub fn set_anchor_at(&mut self, foot: usize, point: [f64; 3], footprint: Footprint) -> Result<(), EstimatorError> {
        if foot >= self.feet.len() {
            return Err(EstimatorError::Support { support: foot, n_feet: self.feet.len() });
        }
        if point.iter().any(|x| !x.is_finite()) {
            return Err(EstimatorError::SupportPoint(point));
        }
        if footprint.position.iter().chain([&footprint.yaw]).any(|x| !x.is_finite()) {
            return Err(EstimatorError::Settings("non-finite footprint".into()));
        }
        self.anchor = Some((foot, point, footprint));
        Ok(())
    }

    /// Forgets the anchor and the filter state: the next update starts afresh.
    pub fn reset(&mut self) {
        self.anchor = None;
        self.initialized = false;
    }

    /// Base orientation and position given the anchor of the support contact point `point`
    /// (sole frame) and the sole's placement in the base (`base_sole`), from the IMU's base
    /// orientation `r_base_imu` (rpy `rpy_imu`): the yaw per [`YawSource`], then
    /// `p_base = p_anchor − R_base base_p_contact`.
    fn base_pose(
        &self,
        anchor: &Footprint,
        base_sole: &exo_model::spatial::Transform<f64>,
        point: [f64; 3],
        r_base_imu: &Mat3<f64>,
        rpy_imu: [f64; 3],
    ) -> (Mat3<f64>, Vec3<f64>) {
        let r_base = match self.settings.yaw {
            YawSource::Imu => *r_base_imu,
            YawSource::SupportFoot => {
                // Turning the whole robot about the vertical by δ turns the sole's yaw by δ.
                let sole_yaw = yaw_of(&r_base_imu.mul_mat(&base_sole.rot));
                let yaw = rpy_imu[2] + wrap(anchor.yaw - sole_yaw);
                Mat3::from_rpy(rpy_imu[0], rpy_imu[1], yaw)
            }
        };
        let p_base = vec3(anchor.position) - r_base.mul_vec(&base_sole.act_point(&vec3(point)));
        (r_base, p_base)
    }

    fn check(&self, s: &SensorReadings, support: usize) -> Result<(), EstimatorError> {
        let n_feet = self.feet.len();
        if support >= n_feet {
            return Err(EstimatorError::Support { support, n_feet });
        }
        let n = self.act_idx.len();
        let len = |signal: &'static str, got: usize, expected: usize| {
            if got == expected { Ok(()) } else { Err(EstimatorError::Length { signal, got, expected }) }
        };
        len("encoder_position", s.encoder_position.len(), n)?;
        len("encoder_velocity", s.encoder_velocity.len(), n)?;
        len("foot_forces", s.foot_forces.len(), n_feet)?;
        let finite = |signal: &'static str, xs: &[f64]| match xs.iter().position(|x| !x.is_finite()) {
            Some(index) => Err(EstimatorError::NonFinite { signal, index, value: xs[index] }),
            None => Ok(()),
        };
        finite("time", &[s.time])?;
        finite("encoder_position", &s.encoder_position)?;
        finite("encoder_velocity", &s.encoder_velocity)?;
        finite("imu_orientation", &s.imu_orientation)?;
        finite("imu_angular_velocity", &s.imu_angular_velocity)?;
        finite("imu_acceleration", &s.imu_acceleration)?;
        for (k, f) in s.foot_forces.iter().enumerate() {
            if let Some(i) = f.iter().position(|x| !x.is_finite()) {
                return Err(EstimatorError::NonFinite { signal: "foot_forces", index: 4 * k + i, value: f[i] });
            }
        }
        let norm = s.imu_orientation.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm < 1e-6 {
            return Err(EstimatorError::BadQuaternion(norm));
        }
        Ok(())
    }

    /// One tick: the estimate from the sensor readings and the support foot (an index in
    /// [`EstimatorSettings::feet`], the foot assumed flat and still on the ground). Does not
    /// allocate. On error the previous estimate is kept. The same as [`Estimator::update_at`]
    /// at the sole origin.
    pub fn update(&mut self, sensors: &SensorReadings, support: usize) -> Result<&Estimate, EstimatorError> {
        self.update_at(sensors, support, [0.0; 3])
    }

    /// One tick with the support foot's contact point `point` (sole frame, m) assumed still: the
    /// sole origin `[0, 0, 0]` for a flat foot, the centre of its heel edge `[−l/2, 0, 0]` or
    /// toe edge `[l/2, 0, 0]` for a foot rolling on it (thesis §2.2.3, `ContactKind::point`).
    /// Changing the point (or the foot) re-anchors, continuously. Does not allocate. On error
    /// the previous estimate is kept.
    pub fn update_at(
        &mut self,
        sensors: &SensorReadings,
        support: usize,
        point: [f64; 3],
    ) -> Result<&Estimate, EstimatorError> {
        self.check(sensors, support)?;
        if point.iter().any(|x| !x.is_finite()) {
            return Err(EstimatorError::SupportPoint(point));
        }
        let model = &self.model;
        let nb = 6;

        // 1. Kinematics with the base at the identity: everything in the base frame.
        self.q[..nb].fill(0.0);
        for (k, &i) in self.act_idx.iter().enumerate() {
            self.q[i] = sensors.encoder_position[k];
        }
        forward_kinematics(model, &mut self.data, &self.q);
        let base_imu = frame_placement(model, &self.data, self.imu);
        let base_sole_new = frame_placement(model, &self.data, self.feet[support].sole);

        // 2. Orientation: R_base = R_imu (base_R_imu)ᵀ.
        let r_imu = quat_to_mat(sensors.imu_orientation);
        let r_base_imu = r_imu.mul_mat(&base_imu.rot.transpose());
        let rpy_imu = r_base_imu.to_rpy();

        // 3. Anchor of the support contact point. A new support foot or contact point (or the
        // first update) is anchored at its current estimated position: the base pose of this
        // tick from the previous anchor (on the first update: the IMU yaw and the initial base
        // position), then the new point's position from the kinematics.
        let anchor = match self.anchor {
            Some((foot, p, a)) if foot == support && p == point => a,
            previous => {
                let (r_base, p_base) = match previous {
                    Some((old, old_point, a)) => {
                        let base_sole_old = frame_placement(model, &self.data, self.feet[old].sole);
                        self.base_pose(&a, &base_sole_old, old_point, &r_base_imu, rpy_imu)
                    }
                    None => {
                        let [x, y] = self.settings.initial_base_xy;
                        (r_base_imu, vec3([x, y, 0.0]))
                    }
                };
                let sole_rot = r_base.mul_mat(&base_sole_new.rot);
                let mut p = (p_base + r_base.mul_vec(&base_sole_new.act_point(&vec3(point)))).0;
                match self.settings.ground_height {
                    Some(h) => p[2] = h,
                    None if previous.is_none() => p[2] = 0.0,
                    None => {}
                }
                Footprint { position: p, yaw: yaw_of(&sole_rot) }
            }
        };
        self.anchor = Some((support, point, anchor));

        // 4–5. Yaw and position from the anchor.
        let (r_base, p_base) = self.base_pose(&anchor, &base_sole_new, point, &r_base_imu, rpy_imu);
        let rpy = r_base.to_rpy();
        let yaw = if self.initialized { unwrap_near(rpy[2], self.estimate.q[5]) } else { rpy[2] };
        let rpy = [rpy[0], rpy[1], yaw];
        self.q[..3].copy_from_slice(&p_base.0);
        self.q[3..6].copy_from_slice(&rpy);

        // 6. Velocities: ω from the gyro, ṗ from the zero velocity of the contact point,
        // v_sole + ω_sole × r = 0 with r = R_sole point (world): (J_lin + [J_ang] × r) v = 0.
        let w = r_imu.mul_vec(&vec3(sensors.imu_angular_velocity)).0;
        let e = rpy_rate_matrix_world(rpy);
        let rates = solve3(&e, w).unwrap_or([0.0; 3]);
        self.v[3..6].copy_from_slice(&rates);
        for (k, &i) in self.act_idx.iter().enumerate() {
            self.v[i] = sensors.encoder_velocity[k];
        }
        forward_kinematics(model, &mut self.data, &self.q);
        let sole_rot = frame_placement(model, &self.data, self.feet[support].sole).rot;
        let r_point = sole_rot.mul_vec(&vec3(point));
        let j = frame_jacobian(model, &mut self.data, self.feet[support].sole, ReferenceFrame::LocalWorldAligned);
        // Column c of the point's linear Jacobian: J_lin[:, c] + J_ang[:, c] × r.
        let col = |c: usize| {
            let (w, l) = (vec3([j[(3, c)], j[(4, c)], j[(5, c)]]), vec3([j[(0, c)], j[(1, c)], j[(2, c)]]));
            (l + w.cross(&r_point)).0
        };
        let mut rhs = [0.0; 3];
        let mut a = [[0.0; 3]; 3];
        for (c, &vc) in self.v.iter().enumerate() {
            for (r, x) in col(c).into_iter().enumerate() {
                if c < 3 {
                    a[r][c] = x;
                } else {
                    rhs[r] -= x * vc;
                }
            }
        }
        let mut pdot = solve3(&a, rhs).unwrap_or(rhs);
        let dt = sensors.time - self.last_time;
        if let (Some(fc), true) = (self.settings.velocity_cutoff, self.initialized && dt > 0.0) {
            let alpha = dt / (dt + 1.0 / (std::f64::consts::TAU * fc));
            for (p, prev) in pdot.iter_mut().zip(&self.estimate.v[..3]) {
                *p = prev + alpha * (*p - prev);
            }
        }
        self.v[..3].copy_from_slice(&pdot);

        // 7. CoP (2.9): sensor positions at the estimated configuration.
        let est = &mut self.estimate;
        let (mut ftot, mut mtot) = (0.0, [0.0; 3]);
        let mut any = false;
        for (k, foot) in self.feet.iter().enumerate() {
            let forces = &sensors.foot_forces[k];
            let (mut fsum, mut m) = (0.0, [0.0; 3]);
            for (&fid, &f) in foot.sensors.iter().zip(forces) {
                let p = frame_placement(model, &self.data, fid).trans.0;
                fsum += f;
                for i in 0..3 {
                    m[i] += f * p[i];
                }
            }
            let loaded = fsum >= self.settings.contact_threshold;
            est.feet[k] = FootMeasurement {
                normal_force: fsum,
                loaded,
                cop: loaded.then(|| [m[0] / fsum, m[1] / fsum, m[2] / fsum]),
            };
            if loaded {
                any = true;
                ftot += fsum;
                for i in 0..3 {
                    mtot[i] += m[i];
                }
            }
        }
        est.normal_force = sensors.foot_forces.iter().flatten().sum();
        est.cop = any.then(|| [mtot[0] / ftot, mtot[1] / ftot, mtot[2] / ftot]);

        // 8. CoM, its velocity, DCM (2.8).
        forward_kinematics_velocity(model, &mut self.data, &self.q, &self.v);
        let c = center_of_mass(model, &mut self.data).0;
        let cd = center_of_mass_velocity(model, &mut self.data).0;
        let height = c[2] - self.settings.ground_height.unwrap_or(0.0);
        let omega = (self.settings.gravity / height.max(1e-3)).sqrt();
        est.com = c;
        est.com_velocity = cd;
        est.omega = omega;
        est.dcm = [c[0] + cd[0] / omega, c[1] + cd[1] / omega];

        est.time = sensors.time;
        est.q.copy_from_slice(&self.q);
        est.v.copy_from_slice(&self.v);
        est.base_angular_velocity = w;
        est.support = support;
        est.support_point = point;
        est.anchor = anchor;
        self.initialized = true;
        self.last_time = sensors.time;
        Ok(&self.estimate)
    }
}
