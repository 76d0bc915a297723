//! `exo-opt generate`: solve a walking problem from scratch.

use std::time::Instant;

use crate::ipopt::{HessianMode, OptionValue, Solution, Solver};
use crate::problem::Problem;
use crate::transcription::{Family, Transcription};

/// Size of the transcribed NLP.
#[derive(Clone, Debug)]
pub struct NlpSize {
    pub variables: usize,
    pub constraints: usize,
    pub jacobian_nnz: usize,
    /// Nonzeros of the lower triangle of the exact Hessian; `None` with
    /// Ipopt's limited-memory approximation.
    pub hessian_nnz: Option<usize>,
    pub points: usize,
}

/// The outcome of a solve.
pub struct Generated {
    /// Ipopt's solution; `x` in physical units, the multipliers as Ipopt's (scaled variables).
    pub solution: Solution,
    /// The multipliers in physical units ([`Transcription::duals_to_physical`]), for the artifact;
    /// `None` when one is not finite.
    pub duals: Option<exo_model::artifact::Duals>,
    pub size: NlpSize,
    pub wall_time_s: f64,
    /// Largest violation per constraint family at the solution.
    pub violations: Vec<(Family, f64)>,
    pub max_violation: f64,
}

/// Transcribes and solves `problem` with Ipopt, from the kinematic guess or
/// from `warm_start`: its knots when it has the same transcription, else its
/// domains resampled by name ([`warm_start_resampled`]).
pub fn solve<'p>(
    problem: &'p Problem,
    warm_start: Option<&exo_model::artifact::Artifact>,
    quiet: bool,
) -> anyhow::Result<(Generated, Transcription<'p>)> {
    let start = Instant::now();
    let mut nlp = Transcription::new(problem);
    let mut kind = None;
    if let Some(art) = warm_start {
        // Read artifacts are validated; one built in memory may not be, and
        // resampling relies on its structure (knots covering every domain).
        art.validate().map_err(|e| anyhow::anyhow!("warm start: {e}"))?;
        let of = WarmStart::of(problem, &nlp.layout, art);
        kind = Some(of);
        nlp.x0 = match of {
            WarmStart::SameGait => warm_start_from(&nlp.layout, art)?,
            WarmStart::OtherPatient => {
                if !quiet {
                    eprintln!(
                        "exo-opt: warm start retargeted from the artifact's model (another patient) to the problem's"
                    );
                }
                warm_start_retargeted(&nlp, art)?
            }
            WarmStart::OtherGait => {
                let (x, resampled) = warm_start_resampled(problem, &nlp.layout, &nlp.x0, art);
                if !quiet {
                    eprintln!(
                        "exo-opt: warm start resampled from the artifact's domains {}; the others from the initial guess",
                        if resampled.is_empty() { "(none by the same name)".to_owned() } else { resampled.join(", ") }
                    );
                }
                x
            }
        };
    }
    let size = NlpSize {
        variables: nlp.layout.n,
        constraints: nlp.rows.len(),
        jacobian_nnz: nlp.jacobian_nnz(),
        hessian_nnz: match problem.ipopt.hessian_mode()? {
            HessianMode::LimitedMemory => None,
            HessianMode::Exact | HessianMode::Auto => Some(nlp.hessian_nnz()),
        },
        points: nlp.layout.points.len(),
    };
    if !quiet {
        let hessian = match size.hessian_nnz {
            Some(n) => format!("exact Hessian, {n} nonzeros (lower triangle)"),
            None => "limited-memory Hessian".to_owned(),
        };
        eprintln!(
            "exo-opt: {}: {} variables, {} constraints, {} Jacobian nonzeros, {}, {} collocation points",
            problem.spec.name, size.variables, size.constraints, size.jacobian_nnz, hessian, size.points
        );
    }
    let mut settings = problem.ipopt.clone();
    // MUMPS's fill-reducing ordering: QAMD (6) instead of its automatic choice (7). Measured on
    // both committed gaits, it halves Ipopt's time per iteration on the foot-rolling KKT systems
    // and takes fewer inertia corrections (docs/ipopt.md, "The KKT solve"). The problem file's
    // `[ipopt] mumps_pivot_order` wins.
    settings.options.entry("mumps_pivot_order".to_owned()).or_insert(OptionValue::Int(6));
    // No MUMPS scaling of the KKT matrix (neither the column permutation with scaling of its
    // maximum-weight matching nor the row and column scaling), and no iterative refinement unless
    // the residual asks for it: the variables and rows are scaled by the transcription already.
    // Measured on the flat-foot, foot-rolling and minihumanoid problems: Ipopt's time per
    // iteration 9 to 29 % lower, the same optima, the iteration counts within two
    // (docs/ipopt.md, "Scaling and refinement").
    for (option, value) in [("mumps_permuting_scaling", 0), ("mumps_scaling", 0), ("min_refinement_steps", 0)] {
        settings.options.entry(option.to_owned()).or_insert(OptionValue::Int(value));
    }
    // Start the barrier near convergence and leave the warm start where it is (Ipopt's defaults
    // push it 1 % into the interior and restart μ at 0.1, which undoes most of the warm start):
    // μ₀ = 1e-5 for the same model's gait; for another patient's, retargeted
    // (`warm_start_retargeted`), which is near but not at the new optimum, μ₀ = 1e-2 (measured,
    // docs/gait-generation.md, "Another patient"). Options given in the problem file win. A
    // resampled warm start (another gait) starts with the problem's settings.
    //
    // With the artifact's multipliers (format 1.2, the same rows and variables), Ipopt starts from
    // them too (`warm_start_init_point`, unless the problem file says "no"), its pushes off the
    // bounds (`warm_start_X` for X = `bound_push`, `bound_frac`, `slack_bound_push`,
    // `slack_bound_frac`, `mult_bound_push`) the primal ones: the problem file's X when it gives
    // it. μ₀ = 1e-5 for the same model, 1e-3 for another patient. Measured on the flat-foot
    // problem (docs/gait-generation.md, "Warm starts"): from its own gait 12 → 5 iterations, with
    // the step 0.15 → 0.20 m 24 → 11, the short and tall patients 32 → 24 and 26 → 20.
    let wants_duals = !matches!(settings.options.get("warm_start_init_point"), Some(OptionValue::Str(v)) if v == "no");
    let same_rows = matches!(kind, Some(WarmStart::SameGait | WarmStart::OtherPatient));
    if let Some(d) = warm_start.and_then(|art| art.duals.as_ref()).filter(|_| same_rows && wants_duals)
        && let Err(e) = nlp.set_duals0(d.clone())
        && !quiet
    {
        eprintln!("exo-opt: the warm start's multipliers are not this problem's ({e}): Ipopt estimates them");
    }
    let duals = nlp.has_duals0();
    let near = match kind {
        Some(WarmStart::SameGait) => Some((1e-5, 1e-6)),
        Some(WarmStart::OtherPatient) => Some((if duals { 1e-3 } else { 1e-2 }, 1e-5)),
        Some(WarmStart::OtherGait) | None => None,
    };
    if let Some((mu, push)) = near {
        let mut options: Vec<(String, OptionValue)> = [("mu_init", mu), ("bound_push", push), ("bound_frac", push)]
            .map(|(o, v)| (o.to_owned(), OptionValue::Num(v)))
            .into();
        if duals {
            options.push(("warm_start_init_point".to_owned(), OptionValue::Str("yes".to_owned())));
            for o in ["bound_push", "bound_frac", "slack_bound_push", "slack_bound_frac", "mult_bound_push"] {
                let value = settings.options.get(o).cloned().unwrap_or(OptionValue::Num(push));
                options.push((format!("warm_start_{o}"), value));
            }
        }
        if matches!(kind, Some(WarmStart::OtherPatient)) {
            // Leave each barrier subproblem once its error is below 100 μ (Ipopt's κ_ε, default 10):
            // from a retargeted start the first subproblem (μ₀) is only a recentring, and the
            // final test is still the problem's `tol`. Measured (docs/gait-generation.md,
            // "Another patient"): the short and tall patients 23 → 20 and 18 → 16 iterations, two
            // patients between them 16 either way, the same optima.
            options.push(("barrier_tol_factor".to_owned(), OptionValue::Num(100.0)));
        }
        for (name, value) in options {
            settings.options.entry(name).or_insert(value);
        }
    }
    let mut solver = Solver::new(settings);
    if quiet {
        solver = solver.quiet();
    }
    let solution = solver.solve(&mut nlp)?;
    let mut solution = solution;
    solution.x = nlp.to_physical(&solution.x);
    let duals = Some(nlp.duals_to_physical(&solution.lambda, &solution.z_l, &solution.z_u))
        .filter(|d| d.constraints.iter().chain(&d.bounds).all(|x| x.is_finite()));
    if duals.is_none() && !quiet {
        eprintln!("exo-opt: a multiplier of the solution is not finite: the artifact carries none");
    }
    let violations: Vec<(Family, f64)> = nlp.violations(&solution.x).into_iter().map(|(f, v, _)| (f, v)).collect();
    let max_violation = violations.iter().map(|v| v.1).fold(nlp.bound_violation(&solution.x), f64::max);
    let wall_time_s = start.elapsed().as_secs_f64();
    Ok((Generated { solution, duals, size, wall_time_s, violations, max_violation }, nlp))
}

/// Convex hull (counter-clockwise) of points in the plane (monotone chain).
fn convex_hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> =
            if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// The artifact of a solution `x` (physical variables) of `nlp`: per knot
/// the state, torques and wrenches, with CoM, CoP (2.9) and DCM (2.8).
pub fn build_artifact(nlp: &Transcription<'_>, x: &[f64], g: &Generated) -> exo_model::artifact::Artifact {
    use crate::problem::Edge;
    use exo_model::artifact::{
        Artifact, Contact, ContactKind, Domain, FORMAT_VERSION, Header, Knot, MirrorSpec, Transcription as Tr,
        content_hash,
    };
    use exo_model::{Data, center_of_mass, center_of_mass_velocity, forward_kinematics_velocity, frame_placement};
    let pb = nlp.problem;
    let model = &pb.model;
    let l = &nlp.layout;
    let mut data = Data::new(model);
    let gravity = exo_model::model::STANDARD_GRAVITY;
    let (times, durations) = (l.times(x), l.durations(x));
    let domains = pb
        .domains
        .iter()
        .enumerate()
        .map(|(j, d)| {
            let (a, _) = l.domain_ends[j];
            // Support polygon: the hull of the flat soles' corners and of the
            // edges' end points.
            let mut corners = Vec::new();
            for (&c, &edge) in d.contacts.iter().zip(&d.edges) {
                let f = &pb.feet[c];
                let xs: &[f64] = match edge {
                    Edge::Flat => &[1.0, -1.0],
                    Edge::Heel => &[-1.0],
                    Edge::Toe => &[1.0],
                };
                for &sx in xs {
                    for sy in [1.0, -1.0] {
                        corners.push([d.footprint_x[c] + sx * f.length / 2.0, f.lane_y + sy * f.width / 2.0]);
                    }
                }
            }
            let in_cycle = pb.cycle.as_ref().is_some_and(|c| c.contains(&j));
            Domain {
                name: d.spec.name.clone(),
                t_start: times[a],
                duration: durations[j],
                contacts: d
                    .contacts
                    .iter()
                    .zip(&d.edges)
                    .map(|(&c, &edge)| Contact {
                        frame: model.frames[pb.feet[c].frame].name.clone(),
                        kind: ContactKind::from(edge),
                    })
                    .collect(),
                support_polygon: convex_hull(corners),
                cyclic: in_cycle,
                mirror: in_cycle.then(|| MirrorSpec { perm: pb.symmetry.perm.clone(), sign: pb.symmetry.sign.clone() }),
            }
        })
        .collect();
    let knots = l
        .points
        .iter()
        .enumerate()
        .map(|(p, pt)| {
            let q = x[l.q(p)..l.q(p) + l.nq].to_vec();
            let v = x[l.v(p)..l.v(p) + l.nv].to_vec();
            let a = x[l.a(p)..l.a(p) + l.nv].to_vec();
            forward_kinematics_velocity(model, &mut data, &q, &v);
            let c = center_of_mass(model, &mut data);
            let cv = center_of_mass_velocity(model, &mut data);
            let mut wrenches = Vec::new();
            let (mut fz, mut mx, mut my) = (0.0, 0.0, 0.0);
            let mut ftot = [0.0; 3];
            for (k, &frame) in pt.frames.iter().enumerate() {
                let w0 = l.wrench(p, k);
                let w: [f64; 6] = x[w0..w0 + 6].try_into().expect("six wrench components");
                let o = frame_placement(model, &data, frame).trans;
                // CoP (2.9) of the total wrench on the ground plane z = 0,
                // with the moment carried from the contact frame's origin.
                fz += w[2];
                mx += o.0[0] * w[2] - o.0[2] * w[0] - w[4];
                my += o.0[1] * w[2] - o.0[2] * w[1] + w[3];
                for i in 0..3 {
                    ftot[i] += w[i];
                }
                wrenches.push(w);
            }
            let cop = if fz > 1e-9 { [mx / fz, my / fz] } else { [c.0[0], c.0[1]] };
            // Newton (2.11): m c̈ = Σ f + m g.
            let com_acc = [ftot[0] / model.mass, ftot[1] / model.mass, ftot[2] / model.mass - gravity];
            let omega = (gravity / c.0[2]).sqrt();
            Knot {
                t: times[p],
                domain: pt.domain as u16,
                is_midpoint: pt.is_mid,
                tau: x[l.tau(p)..l.tau(p) + l.nu].to_vec(),
                q,
                v,
                a,
                wrenches,
                com: c.0,
                com_vel: cv.0,
                com_acc,
                cop,
                dcm: [c.0[0] + cv.0[0] / omega, c.0[1] + cv.0[1] / omega],
            }
        })
        .collect();
    Artifact {
        header: Header {
            format_version: FORMAT_VERSION,
            tool_version: format!("exo-opt {}", env!("CARGO_PKG_VERSION")),
            problem_name: pb.spec.name.clone(),
            problem_hash: content_hash(pb.text.as_bytes()),
            model_hash: content_hash(pb.urdf_text.as_bytes()),
            solver_status: g.solution.status.ipopt_name().to_string(),
            iterations: g.solution.info.iterations as u32,
            objective: g.solution.objective,
            max_constraint_violation: g.max_violation,
            solve_wall_time_s: g.wall_time_s,
            transcription: match l.method {
                crate::problem::Method::HermiteSimpson => Tr::HermiteSimpson,
                crate::problem::Method::Trapezoidal => Tr::Trapezoidal,
            },
            nq: l.nq,
            nv: l.nv,
        },
        problem_toml: pb.text.clone(),
        model_urdf: pb.urdf_text.clone(),
        domains,
        knots,
        joint_names: (0..l.nv)
            .map(|i| model.joints.iter().find(|j| j.idx == i).map_or(String::new(), |j| j.name.clone()))
            .collect(),
        actuated: model.actuated().map(|j| j.idx).collect(),
        contact_frames: pb.feet.iter().map(|f| model.frames[f.frame].name.clone()).collect(),
        duals: g.duals.clone(),
    }
}

/// Whether `art` has the knots of `layout` (same domains, intervals and
/// method, at the same fractions of their domains).
/// What a warm-start artifact is to the problem.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum WarmStart {
    /// The same transcription and model: its knots as they are.
    SameGait,
    /// The same transcription, another model (another patient): retargeted.
    OtherPatient,
    /// Another transcription (another gait): resampled by domain name.
    OtherGait,
}

impl WarmStart {
    fn of(problem: &Problem, layout: &crate::collocation::Layout, art: &exo_model::artifact::Artifact) -> WarmStart {
        if !same_transcription(layout, art) {
            WarmStart::OtherGait
        } else if art.header.model_hash == exo_model::artifact::content_hash(problem.urdf_text.as_bytes()) {
            WarmStart::SameGait
        } else {
            WarmStart::OtherPatient
        }
    }
}

fn same_transcription(layout: &crate::collocation::Layout, art: &exo_model::artifact::Artifact) -> bool {
    art.knots.len() == layout.points.len()
        && art.header.nv == layout.nv
        && art.domains.len() == layout.duration_var.len()
        && layout.points.iter().zip(&art.knots).all(|(pt, k)| {
            pt.domain == k.domain as usize && pt.is_mid == k.is_midpoint && pt.contacts.len() == k.wrenches.len()
        })
}

/// A warm start from an artifact of another transcription (another gait,
/// other meshes): each domain of `layout` with a domain of the same name in
/// the artifact takes its joint trajectories, base height and orientation,
/// torques and (when the contacts are the same) wrenches, sampled at the
/// same fractions of the domain; the base's forward position and velocity
/// and every other domain come from `guess` (the kinematic initial guess),
/// since the footprints differ. Returns the names of the domains taken.
pub fn warm_start_resampled(
    problem: &Problem,
    layout: &crate::collocation::Layout,
    guess: &[f64],
    art: &exo_model::artifact::Artifact,
) -> (Vec<f64>, Vec<String>) {
    let mut x = guess.to_vec();
    let mut taken = Vec::new();
    let mut sample = exo_model::artifact::Sample::for_artifact(art);
    let model = &problem.model;
    for (j, d) in problem.domains.iter().enumerate() {
        let Some(ad) = art.domains.iter().position(|a| a.name == d.spec.name) else { continue };
        let dom = &art.domains[ad];
        let same_contacts = dom.contacts.len() == d.contacts.len()
            && dom.contacts.iter().zip(&d.contacts).all(|(c, &f)| c.frame == model.frames[problem.feet[f].frame].name);
        let (a, b) = layout.domain_ends[j];
        let (t0, t1) = (layout.points[a].t, layout.points[b].t);
        for p in a..=b {
            let frac = (layout.points[p].t - t0) / (t1 - t0).max(1e-12);
            art.sample_domain_into(ad, dom.t_start + frac * dom.duration, &mut sample);
            let (iq, iv, ia) = (layout.q(p), layout.v(p), layout.a(p));
            // All but the base's forward coordinate (index 0).
            x[iq + 1..iq + layout.nq].copy_from_slice(&sample.q[1..]);
            x[iv + 1..iv + layout.nv].copy_from_slice(&sample.v[1..]);
            x[ia + 1..ia + layout.nv].copy_from_slice(&sample.a[1..]);
            x[layout.tau(p)..layout.tau(p) + layout.nu].copy_from_slice(&sample.tau);
            if same_contacts {
                for (k, w) in sample.wrenches.iter().enumerate() {
                    x[layout.wrench(p, k)..layout.wrench(p, k) + 6].copy_from_slice(w);
                }
            }
        }
        taken.push(d.spec.name.clone());
    }
    (x, taken)
}

/// The variable vector of `layout` taken from an artifact of the same
/// transcription (same domains, intervals and method), to warm-start a solve.
pub fn warm_start_from(
    layout: &crate::collocation::Layout,
    art: &exo_model::artifact::Artifact,
) -> anyhow::Result<Vec<f64>> {
    anyhow::ensure!(
        art.knots.len() == layout.points.len() && art.header.nv == layout.nv,
        "the artifact has {} knots of {} coordinates, the problem {} collocation points of {}: \
         a warm start needs the same domains, intervals and transcription",
        art.knots.len(),
        art.header.nv,
        layout.points.len(),
        layout.nv
    );
    anyhow::ensure!(
        art.domains.len() == layout.duration_var.len(),
        "the artifact has {} domains, the problem {}",
        art.domains.len(),
        layout.duration_var.len()
    );
    let mut x = vec![0.0; layout.n];
    // Durations from the artifact (free ones may differ from the nominal);
    // the knots must sit at the same fractions of their domains.
    for (d, dom) in art.domains.iter().enumerate() {
        x[layout.duration_var[d]] = dom.duration;
    }
    let times = layout.times(&x);
    for (p, (pt, k)) in layout.points.iter().zip(&art.knots).enumerate() {
        anyhow::ensure!(
            (times[p] - k.t).abs() < 1e-9
                && pt.domain == k.domain as usize
                && pt.is_mid == k.is_midpoint
                && pt.contacts.len() == k.wrenches.len(),
            "knot {p} of the artifact (t = {}, domain {}) does not match collocation point {p} (t = {}, domain {})",
            k.t,
            k.domain,
            times[p],
            pt.domain
        );
        x[layout.q(p)..layout.q(p) + layout.nq].copy_from_slice(&k.q);
        x[layout.v(p)..layout.v(p) + layout.nv].copy_from_slice(&k.v);
        x[layout.a(p)..layout.a(p) + layout.nv].copy_from_slice(&k.a);
        x[layout.tau(p)..layout.tau(p) + layout.nu].copy_from_slice(&k.tau);
        for (c, w) in k.wrenches.iter().enumerate() {
            x[layout.wrench(p, c)..layout.wrench(p, c) + 6].copy_from_slice(w);
        }
    }
    Ok(x)
}

/// A warm start from another patient's gait of the same transcription (re-tailoring).
///
/// At each point, in the artifact's own model: the feet's poses and the CoM's horizontal
/// position. The new model's base position and joints reach them by inverse kinematics (the base
/// orientation kept), except the coordinates the NLP fixes there (a held posture), which take
/// their values. Velocities and accelerations are the time derivatives of that retargeted motion:
/// central differences of the pose map along the artifact's own path, `q ± δ v + δ²/2 a` with
/// δ = 2 ms, so that the contact feet stay still to the IK's precision (not finite differences
/// between points). The wrenches are scaled by the ratio of the two models' masses, then changed by
/// the least amount that balances the floating base's six rows of (2.10) (the components the NLP
/// fixes, such as an unloading foot's, left alone); the torques are the new model's RNEA. Keeping
/// the CoM rather than the base keeps the CoP (2.9) near the artifact's. Fails when the artifact's
/// model is unreadable or lacks a foot frame.
pub fn warm_start_retargeted(nlp: &Transcription<'_>, art: &exo_model::artifact::Artifact) -> anyhow::Result<Vec<f64>> {
    use exo_model::spatial::{Force, Vec3};
    use exo_model::{
        Data, ExternalWrench, ReferenceFrame, center_of_mass, forward_kinematics, frame_jacobian, frame_placement, rnea,
    };
    use nalgebra::{DMatrix, DVector};
    let (problem, layout) = (nlp.problem, &nlp.layout);
    let (x_l, x_u) = nlp.variable_ranges();
    let mut x = warm_start_from(layout, art)?;
    let mut old = exo_model::parse_urdf(&art.model_urdf, "the warm start's model", exo_model::BaseKind::Floating)
        .map_err(|e| anyhow::anyhow!("warm start: {e}"))?;
    art.feet(&mut old).map_err(|e| anyhow::anyhow!("warm start: {e}"))?;
    let model = &problem.model;
    let old_frames: Vec<usize> = problem
        .feet
        .iter()
        .map(|f| {
            let name = &model.frames[f.frame].name;
            old.frame_id(name).ok_or_else(|| anyhow::anyhow!("warm start: its model has no foot frame `{name}`"))
        })
        .collect::<anyhow::Result<_>>()?;
    let (nq, nv) = (layout.nq, layout.nv);
    let mut old_data = Data::new(&old);
    let mut ik_data = Data::new(model);
    let mut data = Data::new(model);
    // The base position and every actuated joint.
    let cols: Vec<usize> = [0, 1, 2].into_iter().chain(model.actuated().map(|j| j.idx)).collect();
    let ratio = model.mass / old.mass;
    let delta = 2e-3;
    // The new model's pose at the artifact's state a time `s` away along its path (to second
    // order), moving `moved` from `start`; the other coordinates of `cols` are `start`'s.
    let mut retarget = |[q, v, a]: [&[f64]; 3], s: f64, start: &[f64], moved: &[usize]| -> Vec<f64> {
        let mut out: Vec<f64> = (0..nq).map(|i| q[i] + s * v[i] + 0.5 * s * s * a[i]).collect();
        forward_kinematics(&old, &mut old_data, &out);
        let poses: Vec<_> = old_frames.iter().map(|&f| frame_placement(&old, &old_data, f)).collect();
        let c = center_of_mass(&old, &mut old_data);
        for &k in &cols {
            out[k] = start[k];
        }
        crate::guess::feet_ik(problem, &mut ik_data, &mut out, moved, &poses, Some([c.0[0], c.0[1]]));
        out
    };
    for (p, pt) in layout.points.iter().enumerate() {
        let (lo, hi) = (&x_l[layout.q(p)..layout.q(p) + nq], &x_u[layout.q(p)..layout.q(p) + nq]);
        let q_old = x[layout.q(p)..layout.q(p) + nq].to_vec();
        let v_old = x[layout.v(p)..layout.v(p) + nv].to_vec();
        let a_old = x[layout.a(p)..layout.a(p) + nv].to_vec();
        let path = [&q_old[..], &v_old, &a_old];
        let mut start = q_old.clone();
        for &k in cols.iter().filter(|&&k| lo[k] >= hi[k]) {
            start[k] = lo[k];
        }
        let moved: Vec<usize> = cols.iter().copied().filter(|&k| lo[k] < hi[k]).collect();
        let q = retarget(path, 0.0, &start, &moved);
        let (plus, minus) = (retarget(path, delta, &q, &moved), retarget(path, -delta, &q, &moved));
        let mut v: Vec<f64> = (0..nv).map(|i| (plus[i] - minus[i]) / (2.0 * delta)).collect();
        let mut a: Vec<f64> = (0..nv).map(|i| (plus[i] - 2.0 * q[i] + minus[i]) / (delta * delta)).collect();
        for &k in cols.iter().filter(|k| !moved.contains(k)) {
            (v[k], a[k]) = (v_old[k], a_old[k]);
        }
        let wrench = |w: &[f64]| Force { lin: Vec3([w[0], w[1], w[2]]), ang: Vec3([w[3], w[4], w[5]]) };
        let mut fext: Vec<ExternalWrench<f64>> = (0..pt.frames.len())
            .map(|k| {
                let w = &mut x[layout.wrench(p, k)..layout.wrench(p, k) + 6];
                w.iter_mut().for_each(|c| *c *= ratio);
                ExternalWrench { frame: pt.frames[k], wrench: wrench(w) }
            })
            .collect();
        if !fext.is_empty() {
            // The base's rows of `M a + C − Σ J_cᵀ f_c`, and `J_c,baseᵀ` (local-world-aligned
            // wrenches) weighted by which components may move: the least change `Δf` with
            // `Σ J_c,baseᵀ Δf_c` equal to those rows.
            let base = DVector::from_column_slice(&rnea(model, &mut data, &q, &v, &a, &fext).as_slice()[..6]);
            forward_kinematics(model, &mut data, &q);
            let mut jb = DMatrix::zeros(6, 6 * fext.len());
            let mut free = DVector::zeros(6 * fext.len());
            for (k, w) in fext.iter().enumerate() {
                let j = frame_jacobian(model, &mut data, w.frame, ReferenceFrame::LocalWorldAligned);
                for r in 0..6 {
                    for c in 0..6 {
                        jb[(r, 6 * k + c)] = j[(c, r)];
                    }
                }
                for c in 0..6 {
                    let i = layout.wrench(p, k) + c;
                    free[6 * k + c] = if x_l[i] < x_u[i] { 1.0 } else { 0.0 };
                }
            }
            let jw = DMatrix::from_fn(6, jb.ncols(), |r, c| jb[(r, c)] * free[c]);
            if let Some(y) = (&jw * jb.transpose()).cholesky().map(|c| c.solve(&base)) {
                let df = jw.transpose() * y;
                for (k, w) in fext.iter_mut().enumerate() {
                    let xw = &mut x[layout.wrench(p, k)..layout.wrench(p, k) + 6];
                    for c in 0..6 {
                        xw[c] += df[6 * k + c];
                    }
                    w.wrench = wrench(xw);
                }
            }
        }
        crate::guess::store_point(problem, layout, &mut data, &mut x, p, [&q, &v, &a], &fext);
    }
    Ok(x)
}
