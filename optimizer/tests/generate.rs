//! Solving with Ipopt, end to end, on a problem small enough for a test:
//! standing still in double support, from the standing posture back to it.

use std::path::PathBuf;

use exo_model::artifact::Artifact;
use exo_opt::check::{CheckSettings, check};
use exo_opt::generate::{build_artifact, solve};
use exo_opt::problem::Problem;

fn standing_problem() -> Problem {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../problems/flatfoot.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let head = &text[..text.find("[[domains]]").unwrap()];
    let text = format!(
        "{head}[[domains]]\nname = \"STAND\"\nduration = 0.6\nintervals = 6\ncontacts = [\"left\", \"right\"]\ninitial_posture = true\nfinal_posture = true\n"
    );
    Problem::parse(text, &path).unwrap()
}

#[test]
fn standing_still_solves_and_round_trips_as_an_artifact() {
    let pb = standing_problem();
    let (g, nlp) = solve(&pb, None, true).unwrap();
    assert!(g.solution.status.is_success(), "{}", g.solution.status);
    assert!(g.max_violation < 1e-5, "max violation {}", g.max_violation);
    let art = build_artifact(&nlp, &g.solution.x, &g);
    art.validate().unwrap();
    // At the end, at rest (v = a = 0): the feet carry the weight.
    let weight = pb.model.mass * 9.81;
    let last = art.knots.last().unwrap();
    let fz: f64 = last.wrenches.iter().map(|w| w[2]).sum();
    assert!((fz - weight).abs() < 1e-4 * weight, "Σ fz = {fz}, weight {weight}");
    // The independent re-verification accepts it.
    let report = check(&art, &CheckSettings::default()).unwrap();
    assert!(report.feasible, "{}", report.to_text());
    // A warm start from the solution converges at once to the same point.
    let (w, _) = solve(&pb, Some(&art), true).unwrap();
    assert!(w.solution.status.is_success(), "{}", w.solution.status);
    assert!(
        w.solution.info.iterations <= (g.solution.info.iterations / 3).max(3),
        "warm start took {} iterations, the cold start {}",
        w.solution.info.iterations,
        g.solution.info.iterations
    );
    assert!((w.solution.objective - g.solution.objective).abs() < 1e-3 * g.solution.objective.abs().max(1.0));
    // A warm start from another transcription is refused.
    let mut other = art.clone();
    other.knots.pop();
    assert!(solve(&pb, Some(&other), true).is_err());
    let dir = std::env::temp_dir().join(format!("exo-generate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("standing.bin");
    art.write(&file).unwrap();
    let back = Artifact::read_for_model(&file, pb.urdf_text.as_bytes()).unwrap();
    assert_eq!(back, art);
    std::fs::remove_dir_all(&dir).ok();
}
