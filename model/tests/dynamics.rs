//! Dynamics identities against independent computations.

mod common;

use common::{Rng, biped, max_abs_diff};
use exo_model::spatial::{Force, Vec3};
use exo_model::*;

fn random_state(model: &Model, rng: &mut Rng) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = model.nv();
    let mut q = rng.vec(n, 0.8);
    q[4] *= 0.5; // keep pitch away from ±π/2
    (q, rng.vec(n, 1.5), rng.vec(n, 2.0))
}

#[test]
fn rnea_inverts_forward_dynamics() {
    let model = biped();
    let mut data = Data::new(&model);
    let mut rng = Rng::new(1);
    for _ in 0..20 {
        let (q, v, _) = random_state(&model, &mut rng);
        let tau = rng.vec(model.nv(), 20.0);
        let a = forward_dynamics(&model, &mut data, &q, &v, &tau, &[]).unwrap().as_slice().to_vec();
        let back = rnea(&model, &mut data, &q, &v, &a, &[]).as_slice().to_vec();
        assert!(max_abs_diff(&back, &tau) < 1e-9, "RNEA(FD(τ)) − τ = {}", max_abs_diff(&back, &tau));
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_and_matches_rnea() {
    let model = biped();
    let mut data = Data::new(&model);
    let mut rng = Rng::new(2);
    let n = model.nv();
    for _ in 0..20 {
        let (q, v, a) = random_state(&model, &mut rng);
        let m = crba(&model, &mut data, &q).clone();
        assert!((&m - m.transpose()).amax() < 1e-12, "M not symmetric");
        let eig = m.clone().symmetric_eigen().eigenvalues;
        assert!(eig.min() > 0.0, "M not positive definite: λmin = {}", eig.min());
        // M a + h = RNEA(q, v, a), h = RNEA(q, v, 0).
        let h = nonlinear_effects(&model, &mut data, &q, &v).clone();
        let ma_h = &m * nalgebra::DVector::from_column_slice(&a) + &h;
        let tau = rnea(&model, &mut data, &q, &v, &a, &[]).clone();
        assert!((&ma_h - &tau).amax() < 1e-9);
        // Each column of M by RNEA with a unit acceleration, no velocity, no gravity.
        let mut zero_g = model.clone();
        zero_g.gravity = Vec3([0.0; 3]);
        let mut d2 = Data::new(&zero_g);
        for k in 0..n {
            let mut e = vec![0.0; n];
            e[k] = 1.0;
            let col = rnea(&zero_g, &mut d2, &q, &vec![0.0; n], &e, &[]).clone();
            assert!((col - m.column(k)).amax() < 1e-10);
        }
    }
}

#[test]
fn gravity_vector_is_gradient_of_potential_energy() {
    let model = biped();
    let mut data = Data::new(&model);
    let mut rng = Rng::new(3);
    let (q, _, _) = random_state(&model, &mut rng);
    let g = gravity(&model, &mut data, &q).clone();
    let h = 1e-6;
    for k in 0..model.nv() {
        let (vp, vm) = common::at_q_plus_minus(&model, &mut data, &q, k, h, |d| potential_energy(&model, d));
        assert!(((vp - vm) / (2.0 * h) - g[k]).abs() < 1e-6, "coordinate {k}");
    }
}

#[test]
fn external_wrenches_enter_as_jacobian_transpose() {
    let model = biped();
    let mut data = Data::new(&model);
    let mut rng = Rng::new(4);
    let (q, v, a) = random_state(&model, &mut rng);
    let frames = [model.frame_id("left_sole").unwrap(), model.frame_id("right_toe").unwrap()];
    let wrenches: Vec<ExternalWrench<f64>> = frames
        .iter()
        .map(|&frame| ExternalWrench {
            frame,
            wrench: Force {
                lin: Vec3([rng.uniform() * 50.0, rng.uniform() * 50.0, 400.0]),
                ang: Vec3([3.0, -2.0, 1.0]),
            },
        })
        .collect();
    let with = rnea(&model, &mut data, &q, &v, &a, &wrenches).clone();
    let mut expected = rnea(&model, &mut data, &q, &v, &a, &[]).clone();
    forward_kinematics(&model, &mut data, &q);
    for w in &wrenches {
        let j = frame_jacobian(&model, &mut data, w.frame, ReferenceFrame::LocalWorldAligned).clone();
        let f = nalgebra::DVector::from_column_slice(&[
            w.wrench.lin.0[0],
            w.wrench.lin.0[1],
            w.wrench.lin.0[2],
            w.wrench.ang.0[0],
            w.wrench.ang.0[1],
            w.wrench.ang.0[2],
        ]);
        expected -= j.transpose() * f;
    }
    assert!((with - expected).amax() < 1e-9);
}

/// Double pendulum about Y hanging along −z: closed-form Lagrangian terms.
#[test]
fn double_pendulum_matches_closed_form() {
    let (m1, m2, l1, lc1, lc2, i1, i2) = (2.0, 1.5, 0.7, 0.3, 0.4, 0.05, 0.03);
    let urdf = format!(
        r#"<robot name="pendulum"><link name="world"/>
        <joint name="j1" type="revolute"><parent link="world"/><child link="l1"/><axis xyz="0 1 0"/><limit lower="-9" upper="9" effort="1" velocity="1"/></joint>
        <link name="l1"><inertial><origin xyz="0 0 -{lc1}"/><mass value="{m1}"/><inertia ixx="0.04" ixy="0" ixz="0" iyy="{i1}" iyz="0" izz="0.04"/></inertial></link>
        <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 -{l1}"/><axis xyz="0 1 0"/><limit lower="-9" upper="9" effort="1" velocity="1"/></joint>
        <link name="l2"><inertial><origin xyz="0 0 -{lc2}"/><mass value="{m2}"/><inertia ixx="0.04" ixy="0" ixz="0" iyy="{i2}" iyz="0" izz="0.04"/></inertial></link>
        </robot>"#
    );
    let model = parse_urdf(&urdf, "pendulum.urdf", BaseKind::Fixed).unwrap();
    assert_eq!(model.nv(), 2);
    let mut data = Data::new(&model);
    let g = 9.81;
    let mut rng = Rng::new(5);
    for _ in 0..20 {
        let q = rng.vec(2, 3.0);
        let v = rng.vec(2, 3.0);
        let (c2, s2) = (q[1].cos(), q[1].sin());
        let m11 = i1 + i2 + m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2);
        let m12 = i2 + m2 * (lc2 * lc2 + l1 * lc2 * c2);
        let m22 = i2 + m2 * lc2 * lc2;
        let m = crba(&model, &mut data, &q).clone();
        assert!((m[(0, 0)] - m11).abs() < 1e-12 && (m[(0, 1)] - m12).abs() < 1e-12 && (m[(1, 1)] - m22).abs() < 1e-12);
        let hc = m2 * l1 * lc2 * s2;
        let g1 = m1 * g * lc1 * q[0].sin() + m2 * g * (l1 * q[0].sin() + lc2 * (q[0] + q[1]).sin());
        let g2 = m2 * g * lc2 * (q[0] + q[1]).sin();
        let h1 = -hc * (2.0 * v[0] * v[1] + v[1] * v[1]) + g1;
        let h2 = hc * v[0] * v[0] + g2;
        let h = nonlinear_effects(&model, &mut data, &q, &v);
        assert!((h[0] - h1).abs() < 1e-10 && (h[1] - h2).abs() < 1e-10, "h = {h:?}, closed form ({h1}, {h2})");
    }
}

fn state_derivative(
    model: &Model,
    data: &mut Data<f64>,
    x: &[f64],
    tau: &[f64],
    fext: &[ExternalWrench<f64>],
) -> Vec<f64> {
    let n = model.nv();
    let a = forward_dynamics(model, data, &x[..n], &x[n..], tau, fext).unwrap();
    let mut d = x[n..].to_vec();
    d.extend(a.iter());
    d
}

fn rk4(model: &Model, data: &mut Data<f64>, x: &mut [f64], tau: &[f64], dt: f64) {
    let k1 = state_derivative(model, data, x, tau, &[]);
    let step = |x: &[f64], k: &[f64], s: f64| x.iter().zip(k).map(|(a, b)| a + s * b).collect::<Vec<_>>();
    let k2 = state_derivative(model, data, &step(x, &k1, dt / 2.0), tau, &[]);
    let k3 = state_derivative(model, data, &step(x, &k2, dt / 2.0), tau, &[]);
    let k4 = state_derivative(model, data, &step(x, &k3, dt), tau, &[]);
    for i in 0..x.len() {
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

fn energy(model: &Model, data: &mut Data<f64>, x: &[f64]) -> (f64, f64) {
    let n = model.nv();
    forward_kinematics_velocity(model, data, &x[..n], &x[n..]);
    let t_bodies = kinetic_energy(model, data, &x[n..]);
    let pot = potential_energy(model, data);
    let m = crba(model, data, &x[..n]).clone();
    let v = nalgebra::DVector::from_column_slice(&x[n..]);
    let t_matrix = 0.5 * v.dot(&(&m * &v));
    assert!((t_bodies - t_matrix).abs() < 1e-9 * (1.0 + t_bodies), "½vᵀMv = {t_matrix} ≠ Σ½vᵢᵀIᵢvᵢ = {t_bodies}");
    (t_bodies + pot, t_bodies)
}

/// Passive free-floating flight: energy and the angular momentum about the
/// CoM are conserved; the linear momentum grows as m g t.
#[test]
fn free_flight_conserves_energy_and_angular_momentum() {
    let model = biped();
    let mut data = Data::new(&model);
    let mut rng = Rng::new(6);
    let n = model.nv();
    let (q, v, _) = random_state(&model, &mut rng);
    let mut x: Vec<f64> = q.into_iter().chain(v.iter().map(|x| 0.5 * x)).collect();
    let tau = vec![0.0; n];
    let (e0, t0) = energy(&model, &mut data, &x);
    forward_kinematics_velocity(&model, &mut data, &x[..n], &x[n..]);
    let (l0, p0) = centroidal_momentum(&model, &mut data);
    let dt = 2e-4;
    let steps = 1000;
    for _ in 0..steps {
        rk4(&model, &mut data, &mut x, &tau, dt);
    }
    let (e1, _) = energy(&model, &mut data, &x);
    assert!((e1 - e0).abs() < 1e-6 * t0.max(1.0), "energy drift {} J", e1 - e0);
    forward_kinematics_velocity(&model, &mut data, &x[..n], &x[n..]);
    let (l1, p1) = centroidal_momentum(&model, &mut data);
    assert!((l1 - l0).norm() < 1e-7, "angular momentum drift {:?}", (l1 - l0).0);
    let expected_p = p0 + Vec3::lift(&model.gravity).scale(model.mass * dt * steps as f64);
    assert!((p1 - expected_p).norm() < 1e-7, "linear momentum {:?} vs {:?}", p1.0, expected_p.0);
}

/// Newton–Euler equations (2.11) under contact wrenches, with the
/// momentum rates taken by finite differences along the motion.
#[test]
fn newton_euler_equations_hold_under_contact_wrenches() {
    let model = biped();
    let mut data = Data::new(&model);
    let mut rng = Rng::new(7);
    let n = model.nv();
    let (q, v, _) = random_state(&model, &mut rng);
    let mut tau = rng.vec(n, 10.0);
    tau[..6].iter_mut().for_each(|t| *t = 0.0);
    let sole = model.frame_id("left_sole").unwrap();
    let f = Force { lin: Vec3([20.0, -10.0, 500.0]), ang: Vec3([1.0, 2.0, -0.5]) };
    let fext = [ExternalWrench { frame: sole, wrench: f }];
    let x: Vec<f64> = q.iter().chain(&v).copied().collect();
    let xdot = state_derivative(&model, &mut data, &x, &tau, &fext);
    let h = 1e-5;
    let momentum = |data: &mut Data<f64>, s: f64| {
        let xs: Vec<f64> = x.iter().zip(&xdot).map(|(a, b)| a + s * b).collect();
        forward_kinematics_velocity(&model, data, &xs[..n], &xs[n..]);
        centroidal_momentum(&model, data)
    };
    let (lp, pp) = momentum(&mut data, h);
    let (lm, pm) = momentum(&mut data, -h);
    let l_dot = (lp - lm).scale(0.5 / h);
    let p_dot = (pp - pm).scale(0.5 / h);
    forward_kinematics(&model, &mut data, &q);
    let c = center_of_mass(&model, &mut data);
    let p = frame_placement(&model, &data, sole).trans;
    // m (c̈ + g) = Σ f  (here g is the gravity vector, pointing down).
    let expected_p_dot = f.lin + Vec3::lift(&model.gravity).scale(model.mass);
    assert!((p_dot - expected_p_dot).norm() < 1e-4, "Ṗ {:?} vs {:?}", p_dot.0, expected_p_dot.0);
    // L̇ = Σ (p_i − c) × f_i + moments.
    let expected_l_dot = (p - c).cross(&f.lin) + f.ang;
    assert!((l_dot - expected_l_dot).norm() < 1e-4, "L̇ {:?} vs {:?}", l_dot.0, expected_l_dot.0);
}
