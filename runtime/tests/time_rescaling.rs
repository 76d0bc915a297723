//! Time Rescaling (thesis (3.33)–(3.34)) on the committed gaits: at the nominal rate the
//! inverse dynamics give back the artifact's CoP and torques; at other rates the CoP equals the
//! one of the centroidal dynamics of the rescaled motion, computed independently (finite
//! differences of the angular momentum, Newton for the force).

use std::path::PathBuf;

use exo_model::{Data, centroidal_momentum, forward_kinematics_velocity};
use exo_run::playback::Playback;
use exo_run::time_rescaling::TimeRescaling;

fn load(name: &str) -> (Playback, exo_model::Model) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let art = exo_run::play::read_artifact(&root.join(format!("generated/{name}.bin")), None).unwrap();
    let model = exo_model::parse_urdf(&art.model_urdf, name, exo_model::BaseKind::Floating).unwrap();
    (Playback::new(art, 10.0, name).unwrap(), model)
}

/// Single-support instants of the walk (both sides, mirrored copies included).
fn single_support_times(pb: &Playback) -> Vec<f64> {
    let mut ts = Vec::new();
    for s in pb.segments() {
        if pb.artifact().domains[s.domain].contacts.len() == 1 {
            for k in 1..10 {
                ts.push(s.start + s.duration * k as f64 / 10.0);
            }
        }
    }
    ts
}

#[test]
fn at_the_nominal_rate_inverse_dynamics_give_the_artifact_cop_and_torques() {
    for gait in ["flatfoot", "footrolling"] {
        let (pb, model) = load(gait);
        let mut tr = TimeRescaling::new(&model, &pb.artifact().contact_frames).unwrap();
        let (mut nominal, mut rescaled) = (pb.reference(), pb.reference());
        let (mut worst_cop, mut worst_tau) = (0.0f64, 0.0f64);
        for t in single_support_times(&pb) {
            pb.sample_into(t, &mut nominal);
            let info = tr.reference_into(&pb, t, 1.0, 0.0, &mut rescaled);
            assert!(!info.pulls_on_ground && info.normal_force > 0.5 * model.mass * 9.81);
            worst_cop = worst_cop.max((rescaled.cop[0] - nominal.cop[0]).hypot(rescaled.cop[1] - nominal.cop[1]));
            for (a, b) in rescaled.tau.iter().zip(&nominal.tau) {
                worst_tau = worst_tau.max((a - b).abs());
            }
            assert_eq!(rescaled.q, nominal.q);
            for k in 0..2 {
                assert!((rescaled.dcm[k] - nominal.dcm[k]).abs() < 1e-9);
            }
        }
        // Between knots the collocation leaves a dynamics residual (exo-opt check: a few N):
        // the CoP within 5 mm, the torques within 10 N m.
        assert!(worst_cop < 5e-3, "{gait}: CoP {worst_cop} m from the artifact's");
        assert!(worst_tau < 10.0, "{gait}: torques {worst_tau} N m from τ*");
    }
}

#[test]
fn rescaled_cop_is_the_centroidal_one_of_the_rescaled_motion() {
    let (pb, model) = load("flatfoot");
    let mut tr = TimeRescaling::new(&model, &pb.artifact().contact_frames).unwrap();
    let mut r = pb.reference();
    let mut data = Data::<f64>::new(&model);
    let g = exo_model::model::STANDARD_GRAVITY;
    let mut checked = 0;
    for (rate, rate_dot) in [(0.6, 0.0), (1.4, 0.0), (0.8, -1.5), (1.0, 2.0)] {
        for t_mid in single_support_times(&pb).into_iter().step_by(7) {
            // The rescaled motion q(t) = 𝒬(η(t)), η(t) = t_mid + ṫ (t − t_mid) + ẗ (t − t_mid)²/2.
            let h = 1e-4;
            let mut momentum = |dt: f64| {
                let eta = t_mid + rate * dt + 0.5 * rate_dot * dt * dt;
                let eta_dot = rate + rate_dot * dt;
                pb.sample_into(eta, &mut r);
                let v: Vec<f64> = r.v.iter().map(|x| x * eta_dot).collect();
                forward_kinematics_velocity(&model, &mut data, &r.q, &v);
                let (l, p) = centroidal_momentum(&model, &mut data);
                (l.0, p.0, data.com.0)
            };
            let (l_m, p_m, _) = momentum(-h);
            let (l_p, p_p, _) = momentum(h);
            let (_, _, c) = momentum(0.0);
            let ldot: Vec<f64> = (0..3).map(|k| (l_p[k] - l_m[k]) / (2.0 * h)).collect();
            let f: Vec<f64> =
                (0..3).map(|k| (p_p[k] - p_m[k]) / (2.0 * h) + if k == 2 { model.mass * g } else { 0.0 }).collect();
            // Moments about the CoP on the ground (z = 0) have no horizontal part.
            let p_x = c[0] - (ldot[1] + c[2] * f[0]) / f[2];
            let p_y = c[1] + (ldot[0] - c[2] * f[1]) / f[2];
            let info = tr.reference_into(&pb, t_mid, rate, rate_dot, &mut r);
            assert!(!info.pulls_on_ground);
            let e = (r.cop[0] - p_x).hypot(r.cop[1] - p_y);
            assert!(e < 1e-4, "t {t_mid} ṫ {rate} ẗ {rate_dot}: TR CoP {:?}, centroidal [{p_x}, {p_y}]", r.cop);
            // The CoM acceleration of the chain rule is Newton's (the artifact's c̈* comes from its
            // wrenches: within the collocation residual of the interpolated motion's).
            for (k, fk) in f.iter().enumerate() {
                let newton = fk / model.mass - if k == 2 { g } else { 0.0 };
                assert!(
                    (r.com_acc[k] - newton).abs() < 2e-2 * (1.0 + newton.abs()),
                    "c̈[{k}] {} vs {newton}",
                    r.com_acc[k]
                );
            }
            checked += 1;
        }
    }
    assert!(checked >= 8);
}

#[test]
fn slowing_down_moves_the_cop_and_double_support_is_rescaled_too() {
    let (pb, model) = load("flatfoot");
    let mut tr = TimeRescaling::new(&model, &pb.artifact().contact_frames).unwrap();
    let (mut a, mut b) = (pb.reference(), pb.reference());
    let t = single_support_times(&pb)[12];
    tr.reference_into(&pb, t, 1.0, 0.0, &mut a);
    tr.reference_into(&pb, t, 0.3, 0.0, &mut b);
    // At a lower velocity the dynamic part of the CoP shrinks: it moves towards the CoM's
    // ground projection (the static CoP).
    let d_nom = (a.cop[1] - a.com[1]).abs();
    let d_slow = (b.cop[1] - b.com[1]).abs();
    assert!(d_slow < d_nom, "slow {d_slow} nominal {d_nom}");
    // Double support (thesis Appendix B): rescaled by the same chain rule, the two feet carrying
    // the body.
    let ds = pb.segments().iter().find(|s| pb.artifact().domains[s.domain].contacts.len() == 2).unwrap();
    let t = ds.start + 0.5 * ds.duration;
    pb.sample_into(t, &mut a);
    let info = tr.reference_into(&pb, t, 0.5, 1.0, &mut b);
    assert!(!info.pulls_on_ground && info.normal_force > 0.5 * model.mass * 9.81, "{info:?}");
    for (vb, va) in b.v.iter().zip(&a.v) {
        assert!((vb - 0.5 * va).abs() < 1e-12);
    }
}

/// Double-support instants of the walk (start, cyclic and stop double supports).
fn double_support_times(pb: &Playback) -> Vec<f64> {
    let mut ts = Vec::new();
    for s in pb.segments() {
        if pb.artifact().domains[s.domain].contacts.len() == 2 && s.duration > 0.0 {
            for k in 1..8 {
                ts.push(s.start + s.duration * k as f64 / 8.0);
            }
        }
    }
    ts
}

/// Thesis Appendix B needs the inverse dynamics of rescaled double supports: the two feet's
/// wrenches carry the base rows exactly (`RNEA − Σ Jᵢᵀ wᵢ = [0; τ_a]`, recomputed here with the
/// frames' Jacobians), a rolling foot exerts no moment about its edge, and among such wrenches
/// the torques are the least: no smaller than the artifact's own (a feasible distribution).
#[test]
fn double_support_inverse_dynamics_balance_the_base_respect_the_edges_and_minimise_torques() {
    use exo_model::{ReferenceFrame, frame_jacobian, frame_placement, rnea};
    for gait in ["flatfoot", "footrolling"] {
        let (pb, mut model) = load(gait);
        let feet = exo_run::play::feet_of(pb.artifact(), gait, &mut model).unwrap();
        let half: Vec<f64> = feet.iter().map(|f| 0.5 * f.length).collect();
        let mut tr = TimeRescaling::new(&model, &pb.artifact().contact_frames).unwrap();
        tr.set_sole_half_lengths(&half);
        let frames: Vec<_> = pb.artifact().contact_frames.iter().map(|f| model.frame_id(f).unwrap()).collect();
        let (mut nominal, mut r) = (pb.reference(), pb.reference());
        let mut data = Data::<f64>::new(&model);
        let (mut worst_base, mut worst_edge, mut worst_cop, mut edges_seen) = (0.0f64, 0.0f64, 0.0f64, 0);
        let mut tau = vec![0.0; model.nv() - 6];
        for t in double_support_times(&pb) {
            pb.sample_into(t, &mut nominal);
            for (rate, rate_dot) in [(1.0, 0.0), (0.6, -2.0), (1.4, 3.0)] {
                let info = tr.reference_into(&pb, t, rate, rate_dot, &mut r);
                let contacts = [r.contacts[0], r.contacts[1]];
                let kinds = [r.contact_kinds[0], r.contact_kinds[1]];
                let w = tr.double_support_torques(&r.q, &r.v, &r.a, contacts, kinds, &mut tau).expect("solvable");
                assert_eq!(tau, r.tau, "{gait} t = {t}: reference_into and double_support_torques agree");
                assert!((info.normal_force - w.normal_force).abs() < 1e-9);
                // RNEA − Σ Jᵀ w.
                rnea(&model, &mut data, &r.q, &r.v, &r.a, &[]);
                let mut residual: Vec<f64> = data.tau.iter().copied().collect();
                for (f, &c) in contacts.iter().enumerate() {
                    let j = frame_jacobian(&model, &mut data, frames[c], ReferenceFrame::LocalWorldAligned).clone();
                    for col in 0..model.nv() {
                        residual[col] -= (0..6).map(|row| j[(row, col)] * w.wrenches[f][row]).sum::<f64>();
                    }
                }
                let scale = data.tau.iter().fold(1.0f64, |a, b| a.max(b.abs()));
                for (i, x) in residual.iter().enumerate() {
                    let expected = if i < 6 { 0.0 } else { tau[i - 6] };
                    worst_base = worst_base.max((x - expected).abs() / scale);
                }
                // No moment about a rolling foot's edge, at the edge.
                for (f, &c) in contacts.iter().enumerate() {
                    let sign = match kinds[f] {
                        exo_model::artifact::ContactKind::HeelEdge => -1.0,
                        exo_model::artifact::ContactKind::ToeEdge => 1.0,
                        _ => continue,
                    };
                    edges_seen += 1;
                    let x = frame_placement(&model, &data, frames[c]);
                    let rot = &x.rot.0;
                    let d = [rot[0][0] * sign * half[c], rot[1][0] * sign * half[c], rot[2][0] * sign * half[c]];
                    let (fo, n) = (&w.wrenches[f][..3], &w.wrenches[f][3..]);
                    // n_edge = n − d × f.
                    let cross = [d[1] * fo[2] - d[2] * fo[1], d[2] * fo[0] - d[0] * fo[2], d[0] * fo[1] - d[1] * fo[0]];
                    let about = (0..3).map(|i| (n[i] - cross[i]) * rot[i][1]).sum::<f64>();
                    worst_edge = worst_edge.max(about.abs());
                }
                if rate == 1.0 {
                    worst_cop = worst_cop.max((r.cop[0] - nominal.cop[0]).hypot(r.cop[1] - nominal.cop[1]));
                    let norm = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt();
                    // The artifact's torques are one feasible distribution (up to its collocation
                    // residual, a few N m between knots): ours are no larger.
                    assert!(
                        norm(&tau) <= norm(&nominal.tau) + 10.0,
                        "{gait} t = {t}: ‖τ‖ = {} against the artifact's {}",
                        norm(&tau),
                        norm(&nominal.tau)
                    );
                }
            }
        }
        assert!(worst_base < 1e-9, "{gait}: base rows carried within {worst_base} (relative)");
        assert!(worst_edge < 1e-8, "{gait}: moment about an edge {worst_edge} N m");
        // The CoP is a function of the wrenches' sum: the artifact's, within its collocation residual.
        assert!(worst_cop < 5e-3, "{gait}: double-support CoP {worst_cop} m from the artifact's");
        if gait == "footrolling" {
            assert!(edges_seen > 0, "the foot-rolling double supports roll on edges");
        }
    }
}
