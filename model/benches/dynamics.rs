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

fn benches(c: &mut Criterion) {
    let model = reference_model();
    let mut data = Data::new(&model);
    let (q, v, a) = state(&model);
    let tau: Vec<f64> = (0..model.nv()).map(|i| if i < 6 { 0.0 } else { 10.0 }).collect();
    let mut g = c.benchmark_group(format!("{} (nv = {})", model.name, model.nv()));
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
    g.finish();
}

criterion_group!(dynamics, benches);
criterion_main!(dynamics);
