//! Synthetic artifacts for tests and examples (not for production use): a
//! small valid artifact whose q, v, a, τ and CoM follow known polynomials,
//! so that interpolation can be checked exactly.

use super::{
    Artifact, Contact, ContactKind, Domain, Duals, FORMAT_VERSION, Header, Knot, MirrorSpec, Transcription,
    content_hash,
};

/// The recipe of [`synthetic`].
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticSpec {
    pub transcription: Transcription,
    /// `q_i(t) = Σ_j q_coeffs[i][j] t^j`; v and a are its exact derivatives.
    /// nq = nv = `q_coeffs.len()`.
    pub q_coeffs: Vec<Vec<f64>>,
    /// The first `n_unactuated` coordinates are unactuated (floating base);
    /// τ_i is the acceleration of actuated coordinate i (a polynomial).
    pub n_unactuated: usize,
    /// Domain durations (s).
    pub durations: Vec<f64>,
    /// Mesh segments per domain (uniform).
    pub segments_per_domain: usize,
    /// URDF text embedded as [`Artifact::model_urdf`]; its [`content_hash`]
    /// is the model hash.
    pub model_urdf: String,
    /// Problem description text embedded as [`Artifact::problem_toml`]; its
    /// [`content_hash`] is the problem hash.
    pub problem_toml: String,
}

/// The default [`SyntheticSpec::model_urdf`]: a one-link URDF (it names no
/// contact frame, so byte searches for frame names find the model layout).
pub const SYNTHETIC_URDF: &str = r#"<?xml version="1.0"?>
<robot name="synthetic">
  <link name="base"/>
</robot>
"#;

/// The default [`SyntheticSpec::problem_toml`].
pub const SYNTHETIC_PROBLEM_TOML: &str = r#"# synthetic problem (exo_model::artifact::testing)
name = "synthetic"
domains = ["D0", "D1", "D2"]
"#;

impl Default for SyntheticSpec {
    /// Hermite–Simpson, nq = 8 (2 unactuated), cubic q, three domains.
    fn default() -> Self {
        let q_coeffs = (0..8)
            .map(|i| {
                let x = i as f64;
                vec![
                    0.1 * x - 0.3,
                    0.5 - 0.07 * x,
                    0.2 * (x - 3.5),
                    0.05 * (1.0 + x) * if i % 2 == 0 { 1.0 } else { -1.0 },
                ]
            })
            .collect();
        SyntheticSpec {
            transcription: Transcription::HermiteSimpson,
            q_coeffs,
            n_unactuated: 2,
            durations: vec![0.5, 1.0, 0.7],
            segments_per_domain: 4,
            model_urdf: SYNTHETIC_URDF.to_string(),
            problem_toml: SYNTHETIC_PROBLEM_TOML.to_string(),
        }
    }
}

/// The `deriv`-th derivative of `Σ_j c[j] t^j`.
pub fn poly(c: &[f64], t: f64, deriv: usize) -> f64 {
    let mut acc = 0.0;
    for j in (deriv..c.len()).rev() {
        let falling: f64 = (j - deriv + 1..=j).map(|m| m as f64).product();
        acc = acc * t + falling * c[j];
    }
    acc
}

/// Height of the synthetic CoM (m).
pub const COM_HEIGHT: f64 = 0.9;

/// Builds the artifact of `spec`: domain j is `D{j}`, even domains in
/// flat double support (`left_sole`, `right_sole`), odd ones in flat single
/// support on `left_sole`; the last domain is cyclic with a mirror map
/// (identity with y-like sign flips on the unactuated block, the two halves
/// of the actuated block swapped). CoM x-y follow q_0, q_1 (or 0), at
/// constant height [`COM_HEIGHT`]; CoP = CoM x-y; DCM by (2.8). Every knot
/// holds the exact polynomial values.
pub fn synthetic(spec: &SyntheticSpec) -> Artifact {
    let n = spec.q_coeffs.len();
    let nu = n - spec.n_unactuated;
    let actuated: Vec<usize> = (spec.n_unactuated..n).collect();
    let omega = (9.81 / COM_HEIGHT).sqrt();
    let nd = spec.durations.len();
    let hs = spec.transcription == Transcription::HermiteSimpson;

    let mut domains = Vec::new();
    let mut t_start = 0.0;
    for (j, &duration) in spec.durations.iter().enumerate() {
        let double = j % 2 == 0;
        let mut contacts = vec![Contact { frame: "left_sole".into(), kind: ContactKind::Flat }];
        if double {
            contacts.push(Contact { frame: "right_sole".into(), kind: ContactKind::Flat });
        }
        let support_polygon = if double {
            vec![[-0.1, -0.2], [0.15, -0.2], [0.15, 0.2], [-0.1, 0.2]]
        } else {
            vec![[-0.1, 0.05], [0.15, 0.05], [0.15, 0.2], [-0.1, 0.2]]
        };
        let last = j + 1 == nd;
        let mirror = last.then(|| {
            let mut perm: Vec<usize> = (0..n).collect();
            let mut sign = vec![1.0; n];
            for (i, s) in sign.iter_mut().enumerate().take(spec.n_unactuated) {
                *s = if i % 2 == 1 { -1.0 } else { 1.0 };
            }
            if nu.is_multiple_of(2) {
                for i in 0..nu / 2 {
                    perm[spec.n_unactuated + i] = spec.n_unactuated + nu / 2 + i;
                    perm[spec.n_unactuated + nu / 2 + i] = spec.n_unactuated + i;
                }
            }
            MirrorSpec { perm, sign }
        });
        domains.push(Domain {
            name: format!("D{j}"),
            t_start,
            duration,
            contacts,
            support_polygon,
            cyclic: last,
            mirror,
        });
        t_start += duration;
    }

    let knot = |t: f64, domain: usize, is_midpoint: bool| {
        let d = |i: usize, k: usize| poly(&spec.q_coeffs[i], t, k);
        let c = |k: usize| [if n > 0 { d(0, k) } else { 0.0 }, if n > 1 { d(1, k) } else { 0.0 }];
        let (c0, c1, c2) = (c(0), c(1), c(2));
        let nc = domains[domain].contacts.len();
        let fz = 80.0 * 9.81 / nc as f64;
        Knot {
            t,
            domain: domain as u16,
            is_midpoint,
            q: (0..n).map(|i| d(i, 0)).collect(),
            v: (0..n).map(|i| d(i, 1)).collect(),
            a: (0..n).map(|i| d(i, 2)).collect(),
            tau: actuated.iter().map(|&i| d(i, 2)).collect(),
            wrenches: (0..nc).map(|c| [0.0, 0.0, fz, 0.01 * c as f64, 0.0, 0.0]).collect(),
            com: [c0[0], c0[1], COM_HEIGHT],
            com_vel: [c1[0], c1[1], 0.0],
            com_acc: [c2[0], c2[1], 0.0],
            cop: c0,
            dcm: [c0[0] + c1[0] / omega, c0[1] + c1[1] / omega],
        }
    };
    let mut knots = Vec::new();
    for (j, d) in domains.iter().enumerate() {
        let m = spec.segments_per_domain;
        let mesh =
            |i: usize| if i == m { d.t_start + d.duration } else { d.t_start + d.duration * i as f64 / m as f64 };
        for i in 0..=m {
            if hs && i > 0 {
                knots.push(knot(0.5 * (mesh(i - 1) + mesh(i)), j, true));
            }
            knots.push(knot(mesh(i), j, false));
        }
    }

    Artifact {
        header: Header {
            format_version: FORMAT_VERSION,
            tool_version: format!("exo-model {} (synthetic)", env!("CARGO_PKG_VERSION")),
            problem_name: "synthetic".into(),
            problem_hash: content_hash(spec.problem_toml.as_bytes()),
            model_hash: content_hash(spec.model_urdf.as_bytes()),
            solver_status: "Solve_Succeeded".into(),
            iterations: 42,
            objective: 1.25,
            max_constraint_violation: 1e-9,
            solve_wall_time_s: 0.5,
            transcription: spec.transcription,
            nq: n,
            nv: n,
        },
        problem_toml: spec.problem_toml.clone(),
        model_urdf: spec.model_urdf.clone(),
        domains,
        knots,
        joint_names: (0..n).map(|i| format!("joint_{i}")).collect(),
        actuated,
        contact_frames: vec!["left_sole".into(), "right_sole".into()],
        // A few multipliers, so that the readers' fuzzers reach the 1.2 section.
        duals: Some(Duals { constraints: vec![0.5, -1.25, 2.0], bounds: vec![0.0, 1e-3, -4.0, 0.25] }),
    }
}

/// Splits domain `domain` of `artifact` at its `at`-th mesh knot (counted from 0 within the
/// domain; neither its first nor its last) into two domains named `names`, with the contacts,
/// support polygon, cyclic flag and mirror map of the original. The split knot is duplicated
/// (a domain boundary, docs/artifact-format.md); the knots' values are untouched, so the
/// trajectory q(t) is the same, with one more boundary. Lets a test build a cycle of several
/// consecutive cyclic domains (thesis (2.12e): the foot-rolling [CD, CS]) from a one-domain
/// cycle, whose periodicity then holds across the new run. The result is validated.
pub fn split_domain(artifact: &Artifact, domain: usize, at: usize, names: [&str; 2]) -> Result<Artifact, String> {
    let d = artifact.domains.get(domain).ok_or_else(|| format!("no domain {domain}"))?;
    let idx: Vec<usize> = (0..artifact.knots.len())
        .filter(|&i| artifact.knots[i].domain as usize == domain && !artifact.knots[i].is_midpoint)
        .collect();
    if at == 0 || at + 1 >= idx.len() {
        return Err(format!("domain `{}` has {} mesh knots: cannot split at {at}", d.name, idx.len()));
    }
    let k = idx[at];
    let t_split = artifact.knots[k].t;
    let mut out = artifact.clone();
    let mut first = d.clone();
    first.name = names[0].to_string();
    first.duration = t_split - d.t_start;
    let mut second = d.clone();
    second.name = names[1].to_string();
    second.t_start = t_split;
    second.duration = d.t_start + d.duration - t_split;
    out.domains.splice(domain..=domain, [first, second]);
    out.knots.clear();
    for (i, kn) in artifact.knots.iter().enumerate() {
        let mut kn = kn.clone();
        let dj = kn.domain as usize;
        if dj > domain || (dj == domain && i > k) {
            kn.domain += 1;
        }
        out.knots.push(kn.clone());
        if i == k {
            kn.domain += 1;
            out.knots.push(kn);
        }
    }
    out.validate().map_err(|e| e.to_string())?;
    Ok(out)
}
