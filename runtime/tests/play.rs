//! `exo-run play` end to end: the committed flat-foot gait walked in closed
//! loop on the MuJoCo plant with the estimator on the robot's sensors.

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn exo_run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_exo-run")).args(args).current_dir(root()).output().expect("exo-run runs")
}

#[test]
fn play_walks_the_flatfoot_gait_and_writes_its_log_and_plots() {
    let dir = std::env::temp_dir().join(format!("exo-play-{}", std::process::id()));
    let log = dir.join("run.mcap");
    let plots = dir.join("plots");
    std::fs::create_dir_all(&dir).unwrap();
    let out = exo_run(&[
        "play",
        "generated/flatfoot.bin",
        "--json",
        "--log",
        log.to_str().unwrap(),
        "--plots",
        plots.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_str(stdout.trim()).expect("one JSON object");
    assert_eq!(s["fell"], false, "{s}");
    assert!((s["duration_s"].as_f64().unwrap() - 10.0).abs() < 1e-9, "{s}");
    // STARTS, 7 steps of CS and its mirror, STOPS.
    assert_eq!(s["steps"], 9, "{s}");
    assert!(s["distance_m"].as_f64().unwrap() > 1.0, "{s}");
    assert!(s["max_com_error_m"].as_f64().unwrap() < 0.05, "{s}");
    for k in ["mean", "p99", "max"] {
        assert!(s["tick_us"][k].as_f64().unwrap() > 0.0, "{s}");
    }
    let bytes = std::fs::read(&log).unwrap();
    assert!(bytes.starts_with(b"\x89MCAP0\r\n") && bytes.len() > 100_000, "{} bytes", bytes.len());
    for png in ["com_time.png", "cop_time.png", "dcm_time.png", "com_cop_dcm_xy.png"] {
        assert!(std::fs::metadata(plots.join(png)).unwrap().len() > 10_000, "{png}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn play_refuses_an_artifact_of_another_model_and_bad_files() {
    let out = exo_run(&["play", "generated/flatfoot.bin", "--model", "problems/atalante/atalante_patient_robot.urdf"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("another model") && err.contains("flatfoot.bin"), "{err}");
    let out = exo_run(&["play", "problems/flatfoot.toml"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("flatfoot.toml"), "{err}");
    let out = exo_run(&["play", "generated/flatfoot.bin", "--set", "patient.mass_scale=-1"]);
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn nonsense_on_the_command_line_is_refused_with_the_valid_range() {
    let refused = |args: &[&str], needles: &[&str]| {
        let out = exo_run(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} accepted");
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` not in {err}");
        }
    };
    for d in ["nan", "inf", "0", "-5", "86401", "1e9", "ten"] {
        refused(&["play", "generated/flatfoot.bin", &format!("--duration={d}")], &["--duration", "86400"]);
    }
    refused(&["play", "generated/flatfoot.bin", "--controller", "pid"], &["pid", "passive", "tr", "op"]);
    refused(&["play", "generated/flatfoot.bin", "--set", "patient.mas_scale=1.1"], &["mas_scale", "mass_scale"]);
    refused(&["play", "generated/flatfoot.bin", "--gain", "pd_kpp=3"], &["pd_kpp", "pd_kp"]);
    refused(
        &["play", "generated/flatfoot.bin", "--set", "fault=[{kind=\"imu_nan\",start=1,duration=-1}]"],
        &["fault[0]", "imu_nan", "duration"],
    );
    refused(
        &[
            "play",
            "generated/flatfoot.bin",
            "--set",
            "fault=[{kind=\"encoder_jump\",start=1,duration=1,joint=\"elbow\",magnitude=0.1}]",
        ],
        &["fault[0]", "elbow"],
    );
}

#[test]
fn play_walks_with_the_patient_mass_off_by_ten_percent() {
    for scale in ["0.9", "1.1"] {
        let set = format!("patient.mass_scale={scale}");
        // The patient's share of each body only: the robot-only model gives the exoskeleton's.
        let out = exo_run(&[
            "play",
            "generated/flatfoot.bin",
            "--json",
            "--robot-model",
            "problems/atalante/atalante_patient_robot.urdf",
            "--set",
            &set,
        ]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "mass × {scale}: {stdout}\n{}", String::from_utf8_lossy(&out.stderr));
        let s: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
        assert_eq!(s["fell"], false, "mass × {scale}: {s}");
        assert_eq!(s["steps"], 9, "mass × {scale}: {s}");
        assert!(s["max_com_error_m"].as_f64().unwrap() < 0.05, "mass × {scale}: {s}");
    }
}

#[test]
fn play_walks_through_the_documented_lateral_push() {
    let out =
        exo_run(&["play", "generated/flatfoot.bin", "--json", "--perturb", "problems/perturbations/lateral_push.toml"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(s["fell"], false, "{s}");
    assert_eq!(s["steps"], 9, "{s}");
}

#[test]
fn the_lateral_push_is_absorbed_anywhere_in_the_middle_step_and_on_either_side() {
    use exo_run::plant::PlantPerturbations;
    use exo_run::play::{PlaySettings, play, read_artifact};
    let art = read_artifact(&root().join("generated/flatfoot.bin"), None).unwrap();
    let model = exo_model::parse_urdf(&art.model_urdf, "flatfoot.bin", exo_model::BaseKind::Floating).unwrap();
    for start in [4.6, 5.0, 5.4] {
        for side in [1.0, -1.0] {
            let text = format!(
                "[[push]]\nforce = [0.0, {}, 0.0]\nbody = \"back\"\nstart = {start}\nduration = 0.1\n",
                100.0 * side
            );
            let settings = PlaySettings {
                perturbations: PlantPerturbations::from_toml_str(&text, "test").unwrap(),
                ..PlaySettings::default()
            };
            let s = play(art.clone(), "flatfoot.bin", &model, &settings).unwrap();
            assert!(!s.fell && s.stopped.is_none(), "push {side:+} at {start} s: {s:?}");
        }
    }
}

#[test]
fn play_walks_the_footrolling_gait() {
    // generated/footrolling.bin (thesis §2.2.3): the cycle [CD, CS] and its mirror, the feet
    // rolling on their heel and toe edges in CD, estimator in the loop on the edge contacts.
    use exo_run::playback::Playback;
    let art = exo_run::play::read_artifact(&root().join("generated/footrolling.bin"), None).unwrap();
    let pb = Playback::new(art, 10.0, "footrolling.bin").unwrap();
    let (mut r0, mut r1) = (pb.reference(), pb.reference());
    pb.sample_into(0.0, &mut r0);
    pb.sample_into(pb.duration(), &mut r1);
    let nominal = r1.q[0] - r0.q[0];
    let out = exo_run(&["play", "generated/footrolling.bin", "--json"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_str(stdout.trim()).expect("one JSON object");
    eprintln!("footrolling: {s}; nominal distance {nominal} m");
    assert_eq!(s["fell"], false, "{s}");
    assert!(s["stopped"].is_null(), "{s}");
    assert!((s["duration_s"].as_f64().unwrap() - pb.duration()).abs() < 1e-6, "{s}");
    // STARTS, 7 steps of CS and its mirror, STOPS.
    assert_eq!(s["steps"], 9, "{s}");
    // The base travels the reference's distance (8 steps of 0.40 m, less the start and stop).
    let d = s["distance_m"].as_f64().unwrap();
    assert!(nominal > 3.0 && (d - nominal).abs() < 0.05 * nominal, "distance {d} m, nominal {nominal} m");
    assert!(s["max_com_error_m"].as_f64().unwrap() < 0.04, "{s}");
}

#[test]
fn play_refuses_a_domain_without_contacts() {
    use exo_run::play::{PlaySettings, play, read_artifact};
    let mut art = read_artifact(&root().join("generated/flatfoot.bin"), None).unwrap();
    let model = exo_model::parse_urdf(&art.model_urdf, "flatfoot.bin", exo_model::BaseKind::Floating).unwrap();
    art.domains[1].contacts.clear();
    let err = play(art, "flying.bin", &model, &PlaySettings::default()).unwrap_err().to_string();
    assert!(err.contains("flying.bin") && err.contains("STARTS") && err.contains("no contact"), "{err}");
}

#[test]
fn sweep_reports_every_case_and_the_counts_and_gains_errors_name_the_field() {
    let out = exo_run(&[
        "sweep",
        "generated/flatfoot.bin",
        "--duration",
        "3",
        "--push-times",
        "2.0",
        "--push-force",
        "100",
        "--mass-scales",
        "0.9,1.1",
        "--robot-model",
        "problems/atalante/atalante_patient_robot.urdf",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = v["cases"].as_array().unwrap().iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["nominal", "push +y at 2.00 s", "push -y at 2.00 s", "patient mass × 0.90", "patient mass × 1.10"]
    );
    assert_eq!((v["pushes_walked"].as_u64(), v["pushes"].as_u64()), (Some(2), Some(2)));
    assert_eq!((v["masses_walked"].as_u64(), v["masses"].as_u64()), (Some(2), Some(2)));
    assert!(String::from_utf8_lossy(&out.stderr).contains("sweep: 5/5 walks"));
    // A bad gain is refused before any walk, naming it.
    let out = exo_run(&["sweep", "generated/flatfoot.bin", "--gain", "pd_kp=-1"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("pd_kp = -1"));
    let out = exo_run(&["play", "generated/flatfoot.bin", "--gain", "no_such_gain=1"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no_such_gain"));
}

#[test]
fn the_documented_latency_and_noise_file_loads() {
    let p = exo_run::plant::PlantPerturbations::load(
        Some(&root().join("problems/perturbations/latency_noise.toml")),
        &["noise.seed=3".into()],
    )
    .unwrap();
    assert_eq!((p.actuation.delay_ticks, p.sensing.delay_ticks, p.noise.seed), (3, 1, 3));
    assert_eq!((p.noise.encoder, p.noise.gyro, p.noise.force), (1e-4, 0.01, 2.0));
    let err = exo_run::plant::PlantPerturbations::load(None, &["sensing.delay_ticks=-1".into()]).unwrap_err();
    assert!(err.to_string().contains("delay_ticks"), "{err}");
}

#[test]
fn play_tr_with_a_patient_file_reports_each_step() {
    let root = root();
    let out = exo_run(&[
        "play",
        root.join("generated/flatfoot.bin").to_str().unwrap(),
        "--controller",
        "tr",
        "--patient",
        root.join("problems/patients/slow_down.toml").to_str().unwrap(),
        "--duration",
        "4",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["controller"], "tr");
    assert!(j["patient"].as_str().unwrap().contains("eta_bar 0.6"));
    let steps = j["per_step"].as_array().unwrap();
    assert!(!steps.is_empty());
    for key in ["duration_s", "sigma_end", "length", "rate_min", "rate_mean", "rate_max", "cop_excursion_m", "fell"] {
        assert!(steps[0].get(key).is_some(), "per_step lacks {key}");
    }
    // A patient file without the rehabilitation controller, and a bad patient file.
    let out = exo_run(&[
        "play",
        root.join("generated/flatfoot.bin").to_str().unwrap(),
        "--patient",
        root.join("problems/patients/slow_down.toml").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--controller tr"));
    let bad = std::env::temp_dir().join("exo-bad-patient.toml");
    std::fs::write(&bad, "[velocity]\neta_bar = 0.5\n").unwrap();
    let out = exo_run(&[
        "play",
        root.join("generated/flatfoot.bin").to_str().unwrap(),
        "--controller",
        "tr",
        "--patient",
        bad.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("exo-bad-patient.toml") && err.contains("t_eta"), "{err}");
}

#[test]
fn the_dcm_feedback_has_authority_under_a_push_and_a_mass_error() {
    // Issue "a stabiliser that stabilises": with (2.18)–(2.19) on, a 200 N / 0.1 s push at 4.6 s
    // is absorbed; with the DCM feedback and the admittance off (gains 0: the CoM correction is
    // then zero) the same push makes the flat-foot walk fall. Under a 30 % heavier patient the
    // feedback keeps the CoM measurably closer to its reference.
    use exo_run::passive_controller::PassiveSettings;
    use exo_run::plant::PlantPerturbations;
    use exo_run::play::{PlaySettings, play, read_artifact};
    let art = read_artifact(&root().join("generated/flatfoot.bin"), None).unwrap();
    let model = exo_model::parse_urdf(&art.model_urdf, "flatfoot.bin", exo_model::BaseKind::Floating).unwrap();
    let off = PassiveSettings { dcm_kp: Some([0.0; 2]), admittance: Some([0.0; 2]), ..PassiveSettings::default() };
    let run = |controller: &PassiveSettings, perturbation: &str| {
        let settings = PlaySettings {
            controller: controller.clone(),
            perturbations: PlantPerturbations::from_toml_str(perturbation, "test").unwrap(),
            ..PlaySettings::default()
        };
        play(art.clone(), "flatfoot.bin", &model, &settings).unwrap()
    };
    let push = "[[push]]\nforce = [0.0, 200.0, 0.0]\nbody = \"back\"\nstart = 4.6\nduration = 0.1\n";
    let on = run(&PassiveSettings::default(), push);
    assert!(!on.fell && on.stopped.is_none(), "{on:?}");
    let without = run(&off, push);
    assert!(without.fell, "without the DCM feedback the push should topple the walk: {without:?}");
    // A 30 % heavier patient (the patient's share of each body, the exoskeleton's kept: the
    // robot-only model), measured 1.6 cm with the feedback and 3.6 cm without.
    let robot = exo_model::load_urdf(
        &root().join("problems/atalante/atalante_patient_robot.urdf"),
        exo_model::BaseKind::Floating,
    )
    .unwrap();
    let heavy = |controller: &PassiveSettings| {
        let settings = PlaySettings {
            controller: controller.clone(),
            perturbations: PlantPerturbations::from_toml_str("[patient]\nmass_scale = 1.3\n", "test").unwrap(),
            robot: Some(robot.clone()),
            ..PlaySettings::default()
        };
        play(art.clone(), "flatfoot.bin", &model, &settings).unwrap()
    };
    let (on, without) = (heavy(&PassiveSettings::default()), heavy(&off));
    assert!(!on.fell && !without.fell);
    assert!(
        on.max_com_error_m < 0.8 * without.max_com_error_m,
        "{} vs {}",
        on.max_com_error_m,
        without.max_com_error_m
    );
}

#[test]
fn both_gaits_walk_with_4_ms_of_loop_latency_and_the_documented_noise() {
    // Issue "a stabiliser that stabilises": 3 ms between the torque command and the drives, 1 ms
    // between the sensors and the controller, and the documented sensor noise
    // (problems/perturbations/latency_noise.toml), 10 s of each committed gait, the default
    // controller. Without the drives' reflected inertia in the model (docs/passive-controller.md,
    // "Latency") both falls within 2 s.
    use exo_run::plant::PlantPerturbations;
    use exo_run::play::{PlaySettings, play, read_artifact};
    let file = root().join("problems/perturbations/latency_noise.toml");
    let perturbations = PlantPerturbations::load(Some(&file), &[]).unwrap();
    assert_eq!((perturbations.actuation.delay_ticks, perturbations.sensing.delay_ticks), (3, 1));
    for gait in ["flatfoot", "footrolling"] {
        let art = read_artifact(&root().join(format!("generated/{gait}.bin")), None).unwrap();
        let model = exo_model::parse_urdf(&art.model_urdf, gait, exo_model::BaseKind::Floating).unwrap();
        let settings = PlaySettings { perturbations: perturbations.clone(), ..PlaySettings::default() };
        let out = play(art, gait, &model, &settings).unwrap();
        assert!(!out.fell && out.stopped.is_none(), "{gait}: {out:?}");
        assert!(out.duration_s >= 9.9, "{gait}: {out:?}");
        assert!(out.max_com_error_m < 0.03, "{gait}: CoM error {} m", out.max_com_error_m);
    }
}
