//! The transcription's derivatives and structure against independent
//! computations (finite differences, constraint counts).

use std::path::PathBuf;

use exo_opt::ipopt::{NlpProblem, check_derivatives};
use exo_opt::problem::Problem;
use exo_opt::transcription::Transcription;

fn flatfoot_small(method: &str) -> Problem {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../problems/flatfoot.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text
        .replace("intervals = 10", "intervals = 2")
        .replace("intervals = 5", "intervals = 1")
        // Free durations, so that the derivatives with respect to them
        // (defects h = T / intervals, cost weights ∝ T) are checked too.
        .replace("duration = 1.0", "duration = [0.8, 1.2]")
        .replace("method = \"hermite-simpson\"", &format!("method = \"{method}\""));
    Problem::parse(text, &path).unwrap()
}

/// The foot-rolling problem on a coarse mesh: edge contacts (heel and
/// toe), heel landings, the rows that lay a foot flat after an edge, and
/// the periodicity over the two cyclic domains.
fn footrolling_small() -> Problem {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../problems/footrolling.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text
        .replace("intervals = 9", "intervals = 2")
        .replace("intervals = 4", "intervals = 1")
        .replace("intervals = 3", "intervals = 1")
        .replace("duration = 0.23", "duration = [0.2, 0.3]");
    Problem::parse(text, &path).unwrap()
}

/// `m` multipliers uniform in [−0.5, 0.5), reproducibly from `seed`.
fn random_multipliers(m: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..m)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect()
}

fn perturbed_guess(nlp: &Transcription<'_>) -> Vec<f64> {
    // A point away from the guess's symmetries, inside the bounds.
    let mut x = nlp.x0.clone();
    let mut s: u64 = 12345;
    for xi in x.iter_mut() {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let u = (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        *xi += 0.05 * u * (1.0 + xi.abs().min(100.0));
    }
    x
}

#[test]
fn jacobian_matches_finite_differences() {
    for method in ["hermite-simpson", "trapezoidal"] {
        let pb = flatfoot_small(method);
        let mut nlp = Transcription::new(&pb);
        let x = nlp.to_scaled(&perturbed_guess(&nlp));
        let check = check_derivatives(&mut nlp, &x, 1e-6).unwrap();
        let j = check.jacobian.as_ref().unwrap();
        assert!(j.error < 1e-4, "{method}: worst Jacobian entry {j:?}");
        let g = check.gradient.as_ref().unwrap();
        assert!(g.error < 1e-5, "{method}: worst gradient entry {g:?}");
    }
}

#[test]
fn edge_contact_derivatives_match_finite_differences() {
    let pb = footrolling_small();
    assert!(pb.domains.iter().any(|d| d.edges.iter().any(|&e| e != exo_opt::problem::Edge::Flat)));
    let mut nlp = Transcription::new(&pb);
    let x = nlp.to_scaled(&perturbed_guess(&nlp));
    let check = check_derivatives(&mut nlp, &x, 1e-6).unwrap();
    let j = check.jacobian.as_ref().unwrap();
    assert!(j.error < 1e-4, "worst Jacobian entry {j:?}");
    let lambda = random_multipliers(nlp.m(), 4242);
    let worst = exo_opt::ipopt::check_hessian(&mut nlp, &x, 0.7, &lambda, 1e-5).unwrap().unwrap();
    assert!(worst.error < 1e-4, "worst Hessian entry {worst:?}");
}

#[test]
fn edge_contacts_have_their_rows() {
    use exo_opt::transcription::Family;
    // Same problem with every contact flat and flat landings: the edge
    // contacts replace 12 rows by 10 + 1 (no pitch, no pitch rate; the
    // rest of the sole above the ground), their accelerations 6 by 5, their
    // CoP 8 rows by 6, and add a landing-pitch row and the two rows that
    // lay each rolled foot flat.
    let rolling = footrolling_small();
    let flat_text = rolling
        .text
        .lines()
        .filter(|l| !l.starts_with("edges") && !l.starts_with("landing"))
        .collect::<Vec<_>>()
        .join("\n");
    let flat = Problem::parse(flat_text, &rolling.path).unwrap();
    let count = |pb: &Problem, fam: Family| Transcription::new(pb).rows.iter().filter(|r| r.2 == fam).count();
    let diff = |fam: Family| count(&rolling, fam) as i64 - count(&flat, fam) as i64;
    // CD and STOPCD (one interval each) hold two edge contacts; their rows
    // sit at the last knot (the first inherits its state): 4 contacts of
    // 5 pose rows + 1 above-the-ground row (as many as 6 flat) and 5
    // velocity rows (6 flat). The leading feet of CD and STOPCD are laid
    // flat at the first knot of CS and STOPS: one pose and one velocity
    // row each.
    assert_eq!(diff(Family::ContactPose), 2, "contact pose rows");
    assert_eq!(diff(Family::ContactVelocity), -4 + 2, "contact velocity rows");
    // Accelerations at the first knot of CD and STOPCD: 2 edges each, 5
    // components instead of 6.
    assert_eq!(diff(Family::ContactAcceleration), -4, "contact acceleration rows");
    // STARTS lands on its heel: 10 rows and the pitch range instead of 12
    // (CS lands where the periodicity puts it: the mirror of STARTS' landing).
    assert_eq!(diff(Family::Waypoint), -1, "waypoint rows");
    // The CoP on an edge: 2 rows instead of 4, at every point of CD and
    // STOPCD (3 points, 2 contacts, less the trailing foot unloaded at the
    // last knot) and on every interval's middle control point (1 per domain).
    assert_eq!(diff(Family::CenterOfPressure), -2 * 2 * (3 * 2 - 1), "CoP rows");
    assert_eq!(diff(Family::BetweenPoints), -2 * 2 * 2, "rows between points");
}

#[test]
fn sizes_follow_the_layout() {
    let pb = flatfoot_small("hermite-simpson");
    let nlp = Transcription::new(&pb);
    // 5 domains with 1, 2, 2, 2, 1 intervals: knots + midpoints.
    assert_eq!(nlp.layout.points.len(), (2 + 1) + 3 * (3 + 2) + (2 + 1));
    let per_point = 18 * 3 + 12;
    let contacts: usize = nlp.layout.points.iter().map(|p| p.contacts.len()).sum();
    // One duration per domain after the points.
    assert_eq!(nlp.n(), nlp.layout.points.len() * per_point + 6 * contacts + 5);
    assert_eq!(nlp.m(), nlp.rows.len());
}

#[test]
fn hessian_matches_finite_differences_of_the_jacobian() {
    // Every entry of the full symmetric matrix, in the structure or not, so
    // that a coupling the structure leaves out (two legs, base position)
    // shows up as an error too.
    let pb = flatfoot_small("hermite-simpson");
    let mut nlp = Transcription::new(&pb);
    let x = nlp.to_scaled(&perturbed_guess(&nlp));
    let lambda = random_multipliers(nlp.m(), 987);
    let worst = exo_opt::ipopt::check_hessian(&mut nlp, &x, 0.7, &lambda, 1e-5).unwrap().unwrap();
    assert!(worst.error < 1e-4, "worst Hessian entry {worst:?}");
    assert!(nlp.hessian_nnz() > 0);
}

#[test]
fn hessian_matches_finite_differences_on_edge_contacts() {
    // The foot-rolling rows (heel and toe edges, the sole laid flat again,
    // the landing pitch) go through the closed-form kinematic Hessian too.
    let pb = footrolling_small();
    let mut nlp = Transcription::new(&pb);
    let x = nlp.to_scaled(&perturbed_guess(&nlp));
    let lambda = random_multipliers(nlp.m(), 654);
    let worst = exo_opt::ipopt::check_hessian(&mut nlp, &x, 0.7, &lambda, 1e-5).unwrap().unwrap();
    assert!(worst.error < 1e-4, "worst Hessian entry {worst:?}");
}
