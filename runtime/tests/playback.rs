//! Playback of the committed flat-foot gait as a 10 s walk: the segments,
//! continuity at every boundary, the mirrored steps standing on the other
//! foot (forward kinematics of the model), and no allocation per sample; a
//! cycle of several cyclic domains (the foot-rolling [CD, CS] of thesis
//! §2.2.3), built by splitting the flat-foot CS and from synthetic artifacts.

use exo_model::artifact::testing::{SyntheticSpec, poly, split_domain, synthetic};
use exo_model::artifact::{Artifact, ContactKind};
use exo_model::spatial::Vec3;
use exo_model::{Data, Model, forward_kinematics, frame_placement, parse_urdf};
use exo_run::play::feet_of;
use exo_run::playback::{Playback, PlaybackError};

mod common;
use common::{allocations, flatfoot};

/// Continuity of q, v and the CoM at every boundary of the walk (2.12c)–(2.14), (2.12e):
/// the end of each segment against the start of the next, both sampled exactly.
fn assert_continuous(pb: &Playback, what: &str) {
    let (mut end, mut start) = (pb.reference(), pb.reference());
    for k in 0..pb.segments().len() - 1 {
        pb.sample_segment_into(k, pb.segments()[k].duration, &mut end);
        pb.sample_segment_into(k + 1, 0.0, &mut start);
        let dq = end.q.iter().zip(&start.q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let dv = end.v.iter().zip(&start.v).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(dq < 1e-5 && dv < 1e-4, "{what}: boundary {k}→{}: |Δq| {dq}, |Δv| {dv}", k + 1);
        let dc = (0..3).map(|i| (end.com[i] - start.com[i]).abs()).fold(0.0, f64::max);
        assert!(dc < 1e-5, "{what}: boundary {k}: CoM jumps by {dc}");
    }
}

/// Every contact of every segment, by forward kinematics of the model at 21 instants of the
/// segment: the contact point (sole origin when flat, edge centre on an edge, §2.2.3) is on the
/// ground and still; a flat sole is level; an edge stays horizontal (the sole's y axis). Also
/// the support sole of a single support is inside the segment's support polygon and so is
/// the CoP. Returns the largest pitch of an edge contact's sole seen (rad).
fn assert_contacts_hold(art: &Artifact, model: &Model, pb: &Playback, what: &str) -> f64 {
    let mut model = model.clone();
    let feet = feet_of(art, what, &mut model).unwrap();
    let model = &model;
    let mut data = Data::new(model);
    let mut r = pb.reference();
    let mut max_pitch: f64 = 0.0;
    for (k, seg) in pb.segments().iter().enumerate() {
        let mut first: Vec<Option<[f64; 3]>> = vec![None; art.contact_frames.len()];
        for i in 0..=20 {
            pb.sample_segment_into(k, seg.duration * i as f64 / 20.0, &mut r);
            assert_eq!(r.contacts.len(), r.contact_kinds.len());
            assert_eq!(r.contacts.len(), art.domains[seg.domain].contacts.len());
            forward_kinematics(model, &mut data, &r.q);
            for (&c, &kind) in r.contacts.iter().zip(&r.contact_kinds) {
                let frame = &art.contact_frames[c];
                let sole = frame_placement(model, &data, model.frame_id(frame).unwrap());
                let p = sole.act_point(&Vec3(kind.point(feet[c].length))).0;
                let where_ =
                    format!("{what}: segment {k} ({}) t {i}/20, {frame} {kind:?}", art.domains[seg.domain].name);
                assert!(p[2].abs() < 1e-3, "{where_}: contact point at z = {}", p[2]);
                let f = *first[c].get_or_insert(p);
                let moved = (0..3).map(|j| (p[j] - f[j]).abs()).fold(0.0, f64::max);
                assert!(moved < 1e-3, "{where_}: contact point moves by {moved} m");
                let rot = &sole.rot.0;
                // Row 2 of R: the z components of the sole's axes.
                assert!(rot[2][1].abs() < 1e-3, "{where_}: sole y axis tilted, z = {}", rot[2][1]);
                if kind == ContactKind::Flat {
                    assert!(rot[2][0].abs() < 1e-3, "{where_}: flat sole pitched, x axis z = {}", rot[2][0]);
                } else {
                    max_pitch = max_pitch.max(rot[2][0].abs().asin());
                }
            }
            if r.contacts.len() == 1 {
                let frame = &art.contact_frames[r.contacts[0]];
                let p = frame_placement(model, &data, model.frame_id(frame).unwrap()).trans.0;
                let poly = pb.support_polygon(k);
                let (xs, ys): (Vec<f64>, Vec<f64>) = poly.iter().map(|v| (v[0], v[1])).unzip();
                let inside = |v: f64, a: &[f64]| {
                    v >= a.iter().cloned().fold(f64::INFINITY, f64::min) - 1e-6
                        && v <= a.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + 1e-6
                };
                assert!(inside(p[0], &xs) && inside(p[1], &ys), "{what}: segment {k}: sole at {p:?}, polygon {poly:?}");
                assert!(inside(r.cop[0], &xs) && inside(r.cop[1], &ys), "{what}: segment {k}: CoP {:?}", r.cop);
            }
        }
    }
    max_pitch
}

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

    assert_eq!(pb.cyclic_domains(), 2..3);
    // Continuity of q and v at every boundary (2.12e, 2.14).
    assert_continuous(&pb, "flatfoot");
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
    let mut r = pb.reference();
    for (k, seg) in pb.segments().iter().enumerate().filter(|(_, s)| art.domains[s.domain].cyclic) {
        pb.sample_segment_into(k, 0.5 * seg.duration, &mut r);
        assert_eq!(r.contacts.len(), 1);
        let frame = &art.contact_frames[r.contacts[0]];
        assert_eq!(frame.starts_with("right"), seg.mirrored, "segment {k}: support {frame}");
        assert_eq!(r.contact_kinds, [ContactKind::Flat]);
    }
    // Every contact of every segment on the ground, still and flat (forward kinematics).
    assert_contacts_hold(&art, &model, &pb, "flatfoot.bin");
}

/// The flat-foot gait with CS split at its 3rd mesh knot (0.2 s) into two cyclic domains
/// `CSa`, `CSb`: the same trajectory, its cycle now a run of two domains.
fn flatfoot_split() -> Artifact {
    let art = flatfoot().0;
    let cs = art.domains.iter().position(|d| d.name == "CS").unwrap();
    split_domain(&art, cs, 2, ["CSa", "CSb"]).unwrap()
}

#[test]
fn a_cycle_of_two_cyclic_domains_plays_the_walk_of_the_one_it_was_split_from() {
    let art = flatfoot().0;
    let model = parse_urdf(&art.model_urdf, "flatfoot.bin", exo_model::BaseKind::Floating).unwrap();
    let mut split = flatfoot_split();
    // The first part of the run on the toe edge: the kind follows the contact, mirrored or not.
    let csa = split.domains.iter().position(|d| d.name == "CSa").unwrap();
    split.domains[csa].contacts[0].kind = ContactKind::ToeEdge;
    let one = Playback::new(art.clone(), 10.0, "flatfoot.bin").unwrap();
    let two = Playback::new(split.clone(), 10.0, "split.bin").unwrap();
    assert_eq!(two.cyclic_domains(), 2..4);
    let names: Vec<(&str, bool)> =
        two.segments().iter().map(|s| (split.domains[s.domain].name.as_str(), s.mirrored)).collect();
    assert_eq!(names.len(), 2 + 2 * 7 + 2, "{names:?}");
    for i in 0..7 {
        assert_eq!(names[2 + 2 * i..4 + 2 * i], [("CSa", i % 2 == 1), ("CSb", i % 2 == 1)], "{names:?}");
    }
    // The copies are moved by the same step, read across the run (2.12e).
    assert!((two.step() - one.step()).abs() < 1e-12, "{} vs {}", two.step(), one.step());
    assert_eq!(two.duration(), one.duration());
    assert_eq!(two.steps(), 2 + 2 * 7, "single-support segments, CSa and CSb each count");
    // Sample for sample the same walk.
    let (mut a, mut b) = (one.reference(), two.reference());
    let mut worst: f64 = 0.0;
    for i in 0..=9500 {
        let t = one.duration() * i as f64 / 9500.0;
        one.sample_into(t, &mut a);
        two.sample_into(t, &mut b);
        let d = a.q.iter().zip(&b.q).chain(a.v.iter().zip(&b.v)).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        worst = worst.max(d).max((a.com[0] - b.com[0]).abs()).max((a.cop[0] - b.cop[0]).abs());
        assert_eq!(
            split.contact_frames[b.contacts[0]], art.contact_frames[a.contacts[0]],
            "t = {t}: the same support foot"
        );
        let expected = if split.domains[b.domain].name == "CSa" { ContactKind::ToeEdge } else { ContactKind::Flat };
        assert_eq!(b.contact_kinds[0], expected, "t = {t}");
    }
    assert!(worst < 1e-9, "largest difference {worst}");
    assert_continuous(&two, "split");
    // Forward kinematics across the run and its mirrored copies: the support stands still
    // (with the kinds restored to flat: the flat-foot CS does not roll).
    split.domains[csa].contacts[0].kind = ContactKind::Flat;
    let two = Playback::new(split.clone(), 10.0, "split.bin").unwrap();
    assert_contacts_hold(&split, &model, &two, "split.bin");
}

/// Three synthetic domains D0, D1, D2 with the cyclic run [D1, D2] (mirror map on D2 only).
fn synthetic_run() -> (SyntheticSpec, Artifact) {
    let spec = SyntheticSpec::default();
    let mut art = synthetic(&spec);
    art.domains[1].cyclic = true;
    (spec, art)
}

#[test]
fn a_synthetic_run_of_two_cyclic_domains_is_copied_mirrored_and_moved() {
    let (spec, art) = synthetic_run();
    let pb = Playback::new(art.clone(), 10.0, "synthetic").unwrap();
    assert_eq!(pb.cyclic_domains(), 1..3);
    // D0 (0.5 s), then copies of the 1.7 s run: floor(9.5 / 1.7) = 5, odd; no stop domain.
    let segs = pb.segments();
    assert_eq!(segs.len(), 1 + 2 * 5);
    // The step across the run: q_0 at the end of D2 minus q_0 at the start of D1 (the mirror
    // map keeps coordinate 0), from the polynomial itself.
    let step = poly(&spec.q_coeffs[0], 2.2, 0) - poly(&spec.q_coeffs[0], 0.5, 0);
    assert!((pb.step() - step).abs() < 1e-12, "{} vs {step}", pb.step());
    let mut t = 0.5;
    for i in 0..5 {
        for (j, d) in [1, 2].into_iter().enumerate() {
            let s = segs[1 + 2 * i + j];
            assert_eq!((s.domain, s.mirrored), (d, i % 2 == 1), "copy {i}");
            assert!((s.start - t).abs() < 1e-12 && (s.x_offset - step * i as f64).abs() < 1e-12, "{s:?}");
            t += s.duration;
        }
    }
    // A mirrored copy of D1 (single support on left_sole) stands on right_sole, kind kept;
    // its q is the mirror map of the artifact's, moved by the step.
    let mut r = pb.reference();
    pb.sample_segment_into(3, 0.25, &mut r);
    assert!(r.mirrored && r.domain == 1);
    assert_eq!((r.contacts.as_slice(), r.contact_kinds.as_slice()), ([1].as_slice(), [ContactKind::Flat].as_slice()));
    let m = art.domains[2].mirror.as_ref().unwrap();
    let tq = 0.5 + 0.25;
    for i in 0..8 {
        let expected = m.sign[i] * poly(&spec.q_coeffs[m.perm[i]], tq, 0) + if i == 0 { step } else { 0.0 };
        assert!((r.q[i] - expected).abs() < 1e-9, "q[{i}] = {} vs {expected}", r.q[i]);
    }
}

#[test]
fn cyclic_domains_must_be_consecutive_and_mirrored() {
    let (_, mut art) = synthetic_run();
    art.domains[1].cyclic = false;
    art.domains[0].cyclic = true;
    let err = Playback::new(art, 10.0, "gap.bin").unwrap_err();
    assert!(matches!(err, PlaybackError::CyclicDomainsNotConsecutive { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("gap.bin") && msg.contains("D0, D2"), "{msg}");
    let (_, mut art) = synthetic_run();
    art.domains[2].mirror = None;
    let err = Playback::new(art, 10.0, "nomirror.bin").unwrap_err();
    assert!(matches!(err, PlaybackError::NoMirror { .. }), "{err:?}");
    assert!(err.to_string().contains("nomirror.bin") && err.to_string().contains("[D1, D2]"), "{err}");
    // Two different maps in one run.
    let (_, mut art) = synthetic_run();
    let mut other = art.domains[2].mirror.clone().unwrap();
    other.sign[1] = -other.sign[1];
    art.domains[1].mirror = Some(other);
    let err = Playback::new(art, 10.0, "two.bin").unwrap_err();
    assert!(matches!(err, PlaybackError::BadMirror { .. }) && err.to_string().contains("`D2`"), "{err}");
}

#[test]
fn sampling_allocates_nothing() {
    // The flat-foot walk, and the foot-rolling one (two contacts and their kinds in CD).
    for (art, what) in [(flatfoot().0, "flatfoot.bin"), (common::footrolling().0, "footrolling.bin")] {
        let pb = Playback::new(art, 10.0, what).unwrap();
        let mut r = pb.reference();
        pb.sample_into(0.0, &mut r);
        let before = allocations();
        let mut sum = 0.0;
        for i in 0..=10_000 {
            pb.sample_into(pb.duration() * i as f64 / 10_000.0, &mut r);
            sum += r.q[0] + r.contact_kinds.len() as f64;
        }
        assert_eq!(allocations() - before, 0, "{what}");
        assert!(sum.is_finite());
    }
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

#[test]
fn the_footrolling_walk_loops_cd_and_cs_and_its_feet_roll_on_their_edges() {
    // generated/footrolling.bin (thesis §2.2.3): STARTD, STARTS, copies of the cyclic run
    // [CD, CS] alternately mirrored, STOPCD, STOPS, STOPD.
    let (art, model) = common::footrolling();
    let pb = Playback::new(art.clone(), 10.0, "footrolling.bin").unwrap();
    let names: Vec<(&str, bool)> =
        pb.segments().iter().map(|s| (art.domains[s.domain].name.as_str(), s.mirrored)).collect();
    eprintln!("{names:?}, step {} m, {} s", pb.step(), pb.duration());
    assert_eq!(names[..2], [("STARTD", false), ("STARTS", false)]);
    assert_eq!(names[names.len() - 3..], [("STOPCD", false), ("STOPS", false), ("STOPD", false)]);
    let copies = &names[2..names.len() - 3];
    // 0.4 + 0.81 + 0.23 + 0.81 + 0.4 s around the 1.04 s cycle: 7 copies fit in 10 s.
    assert_eq!(copies.len(), 2 * 7, "{names:?}");
    for (i, pair) in copies.chunks(2).enumerate() {
        assert_eq!(pair, [("CD", i % 2 == 1), ("CS", i % 2 == 1)], "copy {i}");
    }
    assert_eq!(pb.steps(), 2 + 7);
    assert!((pb.step() - 0.40).abs() < 0.02, "step {} m", pb.step());
    assert_continuous(&pb, "footrolling");
    // In every CD the trailing foot is on its toe and the leading one on its heel, the
    // trailing one being the stance foot of the single support before (mirrored or not).
    let mut r = pb.reference();
    for (k, seg) in pb.segments().iter().enumerate().filter(|(_, s)| art.domains[s.domain].name.ends_with("CD")) {
        pb.sample_segment_into(k, 0.5 * seg.duration, &mut r);
        assert_eq!(r.contact_kinds, [ContactKind::ToeEdge, ContactKind::HeelEdge], "segment {k}");
        let mut before = pb.reference();
        pb.sample_segment_into(k - 1, 0.5 * pb.segments()[k - 1].duration, &mut before);
        assert_eq!(before.contacts, [r.contacts[0]], "segment {k}: the trailing foot stood in the step before");
        // The reference CoP stays in the support polygon, the hull of the two edges.
        let poly = pb.support_polygon(k);
        for i in 0..=10 {
            pb.sample_segment_into(k, seg.duration * i as f64 / 10.0, &mut r);
            let p = r.cop;
            let n = poly.len();
            let sides: Vec<f64> = (0..n)
                .map(|j| {
                    let (a, b) = (poly[j], poly[(j + 1) % n]);
                    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
                    ((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])) / len
                })
                .collect();
            let inside = sides.iter().all(|&d| d >= -1e-3) || sides.iter().all(|&d| d <= 1e-3);
            assert!(inside, "segment {k}: CoP {p:?} outside the polygon {poly:?} ({sides:?})");
        }
    }
    // Forward kinematics: every contact point still on the ground, edges horizontal, flat soles
    // level; the feet do roll (their pitch in CD is far from flat).
    let pitch = assert_contacts_hold(&art, &model, &pb, "footrolling.bin");
    eprintln!("largest pitch of a rolling sole: {pitch} rad");
    assert!(pitch > 0.05, "the edge contacts do not roll: {pitch} rad");
    // The walk ends 7 − 1 = 6 cycles further than the artifact's own end.
    pb.sample_into(pb.duration(), &mut r);
    let art_end = art.knots.last().unwrap().q[0];
    assert!((r.q[0] - (art_end + 6.0 * pb.step())).abs() < 1e-9, "end x {}", r.q[0]);
}

/// The local frame of thesis §2.1.1 (`LocalFrame`, `Reference::move_by`): a reference of the
/// plan moved by a rigid motion of the ground is the plan moved rigidly. At instants of both
/// gaits, forward kinematics of the moved (q, v, a) puts both soles, their velocities and
/// accelerations, the CoM and its velocity where the motion puts those of the plan, and the
/// moved CoM, CoP and DCM fields are those points moved: the base yaw shifted and the base's
/// roll, pitch and yaw rates kept is the whole rotation. `between` takes a footprint onto
/// another, and `inverse` and `after` compose to the identity.
#[test]
fn a_reference_moved_into_a_local_frame_is_the_plan_moved_rigidly() {
    use exo_model::{
        ReferenceFrame, center_of_mass, center_of_mass_velocity, forward_kinematics_acceleration,
        frame_classical_acceleration, frame_velocity,
    };
    use exo_run::playback::LocalFrame;
    let frame = LocalFrame::between([0.3, -0.12, 0.01], [12.5, 3.25, 0.71]).unwrap();
    let moved = frame.footprint([0.3, -0.12, 0.01]);
    for (a, b) in moved.iter().zip([12.5, 3.25, 0.71]) {
        assert!((a - b).abs() < 1e-12, "between: {moved:?}");
    }
    let id = frame.inverse().after(&frame);
    assert!(id.yaw.abs() < 1e-15 && id.translation.iter().all(|x| x.abs() < 1e-12), "{id:?}");
    let back = frame.after(&frame.inverse()).point([4.0, -2.0]);
    assert!((back[0] - 4.0).abs() < 1e-12 && (back[1] + 2.0).abs() < 1e-12);
    assert_eq!(LocalFrame::between([f64::NAN, 0.0, 0.0], [0.0; 3]), None);
    // A turn past ±π is wrapped.
    assert!(
        (LocalFrame::between([0.0, 0.0, 3.0], [0.0, 0.0, -3.0]).unwrap().yaw - (2.0 * std::f64::consts::PI - 6.0))
            .abs()
            < 1e-12
    );

    for (art, model, what) in
        [(flatfoot(), "flatfoot.bin"), (common::footrolling(), "footrolling.bin")].map(|((a, m), w)| (a, m, w))
    {
        let pb = Playback::new(art, 10.0, what).unwrap();
        let soles: Vec<_> = pb.artifact().contact_frames.iter().map(|f| model.frame_id(f).unwrap()).collect();
        let (mut plan, mut moved) = (pb.reference(), pb.reference());
        let (mut dp, mut dm) = (Data::new(&model), Data::new(&model));
        for i in 0..40 {
            let t = pb.duration() * (i as f64 + 0.5) / 40.0;
            pb.sample_into(t, &mut plan);
            pb.sample_into(t, &mut moved);
            moved.move_by(&frame);
            let before = allocations();
            moved.move_by(&LocalFrame::IDENTITY);
            assert_eq!(allocations(), before);
            forward_kinematics_acceleration(&model, &mut dp, &plan.q, &plan.v, &plan.a);
            forward_kinematics_acceleration(&model, &mut dm, &moved.q, &moved.v, &moved.a);
            let close = |a: [f64; 2], b: [f64; 2], tol: f64, x: &str| {
                let e = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
                assert!(e < tol, "{what} t = {t:.3}: {x}: {a:?} against {b:?}");
            };
            for &s in &soles {
                let (xp, xm) = (frame_placement(&model, &dp, s), frame_placement(&model, &dm, s));
                let yaw = |x: &exo_model::spatial::Transform<f64>| x.rot.0[1][0].atan2(x.rot.0[0][0]);
                let f = frame.footprint([xp.trans.0[0], xp.trans.0[1], yaw(&xp)]);
                close([f[0], f[1]], [xm.trans.0[0], xm.trans.0[1]], 1e-9, "sole position");
                assert!((xp.trans.0[2] - xm.trans.0[2]).abs() < 1e-12, "{what}: sole height");
                assert!((f[2] - yaw(&xm)).abs() < 1e-9, "{what} t = {t:.3}: sole yaw {} against {}", f[2], yaw(&xm));
                let (rp, rm) = (xp.rot.to_rpy(), xm.rot.to_rpy());
                assert!((rp[0] - rm[0]).abs() < 1e-9 && (rp[1] - rm[1]).abs() < 1e-9, "{what}: sole roll, pitch");
                let lwa = ReferenceFrame::LocalWorldAligned;
                let pairs = [
                    (frame_velocity(&model, &dp, s, lwa), frame_velocity(&model, &dm, s, lwa), "velocity"),
                    (
                        frame_classical_acceleration(&model, &dp, s, lwa),
                        frame_classical_acceleration(&model, &dm, s, lwa),
                        "acceleration",
                    ),
                ];
                for (mp, mm, name) in pairs {
                    for (p, m) in [(mp.lin.0, mm.lin.0), (mp.ang.0, mm.ang.0)] {
                        close(frame.vector([p[0], p[1]]), [m[0], m[1]], 1e-8, name);
                        assert!((p[2] - m[2]).abs() < 1e-8, "{what} t = {t:.3}: sole {name} z");
                    }
                }
            }
            let (cp, cm) = (center_of_mass(&model, &mut dp).0, center_of_mass(&model, &mut dm).0);
            close(frame.point([cp[0], cp[1]]), [cm[0], cm[1]], 1e-9, "CoM by kinematics");
            close(frame.point([plan.com[0], plan.com[1]]), [moved.com[0], moved.com[1]], 1e-12, "CoM field");
            let (vp, vm) = (center_of_mass_velocity(&model, &mut dp).0, center_of_mass_velocity(&model, &mut dm).0);
            close(frame.vector([vp[0], vp[1]]), [vm[0], vm[1]], 1e-8, "CoM velocity by kinematics");
            close(frame.vector([plan.com_vel[0], plan.com_vel[1]]), [moved.com_vel[0], moved.com_vel[1]], 1e-12, "ċ");
            close(frame.vector([plan.com_acc[0], plan.com_acc[1]]), [moved.com_acc[0], moved.com_acc[1]], 1e-12, "c̈");
            close(frame.point(plan.cop), moved.cop, 1e-12, "CoP");
            close(frame.point(plan.dcm), moved.dcm, 1e-12, "DCM");
            assert_eq!(plan.q[6..], moved.q[6..], "{what}: joints");
            assert_eq!(plan.tau, moved.tau);
            assert_eq!(plan.contacts, moved.contacts);
        }
    }
}
