//! The analytical algorithms against independent computations: the RNEA
//! derivatives against the dual-number passes they replace (exact to
//! rounding) and central finite differences of RNEA itself; the
//! Articulated-Body Algorithm against RNEA + CRBA + LᵀL and RNEA.

mod common;

use common::{Rng, biped, biped_urdf};
use exo_model::spatial::{Force, Vec3};
use exo_model::*;

fn reference_model() -> Model {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../problems/atalante/atalante_patient.urdf");
    load_urdf(std::path::Path::new(path), BaseKind::Floating).expect("reference model loads")
}

struct Case {
    q: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    fext: Vec<ExternalWrench<f64>>,
}

fn random_case(model: &Model, rng: &mut Rng, frames: &[&str]) -> Case {
    let n = model.nv();
    let mut q = rng.vec(n, 0.8);
    if model.base == BaseKind::Floating {
        q[4] *= 0.5; // pitch away from the gimbal lock of the base's angles
    }
    let fext = frames
        .iter()
        .map(|f| ExternalWrench {
            frame: model.frame_id(f).unwrap_or_else(|| panic!("frame {f}")),
            wrench: Force {
                lin: Vec3([60.0 * rng.uniform(), 60.0 * rng.uniform(), 400.0 + 100.0 * rng.uniform()]),
                ang: Vec3([10.0 * rng.uniform(), 10.0 * rng.uniform(), 5.0 * rng.uniform()]),
            },
        })
        .collect();
    Case { q, v: rng.vec(n, 2.0), a: rng.vec(n, 4.0), fext }
}

/// Largest entry difference of the three matrices, relative to the largest entry of each.
fn against_oracle(model: &Model, cases: usize, seed: u64, frames: &[&str]) -> f64 {
    let mut rng = Rng::new(seed);
    let mut fast = AnalyticalRneaDerivatives::new(model);
    let mut dual = RneaDerivatives::new(model, frames.len());
    let mut data = Data::new(model);
    let mut worst: f64 = 0.0;
    for _ in 0..cases {
        let c = random_case(model, &mut rng, frames);
        fast.compute(model, &c.q, &c.v, &c.a, &c.fext);
        dual.compute(model, &c.q, &c.v, &c.a, &c.fext);
        for (x, y) in [(&fast.dtau_dq, &dual.dtau_dq), (&fast.dtau_dv, &dual.dtau_dv), (&fast.dtau_da, &dual.dtau_da)] {
            let scale = y.amax().max(1.0);
            worst = worst.max((x - y).amax() / scale);
        }
        let tau = rnea(model, &mut data, &c.q, &c.v, &c.a, &c.fext);
        let scale = tau.amax().max(1.0);
        let dt = fast.tau.iter().zip(tau.iter()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        worst = worst.max(dt / scale);
    }
    worst
}

#[test]
fn equal_the_dual_number_derivatives_on_the_test_biped() {
    // Floating base, a general (Henke) axis, a prismatic and a continuous joint, armatures,
    // wrenches on both soles.
    let model = biped();
    let err = against_oracle(&model, 50, 3, &["left_sole", "right_sole"]);
    assert!(err < 1e-12, "relative difference {err}");
}

#[test]
fn equal_the_dual_number_derivatives_on_the_reference_model() {
    let model = reference_model();
    let soles: Vec<&str> =
        model.frames.iter().map(|f| f.name.as_str()).filter(|n| n.ends_with("sole") || n.contains("sole")).collect();
    assert!(soles.len() >= 2, "the reference model's sole frames: {soles:?}");
    let err = against_oracle(&model, 20, 5, &soles[..2]);
    assert!(err < 1e-12, "relative difference {err}");
}

#[test]
fn equal_the_dual_number_derivatives_with_a_fixed_base_and_no_wrench() {
    let model = parse_urdf(&biped_urdf(), "test_biped.urdf", BaseKind::Fixed).expect("fixed-base biped");
    let err = against_oracle(&model, 30, 7, &[]);
    assert!(err < 1e-12, "relative difference {err}");
}

#[test]
fn match_central_finite_differences_of_rnea() {
    let model = biped();
    let n = model.nv();
    let mut rng = Rng::new(11);
    let c = random_case(&model, &mut rng, &["left_sole", "right_sole"]);
    let mut d = AnalyticalRneaDerivatives::new(&model);
    d.compute(&model, &c.q, &c.v, &c.a, &c.fext);
    let mut data = Data::new(&model);
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for k in 0..n {
        for (which, mat) in [(0, &d.dtau_dq), (1, &d.dtau_dv), (2, &d.dtau_da)] {
            let mut xs = [c.q.clone(), c.v.clone(), c.a.clone()];
            xs[which][k] += h;
            let tp = rnea(&model, &mut data, &xs[0], &xs[1], &xs[2], &c.fext).clone();
            xs[which][k] -= 2.0 * h;
            let tm = rnea(&model, &mut data, &xs[0], &xs[1], &xs[2], &c.fext).clone();
            let fd = (tp - tm) / (2.0 * h);
            worst = worst.max((fd - mat.column(k)).amax());
        }
    }
    assert!(worst < 1e-5, "largest difference to finite differences {worst}");
    // ∂τ/∂a is the CRBA's M, and the derivative matrices are not trivially zero.
    let m = crba(&model, &mut data, &c.q).clone();
    assert!((&d.dtau_da - &m).amax() < 1e-12 * m.amax());
    assert!(d.dtau_dq.amax() > 1.0 && d.dtau_dv.amax() > 0.1);
}

/// The Articulated-Body Algorithm against RNEA + CRBA + LᵀL (`forward_dynamics`), and RNEA of
/// its accelerations giving back the torques.
#[test]
fn the_articulated_body_algorithm_agrees_with_crba_and_inverts_rnea() {
    for (model, frames, seed) in [
        (biped(), vec!["left_sole", "right_sole"], 21),
        (reference_model(), vec![], 22),
        (parse_urdf(&biped_urdf(), "test_biped.urdf", BaseKind::Fixed).expect("fixed base"), vec!["left_sole"], 23),
    ] {
        let mut rng = Rng::new(seed);
        let mut aba = Aba::new(&model);
        let mut data = Data::new(&model);
        let mut worst: (f64, f64) = (0.0, 0.0);
        for _ in 0..20 {
            let c = random_case(&model, &mut rng, &frames);
            let mut tau = rng.vec(model.nv(), 50.0);
            for t in tau.iter_mut().take(model.n_base()) {
                *t = 0.0;
            }
            let ddq = aba.compute(&model, &c.q, &c.v, &tau, &c.fext).expect("regular model").to_vec();
            let reference = forward_dynamics(&model, &mut data, &c.q, &c.v, &tau, &c.fext).expect("regular").clone();
            let scale = reference.amax().max(1.0);
            worst.0 =
                worst.0.max(ddq.iter().zip(reference.iter()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / scale);
            let back = rnea(&model, &mut data, &c.q, &c.v, &ddq, &c.fext);
            let tscale = tau.iter().fold(1.0f64, |m, t| m.max(t.abs()));
            worst.1 = worst.1.max(back.iter().zip(&tau).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / tscale);
            assert!(reference.amax() > 1.0, "accelerations too small to compare");
        }
        assert!(
            worst.0 < 1e-10 && worst.1 < 1e-10,
            "{}: ABA vs CRBA {:e}, RNEA(ABA) − τ {:e}",
            model.name,
            worst.0,
            worst.1
        );
        // A NaN state is refused, not propagated.
        let mut q = vec![0.0; model.nv()];
        q[model.nv() - 1] = f64::NAN;
        let zeros = vec![0.0; model.nv()];
        assert!(matches!(aba.compute(&model, &q, &zeros, &zeros, &[]), Err(AbaError::NonFinite)));
    }
}

/// With `Dual64` inputs seeded along `q_k`, one pass gives `∂/∂q_k` of `∂τ/∂q` and `∂τ/∂v`:
/// second derivatives of τ, against hyper-dual RNEA passes (the optimizer's current Hessian).
#[test]
fn a_dual_pass_gives_second_derivatives_equal_to_hyper_dual_rnea() {
    use num_dual::{Dual64, HyperDual64};
    let model = biped();
    let n = model.nv();
    let mut rng = Rng::new(31);
    let c = random_case(&model, &mut rng, &["left_sole", "right_sole"]);
    let mut ad = AnalyticalRneaDerivatives::<Dual64>::new(&model);
    let mut hd = Data::<HyperDual64>::new(&model);
    let lift_d = |x: &[f64]| x.iter().map(|&x| Dual64::from(x)).collect::<Vec<_>>();
    let lift_h = |x: &[f64]| x.iter().map(|&x| HyperDual64::from(x)).collect::<Vec<_>>();
    let fext_d: Vec<ExternalWrench<Dual64>> =
        c.fext.iter().map(|w| ExternalWrench { frame: w.frame, wrench: Force::lift(&w.wrench) }).collect();
    let fext_h: Vec<ExternalWrench<HyperDual64>> =
        c.fext.iter().map(|w| ExternalWrench { frame: w.frame, wrench: Force::lift(&w.wrench) }).collect();
    let (vd, ad_in) = (lift_d(&c.v), lift_d(&c.a));
    let (mut worst, mut largest): (f64, f64) = (0.0, 0.0);
    for k in [3, 4, 7, 9, 12, n - 1] {
        let mut qd = lift_d(&c.q);
        qd[k].eps = 1.0;
        ad.compute(&model, &qd, &vd, &ad_in, &fext_d);
        for (j, in_q) in [(2, true), (5, true), (8, true), (k, true), (1, false), (9, false), (n - 2, false)] {
            let (mut qh, mut vh) = (lift_h(&c.q), lift_h(&c.v));
            qh[k].eps1 = 1.0;
            if in_q {
                qh[j].eps2 = 1.0;
            } else {
                vh[j].eps2 = 1.0;
            }
            let tau = rnea(&model, &mut hd, &qh, &vh, &lift_h(&c.a), &fext_h).clone();
            for r in 0..n {
                let exact = tau[r].eps1eps2;
                let ours = if in_q { ad.dtau_dq[(r, j)].eps } else { ad.dtau_dv[(r, j)].eps };
                worst = worst.max((exact - ours).abs());
                largest = largest.max(exact.abs());
            }
        }
    }
    assert!(largest > 1.0, "second derivatives too small to compare");
    assert!(worst < 1e-10 * largest, "largest difference {worst:e} (largest entry {largest:e})");
}

/// The wrenches in another scalar (derivative parts zero).
fn lift_wrenches<S: Scalar>(fext: &[ExternalWrench<f64>]) -> Vec<ExternalWrench<S>> {
    fext.iter()
        .map(|e| ExternalWrench {
            frame: e.frame,
            wrench: Force { lin: Vec3::lift(&e.wrench.lin), ang: Vec3::lift(&e.wrench.ang) },
        })
        .collect()
}

/// `∂²(λᵀτ)/∂v²` in closed form against hyper-dual RNEA (gravity, `a` and wrenches included:
/// they must not change it), entry by entry.
fn velocity_hessian_against_hyper_dual(model: &Model, seed: u64, frames: &[&str]) -> f64 {
    use num_dual::HyperDual64;
    let mut rng = Rng::new(seed);
    let n = model.nv();
    let mut data = Data::new(model);
    let mut hd = Data::<HyperDual64>::new(model);
    let mut closed = RneaVelocityHessian::new(model);
    let mut worst: f64 = 0.0;
    for _ in 0..3 {
        let c = random_case(model, &mut rng, frames);
        let lambda = rng.vec(n, 1.0);
        forward_kinematics(model, &mut data, &c.q);
        let mut h = vec![0.0; n * n];
        closed.add(model, &data, &lambda, &mut h);
        let lift = |x: &[f64]| x.iter().map(|&x| HyperDual64::from(x)).collect::<Vec<_>>();
        let fext: Vec<ExternalWrench<HyperDual64>> = lift_wrenches(&c.fext);
        let (q, a) = (lift(&c.q), lift(&c.a));
        for i in 0..n {
            for j in 0..=i {
                let mut v = lift(&c.v);
                v[i].eps1 = 1.0;
                v[j].eps2 = 1.0;
                let tau = rnea(model, &mut hd, &q, &v, &a, &fext);
                let exact: f64 = tau.iter().zip(&lambda).map(|(t, l)| t.eps1eps2 * l).sum();
                let scale = 1.0 + exact.abs();
                for got in [h[i * n + j], h[j * n + i]] {
                    assert!(
                        (got - exact).abs() / scale < 1e-9,
                        "entry ({i}, {j}): closed form {got}, hyper-dual {exact}"
                    );
                    worst = worst.max((got - exact).abs() / scale);
                }
            }
        }
    }
    worst
}

#[test]
fn velocity_hessian_equals_hyper_dual_rnea() {
    let worst = velocity_hessian_against_hyper_dual(&biped(), 41, &["left_sole", "right_sole"]);
    assert!(worst < 1e-9, "test biped: {worst:e}");
    let worst = velocity_hessian_against_hyper_dual(&reference_model(), 42, &["left_sole"]);
    assert!(worst < 1e-9, "reference model: {worst:e}");
}

/// `λᵀ ∂τ/∂(q, v, a)` in one pass against `λᵀ` times the analytical matrices, and its `Dual64`
/// pass along `q_i` against `λᵀ` times the `Dual64` analytical matrices (the second derivatives).
fn projected_against_matrices(model: &Model, seed: u64, frames: &[&str]) -> f64 {
    use num_dual::Dual64;
    let mut rng = Rng::new(seed);
    let n = model.nv();
    let mut full = AnalyticalRneaDerivatives::new(model);
    let mut projected = ProjectedRneaDerivatives::new(model);
    let mut full_d = AnalyticalRneaDerivatives::<Dual64>::new(model);
    let mut projected_d = ProjectedRneaDerivatives::<Dual64>::new(model);
    let mut worst: f64 = 0.0;
    let mut check = |got: f64, exact: f64, what: &str| {
        let err = (got - exact).abs() / (1.0 + exact.abs());
        assert!(err < 1e-9, "{what}: projected {got}, from the matrices {exact}");
        worst = worst.max(err);
    };
    for _ in 0..3 {
        let c = random_case(model, &mut rng, frames);
        let lambda = rng.vec(n, 1.0);
        full.compute(model, &c.q, &c.v, &c.a, &c.fext);
        projected.compute(model, &c.q, &c.v, &c.a, &c.fext, &lambda);
        for k in 0..n {
            let col = |m: &nalgebra::DMatrix<f64>| m.column(k).iter().zip(&lambda).map(|(t, l)| t * l).sum::<f64>();
            check(projected.dq[k], col(&full.dtau_dq), &format!("∂/∂q_{k}"));
            check(projected.dv[k], col(&full.dtau_dv), &format!("∂/∂v_{k}"));
            check(projected.da[k], col(&full.dtau_da), &format!("∂/∂a_{k}"));
        }
        let lift = |x: &[f64]| x.iter().map(|&x| Dual64::from(x)).collect::<Vec<_>>();
        let fext: Vec<ExternalWrench<Dual64>> = lift_wrenches(&c.fext);
        let (v, a, l) = (lift(&c.v), lift(&c.a), lift(&lambda));
        for i in 0..n {
            let mut q = lift(&c.q);
            q[i].eps = 1.0;
            full_d.compute(model, &q, &v, &a, &fext);
            projected_d.compute(model, &q, &v, &a, &fext, &l);
            for k in 0..n {
                let col = |m: &nalgebra::DMatrix<Dual64>| {
                    m.column(k).iter().zip(&lambda).map(|(t, l)| t.eps * l).sum::<f64>()
                };
                check(projected_d.dq[k].eps, col(&full_d.dtau_dq), &format!("∂²/∂q_{k}∂q_{i}"));
                check(projected_d.dv[k].eps, col(&full_d.dtau_dv), &format!("∂²/∂v_{k}∂q_{i}"));
                check(projected_d.da[k].eps, col(&full_d.dtau_da), &format!("∂²/∂a_{k}∂q_{i}"));
            }
        }
    }
    worst
}

#[test]
fn projected_derivatives_equal_the_analytical_matrices() {
    let worst = projected_against_matrices(&biped(), 51, &["left_sole", "right_sole"]);
    assert!(worst < 1e-9, "test biped: {worst:e}");
    let worst = projected_against_matrices(&reference_model(), 52, &["left_sole", "right_sole"]);
    assert!(worst < 1e-9, "reference model: {worst:e}");
}

/// A `Dual64` pass along one coordinate redone only on the joints that coordinate moves
/// (`compute_base` with no seed, then `compute_along`), against the whole pass
/// (`compute`): every output, value and dual part, the same to the bit, for every coordinate,
/// in any order of the passes (each along-pass starts again from the base).
fn along_equals_the_whole_pass(model: &Model, seed: u64, frames: &[&str]) {
    use exo_model::projected_rnea_derivatives::Along;
    use num_dual::Dual64;
    let mut rng = Rng::new(seed);
    let n = model.nv();
    let mut whole = ProjectedRneaDerivatives::<Dual64>::new(model);
    let mut part = ProjectedRneaDerivatives::<Dual64>::new(model);
    let joint_of: Vec<usize> =
        (0..n).map(|k| model.joints.iter().position(|j| j.idx == k).expect("a joint per coordinate")).collect();
    let alongs: Vec<Along> = joint_of.iter().map(|&j| Along::new(model, j)).collect();
    for _ in 0..3 {
        let c = random_case(model, &mut rng, frames);
        let lift = |x: &[f64]| x.iter().map(|&x| Dual64::from(x)).collect::<Vec<_>>();
        let fext: Vec<ExternalWrench<Dual64>> = lift_wrenches(&c.fext);
        let (v, a, l) = (lift(&c.v), lift(&c.a), lift(&rng.vec(n, 1.0)));
        part.compute_base(model, &lift(&c.q), &v, &a, &fext, &l);
        // Coordinates in a scrambled order, so that each along-pass follows another's.
        for i in (0..n).map(|k| (7 * k + 3) % n) {
            let mut q = lift(&c.q);
            q[i].eps = 1.0;
            whole.compute(model, &q, &v, &a, &fext, &l);
            part.compute_along(model, &q, &alongs[i]);
            for k in 0..n {
                for (name, x, y) in
                    [("dq", whole.dq[k], part.dq[k]), ("dv", whole.dv[k], part.dv[k]), ("da", whole.da[k], part.da[k])]
                {
                    assert!(
                        x.re.to_bits() == y.re.to_bits() && (x.eps == y.eps),
                        "{name}[{k}] along q_{i}: whole pass {x:?}, along {y:?}"
                    );
                }
            }
        }
    }
}

#[test]
fn a_pass_along_one_coordinate_equals_the_whole_pass_to_the_bit() {
    along_equals_the_whole_pass(&biped(), 61, &["left_sole", "right_sole"]);
    along_equals_the_whole_pass(&reference_model(), 62, &["left_sole", "right_sole"]);
}
