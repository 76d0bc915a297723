//! The `exo-opt` binary as a user runs it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

#[path = "../../model/tests/common/independent.rs"]
mod independent;

fn exo_opt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_exo-opt"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn model_info_json_describes_the_reference_model() {
    let urdf = root().join("problems/atalante/atalante_patient.urdf");
    let out = exo_opt().args(["model", "info"]).arg(&urdf).arg("--json").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["nq"], 18);
    assert_eq!(v["nv"], 18);
    assert!((v["total_mass"].as_f64().unwrap() - 155.0).abs() < 1e-9);
    let com = &v["com_neutral"];
    assert!(com["y"].as_f64().unwrap().abs() < 1e-12, "symmetric model: CoM on the sagittal plane");
    assert!(com["z"].as_f64().unwrap() < 0.0, "root frame at the hips, CoM below it");
    let joints: Vec<&str> = v["joints"].as_array().unwrap().iter().map(|j| j.as_str().unwrap()).collect();
    assert_eq!(joints.len(), 12);
    assert_eq!(joints[0], "left_hip_frontal");
    assert_eq!(joints[11], "right_ankle_henke");
    let feet: Vec<&str> = v["foot_frames"].as_array().unwrap().iter().map(|j| j.as_str().unwrap()).collect();
    assert!(feet.contains(&"left_sole") && feet.contains(&"right_sole"));
    // The text form says the same.
    let out = exo_opt().args(["model", "info"]).arg(&urdf).output().unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("nq = 18, nv = 18") && text.contains("total mass 155.000 kg"), "{text}");
}

/// `model info --json` on a robot description as labs write it (point-mass sensors, CAD
/// round-off inertias, massless links, meshes that do not exist, zero limits, continuous
/// joints, a 32-joint chain): total mass and neutral CoM equal the test's own reading of the
/// file (its own XML reader, forward kinematics composed from the URDF origins).
#[test]
fn model_info_json_on_a_messy_robot_matches_an_independent_reading() {
    let urdf = root().join("model/tests/fixtures/messy_robot.urdf");
    let out = exo_opt().args(["model", "info"]).arg(&urdf).arg("--json").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stderr.is_empty(), "no warnings: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let robot = independent::read_robot(&std::fs::read_to_string(&urdf).unwrap());
    let moving = robot.joints.iter().filter(|j| j.kind != "fixed").count();
    assert_eq!(v["nv"].as_u64().unwrap() as usize, 6 + moving);
    assert_eq!(v["n_actuated"].as_u64().unwrap() as usize, moving);
    let (mass, com) = robot.mass_and_com(&HashMap::new());
    let total = v["total_mass"].as_f64().unwrap();
    assert!((total - mass).abs() < 1e-9, "total mass {total}, links sum {mass}");
    let c = &v["com_neutral"];
    let got = [c["x"].as_f64().unwrap(), c["y"].as_f64().unwrap(), c["z"].as_f64().unwrap()];
    for k in 0..3 {
        assert!((got[k] - com[k]).abs() < 1e-9, "CoM {got:?}, independent {com:?}");
    }
    let frames: Vec<&str> = v["frames"].as_array().unwrap().iter().map(|f| f.as_str().unwrap()).collect();
    assert_eq!(frames.len(), robot.links.len());
    let feet: Vec<&str> = v["foot_frames"].as_array().unwrap().iter().map(|j| j.as_str().unwrap()).collect();
    assert!(feet.contains(&"left_sole") && feet.contains(&"right_foot"), "{feet:?}");
    // Zero effort / velocity mean unknown: reported as null (unbounded).
    let yaw = v["joint_details"].as_array().unwrap().iter().find(|j| j["name"] == "left_hip_yaw").unwrap();
    assert!(yaw["effort"].is_null() && yaw["velocity"].is_null() && yaw["lower"] == -0.6, "{yaw}");
}

#[test]
fn model_build_reproduces_the_committed_urdfs() {
    let dir = std::env::temp_dir().join(format!("exo-opt-model-{}", std::process::id()));
    let out =
        exo_opt().arg("model").arg(root().join("problems/atalante/patient.toml")).arg("-o").arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in ["atalante_patient.urdf", "atalante_patient_robot.urdf"] {
        let built = std::fs::read(dir.join(f)).unwrap();
        let committed = std::fs::read(root().join("problems/atalante").join(f)).unwrap();
        assert!(built == committed, "{f} differs from the committed file");
    }
    std::fs::remove_dir_all(&dir).ok();
}

fn fails_with(args: &[&str], needle: &str) {
    let out = exo_opt().args(args).output().unwrap();
    assert!(!out.status.success(), "{args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(needle), "{args:?}: stderr `{err}` lacks `{needle}`");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
}

#[test]
fn bad_input_gives_clear_errors_and_non_zero_exit() {
    fails_with(&["model", "info", "/nonexistent/robot.urdf"], "/nonexistent/robot.urdf");
    let bad = std::env::temp_dir().join(format!("exo-opt-bad-{}.urdf", std::process::id()));
    std::fs::write(&bad, "<robot name='r'><link name='a'>").unwrap();
    fails_with(&["model", "info", bad.to_str().unwrap()], "malformed URDF");
    std::fs::remove_file(&bad).ok();
    fails_with(&["model", "/nonexistent/patient.toml", "-o", "/tmp"], "/nonexistent/patient.toml");
    let _ = Path::new("/");
}

#[test]
fn artifact_commands_name_a_missing_or_bad_file() {
    fails_with(&["generate", "/nonexistent/flatfoot.toml"], "/nonexistent/flatfoot.toml");
    fails_with(&["export", "/nonexistent/gait.bin", "--csv", "/tmp/x"], "/nonexistent/gait.bin");
    fails_with(&["plot", "/nonexistent/gait.bin", "-o", "/tmp/x"], "/nonexistent/gait.bin");
    let bad = std::env::temp_dir().join(format!("exo-opt-bad-{}.bin", std::process::id()));
    std::fs::write(&bad, b"not an artifact").unwrap();
    fails_with(&["plot", bad.to_str().unwrap(), "-o", "/tmp/x"], bad.to_str().unwrap());
    std::fs::remove_file(&bad).ok();
    let toml = std::env::temp_dir().join(format!("exo-opt-bad-{}.toml", std::process::id()));
    std::fs::write(&toml, "name = \"x\"\nmodel = 3\n").unwrap();
    fails_with(&["generate", toml.to_str().unwrap()], toml.to_str().unwrap());
    std::fs::remove_file(&toml).ok();
}

/// `generate --patient`: a missing patient file, a patient the exoskeleton does not fit, and a
/// missing warm start are refused before any solve, naming the file or the field.
#[test]
fn generate_for_a_patient_refuses_bad_patients_and_warm_starts() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let problem = root.join("problems/flatfoot.toml");
    let problem = problem.to_str().unwrap();
    fails_with(&["generate", problem, "--patient", "/nonexistent/patient.toml"], "/nonexistent/patient.toml");
    let dir = std::env::temp_dir().join(format!("exo-opt-patient-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(root.join("problems/atalante/exoskeleton.toml"), dir.join("exoskeleton.toml")).unwrap();
    let giant = std::fs::read_to_string(root.join("problems/atalante/patient_tall.toml"))
        .unwrap()
        .replace("height = 1.88", "height = 2.10");
    std::fs::write(dir.join("giant.toml"), giant).unwrap();
    let giant = dir.join("giant.toml");
    fails_with(&["generate", problem, "--patient", giant.to_str().unwrap()], "patient_height_range");
    let short = root.join("problems/atalante/patient_short.toml");
    fails_with(
        &["generate", problem, "--patient", short.to_str().unwrap(), "--warm-start", "/nonexistent/gait.bin"],
        "/nonexistent/gait.bin",
    );
    std::fs::remove_dir_all(&dir).ok();
}
