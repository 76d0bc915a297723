//! The feet of a problem (exo_model::feet): sole frames given as offsets on a link land where
//! the composition of the link's placement and the offset puts them, at every configuration;
//! the force sensors default to named frames when the model has them and to the sole corners
//! otherwise; bad feet are refused naming the field; adding the same feet twice is a no-op.

use std::path::Path;

use exo_model::feet::{self, FootSpec};
use exo_model::spatial::{Mat3, Transform, Vec3};
use exo_model::{BaseKind, Data, Model, forward_kinematics, frame_placement, load_urdf};

fn atalante() -> Model {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../problems/atalante/atalante_patient.urdf");
    load_urdf(&p, BaseKind::Floating).unwrap()
}

fn spec(text: &str) -> Vec<(String, FootSpec)> {
    feet::parse(text).unwrap()
}

const OFFSET: &str = r#"
[feet.left]
frame = "my_left_sole"
on = "left_ankle_link"
offset = [0.04, 0.01, -0.09]
rpy = [0.02, -0.03, 0.1]
length = 0.2
width = 0.1
[feet.right]
frame = "right_sole"
length = 0.3
width = 0.15
"#;

#[test]
fn a_sole_given_as_an_offset_is_the_link_placement_composed_with_it() {
    let mut model = atalante();
    let n = model.frames.len();
    let resolved = feet::add_frames(&mut model, &spec(OFFSET)).unwrap();
    // The left sole and its four corner sensors are new; the right foot uses the URDF's frames.
    assert_eq!(model.frames.len(), n + 5);
    assert_eq!(resolved[0].sensor_frames[0], "my_left_sole/sensor_front_left");
    assert_eq!(
        resolved[1].sensor_frames,
        ["front_left", "front_right", "back_left", "back_right"].map(|c| format!("right_sole_{c}"))
    );
    let link = model.frame_id("left_ankle_link").unwrap();
    let sole = model.frame_id("my_left_sole").unwrap();
    let offset = Transform { rot: Mat3::from_rpy(0.02, -0.03, 0.1), trans: Vec3([0.04, 0.01, -0.09]) };
    let mut data = Data::new(&model);
    for k in 0..5 {
        let mut q = model.neutral();
        for (i, x) in q.iter_mut().enumerate() {
            *x += 0.1 * ((k * 7 + i) as f64).sin();
        }
        forward_kinematics(&model, &mut data, &q);
        let want = frame_placement(&model, &data, link).compose(&offset);
        let got = frame_placement(&model, &data, sole);
        for i in 0..3 {
            assert!((got.trans.0[i] - want.trans.0[i]).abs() < 1e-12);
            for j in 0..3 {
                assert!((got.rot.0[i][j] - want.rot.0[i][j]).abs() < 1e-12);
            }
        }
        // The default sensors are the corners of the sole rectangle, in the sole's plane.
        let corner = frame_placement(&model, &data, model.frame_id("my_left_sole/sensor_back_right").unwrap());
        let want = got.act_point(&Vec3([-0.1, -0.05, 0.0]));
        assert!((0..3).all(|i| (corner.trans.0[i] - want.0[i]).abs() < 1e-12));
    }
    // Again on the same model: nothing added, the same feet.
    assert_eq!(feet::add_frames(&mut model, &spec(OFFSET)).unwrap(), resolved);
    assert_eq!(model.frames.len(), n + 5);
}

#[test]
fn sensor_points_and_frames_are_taken_as_given() {
    let mut model = atalante();
    let text = r#"
[feet.a]
frame = "left_sole"
length = 0.3
width = 0.15
sensor_points = [[0.1, 0.05], [0.1, -0.05], [-0.1, 0.05], [-0.1, -0.05]]
[feet.b]
frame = "right_sole"
length = 0.3
width = 0.15
sensor_frames = ["right_sole_back_right", "right_sole_back_left", "right_sole_front_right", "right_sole_front_left"]
"#;
    let r = feet::add_frames(&mut model, &spec(text)).unwrap();
    assert_eq!(r[0].sensor_frames[3], "left_sole/sensor_back_right");
    let f = &model.frames[model.frame_id("left_sole/sensor_front_left").unwrap()];
    let sole = &model.frames[model.frame_id("left_sole").unwrap()];
    let p = sole.placement.inverse().act_point(&f.placement.trans);
    assert!((p.0[0] - 0.1).abs() < 1e-12 && (p.0[1] - 0.05).abs() < 1e-12 && p.0[2].abs() < 1e-12);
    assert_eq!(r[1].sensor_frames[0], "right_sole_back_right");
}

#[test]
fn bad_feet_are_refused_naming_the_field() {
    let cases = [
        ("on = \"no_such_link\"\noffset = [0, 0, 0]", "feet.x.on", "no_such_link"),
        ("offset = [0, 0, -0.1]", "feet.x.offset", "needs `on`"),
        ("sensor_frames = [\"a\", \"b\", \"c\", \"d\"]", "feet.x.sensor_frames", "no frame `a`"),
        (
            "sensor_frames = [\"back_imu\", \"right_sole_front_right\", \"right_sole_back_left\", \"right_sole_back_right\"]",
            "feet.x.sensor_frames",
            "not on the body",
        ),
        ("on = \"right_ankle_link\"\noffset = [0, 0, nan]", "feet.x.offset", "finite"),
    ];
    for (extra, field, message) in cases {
        let text = format!(
            "[feet.x]\nframe = \"{}\"\nlength = 0.3\nwidth = 0.15\n{extra}\n",
            if extra.starts_with("on") { "new_sole" } else { "right_sole" }
        );
        let e = feet::add_frames(&mut atalante(), &spec(&text)).unwrap_err().to_string();
        assert!(e.starts_with(field) && e.contains(message), "{extra}: {e}");
    }
    let e = feet::add_frames(&mut atalante(), &spec("[feet.x]\nframe = \"right_sole\"\nlength = 0\nwidth = 0.1\n"))
        .unwrap_err();
    assert_eq!(e.field, "length");
    let e = feet::parse("[feet.x]\nframe = \"s\"\nlength = 0.3\nwidth = 0.1\nsize = 3\n").unwrap_err();
    assert!(e.contains("size"), "{e}");
    // A frame of that name elsewhere is not silently reused.
    let e = feet::add_frames(
        &mut atalante(),
        &spec("[feet.x]\nframe = \"left_sole\"\non = \"right_ankle_link\"\nlength = 0.3\nwidth = 0.1\n"),
    )
    .unwrap_err();
    assert!(e.message.contains("already has a frame `left_sole`"), "{e}");
}
