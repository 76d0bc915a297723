//! URDF loading: structure and the errors a user sees for bad files.

mod common;

use exo_model::*;

const LINK: &str =
    r#"<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#;

fn robot(body: &str) -> String {
    format!(r#"<?xml version="1.0"?><robot name="r">{body}</robot>"#)
}

fn err(text: &str) -> String {
    parse_urdf(text, "bad.urdf", BaseKind::Floating).unwrap_err().to_string()
}

#[test]
fn biped_structure() {
    let model = common::biped();
    assert_eq!(model.nq(), 6 + 14);
    assert_eq!(model.nv(), model.nq());
    let names = model.actuated_names();
    assert_eq!(
        &names[..6],
        ["left_hip_roll", "left_hip_yaw", "left_hip_pitch", "left_knee", "left_ankle_pitch", "left_ankle_henke"]
    );
    assert_eq!(names[6], "right_hip_roll");
    // Coordinates: base first, then actuated joints in model order.
    for (k, j) in model.actuated().enumerate() {
        assert_eq!(j.idx, 6 + k);
    }
    let cont = &model.joints[model.joint_id("head_yaw").unwrap()];
    assert!(cont.limits.lower.is_infinite() && cont.limits.upper.is_infinite());
    let knee = &model.joints[model.joint_id("left_knee").unwrap()];
    assert_eq!(
        (knee.limits.lower, knee.limits.upper, knee.limits.effort, knee.limits.velocity),
        (-2.0, 2.0, 130.0, 6.0)
    );
    // Fixed links become frames on their moving ancestor.
    let sole = &model.frames[model.frame_id("left_sole").unwrap()];
    assert_eq!(sole.parent, model.joint_id("left_ankle_henke"));
    let expected_mass = 10.0 + 2.0 * (0..6).map(|k| 1.0 + 0.7 * k as f64).sum::<f64>() + 2.0 * 0.3 + 2.0 + 4.0;
    assert!((model.mass - expected_mass).abs() < 1e-12);
}

#[test]
fn missing_file_names_the_file() {
    let e = load_urdf(std::path::Path::new("/nonexistent/robot.urdf"), BaseKind::Floating).unwrap_err();
    assert!(matches!(e, ModelError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/robot.urdf"), "{e}");
}

#[test]
fn malformed_xml() {
    let e = parse_urdf("<robot name='r'><link name='a'></robot", "bad.urdf", BaseKind::Floating).unwrap_err();
    assert!(matches!(e, ModelError::Malformed { .. }), "{e}");
    assert!(e.to_string().starts_with("bad.urdf: malformed URDF"), "{e}");
}

#[test]
fn unknown_link_in_joint() {
    let t = robot(&format!(
        r#"<link name="a">{LINK}</link><joint name="j" type="revolute"><parent link="a"/><child link="ghost"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#
    ));
    let e = err(&t);
    assert!(e.contains("joint `j`") && e.contains("child link `ghost`"), "{e}");
}

#[test]
fn several_roots() {
    let t = robot(&format!(r#"<link name="a">{LINK}</link><link name="b">{LINK}</link>"#));
    let e = err(&t);
    assert!(e.contains("several root links") && e.contains("\"a\"") && e.contains("\"b\""), "{e}");
}

#[test]
fn cycle() {
    let j = |n: &str, p: &str, c: &str| {
        format!(r#"<joint name="{n}" type="fixed"><parent link="{p}"/><child link="{c}"/></joint>"#)
    };
    // a → b → c → b: c has two parents.
    let t = robot(&format!(
        r#"<link name="a">{LINK}</link><link name="b">{LINK}</link><link name="c">{LINK}</link>{}{}{}"#,
        j("ab", "a", "b"),
        j("bc", "b", "c"),
        j("cb", "c", "b")
    ));
    let e = err(&t);
    assert!(e.contains("link `b` is the child of two joints"), "{e}");
    // b ↔ c detached from the root a: a cycle with no way in.
    let t = robot(&format!(
        r#"<link name="a">{LINK}</link><link name="b">{LINK}</link><link name="c">{LINK}</link>{}{}"#,
        j("bc", "b", "c"),
        j("cb", "c", "b")
    ));
    let e = err(&t);
    assert!(e.contains("kinematic cycle") && e.contains("`b`"), "{e}");
}

#[test]
fn non_positive_mass() {
    let t = robot(
        r#"<link name="a"><inertial><mass value="-2"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>"#,
    );
    let e = err(&t);
    assert!(e.contains("link `a`") && e.contains("non-positive mass -2"), "{e}");
}

#[test]
fn non_positive_definite_inertia() {
    let t = robot(
        r#"<link name="a"><inertial><mass value="2"/><inertia ixx="1" ixy="2" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>"#,
    );
    let e = err(&t);
    assert!(e.contains("link `a`: invalid <inertia> tensor") && e.contains("-1.000e0 is negative"), "{e}");
}

#[test]
fn bad_joints() {
    let t = robot(&format!(
        r#"<link name="a">{LINK}</link><link name="b">{LINK}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#
    ));
    assert!(err(&t).contains("joint `j`: zero or non-finite <axis>"));
    let t = robot(&format!(
        r#"<link name="a">{LINK}</link><link name="b">{LINK}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="1" upper="-1" effort="1" velocity="1"/></joint>"#
    ));
    assert!(err(&t).contains("joint `j`: <limit> lower 1 is above upper -1"));
    let t = robot(&format!(
        r#"<link name="a">{LINK}</link><link name="b">{LINK}</link><joint name="j" type="floating"><parent link="a"/><child link="b"/></joint>"#
    ));
    assert!(err(&t).contains("joint `j`: joint type `floating` is not supported"));
}

/// `<transmission>`: the reflected inertia J N² lands on exactly the declared joints, and M(q)
/// differs from the same robot without transmissions by that diagonal and nothing else (an
/// independent check of CRBA's armature term); RNEA adds armature·a to those joints only.
#[test]
fn transmissions_add_the_reflected_inertia_to_the_mass_matrix_diagonal() {
    let with = common::biped();
    let text = common::biped_urdf();
    let stripped = {
        let mut t = text.clone();
        while let Some(a) = t.find("<transmission") {
            let b = t[a..].find("</transmission>").expect("closed") + a + "</transmission>".len();
            t.replace_range(a..b, "");
        }
        t
    };
    let without = parse_urdf(&stripped, "stripped.urdf", BaseKind::Floating).unwrap();
    for j in with.joints.iter() {
        let expected = common::BIPED_ARMATURE.iter().find(|(n, _)| *n == j.name).map_or(0.0, |(_, a)| *a);
        assert!((j.armature - expected).abs() < 1e-12, "{}: armature {} ≠ {expected}", j.name, j.armature);
    }
    let mut rng = common::Rng::new(3);
    let n = with.nv();
    let q = rng.vec(n, 0.5);
    let a = rng.vec(n, 1.0);
    let v = rng.vec(n, 1.0);
    let (mut d1, mut d2) = (Data::new(&with), Data::new(&without));
    let m1 = crba(&with, &mut d1, &q).clone();
    let m2 = crba(&without, &mut d2, &q).clone();
    let t1 = rnea(&with, &mut d1, &q, &v, &a, &[]).clone();
    let t2 = rnea(&without, &mut d2, &q, &v, &a, &[]).clone();
    for j in with.joints.iter() {
        for k in 0..n {
            let diff = m1[(j.idx, k)] - m2[(j.idx, k)];
            let want = if k == j.idx { j.armature } else { 0.0 };
            assert!((diff - want).abs() < 1e-12, "M[{}, {k}] moved by {diff}, expected {want}", j.name);
        }
        let dt = t1[j.idx] - t2[j.idx];
        assert!((dt - j.armature * a[j.idx]).abs() < 1e-10, "{}: τ moved by {dt}", j.name);
    }
}

#[test]
fn bad_transmissions_are_refused_naming_the_transmission() {
    let body = format!(
        r#"<link name="a">{LINK}</link><link name="b">{LINK}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#
    );
    let with = |t: &str| {
        format!(r#"<?xml version="1.0"?><robot name="r" xmlns:drake="http://drake.mit.edu">{body}{t}</robot>"#)
    };
    let cases = [
        (
            r#"<transmission name="t1"><joint name="nope"/><actuator name="m"><drake:rotor_inertia value="1"/></actuator></transmission>"#,
            "does not have",
        ),
        (
            r#"<transmission name="t2"><actuator name="m"><drake:rotor_inertia value="1"/></actuator></transmission>"#,
            "t2` names no <joint>",
        ),
        (
            r#"<transmission name="t3"><joint name="j"/><actuator name="m"><drake:rotor_inertia value="-1"/></actuator></transmission>"#,
            "negative",
        ),
        (
            r#"<transmission name="t4"><joint name="j"/><actuator name="m"><mechanicalReduction>abc</mechanicalReduction><drake:rotor_inertia value="1"/></actuator></transmission>"#,
            "not a number",
        ),
        (
            r#"<transmission name="t5"><joint name="j"/><actuator name="m"><drake:gear_ratio value="0"/></actuator></transmission>"#,
            "zero",
        ),
        (
            r#"<transmission name="t6"><joint name="j"/><actuator name="m"><drake:rotor_inertia value="NaN"/></actuator></transmission>"#,
            "not finite",
        ),
        (r#"<transmission name="t7"><joint name="j"/><joint name="j"/></transmission>"#, "two joints"),
        (
            r#"<transmission name="t8"><joint name="j"/><actuator name="m"><drake:rotor_inertia/></actuator></transmission>"#,
            "without a `value`",
        ),
        (
            r#"<transmission name="a"><joint name="j"/><actuator name="m"><drake:rotor_inertia value="1"/></actuator></transmission><transmission name="b"><joint name="j"/><actuator name="m"><drake:rotor_inertia value="1"/></actuator></transmission>"#,
            "duplicate transmission for joint name `j`",
        ),
    ];
    for (t, expected) in cases {
        let e = err(&with(t));
        assert!(e.starts_with("bad.urdf: ") && e.contains(expected), "{t}: {e}");
    }
    // The ROS-1 spelling, mechanicalReduction directly under <transmission>, and a transmission
    // without a rotor inertia (adds nothing).
    let ok = with(
        r#"<transmission name="old"><joint name="j"/><mechanicalReduction>50</mechanicalReduction><actuator name="m"><drake:rotor_inertia value="2e-4"/></actuator></transmission>"#,
    );
    let m = parse_urdf(&ok, "ok.urdf", BaseKind::Fixed).unwrap();
    assert!((m.joints[0].armature - 0.5).abs() < 1e-12, "{}", m.joints[0].armature);
    let none = with(
        r#"<transmission name="t"><joint name="j"/><actuator name="m"><mechanicalReduction>50</mechanicalReduction></actuator></transmission>"#,
    );
    assert_eq!(parse_urdf(&none, "ok.urdf", BaseKind::Fixed).unwrap().joints[0].armature, 0.0);
}

/// Mutation fuzzing of the `<transmission>` reader (seeded, so a failure reproduces): bytes of
/// a valid description deleted, duplicated, replaced by XML metacharacters or digits, and
/// truncated; every input either loads or is refused with an error naming the file, never
/// panics, and a loaded one has finite, non-negative armatures.
#[test]
fn mutated_transmissions_never_panic() {
    let base = common::biped_urdf();
    let start = base.find("<transmission").unwrap();
    let mut rng = common::Rng::new(11);
    let alphabet = b"<>/=\"' -.e0123456789:&;x";
    for case in 0..3000 {
        let mut t = base.as_bytes().to_vec();
        for _ in 0..1 + case % 4 {
            if t.len() <= start + 1 {
                break;
            }
            let span = t.len() - start;
            let at = start + ((rng.uniform() * span as f64) as usize).min(span - 1);
            match (rng.uniform() * 4.0) as usize {
                0 => {
                    t.remove(at);
                }
                1 => t.insert(at, t[at]),
                2 => t[at] = alphabet[((rng.uniform() * alphabet.len() as f64) as usize).min(alphabet.len() - 1)],
                _ => t.truncate(at),
            }
        }
        let text = String::from_utf8_lossy(&t);
        let result = std::panic::catch_unwind(|| parse_urdf(&text, "fuzz.urdf", BaseKind::Floating));
        match result {
            Err(_) => panic!("case {case} panicked on:\n{}", &text[start.min(text.len())..]),
            Ok(Ok(m)) => assert!(m.joints.iter().all(|j| j.armature.is_finite() && j.armature >= 0.0)),
            Ok(Err(e)) => assert!(e.to_string().starts_with("fuzz.urdf: "), "{e}"),
        }
    }
}

// ------------------------------------------------- robot descriptions as labs write them --

use common::independent::{self as ind, M3};
use std::collections::HashMap;

/// `<inertial>` with the rotational inertia `R(rpy_t) diag(λ) R(rpy_t)ᵀ` (rotated by the test's
/// own rpy, so that the principal moments are not the diagonal), at `xyz` with `rpy`.
fn inertial_with(m: f64, xyz: [f64; 3], rpy: [f64; 3], lambda: [f64; 3], rpy_t: [f64; 3]) -> String {
    let t = principal(lambda, rpy_t);
    format!(
        r#"<inertial><origin xyz="{} {} {}" rpy="{} {} {}"/><mass value="{m}"/><inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/></inertial>"#,
        xyz[0], xyz[1], xyz[2], rpy[0], rpy[1], rpy[2], t[0][0], t[0][1], t[0][2], t[1][1], t[1][2], t[2][2]
    )
}

fn principal(lambda: [f64; 3], rpy_t: [f64; 3]) -> M3 {
    let r = ind::rpy(rpy_t);
    let d = [[lambda[0], 0.0, 0.0], [0.0, lambda[1], 0.0], [0.0, 0.0, lambda[2]]];
    let t = ind::mul(&r, &ind::mul(&d, &ind::tr(&r)));
    // Exactly symmetric, as a URDF's six numbers are.
    let mut s = t;
    for i in 0..3 {
        for j in 0..3 {
            s[i][j] = 0.5 * (t[i][j] + t[j][i]);
        }
    }
    s
}

fn one_link(inertial: &str) -> String {
    robot(&format!(r#"<link name="sensor">{inertial}</link>"#))
}

fn tol(lambda_max: f64) -> f64 {
    exo_model::urdf::INERTIA_REL_TOL * lambda_max + exo_model::urdf::INERTIA_ABS_TOL
}

fn mat_diff(a: &exo_model::spatial::Mat3<f64>, b: &M3) -> f64 {
    (0..3).flat_map(|i| (0..3).map(move |j| (i, j))).map(|(i, j)| (a.0[i][j] - b[i][j]).abs()).fold(0.0, f64::max)
}

/// A point mass (all-zero tensor) and a tensor with a CAD round-off negative principal moment
/// load; the tolerance boundary is where `INERTIA_REL_TOL · λmax + INERTIA_ABS_TOL` puts it, on
/// both the sign and the triangle-inequality checks; beyond it the error names the link and
/// gives the principal moments. Mass 0 with a tensor stays an error.
#[test]
fn inertia_tensors_point_masses_round_off_and_the_tolerance_boundary() {
    let rot = [0.4, -0.3, 1.1];
    let load = |t: &str| parse_urdf(t, "bad.urdf", BaseKind::Floating);
    // Point mass.
    let m = load(&one_link(&inertial_with(0.05, [0.0; 3], [0.0; 3], [0.0; 3], rot))).unwrap();
    assert_eq!(m.joints[5].inertia.mass, 0.05);
    assert_eq!(mat_diff(&m.joints[5].inertia.i_o, &[[0.0; 3]; 3]), 0.0);
    // The issue's example, λ = (-1e-12, 1e-4, 1e-4), rotated: loads, clamped to (0, 1e-4, 1e-4).
    let m = load(&one_link(&inertial_with(0.3, [0.0; 3], [0.0; 3], [-1e-12, 1e-4, 1e-4], rot))).unwrap();
    let i = &m.joints[5].inertia.i_o;
    assert!(mat_diff(i, &principal([0.0, 1e-4, 1e-4], rot)) < 1.5e-12, "{i:?}");
    let n = nalgebra::Matrix3::from_fn(|r, c| i.0[r][c]);
    assert!(n.symmetric_eigen().eigenvalues.min() >= -1e-19, "clamped: {}", n.symmetric_eigen().eigenvalues);
    // Sign boundary: λmin = -x, a thin rod (the only shape with λmin ≈ 0).
    let t = tol(1e-4);
    assert!(load(&one_link(&inertial_with(1.0, [0.0; 3], [0.0; 3], [-0.98 * t, 1e-4, 1e-4], rot))).is_ok());
    for x in [1.02 * t, 1e-5] {
        let e = load(&one_link(&inertial_with(1.0, [0.0; 3], [0.0; 3], [-x, 1e-4, 1e-4], rot))).unwrap_err();
        let s = e.to_string();
        assert!(matches!(e, ModelError::BadInertia { .. }), "{s}");
        assert!(
            s.starts_with("bad.urdf: link `sensor`: invalid <inertia> tensor: principal moments")
                && s.contains(&format!("{:.3e} is negative", -x))
                && s.contains("1.000000e-4"),
            "{s}"
        );
    }
    // Triangle boundary: λ = (1e-4, 1e-4, 2e-4 + y), a flat plate plus y.
    let t = tol(2e-4);
    assert!(load(&one_link(&inertial_with(1.0, [0.0; 3], [0.0; 3], [1e-4, 1e-4, 2e-4 + 0.98 * t], rot))).is_ok());
    for y in [1.02 * t, 1e-4] {
        let s = load(&one_link(&inertial_with(1.0, [0.0; 3], [0.0; 3], [1e-4, 1e-4, 2e-4 + y], rot)))
            .unwrap_err()
            .to_string();
        assert!(s.contains("link `sensor`") && s.contains("violate the triangle inequality"), "{s}");
    }
    let s =
        load(&one_link(&inertial_with(1.0, [0.0; 3], [0.0; 3], [1e-4, 1e-4, 3e-4], [0.0; 3]))).unwrap_err().to_string();
    assert!(s.contains("principal moments 1.000000e-4, 1.000000e-4, 3.000000e-4 kg m²"), "{s}");
    // Mass 0 with a tensor, negative mass with a point-mass tensor: still errors.
    let s = load(&one_link(&inertial_with(0.0, [0.0; 3], [0.0; 3], [1e-4, 1e-4, 1e-4], rot))).unwrap_err();
    assert!(s.to_string().contains("link `sensor`: non-positive mass 0"), "{s}");
    let s = load(&one_link(&inertial_with(-1.0, [0.0; 3], [0.0; 3], [0.0; 3], rot))).unwrap_err();
    assert!(s.to_string().contains("link `sensor`: non-positive mass -1"), "{s}");
}

/// Sensor and camera links with a mass and no rotational inertia under fixed joints are merged
/// into their moving ancestor as point masses: its inertia at its origin is what the test sums
/// itself, `Σ I_c + m (|c|² 1 − c cᵀ)` over the links with world CoMs `c` from its own FK.
#[test]
fn point_mass_sensor_links_merge_into_their_moving_ancestor() {
    let text = robot(&format!(
        r#"<link name="torso">{}</link>
        <joint name="imu_joint" type="fixed"><parent link="torso"/><child link="imu_link"/><origin xyz="0.1 -0.05 0.3" rpy="0.3 0.2 0.1"/></joint>
        <link name="imu_link">{}</link>
        <joint name="camera_joint" type="fixed"><parent link="imu_link"/><child link="camera_optical"/><origin xyz="0.05 0 0.02" rpy="-1.5707963 0 -1.5707963"/></joint>
        <link name="camera_optical">{}</link>"#,
        inertial_with(5.0, [0.01, 0.0, 0.1], [0.0; 3], [0.1, 0.2, 0.25], [0.1, 0.0, 0.2]),
        inertial_with(0.05, [0.01, 0.02, 0.03], [0.0; 3], [0.0; 3], [0.0; 3]),
        inertial_with(0.2, [0.0, 0.0, 0.01], [0.5, 0.5, 0.5], [0.0; 3], [0.0; 3]),
    ));
    let model = parse_urdf(&text, "sensors.urdf", BaseKind::Floating).unwrap();
    assert_eq!(model.nv(), 6);
    assert!(model.frame_id("imu_link").is_some() && model.frame_id("camera_optical").is_some());
    let r = ind::read_robot(&text);
    let st = r.states(&HashMap::new(), &HashMap::new());
    let (mut mass, mut h, mut i_o) = (0.0, [0.0; 3], [[0.0; 3]; 3]);
    for l in &r.links {
        let s = &st[&l.name];
        let c = ind::add(&s.pos, &ind::apply(&s.rot, &l.com));
        let i_c = ind::mul(&s.rot, &ind::mul(&l.inertia, &ind::tr(&s.rot)));
        mass += l.mass;
        h = ind::add(&h, &c.map(|x| x * l.mass));
        for a in 0..3 {
            for b in 0..3 {
                let d = if a == b { ind::dot(&c, &c) } else { 0.0 };
                i_o[a][b] += i_c[a][b] + l.mass * (d - c[a] * c[b]);
            }
        }
    }
    let body = &model.joints[5].inertia;
    assert!((body.mass - 5.25).abs() < 1e-15 && (model.mass - mass).abs() < 1e-15);
    assert!(common::max_abs_diff(&body.h.0, &h) < 1e-15, "{:?} vs {h:?}", body.h);
    assert!(mat_diff(&body.i_o, &i_o) < 1e-14, "{:?} vs {i_o:?}", body.i_o);
}

/// A revolute joint whose child is only a point mass: `M = m d²` (d its distance from the axis)
/// and forward dynamics works; on the axis, M is singular and forward dynamics says so instead
/// of returning NaN or 1e17 (the round-off of a zero on a slanted axis), unless something else makes M positive definite (a drive's armature), for
/// a fixed and a floating base.
#[test]
fn point_mass_leaf_on_a_revolute_joint() {
    let arm = |c: [f64; 3], axis: &str, armature: f64, base: BaseKind| {
        let tr = if armature > 0.0 {
            format!(
                r#"<transmission name="t"><joint name="j"/><actuator name="m"><drake:rotor_inertia value="{armature}"/></actuator></transmission>"#
            )
        } else {
            String::new()
        };
        let text = format!(
            r#"<?xml version="1.0"?><robot name="r" xmlns:drake="http://drake.mit.edu"><link name="base">{LINK}</link>
            <joint name="j" type="revolute"><parent link="base"/><child link="tip"/><origin xyz="0 0 0.5"/><axis xyz="{axis}"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
            <link name="tip">{}</link>{tr}</robot>"#,
            inertial_with(0.3, c, [0.0; 3], [0.0; 3], [0.0; 3])
        );
        parse_urdf(&text, "arm.urdf", base).unwrap()
    };
    let fd = |model: &Model, tau_j: f64| {
        let mut d = Data::new(model);
        let n = model.nv();
        let mut tau = vec![0.0; n];
        tau[n - 1] = tau_j;
        let q = vec![0.0; n];
        let r = forward_dynamics(model, &mut d, &q, &q, &tau, &[]).map(|a| a.as_slice().to_vec());
        let m = crba(model, &mut d, &q).clone();
        (r, m)
    };
    // Off the axis, fixed base: M = m d², and about a vertical axis gravity does no work.
    let m = arm([0.2, 0.1, 0.05], "0 0 1", 0.0, BaseKind::Fixed);
    let (a, mm) = fd(&m, 0.7);
    let inertia = 0.3 * (0.2f64.powi(2) + 0.1f64.powi(2));
    assert!((mm[(0, 0)] - inertia).abs() < 1e-16, "{}", mm[(0, 0)]);
    assert!((a.unwrap()[0] - 0.7 / inertia).abs() < 1e-12 * (0.7 / inertia));
    // On the axis: singular, a clear error at the joint's coordinate.
    let m = arm([0.0, 0.0, 0.05], "0 0 1", 0.0, BaseKind::Fixed);
    let (a, mm) = fd(&m, 0.7);
    assert_eq!(mm[(0, 0)], 0.0);
    assert_eq!(a.unwrap_err(), DynamicsError::NotPositiveDefinite(0));
    // On a slanted axis the zero comes out as round-off (~1e-17, not 0): still refused.
    for (axis, c) in [("1 1 1", [0.1, 0.1, 0.1]), ("0.3 -0.7 0.2", [0.03, -0.07, 0.02]), ("1 2 3", [0.1, 0.2, 0.3])] {
        let (a, mm) = fd(&arm(c, axis, 0.0, BaseKind::Fixed), 0.7);
        assert!(mm[(0, 0)].abs() < 1e-16, "{axis}: {}", mm[(0, 0)]);
        assert_eq!(a.unwrap_err(), DynamicsError::NotPositiveDefinite(0), "{axis}");
        assert_eq!(
            fd(&arm(c, axis, 0.0, BaseKind::Floating), 0.7).0.unwrap_err(),
            DynamicsError::NotPositiveDefinite(6)
        );
    }
    // The drive's armature makes it positive definite.
    let m = arm([0.0, 0.0, 0.05], "0 0 1", 0.01, BaseKind::Fixed);
    let (a, _) = fd(&m, 0.7);
    assert!((a.unwrap()[0] - 70.0).abs() < 1e-12);
    // Floating base: the same, and the accelerations solve RNEA's equation.
    let m = arm([0.0, 0.0, 0.05], "0 0 1", 0.0, BaseKind::Floating);
    let e = fd(&m, 0.7).0.unwrap_err();
    assert_eq!(e, DynamicsError::NotPositiveDefinite(6));
    assert!(e.to_string().contains("not positive definite at coordinate 6"), "{e}");
    for (c, armature) in [([0.0, 0.0, 0.05], 0.01), ([0.2, 0.1, 0.05], 0.0)] {
        let m = arm(c, "0 0 1", armature, BaseKind::Floating);
        let a = fd(&m, 0.7).0.unwrap();
        assert!(a.iter().all(|x| x.is_finite()));
        let mut d = Data::new(&m);
        let z = vec![0.0; m.nv()];
        let tau = rnea(&m, &mut d, &z, &z, &a, &[]).clone();
        assert!((tau[6] - 0.7).abs() < 1e-10 && tau.iter().take(6).all(|t| t.abs() < 1e-10), "{tau}");
    }
}

/// Links without `<inertial>` are massless frames, anywhere in the tree; a massless leaf on a
/// moving joint loads, and only forward dynamics, which needs M⁻¹, reports its coordinate.
#[test]
fn links_without_inertial_are_massless_frames() {
    let text = robot(&format!(
        r#"<link name="base">{LINK}</link>
        <joint name="j1" type="revolute"><parent link="base"/><child link="hinge"/><origin xyz="0 0.1 0"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
        <link name="hinge"/>
        <joint name="hinge_to_shank" type="fixed"><parent link="hinge"/><child link="shank"/><origin xyz="0 0 -0.2"/></joint>
        <link name="shank">{}</link>
        <joint name="j2" type="revolute"><parent link="shank"/><child link="marker"/><origin xyz="0.1 0 -0.2"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
        <link name="marker"></link>"#,
        inertial_with(1.5, [0.0, 0.0, -0.1], [0.0; 3], [0.02, 0.02, 0.01], [0.0; 3])
    ));
    let model = parse_urdf(&text, "frames.urdf", BaseKind::Floating).unwrap();
    assert_eq!(model.nv(), 8);
    assert!((model.mass - 2.5).abs() < 1e-15);
    for f in ["base", "hinge", "shank", "marker"] {
        assert!(model.frame_id(f).is_some(), "{f}");
    }
    assert_eq!(model.joints[model.joint_id("j1").unwrap()].inertia.mass, 1.5);
    assert_eq!(model.joints[model.joint_id("j2").unwrap()].inertia.mass, 0.0);
    let mut d = Data::new(&model);
    let q = model.neutral();
    forward_kinematics(&model, &mut d, &q);
    let c = center_of_mass(&model, &mut d);
    let (mass, c_ind) = ind::read_robot(&text).mass_and_com(&HashMap::new());
    assert!((mass - model.mass).abs() < 1e-15 && common::max_abs_diff(&c.0, &c_ind) < 1e-15, "{c:?}");
    let e = forward_dynamics(&model, &mut d, &q, &q, &q, &[]).unwrap_err();
    assert_eq!(e, DynamicsError::NotPositiveDefinite(7));
}

#[test]
fn mimic_joints_are_refused_naming_both_joints() {
    let t = robot(&format!(
        r#"<link name="a">{LINK}</link><link name="b">{LINK}</link><link name="c">{LINK}</link>
        <joint name="finger" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
        <joint name="finger_mimic" type="revolute"><parent link="a"/><child link="c"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="finger" multiplier="-1" offset="0.1"/></joint>"#
    ));
    let e = err(&t);
    assert!(
        e.starts_with("bad.urdf: joint `finger_mimic`: mimics joint `finger` (multiplier -1, offset 0.1)")
            && e.contains("not supported")
            && e.contains("remove <mimic> to make it an independent joint, or make it fixed"),
        "{e}"
    );
}

#[test]
fn floating_planar_and_spherical_joints_are_refused_naming_joint_and_type() {
    for kind in ["floating", "planar", "spherical"] {
        let t = robot(&format!(
            r#"<link name="a">{LINK}</link><link name="b">{LINK}</link><joint name="j_{kind}" type="{kind}"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>"#
        ));
        let e = err(&t);
        assert!(
            e.starts_with(&format!("bad.urdf: joint `j_{kind}`: joint type `{kind}` is not supported"))
                && e.contains("revolute, continuous, prismatic or fixed"),
            "{e}"
        );
    }
}

/// `package://` and `file://` meshes (and primitive shapes) in `<visual>` and `<collision>`
/// are not needed and never opened: the files below do not exist, and the model is the one
/// without any geometry.
#[test]
fn meshes_are_never_read() {
    let geometry = r#"<visual><origin xyz="0 0 0.1"/><geometry><mesh filename="package://no_such_pkg/meshes/thigh.dae" scale="0.001 0.001 0.001"/></geometry><material name="grey"><color rgba="0.5 0.5 0.5 1"/></material></visual>
        <collision><geometry><mesh filename="file:///nonexistent/thigh_collision.stl"/></geometry></collision>
        <collision><geometry><cylinder radius="0.05" length="0.4"/></geometry></collision>
        <visual><geometry><mesh filename="meshes/relative.obj"/></geometry></visual>"#;
    let body = |g: &str| {
        robot(&format!(
            r#"<material name="grey"><color rgba="0.5 0.5 0.5 1"/></material><link name="a">{LINK}{g}</link><link name="b">{g}{LINK}</link><joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/></joint>"#
        ))
    };
    let with = parse_urdf(&body(geometry), "meshes.urdf", BaseKind::Floating).unwrap();
    let without = parse_urdf(&body(""), "plain.urdf", BaseKind::Floating).unwrap();
    assert_eq!(with.nv(), 7);
    assert_eq!(with.actuated_names(), without.actuated_names());
    for (a, b) in with.joints.iter().zip(&without.joints) {
        assert_eq!((a.inertia.mass, a.inertia.h.0, a.inertia.i_o.0), (b.inertia.mass, b.inertia.h.0, b.inertia.i_o.0));
    }
}

/// Zero effort or velocity in `<limit>` means "unknown": unbounded. Continuous joints have no
/// position limits (and keep an effort limit when given); URDF 1.2's omitted bounds mean none.
/// A revolute or prismatic joint without `<limit>` is refused naming it (urdf-rs would read
/// the range [0, 0]).
#[test]
fn joint_limits_as_labs_write_them() {
    let two = |joint: &str| {
        robot(&format!(
            r#"<link name="a">{LINK}</link><link name="b">{LINK}</link><link name="c">{LINK}</link>{joint}"#
        ))
    };
    let t = two(
        r#"<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/><limit lower="-0.5" upper="1.5" effort="0" velocity="0"/></joint>
        <joint name="k" type="continuous"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/><limit effort="12" velocity="0"/></joint>"#,
    );
    let m = parse_urdf(&t, "limits.urdf", BaseKind::Floating).unwrap();
    let l = m.joints[m.joint_id("j").unwrap()].limits;
    assert_eq!((l.lower, l.upper), (-0.5, 1.5));
    assert!(l.effort == f64::INFINITY && l.velocity == f64::INFINITY, "{l:?}");
    let l = m.joints[m.joint_id("k").unwrap()].limits;
    assert_eq!((l.lower, l.upper, l.effort, l.velocity), (f64::NEG_INFINITY, f64::INFINITY, 12.0, f64::INFINITY));
    // A continuous joint without <limit>.
    let t = two(
        r#"<joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/></joint><joint name="k" type="fixed"><parent link="b"/><child link="c"/></joint>"#,
    );
    let m = parse_urdf(&t, "limits.urdf", BaseKind::Floating).unwrap();
    let l = m.joints[m.joint_id("j").unwrap()].limits;
    assert_eq!(
        (l.lower, l.upper, l.effort, l.velocity),
        (f64::NEG_INFINITY, f64::INFINITY, f64::INFINITY, f64::INFINITY)
    );
    // A <limit> without velocity (required before URDF 1.2; urdf-rs reads a missing effort as
    // 0, i.e. unknown): refused naming the joint.
    let t = two(
        r#"<joint name="k" type="fixed"><parent link="b"/><child link="c"/></joint><joint name="knee" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="3"/></joint>"#,
    );
    let e = parse_urdf(&t, "old.urdf", BaseKind::Floating).unwrap_err().to_string();
    assert!(e.contains("old.urdf") && e.contains("`knee`") && e.contains("velocity"), "{e}");
    // Revolute and prismatic without <limit>: refused, naming the joint.
    for kind in ["revolute", "prismatic"] {
        let t = two(&format!(
            r#"<joint name="j_{kind}" type="{kind}"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/><!-- <limit lower="-1" upper="1"/> --></joint><joint name="k" type="fixed"><parent link="b"/><child link="c"/></joint>"#
        ));
        let e = err(&t);
        assert!(
            e.starts_with(&format!("bad.urdf: joint `j_{kind}`: a {kind} joint needs <limit"))
                && e.contains("type=\"continuous\""),
            "{e}"
        );
    }
    // A <limit> inside a transmission's <joint> is not the joint's <limit>.
    let t = robot(&format!(
        r#"<link name="a">{LINK}</link><link name="b">{LINK}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/></joint><transmission name="t"><joint name="j"><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></transmission>"#
    ));
    assert!(err(&t).contains("joint `j`: a revolute joint needs <limit"));
    // URDF 1.2: omitted bounds are none.
    let t = format!(
        r#"<?xml version="1.0"?><robot name="r" version="1.2"><link name="a">{LINK}</link><link name="b">{LINK}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/><limit upper="1" effort="3"/></joint></robot>"#
    );
    let m = parse_urdf(&t, "v12.urdf", BaseKind::Floating).unwrap();
    let l = m.joints[m.joint_id("j").unwrap()].limits;
    assert_eq!((l.lower, l.upper, l.effort, l.velocity), (f64::NEG_INFINITY, 1.0, 3.0, f64::INFINITY));
    assert_eq!(m.neutral()[m.joints[m.joint_id("j").unwrap()].idx], 0.0);
}

/// A serial chain of `n` moving joints (revolute, continuous and prismatic in turn, random
/// axes and origins), a massless link every fifth, and a fixed point-mass sensor link every
/// seventh.
fn chain_urdf(n: usize, seed: u64) -> String {
    let mut rng = common::Rng::new(seed);
    let mut x = format!(r#"<link name="l0">{LINK}</link>"#);
    for k in 1..=n {
        let o = rng.vec(3, 0.15);
        let r = rng.vec(3, 1.0);
        let a = [rng.uniform(), rng.uniform(), rng.uniform() + 1.5];
        let (kind, limit) = match k % 3 {
            0 => ("revolute", r#"<limit lower="-2" upper="2" effort="10" velocity="0"/>"#),
            1 => ("continuous", ""),
            _ => ("prismatic", r#"<limit lower="-0.3" upper="0.3" effort="0" velocity="1"/>"#),
        };
        x += &format!(
            r#"<joint name="j{k}" type="{kind}"><parent link="l{}"/><child link="l{k}"/><origin xyz="{} {} {}" rpy="{} {} {}"/><axis xyz="{} {} {}"/>{limit}</joint>"#,
            k - 1,
            o[0],
            o[1],
            o[2],
            r[0],
            r[1],
            r[2],
            a[0],
            a[1],
            a[2]
        );
        if k % 5 == 0 {
            x += &format!(r#"<link name="l{k}"/>"#);
        } else {
            let m = 1.0 + 0.5 * rng.uniform();
            let s = rng.vec(3, 0.1).iter().map(|v| v + 0.2).collect::<Vec<_>>();
            let l =
                [s[1] * s[1] + s[2] * s[2], s[0] * s[0] + s[2] * s[2], s[0] * s[0] + s[1] * s[1]].map(|v| v * m / 12.0);
            let c = rng.vec(3, 0.05);
            let rr = rng.vec(3, 1.0);
            x += &format!(
                r#"<link name="l{k}">{}</link>"#,
                inertial_with(m, [c[0], c[1], c[2]], [rr[0], rr[1], rr[2]], l, [0.0; 3])
            );
        }
        if k % 7 == 0 {
            x += &format!(
                r#"<joint name="s{k}" type="fixed"><parent link="l{k}"/><child link="sensor{k}"/><origin xyz="0.03 0.01 -0.02" rpy="0 0 0.7"/></joint><link name="sensor{k}">{}</link>"#,
                inertial_with(0.04, [0.01, 0.0, 0.0], [0.0; 3], [0.0; 3], [0.0; 3])
            );
        }
    }
    robot(&x)
}

/// The model's frames, CoM and kinetic energy `½ vᵀ M v` (CRBA) at a random state agree with the
/// test's own reading of the URDF (its own XML reader, FK composed from the origins, energy
/// summed link by link); total mass and neutral CoM also with a floating base.
fn check_against_independent_reading(text: &str, origin: &str, seed: u64) {
    let model = parse_urdf(text, origin, BaseKind::Fixed).unwrap();
    let r = ind::read_robot(text);
    let mut rng = common::Rng::new(seed);
    let (mut q, mut v) = (vec![0.0; model.nv()], vec![0.0; model.nv()]);
    let (mut qm, mut vm) = (HashMap::new(), HashMap::new());
    for j in model.actuated() {
        let span = if j.limits.upper.is_finite() { j.limits.upper.min(-j.limits.lower) } else { 1.5 };
        q[j.idx] = span * rng.uniform();
        v[j.idx] = rng.uniform();
        qm.insert(j.name.clone(), q[j.idx]);
        vm.insert(j.name.clone(), v[j.idx]);
    }
    let st = r.states(&qm, &vm);
    let mut d = Data::new(&model);
    forward_kinematics(&model, &mut d, &q);
    for (id, f) in model.frames.iter().enumerate() {
        let x = frame_placement(&model, &d, id);
        let s = &st[&f.name];
        assert!(
            common::max_abs_diff(&x.trans.0, &s.pos) < 1e-12 && mat_diff(&x.rot, &s.rot) < 1e-12,
            "{origin}: frame {}",
            f.name
        );
    }
    let m = crba(&model, &mut d, &q).clone();
    let vv = nalgebra::DVector::from_column_slice(&v);
    let armature: f64 = model.joints.iter().map(|j| 0.5 * j.armature * v[j.idx] * v[j.idx]).sum();
    let e_crba = 0.5 * vv.dot(&(&m * &vv));
    let e_ind = r.kinetic_energy(&qm, &vm) + armature;
    assert!((e_crba - e_ind).abs() < 1e-11 * e_ind, "{origin}: ½vᵀMv = {e_crba}, links sum {e_ind}");
    // Mass and CoM with a floating base (a fixed one leaves out the links welded to the world),
    // at the neutral configuration and at q.
    let floating = parse_urdf(text, origin, BaseKind::Floating).unwrap();
    let mut d = Data::new(&floating);
    let mut qf = floating.neutral();
    for q in [HashMap::new(), qm] {
        for j in floating.actuated() {
            qf[j.idx] = q.get(&j.name).copied().unwrap_or(0.0);
        }
        forward_kinematics(&floating, &mut d, &qf);
        let c = center_of_mass(&floating, &mut d);
        let (mass, com) = r.mass_and_com(&q);
        assert!((floating.mass - mass).abs() < 1e-12 * mass, "{origin}: mass {} vs {mass}", floating.mass);
        assert!(common::max_abs_diff(&c.0, &com) < 1e-12, "{origin}: CoM {c:?} vs {com:?}");
    }
}

#[test]
fn deep_chains_match_an_independent_reading() {
    for (n, seed) in [(30, 1), (40, 2), (64, 3)] {
        let text = chain_urdf(n, seed);
        let model = parse_urdf(&text, "chain.urdf", BaseKind::Fixed).unwrap();
        assert_eq!(model.nv(), n);
        check_against_independent_reading(&text, &format!("chain{n}.urdf"), seed);
    }
}

fn messy_robot_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/messy_robot.urdf")
}

/// The combined fixture (point-mass sensors, round-off inertias, massless links, meshes that
/// do not exist, zero limits, continuous joints, a 32-joint chain) loads from its file, with
/// the frames, mass, CoM and energy of the test's independent reading.
#[test]
fn the_messy_robot_fixture_loads_with_the_physics_of_an_independent_reading() {
    let path = messy_robot_path();
    let model = load_urdf(&path, BaseKind::Floating).unwrap();
    assert_eq!(model.nv(), 6 + 12 + 32 + 2);
    assert_eq!(model.root_link, "base_link");
    for f in ["imu_link", "camera_optical_frame", "left_sole", "right_ft_sensor", "spine_03", "backpack"] {
        assert!(model.frame_id(f).is_some(), "{f}");
    }
    let head = model.joints[model.joint_id("head_yaw").unwrap()].limits;
    assert!(head.effort.is_infinite() && head.velocity.is_infinite() && head.lower.is_infinite());
    let yaw = model.joints[model.joint_id("left_hip_yaw").unwrap()].limits;
    assert_eq!((yaw.lower, yaw.upper, yaw.effort, yaw.velocity), (-0.6, 0.6, f64::INFINITY, f64::INFINITY));
    let text = std::fs::read_to_string(&path).unwrap();
    check_against_independent_reading(&text, "messy_robot.urdf", 7);
}

/// Found by `fuzz_urdf`: a NaN or infinite number in a joint's or an inertial's `<origin>` was
/// accepted, and reached the merged inertias as NaN (a massless frame at an infinite offset).
#[test]
fn non_finite_origins_are_refused() {
    let link = |name: &str, origin: &str| {
        format!(
            r#"<link name="{name}"><inertial><origin {origin}/><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>"#
        )
    };
    let joint = |origin: &str| {
        format!(
            r#"<joint name="j" type="fixed"><origin {origin}/><parent link="a"/><child link="b"/></joint><link name="b"/>"#
        )
    };
    for bad in [r#"xyz="inf 0 0""#, r#"xyz="0 nan 0""#, r#"rpy="0 0 -inf""#, r#"xyz="0 0 1e309""#] {
        let e = err(&robot(&format!("{}{}", link("a", ""), joint(bad))));
        assert!(e.starts_with("bad.urdf: joint `j`: non-finite <origin>"), "{bad}: {e}");
        let e = err(&robot(&link("a", bad)));
        assert!(e.starts_with("bad.urdf: ") && e.contains("link `a`: non-finite <inertial> <origin>"), "{bad}: {e}");
    }
    assert!(
        parse_urdf(&robot(&format!("{}{}", link("a", ""), joint(r#"xyz="1 2 3""#))), "ok", BaseKind::Floating).is_ok()
    );
}

/// Found by `fuzz_urdf`: finite numbers whose products overflow (a CoM at 1e308 m, fixed
/// joints whose offsets add up beyond f64, a gear ratio of 1e308) made infinite inertias,
/// placements and armatures in a model the loader returned.
#[test]
fn overflowing_numbers_are_refused() {
    let inertial = |xyz: &str| {
        format!(
            r#"<inertial><origin xyz="{xyz}"/><mass value="2"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#
        )
    };
    let e = err(&robot(&format!(r#"<link name="a">{}</link>"#, inertial("1e308 0 0"))));
    assert!(
        e.starts_with("bad.urdf: link `a`: invalid <inertia> tensor: the inertia about the link frame overflows"),
        "{e}"
    );
    // Two fixed joints of 1e308 m: the second placement is beyond f64.
    let chain = format!(
        r#"<link name="a">{}</link><joint name="j1" type="fixed"><origin xyz="1e308 0 0"/><parent link="a"/><child link="b"/></joint><link name="b"/><joint name="j2" type="fixed"><origin xyz="1e308 0 0"/><parent link="b"/><child link="c"/></joint><link name="c"/>"#,
        inertial("0 0 0")
    );
    let e = err(&robot(&chain));
    assert!(e.starts_with("bad.urdf: joint `j2`: its placement overflows"), "{e}");
    // A body welded 1e200 m away: its inertia about the parent body overflows.
    let far = format!(
        r#"<link name="a">{}</link><joint name="j1" type="fixed"><origin xyz="1e200 0 0"/><parent link="a"/><child link="b"/></joint><link name="b">{}</link>"#,
        inertial("0 0 0"),
        inertial("0 0 0")
    );
    let e = err(&robot(&far));
    assert!(e.starts_with("bad.urdf: link `b`: invalid <inertia> tensor: the inertia of its body overflows"), "{e}");
    let geared = |ratio: &str| {
        format!(
            r#"<link name="a">{}</link><joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint><link name="b">{}</link><transmission name="t"><joint name="j"/><actuator name="m"><drake:gear_ratio value="{ratio}"/><drake:rotor_inertia value="1e-4"/></actuator></transmission>"#,
            inertial("0 0 0"),
            inertial("0 0 0")
        )
    };
    let drake = |body: String| format!(r#"<robot name="r" xmlns:drake="http://drake.mit.edu">{body}</robot>"#);
    let e = err(&drake(geared("1e308")));
    assert!(e.starts_with("bad.urdf: transmission `t`: the reflected inertia") && e.contains("overflows"), "{e}");
    assert!(parse_urdf(&drake(geared("100")), "ok", BaseKind::Floating).is_ok());
}
