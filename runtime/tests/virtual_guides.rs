//! Virtual Guides (thesis §3.1): the path against the trajectory it is built from, the
//! schedule velocity (3.14) against (3.13), and the frozen-leg behaviour of (3.15)–(3.18).

use exo_run::virtual_guides::{LiftOffBlend, SwingPath, path_pd, schedule_velocity};

const DOF: usize = 6;
const T: f64 = 0.9;

/// An analytic swing trajectory: each joint a sine plus a drift, never at rest.
fn traj(t: f64, q: &mut [f64], v: &mut [f64], a: &mut [f64]) {
    for j in 0..DOF {
        let (amp, w, ph, drift) = (0.3 + 0.05 * j as f64, 3.0 + j as f64, 0.4 * j as f64, 0.2 + 0.03 * j as f64);
        q[j] = amp * (w * t + ph).sin() + drift * t;
        v[j] = amp * w * (w * t + ph).cos() + drift;
        a[j] = -amp * w * w * (w * t + ph).sin();
    }
}

fn path() -> SwingPath {
    let mut p = SwingPath::new(DOF, 200);
    p.build(T, &mut traj, None).unwrap();
    p
}

/// The arc length by a fine trapezoidal rule on the analytic speed (independent of the path's
/// Gauss–Legendre).
fn arc_length_reference(t: f64) -> f64 {
    let n = 200_000;
    let (mut q, mut v, mut a) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    let mut s = 0.0;
    let mut prev = None;
    for i in 0..=n {
        let ti = t * i as f64 / n as f64;
        traj(ti, &mut q, &mut v, &mut a);
        let sp = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if let Some(p) = prev {
            s += 0.5 * (p + sp) * t / n as f64;
        }
        prev = Some(sp);
    }
    s
}

#[test]
fn arc_length_matches_an_independent_quadrature() {
    let p = path();
    for &t in &[0.1, 0.37, 0.5, T] {
        let (s, _) = p.arc_length(t);
        let r = arc_length_reference(t);
        assert!((s - r).abs() < 1e-6 * r.max(1.0), "s({t}) = {s}, reference {r}");
    }
    assert!((p.length() - arc_length_reference(T)).abs() < 1e-6);
}

#[test]
fn path_at_arc_length_of_t_is_the_trajectory() {
    // P(s(t)) = 𝒯^sw(t) (3.4), and s⁻¹(s(t)) = t, at times off the knots.
    let p = path();
    let (mut q, mut v, mut a) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    let (mut pp, mut tt, mut cc) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    for i in 0..97 {
        let t = T * (i as f64 + 0.31) / 97.0;
        traj(t, &mut q, &mut v, &mut a);
        let (s, sd) = p.arc_length(t);
        p.eval(s, &mut pp, &mut tt, &mut cc);
        for j in 0..DOF {
            assert!((pp[j] - q[j]).abs() < 1e-5, "t {t} joint {j}: P = {}, 𝒯 = {}", pp[j], q[j]);
            // T(σ) ṡ = 𝒯̇.
            assert!((tt[j] * sd - v[j]).abs() < 1e-3, "t {t} joint {j}: T ṡ = {}, 𝒯̇ = {}", tt[j] * sd, v[j]);
        }
        let back = p.time_at(s);
        assert!((back - t).abs() < 1e-9, "s⁻¹(s({t})) = {back}");
        // The tangent of an arc-length parametrisation is a unit vector.
        let norm = tt.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-3, "‖T‖ = {norm} at t = {t}");
    }
}

#[test]
fn path_tangent_and_curvature_are_continuous_at_the_knots() {
    let p = path();
    let (mut a0, mut t0, mut c0) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    let (mut a1, mut t1, mut c1) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    for k in 1..200 {
        let (s, _) = p.arc_length(T * k as f64 / 200.0);
        p.eval(s - 1e-9, &mut a0, &mut t0, &mut c0);
        p.eval(s + 1e-9, &mut a1, &mut t1, &mut c1);
        for j in 0..DOF {
            assert!((a0[j] - a1[j]).abs() < 1e-8);
            assert!((t0[j] - t1[j]).abs() < 1e-6, "T jumps at knot {k}");
            assert!((c0[j] - c1[j]).abs() < 1e-4, "dT/dσ jumps at knot {k}: {} vs {}", c0[j], c1[j]);
        }
    }
}

#[test]
fn inverse_is_monotone_and_clamped() {
    let p = path();
    let mut last = -1.0;
    for i in 0..=1000 {
        let sigma = p.length() * i as f64 / 1000.0;
        let t = p.time_at(sigma);
        assert!(t >= last, "s⁻¹ not monotone at σ = {sigma}");
        last = t;
    }
    assert_eq!(p.time_at(-1.0), 0.0);
    assert_eq!(p.time_at(f64::NAN), 0.0);
    assert!((p.time_at(1e9) - T).abs() < 1e-12);
}

#[test]
fn schedule_velocity_nullifies_the_tangential_pd_effort() {
    // (3.13): Tᵀ τ_PD(σ, σ̇) = 0 with σ̇ from (3.14), at states off the path, with anisotropic
    // gains as in (3.28).
    let p = path();
    let kp = [1e4, 1e4, 1e4, 2e4, 2e4, 2e4];
    let kd: Vec<f64> = kp.iter().map(|k: &f64| 2.0 * k.sqrt()).collect();
    let (mut pp, mut tt, mut cc) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    let mut tau = [0.0; DOF];
    for i in 0..50 {
        let sigma = p.length() * (i as f64 + 0.5) / 50.0;
        p.eval(sigma, &mut pp, &mut tt, &mut cc);
        let q: Vec<f64> = (0..DOF).map(|j| pp[j] + 0.02 * ((i * 7 + j * 3) as f64).sin()).collect();
        let v: Vec<f64> = (0..DOF).map(|j| 0.5 * ((i * 5 + j) as f64).cos()).collect();
        let sd = schedule_velocity(&pp, &tt, &q, &v, &kp, &kd);
        path_pd(&pp, &tt, sd, &q, &v, &kp, &kd, &mut tau);
        let along: f64 = (0..DOF).map(|j| tt[j] * tau[j]).sum();
        let scale: f64 = tau.iter().map(|x| x.abs()).sum::<f64>().max(1.0);
        assert!(along.abs() < 1e-9 * scale, "Tᵀτ_PD = {along} at σ = {sigma}");
        // And a different σ̇ would not nullify it.
        path_pd(&pp, &tt, sd + 0.1, &q, &v, &kp, &kd, &mut tau);
        let along: f64 = (0..DOF).map(|j| tt[j] * tau[j]).sum();
        assert!(along.abs() > 1e-3);
    }
}

/// Integrates (3.14) with the leg frozen at `q`, `v` (3.16) from σ0 over `dur` (explicit Euler,
/// 0.1 ms), with the gains of (3.17).
fn frozen(p: &SwingPath, q: &[f64], v: &[f64], sigma0: f64, dur: f64, alpha: f64) -> f64 {
    let kp = [alpha; DOF];
    let kd = [2.0 * alpha.sqrt(); DOF];
    let (mut pp, mut tt, mut cc) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    let mut sigma = sigma0;
    let dt = 1e-4;
    for _ in 0..(dur / dt) as usize {
        p.eval(sigma, &mut pp, &mut tt, &mut cc);
        sigma = (sigma + dt * schedule_velocity(&pp, &tt, q, v, &kp, &kd)).clamp(0.0, p.length());
    }
    sigma
}

#[test]
fn frozen_leg_on_the_path_draws_sigma_to_its_point() {
    // (3.16)–(3.18): q on the trajectory at t_fi, q̇ = 0; from an initial σ0 near s(t_fi) the
    // schedule converges to σ_fi = s(t_fi), which is also the nearest neighbour (3.15).
    let p = path();
    let (mut q, mut v, mut a) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    for &t_fi in &[0.2, 0.45, 0.7] {
        traj(t_fi, &mut q, &mut v, &mut a);
        let (s_fi, _) = p.arc_length(t_fi);
        let nn = p.nearest_neighbour(&q);
        assert!((nn - s_fi).abs() < 1e-6, "nearest neighbour {nn}, σ_fi {s_fi}");
        for &off in &[-0.05, 0.05] {
            let sf = frozen(&p, &q, &[0.0; DOF], s_fi + off, 0.2, 1e4);
            assert!((sf - s_fi).abs() < 1e-4, "t_fi {t_fi}, σ0 = σ_fi {off:+}: σ_f = {sf}, σ_fi = {s_fi}");
        }
    }
}

#[test]
fn frozen_leg_equilibria_are_local_minima_of_f() {
    // (3.19)–(3.23): where the frozen-leg schedule stops, f (3.20) has a local minimum; with
    // q̇ = 0 and K_p = αI, f = α² ‖P(σ) − q‖² (3.25), so the end point is a local minimum of the
    // distance, not always the global one (thesis Fig. 3.4).
    let p = path();
    let (mut q, mut v, mut a) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    let (mut pp, mut tt, mut cc) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    traj(0.5, &mut q, &mut v, &mut a);
    let g = |p: &SwingPath, s: f64, pp: &mut [f64], tt: &mut [f64], cc: &mut [f64]| {
        p.eval(s, pp, tt, cc);
        (0..DOF).map(|j| (pp[j] - q[j]).powi(2)).sum::<f64>()
    };
    let mut interior = 0;
    for i in 0..8 {
        let s0 = p.length() * (i as f64 + 0.5) / 8.0;
        let sf = frozen(&p, &q, &[0.0; DOF], s0, 2.0, 1e4);
        if sf <= 1e-6 || sf >= p.length() - 1e-6 {
            continue; // stopped at an end of the path
        }
        let h = 1e-3;
        let (gm, g0, gp) = (
            g(&p, sf - h, &mut pp, &mut tt, &mut cc),
            g(&p, sf, &mut pp, &mut tt, &mut cc),
            g(&p, sf + h, &mut pp, &mut tt, &mut cc),
        );
        assert!(g0 <= gm + 1e-12 && g0 <= gp + 1e-12, "σ0 {s0}: σ_f {sf} is not a local minimum ({gm}, {g0}, {gp})");
        interior += 1;
    }
    assert!(interior >= 4, "only {interior} of 8 starts stopped inside the path");
}

#[test]
fn lift_off_blend_starts_at_the_targets_and_ends_on_the_trajectory() {
    // §3.2.3: the swing path starts at the last targets (position, velocity, acceleration) and
    // joins 𝒯^sw at the end of the step.
    let (mut q, mut v, mut a) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    traj(0.0, &mut q, &mut v, &mut a);
    let target_q: Vec<f64> = (0..DOF).map(|j| q[j] + 0.01 * (j as f64 - 2.5)).collect();
    let target_v: Vec<f64> = (0..DOF).map(|j| v[j] + 0.1 * (j as f64 - 2.0)).collect();
    let target_a: Vec<f64> = (0..DOF).map(|j| a[j] + 1.0).collect();
    let blend = LiftOffBlend {
        dq: (0..DOF).map(|j| target_q[j] - q[j]).collect(),
        dv: (0..DOF).map(|j| target_v[j] - v[j]).collect(),
        da: (0..DOF).map(|j| target_a[j] - a[j]).collect(),
        acceleration_window: 0.0,
    };
    for j in 0..DOF {
        let d0 = blend.eval(j, 0.0, T);
        assert!((d0[0] - blend.dq[j]).abs() < 1e-15 && (d0[1] - blend.dv[j]).abs() < 1e-12);
        assert!((d0[2] - blend.da[j]).abs() < 1e-9);
        let d1 = blend.eval(j, T, T);
        assert!(d1.iter().all(|x| x.abs() < 1e-12), "{d1:?}");
        // Its derivatives are those of its values (finite differences).
        let (t, h) = (0.3, 1e-6);
        let (dm, dp, dc) = (blend.eval(j, t - h, T), blend.eval(j, t + h, T), blend.eval(j, t, T));
        assert!(((dp[0] - dm[0]) / (2.0 * h) - dc[1]).abs() < 1e-6);
        assert!(((dp[1] - dm[1]) / (2.0 * h) - dc[2]).abs() < 1e-5);
    }
    // With a short acceleration window: the same start, the acceleration blended out by its end.
    let short = LiftOffBlend { acceleration_window: 0.05, ..blend.clone() };
    for j in 0..DOF {
        let d0 = short.eval(j, 0.0, T);
        assert!((d0[0] - short.dq[j]).abs() < 1e-15 && (d0[1] - short.dv[j]).abs() < 1e-12);
        assert!((d0[2] - short.da[j]).abs() < 1e-9);
        let (t, h) = (0.03, 1e-6);
        let (dm, dp, dc) = (short.eval(j, t - h, T), short.eval(j, t + h, T), short.eval(j, t, T));
        assert!(((dp[0] - dm[0]) / (2.0 * h) - dc[1]).abs() < 1e-6);
        assert!(((dp[1] - dm[1]) / (2.0 * h) - dc[2]).abs() < 1e-5);
        // Past the window only the position and velocity blends remain.
        let full = blend.eval(j, 0.2, T);
        let no_acc = LiftOffBlend { da: vec![0.0; DOF], ..blend.clone() }.eval(j, 0.2, T);
        let s2 = short.eval(j, 0.2, T);
        assert!((s2[0] - no_acc[0]).abs() < 1e-15 && (full[0] - no_acc[0]).abs() > 1e-6);
    }
    let mut p = SwingPath::new(DOF, 200);
    p.build(T, &mut traj, Some(&blend)).unwrap();
    let (mut pp, mut tt, mut cc) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
    p.eval(0.0, &mut pp, &mut tt, &mut cc);
    let (_, sd0) = p.arc_length(0.0);
    for j in 0..DOF {
        assert!((pp[j] - target_q[j]).abs() < 1e-12);
        assert!((tt[j] * sd0 - target_v[j]).abs() < 1e-9, "joint {j}: {} vs {}", tt[j] * sd0, target_v[j]);
    }
    p.eval(p.length(), &mut pp, &mut tt, &mut cc);
    traj(T, &mut q, &mut v, &mut a);
    for j in 0..DOF {
        assert!((pp[j] - q[j]).abs() < 1e-12);
    }
}

#[test]
fn a_standstill_or_a_bad_duration_is_an_error() {
    let mut p = SwingPath::new(DOF, 50);
    let mut still = |_t: f64, q: &mut [f64], v: &mut [f64], a: &mut [f64]| {
        q.fill(0.1);
        v.fill(0.0);
        a.fill(0.0);
    };
    assert!(p.build(1.0, &mut still, None).unwrap_err().to_string().contains("does not move"));
    assert!(!p.is_built());
    assert!(p.build(0.0, &mut traj, None).is_err());
    assert!(p.build(f64::NAN, &mut traj, None).is_err());
    let mut nan = |_t: f64, q: &mut [f64], v: &mut [f64], _a: &mut [f64]| {
        q.fill(f64::NAN);
        v.fill(1.0);
    };
    assert!(p.build(1.0, &mut nan, None).unwrap_err().to_string().contains("not finite"));
}
