//! Simulated patients (thesis §3.3.1, (3.42), Fig. 3.15): the phase profile against numerical
//! integration and differentiation, the feasibility rule of Fig. 4.7, the file format.

use exo_run::simulated_patient::{SimulatedPatient, VelocityProfile, erf};

fn profile(eta_bar: f64, t_eta: f64, delta_tau: f64, smoothing: f64) -> VelocityProfile {
    VelocityProfile { eta_bar, t_eta, delta_tau, smoothing, steps: None }
}

#[test]
fn erf_matches_the_integral_of_the_gaussian() {
    for &x in &[-2.5, -1.0, -0.3, 0.0, 0.2, 0.7, 1.5, 3.0] {
        // Simpson on 2/√π e^{−u²} over [0, x].
        let n = 2000;
        let h = x / n as f64;
        let f = |u: f64| 2.0 / std::f64::consts::PI.sqrt() * (-u * u).exp();
        let mut s = f(0.0) + f(x);
        for i in 1..n {
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(i as f64 * h);
        }
        let r = s * h / 3.0;
        assert!((erf(x) - r).abs() < 2e-7, "erf({x}) = {}, integral {r}", erf(x));
    }
}

#[test]
fn phase_velocity_is_the_derivative_of_the_phase() {
    for p in [profile(0.6, 0.2, 0.9, 0.05), profile(1.5, 0.1, 0.3, 0.02), profile(0.0, 0.3, 0.5, 0.05)] {
        let h = 1e-6;
        for i in 0..50 {
            let t = 0.03 * i as f64;
            let [e, ed, edd] = p.phase(t);
            let [em, _, _] = p.phase(t - h);
            let [ep, _, _] = p.phase(t + h);
            assert!(((ep - em) / (2.0 * h) - ed).abs() < 1e-6, "{p:?} t {t}: η̇ {ed}");
            // erf is good to 1.2e-7: a wider step for the second derivative.
            let h2 = 1e-4;
            let (edm, edp) = (p.phase(t - h2)[1], p.phase(t + h2)[1]);
            assert!(((edp - edm) / (2.0 * h2) - edd).abs() < 1e-2 * (1.0 + edd.abs()), "{p:?} t {t}: η̈ {edd}");
            assert!(e.is_finite());
        }
        // η(0) = 0, nominal velocity long before and after the change, η̄ in the middle.
        assert!(p.phase(0.0)[0].abs() < 1e-12);
        assert!((p.phase(p.t_eta + 0.5 * p.delta_tau)[1] - p.eta_bar).abs() < 1e-3);
        let late = p.t_eta + p.delta_tau + 1.0;
        assert!((p.phase(late)[1] - 1.0).abs() < 1e-9);
        // The net phase deficit is (η̄ − 1) Δτ.
        assert!((p.phase(late)[0] - late - (p.eta_bar - 1.0) * p.delta_tau).abs() < 1e-6);
    }
}

#[test]
fn smoothing_zero_is_the_piecewise_affine_profile() {
    let p = profile(0.5, 0.2, 0.4, 0.0);
    assert_eq!(p.phase(0.1), [0.1, 1.0, 0.0]);
    let [e, ed, _] = p.phase(0.4);
    assert!((e - (0.2 + 0.5 * 0.2)).abs() < 1e-12 && ed == 0.5);
    let [e, ed, _] = p.phase(1.0);
    assert!((e - (1.0 - 0.5 * 0.4)).abs() < 1e-12 && ed == 1.0);
    // The smoothed profile converges to it.
    let q = profile(0.5, 0.2, 0.4, 1e-4);
    assert!((q.phase(0.7)[0] - p.phase(0.7)[0]).abs() < 1e-6);
}

#[test]
fn step_end_reaches_the_nominal_duration_and_infeasible_profiles_are_refused() {
    // Thesis Fig. 3.19's slow-down on a 1 s step: the step lasts 1 + 0.4 · 0.9 s.
    let p = profile(0.6, 0.2, 0.9, 0.05);
    let end = p.step_end(1.0).unwrap();
    assert!((p.phase(end)[0] - 1.0).abs() < 1e-10);
    assert!((end - (1.0 + 0.4 * 0.9)).abs() < 1e-3, "{end}");
    // A speed-up whose change would still be running when the phase reaches the end.
    let fast = profile(1.5, 0.2, 0.9, 0.05);
    let e = fast.step_end(1.0).unwrap_err();
    assert!(e.contains("L_max"), "{e}");
    assert!(profile(1.5, 0.2, 0.3, 0.02).step_end(1.0).is_ok());
}

#[test]
fn patient_files_parse_and_bad_ones_are_errors_naming_the_field() {
    let p = SimulatedPatient::from_toml_str(
        "[velocity]\neta_bar = 0.6\nt_eta = 0.2\ndelta_tau = 0.9\nsmoothing = 0.05\n",
        "slow.toml",
    )
    .unwrap();
    assert!(matches!(p, SimulatedPatient::Velocity(ref v) if v.eta_bar == 0.6));
    assert!(p.applies_to(0) && p.applies_to(7));
    let p = SimulatedPatient::from_toml_str(
        "[velocity]\neta_bar = 0.6\nt_eta = 0.2\ndelta_tau = 0.9\nsteps = [1, 3]\n",
        "x",
    )
    .unwrap();
    assert!(!p.applies_to(0) && p.applies_to(1) && p.applies_to(3));
    assert_eq!(SimulatedPatient::from_toml_str("", "x").unwrap(), SimulatedPatient::Nominal);
    let t = SimulatedPatient::from_toml_str("[torque]\nmagnitude = -15\nonset = 0.1\nduration = 0.5\n", "hold.toml")
        .unwrap();
    assert!(matches!(t, SimulatedPatient::Torque(_)));
    for (text, needle) in [
        ("[velocity]\neta_bar = -0.1\nt_eta = 0.2\ndelta_tau = 0.9\n", "velocity.eta_bar"),
        ("[velocity]\neta_bar = 0.6\nt_eta = 0.2\n", "delta_tau"),
        ("[velocity]\neta_bar = 0.6\nt_eta = 0.2\ndelta_tau = 0.9\nspeed = 1\n", "speed"),
        ("[velocity]\neta_bar = nan\nt_eta = 0.2\ndelta_tau = 0.9\n", "eta_bar"),
        ("[torque]\nmagnitude = 5\nonset = 0.1\nduration = 0.05\nramp = 0.05\n", "torque.ramp"),
        ("[torque]\nmagnitude = 5\nonset = 0.1\nduration = 0.5\nv_min = 0\n", "torque.v_min"),
        (
            "[torque]\nmagnitude = 5\nonset = 0.1\nduration = 0.5\n[velocity]\neta_bar = 1\nt_eta = 0\ndelta_tau = 0\n",
            "cannot both",
        ),
        ("[velocity\n", "bad.toml"),
    ] {
        let e = SimulatedPatient::from_toml_str(text, "bad.toml").unwrap_err();
        assert!(e.contains(needle) && e.contains("bad.toml"), "{text:?}: {e}");
    }
}

#[test]
fn torque_window_and_direction() {
    let SimulatedPatient::Torque(t) =
        SimulatedPatient::from_toml_str("[torque]\nmagnitude = -10\nonset = 0.1\nduration = 0.4\nramp = 0.1\n", "x")
            .unwrap()
    else {
        panic!()
    };
    assert_eq!(t.window(0.05), 0.0);
    assert!((t.window(0.15) - 0.5).abs() < 1e-12);
    assert_eq!(t.window(0.3), 1.0);
    assert_eq!(t.window(0.6), 0.0);
    let v = [1.0, -2.0, 0.0, 0.0, 2.0, 0.0];
    let mut out = [0.0; 6];
    t.torques(0.3, &v, &mut out);
    let norm = out.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!((norm - 10.0).abs() < 1e-12);
    // Against the motion: τ · q̇ < 0.
    assert!(out.iter().zip(&v).map(|(a, b)| a * b).sum::<f64>() < 0.0);
    // At rest, no torque.
    t.torques(0.3, &[0.0; 6], &mut out);
    assert!(out.iter().all(|x| *x == 0.0));
}

#[test]
fn shipped_patient_files_load() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../problems/patients");
    for (name, kind) in [("nominal", 0), ("slow_down", 1), ("speed_up", 1), ("hold_back", 2)] {
        let p = SimulatedPatient::load(std::path::Path::new(&format!("{dir}/{name}.toml"))).unwrap();
        match (kind, &p) {
            (0, SimulatedPatient::Nominal) | (1, SimulatedPatient::Velocity(_)) | (2, SimulatedPatient::Torque(_)) => {}
            _ => panic!("{name}: {p:?}"),
        }
    }
}

#[test]
fn oscillation_phase_is_consistent_and_its_step_end_exact() {
    let SimulatedPatient::Oscillation(o) =
        SimulatedPatient::from_toml_str("[oscillation]\namplitude = 0.5\nperiod = 0.5\n", "x").unwrap()
    else {
        panic!()
    };
    let h = 1e-6;
    for i in 0..40 {
        let t = 0.037 * i as f64;
        let [_, ed, edd] = o.phase(t);
        assert!(((o.phase(t + h)[0] - o.phase(t - h)[0]) / (2.0 * h) - ed).abs() < 1e-6);
        assert!(((o.phase(t + h)[1] - o.phase(t - h)[1]) / (2.0 * h) - edd).abs() < 1e-4);
        assert!((0.5 - 1e-12..=1.5 + 1e-12).contains(&ed));
    }
    let end = o.step_end(1.0);
    assert!((o.phase(end)[0] - 1.0).abs() < 1e-10);
    for (text, needle) in [
        ("[oscillation]\namplitude = 1.0\nperiod = 0.5\n", "oscillation.amplitude"),
        ("[oscillation]\namplitude = 0.5\nperiod = 0\n", "oscillation.period"),
        (
            "[oscillation]\namplitude = 0.5\nperiod = 0.5\n[velocity]\neta_bar = 1\nt_eta = 0\ndelta_tau = 0\n",
            "cannot both",
        ),
    ] {
        let e = SimulatedPatient::from_toml_str(text, "bad.toml").unwrap_err();
        assert!(e.contains(needle), "{e}");
    }
    let p = SimulatedPatient::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../problems/patients/oscillation.toml"
    )))
    .unwrap();
    assert!(matches!(p, SimulatedPatient::Oscillation(_)));
}
