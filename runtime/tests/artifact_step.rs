//! The planner's nominal step taken from a trajectory artifact
//! (`exo_run::optimal_planning::artifact_step`, docs/optimal-planning.md):
//! the extracted step against values computed independently from the
//! synthetic artifact's recipe, an artifact carrying a LIP step played end to
//! end by `exo-run op-demo --artifact`, and bad artifacts reported with the
//! file named and a non-zero exit, never a panic.

use std::path::{Path, PathBuf};
use std::process::Command;

use exo_model::artifact::testing::{SyntheticSpec, poly, synthetic};
use exo_model::artifact::{Artifact, Transcription};
use exo_run::optimal_planning::PlannerSettings;
use exo_run::optimal_planning::artifact_step::{ArtifactStepError, load_artifact_step, nominal_step_from_artifact};
use exo_run::optimal_planning::op_demo::SyntheticStep;

/// A fresh directory for one test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("artifact_step_{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const PROBLEM_WITH_MARGIN: &str = "# test problem\nname = \"t\"\n\n[contact]\nmu = 0.7\ncop_margin = [0.02, 0.01]\n";

/// Two domains: D0 double support, D1 single support on `left_sole`, cyclic
/// (the synthetic artifact flags its last domain cyclic). D1 spans
/// [0.5, 1.5] s; its polygon is [-0.1, 0.15] × [0.05, 0.2].
fn spec(transcription: Transcription, problem_toml: &str) -> SyntheticSpec {
    SyntheticSpec {
        transcription,
        durations: vec![0.5, 1.0],
        problem_toml: problem_toml.to_string(),
        ..SyntheticSpec::default()
    }
}

const D1: (f64, f64) = (0.5, 1.5);
const D1_ORIGIN: [f64; 2] = [0.025, 0.125];

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b}");
}

#[test]
fn nominal_step_matches_the_knots_of_the_cyclic_single_support_domain() {
    for transcription in [Transcription::HermiteSimpson, Transcription::Trapezoidal] {
        let spec = spec(transcription, PROBLEM_WITH_MARGIN);
        let mut artifact = synthetic(&spec);
        // A CoM height linear in time over D1, 0.88 → 0.94 m: its time
        // average is 0.91 m whatever the knots (the trapezoidal rule is exact).
        for k in artifact.knots.iter_mut().filter(|k| k.domain == 1) {
            k.com[2] = 0.88 + 0.06 * (k.t - D1.0);
        }
        let dir = temp_dir(&format!("match_{transcription:?}"));
        let path = dir.join("step.exotraj");
        artifact.write(&path).unwrap();
        let read = Artifact::read(&path).unwrap();
        let got = nominal_step_from_artifact(&read, &path.display().to_string()).unwrap();

        assert_eq!((got.domain_index, got.domain_name.as_str(), got.stance_frame.as_str()), (1, "D1", "left_sole"));
        assert!(got.margin_from_problem);
        assert_eq!(got.cop_margin, [0.02, 0.01]);
        close(got.com_height, 0.91, 1e-12, "mean CoM height");
        let s = got.step;
        close(s.omega, (9.81f64 / 0.91).sqrt(), 1e-12, "omega (2.17)");
        close(s.duration, 1.0, 1e-15, "T_nom");
        assert_eq!(s.path_length, 1.0);
        close(got.foot_origin[0], D1_ORIGIN[0], 1e-15, "foot x");
        close(got.foot_origin[1], D1_ORIGIN[1], 1e-15, "foot y");
        // Footprint 0.25 × 0.15 m centred on the foot, shrunk by 2 cm / 1 cm.
        for (b, want) in [(s.polygon.x, 0.105), (s.polygon.y, 0.065)] {
            close(b.lo, -want, 1e-12, "polygon lo");
            close(b.hi, want, 1e-12, "polygon hi");
        }
        // CoM x-y of the synthetic artifact follow q_0, q_1.
        let c = |i: usize, t: f64, d: usize| poly(&spec.q_coeffs[i], t, d);
        for (state, t) in [(s.initial, D1.0), (s.terminal, D1.1)] {
            close(state.x.pos, c(0, t, 0) - D1_ORIGIN[0], 1e-12, "c_x");
            close(state.x.vel, c(0, t, 1), 1e-12, "ċ_x");
            close(state.y.pos, c(1, t, 0) - D1_ORIGIN[1], 1e-12, "c_y");
            close(state.y.vel, c(1, t, 1), 1e-12, "ċ_y");
        }
    }
}

#[test]
fn without_a_cop_margin_the_polygon_is_the_footprint() {
    let artifact = synthetic(&spec(Transcription::HermiteSimpson, "name = \"t\"\n"));
    let got = nominal_step_from_artifact(&artifact, "mem").unwrap();
    assert!(!got.margin_from_problem);
    assert_eq!(got.step.polygon, got.footprint);
    close(got.step.polygon.x.hi, 0.125, 1e-12, "x half-length");
    close(got.step.polygon.y.hi, 0.075, 1e-12, "y half-width");
    close(got.com_height, exo_model::artifact::testing::COM_HEIGHT, 1e-12, "constant CoM height");
}

/// An artifact whose D1 knots carry the synthetic LIP step (CoM height
/// 0.85 m, in the frame of the D1 foot), with the CoP box of the problem
/// larger than the synthetic step's CoP range.
fn lip_artifact(transcription: Transcription) -> Artifact {
    let mut artifact = synthetic(&spec(transcription, PROBLEM_WITH_MARGIN));
    let lip = SyntheticStep::default();
    for k in artifact.knots.iter_mut().filter(|k| k.domain == 1) {
        let s = lip.state_at(k.t - D1.0);
        k.com = [s.x.pos + D1_ORIGIN[0], s.y.pos + D1_ORIGIN[1], lip.com_height];
        k.com_vel = [s.x.vel, s.y.vel, 0.0];
    }
    artifact
}

#[test]
fn an_artifact_lip_step_passes_the_start_check_and_equals_the_lip_step() {
    let dir = temp_dir("lip");
    let path = dir.join("lip.exotraj");
    lip_artifact(Transcription::HermiteSimpson).write(&path).unwrap();
    let got = load_artifact_step(&path, &PlannerSettings::default()).unwrap();
    let want = SyntheticStep::default().nominal_step();
    close(got.step.omega, want.omega, 1e-12, "omega");
    close(got.step.duration, want.duration, 1e-15, "T_nom");
    for (a, b) in [(got.step.initial, want.initial), (got.step.terminal, want.terminal)] {
        for (x, y) in [(a.x.pos, b.x.pos), (a.x.vel, b.x.vel), (a.y.pos, b.y.pos), (a.y.vel, b.y.vel)] {
            close(x, y, 1e-12, "boundary state");
        }
    }
}

#[test]
fn op_demo_plays_the_nominal_step_of_an_artifact() {
    let dir = temp_dir("demo");
    let path = dir.join("lip.exotraj");
    lip_artifact(Transcription::Trapezoidal).write(&path).unwrap();
    let out = dir.join("out");
    let run = Command::new(env!("CARGO_BIN_EXE_exo-run"))
        .args(["op-demo", "--profile", "slowdown", "--artifact"])
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "stdout: {stdout}\nstderr: {}", String::from_utf8_lossy(&run.stderr));
    assert!(stdout.contains("domain 1 `D1`"), "{stdout}");
    for f in ["figure_4_2.csv", "figure_4_2_feasible.csv", "figure_4_2.png"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("figure_4_2.csv")).unwrap();
    assert!(csv.lines().count() > 1000, "a step of more than 1 s at 1 kHz");
}

/// Runs `exo-run op-demo --artifact path`: it must fail with a message naming
/// the file, and not panic.
fn demo_fails_naming(path: &Path, dir: &Path, expect: &str) {
    let run = Command::new(env!("CARGO_BIN_EXE_exo-run"))
        .args(["op-demo", "--artifact"])
        .arg(path)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "op-demo accepted {}", path.display());
    assert_eq!(run.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(&path.display().to_string()), "the error does not name the file: {stderr}");
    assert!(stderr.contains(expect), "expected `{expect}` in: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn bad_artifacts_give_errors_naming_the_file() {
    let dir = temp_dir("bad");
    let settings = PlannerSettings::default();
    let check = |path: &Path, expect: &str, is: fn(&ArtifactStepError) -> bool| {
        let e = load_artifact_step(path, &settings).unwrap_err();
        let msg = e.to_string();
        assert!(is(&e), "{path:?}: unexpected error {msg}");
        assert!(msg.contains(&path.display().to_string()), "the error does not name the file: {msg}");
        assert!(msg.contains(expect), "expected `{expect}` in: {msg}");
        demo_fails_naming(path, &dir, expect);
    };

    // Missing file.
    check(&dir.join("missing.exotraj"), "cannot read", |e| matches!(e, ArtifactStepError::Read(_)));

    // Corrupted: one payload byte flipped (checksum), or cut short.
    let good = dir.join("good.exotraj");
    lip_artifact(Transcription::HermiteSimpson).write(&good).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let corrupted = dir.join("corrupted.exotraj");
    let mut b = bytes.clone();
    b[100] ^= 0x20;
    std::fs::write(&corrupted, &b).unwrap();
    check(&corrupted, "checksum", |e| matches!(e, ArtifactStepError::Read(_)));
    let truncated = dir.join("truncated.exotraj");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    check(&truncated, "truncated", |e| matches!(e, ArtifactStepError::Read(_)));
    let not_artifact = dir.join("flatfoot.toml");
    std::fs::write(&not_artifact, "name = \"flatfoot\"\n").unwrap();
    check(&not_artifact, "magic", |e| matches!(e, ArtifactStepError::Read(_)));

    // No cyclic single-support domain: the default synthetic artifact's cyclic
    // domain (D2) is in double support.
    let double = dir.join("double.exotraj");
    synthetic(&SyntheticSpec::default()).write(&double).unwrap();
    check(&double, "no cyclic single-support domain", |e| matches!(e, ArtifactStepError::NoCyclicSingleSupport { .. }));

    // A support polygon that is not an axis-aligned rectangle.
    let mut a = lip_artifact(Transcription::HermiteSimpson);
    a.domains[1].support_polygon = vec![[-0.1, 0.05], [0.15, 0.05], [0.1, 0.2], [-0.1, 0.2]];
    let skewed = dir.join("skewed.exotraj");
    a.write(&skewed).unwrap();
    check(&skewed, "not an axis-aligned rectangle", |e| matches!(e, ArtifactStepError::Domain { .. }));

    // A CoP margin that leaves no area.
    let spec_big = spec(Transcription::HermiteSimpson, "[contact]\ncop_margin = [0.2, 0.01]\n");
    let margin = dir.join("margin.exotraj");
    synthetic(&spec_big).write(&margin).unwrap();
    check(&margin, "leaves no CoP area", |e| matches!(e, ArtifactStepError::Problem { .. }));

    // LIP-infeasible: the CoM leaves the step at 3 m/s forward.
    let mut a = lip_artifact(Transcription::HermiteSimpson);
    let last = a.knots.iter().rposition(|k| k.domain == 1).unwrap();
    a.knots[last].com_vel[0] = 3.0;
    let infeasible = dir.join("infeasible.exotraj");
    a.write(&infeasible).unwrap();
    check(&infeasible, "not LIP-feasible", |e| matches!(e, ArtifactStepError::Infeasible { .. }));
}
