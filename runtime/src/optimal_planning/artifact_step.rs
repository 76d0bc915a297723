//! The planner's nominal step from a flat-foot trajectory artifact
//! (`exo_model::artifact`, `docs/artifact-format.md`).
//!
//! Optimal Planning needs, per step, what the thesis calls
//! `χ⁰ = 𝓕𝓚∘𝒯(0)`, `χᶠ = 𝓕𝓚∘𝒯(T_nom)` (4.5), the duration `T_nom`, the LIP
//! natural frequency `ω` (2.17) and the support polygon `SP` (4.14). They are
//! read off the knots of the **cyclic single-support domain** of the
//! artifact (the domain flagged `cyclic` with exactly one contact; `CS` in
//! `problems/flatfoot.toml`), the step that is looped by symmetrization
//! (thesis (2.12e)):
//!
//! * **support-foot frame**: origin at the centre of the domain's support
//!   polygon, axes the world's. The artifact's polygon of a flat single
//!   support is the stance sole rectangle, centred on the sole frame and
//!   held flat with the world's axes (as `exo-opt` writes it), so this is
//!   the stance sole frame of the design notes (on the ground under the
//!   support foot, X forward, Y left). The polygon must be an axis-aligned
//!   rectangle (4.14); anything else is an error;
//! * `c_z`: the time average of the CoM height over the domain's knots
//!   (trapezoidal rule on the knot times, midpoint knots included), and
//!   `ω = √(g / c_z)` (2.17);
//! * `T_nom`: the domain's duration;
//! * `χ⁰`, `χᶠ`: CoM x-y position minus the foot-frame origin, and CoM x-y
//!   velocity, at the domain's first and last knots;
//! * `SP`: the support polygon in the foot frame, shrunk on each side by the
//!   `[contact] cop_margin = [along the sole, across the sole]` (m) of the
//!   embedded problem description: the box the CoP of the nominal
//!   trajectory was constrained to (thesis §2.2.2: "the CoP is always
//!   constrained to lie within a box smaller than the actual support
//!   polygon"). Without that key the polygon is used as it is;
//! * `L_max = 1`: the artifact carries no Virtual-Guide path yet, so the path
//!   abscissa is normalized (`η̇ = σ̇ T_nom`).
//!
//! [`load_artifact_step`] then runs the start-of-exercise check (§4.1.1): the
//! step must be LIP-feasible over `T_nom` for the planner's discretization.
//! Every error names the file.

use std::path::Path;

use exo_model::artifact::{Artifact, ArtifactError};

use super::free_final_time::{FreeFinalTimePlanner, PlannerSettings};
use super::{Interval, NominalStep, PlanningError, SupportPolygon};
use crate::lip::{AxisState, LipState, natural_frequency};

/// Why no nominal step could be taken from an artifact. Every variant names
/// the file (`path`).
#[derive(Debug, thiserror::Error)]
pub enum ArtifactStepError {
    /// The artifact could not be read (missing, truncated, corrupted, …);
    /// the message of [`ArtifactError`] names the file (and includes its
    /// cause, so it is not chained as a source).
    #[error("{0}")]
    Read(ArtifactError),
    /// No domain is both cyclic and in single support.
    #[error(
        "{path}: no cyclic single-support domain (a domain flagged cyclic with exactly one contact, e.g. CS) \
         to take the nominal step from; the domains are: {domains}"
    )]
    NoCyclicSingleSupport {
        /// The artifact.
        path: String,
        /// `name (contacts, cyclic)` of every domain.
        domains: String,
    },
    /// The chosen domain cannot give a nominal step.
    #[error("{path}: domain {index} `{name}`: {what}")]
    Domain {
        /// The artifact.
        path: String,
        /// Index of the domain.
        index: usize,
        /// Name of the domain.
        name: String,
        /// What is wrong.
        what: String,
    },
    /// The embedded problem description has an unusable `[contact] cop_margin`.
    #[error("{path}: embedded problem description: {what}")]
    Problem {
        /// The artifact.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// The step fails the start-of-exercise check of §4.1.1.
    #[error("{path}: the nominal step of domain `{name}` fails the start-of-exercise check: {verdict}; {step}")]
    Infeasible {
        /// The artifact.
        path: String,
        /// Name of the domain.
        name: String,
        /// The planner's verdict.
        verdict: PlanningError,
        /// The extracted step (ω, c_z, T_nom, χ⁰, χᶠ, polygon), for the message.
        step: String,
    },
}

fn fmt4(x: &[f64; 4]) -> String {
    format!("({:.4}, {:.4}, {:.4}, {:.4})", x[0], x[1], x[2], x[3])
}

/// The nominal step taken from an artifact, with where it comes from.
#[derive(Clone, Debug, PartialEq)]
pub struct ArtifactStep {
    /// Index of the cyclic single-support domain.
    pub domain_index: usize,
    /// Its name (e.g. `CS`).
    pub domain_name: String,
    /// Its contact frame (the stance sole).
    pub stance_frame: String,
    /// Knots of the domain (mesh and midpoint).
    pub knots: usize,
    /// Mean CoM height `c_z` (m).
    pub com_height: f64,
    /// World x-y of the support-foot frame origin (m).
    pub foot_origin: [f64; 2],
    /// The artifact's support polygon in the foot frame, before the margin.
    pub footprint: SupportPolygon,
    /// The margin applied on each side, `[x, y]` (m).
    pub cop_margin: [f64; 2],
    /// True when the margin comes from the embedded problem's
    /// `[contact] cop_margin` (false: no such key, margin 0).
    pub margin_from_problem: bool,
    /// The planner's nominal step.
    pub step: NominalStep,
}

/// `[contact] cop_margin` of the embedded problem description, if present.
fn cop_margin(artifact: &Artifact, path: &str) -> Result<Option<[f64; 2]>, ArtifactStepError> {
    let err = |what: String| ArtifactStepError::Problem { path: path.to_string(), what };
    let table: toml::Table = artifact.problem_toml.parse().map_err(|e| err(format!("not valid TOML: {e}")))?;
    let Some(contact) = table.get("contact") else { return Ok(None) };
    let Some(margin) = contact.as_table().ok_or_else(|| err("`contact` is not a table".into()))?.get("cop_margin")
    else {
        return Ok(None);
    };
    let bad = || err(format!("`contact.cop_margin` = {margin} is not two finite non-negative numbers"));
    let values = margin.as_array().filter(|a| a.len() == 2).ok_or_else(bad)?;
    let mut m = [0.0; 2];
    for (m, v) in m.iter_mut().zip(values) {
        *m = v.as_float().or_else(|| v.as_integer().map(|i| i as f64)).ok_or_else(bad)?;
        if !(m.is_finite() && *m >= 0.0) {
            return Err(bad());
        }
    }
    Ok(Some(m))
}

/// Extracts the nominal step from `artifact` (see the module docs); `path`
/// names the artifact in errors. No feasibility check: see
/// [`load_artifact_step`].
pub fn nominal_step_from_artifact(artifact: &Artifact, path: &str) -> Result<ArtifactStep, ArtifactStepError> {
    let Some((index, domain)) = artifact.domains.iter().enumerate().find(|(_, d)| d.cyclic && d.contacts.len() == 1)
    else {
        let domains = artifact
            .domains
            .iter()
            .map(|d| {
                let contacts: Vec<&str> = d.contacts.iter().map(|c| c.frame.as_str()).collect();
                format!("{} ({}{})", d.name, contacts.join(" + "), if d.cyclic { ", cyclic" } else { "" })
            })
            .collect::<Vec<_>>()
            .join(", ");
        return Err(ArtifactStepError::NoCyclicSingleSupport { path: path.to_string(), domains });
    };
    let fail =
        |what: String| ArtifactStepError::Domain { path: path.to_string(), index, name: domain.name.clone(), what };

    // Support polygon: an axis-aligned rectangle (4.14).
    let poly = &domain.support_polygon;
    if poly.len() < 3 {
        return Err(fail(format!(
            "the support polygon has {} vertices; a rectangular footprint (thesis (4.14)) is needed",
            poly.len()
        )));
    }
    let lo = [0, 1].map(|a| poly.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min));
    let hi = [0, 1].map(|a| poly.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max));
    let box_area = (hi[0] - lo[0]) * (hi[1] - lo[1]);
    let area = 0.5
        * (0..poly.len())
            .map(|i| {
                let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum::<f64>();
    if !(box_area > 0.0 && area >= (1.0 - 1e-9) * box_area) {
        return Err(fail(format!(
            "the support polygon {poly:?} is not an axis-aligned rectangle (its area {area:.6} m² is not that \
             of its bounding box, {box_area:.6} m²); the planner needs a rectangular footprint (thesis (4.14))"
        )));
    }
    let origin = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    let footprint = SupportPolygon {
        x: Interval { lo: lo[0] - origin[0], hi: hi[0] - origin[0] },
        y: Interval { lo: lo[1] - origin[1], hi: hi[1] - origin[1] },
    };

    let margin = cop_margin(artifact, path)?;
    let m = margin.unwrap_or([0.0; 2]);
    let shrink = |b: Interval, m: f64| Interval::new(b.lo + m, b.hi - m);
    let polygon = match (shrink(footprint.x, m[0]), shrink(footprint.y, m[1])) {
        (Ok(x), Ok(y)) => SupportPolygon { x, y },
        _ => {
            return Err(ArtifactStepError::Problem {
                path: path.to_string(),
                what: format!(
                    "`contact.cop_margin` = {m:?} leaves no CoP area in the {:.4} m × {:.4} m support polygon of \
                     domain `{}`",
                    footprint.x.width(),
                    footprint.y.width(),
                    domain.name
                ),
            });
        }
    };

    // The domain's knots (contiguous, sorted by t, at least two: checked by the reader).
    let knots: Vec<_> = artifact.knots.iter().filter(|k| k.domain as usize == index).collect();
    let (Some(first), Some(last)) = (knots.first(), knots.last()) else {
        return Err(fail("the domain has no knots".into()));
    };
    let span = last.t - first.t;
    if span.is_nan() || span <= 0.0 {
        return Err(fail(format!("its knots span {span} s")));
    }
    // Time average of c_z, trapezoidal rule on the knot times.
    let integral: f64 = knots.windows(2).map(|w| 0.5 * (w[1].t - w[0].t) * (w[0].com[2] + w[1].com[2])).sum();
    let com_height = integral / span;
    let Some(omega) = natural_frequency(com_height) else {
        return Err(fail(format!(
            "the mean CoM height {com_height} m is not positive: no LIP natural frequency (thesis (2.17))"
        )));
    };
    let state = |k: &exo_model::artifact::Knot| {
        LipState::new(
            AxisState::new(k.com[0] - origin[0], k.com_vel[0]),
            AxisState::new(k.com[1] - origin[1], k.com_vel[1]),
        )
    };
    let step = NominalStep {
        omega,
        polygon,
        initial: state(first),
        terminal: state(last),
        duration: domain.duration,
        path_length: 1.0,
    };
    step.validate().map_err(|e| fail(e.to_string()))?;
    Ok(ArtifactStep {
        domain_index: index,
        domain_name: domain.name.clone(),
        stance_frame: domain.contacts[0].frame.clone(),
        knots: knots.len(),
        com_height,
        foot_origin: origin,
        footprint,
        cop_margin: m,
        margin_from_problem: margin.is_some(),
        step,
    })
}

/// Reads the artifact at `path`, extracts its nominal step
/// ([`nominal_step_from_artifact`]) and runs the start-of-exercise check of
/// §4.1.1 with `settings` (Problem 4.1 must be feasible over `T_nom`).
pub fn load_artifact_step(path: &Path, settings: &PlannerSettings) -> Result<ArtifactStep, ArtifactStepError> {
    let artifact = Artifact::read(path).map_err(ArtifactStepError::Read)?;
    let name = path.display().to_string();
    let extracted = nominal_step_from_artifact(&artifact, &name)?;
    if let Err(verdict) = FreeFinalTimePlanner::new(extracted.step, *settings) {
        let s = &extracted.step;
        let flat = |x: &LipState| fmt4(&[x.x.pos, x.x.vel, x.y.pos, x.y.vel]);
        let step = format!(
            "omega = {:.4} rad/s (mean CoM height {:.4} m), T_nom = {} s, CoM (x, vx, y, vy) from {} to {} \
             (m, m/s, support-foot frame), polygon x in [{:.4}, {:.4}] m, y in [{:.4}, {:.4}] m",
            s.omega,
            extracted.com_height,
            s.duration,
            flat(&s.initial),
            flat(&s.terminal),
            s.polygon.x.lo,
            s.polygon.x.hi,
            s.polygon.y.lo,
            s.polygon.y.hi
        );
        return Err(ArtifactStepError::Infeasible { path: name, name: extracted.domain_name, verdict, step });
    }
    Ok(extracted)
}

/// The planner's step for single-support segment `k` of a walk (any single-support domain,
/// mirrored and moved as the segment is), as [`nominal_step_from_artifact`] reads the cyclic
/// one: the support-foot frame at the centre of the segment's support polygon (world axes), the
/// polygon shrunk by the problem's `[contact] cop_margin` (`margin`), `ω` from the mean CoM
/// height over the segment (`samples` instants, trapezoidal rule), `χ⁰`, `χᶠ` the CoM x-y and
/// its velocity at the segment's ends, `T_nom` its duration, `L_max = path_length`.
/// Returns the step and the frame's world x-y origin. `scratch` is a reference of the walk
/// ([`crate::playback::Playback::reference`]); nothing is allocated.
pub fn nominal_step_of_segment(
    pb: &crate::playback::Playback,
    k: usize,
    margin: [f64; 2],
    path_length: f64,
    samples: usize,
    scratch: &mut crate::playback::Reference,
) -> Result<(NominalStep, [f64; 2]), PlanningError> {
    let seg = pb.segments()[k];
    let poly = &pb.artifact().domains[seg.domain].support_polygon;
    if poly.len() < 3 {
        return Err(PlanningError::InvalidInput("the segment's support polygon is not a rectangle"));
    }
    // The segment's polygon, mirrored and moved (as Playback::support_polygon, without allocating).
    let map = |p: [f64; 2]| [p[0] + seg.x_offset, if seg.mirrored { -p[1] } else { p[1] }];
    let lo = [0, 1].map(|a| poly.iter().map(|&p| map(p)[a]).fold(f64::INFINITY, f64::min));
    let hi = [0, 1].map(|a| poly.iter().map(|&p| map(p)[a]).fold(f64::NEG_INFINITY, f64::max));
    let origin = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    let polygon = SupportPolygon {
        x: Interval::new(lo[0] - origin[0] + margin[0], hi[0] - origin[0] - margin[0])?,
        y: Interval::new(lo[1] - origin[1] + margin[1], hi[1] - origin[1] - margin[1])?,
    };
    let n = samples.max(2);
    let mut integral = 0.0;
    let mut prev = None;
    for i in 0..=n {
        let t = seg.duration * i as f64 / n as f64;
        pb.sample_segment_into(k, t, scratch);
        if let Some(z) = prev {
            integral += 0.5 * (z + scratch.com[2]) * seg.duration / n as f64;
        }
        prev = Some(scratch.com[2]);
    }
    let omega = natural_frequency(integral / seg.duration)
        .ok_or(PlanningError::InvalidInput("the mean CoM height is not positive"))?;
    let mut state = |t: f64| {
        pb.sample_segment_into(k, t, scratch);
        LipState::new(
            AxisState::new(scratch.com[0] - origin[0], scratch.com_vel[0]),
            AxisState::new(scratch.com[1] - origin[1], scratch.com_vel[1]),
        )
    };
    let step = NominalStep {
        omega,
        polygon,
        initial: state(0.0),
        terminal: state(seg.duration),
        duration: seg.duration,
        path_length,
    };
    step.validate()?;
    Ok((step, origin))
}

/// `[contact] cop_margin` of the artifact's embedded problem, `[0, 0]` without it; `path` names
/// the artifact in errors.
pub fn problem_cop_margin(artifact: &Artifact, path: &str) -> Result<[f64; 2], ArtifactStepError> {
    Ok(cop_margin(artifact, path)?.unwrap_or([0.0; 2]))
}
