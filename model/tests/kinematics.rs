//! Kinematics and derivatives against finite differences.

mod common;

use common::{Rng, biped, max_abs_diff};
use exo_model::spatial::{Force, Mat3, Vec3};
use exo_model::*;
use num_dual::{Dual64, HyperDual64};

fn random_q(model: &Model, rng: &mut Rng) -> Vec<f64> {
    let mut q = rng.vec(model.nq(), 0.8);
    q[4] *= 0.5;
    q
}

/// Rotation vector of a rotation close to identity (log map).
fn log_so3(r: &Mat3<f64>) -> Vec3<f64> {
    let m = &r.0;
    let c = ((m[0][0] + m[1][1] + m[2][2] - 1.0) / 2.0).clamp(-1.0, 1.0);
    let th = c.acos();
    let k = if th < 1e-12 { 0.5 } else { th / (2.0 * th.sin()) };
    Vec3([(m[2][1] - m[1][2]) * k, (m[0][2] - m[2][0]) * k, (m[1][0] - m[0][1]) * k])
}

#[test]
fn frame_jacobians_match_finite_differences() {
    let model = biped();
    let mut data = Data::new(&model);
    let mut rng = Rng::new(10);
    let h = 1e-6;
    for trial in 0..5 {
        let q = random_q(&model, &mut rng);
        for frame in 0..model.frames.len() {
            forward_kinematics(&model, &mut data, &q);
            let x0 = frame_placement(&model, &data, frame);
            let j = frame_jacobian(&model, &mut data, frame, ReferenceFrame::LocalWorldAligned).clone();
            let jl = frame_jacobian(&model, &mut data, frame, ReferenceFrame::Local).clone();
            for k in 0..model.nv() {
                let (xp, xm) =
                    common::at_q_plus_minus(&model, &mut data, &q, k, h, |d| frame_placement(&model, d, frame));
                let dp = (xp.trans - xm.trans).scale(0.5 / h);
                let dw = log_so3(&xp.rot.mul_mat(&xm.rot.transpose())).scale(0.5 / h);
                for r in 0..3 {
                    assert!((j[(r, k)] - dp.0[r]).abs() < 1e-6, "trial {trial} frame {frame} col {k} lin");
                    assert!((j[(r + 3, k)] - dw.0[r]).abs() < 1e-6, "trial {trial} frame {frame} col {k} ang");
                }
                // Local = rotated local-world-aligned.
                let lin = x0.rot.tr_mul_vec(&Vec3([j[(0, k)], j[(1, k)], j[(2, k)]]));
                let ang = x0.rot.tr_mul_vec(&Vec3([j[(3, k)], j[(4, k)], j[(5, k)]]));
                for r in 0..3 {
                    assert!((jl[(r, k)] - lin.0[r]).abs() < 1e-12 && (jl[(r + 3, k)] - ang.0[r]).abs() < 1e-12);
                }
            }
        }
    }
}

#[test]
fn frame_velocity_is_jacobian_times_v_and_drift_matches_finite_differences() {
    let model = biped();
    let mut data = Data::new(&model);
    let mut rng = Rng::new(11);
    let n = model.nv();
    let h = 1e-6;
    for _ in 0..5 {
        let q = random_q(&model, &mut rng);
        let v = rng.vec(n, 1.5);
        let vv = nalgebra::DVector::from_column_slice(&v);
        for frame in 0..model.frames.len() {
            forward_kinematics_acceleration(&model, &mut data, &q, &v, &vec![0.0; n]);
            let vel = frame_velocity(&model, &data, frame, ReferenceFrame::LocalWorldAligned);
            let drift = frame_jacobian_drift(&model, &data, frame, ReferenceFrame::LocalWorldAligned);
            let jv = frame_jacobian(&model, &mut data, frame, ReferenceFrame::LocalWorldAligned) * &vv;
            for r in 0..3 {
                assert!((jv[r] - vel.lin.0[r]).abs() < 1e-10 && (jv[r + 3] - vel.ang.0[r]).abs() < 1e-10);
            }
            // J̇ v = d/dt (J(q(t)) v) along q(t) = q + t v.
            let jv_at = |data: &mut Data<f64>, s: f64| {
                let qs: Vec<f64> = q.iter().zip(&v).map(|(a, b)| a + s * b).collect();
                forward_kinematics(&model, data, &qs);
                frame_jacobian(&model, data, frame, ReferenceFrame::LocalWorldAligned) * &vv
            };
            let fd = (jv_at(&mut data, h) - jv_at(&mut data, -h)) / (2.0 * h);
            for r in 0..3 {
                assert!(
                    (fd[r] - drift.lin.0[r]).abs() < 1e-5,
                    "frame {frame} drift lin {r}: {} vs {}",
                    fd[r],
                    drift.lin.0[r]
                );
                assert!((fd[r + 3] - drift.ang.0[r]).abs() < 1e-5, "frame {frame} drift ang {r}");
            }
        }
    }
}

#[test]
fn com_jacobian_and_velocity_match_finite_differences() {
    let model = biped();
    let mut data = Data::new(&model);
    let mut rng = Rng::new(12);
    let n = model.nv();
    let h = 1e-6;
    let q = random_q(&model, &mut rng);
    let v = rng.vec(n, 1.0);
    forward_kinematics_velocity(&model, &mut data, &q, &v);
    let vcom = center_of_mass_velocity(&model, &mut data);
    let c0 = center_of_mass(&model, &mut data);
    let j = com_jacobian(&model, &mut data).clone();
    assert!((data.com - c0).norm() < 1e-14);
    let jv = &j * nalgebra::DVector::from_column_slice(&v);
    for r in 0..3 {
        assert!((jv[r] - vcom.0[r]).abs() < 1e-10);
    }
    for k in 0..n {
        let (cp, cm) = common::at_q_plus_minus(&model, &mut data, &q, k, h, |d| center_of_mass(&model, d));
        let d = (cp - cm).scale(0.5 / h);
        for r in 0..3 {
            assert!((j[(r, k)] - d.0[r]).abs() < 1e-7, "col {k}");
        }
    }
}

/// The CoM computed from the merged bodies equals the one computed link by
/// link from the URDF (fixed joints merged correctly).
#[test]
fn merged_fixed_links_keep_mass_and_com() {
    let model = biped();
    let robot = urdf_rs::read_from_string(&common::biped_urdf()).unwrap();
    let mut data = Data::new(&model);
    let q = random_q(&model, &mut Rng::new(13));
    forward_kinematics(&model, &mut data, &q);
    let mut m = 0.0;
    let mut h = Vec3([0.0; 3]);
    for link in &robot.links {
        let mass = link.inertial.mass.value;
        let f = model.frame_id(&link.name).unwrap();
        let x = frame_placement(&model, &data, f);
        let c = Vec3(link.inertial.origin.xyz.0);
        h += x.act_point(&c).scale(mass);
        m += mass;
    }
    assert!((m - model.mass).abs() < 1e-12);
    assert!((h.scale(1.0 / m) - center_of_mass(&model, &mut data)).norm() < 1e-12);
}

#[test]
fn rnea_derivatives_match_finite_differences() {
    let model = biped();
    let n = model.nv();
    let mut data = Data::new(&model);
    let mut rng = Rng::new(14);
    let q = random_q(&model, &mut rng);
    let v = rng.vec(n, 1.5);
    let a = rng.vec(n, 2.0);
    let fext = [ExternalWrench {
        frame: model.frame_id("right_sole").unwrap(),
        wrench: Force { lin: Vec3([30.0, 5.0, 300.0]), ang: Vec3([2.0, -4.0, 1.0]) },
    }];
    let mut d = RneaDerivatives::new(&model, 2);
    d.compute(&model, &q, &v, &a, &fext);
    let h = 1e-6;
    let mut max_err: f64 = 0.0;
    for k in 0..n {
        for (which, mat) in [(0, &d.dtau_dq), (1, &d.dtau_dv), (2, &d.dtau_da)] {
            let mut xs = [q.clone(), v.clone(), a.clone()];
            xs[which][k] += h;
            let tp = rnea(&model, &mut data, &xs[0], &xs[1], &xs[2], &fext).clone();
            xs[which][k] -= 2.0 * h;
            let tm = rnea(&model, &mut data, &xs[0], &xs[1], &xs[2], &fext).clone();
            let fd = (tp - tm) / (2.0 * h);
            max_err = max_err.max((fd - mat.column(k)).amax());
        }
    }
    assert!(max_err < 1e-5, "largest derivative error {max_err}");
}

/// Second derivatives: hyper-dual numbers through RNEA against finite
/// differences of the first derivatives.
#[test]
fn second_derivatives_flow_through_rnea() {
    let model = biped();
    let n = model.nv();
    let mut rng = Rng::new(15);
    let q = random_q(&model, &mut rng);
    let v = rng.vec(n, 1.5);
    let a = rng.vec(n, 2.0);
    let mut hd = Data::<HyperDual64>::new(&model);
    let mut dd = Data::<Dual64>::new(&model);
    let (i, j) = (4, 9); // base pitch and a leg joint
    let lift = |x: &[f64]| x.iter().map(|&x| HyperDual64::from(x)).collect::<Vec<_>>();
    let mut qh = lift(&q);
    qh[i].eps1 = 1.0;
    qh[j].eps2 = 1.0;
    let tau = rnea(&model, &mut hd, &qh, &lift(&v), &lift(&a), &[]).clone();
    let h = 1e-5;
    let first = |dd: &mut Data<Dual64>, s: f64| {
        let mut qd: Vec<Dual64> = q.iter().map(|&x| Dual64::from(x)).collect();
        qd[j].re += s;
        qd[i].eps = 1.0;
        let vd: Vec<Dual64> = v.iter().map(|&x| Dual64::from(x)).collect();
        let ad: Vec<Dual64> = a.iter().map(|&x| Dual64::from(x)).collect();
        rnea(&model, dd, &qd, &vd, &ad, &[]).iter().map(|t| t.eps).collect::<Vec<_>>()
    };
    let p = first(&mut dd, h);
    let m = first(&mut dd, -h);
    let fd: Vec<f64> = p.iter().zip(&m).map(|(a, b)| (a - b) / (2.0 * h)).collect();
    let exact: Vec<f64> = tau.iter().map(|t| t.eps1eps2).collect();
    assert!(max_abs_diff(&fd, &exact) < 1e-5, "{}", max_abs_diff(&fd, &exact));
    assert!(exact.iter().any(|x| x.abs() > 1e-3), "a non-trivial second derivative");
}

#[test]
fn mirroring_a_configuration_mirrors_com_and_feet() {
    let model = biped();
    let sym = SymmetryMap::derive(&model, "left", "right").unwrap();
    let mut data = Data::new(&model);
    let mut rng = Rng::new(16);
    let mirror = |p: Vec3<f64>| Vec3([p.0[0], -p.0[1], p.0[2]]);
    let mm = Mat3([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]);
    let pairs = [("left_sole", "right_sole"), ("left_toe", "right_toe")];
    for _ in 0..10 {
        let q = random_q(&model, &mut rng);
        let qm = sym.mirror(&q);
        assert!(max_abs_diff(&sym.mirror(&qm), &q) < 1e-15, "mirror is an involution");
        forward_kinematics(&model, &mut data, &q);
        let c = center_of_mass(&model, &mut data);
        let feet: Vec<_> = pairs
            .iter()
            .map(|(l, r)| {
                (
                    frame_placement(&model, &data, model.frame_id(l).unwrap()),
                    frame_placement(&model, &data, model.frame_id(r).unwrap()),
                )
            })
            .collect();
        forward_kinematics(&model, &mut data, &qm);
        let cm = center_of_mass(&model, &mut data);
        assert!((cm - mirror(c)).norm() < 1e-12, "CoM {:?} vs mirrored {:?}", cm.0, mirror(c).0);
        for ((l, r), (xl, xr)) in pairs.iter().zip(&feet) {
            let yl = frame_placement(&model, &data, model.frame_id(l).unwrap());
            let yr = frame_placement(&model, &data, model.frame_id(r).unwrap());
            assert!((yl.trans - mirror(xr.trans)).norm() < 1e-12, "{l} position");
            assert!((yr.trans - mirror(xl.trans)).norm() < 1e-12, "{r} position");
            // Orientation: R' = M R M.
            let expected = mm.mul_mat(&xr.rot).mul_mat(&mm);
            let d = yl
                .rot
                .0
                .iter()
                .flatten()
                .zip(expected.0.iter().flatten())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(d < 1e-12, "{l} orientation");
        }
    }
}

#[test]
fn an_added_frame_moves_with_its_body_at_its_offset() {
    let mut model = biped();
    let on = model.frames.len() - 1;
    let mut offset = spatial::Transform::identity();
    offset.trans = Vec3([0.15, -0.02, 0.01]);
    offset.rot = Mat3::from_rpy(0.1, -0.2, 0.3);
    let added = model.add_frame("tip", on, offset).unwrap();
    assert_eq!(model.frame_id("tip"), Some(added));
    assert!(model.add_frame("tip", on, offset).is_none(), "a second frame of the same name");
    assert!(model.add_frame("other", model.frames.len() + 3, offset).is_none(), "no such frame");
    let mut data = Data::new(&model);
    let mut rng = Rng::new(77);
    for _ in 0..5 {
        let q = random_q(&model, &mut rng);
        let v = rng.vec(model.nv(), 1.0);
        forward_kinematics_velocity(&model, &mut data, &q, &v);
        // Placement: the parent frame's composed with the offset.
        let (xp, xa) = (frame_placement(&model, &data, on), frame_placement(&model, &data, added));
        let expect = xp.compose(&offset);
        assert!(max_abs_diff(&expect.trans.0, &xa.trans.0) < 1e-12);
        for r in 0..3 {
            assert!(max_abs_diff(&expect.rot.0[r], &xa.rot.0[r]) < 1e-12);
        }
        // Velocity of a point of the same rigid body: v_a = v_p + ω × (p_a − p_p).
        let vp = frame_velocity(&model, &data, on, ReferenceFrame::LocalWorldAligned);
        let va = frame_velocity(&model, &data, added, ReferenceFrame::LocalWorldAligned);
        let lever = xa.trans - xp.trans;
        let expect_v = vp.lin + vp.ang.cross(&lever);
        assert!(max_abs_diff(&expect_v.0, &va.lin.0) < 1e-12 && max_abs_diff(&vp.ang.0, &va.ang.0) < 1e-12);
    }
}

/// A description 10 µm asymmetric at one knee: refused with the default tolerance, naming the
/// joint and the mismatch, accepted with a tolerance that covers it, with the same map as the
/// symmetric model; a negative or NaN tolerance is refused.
#[test]
fn the_symmetry_tolerance_accepts_a_small_asymmetry_and_reports_the_largest() {
    let urdf = common::biped_urdf();
    let at = urdf.find(r#"<joint name="right_knee""#).expect("right knee");
    let end = at + urdf[at..].find("</joint>").expect("end of joint");
    let joint = urdf[at..end].replacen(r#"xyz="0.02 "#, r#"xyz="0.02001 "#, 1);
    assert_ne!(joint, urdf[at..end], "the knee origin was moved");
    let shifted = format!("{}{}{}", &urdf[..at], joint, &urdf[end..]);
    let model = parse_urdf(&shifted, "asymmetric.urdf", BaseKind::Floating).unwrap();
    let e = SymmetryMap::derive(&model, "left", "right").unwrap_err().to_string();
    assert!(e.contains("knee") && e.contains("1.000e-5 m apart") && e.contains("tolerance"), "{e}");
    let sym = SymmetryMap::derive_within(&model, "left", "right", 1e-4).expect("within 0.1 mm");
    assert_eq!(sym, SymmetryMap::derive(&biped(), "left", "right").unwrap());
    for bad in [-1.0, f64::NAN] {
        assert!(SymmetryMap::derive_within(&model, "left", "right", bad).is_err());
    }
}

/// ψ of [`FrameWeights`] at a frame, or `w_c · c`, in any scalar: the
/// independent side of the closed-form Hessians (hyper-dual numbers through
/// the ordinary forward kinematics).
fn psi<S: Scalar>(model: &Model, data: &mut Data<S>, frame: Option<FrameId>, w: &FrameWeights, wc: &Vec3<f64>) -> S {
    let lift = |v: &Vec3<f64>| Vec3::<S>::lift(v);
    match frame {
        Some(f) => {
            let x = frame_placement(model, data, f);
            let vel = frame_velocity(model, data, f, ReferenceFrame::LocalWorldAligned);
            let mut s = lift(&w.position).dot(&x.trans)
                + lift(&w.linear_velocity).dot(&vel.lin)
                + lift(&w.angular_velocity).dot(&vel.ang);
            for r in 0..3 {
                for c in 0..3 {
                    s += x.rot.0[r][c] * S::c(w.rotation.0[r][c]);
                }
            }
            s
        }
        None => lift(wc).dot(&center_of_mass(model, data)),
    }
}

/// The reference patient + exoskeleton model: general joint axes (the Henke ankle), 18 DoF.
fn reference_model() -> Model {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../problems/atalante/atalante_patient.urdf");
    load_urdf(std::path::Path::new(path), BaseKind::Floating).expect("reference model loads")
}

fn random_weights(rng: &mut Rng) -> FrameWeights {
    let mut r = || Vec3(<[f64; 3]>::try_from(rng.vec(3, 1.0)).unwrap());
    FrameWeights { position: r(), rotation: Mat3([r().0, r().0, r().0]), linear_velocity: r(), angular_velocity: r() }
}

#[test]
fn closed_form_kinematic_hessians_match_hyper_dual_passes() {
    closed_form_kinematic_hessians(&biped(), 31);
    closed_form_kinematic_hessians(&reference_model(), 32);
}

fn closed_form_kinematic_hessians(model: &Model, seed: u64) {
    let model = model.clone();
    let nv = model.nv();
    let n2 = 2 * nv;
    let mut rng = Rng::new(seed);
    let mut data = Data::new(&model);
    let mut hd = Data::<HyperDual64>::new(&model);
    let mut ws = KinematicsHessian::new(&model);
    let mut worst = 0.0f64;
    for _ in 0..3 {
        let q = random_q(&model, &mut rng);
        let v = rng.vec(nv, 1.5);
        let w = random_weights(&mut rng);
        let wc = random_weights(&mut rng).position;
        forward_kinematics_velocity(&model, &mut data, &q, &v);
        let targets: Vec<Option<FrameId>> = (0..model.frames.len()).map(Some).chain([None]).collect();
        for &target in &targets {
            let mut h = vec![0.0; n2 * n2];
            match target {
                Some(f) => ws.add_frame(&model, &data, &v, f, &w, &mut h),
                None => ws.add_com(&model, &data, &wc, &mut h),
            }
            for a in 0..n2 {
                for b in 0..=a {
                    let mut qh: Vec<HyperDual64> = q.iter().map(|&x| HyperDual64::from(x)).collect();
                    let mut vh: Vec<HyperDual64> = v.iter().map(|&x| HyperDual64::from(x)).collect();
                    let mut seed = |k: usize, first: bool| {
                        let d = if k < nv { &mut qh[k] } else { &mut vh[k - nv] };
                        if first { d.eps1 = 1.0 } else { d.eps2 = 1.0 }
                    };
                    seed(a, true);
                    seed(b, false);
                    forward_kinematics_velocity(&model, &mut hd, &qh, &vh);
                    let exact = psi(&model, &mut hd, target, &w, &wc).eps1eps2;
                    let scale = 1.0 + exact.abs();
                    let (e1, e2) = ((h[a * n2 + b] - exact).abs() / scale, (h[b * n2 + a] - exact).abs() / scale);
                    assert!(
                        e1 < 1e-10 && e2 < 1e-10,
                        "{target:?}, entry ({a}, {b}): closed form {} / {}, hyper-dual {exact}",
                        h[a * n2 + b],
                        h[b * n2 + a]
                    );
                    worst = worst.max(e1).max(e2);
                }
            }
        }
    }
    assert!(worst < 1e-10, "worst relative error {worst:e}");
}

#[test]
fn closed_form_frame_gradients_match_dual_passes() {
    closed_form_frame_gradients(&biped(), 37);
    closed_form_frame_gradients(&reference_model(), 38);
}

fn closed_form_frame_gradients(model: &Model, seed: u64) {
    let model = model.clone();
    let nv = model.nv();
    let mut rng = Rng::new(seed);
    let mut data = Data::new(&model);
    let mut dd = Data::<Dual64>::new(&model);
    let mut ws = KinematicsHessian::new(&model);
    let zero = Vec3::zeros();
    for _ in 0..3 {
        let q = random_q(&model, &mut rng);
        let v = rng.vec(nv, 1.5);
        let w = random_weights(&mut rng);
        forward_kinematics_velocity(&model, &mut data, &q, &v);
        for frame in 0..model.frames.len() {
            let mut g = vec![0.0; 2 * nv];
            ws.add_frame_gradient(&model, &data, &v, frame, &w, &mut g);
            for k in 0..2 * nv {
                let mut qd: Vec<Dual64> = q.iter().map(|&x| Dual64::from(x)).collect();
                let mut vd: Vec<Dual64> = v.iter().map(|&x| Dual64::from(x)).collect();
                if k < nv {
                    qd[k].eps = 1.0
                } else {
                    vd[k - nv].eps = 1.0
                }
                forward_kinematics_velocity(&model, &mut dd, &qd, &vd);
                let exact = psi(&model, &mut dd, Some(frame), &w, &zero).eps;
                assert!(
                    (g[k] - exact).abs() < 1e-10 * (1.0 + exact.abs()),
                    "frame {frame}, coordinate {k}: closed form {}, dual {exact}",
                    g[k]
                );
            }
        }
    }
}
