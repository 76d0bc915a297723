//! Criterion benchmarks of the rigid-body algorithms on the reference
//! patient + exoskeleton model (`problems/atalante/`).
//!
//! `cargo bench -p exo-model --bench dynamics`

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use exo_model::*;

fn reference_model() -> Model {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../problems/atalante/atalante_patient.urdf");
    load_urdf(&path, BaseKind::Floating).unwrap_or_else(|e| panic!("benchmark needs the reference model: {e}"))
}

fn state(model: &Model) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = model.nv();
    let f = |k: usize, s: f64| (0..n).map(|i| s * ((i * 7 + k) as f64 * 0.37).sin()).collect::<Vec<_>>();
    (f(1, 0.4), f(2, 1.0), f(3, 2.0))
}

fn lift(x: &[f64]) -> Vec<num_dual::HyperDual64> {
    x.iter().map(|&x| num_dual::HyperDual64::from(x)).collect()
}

/// Coordinate `k` of the stacked `(q, v)`.
fn slot<'a>(
    q: &'a mut [num_dual::HyperDual64],
    v: &'a mut [num_dual::HyperDual64],
    k: usize,
) -> &'a mut num_dual::HyperDual64 {
    if k < q.len() { &mut q[k] } else { &mut v[k - q.len()] }
}

fn benches(c: &mut Criterion) {
    let model = reference_model();
    let mut data = Data::new(&model);
    let (q, v, a) = state(&model);
    let tau: Vec<f64> = (0..model.nv()).map(|i| if i < 6 { 0.0 } else { 10.0 }).collect();
    let mut g = c.benchmark_group(format!("{} (nv = {})", model.name, model.nv()));
    g.bench_function("forward_kinematics", |b| {
        b.iter(|| {
            forward_kinematics(&model, &mut data, &q);
            black_box(data.o_x_i[model.joints.len() - 1].trans.0[0])
        })
    });
    g.bench_function("rnea", |b| b.iter(|| black_box(rnea(&model, &mut data, &q, &v, &a, &[])[0])));
    g.bench_function("crba", |b| b.iter(|| black_box(crba(&model, &mut data, &q)[(0, 0)])));
    g.bench_function("forward_dynamics", |b| {
        b.iter(|| black_box(forward_dynamics(&model, &mut data, &q, &v, &tau, &[]).unwrap()[0]))
    });
    let mut aba = Aba::new(&model);
    g.bench_function("aba", |b| b.iter(|| black_box(aba.compute(&model, &q, &v, &tau, &[]).unwrap()[0])));
    g.bench_function("all_frame_jacobians", |b| {
        b.iter(|| {
            forward_kinematics(&model, &mut data, &q);
            let mut s = 0.0;
            for f in 0..model.frames.len() {
                s += frame_jacobian(&model, &mut data, f, ReferenceFrame::LocalWorldAligned)[(0, 6)];
            }
            black_box(s)
        })
    });
    let sole = model.frames.iter().position(|f| f.name.contains("sole")).unwrap_or(0);
    let fext = [ExternalWrench {
        frame: sole,
        wrench: spatial::Force { lin: spatial::Vec3([10.0, 5.0, 800.0]), ang: spatial::Vec3([1.0, 2.0, 0.5]) },
    }];
    let mut d = RneaDerivatives::new(&model, 2);
    g.bench_function("rnea_derivatives (dual, q and v)", |b| {
        b.iter(|| {
            d.compute(&model, &q, &v, &a, &fext);
            black_box(d.dtau_dq[(0, 0)])
        })
    });
    let mut analytical = AnalyticalRneaDerivatives::new(&model);
    g.bench_function("rnea_derivatives (analytical, q, v and a)", |b| {
        b.iter(|| {
            analytical.compute(&model, &q, &v, &a, &fext);
            black_box(analytical.dtau_dq[(0, 0)])
        })
    });
    // Second derivatives of τ along the 15 curving coordinates (all but the base translation): one
    // Dual64 pass of the analytical derivatives per coordinate, or of the λ-projected ones (what
    // the optimizer's Hessian does).
    // (Vector duals, `DualSVec64<8>` over 8 coordinates at a time, measured 1.07 ms against
    // 0.63 ms for these 15 passes: their derivative parts are optional matrices.)
    let curving: Vec<usize> = (3..model.nv()).collect();
    let lift1 = |x: &[f64]| x.iter().map(|&x| num_dual::Dual64::from(x)).collect::<Vec<_>>();
    let fext1: Vec<ExternalWrench<num_dual::Dual64>> = fext
        .iter()
        .map(|e| ExternalWrench {
            frame: e.frame,
            wrench: spatial::Force { lin: spatial::Vec3::lift(&e.wrench.lin), ang: spatial::Vec3::lift(&e.wrench.ang) },
        })
        .collect();
    let mut second1 = AnalyticalRneaDerivatives::<num_dual::Dual64>::new(&model);
    g.bench_function("rnea second derivatives (Dual64 pass per coordinate, 15)", |b| {
        let (mut qd, vd, ad) = (lift1(&q), lift1(&v), lift1(&a));
        b.iter(|| {
            let mut s = 0.0;
            for &c in &curving {
                qd[c].eps = 1.0;
                second1.compute(&model, &qd, &vd, &ad, &fext1);
                qd[c].eps = 0.0;
                s += second1.dtau_dq[(7, 8)].eps;
            }
            black_box(s)
        })
    });
    let mut projected1 = ProjectedRneaDerivatives::<num_dual::Dual64>::new(&model);
    g.bench_function("rnea second derivatives (projected Dual64 pass per coordinate, 15)", |b| {
        let (mut qd, vd, ad) = (lift1(&q), lift1(&v), lift1(&a));
        let lambda = lift1(&tau);
        b.iter(|| {
            let mut s = 0.0;
            for &c in &curving {
                qd[c].eps = 1.0;
                projected1.compute(&model, &qd, &vd, &ad, &fext1, &lambda);
                qd[c].eps = 0.0;
                s += projected1.dq[8].eps;
            }
            black_box(s)
        })
    });
    // The same columns, the optimizer's way: one pass with no seed, then per coordinate only the
    // joints it moves (`compute_base`, `compute_along`; the same bits).
    let alongs: Vec<exo_model::projected_rnea_derivatives::Along> = curving
        .iter()
        .map(|&c| {
            let j = model.joints.iter().position(|j| j.idx == c).expect("a joint per coordinate");
            exo_model::projected_rnea_derivatives::Along::new(&model, j)
        })
        .collect();
    let mut projected2 = ProjectedRneaDerivatives::<num_dual::Dual64>::new(&model);
    g.bench_function("rnea second derivatives (projected, base pass + along each coordinate, 15)", |b| {
        let (mut qd, vd, ad) = (lift1(&q), lift1(&v), lift1(&a));
        let lambda = lift1(&tau);
        b.iter(|| {
            let mut s = 0.0;
            projected2.compute_base(&model, &qd, &vd, &ad, &fext1, &lambda);
            for (&c, along) in curving.iter().zip(&alongs) {
                qd[c].eps = 1.0;
                projected2.compute_along(&model, &qd, along);
                qd[c].eps = 0.0;
                s += projected2.dq[8].eps;
            }
            black_box(s)
        })
    });
    // Second derivatives of a sole's placement and velocity (all weights on) and of the CoM, in
    // closed form, against the hyper-dual passes they replace (one per coupled (q, v) pair).
    let n2 = 2 * model.nv();
    let w = FrameWeights {
        position: spatial::Vec3([0.3, -0.2, 1.0]),
        rotation: spatial::Mat3([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [0.7, 0.8, 0.9]]),
        linear_velocity: spatial::Vec3([0.5, 0.4, -0.3]),
        angular_velocity: spatial::Vec3([-0.2, 0.6, 0.1]),
    };
    let mut kh = KinematicsHessian::new(&model);
    let mut h = vec![0.0; n2 * n2];
    g.bench_function("kinematics_hessian (sole placement and velocity, closed form)", |b| {
        b.iter(|| {
            forward_kinematics_velocity(&model, &mut data, &q, &v);
            h.iter_mut().for_each(|x| *x = 0.0);
            kh.add_frame(&model, &data, &v, sole, &w, &mut h);
            black_box(h[n2 + 1])
        })
    });
    g.bench_function("kinematics_hessian (CoM, closed form)", |b| {
        b.iter(|| {
            forward_kinematics_velocity(&model, &mut data, &q, &v);
            h.iter_mut().for_each(|x| *x = 0.0);
            kh.add_com(&model, &data, &spatial::Vec3([0.0, 0.0, 1.0]), &mut h);
            black_box(h[n2 + 1])
        })
    });
    let mut hd = Data::<num_dual::HyperDual64>::new(&model);
    let body = model.frames[sole].parent.unwrap_or(0);
    let chain: Vec<usize> = model.supports[body].iter().map(|&j| model.joints[j].idx).collect();
    g.bench_function("kinematics_hessian (sole, hyper-dual pass per chain pair)", |b| {
        let nv = model.nv();
        let (mut qh, mut vh) = (lift(&q), lift(&v));
        b.iter(|| {
            let mut s = 0.0;
            for (ai, &i) in chain.iter().enumerate() {
                for &j in &chain[..=ai] {
                    for (first, second) in [(i, j), (i, nv + j), (j, nv + i)] {
                        slot(&mut qh, &mut vh, first).eps1 = 1.0;
                        slot(&mut qh, &mut vh, second).eps2 = 1.0;
                        forward_kinematics_velocity(&model, &mut hd, &qh, &vh);
                        let x = frame_placement(&model, &hd, sole);
                        let vel = frame_velocity(&model, &hd, sole, ReferenceFrame::LocalWorldAligned);
                        s += (x.trans.0[2] + x.rot.0[2][0] + vel.lin.0[0] + vel.ang.0[1]).eps1eps2;
                        for k in [first, second] {
                            let d = slot(&mut qh, &mut vh, k);
                            *d = num_dual::HyperDual64::from(d.re);
                        }
                    }
                }
            }
            black_box(s)
        })
    });
    g.finish();
}

criterion_group!(dynamics, benches);
criterion_main!(dynamics);
