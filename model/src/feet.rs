//! The feet of a problem (`[feet.<name>]` of its TOML), as both halves read them: the sole
//! frame at the centre of the sole rectangle (on its bottom surface, z along the sole's normal, x
//! forward: thesis §2.1.2), the rectangle's size, and the four single-axis force sensors under
//! it (Atalante's sole, thesis §2.1.2, Figure 2.2).
//!
//! A sole frame is either a frame of the model (a URDF link) or an offset on one:
//!
//! ```toml
//! [feet.left]
//! frame = "left_sole"           # the frame's name (created when `on` is given)
//! on = "left_foot"              # optional: the link (frame) it is fixed to
//! offset = [0.03, 0.0, -0.05]   # its origin in `on` [m] (default 0)
//! rpy = [0.0, 0.0, 0.0]         # its orientation in `on`, URDF roll-pitch-yaw [rad] (default 0)
//! length = 0.20
//! width = 0.10
//! ```
//!
//! The force sensors, in the order front-left, front-right, back-left, back-right: given as
//! frames (`sensor_frames = [...]`), as points in the sole frame (`sensor_points = [[x, y],
//! ...]` [m], created as frames `<frame>/sensor_<corner>`), or by default the frames
//! `<frame>_front_left`, `<frame>_front_right`, `<frame>_back_left`, `<frame>_back_right` when
//! the model has all four, else the four corners of the sole rectangle. [`add_frames`] adds
//! every frame this creates to a model; the optimizer and the runtime call it on the model they
//! build, so that both see the same frames.

use serde::Deserialize;

use crate::model::Model;
use crate::spatial::{Mat3, Transform, Vec3};

/// The corners of a sole, in the order of [`FootSpec::sensor_frames`].
pub const SENSOR_CORNERS: [&str; 4] = ["front_left", "front_right", "back_left", "back_right"];

/// `[feet.<name>]` of a problem TOML.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FootSpec {
    /// The sole frame: a frame of the model, or the name of the one created on `on`.
    pub frame: String,
    /// The frame (link) the sole frame is fixed to, when the model has no sole frame.
    #[serde(default)]
    pub on: Option<String>,
    /// Origin of the sole frame in `on` [m].
    #[serde(default)]
    pub offset: Option<[f64; 3]>,
    /// Orientation of the sole frame in `on`: URDF roll, pitch, yaw [rad].
    #[serde(default)]
    pub rpy: Option<[f64; 3]>,
    /// Length of the sole rectangle along the sole frame's x [m].
    pub length: f64,
    /// Width along its y [m].
    pub width: f64,
    /// The four force-sensor frames (front-left, front-right, back-left, back-right).
    #[serde(default)]
    pub sensor_frames: Option<[String; 4]>,
    /// The four force-sensor points in the sole frame's x-y plane [m], same order.
    #[serde(default)]
    pub sensor_points: Option<[[f64; 2]; 4]>,
}

/// A foot resolved against a model: its sole frame and its four force-sensor frames, all
/// frames of the model once [`add_frames`] ran.
#[derive(Clone, Debug, PartialEq)]
pub struct Foot {
    /// The key of `[feet.<name>]`.
    pub name: String,
    pub frame: String,
    pub length: f64,
    pub width: f64,
    /// Front-left, front-right, back-left, back-right.
    pub sensor_frames: [String; 4],
}

/// What [`add_frames`] refuses, naming the `[feet.<name>]` field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("feet.{foot}.{field}: {message}")]
pub struct FeetError {
    pub foot: String,
    pub field: &'static str,
    pub message: String,
}

fn placement(offset: [f64; 3], rpy: [f64; 3]) -> Transform<f64> {
    Transform { rot: Mat3::from_rpy(rpy[0], rpy[1], rpy[2]), trans: Vec3(offset) }
}

/// Reads `[feet]` from a problem's TOML text: the feet in the table's (sorted) order; none when
/// the problem has no `[feet]` (an artifact written without sole data still plots).
pub fn parse(problem_toml: &str) -> Result<Vec<(String, FootSpec)>, String> {
    // Only `[feet]` is read here; the rest of the table belongs to the optimizer's reader.
    let table: toml::Table = toml::from_str(problem_toml).map_err(|e| e.to_string())?;
    let Some(feet) = table.get("feet") else { return Ok(Vec::new()) };
    let feet: std::collections::BTreeMap<String, FootSpec> =
        feet.clone().try_into().map_err(|e: toml::de::Error| format!("[feet]: {}", e.message()))?;
    Ok(feet.into_iter().collect())
}

/// Adds to `model` the frames the feet define (sole frames given as offsets, sensor points),
/// and resolves every foot's sole and sensor frames. Adding the same feet to a model that
/// already has their frames at the same placements (a model this already ran on) is a no-op.
pub fn add_frames(model: &mut Model, feet: &[(String, FootSpec)]) -> Result<Vec<Foot>, FeetError> {
    let mut out = Vec::with_capacity(feet.len());
    for (name, f) in feet {
        let err = |field: &'static str, message: String| FeetError { foot: name.clone(), field, message };
        for (field, x) in [("length", f.length), ("width", f.width)] {
            if !(x.is_finite() && x > 0.0) {
                return Err(err(field, format!("must be a positive length in metres, got {x}")));
            }
        }
        let finite = |field: &'static str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) { Ok(()) } else { Err(err(field, "must be finite".into())) }
        };
        let sole = match &f.on {
            Some(on) => {
                let parent = model
                    .frame_id(on)
                    .ok_or_else(|| err("on", format!("no frame (link) `{on}` in the model `{}`", model.name)))?;
                let offset = f.offset.unwrap_or([0.0; 3]);
                let rpy = f.rpy.unwrap_or([0.0; 3]);
                finite("offset", &offset)?;
                finite("rpy", &rpy)?;
                add_or_check(model, &f.frame, parent, placement(offset, rpy)).map_err(|m| err("frame", m))?
            }
            None => {
                if f.offset.is_some() || f.rpy.is_some() {
                    return Err(err("offset", "an offset or rpy needs `on`, the link the sole is fixed to".into()));
                }
                model.frame_id(&f.frame).ok_or_else(|| {
                    err(
                        "frame",
                        format!("no frame `{}` in the model `{}` (or give `on` and `offset`)", f.frame, model.name),
                    )
                })?
            }
        };
        if model.frames[sole].parent.is_none() {
            return Err(err("frame", format!("`{}` is fixed to the world, not to a foot", f.frame)));
        }
        let sensor_frames: [String; 4] = match (&f.sensor_frames, &f.sensor_points) {
            (Some(_), Some(_)) => {
                return Err(err("sensor_points", "give sensor_frames or sensor_points, not both".into()));
            }
            (Some(frames), None) => {
                for s in frames {
                    let id = model.frame_id(s).ok_or_else(|| err("sensor_frames", format!("no frame `{s}`")))?;
                    if model.frames[id].parent != model.frames[sole].parent {
                        return Err(err("sensor_frames", format!("`{s}` is not on the body of `{}`", f.frame)));
                    }
                }
                frames.clone()
            }
            (None, points) => {
                let named = SENSOR_CORNERS.map(|c| format!("{}_{c}", f.frame));
                if points.is_none() && named.iter().all(|s| model.frame_id(s).is_some()) {
                    named
                } else {
                    let (hl, hw) = (0.5 * f.length, 0.5 * f.width);
                    let points = points.unwrap_or([[hl, hw], [hl, -hw], [-hl, hw], [-hl, -hw]]);
                    finite("sensor_points", points.as_flattened())?;
                    let names = SENSOR_CORNERS.map(|c| format!("{}/sensor_{c}", f.frame));
                    for (k, p) in points.iter().enumerate() {
                        let at = placement([p[0], p[1], 0.0], [0.0; 3]);
                        add_or_check(model, &names[k], sole, at).map_err(|m| err("sensor_points", m))?;
                    }
                    names
                }
            }
        };
        out.push(Foot { name: name.clone(), frame: f.frame.clone(), length: f.length, width: f.width, sensor_frames });
    }
    Ok(out)
}

/// Adds frame `name` at `at` on frame `on`, or checks that the model already has it there.
fn add_or_check(model: &mut Model, name: &str, on: usize, at: Transform<f64>) -> Result<usize, String> {
    let parent = &model.frames[on];
    let want = (parent.parent, parent.placement.compose(&at));
    if let Some(id) = model.frame_id(name) {
        let f = &model.frames[id];
        let close = |a: &Transform<f64>, b: &Transform<f64>| {
            (0..3).all(|i| (a.trans.0[i] - b.trans.0[i]).abs() < 1e-12)
                && (0..3).all(|i| (0..3).all(|j| (a.rot.0[i][j] - b.rot.0[i][j]).abs() < 1e-12))
        };
        if f.parent == want.0 && close(&f.placement, &want.1) {
            return Ok(id);
        }
        return Err(format!("the model already has a frame `{name}` elsewhere"));
    }
    model.add_frame(name, on, at).ok_or_else(|| format!("cannot add frame `{name}`"))
}
