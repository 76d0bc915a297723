//! Mutation fuzzing of the runtime's TOML readers: simulated patients
//! (`SimulatedPatient::from_toml_str`, seeds `problems/patients/*.toml` and one of each kind),
//! plant perturbations (`PlantPerturbations::from_toml_str` on a file covering every table, and
//! the `--perturb key=value` overrides through `PlantPerturbations::load`) and the passive
//! controller's gains (`PassiveSettings::load` on a file holding every field, and `--gain`
//! overrides), robot descriptions (`RobotDescription::parse` on the committed ones), and campaign files (`campaign::Campaign::from_toml_str` on the shipped ones). Mutations: numbers replaced by NaN, ±inf, huge, negative, zero or values of the
//! wrong type, keys replaced, lines deleted, duplicated or moved, unknown keys and tables,
//! truncations, byte garbage. Properties: no panic, no case slower than the limit, every error
//! names the file or the override, and what is accepted can be used (a patient's phase, step end
//! and torque window are evaluated: finite when every number of the input is moderate).
//! docs/fuzzing.md.

#[path = "../../model/tests/common/fuzz.rs"]
mod fuzz;

use std::path::Path;

use exo_run::passive_controller::PassiveSettings;
use exo_run::plant::PlantPerturbations;
use exo_run::simulated_patient::SimulatedPatient;
use fuzz::{Campaign, Outcome};

const EXTRA: [&str; 8] = [
    "unknown = 1",
    "[unknown]",
    "[velocity]",
    "[torque]",
    "[[push]]",
    "steps = [0, 18446744073709551615]",
    "seed = -1",
    "delay_ticks = 18446744073709551615",
];

fn run_campaign(name: &str, seeds: &[Vec<u8>], default_cases: usize, check: &dyn Fn(&[u8]) -> Result<Outcome, String>) {
    let mut c = Campaign::new(name, "toml");
    if c.replay(check) {
        return;
    }
    for s in seeds {
        assert_eq!(check(s), Ok(Outcome::Accepted), "{name}: seed\n{}", String::from_utf8_lossy(s));
    }
    let mut rng = c.rng();
    for case in 0..fuzz::cases(default_cases) {
        let mut t = rng.pick(seeds).clone();
        for _ in 0..1 + rng.below(3) {
            fuzz::mutate_text(&mut rng, &mut t, &EXTRA);
        }
        c.case(case, &t, check);
    }
    c.report();
    assert!(c.ok > 0 && c.err > 0, "{name}");
}

fn root() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../problems")
}

#[test]
fn fuzz_simulated_patient() {
    let origin = "fuzz/patient.toml";
    let mut seeds: Vec<Vec<u8>> = std::fs::read_dir(root().join("patients"))
        .unwrap()
        .map(|e| std::fs::read(e.unwrap().path()).unwrap())
        .collect();
    seeds.push(b"[velocity]\neta_bar = 0.5\nt_eta = 0.1\ndelta_tau = 0.3\nsmoothing = 0.05\nsteps = [0, 2]\n".to_vec());
    seeds.push(b"[oscillation]\namplitude = 0.5\nperiod = 0.5\nsteps = [1]\n".to_vec());
    seeds.push(
        b"[torque]\nmagnitude = -10.0\nonset = 0.1\nduration = 0.4\nramp = 0.05\nv_min = 0.2\ndrive_damping = 20.0\nsteps = [0]\n"
            .to_vec(),
    );
    let check = |b: &[u8]| -> Result<Outcome, String> {
        let text = String::from_utf8_lossy(b);
        match SimulatedPatient::from_toml_str(&text, origin) {
            Ok(p) => {
                let _ = (p.describe(), p.applies_to(0), p.applies_to(usize::MAX));
                let finite_expected = fuzz::moderate(b);
                for t in [0.0, 0.05, 0.3, 1.0, 10.0] {
                    if let Some(phase) = p.phase(t)
                        && finite_expected
                        && !phase.iter().all(|x| x.is_finite())
                    {
                        return Err(format!("accepted, phase at {t} s is {phase:?}"));
                    }
                }
                if let Some(Ok(end)) = p.step_end(1.0)
                    && finite_expected
                    && !end.is_finite()
                {
                    return Err(format!("accepted, step end {end}"));
                }
                if let SimulatedPatient::Torque(tp) = &p {
                    for t in [0.0, 0.1, 0.2, 0.5, 1e9] {
                        let w = tp.window(t);
                        if !(0.0..=1.0).contains(&w) {
                            return Err(format!("accepted, torque window {w} at {t} s"));
                        }
                    }
                }
                Ok(Outcome::Accepted)
            }
            Err(e) => fuzz::refused(&e, origin),
        }
    };
    run_campaign("simulated-patient", &seeds, 3000, &check);
}

/// A perturbation file with every current table.
const ALL_PERTURBATIONS: &str = r#"[patient]
mass_scale = 1.1
inertia_scale = 0.9

[noise]
seed = 7
encoder = 1e-4
gyro = 0.01
accelerometer = 0.05
orientation = 0.002
force = 2.0

[actuation]
delay_ticks = 2

[sensing]
delay_ticks = 1

[[push]]
force = [60.0, 0.0, 0.0]
body = "back"
start = 1.0
duration = 0.2

[[push]]
force = [0.0, -40.0, 0.0]
body = "left_thigh"
start = 2.5
duration = 0.1

[[fault]]
kind = "imu_nan"
start = 3.0
duration = 0.5

[[fault]]
kind = "force_sensor_dead"
foot = "left"
start = 4.0
duration = 1.0

[[fault]]
kind = "encoder_jump"
joint = "left_knee"
magnitude = 0.1
start = 5.0
duration = 1.0

[[fault]]
kind = "weak_actuator"
joint = "right_knee"
fraction = 0.3
start = 6.0
duration = 1.0
"#;

#[test]
fn fuzz_perturbations() {
    let origin = "fuzz/perturb.toml";
    let mut seeds = vec![ALL_PERTURBATIONS.as_bytes().to_vec(), Vec::new()];
    for f in ["latency_noise.toml", "lateral_push.toml"] {
        seeds.push(std::fs::read(root().join("perturbations").join(f)).unwrap());
    }
    let check = |b: &[u8]| -> Result<Outcome, String> {
        match PlantPerturbations::from_toml_str(&String::from_utf8_lossy(b), origin) {
            Ok(p) => {
                let _ = p.scales_patient();
                for push in &p.push {
                    let _ = (push.active(0.0), push.active(push.start));
                }
                // An accepted fault has a finite window and the fields its kind needs.
                for f in &p.fault {
                    if !(f.start.is_finite() && f.duration.is_finite() && f.duration > 0.0 && f.active(f.start)) {
                        return Err(format!("accepted a fault with a bad window: {f:?}"));
                    }
                }
                Ok(Outcome::Accepted)
            }
            Err(e) => fuzz::refused(&e.to_string(), origin),
        }
    };
    run_campaign("perturbations", &seeds, 3000, &check);
}

/// `--perturb` and `--gain` overrides: one `key=value` per line of the input.
fn overrides(b: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(b).lines().map(str::to_string).collect()
}

/// The error names the override it is about, or the default origin (validation).
fn names_an_override(err: &str, overrides: &[String], default_origin: &str) -> Result<Outcome, String> {
    if err.contains(default_origin) || overrides.iter().any(|o| err.contains(&format!("override `{o}`"))) {
        Ok(Outcome::Refused)
    } else {
        Err(format!("the error names neither an override nor `{default_origin}`: {err}"))
    }
}

#[test]
fn fuzz_perturbation_overrides() {
    let seeds = vec![
        b"noise.gyro=0.02\nnoise.seed=3\npatient.mass_scale=1.2".to_vec(),
        b"push=[{force=[0,40,0],body=\"back\",start=2,duration=0.1}]\nactuation.delay_ticks=3".to_vec(),
        b"sensing.delay_ticks = 1\npatient = { mass_scale = 0.9, inertia_scale = 1.1 }".to_vec(),
    ];
    let check = |b: &[u8]| -> Result<Outcome, String> {
        let o = overrides(b);
        match PlantPerturbations::load(None, &o) {
            Ok(_) => Ok(Outcome::Accepted),
            Err(e) => names_an_override(&e.to_string(), &o, "perturbations"),
        }
    };
    run_campaign("perturbation-overrides", &seeds, 3000, &check);
}

#[test]
fn fuzz_passive_gains() {
    let dir = fuzz::failure_dir().join(format!("gains-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("gains.toml");
    let origin = path.display().to_string();
    // Every optional field set, so that the seed holds every key (`None` fields are not written).
    let all = PassiveSettings {
        pd_kp: Some(3000.0),
        pd_kd: Some(30.0),
        dcm_kp: Some([2.5, 2.0]),
        admittance: Some([25.0, 35.0]),
        feet_kp: Some(350.0),
        feet_kd: Some(35.0),
        back_kp: Some(90.0),
        back_kd: Some(18.0),
        posture_kp: Some(80.0),
        posture_kd: Some(16.0),
        max_joint_acceleration: Some(150.0),
        ..PassiveSettings::default()
    };
    let seeds = vec![toml::to_string(&all).unwrap().into_bytes(), b"dcm_kp = [2.0, 2.5]\n".to_vec()];
    let check = |b: &[u8]| -> Result<Outcome, String> {
        std::fs::write(&path, b).map_err(|e| e.to_string())?;
        match PassiveSettings::load(Some(&path), &[]) {
            Ok(s) => s.validate().map(|_| Outcome::Accepted).map_err(|e| format!("accepted but invalid: {e}")),
            Err(e) => fuzz::refused(&e, &origin),
        }
    };
    run_campaign("passive-gains", &seeds, 3000, &check);
    let check_overrides = |b: &[u8]| -> Result<Outcome, String> {
        let o = overrides(b);
        match PassiveSettings::load(None, &o) {
            Ok(_) => Ok(Outcome::Accepted),
            Err(e) => names_an_override(&e, &o, "controller gains"),
        }
    };
    let seeds = vec![b"dcm_kp=[2.0, 2.0]\nfeet_kp=300\npd_kp=2500".to_vec(), b"feedforward=false\ndt=0.002".to_vec()];
    run_campaign("passive-gain-overrides", &seeds, 3000, &check_overrides);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Robot descriptions (`RobotDescription::parse`, seeds the two committed files): accepted ones
/// give plant settings and gains that validate, for the Atalante model.
#[test]
fn fuzz_robot_description() {
    use exo_run::robot_description::RobotDescription;
    let origin = "robot.toml";
    // Atalante's model with the small biped's IMU frame too, so that both seeds are accepted.
    let mut model =
        exo_model::load_urdf(&root().join("atalante/atalante_patient.urdf"), exo_model::BaseKind::Floating).unwrap();
    model.add_frame("torso_imu", 0, exo_model::spatial::Transform::identity()).unwrap();
    // The joint groups are resolved on the small humanoid (its arms, waist and legs).
    let humanoid =
        exo_model::load_urdf(&root().join("minihumanoid/minihumanoid.urdf"), exo_model::BaseKind::Floating).unwrap();
    let seeds: Vec<Vec<u8>> = ["atalante/robot.toml", "minibiped/robot.toml", "minihumanoid/robot.toml"]
        .iter()
        .map(|p| std::fs::read(root().join(p)).unwrap())
        .chain([b"imu_frame = \"back_imu\"\n[gains]\nadmittance = [20.0, 25.0]\npd_kp = 3000.0\n".to_vec()])
        .collect();
    let check = |b: &[u8]| -> Result<Outcome, String> {
        let text = String::from_utf8_lossy(b);
        match RobotDescription::parse(&text, origin) {
            Ok(d) => {
                d.passive_settings(None, &[]).map_err(|e| format!("accepted but its gains fail: {e}"))?;
                // An IMU frame that the model lacks is refused when the plant is built, naming it.
                // Joint groups naming joints the model lacks, or a joint in two groups or in
                // none, are refused naming the file and the table.
                if let Err(e) = d.joint_groups(&humanoid, &["left_foot", "right_foot"], "torso_imu") {
                    return if e.contains(origin) && e.contains("[joint_groups]") {
                        Ok(Outcome::Refused)
                    } else {
                        Err(format!("joint groups refused without naming the file and table: {e}"))
                    };
                }
                match d.plant_settings(&model, vec![]) {
                    Ok(s) if s.validate().is_ok() => Ok(Outcome::Accepted),
                    Ok(s) => Err(format!("accepted but the plant settings are invalid: {:?}", s.validate())),
                    Err(e) if e.contains(origin) && e.contains("imu_frame") => Ok(Outcome::Refused),
                    Err(e) => Err(format!("plant settings refused without naming the file and key: {e}")),
                }
            }
            Err(e) => fuzz::refused(&e, origin),
        }
    };
    run_campaign("robot-description", &seeds, 3000, &check);
}

#[test]
fn fuzz_campaign_file() {
    // `exo-run campaign FILE`: the shipped campaigns mutated. What is accepted has a bounded,
    // finite, increasing grid and at least one controller.
    use exo_run::campaign::{Campaign as CampaignFile, MAX_RUNS};
    // Beside the shipped campaigns, so that their relative paths (the robot description, which
    // is read with the file) resolve.
    let origin = root().join("campaigns").join("fuzz-campaign.toml");
    let origin = origin.as_path();
    let origin_name = origin.display().to_string();
    let seeds: Vec<Vec<u8>> = ["smoke.toml", "figure_4_7.toml", "figure_3_16.toml"]
        .iter()
        .map(|f| std::fs::read(root().join("campaigns").join(f)).unwrap())
        .collect();
    let check = |b: &[u8]| -> Result<Outcome, String> {
        match CampaignFile::from_toml_str(&String::from_utf8_lossy(b), origin) {
            Ok(c) => {
                let n = c.eta_bar.len() * c.delta_tau.len() * c.t_eta.len();
                if n == 0 || n * (c.controllers.len() + 1) > MAX_RUNS || c.controllers.is_empty() {
                    return Err(format!("accepted a grid of {n} cells and {} controllers", c.controllers.len()));
                }
                for axis in [&c.eta_bar, &c.delta_tau, &c.t_eta] {
                    if axis.iter().any(|v| !v.is_finite() || *v < 0.0) || axis.windows(2).any(|w| w[1] <= w[0]) {
                        return Err(format!("accepted the axis {axis:?}"));
                    }
                }
                if !(c.duration.is_finite() && c.duration > 0.0) {
                    return Err(format!("accepted a duration of {} s", c.duration));
                }
                let cell = c.cells()[0];
                let _ = c.patient(&cell).phase(0.5);
                Ok(Outcome::Accepted)
            }
            Err(e) => fuzz::refused(&e.to_string(), &origin_name),
        }
    };
    run_campaign("campaign", &seeds, 3000, &check);
}
