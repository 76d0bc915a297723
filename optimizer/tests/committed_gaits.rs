//! Regression of the committed gaits (`generated/flatfoot.bin`,
//! `generated/footrolling.bin`, the patients' and the small biped's): each passes the independent check, and
//! solving its problem again from scratch gives a feasible gait with the
//! same objective and the same knots.

use std::path::PathBuf;

use exo_model::artifact::Artifact;
use exo_opt::check::{CheckSettings, check};
use exo_opt::generate::{build_artifact, solve};
use exo_opt::problem::Problem;

/// Relative tolerance on the objective. Newton's method converges to the
/// same local optimum at 1e-6 here; rounding that differs between
/// machines (FMA, thread split) moves the objective by ~1e-8 relative.
const OBJECTIVE_RTOL: f64 = 1e-4;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn regenerates(name: &str) {
    regenerates_from(&format!("problems/{name}.toml"), &format!("generated/{name}.bin"));
}

fn regenerates_from(problem_path: &str, artifact_path: &str) {
    let problem = Problem::load(&root().join(problem_path)).unwrap();
    let committed = Artifact::read_for_model(root().join(artifact_path), problem.urdf_text.as_bytes())
        .unwrap_or_else(|e| panic!("{artifact_path} is not readable for the problem's model: {e}"));
    assert_eq!(
        committed.problem_toml, problem.text,
        "{artifact_path} was generated from another {problem_path}: regenerate it \
         (exo-opt generate {problem_path} -o {artifact_path})"
    );
    let report = check(&committed, &CheckSettings::default()).unwrap();
    assert!(report.feasible, "{}", report.to_text());

    solves_again(&problem, None, &committed);
}

/// Solves `problem` (from `start` when given) and checks the fresh gait is feasible and is the
/// committed one: the same objective and, not only the same cost, the same knots.
fn solves_again(problem: &Problem, start: Option<&Artifact>, committed: &Artifact) {
    let (g, nlp) = solve(problem, start, true).unwrap();
    assert!(g.solution.status.is_success(), "{}", g.solution.status);
    let fresh = build_artifact(&nlp, &g.solution.x, &g);
    let report = check(&fresh, &CheckSettings::default()).unwrap();
    assert!(report.feasible, "{}", report.to_text());
    let (a, b) = (fresh.header.objective, committed.header.objective);
    assert!((a - b).abs() <= OBJECTIVE_RTOL * b.abs(), "objective {a} regenerated, {b} committed");
    let worst_q = fresh
        .knots
        .iter()
        .zip(&committed.knots)
        .flat_map(|(x, y)| x.q.iter().zip(&y.q).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max);
    assert!(worst_q < 1e-3, "largest joint or base coordinate difference {worst_q}");
}

#[test]
fn committed_flatfoot_is_feasible_and_regenerates_with_the_same_objective() {
    regenerates("flatfoot");
}

/// The second biped (docs/your-robot.md): another robot, its soles placed on its feet by the
/// problem, solved by the same optimizer.
#[test]
fn committed_minibiped_flatfoot_is_feasible_and_regenerates_with_the_same_objective() {
    regenerates_from("problems/minibiped/flatfoot.toml", "generated/minibiped-flatfoot.bin");
}

/// A robot with arms and a waist (docs/your-robot.md): its gait holds the arms at their
/// standing angles (`[posture] held`) and turns the waist as it likes.
#[test]
fn committed_minihumanoid_flatfoot_is_feasible_regenerates_and_holds_its_arms() {
    regenerates_from("problems/minihumanoid/flatfoot.toml", "generated/minihumanoid-flatfoot.bin");
    let problem = Problem::load(&root().join("problems/minihumanoid/flatfoot.toml")).unwrap();
    let art =
        Artifact::read_for_model(root().join("generated/minihumanoid-flatfoot.bin"), problem.urdf_text.as_bytes())
            .unwrap();
    assert_eq!(problem.held.len(), 6);
    let waist = problem.model.joints[problem.model.joint_id("waist_yaw").unwrap()].idx;
    let mut waist_range = (f64::INFINITY, f64::NEG_INFINITY);
    for k in &art.knots {
        for &i in &problem.held {
            assert_eq!((k.q[i], k.v[i], k.a[i]), (problem.q_stand[i], 0.0, 0.0), "held coordinate {i} at t = {}", k.t);
        }
        waist_range = (waist_range.0.min(k.q[waist]), waist_range.1.max(k.q[waist]));
    }
    // The waist is not held: the gait moves it.
    assert!(waist_range.1 - waist_range.0 > 1e-4, "{waist_range:?}");
}

#[test]
fn committed_footrolling_is_feasible_and_regenerates_with_the_same_objective() {
    regenerates("footrolling");
}

/// Re-tailoring (`exo-opt generate problems/flatfoot.toml --patient P --warm-start
/// generated/flatfoot.bin`): the committed gait of each shipped patient embeds that patient's
/// model, passes the independent check, and is found again from the default patient's gait,
/// retargeted to the new model, with the same objective and knots.
fn retailors(patient: &str) {
    let (problem, name) = Problem::for_patient(
        &root().join("problems/flatfoot.toml"),
        &root().join(format!("problems/atalante/{patient}.toml")),
    )
    .unwrap();
    let committed =
        Artifact::read_for_model(root().join(format!("generated/flatfoot-{name}.bin")), problem.urdf_text.as_bytes())
            .unwrap_or_else(|e| panic!("generated/flatfoot-{name}.bin is not the gait of {patient}.toml's model: {e}"));
    let report = check(&committed, &CheckSettings::default()).unwrap();
    assert!(report.feasible, "{}", report.to_text());
    let default = Artifact::read(root().join("generated/flatfoot.bin")).unwrap();
    assert_ne!(default.header.model_hash, committed.header.model_hash, "another patient's model");
    solves_again(&problem, Some(&default), &committed);
}

#[test]
fn the_short_patients_gait_is_feasible_and_retailors_from_the_default_gait() {
    retailors("patient_short");
}

#[test]
fn the_tall_patients_gait_is_feasible_and_retailors_from_the_default_gait() {
    retailors("patient_tall");
}

/// Free durations (issue 16): the flat-foot problem with its three 1 s domains free in
/// [0.8, 1.2] s converges (`Solve_Succeeded`, measured 36–44 iterations) within 100 iterations,
/// to a feasible gait whose durations moved off their nominal values and whose cost is below
/// the fixed-duration optimum (a larger feasible set).
#[test]
fn flatfoot_with_free_durations_converges_within_100_iterations() {
    let path = root().join("problems/flatfoot.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.matches("\nduration = 1.0\n").count(), 3, "three 1 s domains in problems/flatfoot.toml");
    let problem = Problem::parse(text.replace("\nduration = 1.0\n", "\nduration = [0.8, 1.2]\n"), &path).unwrap();
    let (g, nlp) = solve(&problem, None, true).unwrap();
    assert!(g.solution.status.is_success(), "{}", g.solution.status);
    assert!(g.solution.info.iterations <= 100, "{} iterations", g.solution.info.iterations);
    let fresh = build_artifact(&nlp, &g.solution.x, &g);
    let report = check(&fresh, &CheckSettings::default()).unwrap();
    assert!(report.feasible, "{}", report.to_text());
    let free: Vec<f64> = fresh.domains.iter().map(|d| d.duration).filter(|d| (d - 0.5).abs() > 1e-9).collect();
    assert_eq!(free.len(), 3, "{:?}", fresh.domains.iter().map(|d| d.duration).collect::<Vec<_>>());
    assert!(free.iter().all(|d| (0.8 - 1e-9..=1.2 + 1e-9).contains(d)), "{free:?}");
    assert!(free.iter().any(|d| (d - 1.0).abs() > 1e-3), "the durations stayed nominal: {free:?}");
    let fixed = Artifact::read(root().join("generated/flatfoot.bin")).unwrap().header.objective;
    assert!(
        fresh.header.objective < fixed,
        "objective {} against {fixed} with fixed durations",
        fresh.header.objective
    );
}

/// The multipliers the committed flat-foot gait carries (format 1.2) are its solution's: at its
/// knots the Lagrangian is stationary with them, `∇f + Jᵀλ − z_l + z_u ≈ 0` (Ipopt's
/// convention, in the variables Ipopt sees; the variables that equal bounds fix excepted),
/// where the objective's gradient alone is far from zero; and a warm start from the gait, which gives them to Ipopt, converges in a few
/// iterations, fewer than from its knots alone (measured 5 against 12).
#[test]
fn the_committed_gait_carries_its_multipliers_and_a_warm_start_uses_them() {
    use exo_opt::ipopt::NlpProblem;
    let problem = Problem::load(&root().join("problems/flatfoot.toml")).unwrap();
    let committed = Artifact::read(root().join("generated/flatfoot.bin")).unwrap();
    assert_eq!(committed.header.format_version, (1, 2));
    let duals = committed.duals.clone().expect("generated/flatfoot.bin carries its multipliers");

    let mut nlp = exo_opt::transcription::Transcription::new(&problem);
    nlp.x0 = exo_opt::generate::warm_start_from(&nlp.layout, &committed).unwrap();
    let wrong = exo_model::artifact::Duals { constraints: vec![0.0; 3], bounds: duals.bounds.clone() };
    assert!(nlp.set_duals0(wrong).unwrap_err().contains("3 row"));
    nlp.set_duals0(duals.clone()).unwrap();
    let (n, m) = (nlp.n(), nlp.m());
    let x = nlp.to_scaled(&nlp.x0);
    let (mut lambda, mut z_l, mut z_u) = (vec![0.0; m], vec![0.0; n], vec![0.0; n]);
    assert!(nlp.initial_multipliers(&mut lambda, &mut z_l, &mut z_u));
    nlp.new_point(&x).unwrap();
    let mut residual = vec![0.0; n];
    nlp.gradient(&x, &mut residual).unwrap();
    let gradient = residual.clone();
    let structure = nlp.jacobian_structure();
    let mut values = vec![0.0; structure.nnz()];
    nlp.jacobian_values(&x, &mut values).unwrap();
    for ((&r, &c), v) in structure.rows.iter().zip(&structure.cols).zip(&values) {
        residual[c] += v * lambda[r];
    }
    // In physical units (Ipopt's gradients are those of x / scale: a physical one is the scaled
    // one over the scale, `to_scaled`), ∇f + Jᵀλ is the stored `z_l − z_u` itself.
    let physical = nlp.to_scaled(&residual);
    for (r, (l, u)) in residual.iter_mut().zip(z_l.iter().zip(&z_u)) {
        *r += u - l;
    }
    // Variables fixed by equal bounds (the initial posture, fixed durations) are parameters to
    // Ipopt, which (3.11) gives them no multipliers: their rows of the residual are not its.
    let (mut x_l, mut x_u, mut g_l, mut g_u) = (vec![0.0; n], vec![0.0; n], vec![0.0; m], vec![0.0; m]);
    nlp.bounds(&mut x_l, &mut x_u, &mut g_l, &mut g_u);
    let free = |i: &usize| x_l[*i] < x_u[*i];
    let worst = (0..n).filter(free).fold(0.0f64, |a, i| a.max(residual[i].abs()));
    let gradient = (0..n).filter(free).fold(0.0f64, |a, i| a.max(gradient[i].abs()));
    assert!(gradient > 1.0, "the objective's gradient {gradient}");
    assert!(worst < 1e-4 * gradient, "stationarity residual {worst} against a gradient of {gradient}");
    let physical_gradient = (0..n).filter(free).fold(0.0f64, |a, i| a.max(physical[i].abs()));
    let physical_worst = (0..n).filter(free).fold(0.0f64, |a, i| a.max((physical[i] - duals.bounds[i]).abs()));
    assert!(
        physical_worst < 1e-4 * physical_gradient,
        "physical units: stationarity residual {physical_worst} against {physical_gradient}"
    );

    let iterations = |start: &Artifact| {
        let (g, _) = solve(&problem, Some(start), true).unwrap();
        assert!(g.solution.status.is_success(), "{}", g.solution.status);
        let (a, b) = (g.solution.objective, committed.header.objective);
        assert!((a - b).abs() <= OBJECTIVE_RTOL * b.abs(), "objective {a} again, {b} committed");
        g.solution.info.iterations
    };
    let with = iterations(&committed);
    let without = iterations(&Artifact { duals: None, ..committed.clone() });
    assert!(with <= 8 && with < without, "{with} iterations with the multipliers, {without} without");
}

/// The retargeted warm start (`generate::warm_start_retargeted`) of the short patient from the
/// default gait, against the artifact's own motion computed independently in the artifact's
/// model: at every point whose coordinates are all free, the feet have the artifact's poses
/// and spatial velocities and the CoM its horizontal position and velocity (Jacobians, not the
/// construction's differences of poses); the floating base's rows of (2.10) balance (the
/// wrenches were changed for it); the contact feet rest to the IK's precision. The rates are
/// central differences over ±2 ms, exact to O(δ²): 1e-4 m/s and rad/s here, where differences
/// between points were off by 0.13 m/s.
#[test]
fn a_retargeted_warm_start_keeps_the_feet_and_the_com_and_balances_the_base() {
    use exo_model::{
        BaseKind, Data, ReferenceFrame, center_of_mass, center_of_mass_velocity, forward_kinematics_velocity,
        frame_placement, frame_velocity, parse_urdf,
    };
    use exo_opt::transcription::{Family, Transcription};
    let (problem, _) = Problem::for_patient(
        &root().join("problems/flatfoot.toml"),
        &root().join("problems/atalante/patient_short.toml"),
    )
    .unwrap();
    let default = Artifact::read(root().join("generated/flatfoot.bin")).unwrap();
    let mut nlp = Transcription::new(&problem);
    let x = exo_opt::generate::warm_start_retargeted(&nlp, &default).unwrap();
    let old_x = exo_opt::generate::warm_start_from(&nlp.layout, &default).unwrap();
    let mut old = parse_urdf(&default.model_urdf, "default", BaseKind::Floating).unwrap();
    default.feet(&mut old).unwrap();
    let (model, l) = (&problem.model, &nlp.layout);
    let (mut d_old, mut d_new) = (Data::new(&old), Data::new(model));
    let lwa = ReferenceFrame::LocalWorldAligned;
    let (x_l, x_u) = nlp.variable_ranges();
    let mut checked = 0;
    for p in 0..l.points.len() {
        if (0..l.nq).any(|i| x_l[l.q(p) + i] >= x_u[l.q(p) + i]) {
            continue; // a held posture: the IK does not move those coordinates
        }
        let state = |x: &[f64]| (x[l.q(p)..l.q(p) + l.nq].to_vec(), x[l.v(p)..l.v(p) + l.nv].to_vec());
        let ((qo, vo), (qn, vn)) = (state(&old_x), state(&x));
        forward_kinematics_velocity(&old, &mut d_old, &qo, &vo);
        forward_kinematics_velocity(model, &mut d_new, &qn, &vn);
        for foot in &problem.feet {
            let name = &model.frames[foot.frame].name;
            let fo = old.frame_id(name).unwrap();
            let (a, b) = (frame_placement(&old, &d_old, fo), frame_placement(model, &d_new, foot.frame));
            let (va, vb) = (frame_velocity(&old, &d_old, fo, lwa), frame_velocity(model, &d_new, foot.frame, lwa));
            for k in 0..3 {
                assert!((a.trans.0[k] - b.trans.0[k]).abs() < 1e-8, "point {p}: {name} position");
                assert!((va.lin.0[k] - vb.lin.0[k]).abs() < 1e-4, "point {p}: {name} velocity {va:?} {vb:?}");
                assert!((va.ang.0[k] - vb.ang.0[k]).abs() < 1e-4, "point {p}: {name} angular velocity");
            }
        }
        let (co, cn) = (center_of_mass(&old, &mut d_old), center_of_mass(model, &mut d_new));
        let (vco, vcn) = (center_of_mass_velocity(&old, &mut d_old), center_of_mass_velocity(model, &mut d_new));
        for k in 0..2 {
            assert!((co.0[k] - cn.0[k]).abs() < 1e-8, "point {p}: CoM {co:?} {cn:?}");
            assert!((vco.0[k] - vcn.0[k]).abs() < 1e-4, "point {p}: CoM velocity {vco:?} {vcn:?}");
        }
        checked += 1;
    }
    assert!(checked > 70, "{checked} points checked");
    let violations = nlp.violations(&x);
    let violation = |f: Family| violations.iter().find(|v| v.0 == f).map_or(0.0, |v| v.1);
    for (family, bound) in [(Family::Dynamics, 1e-8), (Family::ContactPose, 1e-8), (Family::ContactVelocity, 1e-3)] {
        assert!(violation(family) < bound, "{}: {}", family.name(), violation(family));
    }
}
