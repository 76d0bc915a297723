//! `exo-opt check` on hand-built artifacts: a static standing trajectory of
//! the reference model balanced by construction, and perturbations of it
//! that must each break exactly the expected constraint family.

use std::collections::BTreeSet;
use std::path::PathBuf;

use exo_model::artifact::{
    Artifact, Contact, ContactKind, Domain, FORMAT_VERSION, Header, Knot, Transcription, content_hash,
};
use exo_model::spatial::{Force, Vec3};
use exo_model::{Data, ExternalWrench, center_of_mass, forward_kinematics, frame_placement, rnea};
use exo_opt::check::{CheckError, CheckReport, CheckSettings, check, check_named, run_check};
use exo_opt::problem::Problem;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn urdf() -> String {
    std::fs::read_to_string(root().join("problems/atalante/atalante_patient.urdf")).unwrap()
}

/// problems/flatfoot.toml with its domains replaced by one double support
/// of 0.5 s that starts and ends at the standing posture.
fn standing_toml() -> String {
    let text = std::fs::read_to_string(root().join("problems/flatfoot.toml")).unwrap();
    let head = &text[..text.find("[[domains]]").expect("flatfoot.toml has domains")];
    format!(
        "{head}[[domains]]\nname = \"STAND\"\nduration = 0.5\nintervals = 5\ncontacts = [\"left\", \"right\"]\n\
         initial_posture = true\nfinal_posture = true\n"
    )
}

fn problem(toml: &str, urdf: &str) -> Problem {
    Problem::from_texts(toml.into(), urdf.into(), "test:problem".as_ref(), "test:model".as_ref()).unwrap()
}

/// Static wrenches of the two feet (domain order) balancing gravity at q:
/// vertical forces split so that the lateral moment balances, each foot's
/// CoP under the CoM along x; then `adjust` may change them, and τ is the
/// actuated part of RNEA(q, 0, 0, f).
struct Statics {
    wrenches: Vec<[f64; 6]>,
    tau: Vec<f64>,
    com: [f64; 3],
    cop: [f64; 2],
    /// Base rows of RNEA before `adjust` (≈ 0: the split balances gravity).
    base_residual: f64,
}

fn statics(pb: &Problem, q: &[f64], adjust: &dyn Fn(&mut [[f64; 6]])) -> Statics {
    let model = &pb.model;
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, q);
    let c = center_of_mass(model, &mut data).0;
    let mg = model.mass * 9.81;
    let feet = &pb.domains[0].contacts;
    let o: Vec<[f64; 3]> = feet.iter().map(|&f| frame_placement(model, &data, pb.feet[f].frame).trans.0).collect();
    let fz0 = mg * (c[1] - o[1][1]) / (o[0][1] - o[1][1]);
    let fz = [fz0, mg - fz0];
    let mut w: Vec<[f64; 6]> = (0..2).map(|i| [0.0, 0.0, fz[i], 0.0, (o[i][0] - c[0]) * fz[i], 0.0]).collect();
    let nv = model.nv();
    let zeros = vec![0.0; nv];
    let fext = |w: &[[f64; 6]]| -> Vec<ExternalWrench<f64>> {
        feet.iter()
            .zip(w)
            .map(|(&f, w)| ExternalWrench {
                frame: pb.feet[f].frame,
                wrench: Force { lin: Vec3([w[0], w[1], w[2]]), ang: Vec3([w[3], w[4], w[5]]) },
            })
            .collect()
    };
    let r = rnea(model, &mut data, q, &zeros, &zeros, &fext(&w)).clone();
    let base_residual = (0..6).map(|i| r[i].abs()).fold(0.0, f64::max);
    adjust(&mut w);
    let r = rnea(model, &mut data, q, &zeros, &zeros, &fext(&w)).clone();
    let tau = model.actuated().map(|j| r[j.idx]).collect();
    let total: f64 = w.iter().map(|w| w[2]).sum();
    let mut cop = [0.0; 2];
    for (w, o) in w.iter().zip(&o) {
        cop[0] += (-w[4] + o[0] * w[2] - o[2] * w[0]) / total;
        cop[1] += (w[3] + o[1] * w[2] - o[2] * w[1]) / total;
    }
    Statics { wrenches: w, tau, com: c, cop, base_residual }
}

/// A static artifact at q over the single domain of `toml`
/// (Hermite–Simpson knots every 0.05 s, midpoints included).
fn standing(toml: &str, urdf: &str, q: &[f64], adjust: &dyn Fn(&mut [[f64; 6]])) -> Artifact {
    let pb = problem(toml, urdf);
    let model = &pb.model;
    let s = statics(&pb, q, adjust);
    assert!(s.base_residual < 1e-8 * model.mass, "the split balances gravity: {}", s.base_residual);
    let nv = model.nv();
    let duration = pb.domains[0].spec.duration.nominal();
    let intervals = pb.domains[0].spec.intervals;
    let knots = (0..=2 * intervals)
        .map(|i| Knot {
            t: if i == 2 * intervals { duration } else { duration * i as f64 / (2 * intervals) as f64 },
            domain: 0,
            is_midpoint: i % 2 == 1,
            q: q.to_vec(),
            v: vec![0.0; nv],
            a: vec![0.0; nv],
            tau: s.tau.clone(),
            wrenches: s.wrenches.clone(),
            com: s.com,
            com_vel: [0.0; 3],
            com_acc: [0.0; 3],
            cop: s.cop,
            dcm: [s.com[0], s.com[1]],
        })
        .collect();
    let mut joint_names = vec![String::new(); nv];
    for j in &model.joints {
        joint_names[j.idx] = j.name.clone();
    }
    let frames: Vec<String> = pb.feet.iter().map(|f| model.frames[f.frame].name.clone()).collect();
    Artifact {
        header: Header {
            format_version: FORMAT_VERSION,
            tool_version: "exo-opt tests/check.rs".into(),
            problem_name: pb.spec.name.clone(),
            problem_hash: content_hash(toml.as_bytes()),
            model_hash: content_hash(urdf.as_bytes()),
            solver_status: "Solve_Succeeded".into(),
            iterations: 0,
            objective: 0.0,
            max_constraint_violation: 0.0,
            solve_wall_time_s: 0.0,
            transcription: Transcription::HermiteSimpson,
            nq: model.nq(),
            nv,
        },
        problem_toml: toml.into(),
        model_urdf: urdf.into(),
        domains: vec![Domain {
            name: pb.domains[0].spec.name.clone(),
            t_start: 0.0,
            duration,
            contacts: pb.domains[0]
                .contacts
                .iter()
                .map(|&f| Contact { frame: frames[f].clone(), kind: ContactKind::Flat })
                .collect(),
            support_polygon: vec![],
            cyclic: false,
            mirror: None,
        }],
        knots,
        joint_names,
        actuated: model.actuated().map(|j| j.idx).collect(),
        contact_frames: frames,
        duals: None,
    }
}

fn no_change(_: &mut [[f64; 6]]) {}

fn q_stand() -> Vec<f64> {
    problem(&standing_toml(), &urdf()).q_stand
}

fn failing(r: &CheckReport) -> BTreeSet<&str> {
    r.failing().into_iter().collect()
}

fn set<'a>(names: &[&'a str]) -> BTreeSet<&'a str> {
    names.iter().copied().collect()
}

#[test]
fn static_standing_is_feasible_with_every_family_near_zero() {
    let art = standing(&standing_toml(), &urdf(), &q_stand(), &no_change);
    let r = check(&art, &CheckSettings::default()).unwrap();
    assert!(r.feasible, "{}", r.to_text());
    assert_eq!(r.knots, 11);
    assert_eq!(r.samples, 501 + 11, "every 1 ms over [0, 0.5] s, then the knots");
    for f in &r.families {
        assert!(f.max <= 1e-9, "{}: {} {} ({})", f.family, f.max, f.unit, f.detail);
        if f.family == "swing_clearance" {
            assert_eq!(f.evaluated, 0, "no single support");
        } else {
            assert!(f.evaluated > 0, "{} evaluated", f.family);
            assert_eq!(f.skipped, 0, "{}", f.family);
        }
    }
    assert_eq!(r.families.len(), 17);
    assert_eq!(r.family("dynamics_knots").unwrap().evaluated, 11);
}

/// Moves the left sole by `dz` up, flat, with the left hip, knee and ankle
/// sagittal joints (Newton on x, z and pitch of the sole).
fn lift_left_foot(pb: &Problem, q0: &[f64], dz: f64) -> Vec<f64> {
    let model = &pb.model;
    let joints: Vec<usize> = ["left_hip_sagittal", "left_knee", "left_ankle_sagittal"]
        .iter()
        .map(|n| model.joints[model.joint_id(n).unwrap()].idx)
        .collect();
    let foot = pb.feet.iter().find(|f| f.name == "left").unwrap().frame;
    let mut data = Data::new(model);
    let mut pose = |q: &[f64]| {
        forward_kinematics(model, &mut data, q);
        let x = frame_placement(model, &data, foot);
        [x.trans.0[0], x.trans.0[2], x.rot.to_rpy()[1]]
    };
    let p0 = pose(q0);
    let target = [p0[0], p0[1] + dz, p0[2]];
    let mut q = q0.to_vec();
    for _ in 0..20 {
        let p = pose(&q);
        let e: Vec<f64> = (0..3).map(|i| p[i] - target[i]).collect();
        if e.iter().all(|e| e.abs() < 1e-13) {
            break;
        }
        let mut jac = nalgebra::Matrix3::zeros();
        for (c, &j) in joints.iter().enumerate() {
            let mut qp = q.clone();
            qp[j] += 1e-7;
            let pp = pose(&qp);
            for r in 0..3 {
                jac[(r, c)] = (pp[r] - p[r]) / 1e-7;
            }
        }
        let dq = jac.lu().solve(&nalgebra::Vector3::new(e[0], e[1], e[2])).unwrap();
        for (c, &j) in joints.iter().enumerate() {
            q[j] -= dq[c];
        }
    }
    let p = pose(&q);
    assert!((p[1] - target[1]).abs() < 1e-9 && (p[0] - target[0]).abs() < 1e-9 && p[2].abs() < 1e-9);
    q
}

#[test]
fn a_foot_lifted_5_mm_breaks_contact_position_only() {
    let (toml, urdf) = (standing_toml(), urdf());
    let pb = problem(&toml, &urdf);
    let q = lift_left_foot(&pb, &pb.q_stand, 0.005);
    let art = standing(&toml, &urdf, &q, &no_change);
    let r = check(&art, &CheckSettings::default()).unwrap();
    assert!(!r.feasible);
    assert_eq!(failing(&r), set(&["contact_position"]), "{}", r.to_text());
    let f = r.family("contact_position").unwrap();
    assert!((f.max - 0.005).abs() < 1e-6, "{}", f.max);
    assert!(f.detail.contains("left sole z"), "{}", f.detail);
}

#[test]
fn a_torque_changed_by_50_nm_at_a_knot_breaks_the_dynamics() {
    let mut art = standing(&standing_toml(), &urdf(), &q_stand(), &no_change);
    let knee = art.actuated.iter().position(|&i| art.joint_names[i] == "left_knee").unwrap();
    art.knots[4].tau[knee] += 50.0;
    let r = check(&art, &CheckSettings::default()).unwrap();
    assert_eq!(failing(&r), set(&["dynamics", "dynamics_knots"]), "{}", r.to_text());
    for name in ["dynamics", "dynamics_knots"] {
        let f = r.family(name).unwrap();
        assert!((f.max - 50.0).abs() < 1e-6, "{name}: {}", f.max);
        assert!((f.at_t - art.knots[4].t).abs() < 1e-12, "{name} at {}", f.at_t);
        assert!(f.detail.contains("left_knee"), "{}", f.detail);
        assert_eq!(f.domain, "STAND");
    }
}

/// A tangential force of `ratio · f_z` on component `axis` (0 = x, 1 = y) of the left foot's
/// force at every knot.
fn tangential(axis: usize, ratio: f64) -> Artifact {
    let mut art = standing(&standing_toml(), &urdf(), &q_stand(), &no_change);
    for k in &mut art.knots {
        k.wrenches[0][axis] = ratio * k.wrenches[0][2];
    }
    art
}

#[test]
fn a_tangential_force_outside_the_pyramid_breaks_friction_on_each_component_and_sign() {
    // μ/√2 ≈ 0.495 < 0.6: outside the pyramid, inside the cone (μ = 0.7). Each of f_x and f_y,
    // of either sign, must break it alone: the pyramid bounds |f_x| and |f_y| separately.
    for (axis, sign) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)] {
        let art = tangential(axis, 0.6 * sign);
        let r = check(&art, &CheckSettings::default()).unwrap();
        let fails = failing(&r);
        // The unbalanced force breaks the dynamics too, and nothing else.
        assert_eq!(fails, set(&["friction", "dynamics", "dynamics_knots"]), "axis {axis} {sign}: {}", r.to_text());
        let f = r.family("friction").unwrap();
        let fz = art.knots[0].wrenches[0][2];
        let expected = (0.6 - 0.7 / 2f64.sqrt()) * fz;
        assert!((f.max - expected).abs() < 1e-9 * fz, "axis {axis} {sign}: {} vs {expected}", f.max);
    }
    // Just inside the pyramid on either component: friction holds (its margin is the distance).
    for axis in 0..2 {
        let art = tangential(axis, 0.49);
        let r = check(&art, &CheckSettings::default()).unwrap();
        let f = r.family("friction").unwrap();
        assert!(f.max <= 0.0, "axis {axis}: {}", r.to_text());
    }
}

#[test]
fn a_cop_outside_the_shrunk_sole_breaks_the_cop_family_only() {
    let (toml, urdf) = (standing_toml(), urdf());
    // Opposite pitching moments on the two feet: no net wrench, so the
    // dynamics stay balanced (τ recomputed), but each foot's CoP moves by
    // 12 cm along x, beyond the 9 cm half-length of the shrunk sole.
    let shift = |w: &mut [[f64; 6]]| {
        let m = 0.12 * w[0][2];
        w[0][4] -= m;
        w[1][4] += m;
    };
    let art = standing(&toml, &urdf, &q_stand(), &shift);
    let r = check(&art, &CheckSettings::default()).unwrap();
    assert_eq!(failing(&r), set(&["cop"]), "{}", r.to_text());
    let f = r.family("cop").unwrap();
    // Standing, the CoP lies under the CoM, 6 cm behind the sole origins:
    // the right foot's moves to about −18 cm, 9 cm beyond the 9 cm bound.
    assert!(f.max > 0.05 && f.max < 0.12, "{}", r.to_text());
    assert!(f.detail.contains("CoP x"), "{}", f.detail);
}

#[test]
fn a_lateral_cop_outside_the_shrunk_sole_breaks_the_cop_family_on_y() {
    let (toml, urdf) = (standing_toml(), urdf());
    let pb = problem(&toml, &urdf);
    // Opposite rolling moments: no net wrench, each foot's CoP 12 cm sideways from its sole
    // origin (the standing split keeps it on the origin's line), beyond the shrunk half-width.
    let shift = |w: &mut [[f64; 6]]| {
        let m = 0.12 * w[0][2];
        w[0][3] += m;
        w[1][3] -= 0.12 * w[1][2];
    };
    let art = standing(&toml, &urdf, &q_stand(), &shift);
    let r = check(&art, &CheckSettings::default()).unwrap();
    assert_eq!(failing(&r), set(&["cop"]), "{}", r.to_text());
    let f = r.family("cop").unwrap();
    let half = pb.feet[0].width / 2.0 - pb.spec.contact.cop_margin[1];
    assert!((f.max - (0.12 - half)).abs() < 1e-9, "{} vs {}: {}", f.max, 0.12 - half, r.to_text());
    assert!(f.detail.contains("CoP y"), "{}", f.detail);
}

#[test]
fn the_whole_robot_moved_5_mm_along_x_or_y_breaks_contact_position_on_that_axis_only() {
    let (toml, urdf) = (standing_toml(), urdf());
    for (axis, name) in [(0, "x"), (1, "y")] {
        let mut q = q_stand();
        q[axis] += 0.005;
        let art = standing(&toml, &urdf, &q, &no_change);
        let r = check(&art, &CheckSettings::default()).unwrap();
        assert_eq!(failing(&r), set(&["contact_position"]), "axis {name}: {}", r.to_text());
        let f = r.family("contact_position").unwrap();
        assert!((f.max - 0.005).abs() < 1e-9, "axis {name}: {}", f.max);
        assert!(f.detail.ends_with(&format!("sole {name}")), "axis {name}: {}", f.detail);
    }
}

#[test]
fn a_joint_beyond_its_urdf_limit_breaks_joint_position_only() {
    // The standing posture has the left frontal hip at 0; the embedded URDF
    // now says it must be ≥ 0.05 rad.
    let original = urdf();
    let narrowed = original.replacen(r#"lower="-0.3" upper="0.45""#, r#"lower="0.05" upper="0.45""#, 1);
    assert_ne!(narrowed, original);
    let toml = standing_toml();
    let art = standing(&toml, &narrowed, &q_stand(), &no_change);
    let r = check(&art, &CheckSettings::default()).unwrap();
    assert_eq!(failing(&r), set(&["joint_position"]), "{}", r.to_text());
    let f = r.family("joint_position").unwrap();
    assert!((f.max - 0.05).abs() < 1e-9, "{}", f.max);
    assert!(f.detail.contains("left_hip_frontal"), "{}", f.detail);
}

#[test]
fn a_torque_beyond_its_urdf_effort_breaks_joint_torque_only() {
    let original = urdf();
    let art = standing(&standing_toml(), &original, &q_stand(), &no_change);
    let knee = art.actuated.iter().position(|&i| art.joint_names[i] == "left_knee").unwrap();
    let tau = art.knots[0].tau[knee].abs();
    assert!(tau > 5.0, "the standing knee carries a gravity torque: {tau}");
    // Left knee effort 250 N m → half its standing torque.
    let needle = r#"<limit lower="0" upper="1.95" effort="250" velocity="3"/>"#;
    assert!(original.contains(needle));
    let narrowed = original.replacen(
        needle,
        &format!(r#"<limit lower="0" upper="1.95" effort="{}" velocity="3"/>"#, tau / 2.0),
        1,
    );
    let art = standing(&standing_toml(), &narrowed, &q_stand(), &no_change);
    let r = check(&art, &CheckSettings::default()).unwrap();
    assert_eq!(failing(&r), set(&["joint_torque"]), "{}", r.to_text());
    assert!((r.family("joint_torque").unwrap().max - tau / 2.0).abs() < 1e-6);
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("exo-opt-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn run_check_reads_the_file_and_json_has_the_per_family_maxima() {
    let art = standing(&standing_toml(), &urdf(), &q_stand(), &no_change);
    let path = temp("standing.exotraj");
    art.write(&path).unwrap();
    assert!(run_check(&path, true).unwrap());
    assert!(run_check(&path, false).unwrap());
    let r = check_named(&Artifact::read(&path).unwrap(), "x", &CheckSettings::default()).unwrap();
    let json: serde_json::Value = serde_json::from_str(&r.to_json().to_string()).unwrap();
    assert_eq!(json["feasible"], true);
    assert_eq!(json["samples"], 512);
    let fams = json["families"].as_object().unwrap();
    assert_eq!(fams.len(), 17);
    for (name, f) in fams {
        for key in ["max", "tolerance", "at_t"] {
            assert!(f[key].is_f64(), "{name}.{key}: {}", f[key]);
        }
        assert!(f["ok"].is_boolean() && f["domain"].is_string(), "{name}");
    }
    assert!(fams["dynamics"]["max"].as_f64().unwrap() < 1e-9);
    // An infeasible one returns false.
    let mut bad = art.clone();
    bad.knots[2].tau[0] += 50.0;
    bad.write(&path).unwrap();
    assert!(!run_check(&path, true).unwrap());
    let r = check(&bad, &CheckSettings::default()).unwrap();
    assert_eq!(r.to_json()["feasible"], false);
    assert_eq!(r.to_json()["families"]["dynamics"]["ok"], false);
    assert!(r.to_text().contains("NOT feasible"));
}

#[test]
fn a_corrupted_artifact_is_an_error_naming_it() {
    let art = standing(&standing_toml(), &urdf(), &q_stand(), &no_change);
    let mut bytes = art.to_bytes().unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x5a;
    let path = temp("corrupted.exotraj");
    std::fs::write(&path, &bytes).unwrap();
    let err = run_check(&path, false).unwrap_err().to_string();
    assert!(err.contains(&path.display().to_string()) && err.contains("checksum"), "{err}");
    std::fs::write(&path, &bytes[..40]).unwrap();
    let err = run_check(&path, true).unwrap_err().to_string();
    assert!(err.contains(&path.display().to_string()) && err.contains("truncated"), "{err}");
    let missing = temp("missing.exotraj");
    let err = run_check(&missing, true).unwrap_err().to_string();
    assert!(err.contains("missing.exotraj"), "{err}");
}

#[test]
fn an_invalid_embedded_problem_or_a_nan_is_an_error_naming_the_artifact() {
    let urdf = urdf();
    // A problem whose contact foot does not exist.
    let toml = standing_toml();
    let mut art = standing(&toml, &urdf, &q_stand(), &no_change);
    art.problem_toml = toml.replace("contacts = [\"left\", \"right\"]", "contacts = [\"left\", \"middle\"]");
    art.header.problem_hash = content_hash(art.problem_toml.as_bytes());
    let err = check_named(&art, "walk.exotraj", &CheckSettings::default()).unwrap_err();
    assert!(matches!(err, CheckError::Problem { .. }), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("walk.exotraj") && msg.contains("middle"), "{msg}");
    // NaN in the data (an artifact built in memory, never validated).
    let mut art = standing(&toml, &urdf, &q_stand(), &no_change);
    art.knots[3].q[7] = f64::NAN;
    let err = check_named(&art, "nan.exotraj", &CheckSettings::default()).unwrap_err();
    assert!(matches!(err, CheckError::Invalid { .. }), "{err}");
    assert!(err.to_string().contains("nan.exotraj"), "{err}");
    // A trajectory of another problem: the domain names differ.
    let mut art = standing(&toml, &urdf, &q_stand(), &no_change);
    art.domains[0].name = "OTHER".into();
    let err = check_named(&art, "other.exotraj", &CheckSettings::default()).unwrap_err();
    assert!(matches!(err, CheckError::Mismatch { .. }) && err.to_string().contains("other.exotraj"), "{err}");
}

/// The committed foot-rolling gait (edge contacts in CD and STOPCD).
fn footrolling() -> Artifact {
    Artifact::read(root().join("generated/footrolling.bin")).unwrap()
}

#[test]
fn a_contact_kind_other_than_the_problems_is_a_mismatch() {
    let mut art = footrolling();
    let cd = art.domains.iter().position(|d| d.name == "CD").unwrap();
    assert!(art.domains[cd].contacts.iter().any(|c| c.kind == ContactKind::HeelEdge));
    for c in &mut art.domains[cd].contacts {
        c.kind = ContactKind::Flat;
    }
    let err = check(&art, &CheckSettings::default()).unwrap_err();
    assert!(matches!(err, CheckError::Mismatch { .. }), "{err}");
    assert!(err.to_string().contains("domain `CD`") && err.to_string().contains("Toe in the problem"), "{err}");
}

#[test]
fn a_moment_about_a_rolling_edge_breaks_the_cop_on_that_edge() {
    // An edge cannot resist a moment about itself: 10 N·m about the
    // heel edge of CD's leading foot moves its CoP off the edge by
    // −n_y / f_z, 1 to 2 cm at the 500–1300 N it carries.
    let mut art = footrolling();
    let cd = art.domains.iter().position(|d| d.name == "CD").unwrap();
    let heel = art.domains[cd].contacts.iter().position(|c| c.kind == ContactKind::HeelEdge).unwrap();
    assert_eq!(check(&art, &CheckSettings::default()).unwrap().failing().len(), 0);
    for k in art.knots.iter_mut().filter(|k| k.domain as usize == cd) {
        k.wrenches[heel][4] += 10.0;
    }
    let r = check(&art, &CheckSettings::default()).unwrap();
    let f = r.family("cop").unwrap();
    assert!(r.failing().contains(&"cop") && f.detail.contains("heel edge CoP x"), "{}", r.to_text());
    assert!(f.max > 0.005 && f.max < 0.03, "{}", r.to_text());
}
