//! Mutation fuzzing of the patient-tailored model builder's reader (`load_patient`) on
//! `problems/atalante/patient.toml` and `exoskeleton.toml`: numbers replaced by NaN, ±inf,
//! huge, negative, zero or values of the wrong type, words (keys, table names) replaced, lines
//! deleted, duplicated (duplicate keys) or moved, unknown keys and tables inserted,
//! truncations, byte garbage. Properties: no panic, no case slower than the limit, every error
//! names the file it is about (and a TOML error its line), and an accepted pair builds
//! (`build_urdfs`, which may still refuse overridden masses that do not add up) into URDFs that
//! load (the URDF reader may refuse numbers beyond 1e100 that overflow). docs/fuzzing.md.

mod common;

use std::path::Path;

use common::fuzz::{self, Campaign, Outcome};
use exo_model::patient::{PatientError, build_urdfs, load_patient};
use exo_model::{BaseKind, parse_urdf};

const EXTRA: [&str; 12] = [
    "unknown_key = 1",
    "[unknown_table]",
    "mass = 75.0",
    "mass = -1",
    "height = nan",
    "[patient_overrides.thigh]",
    "[patient_overrides.left_thigh]\nmass = 1e308",
    "[exoskeleton_overrides.left_foot]\ncom = [0, 0, inf]",
    "[exoskeleton_overrides.nowhere]\nmass = 1",
    "inertia = { box = [0.1, -0.1, 0.1] }",
    "inertia = { cylinder = { radius = 0.0, length = 0.1, axis = \"w\" } }",
    "inertia = { tensor = [1, 1, 3, 0, 0, 0] }",
];

/// The input of a case: the patient file, a NUL byte, the exoskeleton file.
fn split(input: &[u8]) -> (&[u8], &[u8]) {
    let at = input.iter().position(|&b| b == 0).unwrap_or(input.len());
    (&input[..at], input.get(at + 1..).unwrap_or(&[]))
}

fn check(input: &[u8], dir: &Path) -> Result<Outcome, String> {
    let (patient, exo) = split(input);
    let (pp, ep) = (dir.join("patient.toml"), dir.join("exoskeleton.toml"));
    std::fs::write(&pp, patient).map_err(|e| e.to_string())?;
    std::fs::write(&ep, exo).map_err(|e| e.to_string())?;
    match load_patient(&pp) {
        Ok((p, e)) => {
            // `load_patient` checks the keys of the overrides, not their sum against the
            // patient's mass (model/tests/patient.rs): the build may refuse, naming the file.
            let built = match build_urdfs(&p, &e) {
                Ok(b) => b,
                Err(err @ (PatientError::Inconsistent { .. } | PatientError::InvalidValue { .. })) => {
                    return fuzz::refused(&err.to_string(), &pp.display().to_string());
                }
                Err(err) => return Err(format!("accepted, but does not build: {err}")),
            };
            for (what, urdf) in [("full", &built.full_urdf), ("robot", &built.robot_urdf)] {
                match parse_urdf(urdf, what, BaseKind::Floating) {
                    Ok(_) => {}
                    // Absurd but finite numbers (a 1e200 kg mass) pass the patient checks and
                    // overflow in the URDF reader, which refuses them: left alone.
                    Err(e) if !fuzz::moderate(input) && e.to_string().contains("overflows") => {
                        return Ok(Outcome::Refused);
                    }
                    Err(e) => return Err(format!("accepted, but its {what} URDF does not load: {e}")),
                }
            }
            Ok(Outcome::Accepted)
        }
        Err(err) => {
            let text = err.to_string();
            let names = [&pp, &ep].iter().any(|p| text.contains(&p.display().to_string()));
            // Reading `exoskeleton = "…"` pointed elsewhere names that file.
            let other_file = matches!(err, PatientError::Read { .. });
            if !names && !other_file {
                return Err(format!("the error names neither file: {text}"));
            }
            if let PatientError::Malformed { line: 0, .. } = err {
                return Err(format!("a malformed-TOML error without its line: {text}"));
            }
            Ok(Outcome::Refused)
        }
    }
}

#[test]
fn fuzz_patient_files() {
    let dir = fuzz::failure_dir().join(format!("patient-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |b: &[u8]| check(b, &dir);
    let mut c = Campaign::new("patient", "toml");
    if c.replay(&run) {
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../problems/atalante");
    let patient = std::fs::read(root.join("patient.toml")).unwrap();
    let exo = std::fs::read(root.join("exoskeleton.toml")).unwrap();
    let join = |p: &[u8], e: &[u8]| [p, b"\0", e].concat();
    assert_eq!(run(&join(&patient, &exo)), Ok(Outcome::Accepted));
    let mut rng = c.rng();
    for case in 0..fuzz::cases(2000) {
        let (mut p, mut e) = (patient.clone(), exo.clone());
        for _ in 0..1 + rng.below(3) {
            let target = if rng.chance(0.4) { &mut p } else { &mut e };
            fuzz::mutate_text(&mut rng, target, &EXTRA);
        }
        p.retain(|&b| b != 0);
        c.case(case, &join(&p, &e), &run);
    }
    c.report();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(c.ok > 0 && c.err > 0);
}
