//! Bring your own biped (docs/your-robot.md): the small biped of problems/minibiped (39 kg,
//! hips yaw-roll-pitch, pitch-roll ankles, soles placed on its feet by the problem, force
//! sensors at the sole corners, an IMU frame of its own) and the small humanoid of
//! problems/minihumanoid (the same legs under a waist and two arms, the arms held by the posture
//! task) walk 10 s in closed loop from their own files with every controller; what the runtime
//! derives for a robot without a description (IMU, crash spheres, joint groups) is what the
//! committed descriptions write out; and no Atalante name or number is left in the optimizer's
//! or the runtime's code.

mod common;

use std::path::{Path, PathBuf};

use exo_model::{BaseKind, Data, forward_kinematics, frame_placement, parse_urdf};
use exo_run::play::{ControllerKind, PlaySettings, feet_of, play, read_artifact};
use exo_run::robot_description::{JointGroups, RobotDescription};
use exo_run::simulated_patient::SimulatedPatient;

use common::root;

const ARTIFACT: &str = "generated/minibiped-flatfoot.bin";

fn minibiped() -> (exo_model::artifact::Artifact, exo_model::Model) {
    let art = read_artifact(&root().join(ARTIFACT), None).unwrap();
    let model = parse_urdf(&art.model_urdf, ARTIFACT, BaseKind::Floating).unwrap();
    (art, model)
}

fn description(dir: &str) -> RobotDescription {
    RobotDescription::load(&root().join(format!("problems/{dir}/robot.toml"))).unwrap()
}

#[test]
fn the_small_biped_walks_ten_seconds_with_every_controller_from_its_own_files() {
    let (art, model) = minibiped();
    assert!(model.mass < 50.0, "{}", model.mass);
    let robot = description("minibiped");
    let slow = SimulatedPatient::load(&root().join("problems/minibiped/slow_down.toml")).unwrap();
    let cases = [
        (ControllerKind::Passive, SimulatedPatient::Nominal),
        (ControllerKind::Tr, SimulatedPatient::Nominal),
        (ControllerKind::Op, SimulatedPatient::Nominal),
        (ControllerKind::Tr, slow.clone()),
        (ControllerKind::Op, slow),
    ];
    for (kind, patient) in cases {
        let settings = PlaySettings {
            duration: 10.0,
            kind,
            patient: patient.clone(),
            controller: robot.passive_settings(None, &[]).unwrap(),
            robot_description: robot.clone(),
            ..PlaySettings::default()
        };
        let what = format!("{kind:?}, {}", if patient == SimulatedPatient::Nominal { "nominal" } else { "slow-down" });
        let s = play(art.clone(), ARTIFACT, &model, &settings).unwrap();
        assert!(!s.fell && s.stopped.is_none() && s.diverged_at_s.is_none(), "{what}: {s:?}");
        // 0.8 s steps: the walk is the whole gait cycles that fit in 10 s.
        assert!(s.duration_s > 9.5, "{what}: {}", s.duration_s);
        let steps = if patient == SimulatedPatient::Nominal { 11 } else { 8 };
        assert!(s.steps >= steps, "{what}: {} steps", s.steps);
        assert!(s.max_com_error_m < 0.03, "{what}: CoM error {}", s.max_com_error_m);
        assert_eq!((s.torque_clamped_ticks, s.torque_non_finite_ticks, s.sot_fallbacks), (0, 0, 0), "{what}");
        if kind == ControllerKind::Op {
            // Every step planned (on the LIP CoP: the full-body residual of this robot's legs
            // leaves no LIP-feasible nominal step, docs/rehabilitation-controller.md).
            assert_eq!(s.op_unplanned_steps, Some(0), "{what}");
            assert!(s.per_step.iter().all(|r| r.op_planned && r.op_retimed_ticks > 0 || !r.completed), "{what}");
        }
    }
}

#[test]
fn what_the_runtime_derives_is_what_the_committed_descriptions_write() {
    for (dir, artifact) in [("atalante", "generated/flatfoot.bin"), ("minibiped", ARTIFACT)] {
        let art = read_artifact(&root().join(artifact), None).unwrap();
        let mut model = parse_urdf(&art.model_urdf, artifact, BaseKind::Floating).unwrap();
        let feet = feet_of(&art, artifact, &mut model).unwrap();
        let written = description(dir);
        let derived = RobotDescription::default();
        assert_eq!(
            derived.plant_settings(&model, feet.clone()).unwrap(),
            written.plant_settings(&model, feet).unwrap(),
            "{dir}"
        );
        // Atalante's file pins its hand-tuned task gains (below); the small biped's derives them.
        if dir == "minibiped" {
            assert_eq!(derived.passive_settings(None, &[]).unwrap(), written.passive_settings(None, &[]).unwrap());
        }
    }
    // A robot with no IMU-named frame: the root link; with two, the root link too.
    let mut model = common::model();
    assert_eq!(exo_run::robot_description::derived_imu_frame(&model), "back_imu");
    model.add_frame("chest_imu", 0, exo_model::spatial::Transform::identity()).unwrap();
    assert_eq!(exo_run::robot_description::derived_imu_frame(&model), model.root_link);
}

/// The task gains derived from the LIP frequency ω₀ = √(g/z₀) (`TaskGains::derive`): z₀ (the
/// neutral pose's) checked against the CoM height the optimizer computed for the gait (its knots'
/// mean, within 2 cm); on the exoskeleton the derivation
/// comes within 1.5 % of the gains tuned by hand on it (its committed robot file), so the rule
/// is that tuning expressed in units of ω₀; each gain scales as ω₀ or ω₀², so the small biped,
/// 0.64 m tall at the CoM against 0.89, gets its gains √(0.89/0.64) or 0.89/0.64 times higher; a
/// gain given in the settings wins. The acceleration bounds are each joint's effort over its
/// drive's inertia, above every committed gait's own accelerations.
#[test]
fn task_gains_and_acceleration_bounds_are_derived_from_the_model() {
    use exo_run::passive_controller::{PassiveController, PassiveSettings, TaskGains, lip_frequency};
    let g = exo_model::model::STANDARD_GRAVITY;
    let mut omegas = Vec::new();
    for (dir, artifact) in [
        ("atalante", "generated/flatfoot.bin"),
        ("atalante", "generated/footrolling.bin"),
        ("minibiped", ARTIFACT),
        ("minihumanoid", HUMANOID),
    ] {
        let art = read_artifact(&root().join(artifact), None).unwrap();
        let mut model = parse_urdf(&art.model_urdf, artifact, BaseKind::Floating).unwrap();
        let feet = feet_of(&art, artifact, &mut model).unwrap();
        let frames: Vec<&str> = feet.iter().map(|f| f.frame.as_str()).collect();
        let ids: Vec<_> = frames.iter().map(|f| model.frame_id(f).unwrap()).collect();
        let w = lip_frequency(&model, &ids).unwrap();
        let walking = art.knots.iter().map(|k| k.com[2]).sum::<f64>() / art.knots.len() as f64;
        let z0 = g / (w * w);
        assert!((z0 - walking).abs() < 0.02, "{artifact}: z0 {z0} against the walk's {walking}");
        let d = TaskGains::derive(&model, &ids, &PassiveSettings::default()).unwrap();
        let w2 = w * w;
        assert!((d.dcm_kp[0] - 0.9 * w).abs() < 1e-12 && (d.admittance[1] - 2.75 * w2).abs() < 1e-9, "{d:?}");
        assert!((d.feet_kp - 36.0 * w2).abs() < 1e-9 && (d.feet_kd - 12.0 * w).abs() < 1e-12, "{d:?}");
        assert!((d.back_kp - 9.0 * w2).abs() < 1e-9 && (d.posture_kd - 6.0 * w).abs() < 1e-12, "{d:?}");
        let ctl = PassiveController::new(
            &model,
            &frames,
            &description(dir).imu_frame(&model).unwrap(),
            PassiveSettings::default(),
        )
        .unwrap();
        assert_eq!(ctl.task_gains(), &d);
        for ((j, &cap), k) in model.actuated().zip(ctl.acceleration_caps()).zip(std::iter::repeat(&art.knots)) {
            assert!(j.armature > 0.0 && (cap - j.limits.effort / j.armature).abs() < 1e-9, "{}: {cap}", j.name);
            let peak = k.iter().map(|k| k.a[j.idx].abs()).fold(0.0, f64::max);
            assert!(cap > 2.0 * peak, "{artifact} {}: bound {cap} against the gait's {peak} rad/s²", j.name);
        }
        if dir == "atalante" {
            let tuned = description(dir).passive_settings(None, &[]).unwrap();
            let t = TaskGains::derive(&model, &ids, &tuned).unwrap();
            let pairs = [
                (d.dcm_kp[0], t.dcm_kp[0]),
                (d.admittance[0], t.admittance[0]),
                (d.feet_kp, t.feet_kp),
                (d.feet_kd, t.feet_kd),
                (d.back_kp, t.back_kp),
                (d.back_kd, t.back_kd),
                (d.posture_kp, t.posture_kp),
                (d.posture_kd, t.posture_kd),
            ];
            for (derived, hand) in pairs {
                assert!((derived / hand - 1.0).abs() < 0.015, "derived {derived} against tuned {hand}");
            }
            // Given gains win, and one acceleration bound replaces the per-joint ones.
            let ctl = PassiveController::new(&model, &frames, "back_imu", tuned).unwrap();
            assert_eq!((ctl.task_gains().feet_kp, ctl.task_gains().dcm_kp), (400.0, [3.0, 3.0]));
            assert!(ctl.acceleration_caps().iter().all(|&a| a == 200.0));
        }
        omegas.push(w);
    }
    // Smaller robots fall faster: ω₀ of the small biped over the exoskeleton's is √(z₀ ratio).
    assert!(omegas[2] > 1.15 * omegas[0] && omegas[3] > 1.1 * omegas[0], "{omegas:?}");
    // Every task gain and the acceleration bound are derived unless given.
    let d = PassiveSettings::default();
    assert!(d.dcm_kp.is_none() && d.admittance.is_none() && d.max_joint_acceleration.is_none(), "{d:?}");
    let pds = [d.feet_kp, d.feet_kd, d.back_kp, d.back_kd, d.posture_kp, d.posture_kd];
    assert!(pds.iter().all(Option::is_none), "{d:?}");
    // Without a transmission (no drive inertia), a joint's bound is its effort over the inertia of
    // its own link about its axis (the knee: the shank alone, not the shank and foot of M_jj).
    let (art, mut model) = minibiped();
    let feet = feet_of(&art, ARTIFACT, &mut model).unwrap();
    let frames: Vec<&str> = feet.iter().map(|f| f.frame.as_str()).collect();
    let knee = model.joints.iter().position(|j| j.name == "left_knee").unwrap();
    let mut bare = model.clone();
    bare.joints.iter_mut().for_each(|j| j.armature = 0.0);
    let caps = exo_run::passive_controller::joint_acceleration_caps(&bare, &d);
    let k = bare.actuated().position(|j| j.name == "left_knee").unwrap();
    let j = &bare.joints[knee];
    // The shank's moment about the knee axis, aᵀ I_o a with I_o its rotational inertia about the
    // joint origin (the code takes it through the spatial inertia's product with the subspace).
    let axis = j.motion_subspace().ang.0;
    let rot = j.inertia.i_o.0;
    let mut i_axis = 0.0;
    for r in 0..3 {
        for s in 0..3 {
            i_axis += axis[r] * rot[r][s] * axis[s];
        }
    }
    assert!(
        (caps[k] - j.limits.effort / i_axis).abs() < 1e-9 * caps[k],
        "{} against {}",
        caps[k],
        j.limits.effort / i_axis
    );
    let mut data = Data::new(&bare);
    let mjj = exo_model::crba(&bare, &mut data, &vec![0.0; bare.nq()])[(j.idx, j.idx)];
    assert!(i_axis < mjj && caps.iter().all(|c| c.is_finite() && *c > 0.0), "{i_axis} {mjj} {caps:?}");
    // A joint without an effort limit (the URDF's missing or zero effort) has no finite bound:
    // refused, naming the joint, unless one bound is given.
    model.joints[knee].limits.effort = f64::INFINITY;
    let e = PassiveController::new(&model, &frames, "torso_imu", d.clone()).err().unwrap();
    assert!(e.contains("left_knee") && e.contains("max_joint_acceleration"), "{e}");
    let one = PassiveSettings { max_joint_acceleration: Some(100.0), ..d.clone() };
    assert!(PassiveController::new(&model, &frames, "torso_imu", one).is_ok());
    // No feet: no LIP height to derive the task gains from.
    assert!(lip_frequency(&model, &[]).unwrap_err().contains("feet"));
}

#[test]
fn crash_spheres_clear_the_ground_on_a_small_robot() {
    // The ankles of the small biped are 5.5 cm above its soles: a 5 cm sphere there would be on
    // the ground; each sphere is at most half its joint's height (here 2.75 cm at the ankles).
    let (art, mut model) = minibiped();
    let feet = feet_of(&art, ARTIFACT, &mut model).unwrap();
    let settings = RobotDescription::default().plant_settings(&model, feet.clone()).unwrap();
    let radii = exo_run::plant::mjcf::crash_radii(&model, &settings);
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &model.neutral());
    let sole_z = feet
        .iter()
        .map(|f| frame_placement(&model, &data, model.frame_id(&f.frame).unwrap()).trans.0[2])
        .fold(f64::INFINITY, f64::min);
    for (b, j) in model.joints.iter().enumerate() {
        let h = data.o_x_i[b].trans.0[2] - sole_z;
        assert!(radii[b] <= 0.05 + 1e-15 && radii[b] <= 0.5 * h + 1e-12, "{}: r {} at height {h}", j.link, radii[b]);
    }
    let ankle = model.joints.iter().position(|j| j.name == "left_ankle_pitch").unwrap();
    assert!((radii[ankle] - 0.0275).abs() < 1e-9, "{}", radii[ankle]);
    // Atalante's are all 5 cm but the feet's (none): what they were before the derivation.
    let (art, mut model) = common::flatfoot();
    let feet = feet_of(&art, "flatfoot.bin", &mut model).unwrap();
    let settings = RobotDescription::default().plant_settings(&model, feet).unwrap();
    let radii = exo_run::plant::mjcf::crash_radii(&model, &settings);
    let links: Vec<(&str, f64)> = model.joints.iter().map(|j| j.link.as_str()).zip(radii.iter().copied()).collect();
    assert!(links.iter().all(|&(l, r)| r == 0.05 || l.ends_with("foot")), "{links:?}");
}

/// Code lines (comments aside) of every `.rs` file under `dir`.
fn code_lines(dir: &Path, out: &mut Vec<(PathBuf, usize, String)>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            code_lines(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            for (i, l) in std::fs::read_to_string(&p).unwrap().lines().enumerate() {
                let code = l.split("//").next().unwrap_or("");
                if !code.trim().is_empty() {
                    out.push((p.clone(), i + 1, code.to_string()));
                }
            }
        }
    }
}

#[test]
fn no_atalante_name_or_number_in_the_optimizer_or_the_runtime() {
    let mut lines = Vec::new();
    for d in ["runtime/src", "optimizer/src"] {
        code_lines(&root().join(d), &mut lines);
    }
    assert!(lines.len() > 10_000, "{} code lines: the walk missed the sources", lines.len());
    // Atalante's frames, links and joints (problems/atalante/README.md), and the numbers its
    // controller was once tuned with.
    let names = [
        "back_imu",
        "left_sole",
        "right_sole",
        "_front_left",
        "_back_right",
        "hip_frontal",
        "hip_transverse",
        "hip_sagittal",
        "ankle_henke",
        "ankle_sagittal",
        "atalante",
        "5000.0",
        "5e3",
        // Its task gains (DCM, admittance), now in its robot description (the defaults are all
        // derived: `task_gains_and_acceleration_bounds_are_derived_from_the_model`).
        "[3.0, 3.0]",
        "[30.0, 30.0]",
    ];
    let found: Vec<String> = lines
        .iter()
        .filter_map(|(p, n, l)| {
            let lower = l.to_ascii_lowercase();
            names
                .iter()
                .find(|x| lower.contains(&x.to_ascii_lowercase()))
                .map(|x| format!("{}:{n}: `{x}` in {}", p.display(), l.trim()))
        })
        .collect();
    assert!(found.is_empty(), "{}", found.join("\n"));
}

#[test]
fn a_locked_joint_holds_its_angle_under_any_torque_and_the_walk_goes_on() {
    use exo_run::plant::{Plant, PlantPerturbations};
    let (art, mut model) = minibiped();
    let feet = feet_of(&art, ARTIFACT, &mut model).unwrap();
    let pb = exo_run::playback::Playback::new(art.clone(), 10.0, ARTIFACT).unwrap();
    let mut r = pb.reference();
    pb.sample_into(0.0, &mut r);
    let yaw = model.joint_id("left_hip_yaw").unwrap();
    let yaw_act = model.actuated().position(|j| j.idx == yaw).unwrap();
    let lock = r.q[yaw];
    // The same ±40 N·m square wave on the hip yaw, locked and free.
    let run = |locked: bool| {
        let text = if locked { format!("[locked_joints]\nleft_hip_yaw = {lock}\n") } else { String::new() };
        let d = RobotDescription::parse(&text, "locked.toml").unwrap();
        let settings = d.plant_settings(&model, feet.clone()).unwrap();
        let mut plant = Plant::new(&model, None, settings, PlantPerturbations::default()).unwrap();
        plant.reset(&r.q, &r.v).unwrap();
        let mut tau = vec![0.0; model.actuated().count()];
        let mut worst: f64 = 0.0;
        for k in 0..200 {
            tau[yaw_act] = if (k / 25) % 2 == 0 { 40.0 } else { -40.0 };
            plant.step(&tau).unwrap();
            worst = worst.max((plant.q()[yaw] - lock).abs());
        }
        worst
    };
    let (locked, free) = (run(true), run(false));
    eprintln!("hip yaw under a ±40 N·m square wave for 0.2 s: locked {locked:.2e} rad, free {free:.3} rad");
    assert!(locked < 2e-3, "locked: the hip yaw moved {locked} rad");
    assert!(free > 50.0 * locked && free > 0.05, "free: {free} rad (locked {locked})");
    // Locked, the small biped still walks its gait (the gait barely turns its hips).
    let text = format!(
        "[locked_joints]\nleft_hip_yaw = {lock}\nright_hip_yaw = {}\n",
        r.q[model.joint_id("right_hip_yaw").unwrap()]
    );
    let d = RobotDescription::parse(&text, "locked.toml").unwrap();
    let settings = PlaySettings { duration: 10.0, robot_description: d, ..PlaySettings::default() };
    let s = play(art.clone(), ARTIFACT, &model, &settings).unwrap();
    assert!(!s.fell && s.stopped.is_none() && s.steps >= 11, "{s:?}");
    // A joint the model lacks, or an angle outside the joint's limits, is refused naming it.
    for (text, what) in
        [("[locked_joints]\nwaist = 0.0\n", "`waist`"), ("[locked_joints]\nleft_knee = 3.0\n", "outside its limits")]
    {
        let d = RobotDescription::parse(text, "locked.toml").unwrap();
        let settings = PlaySettings { duration: 1.0, robot_description: d, ..PlaySettings::default() };
        let e = play(art.clone(), ARTIFACT, &model, &settings).unwrap_err().to_string();
        assert!(e.contains(what) && e.contains("locked joint"), "{e}");
    }
    assert!(
        RobotDescription::parse("[locked_joints]\nleft_knee = nan\n", "locked.toml")
            .unwrap_err()
            .contains("locked.toml")
    );
}

/// `[plant] substeps`: the physics step is the 1 ms tick over them; out of [1, 100] refused
/// naming the file and the table.
#[test]
fn plant_substeps_divide_the_tick() {
    let (art, _) = minibiped();
    let mut model = parse_urdf(&art.model_urdf, ARTIFACT, BaseKind::Floating).unwrap();
    let feet = feet_of(&art, ARTIFACT, &mut model).unwrap();
    for (n, step) in [(1, 1e-3), (2, 0.5e-3), (4, 0.25e-3)] {
        let d = RobotDescription::parse(&format!("[plant]\nsubsteps = {n}\n"), "r.toml").unwrap();
        let s = d.plant_settings(&model, feet.clone()).unwrap();
        assert_eq!((s.substeps, s.timestep, s.tick()), (n, step, 1e-3));
    }
    for n in [0, 101] {
        let e = RobotDescription::parse(&format!("[plant]\nsubsteps = {n}\n"), "r.toml").unwrap_err();
        assert!(e.contains("r.toml") && e.contains("[plant]") && e.contains("substeps"), "{e}");
    }
}

#[test]
fn an_artifact_carries_its_robot_description_in_its_problem() {
    let (mut art, _) = minibiped();
    // The committed problem has no [robot]: derived, unless --robot is given.
    assert_eq!(RobotDescription::of_artifact(&art, ARTIFACT).unwrap(), None);
    let file = root().join("problems/minibiped/robot.toml");
    assert_eq!(RobotDescription::for_play(Some(&file), &art, ARTIFACT).unwrap(), description("minibiped"));
    let plain = art.problem_toml.clone();
    art.problem_toml = format!("{plain}\n[robot]\nimu_frame = \"torso_imu\"\n[robot.plant]\ncrash_radius = 0.04\n");
    let own = RobotDescription::of_artifact(&art, ARTIFACT).unwrap().unwrap();
    assert_eq!((own.imu_frame.as_deref(), own.plant.crash_radius), (Some("torso_imu"), Some(0.04)));
    assert_eq!(RobotDescription::for_play(None, &art, ARTIFACT).unwrap().plant.crash_radius, Some(0.04));
    // A file given on the command line wins over the artifact's own.
    assert_eq!(RobotDescription::for_play(Some(&file), &art, ARTIFACT).unwrap().plant.crash_radius, Some(0.05));
    // A bad table is refused naming the artifact, the embedded problem and the key.
    art.problem_toml = format!("{plain}\n[robot.plant]\nfriction = -1.0\n");
    let e = RobotDescription::of_artifact(&art, ARTIFACT).unwrap_err();
    assert!(e.contains(ARTIFACT) && e.contains("[robot]") && e.contains("friction"), "{e}");
}

const HUMANOID: &str = "generated/minihumanoid-flatfoot.bin";

fn minihumanoid() -> (exo_model::artifact::Artifact, exo_model::Model) {
    let art = read_artifact(&root().join(HUMANOID), None).unwrap();
    let model = parse_urdf(&art.model_urdf, HUMANOID, BaseKind::Floating).unwrap();
    (art, model)
}

fn group_names(groups: &JointGroups, model: &exo_model::Model) -> [Vec<String>; 3] {
    groups.names(model).map(|(_, n)| n)
}

/// The joint groups derived from the kinematic tree are what the committed descriptions write:
/// the legs between the root and a sole, the torso between the root and the IMU, the arms the
/// rest; bad groups are refused naming the group and the joint.
#[test]
fn joint_groups_come_from_the_kinematic_tree() {
    for (dir, artifact, torso, arms) in
        [("atalante", "generated/flatfoot.bin", 0, 0), ("minibiped", ARTIFACT, 0, 0), ("minihumanoid", HUMANOID, 1, 6)]
    {
        let art = read_artifact(&root().join(artifact), None).unwrap();
        let mut model = parse_urdf(&art.model_urdf, artifact, BaseKind::Floating).unwrap();
        let feet = feet_of(&art, artifact, &mut model).unwrap();
        let frames: Vec<&str> = feet.iter().map(|f| f.frame.as_str()).collect();
        let written = description(dir);
        let imu = written.imu_frame(&model).unwrap();
        let derived = RobotDescription::default().joint_groups(&model, &frames, &imu).unwrap();
        assert_eq!(derived, written.joint_groups(&model, &frames, &imu).unwrap(), "{dir}");
        assert_eq!((derived.legs.len(), derived.torso.len(), derived.arms.len()), (12, torso, arms), "{dir}");
        let mut all: Vec<usize> = derived.legs.iter().chain(&derived.torso).chain(&derived.arms).copied().collect();
        all.sort_unstable();
        assert_eq!(all, model.actuated().map(|j| j.idx).collect::<Vec<_>>(), "{dir}: every actuated joint once");
    }
    let (art, mut model) = minihumanoid();
    let feet = feet_of(&art, HUMANOID, &mut model).unwrap();
    let frames: Vec<&str> = feet.iter().map(|f| f.frame.as_str()).collect();
    let [legs, torso, arms] =
        group_names(&RobotDescription::default().joint_groups(&model, &frames, "torso_imu").unwrap(), &model);
    assert_eq!(torso, ["waist_yaw"]);
    assert!(arms.iter().all(|n| n.contains("shoulder") || n.contains("elbow")), "{arms:?}");
    assert!(legs.iter().all(|n| n.contains("hip") || n.contains("knee") || n.contains("ankle")), "{legs:?}");
    // With the IMU on the pelvis, the waist is an arm-like joint: held by the posture task.
    let g = RobotDescription::default().joint_groups(&model, &frames, &model.root_link.clone()).unwrap();
    assert_eq!((g.torso.len(), g.arms.len()), (0, 7));
    // Named groups win; what they leave out must still be somewhere; an arm cannot move a sole.
    let refused = |text: &str, needle: &str| {
        let d = RobotDescription::parse(text, "groups.toml").unwrap();
        let e = d.joint_groups(&model, &frames, "torso_imu").unwrap_err();
        assert!(e.contains("groups.toml") && e.contains("[joint_groups]") && e.contains(needle), "{e}");
    };
    refused("[joint_groups]\narms = [\"left_wrist\"]\n", "`left_wrist` is not an actuated joint");
    refused("[joint_groups]\narms = [\"waist_yaw\"]\ntorso = [\"waist_yaw\"]\n", "also in");
    refused("[joint_groups]\ntorso = []\n", "`waist_yaw` is in no group");
    refused("[joint_groups]\narms = [\"left_knee\"]\n", "`left_knee` moves a sole");
    refused("[joint_groups]\narms = [\"waist_yaw\"]\n", "`left_shoulder_pitch` is in no group");
    // The waist named an arm: the torso (derived) loses it.
    let mut all_arms = arms.clone();
    all_arms.push("waist_yaw".into());
    let d = RobotDescription::parse(&format!("[joint_groups]\narms = {all_arms:?}\n"), "groups.toml").unwrap();
    let g = d.joint_groups(&model, &frames, "torso_imu").unwrap();
    assert_eq!((g.legs.len(), g.torso.len(), g.arms.len()), (12, 0, 7));
}

/// The arms are held by the posture task alone, at the feet tasks' level: asked for a CoM
/// acceleration the reference does not have (a CoP error through the admittance (2.19)), the
/// stack gives the arms exactly the posture task's acceleration (2.45) and meets the CoM task
/// with the other joints; without the hold, the CoM task moves the arms too.
#[test]
fn held_arms_follow_the_posture_task_and_the_com_task_is_met_without_them() {
    use exo_run::passive_controller::{Measured, PassiveController};
    let (art, mut model) = minihumanoid();
    let feet = feet_of(&art, HUMANOID, &mut model).unwrap();
    let frames: Vec<&str> = feet.iter().map(|f| f.frame.as_str()).collect();
    let groups = description("minihumanoid").joint_groups(&model, &frames, "torso_imu").unwrap();
    let settings = description("minihumanoid").passive_settings(None, &[]).unwrap();
    let pb = exo_run::playback::Playback::new(art.clone(), 10.0, HUMANOID).unwrap();
    let mut r = pb.reference();
    // Mid single support of the first cyclic step.
    pb.sample_into(1.6, &mut r);
    let mut q = r.q.clone();
    for &j in &groups.arms {
        q[j] += 0.01;
    }
    let m = Measured { q: &q, v: &r.v.clone(), cop: [r.cop[0] + 0.02, r.cop[1] - 0.01] };
    let gains = *PassiveController::new(&model, &frames, "torso_imu", settings.clone()).unwrap().task_gains();
    let posture = |j: usize| r.a[j] + gains.posture_kp * (r.q[j] - q[j]) + gains.posture_kd * (r.v[j] - m.v[j]);
    let mut worst = [0.0f64; 2];
    for (k, held) in [true, false].into_iter().enumerate() {
        let mut ctl = PassiveController::new(&model, &frames, "torso_imu", settings.clone()).unwrap();
        if held {
            ctl.hold_by_posture(&groups.arms).unwrap();
        }
        let out = ctl.tick(&r, &m).unwrap();
        assert!(out.task_errors[0] < 1e-6 && out.task_errors[1] < 1e-6, "held {held}: {:?}", out.task_errors);
        worst[k] = groups.arms.iter().map(|&j| (out.qdd[j] - posture(j)).abs()).fold(0.0, f64::max);
    }
    eprintln!("arms' q̈ off the posture task: held {:.1e}, free {:.2e} rad/s²", worst[0], worst[1]);
    assert!(worst[0] < 1e-8, "held: {}", worst[0]);
    assert!(worst[1] > 1e-2, "free: {}", worst[1]);
    // An unknown coordinate, or one given twice, is refused.
    let mut ctl = PassiveController::new(&model, &frames, "torso_imu", settings).unwrap();
    assert!(ctl.hold_by_posture(&[0]).is_err());
    assert!(ctl.hold_by_posture(&[groups.arms[0], groups.arms[0]]).is_err());
}

/// A robot with a waist and arms walks 10 s with every controller from its own files, its arms
/// held still by the posture task; and with the arms locked in the plant as well.
#[test]
fn the_small_humanoid_walks_ten_seconds_holding_its_arms() {
    let (art, model) = minihumanoid();
    assert!(model.mass < 50.0 && model.actuated().count() == 19, "{}", model.mass);
    let robot = description("minihumanoid");
    let locked = {
        let mut d = robot.clone();
        let stand = &art.knots[0].q;
        for name in ["shoulder_pitch", "shoulder_roll", "elbow"] {
            for side in ["left", "right"] {
                let n = format!("{side}_{name}");
                d.locked_joints.insert(n.clone(), stand[model.joints[model.joint_id(&n).unwrap()].idx]);
            }
        }
        d
    };
    for (kind, d, what) in [
        (ControllerKind::Passive, &robot, "passive"),
        (ControllerKind::Tr, &robot, "tr"),
        (ControllerKind::Op, &robot, "op"),
        (ControllerKind::Op, &locked, "op, arms locked"),
    ] {
        let settings = PlaySettings {
            duration: 10.0,
            kind,
            controller: d.passive_settings(None, &[]).unwrap(),
            robot_description: d.clone(),
            ..PlaySettings::default()
        };
        let s = play(art.clone(), HUMANOID, &model, &settings).unwrap();
        assert!(!s.fell && s.stopped.is_none() && s.diverged_at_s.is_none(), "{what}: {s:?}");
        assert!(s.duration_s > 9.5 && s.steps >= 11, "{what}: {} s, {} steps", s.duration_s, s.steps);
        assert!(s.max_com_error_m < 0.03, "{what}: CoM error {}", s.max_com_error_m);
        assert_eq!((s.torque_clamped_ticks, s.torque_non_finite_ticks, s.sot_fallbacks), (0, 0, 0), "{what}");
        let e = s.max_joint_error_rad;
        eprintln!("{what}: joint errors legs {:.2e}, torso {:.2e}, arms {:.2e} rad", e.legs, e.torso, e.arms);
        assert!(e.arms < 2e-3 && e.torso < 2e-3, "{what}: {e:?}");
        assert!(e.legs > 0.0, "{what}: the walk moved the legs off their reference somewhere");
    }
}

/// A gait that needs more joint acceleration than the stack's bound (2.29) allows could not be
/// followed even on its nominal state: refused at start-up naming the joint and the gain.
#[test]
fn a_gait_faster_than_the_acceleration_bound_is_refused_naming_the_joint() {
    let (art, model) = minibiped();
    let d = RobotDescription::parse("[gains]\nmax_joint_acceleration = 20.0\n", "fast.toml").unwrap();
    let settings = PlaySettings {
        duration: 1.0,
        controller: d.passive_settings(None, &[]).unwrap(),
        robot_description: d,
        ..PlaySettings::default()
    };
    let e = play(art.clone(), ARTIFACT, &model, &settings).unwrap_err().to_string();
    assert!(e.contains(ARTIFACT) && e.contains("max_joint_acceleration = 20") && e.contains("rad/s²"), "{e}");
    // The gait peaks at 28 rad/s² (hip roll): 30 lets it play.
    let d = RobotDescription::parse("[gains]\nmax_joint_acceleration = 30.0\n", "fast.toml").unwrap();
    let settings = PlaySettings {
        duration: 1.0,
        controller: d.passive_settings(None, &[]).unwrap(),
        robot_description: d,
        ..PlaySettings::default()
    };
    assert!(play(art, ARTIFACT, &model, &settings).is_ok());
}
