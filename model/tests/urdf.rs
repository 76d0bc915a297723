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
    assert!(e.contains("link `a`") && e.contains("not positive definite"), "{e}");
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
    assert!(err(&t).contains("joint `j`: joint type Floating is not supported"));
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
