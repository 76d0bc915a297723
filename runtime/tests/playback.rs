//! Playback of the committed flat-foot gait as a 10 s walk: the segments,
//! continuity at every boundary, the mirrored steps standing on the other
//! foot (forward kinematics of the model), and no allocation per sample.

use exo_model::{Data, forward_kinematics, frame_placement, parse_urdf};
use exo_run::playback::{Playback, PlaybackError};

mod common;
use common::{allocations, flatfoot};

#[test]
fn ten_seconds_of_flatfoot_loop_cs_and_its_mirror() {
    let art = flatfoot().0;
    let pb = Playback::new(art.clone(), 10.0, "flatfoot.bin").unwrap();
    let names: Vec<(&str, bool)> =
        pb.segments().iter().map(|s| (art.domains[s.domain].name.as_str(), s.mirrored)).collect();
    // 0.5 + 1 + 1 + 0.5 s around the cycle: 7 copies of CS fit in 10 s (an odd number).
    assert_eq!(names[..2], [("STARTD", false), ("STARTS", false)]);
    assert_eq!(names[names.len() - 2..], [("STOPS", false), ("STOPD", false)]);
    let copies = &names[2..names.len() - 2];
    assert_eq!(copies.len(), 7);
    for (i, c) in copies.iter().enumerate() {
        assert_eq!(*c, ("CS", i % 2 == 1));
    }
    assert!(pb.duration() <= 10.0 + 1e-12 && pb.duration() > 9.0, "{}", pb.duration());
    assert_eq!(pb.steps(), 2 + 7);
    assert!((pb.step() - 0.15).abs() < 1e-6, "step {}", pb.step());

    // Continuity of q and v at every boundary (2.12e, 2.14).
    let (mut end, mut start) = (pb.reference(), pb.reference());
    for k in 0..pb.segments().len() - 1 {
        pb.sample_segment_into(k, pb.segments()[k].duration, &mut end);
        pb.sample_segment_into(k + 1, 0.0, &mut start);
        let dq = end.q.iter().zip(&start.q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let dv = end.v.iter().zip(&start.v).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(dq < 1e-5 && dv < 1e-4, "boundary {k}→{}: |Δq| {dq}, |Δv| {dv}", k + 1);
        let dc = (0..3).map(|i| (end.com[i] - start.com[i]).abs()).fold(0.0, f64::max);
        assert!(dc < 1e-5, "boundary {k}: CoM jumps by {dc}");
    }
    // The walk ends 7 − 1 = 6 steps further than the artifact's own end.
    let mut r = pb.reference();
    pb.sample_into(pb.duration(), &mut r);
    let art_end = art.knots.last().unwrap().q[0];
    assert!((r.q[0] - (art_end + 6.0 * pb.step())).abs() < 1e-9, "end x {}", r.q[0]);
}

#[test]
fn a_mirrored_step_stands_still_on_the_other_foot() {
    let art = flatfoot().0;
    let model = parse_urdf(&art.model_urdf, "flatfoot.bin", exo_model::BaseKind::Floating).unwrap();
    let pb = Playback::new(art.clone(), 10.0, "flatfoot.bin").unwrap();
    let mut data = Data::new(&model);
    let mut r = pb.reference();
    for (k, seg) in pb.segments().iter().enumerate().filter(|(_, s)| art.domains[s.domain].cyclic) {
        let mut first: Option<[f64; 3]> = None;
        for i in 0..=20 {
            pb.sample_segment_into(k, seg.duration * i as f64 / 20.0, &mut r);
            assert_eq!(r.contacts.len(), 1);
            let frame = &art.contact_frames[r.contacts[0]];
            assert_eq!(frame.starts_with("right"), seg.mirrored, "segment {k}: support {frame}");
            forward_kinematics(&model, &mut data, &r.q);
            let p = frame_placement(&model, &data, model.frame_id(frame).unwrap()).trans.0;
            assert!(p[2].abs() < 1e-3, "segment {k}: support sole at z = {}", p[2]);
            let f = *first.get_or_insert(p);
            let moved = (0..3).map(|j| (p[j] - f[j]).abs()).fold(0.0, f64::max);
            assert!(moved < 1e-3, "segment {k}: support sole moves by {moved} m");
            // On its footprint, inside the segment's support polygon.
            let poly = pb.support_polygon(k);
            let (xs, ys): (Vec<f64>, Vec<f64>) = poly.iter().map(|v| (v[0], v[1])).unzip();
            let inside = |v: f64, a: &[f64]| {
                v >= a.iter().cloned().fold(f64::INFINITY, f64::min) - 1e-6
                    && v <= a.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + 1e-6
            };
            assert!(inside(p[0], &xs) && inside(p[1], &ys), "segment {k}: sole at {p:?}, polygon {poly:?}");
            // And the CoP inside it too.
            assert!(inside(r.cop[0], &xs) && inside(r.cop[1], &ys), "segment {k}: CoP {:?}", r.cop);
        }
    }
}

#[test]
fn sampling_allocates_nothing() {
    let pb = Playback::new(flatfoot().0, 10.0, "flatfoot.bin").unwrap();
    let mut r = pb.reference();
    pb.sample_into(0.0, &mut r);
    let before = allocations();
    let mut sum = 0.0;
    for i in 0..=10_000 {
        pb.sample_into(pb.duration() * i as f64 / 10_000.0, &mut r);
        sum += r.q[0];
    }
    assert_eq!(allocations() - before, 0);
    assert!(sum.is_finite());
}

#[test]
fn short_durations_and_bad_input() {
    // Less room than one cycle: one copy of CS, the walk is longer than asked.
    let pb = Playback::new(flatfoot().0, 1.0, "flatfoot.bin").unwrap();
    assert_eq!(pb.segments().len(), 5);
    assert!(matches!(Playback::new(flatfoot().0, f64::NAN, "x"), Err(PlaybackError::BadDuration(_))));
    let mut art = flatfoot().0;
    for d in &mut art.domains {
        d.cyclic = false;
    }
    let err = Playback::new(art, 10.0, "flat.bin").unwrap_err();
    assert!(err.to_string().contains("flat.bin") && err.to_string().contains("STARTD"), "{err}");
    // Sampling outside the walk clamps; NaN samples the start.
    let pb = Playback::new(flatfoot().0, 10.0, "flatfoot.bin").unwrap();
    let mut r = pb.reference();
    pb.sample_into(f64::NAN, &mut r);
    assert_eq!(r.t, 0.0);
    pb.sample_into(1e9, &mut r);
    assert_eq!(r.t, pb.duration());
}
