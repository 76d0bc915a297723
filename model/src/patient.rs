//! Patient-tailored reference model builder (design notes, "Reference model").
//!
//! Builds the rigid-body model of a patient strapped into an Atalante-class
//! self-balanced exoskeleton (thesis §1.2.1, §2.1.2): a floating `back` and,
//! per leg, the revolute joints hip frontal (X), hip transverse (Z), hip
//! sagittal (Y), knee (Y), ankle sagittal (Y) and the Henke ankle axis (X
//! tilted upward about Y), then a flat rectangular foot plate with a force
//! sensor at each corner.
//!
//! Inputs are data, not code:
//! - a patient file ([`PatientSpec`]): mass, height, measured thigh and shin
//!   lengths, optional per-segment overrides, and the path of
//! - an exoskeleton file ([`ExoskeletonSpec`]): every exoskeleton segment
//!   (mass, CoM, inertia), joint origins and limits, hip width, sole plate.
//!
//! The patient's segments come from the published anthropometric table
//! [`DE_LEVA_1996_MALE`] (de Leva 1996), scaled by the patient's mass and
//! height, with the thigh and shank lengths replaced by the measured ones
//! (the exoskeleton's thighs and shins are adjusted to the same lengths, so
//! the knee and ankle axes align with the patient's). The patient is a set
//! of rigid bodies fixed to the exoskeleton (thesis §2.1.3): head, trunk and
//! arms are lumped into `back`, each thigh, shank and foot into the
//! exoskeleton's thigh, shin and foot, with the combined inertia computed by
//! the parallel-axis theorem.
//!
//! Two URDFs are produced ([`build_urdfs`]): patient + exoskeleton, and the
//! exoskeleton alone (same kinematics and names, robot masses only: the
//! robot-only model M_R, C_R of the swing-leg gravity compensation, thesis
//! (3.9)). Output is deterministic (fixed number formatting, fixed order).
//!
//! Nothing here is specific to one machine beyond the topology: dimensions
//! and masses come from the TOML files.

use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

// ------------------------------------------------------------------ errors --

/// Errors of loading, validating and building a patient model. Each names
/// the file and, where it applies, the field.
#[derive(Debug, thiserror::Error)]
pub enum PatientError {
    /// A file could not be read (missing, unreadable).
    #[error("cannot read {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML, or a value has the wrong type.
    #[error("{}:{line}: malformed TOML: {message}", path.display())]
    Malformed { path: PathBuf, line: usize, message: String },
    /// A field (or override key) that the format does not define.
    #[error("{}:{line}: unknown field `{field}`", path.display())]
    UnknownField {
        path: PathBuf,
        field: String,
        /// 1-based line, 0 when not known (e.g. an override key).
        line: usize,
    },
    /// A required field is absent.
    #[error("{}:{line}: missing field `{field}`", path.display())]
    MissingField { path: PathBuf, field: String, line: usize },
    /// A value is out of its domain (non-positive mass or length, inertia
    /// not positive definite, limits reversed, ...).
    #[error("{}: field `{field}`: {message}", path.display())]
    InvalidValue { path: PathBuf, field: String, message: String },
    /// Values that are each valid but do not fit together (a measured
    /// length outside the exoskeleton's adjustment range, overridden masses
    /// exceeding the patient's, ...).
    #[error("{}: inconsistent `{field}`: {message}", path.display())]
    Inconsistent { path: PathBuf, field: String, message: String },
    /// An output file could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

// ------------------------------------------------------------ input specs --

/// Override of one segment's inertial parameters. Frames: the link frame the
/// segment belongs to (for a bilateral key without `left_`/`right_`, the
/// values are those of the left side and are mirrored for the right).
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SegmentOverride {
    /// Mass [kg].
    pub mass: Option<f64>,
    /// Centre of mass [m] in the link frame.
    pub com: Option<[f64; 3]>,
    /// Inertia about the CoM [kg·m²]: `[ixx, iyy, izz, ixy, ixz, iyz]`.
    pub inertia: Option<[f64; 6]>,
}

/// A patient file (e.g. `problems/atalante/patient.toml`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PatientSpec {
    /// Model name: outputs are `<name>.urdf` and `<name>_robot.urdf`.
    pub name: String,
    /// Exoskeleton description, relative to the patient file.
    pub exoskeleton: PathBuf,
    /// Patient body mass [kg].
    pub mass: f64,
    /// Patient stature [m].
    pub height: f64,
    /// Measured hip-joint-centre to knee-joint-centre length [m].
    pub thigh_length: f64,
    /// Measured knee-joint-centre to lateral-malleolus length [m].
    pub shin_length: f64,
    /// Overrides of patient segments, keyed by [`PATIENT_SEGMENTS`] name
    /// (leg and arm segments optionally prefixed `left_`/`right_`).
    #[serde(default)]
    pub patient_overrides: BTreeMap<String, SegmentOverride>,
    /// Overrides of exoskeleton links, keyed by [`EXO_LINKS`] name (leg
    /// links optionally prefixed `left_`/`right_`).
    #[serde(default)]
    pub exoskeleton_overrides: BTreeMap<String, SegmentOverride>,
    /// The file this was read from (set by [`load_patient`]; used in error
    /// messages and in the generated header).
    #[serde(skip)]
    pub source: PathBuf,
}

/// Inertia of a solid shape about its CoM, or an explicit tensor.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum InertiaSpec {
    /// Solid cuboid of size `[sx, sy, sz]` [m].
    Box([f64; 3]),
    /// Solid cylinder.
    Cylinder {
        radius: f64,
        length: f64,
        /// `"x"`, `"y"` or `"z"`.
        axis: String,
    },
    /// `[ixx, iyy, izz, ixy, ixz, iyz]` [kg·m²] about the CoM.
    Tensor([f64; 6]),
}

/// A rigid exoskeleton link (fixed geometry).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RigidLinkSpec {
    pub mass: f64,
    /// CoM [m] in the link frame (left side for leg links).
    pub com: [f64; 3],
    pub inertia: InertiaSpec,
}

/// A length-adjustable exoskeleton link (thigh, shin): its length is the
/// patient's measured one.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AdjustableLinkSpec {
    pub mass: f64,
    /// CoM (x, y) [m] in the link frame (left side).
    pub com_offset: [f64; 2],
    /// CoM depth below the proximal joint as a fraction of the length.
    pub com_fraction: f64,
    /// Cross-section (x, y) [m] of the solid box along the length.
    pub section: [f64; 2],
    /// Adjustment range [min, max] of the length [m].
    pub length_range: [f64; 2],
}

/// The exoskeleton's links.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExoLinksSpec {
    pub back: RigidLinkSpec,
    pub hip_frontal_link: RigidLinkSpec,
    pub hip_transverse_link: RigidLinkSpec,
    pub thigh: AdjustableLinkSpec,
    pub shin: AdjustableLinkSpec,
    pub ankle_link: RigidLinkSpec,
    pub foot: RigidLinkSpec,
}

/// A joint's drive: the motor's rotor and the gearbox between it and the joint. Written to the
/// URDF as a `<transmission>`; its reflected inertia `rotor_inertia · gear_ratio²` adds to the
/// joint's diagonal of M(q) ([`crate::model::Joint::armature`]).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActuatorSpec {
    /// Rotor inertia about its axis [kg m²].
    pub rotor_inertia: f64,
    /// Gear ratio (motor turns per joint turn).
    pub gear_ratio: f64,
}

/// A revolute joint with a data-given origin (w.r.t. the parent link).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    pub origin: [f64; 3],
    pub lower: f64,
    pub upper: f64,
    pub effort: f64,
    pub velocity: f64,
    /// The drive (none: a joint without reflected inertia).
    #[serde(default)]
    pub actuator: Option<ActuatorSpec>,
}

/// A revolute joint whose origin follows from the patient's lengths.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LimitSpec {
    pub lower: f64,
    pub upper: f64,
    pub effort: f64,
    pub velocity: f64,
    /// The drive (none: a joint without reflected inertia).
    #[serde(default)]
    pub actuator: Option<ActuatorSpec>,
}

/// The exoskeleton's joints (left leg; the right is mirrored).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExoJointsSpec {
    /// Origin w.r.t. the back; `hip_width / 2` is added to y.
    pub hip_frontal: JointSpec,
    pub hip_transverse: JointSpec,
    pub hip_sagittal: JointSpec,
    /// Origin (0, 0, -thigh length).
    pub knee: LimitSpec,
    /// Origin (0, 0, -shin length).
    pub ankle_sagittal: LimitSpec,
    pub ankle_henke: JointSpec,
}

/// The sole plate.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SoleSpec {
    /// Along X [m].
    pub length: f64,
    /// Along Y [m].
    pub width: f64,
    /// Height of the plate's collision box above the sole [m].
    pub plate_thickness: f64,
    /// Centre of the sole's bottom surface w.r.t. the ankle sagittal joint
    /// (left foot) [m].
    pub center: [f64; 3],
}

/// An exoskeleton file (e.g. `problems/atalante/exoskeleton.toml`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExoskeletonSpec {
    /// Free-text description.
    pub name: String,
    /// Distance between the left and right hip joint centres [m].
    pub hip_width: f64,
    /// Henke axis: X tilted upward about Y by this angle [deg].
    pub henke_tilt_deg: f64,
    /// Patient statures the frame fits [m].
    pub patient_height_range: [f64; 2],
    /// Heaviest patient allowed [kg].
    pub patient_mass_max: f64,
    /// IMU position w.r.t. the back frame [m].
    pub back_imu: [f64; 3],
    pub links: ExoLinksSpec,
    pub joints: ExoJointsSpec,
    pub sole: SoleSpec,
    /// The file this was read from (set by [`load_patient`]).
    #[serde(skip)]
    pub source: PathBuf,
}

// ------------------------------------------------------ anthropometrics --

/// One row of an anthropometric table: all positions and radii are
/// fractions of the segment length, measured from the table's proximal
/// endpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnthropometricSegment {
    /// Segment name (also its override key).
    pub name: &'static str,
    /// Endpoints defining the length, proximal first.
    pub endpoints: &'static str,
    /// Mean segment length of the reference subjects [m].
    pub length: f64,
    /// Fraction of the body mass.
    pub mass_fraction: f64,
    /// CoM distance from the proximal endpoint / length.
    pub com_fraction: f64,
    /// Radius of gyration about the sagittal (antero-posterior) axis / length.
    pub r_sagittal: f64,
    /// Radius of gyration about the transverse (medio-lateral) axis / length.
    pub r_transverse: f64,
    /// Radius of gyration about the longitudinal axis / length.
    pub r_longitudinal: f64,
}

/// Stature of de Leva's male reference subjects [m] (mean, 1.741 m; mass
/// 73.0 kg): segment lengths not measured on the patient are scaled by
/// `height / DE_LEVA_1996_MALE_STATURE`.
pub const DE_LEVA_1996_MALE_STATURE: f64 = 1.741;

/// Segment inertia parameters of adult males, P. de Leva, "Adjustments to
/// Zatsiorsky-Seluyanov's segment inertia parameters", *Journal of
/// Biomechanics* 29(9):1223-1230, 1996, Table 4 (males). Head = head + neck
/// (vertex to cervicale); trunk from cervicale to the mid-hip (midpoint of the
/// hip joint centres); shank from the knee joint centre to the lateral
/// malleolus; foot from the heel to the tip of the longest toe. Mass
/// fractions sum to 1 (head + trunk + 2 × each limb segment).
pub const DE_LEVA_1996_MALE: [AnthropometricSegment; 8] = [
    seg("head_neck", "vertex-cervicale", 0.2429, 0.0694, 0.5002, 0.303, 0.315, 0.261),
    seg("trunk", "cervicale-mid-hip", 0.6033, 0.4346, 0.5138, 0.328, 0.306, 0.169),
    seg("upper_arm", "shoulder-elbow joint centres", 0.2817, 0.0271, 0.5772, 0.285, 0.269, 0.158),
    seg("forearm", "elbow-wrist joint centres", 0.2689, 0.0162, 0.4574, 0.276, 0.265, 0.121),
    seg("hand", "wrist joint centre-3rd metacarpale", 0.0862, 0.0061, 0.7900, 0.628, 0.513, 0.401),
    seg("thigh", "hip-knee joint centres", 0.4222, 0.1416, 0.4095, 0.329, 0.329, 0.149),
    seg("shank", "knee joint centre-lateral malleolus", 0.4340, 0.0433, 0.4459, 0.255, 0.249, 0.103),
    seg("foot", "heel-toe tip", 0.2581, 0.0137, 0.4415, 0.257, 0.245, 0.124),
];

#[allow(clippy::too_many_arguments)]
const fn seg(
    name: &'static str,
    endpoints: &'static str,
    length: f64,
    mass_fraction: f64,
    com_fraction: f64,
    r_sagittal: f64,
    r_transverse: f64,
    r_longitudinal: f64,
) -> AnthropometricSegment {
    AnthropometricSegment {
        name,
        endpoints,
        length,
        mass_fraction,
        com_fraction,
        r_sagittal,
        r_transverse,
        r_longitudinal,
    }
}

/// Height of the shoulder joint centres above the hip joint centres, as a
/// fraction of stature: shoulder 0.818 H minus greater trochanter 0.530 H
/// (Drillis & Contini 1966 segment proportions, as reproduced in D. A.
/// Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed.,
/// Wiley 2009, Fig. 4.1).
pub const SHOULDER_ABOVE_HIP_FRACTION: f64 = 0.818 - 0.530;
/// Half the distance between the shoulder joint centres, as a fraction of
/// stature: half the shoulder width 0.259 H (Winter 2009, Fig. 4.1); the
/// arms hang vertically along the trunk at this lateral distance.
pub const SHOULDER_HALF_WIDTH_FRACTION: f64 = 0.259 / 2.0;
/// Height of the ankle joint above the sole, as a fraction of stature
/// (Winter 2009, Fig. 4.1: 0.039 H). The foot's CoM is taken at half of it
/// below the ankle joint (estimate).
pub const ANKLE_HEIGHT_FRACTION: f64 = 0.039;
/// Position of the ankle joint along the foot, from the heel, as a fraction
/// of the foot length (estimate: the malleoli lie above the rear quarter of
/// the foot).
pub const ANKLE_FROM_HEEL_FRACTION: f64 = 0.22;

/// Names of the patient segments (override keys).
pub const PATIENT_SEGMENTS: [&str; 8] =
    ["head_neck", "trunk", "upper_arm", "forearm", "hand", "thigh", "shank", "foot"];

/// Names of the exoskeleton links (override keys; all but `back` may be
/// prefixed `left_`/`right_`).
pub const EXO_LINKS: [&str; 7] =
    ["back", "hip_frontal_link", "hip_transverse_link", "thigh", "shin", "ankle_link", "foot"];

/// Sides, left first; the left leg is at +Y.
pub const SIDES: [&str; 2] = ["left", "right"];

// ----------------------------------------------------------- rigid bodies --

/// Inertial parameters of one body in its link frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Mass [kg].
    pub mass: f64,
    /// CoM [m] in the link frame.
    pub com: Vector3<f64>,
    /// Inertia about the CoM [kg·m²], link axes.
    pub inertia: Matrix3<f64>,
}

impl Body {
    /// The body mirrored through the link frame's XZ plane.
    pub fn mirrored(&self) -> Body {
        let s = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
        Body { mass: self.mass, com: s * self.com, inertia: s * self.inertia * s }
    }

    /// The rigid union of bodies (parallel-axis theorem about the combined
    /// CoM).
    pub fn combine(bodies: &[Body]) -> Body {
        let mass: f64 = bodies.iter().map(|b| b.mass).sum();
        let com = bodies.iter().fold(Vector3::zeros(), |acc, b| acc + b.com * b.mass) / mass;
        let inertia = bodies.iter().fold(Matrix3::zeros(), |acc, b| {
            let d = b.com - com;
            acc + b.inertia + (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * b.mass
        });
        Body { mass, com, inertia }
    }
}

fn tensor(i: [f64; 6]) -> Matrix3<f64> {
    let [ixx, iyy, izz, ixy, ixz, iyz] = i;
    Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz)
}

fn box_inertia(m: f64, s: [f64; 3]) -> Matrix3<f64> {
    let [x, y, z] = [s[0] * s[0], s[1] * s[1], s[2] * s[2]];
    Matrix3::from_diagonal(&Vector3::new(y + z, x + z, x + y)) * (m / 12.0)
}

/// Checks that an inertia tensor is symmetric positive definite and satisfies
/// the triangle inequality on its principal moments.
pub fn check_inertia(i: &Matrix3<f64>) -> Result<(), String> {
    if i.iter().any(|v| !v.is_finite()) {
        return Err("inertia is not finite".into());
    }
    if (i - i.transpose()).abs().max() > 1e-12 * i.abs().max() {
        return Err("inertia is not symmetric".into());
    }
    let eig = i.symmetric_eigen().eigenvalues;
    let (a, b, c) = (eig[0], eig[1], eig[2]);
    if a <= 0.0 || b <= 0.0 || c <= 0.0 {
        return Err(format!("inertia is not positive definite (principal moments {a:.3e}, {b:.3e}, {c:.3e})"));
    }
    let tol = 1e-12 * (a + b + c);
    if a + b < c - tol || a + c < b - tol || b + c < a - tol {
        return Err(format!("principal moments {a:.3e}, {b:.3e}, {c:.3e} violate the triangle inequality"));
    }
    Ok(())
}

// ----------------------------------------------------------------- loading --

fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

fn backticked(message: &str, prefix: &str) -> Option<String> {
    let rest = message.trim_start().strip_prefix(prefix)?;
    let rest = rest.trim_start().strip_prefix('`')?;
    Some(rest.split('`').next()?.to_string())
}

fn parse_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, PatientError> {
    let text =
        std::fs::read_to_string(path).map_err(|source| PatientError::Read { path: path.to_path_buf(), source })?;
    toml::from_str(&text).map_err(|e| {
        let line = e.span().map_or(0, |s| line_of(&text, s.start));
        let message = e.message().trim().to_string();
        let path = path.to_path_buf();
        if let Some(field) = backticked(&message, "unknown field") {
            PatientError::UnknownField { path, field, line }
        } else if let Some(field) = backticked(&message, "missing field") {
            PatientError::MissingField { path, field, line }
        } else {
            PatientError::Malformed { path, line, message }
        }
    })
}

/// Loads a patient file and the exoskeleton file it names, and validates
/// both (every value and override key is checked here, so that
/// [`build_urdfs`] only fails on inputs built in code).
pub fn load_patient(path: &Path) -> Result<(PatientSpec, ExoskeletonSpec), PatientError> {
    let mut patient: PatientSpec = parse_toml(path)?;
    patient.source = path.to_path_buf();
    let exo_path = path.parent().unwrap_or_else(|| Path::new("")).join(&patient.exoskeleton);
    let mut exo: ExoskeletonSpec = parse_toml(&exo_path)?;
    exo.source = exo_path;
    validate_exo(&exo)?;
    validate_patient(&patient, &exo)?;
    Ok((patient, exo))
}

fn invalid(path: &Path, field: impl Into<String>, message: impl Into<String>) -> PatientError {
    PatientError::InvalidValue { path: path.to_path_buf(), field: field.into(), message: message.into() }
}

fn inconsistent(path: &Path, field: impl Into<String>, message: impl Into<String>) -> PatientError {
    PatientError::Inconsistent { path: path.to_path_buf(), field: field.into(), message: message.into() }
}

fn positive(path: &Path, field: &str, v: f64) -> Result<(), PatientError> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(invalid(path, field, format!("must be positive, got {v}"))) }
}

fn finite(path: &Path, field: &str, v: &[f64]) -> Result<(), PatientError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(invalid(path, field, format!("must be finite, got {v:?}")))
    }
}

fn range(path: &Path, field: &str, r: [f64; 2]) -> Result<(), PatientError> {
    positive(path, field, r[0])?;
    positive(path, field, r[1])?;
    if r[0] > r[1] {
        return Err(invalid(path, field, format!("range {r:?} is reversed")));
    }
    Ok(())
}

fn inertia_of(path: &Path, field: &str, mass: f64, spec: &InertiaSpec) -> Result<Matrix3<f64>, PatientError> {
    let i = match spec {
        InertiaSpec::Box(s) => {
            for (k, v) in s.iter().enumerate() {
                positive(path, &format!("{field}.box[{k}]"), *v)?;
            }
            box_inertia(mass, *s)
        }
        InertiaSpec::Cylinder { radius, length, axis } => {
            positive(path, &format!("{field}.cylinder.radius"), *radius)?;
            positive(path, &format!("{field}.cylinder.length"), *length)?;
            let along = mass * radius * radius / 2.0;
            let across = mass * (3.0 * radius * radius + length * length) / 12.0;
            let d = match axis.as_str() {
                "x" => Vector3::new(along, across, across),
                "y" => Vector3::new(across, along, across),
                "z" => Vector3::new(across, across, along),
                other => {
                    return Err(invalid(
                        path,
                        format!("{field}.cylinder.axis"),
                        format!("must be \"x\", \"y\" or \"z\", got {other:?}"),
                    ));
                }
            };
            Matrix3::from_diagonal(&d)
        }
        InertiaSpec::Tensor(t) => {
            finite(path, &format!("{field}.tensor"), t)?;
            tensor(*t)
        }
    };
    check_inertia(&i).map_err(|m| invalid(path, field, m))?;
    Ok(i)
}

fn check_limits(path: &Path, field: &str, l: &LimitSpec) -> Result<(), PatientError> {
    finite(path, &format!("{field}.lower"), &[l.lower])?;
    finite(path, &format!("{field}.upper"), &[l.upper])?;
    if l.lower > 0.0 || l.upper < 0.0 || l.lower >= l.upper {
        return Err(invalid(
            path,
            field,
            format!(
                "limits [{}, {}] must satisfy lower <= 0 <= upper, lower < upper (q = 0 is the straight stance)",
                l.lower, l.upper
            ),
        ));
    }
    positive(path, &format!("{field}.effort"), l.effort)?;
    positive(path, &format!("{field}.velocity"), l.velocity)?;
    if let Some(a) = &l.actuator {
        finite(path, &format!("{field}.actuator.rotor_inertia"), &[a.rotor_inertia])?;
        if a.rotor_inertia < 0.0 {
            return Err(invalid(path, format!("{field}.actuator.rotor_inertia"), "must be >= 0"));
        }
        positive(path, &format!("{field}.actuator.gear_ratio"), a.gear_ratio)?;
        let reflected = a.rotor_inertia * a.gear_ratio * a.gear_ratio;
        if !reflected.is_finite() {
            return Err(invalid(
                path,
                format!("{field}.actuator"),
                "the reflected inertia rotor_inertia × gear_ratio² overflows",
            ));
        }
    }
    Ok(())
}

fn limits_of(j: &JointSpec) -> LimitSpec {
    LimitSpec { lower: j.lower, upper: j.upper, effort: j.effort, velocity: j.velocity, actuator: j.actuator }
}

fn validate_exo(exo: &ExoskeletonSpec) -> Result<(), PatientError> {
    let p = exo.source.as_path();
    positive(p, "hip_width", exo.hip_width)?;
    finite(p, "henke_tilt_deg", &[exo.henke_tilt_deg])?;
    if !(0.0..90.0).contains(&exo.henke_tilt_deg) {
        return Err(invalid(p, "henke_tilt_deg", "must be in [0, 90)"));
    }
    range(p, "patient_height_range", exo.patient_height_range)?;
    positive(p, "patient_mass_max", exo.patient_mass_max)?;
    finite(p, "back_imu", &exo.back_imu)?;
    let l = &exo.links;
    for (name, r) in [
        ("back", &l.back),
        ("hip_frontal_link", &l.hip_frontal_link),
        ("hip_transverse_link", &l.hip_transverse_link),
        ("ankle_link", &l.ankle_link),
        ("foot", &l.foot),
    ] {
        let f = format!("links.{name}");
        positive(p, &format!("{f}.mass"), r.mass)?;
        finite(p, &format!("{f}.com"), &r.com)?;
        inertia_of(p, &format!("{f}.inertia"), r.mass, &r.inertia)?;
    }
    for (name, a) in [("thigh", &l.thigh), ("shin", &l.shin)] {
        let f = format!("links.{name}");
        positive(p, &format!("{f}.mass"), a.mass)?;
        finite(p, &format!("{f}.com_offset"), &a.com_offset)?;
        if !(a.com_fraction.is_finite() && (0.0..=1.0).contains(&a.com_fraction)) {
            return Err(invalid(p, format!("{f}.com_fraction"), "must be in [0, 1]"));
        }
        positive(p, &format!("{f}.section[0]"), a.section[0])?;
        positive(p, &format!("{f}.section[1]"), a.section[1])?;
        range(p, &format!("{f}.length_range"), a.length_range)?;
    }
    let j = &exo.joints;
    for (name, js) in [
        ("hip_frontal", &j.hip_frontal),
        ("hip_transverse", &j.hip_transverse),
        ("hip_sagittal", &j.hip_sagittal),
        ("ankle_henke", &j.ankle_henke),
    ] {
        finite(p, &format!("joints.{name}.origin"), &js.origin)?;
        check_limits(p, &format!("joints.{name}"), &limits_of(js))?;
    }
    check_limits(p, "joints.knee", &j.knee)?;
    check_limits(p, "joints.ankle_sagittal", &j.ankle_sagittal)?;
    positive(p, "sole.length", exo.sole.length)?;
    positive(p, "sole.width", exo.sole.width)?;
    positive(p, "sole.plate_thickness", exo.sole.plate_thickness)?;
    finite(p, "sole.center", &exo.sole.center)?;
    Ok(())
}

/// Splits an override key into (side, base name).
fn split_side(key: &str) -> (Option<&'static str>, &str) {
    for s in SIDES {
        if let Some(rest) = key.strip_prefix(s).and_then(|r| r.strip_prefix('_')) {
            return (Some(s), rest);
        }
    }
    (None, key)
}

fn check_override(p: &Path, field: &str, o: &SegmentOverride) -> Result<(), PatientError> {
    if let Some(m) = o.mass {
        positive(p, &format!("{field}.mass"), m)?;
    }
    if let Some(c) = o.com {
        finite(p, &format!("{field}.com"), &c)?;
    }
    if let Some(i) = o.inertia {
        finite(p, &format!("{field}.inertia"), &i)?;
        check_inertia(&tensor(i)).map_err(|m| invalid(p, format!("{field}.inertia"), m))?;
    }
    Ok(())
}

fn validate_patient(patient: &PatientSpec, exo: &ExoskeletonSpec) -> Result<(), PatientError> {
    let p = patient.source.as_path();
    if patient.name.is_empty() || !patient.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
        return Err(invalid(
            p,
            "name",
            format!("{:?} must be non-empty ASCII letters, digits, '_' or '-'", patient.name),
        ));
    }
    positive(p, "mass", patient.mass)?;
    positive(p, "height", patient.height)?;
    positive(p, "thigh_length", patient.thigh_length)?;
    positive(p, "shin_length", patient.shin_length)?;
    if patient.mass > exo.patient_mass_max {
        return Err(inconsistent(
            p,
            "mass",
            format!(
                "{} kg exceeds the exoskeleton's patient_mass_max {} kg ({})",
                patient.mass,
                exo.patient_mass_max,
                exo.source.display()
            ),
        ));
    }
    let [h0, h1] = exo.patient_height_range;
    if patient.height < h0 || patient.height > h1 {
        return Err(inconsistent(
            p,
            "height",
            format!(
                "{} m is outside the exoskeleton's patient_height_range [{h0}, {h1}] ({})",
                patient.height,
                exo.source.display()
            ),
        ));
    }
    for (field, len, link) in [
        ("thigh_length", patient.thigh_length, &exo.links.thigh),
        ("shin_length", patient.shin_length, &exo.links.shin),
    ] {
        let [a, b] = link.length_range;
        if len < a || len > b {
            return Err(inconsistent(
                p,
                field,
                format!("{len} m is outside the exoskeleton's adjustment range [{a}, {b}] ({})", exo.source.display()),
            ));
        }
        // de Leva's thigh and shank are each ~0.24-0.25 of stature; allow a
        // generous ±35 % around that before calling the measure a typo.
        let ratio = len / patient.height;
        if !(0.16..=0.34).contains(&ratio) {
            return Err(inconsistent(
                p,
                field,
                format!("{len} m is {ratio:.3} of the height {} m (expected 0.16-0.34)", patient.height),
            ));
        }
    }
    // Below the hip: thigh + shank + ankle height must leave room for the
    // trunk and head (hip height is ~0.53 of stature).
    let leg = patient.thigh_length + patient.shin_length + ANKLE_HEIGHT_FRACTION * patient.height;
    if leg > 0.65 * patient.height {
        return Err(inconsistent(
            p,
            "thigh_length",
            format!("thigh + shin + ankle height = {leg:.3} m exceeds 0.65 of the height {} m", patient.height),
        ));
    }
    for (key, o) in &patient.patient_overrides {
        let (side, base) = split_side(key);
        let bilateral = !matches!(base, "head_neck" | "trunk");
        if !PATIENT_SEGMENTS.contains(&base) || (side.is_some() && !bilateral) {
            return Err(PatientError::UnknownField {
                path: p.to_path_buf(),
                field: format!("patient_overrides.{key}"),
                line: 0,
            });
        }
        check_override(p, &format!("patient_overrides.{key}"), o)?;
    }
    for (key, o) in &patient.exoskeleton_overrides {
        let (side, base) = split_side(key);
        if !EXO_LINKS.contains(&base) || (side.is_some() && base == "back") {
            return Err(PatientError::UnknownField {
                path: p.to_path_buf(),
                field: format!("exoskeleton_overrides.{key}"),
                line: 0,
            });
        }
        check_override(p, &format!("exoskeleton_overrides.{key}"), o)?;
    }
    Ok(())
}

// ---------------------------------------------------------------- building --

/// One patient segment of the built model.
#[derive(Debug, Clone, PartialEq)]
pub struct PatientSegment {
    /// Segment name, e.g. `trunk`, `left_thigh`.
    pub name: String,
    /// URDF link it is lumped into, e.g. `back`, `left_thigh`.
    pub link: String,
    /// Inertial parameters in that link's frame.
    pub body: Body,
}

/// The two generated URDFs.
#[derive(Debug, Clone, PartialEq)]
pub struct BuiltModel {
    /// Model name (`<name>.urdf`, `<name>_robot.urdf`).
    pub name: String,
    /// Patient + exoskeleton.
    pub full_urdf: String,
    /// Exoskeleton alone (robot-only model of thesis (3.9)).
    pub robot_urdf: String,
}

/// Where each patient segment sits and how it is oriented, for the left side.
struct Placement {
    /// Side-resolved segment name and link.
    name: String,
    link: String,
    side: Option<&'static str>,
    /// Table row.
    row: AnthropometricSegment,
    /// Segment length used on this patient [m].
    length: f64,
    /// CoM in the link frame (left side).
    com: Vector3<f64>,
    /// Radii of gyration / length about the link's X, Y, Z axes.
    radii: [f64; 3],
}

fn placements(patient: &PatientSpec, exo: &ExoskeletonSpec) -> Vec<Placement> {
    let h = patient.height;
    let scale = h / DE_LEVA_1996_MALE_STATURE;
    let row = |n: &str| *DE_LEVA_1996_MALE.iter().find(|r| r.name == n).expect("table row");
    let (head, trunk, ua, fa, hand) = (row("head_neck"), row("trunk"), row("upper_arm"), row("forearm"), row("hand"));
    let (thigh, shank, foot) = (row("thigh"), row("shank"), row("foot"));
    // Upright segments: longitudinal axis = Z, sagittal axis = X, transverse = Y.
    let upright = |r: &AnthropometricSegment| [r.r_sagittal, r.r_transverse, r.r_longitudinal];
    let l_trunk = trunk.length * scale;
    let l_head = head.length * scale;
    let (l_ua, l_fa, l_hand) = (ua.length * scale, fa.length * scale, hand.length * scale);
    let l_foot = foot.length * scale;
    let shoulder_z = SHOULDER_ABOVE_HIP_FRACTION * h;
    let shoulder_y = SHOULDER_HALF_WIDTH_FRACTION * h;
    let mut out = vec![
        Placement {
            name: "head_neck".into(),
            link: "back".into(),
            side: None,
            row: head,
            length: l_head,
            // Trunk (mid-hip to cervicale) then head from the vertex down.
            com: Vector3::new(0.0, 0.0, l_trunk + l_head * (1.0 - head.com_fraction)),
            radii: upright(&head),
        },
        Placement {
            name: "trunk".into(),
            link: "back".into(),
            side: None,
            row: trunk,
            length: l_trunk,
            // The back frame is the mid-hip; the CoM is measured from cervicale.
            com: Vector3::new(0.0, 0.0, l_trunk * (1.0 - trunk.com_fraction)),
            radii: upright(&trunk),
        },
    ];
    // Ankle frame to foot (Henke) frame: subtract the Henke joint origin.
    let henke = Vector3::from(exo.joints.ankle_henke.origin);
    for side in SIDES {
        let arm = |r: AnthropometricSegment, length: f64, top: f64| Placement {
            name: format!("{side}_{}", r.name),
            link: "back".into(),
            side: Some(side),
            row: r,
            length,
            com: Vector3::new(0.0, shoulder_y, top - length * r.com_fraction),
            radii: upright(&r),
        };
        out.push(arm(ua, l_ua, shoulder_z));
        out.push(arm(fa, l_fa, shoulder_z - l_ua));
        out.push(arm(hand, l_hand, shoulder_z - l_ua - l_fa));
        out.push(Placement {
            name: format!("{side}_thigh"),
            link: format!("{side}_thigh"),
            side: Some(side),
            row: thigh,
            length: patient.thigh_length,
            com: Vector3::new(0.0, 0.0, -patient.thigh_length * thigh.com_fraction),
            radii: upright(&thigh),
        });
        out.push(Placement {
            name: format!("{side}_shank"),
            link: format!("{side}_shin"),
            side: Some(side),
            row: shank,
            length: patient.shin_length,
            com: Vector3::new(0.0, 0.0, -patient.shin_length * shank.com_fraction),
            radii: upright(&shank),
        });
        // Foot: longitudinal axis = X (heel to toe), transverse = Y, and the
        // remaining (vertical) axis takes the sagittal radius.
        out.push(Placement {
            name: format!("{side}_foot"),
            link: format!("{side}_foot"),
            side: Some(side),
            row: foot,
            length: l_foot,
            com: Vector3::new(
                l_foot * (foot.com_fraction - ANKLE_FROM_HEEL_FRACTION),
                0.0,
                -0.5 * ANKLE_HEIGHT_FRACTION * h,
            ) - henke,
            radii: [foot.r_longitudinal, foot.r_transverse, foot.r_sagittal],
        });
    }
    out
}

/// Override lookup: side-specific key first (taken literally), then the
/// bilateral key (left-side values, mirrored for the right).
fn find_override<'a>(
    map: &'a BTreeMap<String, SegmentOverride>,
    base: &str,
    side: Option<&str>,
) -> Option<(&'a SegmentOverride, bool)> {
    if let Some(s) = side
        && let Some(o) = map.get(&format!("{s}_{base}"))
    {
        return Some((o, true));
    }
    map.get(base).map(|o| (o, false))
}

/// Applies an override to a body given in left-side convention; returns the
/// body in the side's own frame.
fn apply_override(left_body: Body, side: Option<&str>, o: Option<(&SegmentOverride, bool)>) -> Body {
    let mirror = side == Some("right");
    let mut b = if mirror { left_body.mirrored() } else { left_body };
    if let Some((o, literal)) = o {
        let conv = |v: Vector3<f64>| {
            if mirror && !literal { Vector3::new(v.x, -v.y, v.z) } else { v }
        };
        if let Some(m) = o.mass {
            // Keep the radii of gyration: inertia scales with mass.
            b.inertia *= m / b.mass;
            b.mass = m;
        }
        if let Some(c) = o.com {
            b.com = conv(Vector3::from(c));
        }
        if let Some(i) = o.inertia {
            let t = Body { mass: 1.0, com: Vector3::zeros(), inertia: tensor(i) };
            b.inertia = if mirror && !literal { t.mirrored().inertia } else { t.inertia };
        }
    }
    b
}

/// The patient's segments (14 bodies), each in the frame of the link it is
/// lumped into. Masses come from [`DE_LEVA_1996_MALE`] × patient mass; an
/// overridden mass is kept and the other segments are rescaled so that the
/// segments still sum to the patient's mass (the weighed mass is more
/// reliable than the table).
pub fn patient_segments(patient: &PatientSpec, exo: &ExoskeletonSpec) -> Result<Vec<PatientSegment>, PatientError> {
    validate_exo(exo)?;
    validate_patient(patient, exo)?;
    let p = patient.source.as_path();
    let places = placements(patient, exo);
    let ovr: Vec<_> = places.iter().map(|pl| find_override(&patient.patient_overrides, pl.row.name, pl.side)).collect();
    let fixed: f64 = ovr.iter().filter_map(|o| o.and_then(|(o, _)| o.mass)).sum();
    let free_fraction: f64 = places
        .iter()
        .zip(&ovr)
        .filter(|(_, o)| o.and_then(|(o, _)| o.mass).is_none())
        .map(|(pl, _)| pl.row.mass_fraction)
        .sum();
    let rest = patient.mass - fixed;
    if (free_fraction > 0.0 && rest <= 0.0) || (free_fraction == 0.0 && (rest.abs() > 1e-9 * patient.mass)) {
        return Err(inconsistent(
            p,
            "patient_overrides",
            format!(
                "overridden segment masses sum to {fixed} kg, incompatible with the patient's mass {} kg",
                patient.mass
            ),
        ));
    }
    let mut out = Vec::with_capacity(places.len());
    for (pl, o) in places.iter().zip(ovr) {
        let mass = match o.and_then(|(o, _)| o.mass) {
            Some(m) => m,
            None => rest * pl.row.mass_fraction / free_fraction,
        };
        let r = pl.radii.map(|r| r * pl.length);
        let left = Body {
            mass,
            com: pl.com,
            inertia: Matrix3::from_diagonal(&Vector3::new(r[0] * r[0], r[1] * r[1], r[2] * r[2])) * mass,
        };
        let body = apply_override(left, pl.side, o);
        check_inertia(&body.inertia).map_err(|m| invalid(p, format!("patient_overrides.{}", pl.name), m))?;
        out.push(PatientSegment { name: pl.name.clone(), link: pl.link.clone(), body });
    }
    Ok(out)
}

/// One revolute joint of the built model.
struct Revolute {
    name: String,
    parent: String,
    child: String,
    origin: Vector3<f64>,
    axis: Vector3<f64>,
    limits: LimitSpec,
}

/// The exoskeleton links, kinematics and frames, independent of the patient
/// masses except for the adjusted lengths.
struct Skeleton {
    /// (link name, exoskeleton body) in emission order.
    links: Vec<(String, Body)>,
    joints: Vec<Revolute>,
}

fn skeleton(patient: &PatientSpec, exo: &ExoskeletonSpec) -> Result<Skeleton, PatientError> {
    let p = patient.source.as_path();
    let l = &exo.links;
    let j = &exo.joints;
    let rigid = |r: &RigidLinkSpec| -> Result<Body, PatientError> {
        Ok(Body {
            mass: r.mass,
            com: Vector3::from(r.com),
            inertia: inertia_of(&exo.source, "links", r.mass, &r.inertia)?,
        })
    };
    let adjustable = |a: &AdjustableLinkSpec, length: f64| Body {
        mass: a.mass,
        com: Vector3::new(a.com_offset[0], a.com_offset[1], -a.com_fraction * length),
        inertia: box_inertia(a.mass, [a.section[0], a.section[1], length]),
    };
    let tilt = exo.henke_tilt_deg.to_radians();
    let (x, y, z) = (Vector3::x(), Vector3::y(), Vector3::z());
    let henke_axis = Vector3::new(tilt.cos(), 0.0, tilt.sin());
    let with_override = |name: &str, base: &str, side: Option<&str>, left: Body| -> Result<Body, PatientError> {
        let b = apply_override(left, side, find_override(&patient.exoskeleton_overrides, base, side));
        check_inertia(&b.inertia).map_err(|m| invalid(p, format!("exoskeleton_overrides.{name}"), m))?;
        Ok(b)
    };
    let mut links = vec![("back".to_string(), with_override("back", "back", None, rigid(&l.back)?)?)];
    let mut joints = Vec::new();
    let half = exo.hip_width / 2.0;
    for side in SIDES {
        let chain = [
            (
                "hip_frontal",
                "hip_frontal_link",
                rigid(&l.hip_frontal_link)?,
                Vector3::from(j.hip_frontal.origin) + Vector3::new(0.0, half, 0.0),
                x,
                limits_of(&j.hip_frontal),
            ),
            (
                "hip_transverse",
                "hip_transverse_link",
                rigid(&l.hip_transverse_link)?,
                Vector3::from(j.hip_transverse.origin),
                z,
                limits_of(&j.hip_transverse),
            ),
            (
                "hip_sagittal",
                "thigh",
                adjustable(&l.thigh, patient.thigh_length),
                Vector3::from(j.hip_sagittal.origin),
                y,
                limits_of(&j.hip_sagittal),
            ),
            (
                "knee",
                "shin",
                adjustable(&l.shin, patient.shin_length),
                Vector3::new(0.0, 0.0, -patient.thigh_length),
                y,
                j.knee.clone(),
            ),
            (
                "ankle_sagittal",
                "ankle_link",
                rigid(&l.ankle_link)?,
                Vector3::new(0.0, 0.0, -patient.shin_length),
                y,
                j.ankle_sagittal.clone(),
            ),
            (
                "ankle_henke",
                "foot",
                rigid(&l.foot)?,
                Vector3::from(j.ankle_henke.origin),
                henke_axis,
                limits_of(&j.ankle_henke),
            ),
        ];
        let mut parent = "back".to_string();
        for (joint, link, body, origin, axis, limits) in chain {
            let child = format!("{side}_{link}");
            let mirror = side == "right";
            let origin = if mirror { Vector3::new(origin.x, -origin.y, origin.z) } else { origin };
            // Under the mirror through XZ an axis (pseudovector) a maps to
            // -S a; with the same axis direction on both legs the right
            // joint's angle is the left's times sign = a · (-S a).
            let mirrored_axis = -Vector3::new(axis.x, -axis.y, axis.z);
            let sign = if mirror { axis.dot(&mirrored_axis).signum() } else { 1.0 };
            let limits =
                if sign < 0.0 { LimitSpec { lower: -limits.upper, upper: -limits.lower, ..limits } } else { limits };
            links.push((child.clone(), with_override(&child, link, Some(side), body)?));
            joints.push(Revolute {
                name: format!("{side}_{joint}"),
                parent: parent.clone(),
                child: child.clone(),
                origin,
                axis,
                limits,
            });
            parent = child;
        }
    }
    Ok(Skeleton { links, joints })
}

/// Formats a number deterministically: 9 decimals, trailing zeros trimmed,
/// no negative zero.
fn num(x: f64) -> String {
    let s = format!("{x:.9}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    match s {
        "-0" | "" => "0".to_string(),
        s => s.to_string(),
    }
}

/// [`num`], or the shortest round-trip exponent form when 9 decimals would move `x` by more
/// than 1e-6 relative: for the values that must not round to 0 (a mass, a gear ratio of 1e-300).
fn num_exact(x: f64) -> String {
    let s = num(x);
    if s.parse::<f64>().is_ok_and(|y| (y - x).abs() <= 1e-6 * x.abs()) { s } else { format!("{x:e}") }
}

fn vec3(v: &Vector3<f64>) -> String {
    format!("{} {} {}", num(v.x), num(v.y), num(v.z))
}

fn emit(
    out: &mut String,
    name: &str,
    header: &str,
    skel: &Skeleton,
    bodies: &BTreeMap<String, Body>,
    exo: &ExoskeletonSpec,
) {
    let s = &exo.sole;
    let _ = writeln!(out, "<!-- {header} -->");
    let _ = writeln!(out, "<robot name=\"{name}\" xmlns:drake=\"http://drake.mit.edu\">");
    let frame = |out: &mut String, link: &str, parent: &str, xyz: Vector3<f64>| {
        let _ = writeln!(out, "  <joint name=\"{link}_joint\" type=\"fixed\">");
        let _ = writeln!(out, "    <origin xyz=\"{}\" rpy=\"0 0 0\"/>", vec3(&xyz));
        let _ = writeln!(out, "    <parent link=\"{parent}\"/>");
        let _ = writeln!(out, "    <child link=\"{link}\"/>");
        let _ = writeln!(out, "  </joint>");
        let _ = writeln!(out, "  <link name=\"{link}\"/>");
    };
    let link = |out: &mut String, name: &str| {
        let b = &bodies[name];
        let i = &b.inertia;
        let _ = writeln!(out, "  <link name=\"{name}\">");
        let _ = writeln!(out, "    <inertial>");
        let _ = writeln!(out, "      <origin xyz=\"{}\" rpy=\"0 0 0\"/>", vec3(&b.com));
        let _ = writeln!(out, "      <mass value=\"{}\"/>", num_exact(b.mass));
        let _ = writeln!(
            out,
            "      <inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/>",
            num(i[(0, 0)]),
            num(i[(0, 1)]),
            num(i[(0, 2)]),
            num(i[(1, 1)]),
            num(i[(1, 2)]),
            num(i[(2, 2)])
        );
        let _ = writeln!(out, "    </inertial>");
        if let Some(side) = name.strip_suffix("_foot") {
            let c = sole_in_foot(exo, side);
            let _ = writeln!(out, "    <collision>");
            let _ = writeln!(
                out,
                "      <origin xyz=\"{}\" rpy=\"0 0 0\"/>",
                vec3(&(c + Vector3::new(0.0, 0.0, s.plate_thickness / 2.0)))
            );
            let _ = writeln!(
                out,
                "      <geometry><box size=\"{} {} {}\"/></geometry>",
                num(s.length),
                num(s.width),
                num(s.plate_thickness)
            );
            let _ = writeln!(out, "    </collision>");
        }
        let _ = writeln!(out, "  </link>");
    };
    link(out, "back");
    frame(out, "back_imu", "back", Vector3::from(exo.back_imu));
    for jt in &skel.joints {
        let l = &jt.limits;
        let _ = writeln!(out, "  <joint name=\"{}\" type=\"revolute\">", jt.name);
        let _ = writeln!(out, "    <origin xyz=\"{}\" rpy=\"0 0 0\"/>", vec3(&jt.origin));
        let _ = writeln!(out, "    <parent link=\"{}\"/>", jt.parent);
        let _ = writeln!(out, "    <child link=\"{}\"/>", jt.child);
        let _ = writeln!(out, "    <axis xyz=\"{}\"/>", vec3(&jt.axis));
        let _ = writeln!(
            out,
            "    <limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/>",
            num(l.lower),
            num(l.upper),
            num(l.effort),
            num(l.velocity)
        );
        let _ = writeln!(out, "  </joint>");
        link(out, &jt.child);
        if let Some(side) = jt.child.strip_suffix("_foot") {
            let foot = jt.child.as_str();
            let c = sole_in_foot(exo, side);
            frame(out, &format!("{side}_sole"), foot, c);
            let (hl, hw) = (s.length / 2.0, s.width / 2.0);
            for (corner, dx, dy) in
                [("front_left", hl, hw), ("front_right", hl, -hw), ("back_left", -hl, hw), ("back_right", -hl, -hw)]
            {
                frame(out, &format!("{side}_sole_{corner}"), foot, c + Vector3::new(dx, dy, 0.0));
            }
        }
    }
    for jt in &skel.joints {
        if let Some(a) = &jt.limits.actuator {
            let _ = writeln!(out, "  <transmission name=\"{}_transmission\">", jt.name);
            let _ = writeln!(out, "    <type>transmission_interface/SimpleTransmission</type>");
            let _ = writeln!(out, "    <joint name=\"{}\"/>", jt.name);
            let _ = writeln!(out, "    <actuator name=\"{}_motor\">", jt.name);
            let _ = writeln!(out, "      <mechanicalReduction>{}</mechanicalReduction>", num_exact(a.gear_ratio));
            let _ = writeln!(out, "      <drake:rotor_inertia value=\"{}\"/>", num_exact(a.rotor_inertia));
            let _ = writeln!(out, "    </actuator>");
            let _ = writeln!(out, "  </transmission>");
        }
    }
    let _ = writeln!(out, "</robot>");
}

/// Sole centre in the foot (Henke joint) frame of `side`.
fn sole_in_foot(exo: &ExoskeletonSpec, side: &str) -> Vector3<f64> {
    let c = Vector3::from(exo.sole.center) - Vector3::from(exo.joints.ankle_henke.origin);
    if side == "right" { Vector3::new(c.x, -c.y, c.z) } else { c }
}

fn file_label(p: &Path) -> String {
    p.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_else(|| p.display().to_string())
}

/// Builds both URDFs. Validates its inputs again (they may be built in code),
/// so it fails with the same errors as [`load_patient`].
pub fn build_urdfs(patient: &PatientSpec, exo: &ExoskeletonSpec) -> Result<BuiltModel, PatientError> {
    let segments = patient_segments(patient, exo)?;
    let skel = skeleton(patient, exo)?;
    let robot: BTreeMap<String, Body> = skel.links.iter().cloned().collect();
    let mut full = BTreeMap::new();
    for (name, body) in &skel.links {
        let mut parts = vec![*body];
        parts.extend(segments.iter().filter(|s| &s.link == name).map(|s| s.body));
        let b = Body::combine(&parts);
        check_inertia(&b.inertia).map_err(|m| invalid(&patient.source, format!("combined link {name}"), m))?;
        full.insert(name.clone(), b);
    }
    let from = format!("{} (exoskeleton: {})", file_label(&patient.source), patient.exoskeleton.display());
    let hdr = |what: &str| {
        format!(
            "Generated by exo-model (exo_model::patient::build_urdfs) from {from}: {what}. \
             Do not edit by hand: edit the TOML files and regenerate."
        )
    };
    let robot_name = format!("{}_robot", patient.name);
    let mut full_urdf = String::new();
    emit(&mut full_urdf, &patient.name, &hdr("patient + exoskeleton"), &skel, &full, exo);
    let mut robot_urdf = String::new();
    emit(&mut robot_urdf, &robot_name, &hdr("exoskeleton alone (robot-only model, thesis (3.9))"), &skel, &robot, exo);
    Ok(BuiltModel { name: patient.name.clone(), full_urdf, robot_urdf })
}

fn write_atomic(path: &Path, text: &str) -> Result<(), PatientError> {
    let err = |source| PatientError::Write { path: path.to_path_buf(), source };
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    let tmp = dir.join(format!(".{}.tmp{}", file_label(path), std::process::id()));
    let result = (|| {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(err)
}

/// Writes `<dir>/<name>.urdf` and `<dir>/<name>_robot.urdf` (creating `dir`),
/// each atomically (temporary file in `dir`, then rename). Returns the paths.
pub fn write_urdfs(built: &BuiltModel, dir: &Path) -> Result<Vec<PathBuf>, PatientError> {
    std::fs::create_dir_all(dir).map_err(|source| PatientError::Write { path: dir.to_path_buf(), source })?;
    let full = dir.join(format!("{}.urdf", built.name));
    let robot = dir.join(format!("{}_robot.urdf", built.name));
    write_atomic(&full, &built.full_urdf)?;
    write_atomic(&robot, &built.robot_urdf)?;
    Ok(vec![full, robot])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn de_leva_fractions_sum_to_one() {
        let s: f64 = DE_LEVA_1996_MALE
            .iter()
            .map(|r| {
                let bilateral = !matches!(r.name, "head_neck" | "trunk");
                r.mass_fraction * if bilateral { 2.0 } else { 1.0 }
            })
            .sum();
        assert!((s - 1.0).abs() < 1e-12, "{s}");
    }

    #[test]
    fn combine_parallel_axis() {
        // Two point-like masses 1 m apart along X: I_yy = I_zz = 2 * 1 * 0.5².
        let pm = |x: f64| Body { mass: 1.0, com: Vector3::new(x, 0.0, 0.0), inertia: Matrix3::identity() * 1e-9 };
        let b = Body::combine(&[pm(-0.5), pm(0.5)]);
        assert!((b.mass - 2.0).abs() < 1e-15);
        assert!(b.com.norm() < 1e-15);
        assert!((b.inertia[(1, 1)] - 0.5).abs() < 1e-8);
        assert!((b.inertia[(2, 2)] - 0.5).abs() < 1e-8);
        assert!(b.inertia[(0, 0)] < 1e-8);
    }

    #[test]
    fn inertia_checks_reject_bad_tensors() {
        assert!(check_inertia(&box_inertia(1.0, [0.1, 0.2, 0.3])).is_ok());
        assert!(check_inertia(&tensor([1.0, 1.0, -1.0, 0.0, 0.0, 0.0])).is_err());
        assert!(check_inertia(&tensor([1.0, 1.0, 3.0, 0.0, 0.0, 0.0])).is_err());
    }

    #[test]
    fn mirror_flips_y_products() {
        let b = Body { mass: 1.0, com: Vector3::new(1.0, 2.0, 3.0), inertia: tensor([1.0, 1.0, 1.0, 0.1, 0.2, 0.3]) };
        let m = b.mirrored();
        assert_eq!(m.com, Vector3::new(1.0, -2.0, 3.0));
        assert_eq!(m.inertia[(0, 1)], -0.1);
        assert_eq!(m.inertia[(0, 2)], 0.2);
        assert_eq!(m.inertia[(1, 2)], -0.3);
    }

    #[test]
    fn number_format_is_stable() {
        assert_eq!(num(0.5), "0.5");
        assert_eq!(num(-1e-12), "0");
        assert_eq!(num(80.0), "80");
        assert_eq!(num(-0.123456789012), "-0.123456789");
    }

    #[test]
    fn override_key_sides() {
        assert_eq!(split_side("left_thigh"), (Some("left"), "thigh"));
        assert_eq!(split_side("right_foot"), (Some("right"), "foot"));
        assert_eq!(split_side("trunk"), (None, "trunk"));
    }
}
