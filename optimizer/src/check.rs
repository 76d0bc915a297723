//! `exo-opt check`: re-verifies a trajectory artifact without the solver.
//!
//! The problem (TOML) and the model (URDF) embedded in the artifact are
//! rebuilt with [`Problem::from_texts`]; the trajectory is resampled every
//! [`CheckSettings::dt`] (1 ms) over [0, T] with the collocation's own
//! interpolation ([`Artifact::sample_into`]) and also evaluated at every
//! knot, as stored. At each of these points every constraint family of
//! thesis Problem 2.1 is evaluated from `exo_model` directly (none of the
//! optimizer's transcription code is used):
//!
//! | family | constraint | unit |
//! |---|---|---|
//! | `dynamics` | (2.10) with τ_u = 0: ‖RNEA(q, v, a, f) − H τ‖∞ | N, N·m |
//! | `dynamics_knots` | the same at the knots only | N, N·m |
//! | `contact_position` | (2.12b) each contact point (flat: the sole origin; heel or toe: the edge centre) at its footprint (x, lane y, z = 0) | m |
//! | `contact_orientation` | (2.12b) flat: roll, pitch, yaw = 0; edge: roll, yaw = 0 and the rest of the sole above the ground (toe-up pitch ≥ 0 on the heel, ≤ 0 on the toe) | rad |
//! | `contact_velocity` | (2.12b) the contact point still: linear velocity = 0 | m/s |
//! | `contact_angular_velocity` | (2.12b) flat: angular velocity = 0; edge: ω_x = ω_z = 0 (free to roll about the edge) | rad/s |
//! | `unilaterality` | (2.12b) f_z ≥ min_normal_force | N |
//! | `friction` | (2.12b) \|f_x\|, \|f_y\| ≤ μ/√2 f_z (pyramid inscribed in the cone) | N |
//! | `cop` | (2.12b) per-contact CoP in the sole shrunk by cop_margin (on an edge: on the edge segment shrunk by the lateral margin) | m |
//! | `yaw_moment` | (2.12b) \|n_z\| ≤ max_yaw_moment | N·m |
//! | `joint_position`, `joint_velocity`, `joint_torque` | (2.12b) URDF limits | rad, rad/s, N·m |
//! | `torso_orientation` | (2.12b) base roll, pitch, yaw in `[bounds]` | rad |
//! | `swing_clearance` | (2.12b) swing sole corners z ≥ 0 in single support | m |
//! | `com_height` | (2.12b) c^z (2.7) in `[bounds].com_height` | m |
//! | `recorded_com_cop_dcm` | the artifact's c, ċ (2.7), p (2.9), ξ (2.8) against those recomputed from q, v and the wrenches | m, m/s |
//!
//! Each family reports its largest violation (≥ 0) and where: the time, the
//! domain and a detail (row, joint, foot). When a family is satisfied
//! everywhere, "where" is the point closest to violating it (the smallest
//! margin). The trajectory is feasible when every family is within its
//! tolerance; the default tolerances and their rationale are documented on
//! [`CheckSettings`].

use std::fmt::Write as _;
use std::path::Path;

use exo_model::artifact::{Artifact, ArtifactError, Sample};
use exo_model::spatial::{Force, Vec3};
use exo_model::{
    Data, ExternalWrench, ReferenceFrame, center_of_mass, center_of_mass_velocity, forward_kinematics_velocity,
    frame_placement, frame_velocity, rnea,
};
use serde::Serialize;

use crate::problem::{Edge, Problem, ProblemError};

/// The trajectory could not be checked. Every variant names the artifact.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// The artifact file could not be read or decoded.
    #[error("{0}")]
    Read(#[from] Box<ArtifactError>),
    /// The artifact fails its own validity rules (e.g. a NaN in the data).
    #[error("{path}: invalid artifact: {source}")]
    Invalid { path: String, source: Box<ArtifactError> },
    /// The embedded problem description or model is not valid.
    #[error("{path}: the embedded problem or model is not valid: {source}")]
    Problem { path: String, source: Box<ProblemError> },
    /// The knots do not fit the embedded problem (sizes, joints, domains).
    #[error("{path}: the trajectory does not match its embedded problem: {message}")]
    Mismatch { path: String, message: String },
    /// A quantity evaluated from the trajectory is not finite.
    #[error("{path}: {family}: a non-finite value at t = {t} s ({detail})")]
    NonFinite { path: String, family: &'static str, t: f64, detail: String },
    /// The settings are not usable.
    #[error("invalid check settings: {0}")]
    Settings(String),
}

/// Tolerances of each constraint family, and the sampling period.
///
/// The collocation enforces the constraints at the collocation points
/// (knots and Hermite–Simpson midpoints) only; between them the trajectory
/// is the collocation's polynomial interpolation (q cubic, a, τ and the
/// wrenches quadratic), on which the nonlinear constraints hold only up to
/// the interpolation error. The tolerances below are sized for that error
/// on the reference problems (mesh intervals of 0.1 s), and are far below
/// what would matter physically.
#[derive(Clone, Debug, Serialize)]
pub struct CheckSettings {
    /// Sampling period [s] (1 ms: the runtime's control period).
    pub dt: f64,
    /// `dynamics` (2.10), relative to the weight m g (default 1 %, ≈ 15 N
    /// on the 155 kg reference model): the interpolation error of the
    /// collocation between knots; a residual of 1 % of m g is what a 1.5 kg
    /// mass or a 1.5 cm CoP shift would explain.
    pub dynamics_rel: f64,
    /// `dynamics_knots`, relative to m g (default 1e-4, ≈ 0.15 N): at the
    /// knots (2.10) is an NLP row, satisfied to Ipopt's constraint
    /// tolerance (`constr_viol_tol` 1e-4, in N / N·m).
    pub dynamics_knots_rel: f64,
    /// `contact_position` [m] (default 1 mm).
    pub contact_position: f64,
    /// `contact_orientation` [rad] (default 5 mrad: the edge of a 30 cm
    /// sole then rises by less than 1 mm).
    pub contact_orientation: f64,
    /// `contact_velocity` [m/s] (default 1 cm/s: sustained over a 0.1 s
    /// mesh interval, the sole would slip by the position tolerance).
    /// The transcription holds the sole still at the mesh knots only.
    pub contact_velocity: f64,
    /// `contact_angular_velocity` [rad/s] (default 0.05 rad/s: over 0.1 s,
    /// the orientation tolerance).
    pub contact_angular_velocity: f64,
    /// `unilaterality` and `friction`, relative to m g (default 0.5 %,
    /// ≈ 7.6 N): quadratic interpolation of the wrenches may overshoot a
    /// bound active at neighbouring collocation points.
    pub force_rel: f64,
    /// `cop` [m] (default 2 mm, inside the cop_margin of several cm).
    pub cop: f64,
    /// The per-contact CoP is checked only where f_z ≥ this fraction of
    /// m g (default 1 %): below, −n_y/f_z is ill-conditioned (a foot being
    /// unloaded) and the sample is skipped (counted in `skipped`).
    pub cop_min_force_rel: f64,
    /// `yaw_moment` [N·m] (default 0.5 N·m, 2.5 % of the reference bound).
    pub yaw_moment: f64,
    /// `joint_position` [rad] (default 1 mrad).
    pub joint_position: f64,
    /// `joint_velocity` [rad/s] (default 0.01 rad/s).
    pub joint_velocity: f64,
    /// `joint_torque` [N·m] (default 0.5 N·m).
    pub joint_torque: f64,
    /// `torso_orientation` [rad] (default 1 mrad).
    pub torso_orientation: f64,
    /// `swing_clearance` [m] (default 1 mm of penetration; the swing sole
    /// lies on the ground at lift-off and touch-down). The problem's own
    /// `swing_clearance` margin is a design margin, not checked here.
    pub swing_clearance: f64,
    /// `com_height` [m] (default 1 mm).
    pub com_height: f64,
    /// `recorded_com_cop_dcm` [m, m/s] (default 2 mm): the recorded CoM,
    /// CoP and DCM are interpolated independently of q and the wrenches.
    pub recorded: f64,
}

impl Default for CheckSettings {
    fn default() -> Self {
        CheckSettings {
            dt: 1e-3,
            dynamics_rel: 1e-2,
            dynamics_knots_rel: 1e-4,
            contact_position: 1e-3,
            contact_orientation: 5e-3,
            contact_velocity: 1e-2,
            contact_angular_velocity: 5e-2,
            force_rel: 5e-3,
            cop: 2e-3,
            cop_min_force_rel: 1e-2,
            yaw_moment: 0.5,
            joint_position: 1e-3,
            joint_velocity: 1e-2,
            joint_torque: 0.5,
            torso_orientation: 1e-3,
            swing_clearance: 1e-3,
            com_height: 1e-3,
            recorded: 2e-3,
        }
    }
}

/// The largest violation of one constraint family.
#[derive(Clone, Debug, Serialize)]
pub struct FamilyReport {
    /// Name, e.g. `dynamics`, `cop` (see the module documentation).
    pub family: String,
    pub unit: String,
    /// Largest violation (≥ 0).
    pub max: f64,
    pub tolerance: f64,
    /// `max ≤ tolerance`.
    pub ok: bool,
    /// Where the largest violation is (or the smallest margin, if none).
    pub at_t: f64,
    pub domain: String,
    /// Which row, joint or foot.
    pub detail: String,
    /// Number of (point, item) evaluations of the family.
    pub evaluated: usize,
    /// Evaluations skipped (e.g. the CoP of a nearly unloaded foot).
    pub skipped: usize,
}

/// The outcome of [`check`].
#[derive(Clone, Debug, Serialize)]
pub struct CheckReport {
    /// Every family within its tolerance.
    pub feasible: bool,
    /// Points evaluated: the 1 ms samples plus the knots.
    pub samples: usize,
    /// Of which knots.
    pub knots: usize,
    pub families: Vec<FamilyReport>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Fam {
    Dynamics,
    DynamicsKnots,
    ContactPosition,
    ContactOrientation,
    ContactVelocity,
    ContactAngularVelocity,
    Unilaterality,
    Friction,
    Cop,
    YawMoment,
    JointPosition,
    JointVelocity,
    JointTorque,
    TorsoOrientation,
    SwingClearance,
    ComHeight,
    Recorded,
}

const FAMILIES: [Fam; 17] = [
    Fam::Dynamics,
    Fam::DynamicsKnots,
    Fam::ContactPosition,
    Fam::ContactOrientation,
    Fam::ContactVelocity,
    Fam::ContactAngularVelocity,
    Fam::Unilaterality,
    Fam::Friction,
    Fam::Cop,
    Fam::YawMoment,
    Fam::JointPosition,
    Fam::JointVelocity,
    Fam::JointTorque,
    Fam::TorsoOrientation,
    Fam::SwingClearance,
    Fam::ComHeight,
    Fam::Recorded,
];

impl Fam {
    fn name(self) -> &'static str {
        match self {
            Fam::Dynamics => "dynamics",
            Fam::DynamicsKnots => "dynamics_knots",
            Fam::ContactPosition => "contact_position",
            Fam::ContactOrientation => "contact_orientation",
            Fam::ContactVelocity => "contact_velocity",
            Fam::ContactAngularVelocity => "contact_angular_velocity",
            Fam::Unilaterality => "unilaterality",
            Fam::Friction => "friction",
            Fam::Cop => "cop",
            Fam::YawMoment => "yaw_moment",
            Fam::JointPosition => "joint_position",
            Fam::JointVelocity => "joint_velocity",
            Fam::JointTorque => "joint_torque",
            Fam::TorsoOrientation => "torso_orientation",
            Fam::SwingClearance => "swing_clearance",
            Fam::ComHeight => "com_height",
            Fam::Recorded => "recorded_com_cop_dcm",
        }
    }
    fn unit(self) -> &'static str {
        match self {
            Fam::Dynamics | Fam::DynamicsKnots => "N, N·m",
            Fam::ContactPosition | Fam::Cop | Fam::SwingClearance | Fam::ComHeight => "m",
            Fam::ContactOrientation | Fam::JointPosition | Fam::TorsoOrientation => "rad",
            Fam::ContactVelocity => "m/s",
            Fam::ContactAngularVelocity | Fam::JointVelocity => "rad/s",
            Fam::Unilaterality | Fam::Friction => "N",
            Fam::YawMoment | Fam::JointTorque => "N·m",
            Fam::Recorded => "m, m/s",
        }
    }
}

/// Running worst (signed) violation of a family.
struct Acc {
    worst: f64,
    at_t: f64,
    domain: usize,
    detail: String,
    evaluated: usize,
    skipped: usize,
}

/// One point of the trajectory: a 1 ms sample or a stored knot.
struct Point<'a> {
    t: f64,
    domain: usize,
    knot: bool,
    q: &'a [f64],
    v: &'a [f64],
    a: &'a [f64],
    tau: &'a [f64],
    wrenches: &'a [[f64; 6]],
    com: [f64; 3],
    com_vel: [f64; 3],
    cop: [f64; 2],
    dcm: [f64; 2],
}

struct Checker<'p> {
    pb: &'p Problem,
    origin: String,
    g: f64,
    tol: [f64; FAMILIES.len()],
    cop_min_force: f64,
    acc: Vec<Acc>,
    data: Data<f64>,
    fext: Vec<ExternalWrench<f64>>,
    /// Actuated coordinates: (index in v, joint index in the model).
    actuated: Vec<(usize, usize)>,
    /// Name of each velocity coordinate.
    names: Vec<String>,
}

impl Checker<'_> {
    /// Records `value` (signed violation: > 0 violates) of `fam` at `p`.
    fn record(
        &mut self,
        fam: Fam,
        p: &Point<'_>,
        value: f64,
        detail: impl FnOnce() -> String,
    ) -> Result<(), CheckError> {
        if !value.is_finite() {
            return Err(CheckError::NonFinite {
                path: self.origin.clone(),
                family: fam.name(),
                t: p.t,
                detail: detail(),
            });
        }
        let a = &mut self.acc[fam as usize];
        a.evaluated += 1;
        if a.evaluated == 1 || value > a.worst {
            a.worst = value;
            a.at_t = p.t;
            a.domain = p.domain;
            a.detail = detail();
        }
        Ok(())
    }

    fn skip(&mut self, fam: Fam) {
        self.acc[fam as usize].skipped += 1;
    }

    /// Every family at `p`, whose domain's contacts are the feet `contacts`.
    fn point(&mut self, p: &Point<'_>, contacts: &[(usize, Edge)]) -> Result<(), CheckError> {
        let pb = self.pb;
        let model = &pb.model;
        self.kinematics_and_wrenches(p, &pb.domains[p.domain], contacts)?;
        // Dynamics (2.10): RNEA(q, v, a, f) = M a + C − Σ J_iᵀ f_i must equal H τ.
        self.fext.clear();
        for (k, &(c, edge)) in contacts.iter().enumerate() {
            let w = &p.wrenches[k];
            self.fext.push(ExternalWrench {
                frame: pb.feet[c].edge_frame(edge),
                wrench: Force { lin: Vec3([w[0], w[1], w[2]]), ang: Vec3([w[3], w[4], w[5]]) },
            });
        }
        let tau = rnea(model, &mut self.data, p.q, p.v, p.a, &self.fext).clone();
        let mut h_tau = vec![0.0; tau.len()];
        for (i, &(iv, _)) in self.actuated.iter().enumerate() {
            h_tau[iv] = p.tau[i];
        }
        let (mut worst, mut row) = (f64::NEG_INFINITY, 0);
        for r in 0..tau.len() {
            let e = (tau[r] - h_tau[r]).abs();
            if e.is_nan() || e > worst {
                worst = e;
                row = r;
            }
        }
        // A NaN stays the worst and is reported as such by `record`.
        let detail = format!("row {row} ({})", self.names[row]);
        self.record(Fam::Dynamics, p, worst, || detail.clone())?;
        if p.knot {
            self.record(Fam::DynamicsKnots, p, worst, || detail)?;
        }
        Ok(())
    }

    /// Every family but the dynamics.
    fn kinematics_and_wrenches(
        &mut self,
        p: &Point<'_>,
        dom: &crate::problem::Domain,
        contacts: &[(usize, Edge)],
    ) -> Result<(), CheckError> {
        let pb = self.pb;
        let model = &pb.model;
        let spec = &pb.spec;
        forward_kinematics_velocity(model, &mut self.data, p.q, p.v);
        let mu = spec.contact.mu / std::f64::consts::SQRT_2;
        let mut fz_total = 0.0;
        let mut cop_num = [0.0; 2];
        for (k, &(c, edge)) in contacts.iter().enumerate() {
            let foot = &pb.feet[c];
            // The contact point: the sole origin (flat) or the edge centre,
            // whose frame the problem adds to the model.
            let (name, at) = (foot.name.as_str(), ["sole", "heel edge", "toe edge"][edge as usize]);
            let frame = foot.edge_frame(edge);
            let x = frame_placement(model, &self.data, frame);
            let target = foot.edge_target(edge, dom.footprint_x[c]);
            let axes = ["x", "y", "z"];
            for (r, axis) in axes.iter().enumerate() {
                let e = (x.trans.0[r] - target[r]).abs();
                self.record(Fam::ContactPosition, p, e, || format!("{name} {at} {axis}"))?;
            }
            // Flat: roll, pitch and yaw zero. On an edge: roll and yaw zero
            // (the edge along the world's y), the pitch free but for the
            // rest of the sole staying above the ground: toe-up angle
            // asin(R₂₀) ≥ 0 on the heel, ≤ 0 on the toe (signed violation).
            let rpy = x.rot.to_rpy();
            let toe_up = x.rot.0[2][0].clamp(-1.0, 1.0).asin();
            for (r, what) in ["roll", "pitch", "yaw"].iter().enumerate() {
                let e = match (edge, r) {
                    (Edge::Heel, 1) => -toe_up,
                    (Edge::Toe, 1) => toe_up,
                    _ => rpy[r].abs(),
                };
                self.record(Fam::ContactOrientation, p, e, || format!("{name} {at} {what}"))?;
            }
            let vel = frame_velocity(model, &self.data, frame, ReferenceFrame::LocalWorldAligned);
            for (r, axis) in axes.iter().enumerate() {
                self.record(Fam::ContactVelocity, p, vel.lin.0[r].abs(), || format!("{name} {at} v{axis}"))?;
                if edge == Edge::Flat || r != 1 {
                    let w = vel.ang.0[r].abs();
                    self.record(Fam::ContactAngularVelocity, p, w, || format!("{name} {at} ω{axis}"))?;
                }
            }
            // Wrench constraints: force and moment about the contact point, world axes.
            let w = &p.wrenches[k];
            let (fx, fy, fz) = (w[0], w[1], w[2]);
            let min_fz = spec.contact.min_normal_force;
            self.record(Fam::Unilaterality, p, min_fz - fz, || format!("{name} f_z = {fz:.3} N (min {min_fz} N)"))?;
            let fric = fx.abs().max(fy.abs()) - mu * fz;
            self.record(Fam::Friction, p, fric, || {
                format!("{name} f = ({fx:.2}, {fy:.2}, {fz:.2}) N, μ/√2 f_z = {:.2} N", mu * fz)
            })?;
            let nz = w[5];
            let max_nz = spec.contact.max_yaw_moment;
            self.record(Fam::YawMoment, p, nz.abs() - max_nz, || format!("{name} n_z = {nz:.3} N·m (max {max_nz})"))?;
            // Per-contact CoP relative to the contact point: in the sole's
            // own axes when flat, (−n_y / f_z, n_x / f_z); on an edge, in
            // world axes (the edge is along y) and on the edge segment.
            let rt = if edge == Edge::Flat { x.rot.transpose() } else { exo_model::spatial::Mat3::identity() };
            let fl = rt.mul_vec(&Vec3([w[0], w[1], w[2]]));
            let nl = rt.mul_vec(&Vec3([w[3], w[4], w[5]]));
            if fl.0[2] >= self.cop_min_force {
                let cop = [-nl.0[1] / fl.0[2], nl.0[0] / fl.0[2]];
                let along = if edge == Edge::Flat { foot.length / 2.0 - spec.contact.cop_margin[0] } else { 0.0 };
                let half = [along, foot.width / 2.0 - spec.contact.cop_margin[1]];
                for r in 0..2 {
                    let e = cop[r].abs() - half[r];
                    self.record(Fam::Cop, p, e, || {
                        format!("{name} {at} CoP {} = {:.4} m (box ±{:.3} m)", axes[r], cop[r], half[r])
                    })?;
                }
            } else {
                self.skip(Fam::Cop);
            }
            // Global CoP (2.9): the point of the ground z = 0 about which the
            // horizontal moment of the contact wrenches vanishes.
            let o = &x.trans.0;
            fz_total += fz;
            cop_num[0] += -w[4] + o[0] * fz - o[2] * fx;
            cop_num[1] += w[3] + o[1] * fz - o[2] * fy;
        }
        // Joint limits, in actuated order.
        for i in 0..self.actuated.len() {
            let (iv, j) = self.actuated[i];
            let lim = &model.joints[j].limits;
            let name = &model.joints[j].name;
            let qi = p.q[iv];
            self.record(Fam::JointPosition, p, (lim.lower - qi).max(qi - lim.upper), || {
                format!("{name} = {qi:.4} rad, limits [{}, {}]", lim.lower, lim.upper)
            })?;
            let vi = p.v[iv];
            self.record(Fam::JointVelocity, p, vi.abs() - lim.velocity, || {
                format!("{name} v = {vi:.4} rad/s, limit {}", lim.velocity)
            })?;
            let ti = p.tau[i];
            self.record(Fam::JointTorque, p, ti.abs() - lim.effort, || {
                format!("{name} τ = {ti:.3} N·m, limit {}", lim.effort)
            })?;
        }
        let b = &spec.bounds;
        for (k, (what, r)) in
            [("roll", b.torso_roll), ("pitch", b.torso_pitch), ("yaw", b.torso_yaw)].iter().enumerate()
        {
            let x = p.q[3 + k];
            self.record(Fam::TorsoOrientation, p, (r[0] - x).max(x - r[1]), || {
                format!("torso {what} = {x:.4} rad, range {r:?}")
            })?;
        }
        if let Some(s) = dom.swing {
            let foot = &pb.feet[s];
            let x = frame_placement(model, &self.data, foot.frame);
            for (sx, sy, corner) in [
                (1.0, 1.0, "front left"),
                (1.0, -1.0, "front right"),
                (-1.0, 1.0, "back left"),
                (-1.0, -1.0, "back right"),
            ] {
                let c = x.act_point(&Vec3([sx * foot.length / 2.0, sy * foot.width / 2.0, 0.0]));
                let z = c.0[2];
                self.record(Fam::SwingClearance, p, -z, || format!("{} sole {corner} corner z = {z:.4} m", foot.name))?;
            }
        }
        let c = center_of_mass(model, &mut self.data).0;
        let cv = center_of_mass_velocity(model, &mut self.data).0;
        let h = b.com_height;
        self.record(Fam::ComHeight, p, (h[0] - c[2]).max(c[2] - h[1]), || format!("c_z = {:.4} m, range {h:?}", c[2]))?;
        // Recorded CoM (2.7), CoM velocity, DCM (2.8), CoP (2.9), at the
        // knots where they are stored: between knots the artifact
        // interpolates them, which differs from recomputing them from the
        // interpolated q, v by the interpolation error only.
        if !p.knot {
            return Ok(());
        }
        // Recorded CoM (2.7), CoM velocity, DCM (2.8), CoP (2.9).
        for r in 0..3 {
            let e = (p.com[r] - c[r]).abs();
            self.record(Fam::Recorded, p, e, || {
                format!("CoM {} recorded {:.4} m, from q {:.4} m", ["x", "y", "z"][r], p.com[r], c[r])
            })?;
            let e = (p.com_vel[r] - cv[r]).abs();
            self.record(Fam::Recorded, p, e, || {
                format!(
                    "CoM velocity {} recorded {:.4} m/s, from q, v {:.4} m/s",
                    ["x", "y", "z"][r],
                    p.com_vel[r],
                    cv[r]
                )
            })?;
        }
        let omega = (self.g / p.com[2]).sqrt();
        for r in 0..2 {
            let xi = p.com[r] + p.com_vel[r] / omega;
            let e = (p.dcm[r] - xi).abs();
            self.record(Fam::Recorded, p, e, || {
                format!("DCM {} recorded {:.4} m, from the recorded CoM {:.4} m", ["x", "y"][r], p.dcm[r], xi)
            })?;
        }
        if fz_total >= self.cop_min_force {
            for r in 0..2 {
                let cop = cop_num[r] / fz_total;
                let e = (p.cop[r] - cop).abs();
                self.record(Fam::Recorded, p, e, || {
                    format!("CoP {} recorded {:.4} m, from the wrenches {:.4} m", ["x", "y"][r], p.cop[r], cop)
                })?;
            }
        } else {
            self.skip(Fam::Recorded);
        }
        Ok(())
    }
}

/// [`check_named`] with the artifact named `<artifact>` in errors.
pub fn check(artifact: &Artifact, settings: &CheckSettings) -> Result<CheckReport, CheckError> {
    check_named(artifact, "<artifact>", settings)
}

/// Re-verifies `artifact` (named `origin` in errors) against the problem
/// and model it embeds: see the module documentation.
pub fn check_named(artifact: &Artifact, origin: &str, settings: &CheckSettings) -> Result<CheckReport, CheckError> {
    let path = origin.to_string();
    if !(settings.dt.is_finite() && settings.dt > 0.0) {
        return Err(CheckError::Settings(format!("dt = {} must be positive", settings.dt)));
    }
    artifact.validate().map_err(|source| CheckError::Invalid { path: path.clone(), source: Box::new(source) })?;
    let pb = Problem::from_texts(
        artifact.problem_toml.clone(),
        artifact.model_urdf.clone(),
        Path::new(&format!("{origin}:problem")),
        Path::new(&format!("{origin}:model")),
    )
    .map_err(|source| CheckError::Problem { path: path.clone(), source: Box::new(source) })?;
    let model = &pb.model;
    let mismatch = |message: String| CheckError::Mismatch { path: path.clone(), message };
    let h = &artifact.header;
    if h.nq != model.nq() || h.nv != model.nv() {
        return Err(mismatch(format!("nq = {}, nv = {}; the model has {} and {}", h.nq, h.nv, model.nq(), model.nv())));
    }
    // (index in v, joint id) of the actuated joints, in v order (τ's order).
    let actuated: Vec<(usize, usize)> =
        model.joints.iter().enumerate().filter(|(_, j)| !j.is_base).map(|(id, j)| (j.idx, id)).collect();
    let mut act_sorted = actuated;
    act_sorted.sort();
    if artifact.actuated != act_sorted.iter().map(|a| a.0).collect::<Vec<_>>() {
        return Err(mismatch(format!("actuated coordinates {:?} are not the model's", artifact.actuated)));
    }
    let mut names = vec![String::new(); model.nv()];
    for j in &model.joints {
        names[j.idx] = j.name.clone();
    }
    for &(iv, _) in &act_sorted {
        if artifact.joint_names[iv] != names[iv] {
            return Err(mismatch(format!(
                "coordinate {iv} is `{}` in the artifact, `{}` in the model",
                artifact.joint_names[iv], names[iv]
            )));
        }
    }
    if artifact.domains.len() != pb.domains.len() {
        return Err(mismatch(format!(
            "{} domains in the trajectory, {} in the problem",
            artifact.domains.len(),
            pb.domains.len()
        )));
    }
    let mut feet_of = Vec::new();
    for (j, (d, pd)) in artifact.domains.iter().zip(&pb.domains).enumerate() {
        if d.name != pd.spec.name {
            return Err(mismatch(format!(
                "domain {j} is `{}` in the trajectory, `{}` in the problem",
                d.name, pd.spec.name
            )));
        }
        let mut feet = Vec::new();
        for c in &d.contacts {
            let foot = pb
                .feet
                .iter()
                .position(|f| model.frames[f.frame].name == c.frame)
                .ok_or_else(|| mismatch(format!("domain `{}`: contact frame `{}` is no foot", d.name, c.frame)))?;
            let edge = Edge::of_kind(c.kind)
                .ok_or_else(|| mismatch(format!("domain `{}`: unknown contact kind {:?}", d.name, c.kind)))?;
            let expected = pd.contacts.iter().position(|&f| f == foot).map(|k| pd.edges[k]);
            if expected.is_some_and(|e| e != edge) {
                return Err(mismatch(format!(
                    "domain `{}`: contact `{}` is {:?} in the trajectory, {:?} in the problem",
                    d.name,
                    c.frame,
                    c.kind,
                    expected.expect("some")
                )));
            }
            feet.push((foot, edge));
        }
        let (mut a, mut b) = (feet.iter().map(|f| f.0).collect::<Vec<_>>(), pd.contacts.clone());
        a.sort();
        b.sort();
        if a != b {
            return Err(mismatch(format!("domain `{}`: the contacts differ from the problem's", d.name)));
        }
        feet_of.push(feet);
    }

    let weight = model.mass * -model.gravity.0[2];
    let s = settings;
    let mut tol = [0.0; FAMILIES.len()];
    for f in FAMILIES {
        tol[f as usize] = match f {
            Fam::Dynamics => s.dynamics_rel * weight,
            Fam::DynamicsKnots => s.dynamics_knots_rel * weight,
            Fam::ContactPosition => s.contact_position,
            Fam::ContactOrientation => s.contact_orientation,
            Fam::ContactVelocity => s.contact_velocity,
            Fam::ContactAngularVelocity => s.contact_angular_velocity,
            Fam::Unilaterality | Fam::Friction => s.force_rel * weight,
            Fam::Cop => s.cop,
            Fam::YawMoment => s.yaw_moment,
            Fam::JointPosition => s.joint_position,
            Fam::JointVelocity => s.joint_velocity,
            Fam::JointTorque => s.joint_torque,
            Fam::TorsoOrientation => s.torso_orientation,
            Fam::SwingClearance => s.swing_clearance,
            Fam::ComHeight => s.com_height,
            Fam::Recorded => s.recorded,
        };
    }
    let mut ck = Checker {
        pb: &pb,
        origin: path.clone(),
        g: -model.gravity.0[2],
        tol,
        cop_min_force: s.cop_min_force_rel * weight,
        acc: FAMILIES
            .iter()
            .map(|_| Acc { worst: 0.0, at_t: 0.0, domain: 0, detail: String::new(), evaluated: 0, skipped: 0 })
            .collect(),
        data: Data::new(model),
        fext: Vec::with_capacity(2),
        actuated: act_sorted,
        names,
    };

    // 1 ms samples over [0, T], T included.
    let end = artifact.duration();
    let n = (end / s.dt + 1e-9).floor() as usize;
    let mut times: Vec<f64> = (0..=n).map(|i| i as f64 * s.dt).filter(|&t| t <= end).collect();
    if times.last().is_none_or(|&t| t < end) {
        times.push(end);
    }
    let mut sample = Sample::for_artifact(artifact);
    for &t in &times {
        artifact.sample_into(t, &mut sample);
        let p = Point {
            t: sample.t,
            domain: sample.domain,
            knot: false,
            q: &sample.q,
            v: &sample.v,
            a: &sample.a,
            tau: &sample.tau,
            wrenches: &sample.wrenches,
            com: sample.com,
            com_vel: sample.com_vel,
            cop: sample.cop,
            dcm: sample.dcm,
        };
        ck.point(&p, &feet_of[p.domain])?;
    }
    for k in &artifact.knots {
        let p = Point {
            t: k.t,
            domain: k.domain as usize,
            knot: true,
            q: &k.q,
            v: &k.v,
            a: &k.a,
            tau: &k.tau,
            wrenches: &k.wrenches,
            com: k.com,
            com_vel: k.com_vel,
            cop: k.cop,
            dcm: k.dcm,
        };
        ck.point(&p, &feet_of[p.domain])?;
    }

    let families: Vec<FamilyReport> = FAMILIES
        .iter()
        .map(|&f| {
            let a = &ck.acc[f as usize];
            let tolerance = ck.tol[f as usize];
            let max = if a.evaluated == 0 { 0.0 } else { a.worst.max(0.0) };
            let detail = if a.evaluated == 0 {
                "not evaluated (no such constraint in this trajectory)".to_string()
            } else if a.worst < 0.0 {
                format!("satisfied; smallest margin {:.3e} at {}", -a.worst, a.detail)
            } else {
                a.detail.clone()
            };
            FamilyReport {
                family: f.name().to_string(),
                unit: f.unit().to_string(),
                max,
                tolerance,
                ok: max <= tolerance,
                at_t: a.at_t,
                domain: artifact.domains.get(a.domain).map_or(String::new(), |d| d.name.clone()),
                detail,
                evaluated: a.evaluated,
                skipped: a.skipped,
            }
        })
        .collect();
    Ok(CheckReport {
        feasible: families.iter().all(|f| f.ok),
        samples: times.len() + artifact.knots.len(),
        knots: artifact.knots.len(),
        families,
    })
}

impl CheckReport {
    /// The family named `name`.
    pub fn family(&self, name: &str) -> Option<&FamilyReport> {
        self.families.iter().find(|f| f.family == name)
    }

    /// Names of the families outside their tolerance.
    pub fn failing(&self) -> Vec<&str> {
        self.families.iter().filter(|f| !f.ok).map(|f| f.family.as_str()).collect()
    }

    /// One JSON object: `feasible`, `samples`, `knots` and `families`, an
    /// object keyed by family name with `max`, `tolerance`, `unit`, `ok`,
    /// `at_t`, `domain`, `detail`, `evaluated`, `skipped`.
    pub fn to_json(&self) -> serde_json::Value {
        let mut fams = serde_json::Map::new();
        for f in &self.families {
            fams.insert(
                f.family.clone(),
                serde_json::json!({
                    "max": f.max,
                    "tolerance": f.tolerance,
                    "unit": f.unit,
                    "ok": f.ok,
                    "at_t": f.at_t,
                    "domain": f.domain,
                    "detail": f.detail,
                    "evaluated": f.evaluated,
                    "skipped": f.skipped,
                }),
            );
        }
        serde_json::json!({
            "feasible": self.feasible,
            "samples": self.samples,
            "knots": self.knots,
            "families": fams,
        })
    }

    /// A table, one line per family, then the verdict.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:<26} {:>11} {:>11} {:<7} {:<4} {:>9} {:<8} where",
            "family", "max", "tolerance", "unit", "ok", "t [s]", "domain"
        );
        for f in &self.families {
            let _ = writeln!(
                s,
                "{:<26} {:>11.3e} {:>11.3e} {:<7} {:<4} {:>9.4} {:<8} {}{}",
                f.family,
                f.max,
                f.tolerance,
                f.unit,
                if f.ok { "ok" } else { "FAIL" },
                f.at_t,
                f.domain,
                f.detail,
                if f.skipped > 0 { format!(" ({} skipped)", f.skipped) } else { String::new() }
            );
        }
        let _ = writeln!(
            s,
            "{}: {} points checked ({} knots)",
            if self.feasible { "feasible" } else { "NOT feasible" },
            self.samples,
            self.knots
        );
        s
    }
}

/// `exo-opt check <artifact> [--json]`: reads the artifact, checks it with
/// the default settings, prints the table (or one JSON object) on stdout,
/// and returns whether it is feasible.
pub fn run_check(path: &Path, json: bool) -> anyhow::Result<bool> {
    let artifact = Artifact::read(path).map_err(|e| CheckError::Read(Box::new(e)))?;
    let report = check_named(&artifact, &path.display().to_string(), &CheckSettings::default())?;
    if json {
        println!("{}", report.to_json());
    } else {
        print!("{}", report.to_text());
    }
    Ok(report.feasible)
}
