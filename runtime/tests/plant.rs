//! The MuJoCo plant against independent computations: exo-model's CRBA and RNEA, free fall,
//! standing on the ground, the IMU at rest, the perturbations and the error paths.

use std::path::PathBuf;

use exo_model::{BaseKind, Data, Model, crba, gravity, load_urdf, nonlinear_effects};
use exo_run::plant::{FootSpec, Plant, PlantError, PlantPerturbations, PlantSettings, Push, SoleShape};

mod common;
use common::{on_right_edge, standing};

fn problems() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../problems/atalante")
}
fn model() -> Model {
    load_urdf(&problems().join("atalante_patient.urdf"), BaseKind::Floating).expect("reference model")
}
fn robot_model() -> Model {
    load_urdf(&problems().join("atalante_patient_robot.urdf"), BaseKind::Floating).expect("robot-only model")
}
/// `[feet.*]` of problems/flatfoot.toml.
fn settings() -> PlantSettings {
    PlantSettings::new(vec![
        FootSpec::new("left", "left_sole", 0.30, 0.15),
        FootSpec::new("right", "right_sole", 0.30, 0.15),
    ])
}
fn plant(p: PlantPerturbations) -> Plant {
    Plant::new(&model(), None, settings(), p).expect("plant")
}

/// A small deterministic generator for random configurations.
struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

fn random_state(model: &Model, rng: &mut Lcg) -> (Vec<f64>, Vec<f64>) {
    let mut q = vec![0.0; model.nq()];
    let mut v = vec![0.0; model.nv()];
    for j in &model.joints {
        let (lo, hi) = if j.is_base {
            match j.idx {
                0..=2 => (-1.0, 1.0),
                5 => (-3.0, 3.0),
                _ => (-0.8, 0.8),
            }
        } else {
            (j.limits.lower, j.limits.upper)
        };
        q[j.idx] = rng.uniform(lo, hi);
        v[j.idx] = rng.uniform(-1.5, 1.5);
    }
    q[2] += 5.0; // in the air, no contact
    (q, v)
}

/// `Aᵀ B A` for row-major `A` (r × c) and `B` (r × r).
fn congruence(a: &[f64], b: &[f64], r: usize, c: usize) -> Vec<f64> {
    let mut ba = vec![0.0; r * c];
    for i in 0..r {
        for j in 0..c {
            ba[i * c + j] = (0..r).map(|k| b[i * r + k] * a[k * c + j]).sum();
        }
    }
    let mut out = vec![0.0; c * c];
    for i in 0..c {
        for j in 0..c {
            out[i * c + j] = (0..r).map(|k| a[k * c + i] * ba[k * c + j]).sum();
        }
    }
    out
}
fn tr_mul(a: &[f64], x: &[f64], r: usize, c: usize) -> Vec<f64> {
    (0..c).map(|j| (0..r).map(|k| a[k * c + j] * x[k]).sum()).collect()
}

#[test]
fn generated_model_has_the_urdf_sizes_and_mass() {
    let model = model();
    let p = plant(PlantPerturbations::default());
    let (m, _) = p.raw_ptrs();
    // SAFETY: reading sizes and masses of the plant's live model.
    let (nq, nv, nu, masses) = unsafe {
        let m = &*m;
        (m.nq, m.nv, m.nu, std::slice::from_raw_parts(m.body_mass, m.nbody as usize).to_vec())
    };
    assert_eq!(nq as usize, model.nq() + 1, "free joint: 7 qpos for 6 exo coordinates");
    assert_eq!(nv as usize, model.nv());
    assert_eq!(nu as usize, 12);
    let total: f64 = masses.iter().sum();
    assert!((total - model.mass).abs() < 1e-9 * model.mass, "{total} vs {}", model.mass);
    assert!((p.total_mass() - model.mass).abs() < 1e-12);
    assert!(p.xml().contains("fullinertia"));
}

#[test]
fn mass_matrix_matches_crba_at_random_configurations() {
    let model = model();
    let mut data = Data::<f64>::new(&model);
    let mut p = plant(PlantPerturbations::default());
    let n = model.nv();
    let mut rng = Lcg(42);
    for _ in 0..10 {
        let (q, v) = random_state(&model, &mut rng);
        p.reset(&q, &v).unwrap();
        let t = p.coordinate_map().velocity_map(&q);
        // M_exo = Tᵀ M_mj T (equal kinetic energies, since qvel = T v).
        let m_exo = congruence(&t, &p.mujoco_mass_matrix(), n, n);
        let m_ref = crba(&model, &mut data, &q).clone();
        let scale = (0..n).map(|i| m_ref[(i, i)]).fold(0.0, f64::max);
        for i in 0..n {
            for j in 0..n {
                let (a, b) = (m_exo[i * n + j], m_ref[(i, j)]);
                assert!((a - b).abs() < 1e-9 * scale, "M[{i}][{j}] = {a} (MuJoCo) vs {b} (CRBA)");
            }
        }
        // The kinetic energies agree.
        let ke_mj: f64 = {
            let qvel = tr_mul_t(&t, &v, n);
            let mm = p.mujoco_mass_matrix();
            0.5 * (0..n).map(|i| qvel[i] * (0..n).map(|j| mm[i * n + j] * qvel[j]).sum::<f64>()).sum::<f64>()
        };
        let ke_exo = 0.5 * (0..n).map(|i| v[i] * (0..n).map(|j| m_ref[(i, j)] * v[j]).sum::<f64>()).sum::<f64>();
        assert!((ke_mj - ke_exo).abs() < 1e-9 * ke_exo.abs().max(1.0));
    }
}

/// `T v`.
fn tr_mul_t(t: &[f64], v: &[f64], n: usize) -> Vec<f64> {
    (0..n).map(|i| (0..n).map(|j| t[i * n + j] * v[j]).sum()).collect()
}

#[test]
fn bias_forces_match_rnea() {
    let model = model();
    let mut data = Data::<f64>::new(&model);
    let mut p = plant(PlantPerturbations::default());
    let n = model.nv();
    let mut rng = Lcg(7);
    for _ in 0..10 {
        let (q, v) = random_state(&model, &mut rng);
        // Gravity (v = 0): g_exo = Tᵀ g_mj, exactly.
        p.reset(&q, &vec![0.0; n]).unwrap();
        let t = p.coordinate_map().velocity_map(&q);
        let g_exo = tr_mul(&t, &p.mujoco_bias(), n, n);
        let g_ref = gravity(&model, &mut data, &q).clone();
        for i in 0..n {
            assert!((g_exo[i] - g_ref[i]).abs() < 1e-8, "g[{i}]: {} vs {}", g_exo[i], g_ref[i]);
        }
        // C + g: b_exo = Tᵀ (b_mj + M_mj Ṫ v), Ṫ by central differences of T along v.
        p.reset(&q, &v).unwrap();
        let h = 1e-6;
        let shifted = |s: f64| -> Vec<f64> {
            let qs: Vec<f64> = q.iter().zip(&v).map(|(a, b)| a + s * b).collect();
            p.coordinate_map().velocity_map(&qs)
        };
        let (tp, tm) = (shifted(h), shifted(-h));
        let tdot: Vec<f64> = tp.iter().zip(&tm).map(|(a, b)| (a - b) / (2.0 * h)).collect();
        let tdv = tr_mul_t(&tdot, &v, n);
        let mm = p.mujoco_mass_matrix();
        let b: Vec<f64> = p
            .mujoco_bias()
            .iter()
            .enumerate()
            .map(|(i, bi)| bi + (0..n).map(|j| mm[i * n + j] * tdv[j]).sum::<f64>())
            .collect();
        let b_exo = tr_mul(&t, &b, n, n);
        let b_ref = nonlinear_effects(&model, &mut data, &q, &v).clone();
        for i in 0..n {
            assert!(
                (b_exo[i] - b_ref[i]).abs() < 1e-6 * (1.0 + b_ref[i].abs()),
                "b[{i}]: {} vs {}",
                b_exo[i],
                b_ref[i]
            );
        }
    }
}

#[test]
fn free_fall_accelerates_at_g_and_the_imu_feels_nothing() {
    let model = model();
    let mut p = plant(PlantPerturbations::default());
    let mut q = model.neutral();
    q[2] = 5.0;
    q[3] = 0.2;
    q[4] = -0.1;
    p.reset(&q, &vec![0.0; model.nv()]).unwrap();
    let zero = vec![0.0; p.n_actuated()];
    for _ in 0..20 {
        p.step(&zero).unwrap();
    }
    let t = p.time();
    assert!((t - 0.02).abs() < 1e-12);
    let v = p.v();
    assert!((v[2] + 9.81 * t).abs() < 1e-9, "vz = {} after {t} s", v[2]);
    for (i, vi) in v.iter().enumerate().filter(|&(i, _)| i != 2) {
        assert!(vi.abs() < 1e-9, "v[{i}] = {vi}");
    }
    assert!(p.ground_contacts().is_empty());
    let s = p.sensors();
    for a in s.imu_acceleration {
        assert!(a.abs() < 1e-6, "proper acceleration in free fall: {:?}", s.imu_acceleration);
    }
    let rpy = s.imu_rpy();
    assert!((rpy[0] - 0.2).abs() < 1e-9 && (rpy[1] + 0.1).abs() < 1e-9);
    assert!(s.foot_forces.iter().flatten().all(|f| *f == 0.0));
}

/// High-gain joint PD on the encoder readings, holding `q_ref`.
fn pd(p: &Plant, model: &Model, q_ref: &[f64]) -> Vec<f64> {
    let s = p.sensors();
    model
        .actuated()
        .enumerate()
        .map(|(k, j)| 4000.0 * (q_ref[j.idx] - s.encoder_position[k]) - 300.0 * s.encoder_velocity[k])
        .collect()
}

#[test]
fn standing_feet_sensors_weigh_the_robot_and_the_imu_reads_plus_g() {
    let model = model();
    let mut p = plant(PlantPerturbations::default());
    let q0 = standing(&model, 0.002);
    p.reset(&q0, &vec![0.0; model.nv()]).unwrap();
    for _ in 0..2000 {
        let tau = pd(&p, &model, &q0);
        p.step(&tau).unwrap();
    }
    let weight = model.mass * 9.81;
    let s = p.sensors();
    let total: f64 = s.foot_forces.iter().flatten().sum();
    assert!((total - weight).abs() < 0.01 * weight, "sensors {total} N vs weight {weight} N");
    for (k, f) in s.foot_forces.iter().enumerate() {
        let side: f64 = f.iter().sum();
        assert!((side - weight / 2.0).abs() < 0.1 * weight, "foot {k}: {f:?}");
    }
    // The sensors account for the whole ground-truth normal force.
    let truth: f64 = p.foot_contact_forces().iter().map(|f| f[2]).sum();
    assert!((truth - total).abs() < 1e-3 * weight, "{truth} vs {total}");
    assert!(!p.non_foot_ground_contact());
    // IMU at rest: proper acceleration +g up, i.e. Rᵀ (0, 0, g) in the IMU frame, no rotation.
    let a = s.imu_acceleration;
    let r = exo_run::plant::convert::quat_to_mat(s.imu_orientation);
    let up = [r.0[2][0] * 9.81, r.0[2][1] * 9.81, r.0[2][2] * 9.81];
    for k in 0..3 {
        assert!((a[k] - up[k]).abs() < 0.02, "accelerometer {a:?} vs gravity in the IMU frame {up:?}");
    }
    assert!(a[2] > 9.7, "{a:?}");
    assert!(s.imu_angular_velocity.iter().all(|w| w.abs() < 0.01), "{:?}", s.imu_angular_velocity);
    // Still standing where it was put.
    let q = p.q();
    assert!((q[2] - q0[2]).abs() < 0.01 && q[3].abs() < 0.01 && q[4].abs() < 0.05, "{:?}", &q[..6]);
    assert!(p.com()[2] > 0.7);
    let enc_err =
        model.actuated().enumerate().map(|(k, j)| (s.encoder_position[k] - q0[j.idx]).abs()).fold(0.0, f64::max);
    assert!(enc_err < 0.03, "PD sag under gravity: {enc_err} rad");
}

#[test]
fn a_pitched_box_sole_touches_the_ground_at_its_edge_corners() {
    // The box sole can roll on its heel and toe edges (thesis §2.2.3): with the right foot
    // pitched about an edge that touches the ground (0.2 mm deep), MuJoCo's contacts of that
    // sole are the edge's two corners (sole frame x = ∓length/2, y = ±width/2), and the force
    // sensors put the whole normal force on the sensor pair of that edge.
    use exo_model::spatial::Vec3;
    use exo_model::{forward_kinematics, frame_placement};
    let model = model();
    let mut p = plant(PlantPerturbations::default());
    let q_stand = standing(&model, -0.0002);
    let sole = model.frame_id("right_sole").unwrap();
    let mut data = Data::<f64>::new(&model);
    for (edge_x, pitch_sign) in [(-0.15, 1.0), (0.15, -1.0)] {
        let point = [edge_x, 0.0, 0.0];
        forward_kinematics(&model, &mut data, &q_stand);
        let anchor = frame_placement(&model, &data, sole).act_point(&Vec3(point)).0;
        for pitch in [0.05, 0.2, 0.4] {
            let q = on_right_edge(&model, &q_stand, point, anchor, pitch_sign * pitch, [q_stand[0], q_stand[2], 0.0]);
            p.reset(&q, &vec![0.0; model.nv()]).unwrap();
            forward_kinematics(&model, &mut data, &q);
            let inv = frame_placement(&model, &data, sole).inverse();
            let what = format!("edge x = {edge_x}, pitch {pitch}");
            let local: Vec<[f64; 3]> = p
                .ground_contacts()
                .iter()
                .filter(|c| c.foot == Some(1))
                .map(|c| inv.act_point(&Vec3(c.position)).0)
                .collect();
            assert_eq!(local.len(), 2, "{what}: {local:?}");
            for c in &local {
                assert!((c[0] - edge_x).abs() < 1e-4 && (c[1].abs() - 0.075).abs() < 1e-9, "{what}: {c:?}");
            }
            assert!((local[0][1] + local[1][1]).abs() < 1e-9, "{what}: both corners {local:?}");
            let f = p.sensors().foot_forces[1];
            let total: f64 = f.iter().sum();
            // Sensors front-left, front-right, back-left, back-right.
            let far = if edge_x < 0.0 { f[0] + f[1] } else { f[2] + f[3] };
            assert!(total > 1.0 && far.abs() < 1e-3 * total, "{what}: sensors {f:?}");
        }
    }
}

#[test]
fn corner_spheres_also_carry_the_weight() {
    let model = model();
    let mut st = settings();
    st.sole = SoleShape::CornerSpheres { radius: 0.01 };
    st.timestep = 1e-3;
    st.substeps = 1;
    let mut p = Plant::new(&model, None, st, PlantPerturbations::default()).unwrap();
    let q0 = standing(&model, 0.002);
    p.reset(&q0, &vec![0.0; model.nv()]).unwrap();
    for _ in 0..1000 {
        let tau = pd(&p, &model, &q0);
        p.step(&tau).unwrap();
    }
    let total: f64 = p.sensors().foot_forces.iter().flatten().sum();
    let weight = model.mass * 9.81;
    assert!((total - weight).abs() < 0.01 * weight, "{total} vs {weight}");
}

#[test]
fn falling_on_the_knees_is_a_non_foot_contact() {
    let model = model();
    let mut p = plant(PlantPerturbations::default());
    let q0 = standing(&model, 0.002);
    p.reset(&q0, &vec![0.0; model.nv()]).unwrap();
    let zero = vec![0.0; p.n_actuated()];
    let mut fell = false;
    for _ in 0..3000 {
        p.step(&zero).unwrap();
        if p.non_foot_ground_contact() {
            fell = true;
            break;
        }
    }
    assert!(fell, "zero torques: the robot collapses");
}

#[test]
fn a_push_changes_the_momentum_by_its_impulse() {
    let model = model();
    let push = Push { force: [80.0, -40.0, 0.0], body: "back".into(), start: 0.01, duration: 0.05 };
    let mut p = plant(PlantPerturbations { push: vec![push], ..Default::default() });
    let mut q = model.neutral();
    q[2] = 5.0;
    p.reset(&q, &vec![0.0; model.nv()]).unwrap();
    let zero = vec![0.0; p.n_actuated()];
    let c0 = p.com();
    let mut last = c0;
    let mut vcom = [0.0; 3];
    for k in 0..100 {
        p.step(&zero).unwrap();
        let c = p.com();
        if k == 9 {
            // Before the push: no horizontal motion.
            assert!((c[0] - c0[0]).abs() < 1e-12 && (c[1] - c0[1]).abs() < 1e-12);
        }
        vcom = [0, 1, 2].map(|i| (c[i] - last[i]) / 1e-3);
        last = c;
    }
    let m = model.mass;
    assert!((m * vcom[0] - 80.0 * 0.05).abs() < 0.01 * 4.0, "px = {}", m * vcom[0]);
    assert!((m * vcom[1] + 40.0 * 0.05).abs() < 0.01 * 2.0, "py = {}", m * vcom[1]);
    assert!(p.q()[0] > 0.0 && p.q()[1] < 0.0, "the base moved: {:?}", &p.q()[..3]);
}

/// Six ticks of 20 N m on the left knee of the robot in flight (the knee at 0.5 rad), under
/// `pert`: what `read` takes of the plant after each tick.
fn knee_kick<T>(pert: PlantPerturbations, read: impl Fn(&Plant, usize) -> T) -> Vec<T> {
    let model = model();
    let knee = model.actuated().position(|j| j.name == "left_knee").unwrap();
    let mut p = plant(pert);
    let mut q = model.neutral();
    q[2] = 5.0;
    q[model.joints[model.joint_id("left_knee").unwrap()].idx] = 0.5;
    p.reset(&q, &vec![0.0; model.nv()]).unwrap();
    let mut tau = vec![0.0; p.n_actuated()];
    tau[knee] = 20.0;
    (0..6)
        .map(|_| {
            p.step(&tau).unwrap();
            read(&p, knee)
        })
        .collect()
}

#[test]
fn actuation_delay_postpones_the_torques() {
    let run = |delay: usize| {
        let mut pert = PlantPerturbations::default();
        pert.actuation.delay_ticks = delay;
        knee_kick(pert, |p, knee| p.v()[6 + knee])
    };
    let (now, late) = (run(0), run(3));
    assert!(now[0] > 1e-3);
    assert!(late[..3].iter().all(|v| v.abs() < 1e-9), "{late:?}");
    for k in 3..6 {
        assert!((late[k] - now[k - 3]).abs() < 1e-12, "{late:?} vs {now:?}");
    }
}

#[test]
fn sensing_delay_returns_the_readings_of_earlier_ticks() {
    let run = |delay: usize| {
        let mut pert = PlantPerturbations::default();
        pert.sensing.delay_ticks = delay;
        knee_kick(pert, |p, knee| (p.sensors().time, p.sensors().encoder_velocity[knee], p.v()[6 + knee]))
    };
    let (now, late) = (run(0), run(2));
    // The physics is not delayed …
    for k in 0..6 {
        assert_eq!(late[k].2, now[k].2);
    }
    // … the readings are: the first two are those of the reset (time 0, at rest), then the
    // undelayed ones, two ticks late.
    for r in &late[..2] {
        assert_eq!((r.0, r.1), (0.0, 0.0), "{late:?}");
    }
    for k in 2..6 {
        assert_eq!((late[k].0, late[k].1), (now[k - 2].0, now[k - 2].1), "{late:?} vs {now:?}");
    }
    assert!(now[0].1 > 1e-3);
}

#[test]
fn sensor_noise_is_seeded_and_deterministic() {
    let model = model();
    let mut pert = PlantPerturbations::default();
    pert.noise.seed = 11;
    pert.noise.encoder = 1e-3;
    pert.noise.gyro = 0.01;
    pert.noise.accelerometer = 0.1;
    pert.noise.orientation = 0.01;
    pert.noise.force = 1.0;
    let run = |pert: PlantPerturbations| {
        let mut p = plant(pert);
        let q0 = standing(&model, 0.002);
        p.reset(&q0, &vec![0.0; model.nv()]).unwrap();
        for _ in 0..50 {
            let tau = pd(&p, &model, &q0);
            p.step(&tau).unwrap();
        }
        p.sensors().clone()
    };
    let (a, b, clean) = (run(pert.clone()), run(pert.clone()), run(PlantPerturbations::default()));
    assert_eq!(a, b);
    assert_ne!(a, clean);
    let err = a.encoder_position.iter().zip(&clean.encoder_position).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(err > 0.0 && err < 0.05, "{err}");
    let n = a.imu_orientation.iter().map(|x| x * x).sum::<f64>();
    assert!((n - 1.0).abs() < 1e-12);
}

#[test]
fn patient_scaling_uses_the_robot_only_model() {
    let (model, robot) = (model(), robot_model());
    let mut pert = PlantPerturbations::default();
    pert.patient.mass_scale = 1.2;
    let p = Plant::new(&model, Some(&robot), settings(), pert.clone()).unwrap();
    let expected = robot.mass + 1.2 * (model.mass - robot.mass);
    assert!((p.total_mass() - expected).abs() < 1e-9, "{} vs {expected}", p.total_mass());
    let whole = Plant::new(&model, None, settings(), pert).unwrap();
    assert!((whole.total_mass() - 1.2 * model.mass).abs() < 1e-9);
}

#[test]
fn malformed_settings_and_inputs_are_errors() {
    let model = model();
    let none = PlantPerturbations::default;
    let err = |s: PlantSettings| Plant::new(&model, None, s, none()).err().expect("an error").to_string();

    let mut s = settings();
    s.timestep = 2e-3;
    assert!(err(s).contains("timestep"));
    let mut s = settings();
    s.feet[0].frame = "nowhere".into();
    assert!(err(s).contains("nowhere"));
    let mut s = settings();
    s.feet[1].width = -0.1;
    assert!(err(s).contains("width"));
    let mut s = settings();
    s.imu_frame = "no_imu".into();
    assert!(err(s).contains("no_imu"));
    let mut s = settings();
    s.feet[0].sensor_frames =
        Some(["left_sole_front_left", "left_sole", "left_sole_back_left", "left_sole_back_right"].map(String::from));
    assert!(err(s).contains("rectangle"));
    let mut s = settings();
    s.substeps = 0;
    assert!(err(s).contains("substeps"));

    let push = Push { force: [1.0, 0.0, 0.0], body: "no_body".into(), start: 0.0, duration: 1.0 };
    let e = Plant::new(&model, None, settings(), PlantPerturbations { push: vec![push], ..Default::default() });
    assert!(matches!(e, Err(PlantError::Perturbation(ref m)) if m.contains("no_body")));

    let mut p = plant(none());
    assert!(matches!(p.step(&[0.0; 3]), Err(PlantError::Input(_))));
    assert!(matches!(p.step(&[f64::NAN; 12]), Err(PlantError::Input(_))));
    assert!(matches!(p.reset(&[0.0; 3], &[0.0; 3]), Err(PlantError::Input(_))));
    let mut q = model.neutral();
    q[0] = f64::INFINITY;
    assert!(matches!(p.reset(&q, &vec![0.0; model.nv()]), Err(PlantError::Input(_))));

    let e = PlantPerturbations::from_toml_str("[noise]\nforce = \"loud\"\n", "cli").unwrap_err();
    assert!(e.to_string().contains("cli"), "{e}");
}

/// `Plant::step` reuses the position and velocity stages of the tick's closing `mj_forward` in
/// its first substep. Against MuJoCo's own sequence (`substeps × mj_step`, then `mj_forward`),
/// driven by the same torques from a standing start with a knee swaying under contact, and
/// across a reset to another state: the states agree to rounding (the free joint's quaternion
/// is normalized once less per tick), and so do the contact counts. Over a few hundred ticks
/// only: this stiff loop amplifies any rounding difference about tenfold per 100 ms (1e-20 at
/// 10 ms, 6e-13 at 1 s, 5e-8 at 3 s), as it would a change of compiler or of summation order; a
/// stale stage would differ by far more at once.
#[test]
fn a_tick_equals_mujocos_own_steps_to_rounding() {
    use exo_mujoco_sys as mj;
    let model = model();
    let (mut fast, mut reference) = (plant(PlantPerturbations::default()), plant(PlantPerturbations::default()));
    let q0 = standing(&model, 0.002);
    let v0 = vec![0.0; model.nv()];
    fast.reset(&q0, &v0).unwrap();
    reference.reset(&q0, &v0).unwrap();
    let knee = model.actuated().find(|j| j.name.contains("knee")).expect("a knee").idx;
    let substeps = settings().substeps;
    let mut worst: f64 = 0.0;
    for t in 0..600 {
        if t == 300 {
            // A reset to another state: the stages of the old one must not be reused.
            let mut q1 = q0.clone();
            q1[knee] += 0.1;
            let v1: Vec<f64> = (0..model.nv()).map(|i| if i == knee { 0.5 } else { 0.0 }).collect();
            fast.reset(&q1, &v1).unwrap();
            reference.reset(&q1, &v1).unwrap();
        }
        let mut q_ref = q0.clone();
        q_ref[knee] += 0.2 * (std::f64::consts::TAU * t as f64 / 1000.0).sin();
        let tau = pd(&fast, &model, &q_ref);
        fast.step(&tau).unwrap();
        let (m, d) = reference.raw_ptrs();
        // SAFETY: the reference plant's live model and data; ctrl has nu entries.
        let (qpos_ref, ncon_ref) = unsafe {
            std::ptr::copy_nonoverlapping(tau.as_ptr(), (*d).ctrl, tau.len());
            for _ in 0..substeps {
                mj::mj_step(m, d);
            }
            mj::mj_forward(m, d);
            (std::slice::from_raw_parts((*d).qpos, (*m).nq as usize).to_vec(), (*d).ncon)
        };
        // SAFETY: as above, the fast plant's data.
        let ncon = unsafe { (*fast.raw_ptrs().1).ncon };
        assert_eq!(ncon, ncon_ref, "tick {t}: contacts");
        for (a, b) in fast.mujoco_qpos().iter().zip(&qpos_ref) {
            worst = worst.max((a - b).abs());
        }
    }
    assert!(worst < 1e-12, "largest qpos difference {worst:e}");
}
