//! `exo-run sweep`: the cases it runs, their order and names, and that it counts what the
//! walks did (a push far beyond what any controller survives falls, the nominal walk does not).

use exo_run::play::PlaySettings;
use exo_run::sweep::{CaseKind, SweepSettings, sweep};

mod common;
use common::flatfoot;

#[test]
fn sweep_runs_every_case_in_order_and_counts_the_falls() {
    let (art, model) = flatfoot();
    let base = PlaySettings { duration: 4.0, ..PlaySettings::default() };
    // CS copies start at 1.5 and 2.5 s in the flat-foot walk: pushes in the middle of a step.
    let settings = SweepSettings {
        push_force: 2000.0,
        push_duration: 0.2,
        push_body: Some("back".into()),
        push_times: vec![2.0],
        mass_scales: vec![0.9],
        threads: 2,
    };
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let progress = |done: usize, total: usize| {
        assert!(done <= total && total == 4);
        calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    };
    let r = sweep(&art, "flatfoot.bin", &model, &base, &settings, &progress).unwrap();
    assert_eq!(calls.into_inner(), 4);
    let kinds: Vec<CaseKind> = r.cases.iter().map(|c| c.kind).collect();
    assert_eq!(
        kinds,
        vec![
            CaseKind::Nominal,
            CaseKind::Push { start_s: 2.0, side: 1.0 },
            CaseKind::Push { start_s: 2.0, side: -1.0 },
            CaseKind::PatientMass { scale: 0.9 },
        ]
    );
    assert_eq!(r.cases[1].name, "push +y at 2.00 s");
    assert!(r.cases[0].walked && r.cases[3].walked, "{:?}", r.cases);
    // 400 N s sideways (2.6 m/s on 155 kg) is a fall, after the push started.
    for c in &r.cases[1..3] {
        assert!(!c.walked && c.fell_at_s.is_some_and(|t| t > 2.0), "{c:?}");
    }
    assert_eq!((r.pushes_walked, r.pushes, r.masses_walked, r.masses), (0, 2, 1, 1));
    // Bad settings are errors, not panics.
    let bad = SweepSettings { mass_scales: vec![0.0], ..settings.clone() };
    assert!(sweep(&art, "flatfoot.bin", &model, &base, &bad, &|_, _| {}).is_err());
}
