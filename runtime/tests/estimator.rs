//! The state estimator against the simulator's ground truth (independent: MuJoCo's state,
//! contact points and forces): standing still, a support switch, the first second of the
//! flat-foot gait on one foot, no allocation per update, non-finite inputs.

use std::path::PathBuf;

use exo_model::artifact::Artifact;
use exo_model::{
    BaseKind, Data, Model, ReferenceFrame, forward_kinematics, forward_kinematics_velocity, frame_placement,
    frame_velocity, parse_urdf,
};
use exo_run::estimator::{Estimate, Estimator, EstimatorError, EstimatorSettings, Footprint, YawSource};
use exo_run::plant::{Plant, PlantPerturbations};
use exo_run::playback::Playback;

mod common;
use common::{allocations, model, plant_settings, standing};

/// Joint PD on the encoder readings towards `q_ref` (plus a feedforward torque).
fn pd(p: &Plant, model: &Model, q_ref: &[f64], v_ref: Option<&[f64]>, ff: Option<&[f64]>) -> Vec<f64> {
    let s = p.sensors();
    model
        .actuated()
        .enumerate()
        .map(|(k, j)| {
            let vr = v_ref.map_or(0.0, |v| v[j.idx]);
            4000.0 * (q_ref[j.idx] - s.encoder_position[k])
                + 300.0 * (vr - s.encoder_velocity[k])
                + ff.map_or(0.0, |t| t[k])
        })
        .collect()
}

/// Ground truth CoP (2.9) of the sole contacts, world x-y: per foot and total.
fn true_cop(p: &Plant, n_feet: usize) -> (Vec<Option<[f64; 2]>>, Option<[f64; 2]>) {
    let mut per = vec![(0.0, [0.0; 2]); n_feet];
    for c in p.ground_contacts() {
        if let Some(k) = c.foot {
            per[k].0 += c.force[2];
            per[k].1[0] += c.force[2] * c.position[0];
            per[k].1[1] += c.force[2] * c.position[1];
        }
    }
    let (f, m) = per.iter().fold((0.0, [0.0; 2]), |(f, m), (fk, mk)| (f + fk, [m[0] + mk[0], m[1] + mk[1]]));
    let cop = |f: f64, m: [f64; 2]| (f > 20.0).then(|| [m[0] / f, m[1] / f]);
    (per.iter().map(|(f, m)| cop(*f, *m)).collect(), cop(f, m))
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The largest errors of a run.
#[derive(Default, Debug)]
struct Errors {
    position: f64,
    orientation: f64,
    linear_velocity: f64,
    angular_rates: f64,
    cop: f64,
    foot_cop: f64,
    com: f64,
    dcm: f64,
}

impl Errors {
    /// Folds in the errors of `e` against the plant's ground truth at the same tick.
    fn add(&mut self, e: &Estimate, p: &Plant, prev_com: [f64; 3]) {
        let (q, v) = (p.q(), p.v());
        let d = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
        self.position = self.position.max(d(&e.q[..3], &q[..3]));
        self.orientation =
            self.orientation.max(e.q[3..6].iter().zip(&q[3..6]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max));
        self.linear_velocity = self.linear_velocity.max(d(&e.v[..3], &v[..3]));
        self.angular_rates = self.angular_rates.max(d(&e.v[3..6], &v[3..6]));
        let c = p.com();
        self.com = self.com.max(d(&e.com, &c));
        // Ground-truth DCM (2.8) from MuJoCo's CoM and its backward difference over the tick.
        let cd = [0, 1, 2].map(|i| (c[i] - prev_com[i]) / 1e-3);
        let w = (9.81 / c[2]).sqrt();
        let xi = [c[0] + cd[0] / w, c[1] + cd[1] / w];
        self.dcm = self.dcm.max(dist2(e.dcm, xi));
        let (feet, total) = true_cop(p, e.feet.len());
        if let (Some(a), Some(b)) = (e.cop, total) {
            self.cop = self.cop.max(dist2([a[0], a[1]], b));
        }
        for (m, t) in e.feet.iter().zip(feet) {
            if let (Some(a), Some(b)) = (m.cop, t) {
                self.foot_cop = self.foot_cop.max(dist2([a[0], a[1]], b));
            }
        }
    }
}

fn setup(gap: f64) -> (Model, Plant, Estimator, Vec<f64>) {
    let model = model();
    let ps = plant_settings();
    let mut plant = Plant::new(&model, None, ps.clone(), PlantPerturbations::default()).unwrap();
    let q0 = standing(&model, gap);
    plant.reset(&q0, &vec![0.0; model.nv()]).unwrap();
    let est = Estimator::new(&model, EstimatorSettings::from_plant(&ps)).unwrap();
    (model, plant, est, q0)
}

#[test]
fn standing_still_matches_the_ground_truth() {
    let (model, mut plant, mut est, q0) = setup(0.0005);
    let mut err = Errors::default();
    let mut prev_com = plant.com();
    for k in 0..1500 {
        let tau = pd(&plant, &model, &q0, None, None);
        plant.step(&tau).unwrap();
        let e = est.update(plant.sensors(), 0).unwrap();
        if k >= 100 {
            err.add(e, &plant, prev_com);
        }
        prev_com = plant.com();
    }
    eprintln!("standing: {err:?}");
    let e = est.estimate();
    assert!(e.feet.iter().all(|f| f.loaded) && e.cop.is_some());
    let weight = model.mass * 9.81;
    assert!((e.normal_force - weight).abs() < 0.01 * weight);
    assert!(err.position < 5e-3 && err.orientation < 0.01, "{err:?}");
    assert!(err.cop < 5e-3 && err.foot_cop < 5e-3, "{err:?}");
    assert!(err.linear_velocity < 0.01 && err.angular_rates < 0.01, "{err:?}");
    assert!(err.com < 5e-3 && err.dcm < 5e-3, "{err:?}");
}

#[test]
fn the_estimate_is_continuous_across_support_switches() {
    let (model, mut plant, mut est, q0) = setup(0.0005);
    let mut err = Errors::default();
    let mut prev_com = plant.com();
    let mut prev: Option<(Vec<f64>, Vec<f64>)> = None;
    let mut max_jump: f64 = 0.0;
    for k in 0..1500 {
        let tau = pd(&plant, &model, &q0, None, None);
        plant.step(&tau).unwrap();
        // Left, right, left, … every 300 ms.
        let support = (k / 300) % 2;
        let e = est.update(plant.sensors(), support).unwrap();
        assert_eq!(e.support, support);
        if k >= 100 {
            err.add(e, &plant, prev_com);
        }
        if let Some((pe, pt)) = &prev {
            // Change of the estimate minus change of the truth over the tick.
            let jump = (0..6).map(|i| ((e.q[i] - pe[i]) - (plant.q()[i] - pt[i])).abs()).fold(0.0, f64::max);
            if k.is_multiple_of(300) {
                max_jump = max_jump.max(jump);
            }
        }
        prev = Some((e.q.clone(), plant.q().to_vec()));
        prev_com = plant.com();
    }
    eprintln!("switches: jump {max_jump:e}, {err:?}");
    assert!(max_jump < 5e-4, "jump at a support switch: {max_jump} m/rad");
    assert!(err.position < 5e-3 && err.orientation < 0.01, "{err:?}");
    assert!(err.cop < 5e-3, "{err:?}");
}

/// The first 2.6 s of generated/flatfoot.bin (0.5 s double support, single supports, 3 support
/// switches) tracked by a high-gain joint PD with the reference torques, the support foot from
/// the reference's contacts (switched once the new foot carries more than the old one); judged
/// while the support foot is flat and still (ground truth). Returns the errors and the largest
/// |base x-y error + true slip of the support sole from its anchor|.
fn flatfoot_run(yaw: YawSource) -> (Errors, f64) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../generated/flatfoot.bin");
    let art = Artifact::read(&path).expect("generated/flatfoot.bin");
    let model = parse_urdf(&art.model_urdf, "flatfoot.bin", BaseKind::Floating).unwrap();
    let pb = Playback::new(art.clone(), 10.0, "flatfoot.bin").unwrap();
    let ps = plant_settings();
    let foot_of: Vec<usize> =
        art.contact_frames.iter().map(|f| ps.feet.iter().position(|s| s.frame == *f).expect("a foot frame")).collect();
    let mut plant = Plant::new(&model, None, ps.clone(), PlantPerturbations::default()).unwrap();
    let mut r = pb.reference();
    pb.sample_into(0.0, &mut r);
    plant.reset(&r.q, &r.v).unwrap();
    let mut st = EstimatorSettings::from_plant(&ps);
    st.yaw = yaw;
    let mut est = Estimator::new(&model, st).unwrap();
    let mut data = Data::<f64>::new(&model);
    let soles: Vec<_> = ps.feet.iter().map(|f| model.frame_id(&f.frame).unwrap()).collect();
    let mut support = foot_of[r.contacts[0]];
    // The known initial footprint: where the reference puts the support sole, on the ground.
    forward_kinematics(&model, &mut data, &r.q);
    let sole0 = frame_placement(&model, &data, soles[support]);
    let position = [sole0.trans.0[0], sole0.trans.0[1], 0.0];
    est.set_anchor(support, Footprint { position, yaw: sole0.rot.to_rpy()[2] }).unwrap();
    let mut err = Errors::default();
    let mut prev_com = plant.com();
    let (mut judged, mut single, mut switches, mut slip_mismatch) = (0, 0, 0, 0.0_f64);
    for k in 0..2600 {
        let t = (k + 1) as f64 * 1e-3;
        let tau = pd(&plant, &model, &r.q, Some(&r.v), Some(&r.tau));
        plant.step(&tau).unwrap();
        pb.sample_into(t, &mut r);
        let contacts: Vec<usize> = r.contacts.iter().map(|&c| foot_of[c]).collect();
        if !contacts.contains(&support) {
            let f = &est.estimate().feet;
            if f[contacts[0]].normal_force > f[support].normal_force {
                support = contacts[0];
                switches += 1;
            }
        }
        let e = est.update(plant.sensors(), support).unwrap();
        assert!(!plant.non_foot_ground_contact(), "fell at t = {t}");
        // Judge while the support sole is flat, on the ground and still (ground truth).
        forward_kinematics_velocity(&model, &mut data, plant.q(), plant.v());
        let sole = frame_placement(&model, &data, soles[support]);
        let sv = frame_velocity(&model, &data, soles[support], ReferenceFrame::LocalWorldAligned);
        let [roll, pitch, _] = sole.rot.to_rpy();
        let flat = roll.abs() < 0.01 && pitch.abs() < 0.01 && sole.trans.0[2].abs() < 2e-3;
        let still = sv.lin.norm() < 0.02 && sv.ang.norm() < 0.1;
        if flat && still && k >= 50 {
            judged += 1;
            if contacts.len() == 1 {
                single += 1;
            }
            err.add(e, &plant, prev_com);
            for i in 0..2 {
                let slip = sole.trans.0[i] - e.anchor.position[i];
                slip_mismatch = slip_mismatch.max((e.q[i] - plant.q()[i] + slip).abs());
            }
        }
        prev_com = plant.com();
    }
    eprintln!("flatfoot {yaw:?}: {judged} ticks judged ({single} single support, {switches} switches): {err:?}");
    eprintln!("  |x-y error + support sole slip| <= {slip_mismatch:e} m");
    assert!(single > 1500 && switches == 3, "{single} ticks of single support, {switches} switches");
    (err, slip_mismatch)
}

#[test]
fn flatfoot_gait_start_on_one_foot() {
    // Default settings (yaw anchored by the support foot). Measured: position 5.9 mm,
    // orientation 0.0079 rad, base velocity 0.036 m/s, rpy rates 0.0065 rad/s, CoP 7.0 mm,
    // DCM 11.4 mm — all of it the support foot's slip in the simulator (below).
    let (err, _) = flatfoot_run(YawSource::SupportFoot);
    assert!(err.position < 8e-3 && err.orientation < 0.012, "{err:?}");
    assert!(err.linear_velocity < 0.05 && err.angular_rates < 0.01, "{err:?}");
    assert!(err.cop < 0.01 && err.foot_cop < 0.011 && err.com < 8e-3 && err.dcm < 0.016, "{err:?}");
    // With the IMU's (exact) yaw, the x-y error is the support sole's true slip away from its
    // anchor, to within a fraction of a millimetre: the kinematics are exact, the assumption
    // "support foot still" is what the simulator violates.
    let (err, mismatch) = flatfoot_run(YawSource::Imu);
    assert!(err.orientation < 1e-9 && err.position < 7e-3, "{err:?}");
    assert!(mismatch < 1e-6, "x-y error not explained by the foot slip: {mismatch} m");
}

#[test]
fn update_does_not_allocate() {
    let (model, mut plant, mut est, q0) = setup(0.0005);
    let mut total = 0;
    for k in 0..200 {
        let tau = pd(&plant, &model, &q0, None, None);
        plant.step(&tau).unwrap();
        let support = (k / 50) % 2;
        let before = allocations();
        let e = est.update(plant.sensors(), support).unwrap();
        std::hint::black_box(e);
        total += allocations() - before;
    }
    assert_eq!(total, 0, "allocations in 200 updates");
}

/// Makes one sensor value non-finite.
type Corrupt = Box<dyn Fn(&mut exo_run::plant::SensorReadings)>;

#[test]
fn non_finite_inputs_are_errors_naming_the_signal() {
    let (_, plant, mut est, _) = setup(0.0005);
    let good = plant.sensors().clone();
    let first = est.update(&good, 0).unwrap().clone();
    let cases: Vec<(&str, Corrupt)> = vec![
        ("time", Box::new(|s| s.time = f64::NAN)),
        ("encoder_position", Box::new(|s| s.encoder_position[3] = f64::NAN)),
        ("encoder_velocity", Box::new(|s| s.encoder_velocity[11] = f64::INFINITY)),
        ("imu_orientation", Box::new(|s| s.imu_orientation[0] = f64::NAN)),
        ("imu_angular_velocity", Box::new(|s| s.imu_angular_velocity[2] = f64::NEG_INFINITY)),
        ("imu_acceleration", Box::new(|s| s.imu_acceleration[1] = f64::NAN)),
        ("foot_forces", Box::new(|s| s.foot_forces[1][2] = f64::NAN)),
    ];
    for (name, corrupt) in &cases {
        let mut s = good.clone();
        corrupt(&mut s);
        let e = est.update(&s, 0).expect_err(name);
        assert!(matches!(e, EstimatorError::NonFinite { signal, .. } if signal == *name), "{e:?}");
        assert!(e.to_string().contains(name), "{e}");
        assert_eq!(est.estimate(), &first, "the previous estimate is kept");
    }
    let mut s = good.clone();
    s.encoder_position.pop();
    assert!(est.update(&s, 0).unwrap_err().to_string().contains("encoder_position"));
    let mut s = good.clone();
    s.imu_orientation = [0.0; 4];
    assert!(matches!(est.update(&s, 0), Err(EstimatorError::BadQuaternion(_))));
    assert!(matches!(est.update(&good, 2), Err(EstimatorError::Support { support: 2, n_feet: 2 })));
    // Bad settings.
    let mut st = EstimatorSettings::from_plant(&plant_settings());
    st.imu_frame = "no_imu".into();
    let m = model();
    assert!(Estimator::new(&m, st).err().unwrap().to_string().contains("no_imu"));
    let mut st = EstimatorSettings::from_plant(&plant_settings());
    st.contact_threshold = f64::NAN;
    assert!(Estimator::new(&m, st).err().unwrap().to_string().contains("contact_threshold"));
}
