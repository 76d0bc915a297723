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
use common::{allocations, model, on_right_edge, plant_settings, standing};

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
        // The sole origin, then the heel and the toe edge centres, every 25 ticks.
        let point = [[0.0; 3], [-0.15, 0.0, 0.0], [0.15, 0.0, 0.0]][(k / 25) % 3];
        let before = allocations();
        let e = est.update_at(plant.sensors(), support, point).unwrap();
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
    let e = est.update_at(&good, 0, [f64::NAN, 0.0, 0.0]).unwrap_err();
    assert!(matches!(e, EstimatorError::SupportPoint(_)) && e.to_string().contains("support contact point"), "{e}");
    assert_eq!(est.estimate(), &first, "the previous estimate is kept");
    // Bad settings.
    let mut st = EstimatorSettings::from_plant(&plant_settings());
    st.imu_frame = "no_imu".into();
    let m = model();
    assert!(Estimator::new(&m, st).err().unwrap().to_string().contains("no_imu"));
    let mut st = EstimatorSettings::from_plant(&plant_settings());
    st.contact_threshold = f64::NAN;
    assert!(Estimator::new(&m, st).err().unwrap().to_string().contains("contact_threshold"));
}

/// The largest estimator errors (base position, orientation, linear velocity) against the
/// plant's ground truth over a motion standing on the right foot's `kind` edge: 0.1 s flat on
/// the sole (support at the sole origin), then 0.5 s rolling on the edge to 0.3 rad (toe up on
/// the heel, heel up on the toe) while the base sways in the sagittal plane. Each tick the plant
/// is set to the exact state (q, v by central differences of q(t); the edge point still to
/// ~1e-9 m/s) and the estimator reads its sensors (IMU from MuJoCo, encoders). With
/// `on_edge = false` the support point stays at the sole origin (the flat-foot assumption).
/// Also returns the largest change of the estimate at the switch from the sole origin to the
/// edge point.
fn rolling_on_an_edge(kind: exo_model::artifact::ContactKind, on_edge: bool) -> ([f64; 3], f64) {
    let (model, mut plant, mut est, q_stand) = setup(0.0);
    let ps = plant_settings();
    let point = kind.point(ps.feet[1].length);
    let sign = if point[0] < 0.0 { 1.0 } else { -1.0 }; // toe up on the heel, heel up on the toe
    let mut data = Data::<f64>::new(&model);
    forward_kinematics(&model, &mut data, &q_stand);
    let sole = frame_placement(&model, &data, model.frame_id("right_sole").unwrap());
    let anchor = sole.act_point(&exo_model::spatial::Vec3(point)).0;
    let s = |t: f64| ((t - 0.1) / 0.5).clamp(0.0, 1.0);
    let pitch = |t: f64| sign * 0.3 * (0.5 - 0.5 * (std::f64::consts::PI * s(t)).cos());
    let base = |t: f64| {
        let w = std::f64::consts::TAU * s(t);
        [q_stand[0] + 0.03 * w.sin(), q_stand[2] - 0.01 * (1.0 - w.cos()), 0.08 * w.sin()]
    };
    let mut guess = q_stand.clone();
    let config = |t: f64, guess: &mut Vec<f64>| {
        let q = on_right_edge(&model, guess, point, anchor, pitch(t), base(t));
        guess.clone_from(&q);
        q
    };
    let (mut err, mut jump) = ([0.0_f64; 3], 0.0_f64);
    let mut prev: Option<(Vec<f64>, Vec<f64>)> = None;
    let h = 1e-5;
    for k in 0..600 {
        // Mid-tick instants: the central differences never straddle the start or the end of
        // the motion (where the profiles' second derivatives jump).
        let t = (k as f64 + 0.5) * 1e-3;
        let (qm, qp) = (config(t - h, &mut guess), config(t + h, &mut guess));
        let q = config(t, &mut guess);
        let v: Vec<f64> = qm.iter().zip(&qp).map(|(a, b)| (b - a) / (2.0 * h)).collect();
        plant.reset(&q, &v).unwrap();
        let rolling = k >= 100;
        let p = if rolling && on_edge { point } else { [0.0; 3] };
        let e = est.update_at(plant.sensors(), 1, p).unwrap();
        assert_eq!((e.support, e.support_point), (1, p));
        let d = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
        if k == 100 {
            // The change of the estimate over the switch tick minus the true change.
            let (pe, pq) = prev.as_ref().unwrap();
            jump = (0..6).map(|i| ((e.q[i] - pe[i]) - (q[i] - pq[i])).abs()).fold(0.0, f64::max);
        }
        prev = Some((e.q[..6].to_vec(), q[..6].to_vec()));
        err[0] = err[0].max(d(&e.q[..3], &q[..3]));
        err[1] = err[1].max(e.q[3..6].iter().zip(&q[3..6]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max));
        err[2] = err[2].max(d(&e.v[..3], &v[..3]));
    }
    (err, jump)
}

#[test]
fn a_foot_rolling_on_its_edge_is_supported_at_the_edge_centre() {
    use exo_model::artifact::ContactKind;
    for kind in [ContactKind::HeelEdge, ContactKind::ToeEdge] {
        let (edge, jump) = rolling_on_an_edge(kind, true);
        let (flat, _) = rolling_on_an_edge(kind, false);
        eprintln!(
            "{kind:?}: edge point: position, orientation, velocity {edge:?}, jump {jump:e}; sole origin: {flat:?}"
        );
        // Exact kinematics: the estimate is the true state (measured 4e-14 m, 5e-10 m/s: the
        // central differences).
        assert!(edge[0] < 1e-9 && edge[1] < 1e-9 && edge[2] < 1e-8, "{kind:?}: {edge:?}");
        assert!(jump < 1e-9, "{kind:?}: the estimate jumps by {jump} when the support point moves to the edge");
        // The sole origin of a rolling foot is not still: assuming it is errs by centimetres.
        assert!(flat[0] > 0.02 && flat[2] > 0.1, "{kind:?}: {flat:?}");
    }
}

/// The start of generated/footrolling.bin (thesis §2.2.3: STARTD, STARTS landing on the heel,
/// CD with the trailing foot on its toe and the leading one on its heel, CS, …) for `ticks` ms,
/// tracked by a high-gain joint PD with the reference torques; the support foot is the
/// reference's first contact once it carries more load than the previous support (as in the
/// flat-foot run), its contact point the edge centre of the reference's contact kind. Judged
/// while the support contact point is on the ground and still (ground truth). Returns the
/// errors over all judged ticks and over the judged ticks on an edge, and their counts. With
/// `edges = false` the estimator is told the sole origin instead (the flat-foot assumption),
/// judged on the same ticks.
fn footrolling_run(ticks: usize, edges: bool) -> (Errors, Errors, usize, usize) {
    let (art, mut model) = common::footrolling();
    let pb = Playback::new(art.clone(), 10.0, "footrolling.bin").unwrap();
    let ps = plant_settings();
    let feet = exo_run::play::feet_of(&art, "footrolling.bin", &mut model).unwrap();
    assert_eq!(feet.iter().map(|f| &f.frame).collect::<Vec<_>>(), ps.feet.iter().map(|f| &f.frame).collect::<Vec<_>>());
    let mut plant = Plant::new(&model, None, ps.clone(), PlantPerturbations::default()).unwrap();
    let mut r = pb.reference();
    pb.sample_into(0.0, &mut r);
    plant.reset(&r.q, &r.v).unwrap();
    let mut est = Estimator::new(&model, EstimatorSettings::from_plant(&ps)).unwrap();
    let mut data = Data::<f64>::new(&model);
    let soles: Vec<_> = ps.feet.iter().map(|f| model.frame_id(&f.frame).unwrap()).collect();
    let mut support = r.contacts[0];
    let mut point = r.contact_kinds[0].point(feet[support].length);
    forward_kinematics(&model, &mut data, &r.q);
    let sole0 = frame_placement(&model, &data, soles[support]);
    let position = [sole0.trans.0[0], sole0.trans.0[1], 0.0];
    est.set_anchor(support, Footprint { position, yaw: sole0.rot.to_rpy()[2] }).unwrap();
    let (mut all, mut edge) = (Errors::default(), Errors::default());
    let (mut n_all, mut n_edge) = (0, 0);
    let mut prev_com = plant.com();
    for k in 0..ticks {
        let t = (k + 1) as f64 * 1e-3;
        let tau = pd(&plant, &model, &r.q, Some(&r.v), Some(&r.tau));
        plant.step(&tau).unwrap();
        pb.sample_into(t, &mut r);
        let f = &est.estimate().feet;
        if !r.contacts.contains(&support) {
            if f[r.contacts[0]].normal_force > f[support].normal_force {
                support = r.contacts[0];
            }
        } else if !f[support].loaded
            && let Some(&c) = r.contacts.iter().find(|&&c| f[c].loaded)
        {
            // The support lifted off before the reference says (the trailing toe leaving early
            // in CD under this open-loop PD): the loaded contact takes over.
            support = c;
        }
        if let Some(i) = r.contacts.iter().position(|&c| c == support) {
            point = r.contact_kinds[i].point(feet[support].length);
        }
        let e = est.update_at(plant.sensors(), support, if edges { point } else { [0.0; 3] }).unwrap();
        assert!(!plant.non_foot_ground_contact(), "fell at t = {t}");
        // Judge while the support contact point is on the ground and still (ground truth).
        forward_kinematics_velocity(&model, &mut data, plant.q(), plant.v());
        let sole = frame_placement(&model, &data, soles[support]);
        let sv = frame_velocity(&model, &data, soles[support], ReferenceFrame::LocalWorldAligned);
        let rp = sole.rot.mul_vec(&exo_model::spatial::Vec3(point));
        let p = sole.trans.0[2] + rp.0[2];
        let speed = sv.lin.0.iter().zip(sv.ang.cross(&rp).0).map(|(a, b)| (a + b).powi(2)).sum::<f64>().sqrt();
        if p.abs() < 2e-3 && speed < 0.02 && k >= 50 {
            all.add(e, &plant, prev_com);
            n_all += 1;
            if point != [0.0; 3] {
                edge.add(e, &plant, prev_com);
                n_edge += 1;
            }
        }
        prev_com = plant.com();
    }
    (all, edge, n_all, n_edge)
}

#[test]
fn footrolling_gait_start_through_its_first_double_support_on_edges() {
    // The first 1.8 s: STARTD, STARTS, CD (1.21–1.44 s: the support on the trailing toe, then on
    // the leading heel once the toe has lifted off under this open-loop PD), the first half of
    // CS. Measured: 222 ticks judged on an edge; position 3.0 mm, orientation 0.0051 rad, base
    // velocity 0.033 m/s, rates 0.0034 rad/s, CoP 6.9 mm, CoM 3.0 mm, DCM 10 mm.
    let (all, edge, n_all, n_edge) = footrolling_run(1800, true);
    eprintln!("footrolling: {n_all} ticks judged ({n_edge} on an edge):\n  all {all:?}\n  edge {edge:?}");
    assert!(n_edge > 150, "{n_edge} ticks judged on an edge");
    assert!(edge.position < 8e-3 && edge.orientation < 0.012, "{edge:?}");
    assert!(edge.linear_velocity < 0.05 && edge.angular_rates < 0.01, "{edge:?}");
    assert!(edge.com < 8e-3 && edge.dcm < 0.02 && edge.cop < 0.01, "{edge:?}");
    assert!(all.position < 8e-3 && all.orientation < 0.012 && all.cop < 0.01, "{all:?}");
    // The sole origin of a rolling foot is not still: assuming it is, the base velocity errs by
    // 0.2 m/s on the same ticks (measured 0.195 m/s, position 6.3 mm).
    let (_, flat, _, _) = footrolling_run(1800, false);
    eprintln!("  edge ticks, sole origin assumed still: {flat:?}");
    assert!(flat.linear_velocity > 3.0 * edge.linear_velocity && flat.position > edge.position, "{flat:?} vs {edge:?}");
}
