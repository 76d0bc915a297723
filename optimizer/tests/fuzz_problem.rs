//! Mutation fuzzing of the walking-problem reader (`Problem::from_texts`) on
//! `problems/flatfoot.toml` and `problems/footrolling.toml` with the reference model: numbers
//! replaced by NaN, ±inf, huge, negative, zero or values of the wrong type, keys and table
//! names replaced, lines deleted, duplicated (duplicate keys) or moved, unknown keys and tables
//! inserted, truncations, byte garbage. Properties: no panic, no case slower than the limit,
//! every error names the problem file (a TOML error its line, a validation error its field),
//! and an accepted problem holds only finite numbers (range bounds may be infinite, not
//! NaN). docs/fuzzing.md.

#[path = "../../model/tests/common/fuzz.rs"]
mod fuzz;

use std::path::Path;

use exo_opt::problem::{Problem, ProblemError};
use fuzz::{Campaign, Outcome};

const PATH: &str = "fuzz/problem.toml";
const URDF_PATH: &str = "fuzz/model.urdf";

const EXTRA: [&str; 14] = [
    "unknown = 1",
    "[unknown]",
    "[[domains]]",
    "[[domains]]\nname = \"X\"\nduration = 1.0\nintervals = 1\ncontacts = [\"left\"]",
    "intervals = 0",
    "intervals = 100000000000",
    "duration = [1.0, 0.5]",
    "duration = [nan, 1.0]",
    "step = nan",
    "swing_height = inf",
    "contacts = [\"left\", \"left\"]",
    "edges = { left = \"toe\" }",
    "landing = \"heel\"",
    "landing_pitch = [0.1, 2.0]",
];

fn finite(xs: &[f64]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

fn check(input: &[u8], urdf: &str) -> Result<Outcome, String> {
    let text = String::from_utf8_lossy(input).into_owned();
    match Problem::from_texts(text, urdf.to_string(), Path::new(PATH), Path::new(URDF_PATH)) {
        Ok(p) => {
            let s = &p.spec;
            let b = &s.bounds;
            let mut numbers =
                vec![s.contact.mu, s.contact.min_normal_force, s.contact.max_yaw_moment, b.swing_clearance];
            numbers.extend(s.contact.cop_margin);
            numbers.extend([s.cost.torque, s.cost.velocity, s.cost.acceleration]);
            // Range bounds may be infinite (no bound), never NaN nor empty.
            for r in [b.com_height, b.torso_roll, b.torso_pitch, b.torso_yaw] {
                if r[0].is_nan() || r[1].is_nan() || r[0] > r[1] {
                    return Err(format!("accepted with the range {r:?}"));
                }
            }
            for d in &p.domains {
                let (lo, hi) = d.spec.duration.bounds();
                numbers.extend([lo, hi]);
                numbers.extend(d.spec.step);
                numbers.extend(d.spec.swing_height);
                numbers.extend(d.spec.landing_pitch.into_iter().flatten());
                numbers.extend(&d.footprint_x);
            }
            numbers.extend(&p.q_stand);
            numbers.extend(p.feet.iter().flat_map(|f| [f.length, f.width, f.lane_y]));
            if !finite(&numbers) {
                return Err(format!("accepted with a non-finite number: {numbers:?}"));
            }
            Ok(Outcome::Accepted)
        }
        Err(e) => {
            let msg = e.to_string();
            if !msg.starts_with(&format!("{PATH}: ")) {
                return Err(format!("the error does not start with the problem file: {msg}"));
            }
            match &e {
                ProblemError::Toml { message, .. } if !message.contains("line ") => {
                    Err(format!("a TOML error without its line: {msg}"))
                }
                ProblemError::Invalid { field, .. } if field.is_empty() => Err(format!("no field named: {msg}")),
                _ => Ok(Outcome::Refused),
            }
        }
    }
}

#[test]
fn fuzz_problem_files() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../problems");
    let urdf = std::fs::read_to_string(root.join("atalante/atalante_patient.urdf")).unwrap();
    let run = |b: &[u8]| check(b, &urdf);
    let mut c = Campaign::new("problem", "toml");
    if c.replay(&run) {
        return;
    }
    let seeds: Vec<Vec<u8>> =
        ["flatfoot.toml", "footrolling.toml"].iter().map(|f| std::fs::read(root.join(f)).unwrap()).collect();
    for s in &seeds {
        assert_eq!(run(s), Ok(Outcome::Accepted));
    }
    let mut rng = c.rng();
    for case in 0..fuzz::cases(2000) {
        let mut t = rng.pick(&seeds).clone();
        for _ in 0..1 + rng.below(3) {
            fuzz::mutate_text(&mut rng, &mut t, &EXTRA);
        }
        c.case(case, &t, &run);
    }
    c.report();
    assert!(c.ok > 0 && c.err > 0);
}
