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
    // An invalid warm start (a knot missing) is refused, with an error.
    let mut broken = art.clone();
    broken.knots.pop();
    let err = solve(&pb, Some(&broken), true).err().expect("refused");
    assert!(err.to_string().contains("warm start"), "{err}");
    // Another transcription (a finer mesh) is resampled domain by domain:
    // it starts at the same posture and converges to the same point.
    let finer = Problem::parse(pb.text.replace("intervals = 6", "intervals = 8"), &pb.path).unwrap();
    let (r, nlp_r) = solve(&finer, Some(&art), true).unwrap();
    assert!(r.solution.status.is_success(), "{}", r.solution.status);
    assert_eq!(nlp_r.layout.points.len(), 2 * 8 + 1);
    assert!((r.solution.objective - g.solution.objective).abs() < 0.05 * g.solution.objective.abs().max(1.0));
    let dir = std::env::temp_dir().join(format!("exo-generate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("standing.bin");
    art.write(&file).unwrap();
    let back = Artifact::read_for_model(&file, pb.urdf_text.as_bytes()).unwrap();
    assert_eq!(back, art);
    std::fs::remove_dir_all(&dir).ok();
}
