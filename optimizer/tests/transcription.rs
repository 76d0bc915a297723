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
    let mut s: u64 = 987;
    let lambda: Vec<f64> = (0..nlp.m())
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect();
    let worst = exo_opt::ipopt::check_hessian(&mut nlp, &x, 0.7, &lambda, 1e-5).unwrap().unwrap();
    assert!(worst.error < 1e-4, "worst Hessian entry {worst:?}");
    assert!(nlp.hessian_nnz() > 0);
}
