//! MJCF generation from the `exo_model::Model`, so that the plant and the controller share one
//! source (the URDF).
//!
//! One MuJoCo body per model body (every moving URDF link, fixed children merged as in
//! `exo_model::load_urdf`), placed at the joint placement in its parent body, with the model's
//! exact inertia (mass, CoM, `fullinertia` about the CoM in the body frame); a `freejoint` at the
//! root of a floating-base model (thesis (2.1): six unactuated coordinates); one `hinge` /
//! `slide` per actuated joint with the URDF axis, position range and the actuator's reflected
//! inertia as `armature` (URDF `<transmission>`); one `motor` per actuated
//! joint with gear 1 and `ctrlrange = ±effort` (URDF effort limit); a site per model frame (name =
//! frame name); per foot a sole collision geometry centred on the caller's sole frame; a ground
//! plane; and the IMU sensors (`framequat`, `gyro`, `accelerometer`) at the IMU frame's site.
//!
//! Collision filtering: the floor has `contype=1 conaffinity=0`, every robot geom
//! `contype=0 conaffinity=1`, so the robot touches the floor and never itself. Besides the soles,
//! each body that carries no sole gets a small "crash" sphere at its origin (the joint centre), so
//! that a fall (a knee, the hips or the back on the ground) is a contact the plant reports.

use std::fmt::Write as _;

use exo_model::spatial::{Inertia, Mat3, Transform, Vec3};
use exo_model::{BaseKind, JointKind, Model};

use super::PlantError;
use super::convert::mat_to_quat;

/// Geometry of a sole in contact with the ground.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SoleShape {
    /// A box of the sole's length and width and this thickness (m), its bottom face on the sole
    /// frame. MuJoCo's box–plane collision gives up to 4 contacts, at the corners of the face.
    Box { thickness: f64 },
    /// A sphere of this radius (m) at each corner of the sole rectangle, tangent to the sole plane.
    CornerSpheres { radius: f64 },
}

/// One foot: the frame at the centre of the sole rectangle (on its bottom surface, z along the
/// sole normal, x forward) and the rectangle's size — `[feet.*]` of the problem TOML.
#[derive(Clone, Debug, PartialEq)]
pub struct FootSpec {
    /// A short name for reports (`left`, `right`).
    pub name: String,
    /// The sole frame (a model frame).
    pub frame: String,
    /// Length along the sole's x axis (m).
    pub length: f64,
    /// Width along the sole's y axis (m).
    pub width: f64,
    /// The 4 single-axis force-sensor frames, in the order front-left, front-right, back-left,
    /// back-right. `None`: `{frame}_front_left`, `{frame}_front_right`, `{frame}_back_left`,
    /// `{frame}_back_right`.
    pub sensor_frames: Option<[String; 4]>,
}

impl FootSpec {
    /// A foot with the default sensor frame names.
    pub fn new(name: &str, frame: &str, length: f64, width: f64) -> FootSpec {
        FootSpec { name: name.into(), frame: frame.into(), length, width, sensor_frames: None }
    }
    /// The 4 force-sensor frames (front-left, front-right, back-left, back-right).
    pub fn sensor_frame_names(&self) -> [String; 4] {
        self.sensor_frames
            .clone()
            .unwrap_or_else(|| exo_model::feet::SENSOR_CORNERS.map(|c| format!("{}_{c}", self.frame)))
    }
}

/// Settings of the simulated plant (what is not in the URDF).
#[derive(Clone, Debug, PartialEq)]
pub struct PlantSettings {
    /// Physics step (s), at most 1 ms. Default 0.5 ms.
    pub timestep: f64,
    /// Physics steps per control tick ([`super::Plant::step`]); default 2, a 1 kHz tick.
    pub substeps: usize,
    /// Sliding friction coefficient of the sole–ground contacts (the floor's and the soles'
    /// are both set to this; MuJoCo takes the maximum). Default 0.7 (`[contact] mu`).
    pub friction: f64,
    /// Iterations of MuJoCo's noslip solver (`<option noslip_iterations>`), a post-processing of
    /// the friction forces that removes the slow creep of soft contacts under a tangential load
    /// below the friction limit. Default 5: without it a stance sole crept 1.8 mm sideways and
    /// turned 3 mrad in yaw per 1 s step, so that a 10 s walk was fine but the flat-foot walk
    /// strayed sideways and fell at 96 s (foot-rolling at 124 s); with it the sole stays within
    /// 0.1 mm and 0.1 mrad over a stance (docs/plant.md). 0 disables it.
    pub noslip_iterations: usize,
    /// The feet in contact with the ground.
    pub feet: Vec<FootSpec>,
    /// Sole collision geometry. Default a 2 cm box.
    pub sole: SoleShape,
    /// Largest radius of the crash spheres at the origin of every non-foot body (m); 0 disables
    /// them. A body's sphere is at most half its origin's height above the lowest sole at the
    /// model's neutral configuration, so that it clears the ground while the robot stands,
    /// however small the robot ([`crash_radii`]).
    pub crash_radius: f64,
    /// Actuated joints held at a fixed angle [rad] in the plant (an equality constraint): arms, a
    /// waist, any joint the gait does not move and the robot file says to lock. Their actuators
    /// stay (a torque on a locked joint acts on both its bodies and cancels). Default none.
    pub locked_joints: Vec<(String, f64)>,
    /// The IMU frame (thesis §2.1.2: an IMU on the back). Default empty: the one the model
    /// implies ([`crate::robot_description::derived_imu_frame`]).
    pub imu_frame: String,
}

impl PlantSettings {
    /// Default settings with the given feet.
    pub fn new(feet: Vec<FootSpec>) -> PlantSettings {
        PlantSettings {
            timestep: 0.5e-3,
            substeps: 2,
            friction: 0.7,
            noslip_iterations: 5,
            feet,
            sole: SoleShape::Box { thickness: 0.02 },
            crash_radius: 0.05,
            imu_frame: String::new(),
            locked_joints: Vec::new(),
        }
    }
    /// Duration of one control tick (s).
    pub fn tick(&self) -> f64 {
        self.timestep * self.substeps as f64
    }
    /// Checks the values.
    pub fn validate(&self) -> Result<(), PlantError> {
        let bad = |m: String| Err(PlantError::Settings(m));
        if !(self.timestep > 0.0 && self.timestep <= 1e-3) {
            return bad(format!("timestep {} s must be in (0, 1 ms]", self.timestep));
        }
        if self.substeps == 0 || self.substeps > 100 {
            return bad(format!("substeps {} must be in [1, 100]", self.substeps));
        }
        if !(self.friction.is_finite() && self.friction > 0.0) {
            return bad(format!("friction {} must be positive", self.friction));
        }
        if let Some((name, a)) = self.locked_joints.iter().find(|(_, a)| !a.is_finite()) {
            return bad(format!("locked joint `{name}`: angle {a} must be finite"));
        }
        if self.noslip_iterations > 1000 {
            return bad(format!("noslip_iterations {} must be at most 1000", self.noslip_iterations));
        }
        if !(self.crash_radius.is_finite() && self.crash_radius >= 0.0) {
            return bad(format!("crash_radius {} must be ≥ 0", self.crash_radius));
        }
        match self.sole {
            SoleShape::Box { thickness: t } | SoleShape::CornerSpheres { radius: t } => {
                if !(t.is_finite() && t > 0.0) {
                    return bad(format!("sole thickness/radius {t} must be positive"));
                }
            }
        }
        for f in &self.feet {
            if !(f.length.is_finite() && f.length > 0.0 && f.width.is_finite() && f.width > 0.0) {
                return bad(format!("foot `{}`: length {} and width {} must be positive", f.name, f.length, f.width));
            }
        }
        Ok(())
    }
}

/// Names the generated MJCF uses, for the plant to look up.
pub mod names {
    /// The free joint.
    pub const FREE_JOINT: &str = "exo_root";
    /// The ground plane geom.
    pub const FLOOR: &str = "exo_floor";
    /// IMU sensors.
    pub const IMU_QUAT: &str = "exo_imu_quat";
    pub const IMU_GYRO: &str = "exo_imu_gyro";
    pub const IMU_ACC: &str = "exo_imu_acc";
    /// Sole geoms: `exo_sole_{foot}` (box) or `exo_sole_{foot}_{k}` (spheres).
    pub fn sole(foot: &str) -> String {
        format!("exo_sole_{foot}")
    }
    /// Crash sphere of a body.
    pub fn crash(body: &str) -> String {
        format!("exo_crash_{body}")
    }
}

fn fmt(x: f64) -> String {
    // Shortest round-trip representation: the XML carries the model's exact f64 values.
    if x == 0.0 { "0".into() } else { format!("{x:?}") }
}
fn fmt3(v: &Vec3<f64>) -> String {
    format!("{} {} {}", fmt(v.0[0]), fmt(v.0[1]), fmt(v.0[2]))
}
fn fmt_quat(r: &Mat3<f64>) -> String {
    let q = mat_to_quat(r);
    format!("{} {} {} {}", fmt(q[0]), fmt(q[1]), fmt(q[2]), fmt(q[3]))
}
fn pose_attrs(x: &Transform<f64>) -> String {
    format!("pos=\"{}\" quat=\"{}\"", fmt3(&x.trans), fmt_quat(&x.rot))
}
fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Mass, CoM and inertia about the CoM (body frame) of a model inertia.
pub fn inertia_at_com(i: &Inertia<f64>) -> Option<(f64, Vec3<f64>, Mat3<f64>)> {
    let c = i.com()?;
    let cx = Mat3::skew(&c);
    // I_o = I_c − m [c]×², so I_c = I_o + m [c]×².
    let i_c = i.i_o.add_mat(&cx.mul_mat(&cx).scale(i.mass));
    Some((i.mass, c, i_c))
}

/// The MJCF of `model` with `settings`.
pub fn generate(model: &Model, settings: &PlantSettings) -> Result<String, PlantError> {
    generate_with(model, settings, None)
}

/// The MJCF of [`generate`] for MuJoCo's renderer (`crate::video`): the same bodies and joints
/// (so the plant's `qpos` poses it), plus what only a picture needs — a capsule from each body to
/// each child joint (no contact, no mass: the compiler takes no inertia from geoms), a checkered
/// floor, and an offscreen buffer of `width` × `height` pixels.
pub fn generate_for_video(
    model: &Model,
    settings: &PlantSettings,
    width: u32,
    height: u32,
) -> Result<String, PlantError> {
    generate_with(model, settings, Some((width, height)))
}

fn generate_with(model: &Model, settings: &PlantSettings, video: Option<(u32, u32)>) -> Result<String, PlantError> {
    settings.validate()?;
    let n = model.joints.len();
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut top: Vec<usize> = Vec::new(); // moving bodies attached to the world
    let root = match model.base {
        BaseKind::Floating => {
            let r = model.joints.iter().position(|j| j.is_base && j.link == model.root_link).ok_or_else(|| {
                PlantError::Model(format!("no virtual base joint carries the root link `{}`", model.root_link))
            })?;
            Some(r)
        }
        BaseKind::Fixed => None,
    };
    for (i, j) in model.joints.iter().enumerate() {
        if j.is_base {
            continue;
        }
        match j.parent {
            Some(p) if model.joints[p].is_base => {
                if Some(p) != root {
                    return Err(PlantError::Model(format!("joint `{}` hangs from a virtual base joint", j.name)));
                }
                children[p].push(i);
            }
            Some(p) => children[p].push(i),
            None => top.push(i),
        }
    }
    // Frames by body (None: the world).
    let mut frames_of: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut world_frames = Vec::new();
    for (k, f) in model.frames.iter().enumerate() {
        match f.parent {
            Some(b) => frames_of[b].push(k),
            None => world_frames.push(k),
        }
    }
    // Soles by body.
    let mut soles_of: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (k, foot) in settings.feet.iter().enumerate() {
        let fid = model.frame_id(&foot.frame).ok_or_else(|| {
            PlantError::Model(format!("foot `{}`: no frame `{}` in the model", foot.name, foot.frame))
        })?;
        let b = model.frames[fid].parent.ok_or_else(|| {
            PlantError::Model(format!("foot `{}`: frame `{}` is fixed to the world", foot.name, foot.frame))
        })?;
        for s in foot.sensor_frame_names() {
            if model.frame_id(&s).is_none() {
                return Err(PlantError::Model(format!(
                    "foot `{}`: no force-sensor frame `{s}` in the model",
                    foot.name
                )));
            }
        }
        soles_of[b].push(k);
    }
    let imu_frame = crate::robot_description::imu_frame_or_derived(model, &settings.imu_frame);
    if model.frame_id(&imu_frame).is_none() {
        return Err(PlantError::Model(format!("no IMU frame `{imu_frame}` in the model")));
    }

    let mu = fmt(settings.friction);
    let mut x = String::new();
    let _ = writeln!(x, "<mujoco model=\"{}\">", xml_escape(&model.name));
    let _ = writeln!(
        x,
        "  <compiler angle=\"radian\" inertiafromgeom=\"false\" balanceinertia=\"false\" boundmass=\"0\" boundinertia=\"0\"/>"
    );
    let g = model.gravity;
    let _ = writeln!(
        x,
        "  <option timestep=\"{}\" gravity=\"{}\" noslip_iterations=\"{}\"/>",
        fmt(settings.timestep),
        fmt3(&g),
        settings.noslip_iterations
    );
    let _ = writeln!(x, "  <size njmax=\"1000\" nconmax=\"200\"/>");
    if let Some((w, h)) = video {
        let _ = writeln!(
            x,
            "  <visual><global offwidth=\"{w}\" offheight=\"{h}\"/><quality shadowsize=\"2048\"/><headlight ambient=\"0.35 0.35 0.35\" diffuse=\"0.6 0.6 0.6\"/></visual>"
        );
        let _ = writeln!(
            x,
            "  <asset><texture name=\"exo_floor\" type=\"2d\" builtin=\"checker\" rgb1=\"0.80 0.82 0.84\" rgb2=\"0.70 0.72 0.75\" width=\"512\" height=\"512\"/><texture type=\"skybox\" builtin=\"gradient\" rgb1=\"0.55 0.7 0.85\" rgb2=\"0.95 0.97 1\" width=\"64\" height=\"64\"/><material name=\"exo_floor\" texture=\"exo_floor\" texrepeat=\"4 4\" texuniform=\"true\"/></asset>"
        );
    }
    let _ = writeln!(x, "  <default>");
    let _ = writeln!(x, "    <geom contype=\"0\" conaffinity=\"1\" condim=\"3\" friction=\"{mu} 0.005 0.0001\"/>");
    let _ = writeln!(x, "    <site size=\"0.005\"/>");
    let _ = writeln!(x, "  </default>");
    let _ = writeln!(x, "  <worldbody>");
    let _ = writeln!(
        x,
        "    <geom name=\"{}\" type=\"plane\" size=\"0 0 0.05\" contype=\"1\" conaffinity=\"0\" friction=\"{mu} 0.005 0.0001\"{}/>",
        names::FLOOR,
        if video.is_some() { " material=\"exo_floor\"" } else { "" }
    );
    for &k in &world_frames {
        let f = &model.frames[k];
        let _ = writeln!(x, "    <site name=\"{}\" {}/>", xml_escape(&f.name), pose_attrs(&f.placement));
    }
    let crash_radii = crash_radii(model, settings);
    let ctx = Ctx {
        model,
        settings,
        children: &children,
        frames_of: &frames_of,
        soles_of: &soles_of,
        crash_radii: &crash_radii,
        video: video.is_some(),
    };
    if let Some(r) = root {
        ctx.body(&mut x, r, 2, true)?;
    }
    for &t in &top {
        ctx.body(&mut x, t, 2, false)?;
    }
    let _ = writeln!(x, "  </worldbody>");
    let _ = writeln!(x, "  <actuator>");
    for j in model.actuated() {
        let e = j.limits.effort;
        let range = if e.is_finite() {
            format!(" ctrllimited=\"true\" ctrlrange=\"{} {}\"", fmt(-e), fmt(e))
        } else {
            " ctrllimited=\"false\"".to_string()
        };
        let name = xml_escape(&j.name);
        let _ = writeln!(x, "    <motor name=\"{name}\" joint=\"{name}\" gear=\"1\"{range}/>");
    }
    let _ = writeln!(x, "  </actuator>");
    if !settings.locked_joints.is_empty() {
        let _ = writeln!(x, "  <equality>");
        for (name, angle) in &settings.locked_joints {
            let j = model.joint_id(name).map(|j| &model.joints[j]).filter(|j| !j.is_base).ok_or_else(|| {
                PlantError::Model(format!("locked joint `{name}`: no such actuated joint in the model"))
            })?;
            if !(angle.is_finite() && *angle >= j.limits.lower && *angle <= j.limits.upper) {
                return Err(PlantError::Model(format!(
                    "locked joint `{name}`: {angle} rad is outside its limits [{}, {}]",
                    j.limits.lower, j.limits.upper
                )));
            }
            let _ = writeln!(x, "    <joint joint1=\"{}\" polycoef=\"{} 0 0 0 0\"/>", xml_escape(name), fmt(*angle));
        }
        let _ = writeln!(x, "  </equality>");
    }
    let imu = xml_escape(&imu_frame);
    let _ = writeln!(x, "  <sensor>");
    let _ = writeln!(x, "    <framequat name=\"{}\" objtype=\"site\" objname=\"{imu}\"/>", names::IMU_QUAT);
    let _ = writeln!(x, "    <gyro name=\"{}\" site=\"{imu}\"/>", names::IMU_GYRO);
    let _ = writeln!(x, "    <accelerometer name=\"{}\" site=\"{imu}\"/>", names::IMU_ACC);
    let _ = writeln!(x, "  </sensor>");
    let _ = writeln!(x, "</mujoco>");
    Ok(x)
}

struct Ctx<'a> {
    model: &'a Model,
    settings: &'a PlantSettings,
    children: &'a [Vec<usize>],
    frames_of: &'a [Vec<usize>],
    soles_of: &'a [Vec<usize>],
    crash_radii: &'a [f64],
    /// The renderer's model: capsules along the links.
    video: bool,
}

/// The crash sphere radius of every body: `min(crash_radius, h_b / 2)` with `h_b` the height of
/// the body's origin (its joint centre) above the lowest sole frame at the model's neutral
/// configuration; 0 for a body at or below the soles (it gets no sphere) and for the feet.
pub fn crash_radii(model: &Model, settings: &PlantSettings) -> Vec<f64> {
    let mut data = exo_model::Data::<f64>::new(model);
    exo_model::forward_kinematics(model, &mut data, &model.neutral());
    let lowest = settings
        .feet
        .iter()
        .filter_map(|f| model.frame_id(&f.frame))
        .map(|k| exo_model::frame_placement(model, &data, k).trans.0[2])
        .fold(f64::INFINITY, f64::min);
    (0..model.joints.len())
        .map(|b| {
            let h = data.o_x_i[b].trans.0[2] - lowest;
            // Half the height, unless that is the full radius but for rounding (a joint exactly
            // twice the radius above the soles keeps it, bit for bit).
            let half = 0.5 * h;
            if !(h.is_finite() && h > 0.0) {
                0.0
            } else if half >= settings.crash_radius * (1.0 - 1e-9) {
                settings.crash_radius
            } else {
                half
            }
        })
        .collect()
}

impl Ctx<'_> {
    fn body(&self, x: &mut String, b: usize, depth: usize, free: bool) -> Result<(), PlantError> {
        let j = &self.model.joints[b];
        let pad = "  ".repeat(depth);
        let name = xml_escape(&j.link);
        if free {
            // The root body starts at the world origin; its pose is the free joint's qpos.
            let _ = writeln!(x, "{pad}<body name=\"{name}\">");
            let _ = writeln!(x, "{pad}  <freejoint name=\"{}\"/>", names::FREE_JOINT);
        } else {
            let _ = writeln!(x, "{pad}<body name=\"{name}\" {}>", pose_attrs(&j.placement));
            let kind = match j.kind {
                JointKind::Revolute => "hinge",
                JointKind::Prismatic => "slide",
            };
            let l = &j.limits;
            let range = if l.lower.is_finite() && l.upper.is_finite() {
                format!(" limited=\"true\" range=\"{} {}\"", fmt(l.lower), fmt(l.upper))
            } else {
                " limited=\"false\"".to_string()
            };
            // The actuator's reflected inertia (URDF <transmission>), as in M(q) of exo-model.
            let armature = if j.armature > 0.0 { format!(" armature=\"{}\"", fmt(j.armature)) } else { String::new() };
            let _ = writeln!(
                x,
                "{pad}  <joint name=\"{}\" type=\"{kind}\" axis=\"{}\"{range}{armature}/>",
                xml_escape(&j.name),
                fmt3(&j.axis.vector())
            );
        }
        match inertia_at_com(&j.inertia) {
            Some((m, c, i)) if m > 0.0 => {
                let t = &i.0;
                let _ = writeln!(
                    x,
                    "{pad}  <inertial pos=\"{}\" mass=\"{}\" fullinertia=\"{} {} {} {} {} {}\"/>",
                    fmt3(&c),
                    fmt(m),
                    fmt(t[0][0]),
                    fmt(t[1][1]),
                    fmt(t[2][2]),
                    fmt(t[0][1]),
                    fmt(t[0][2]),
                    fmt(t[1][2])
                );
            }
            _ => {
                return Err(PlantError::Model(format!(
                    "body `{}` is massless: MuJoCo needs a positive mass and inertia on every moving body",
                    j.link
                )));
            }
        }
        for &k in &self.frames_of[b] {
            let f = &self.model.frames[k];
            let _ = writeln!(x, "{pad}  <site name=\"{}\" {}/>", xml_escape(&f.name), pose_attrs(&f.placement));
        }
        for &k in &self.soles_of[b] {
            let foot = &self.settings.feet[k];
            let fid = self.model.frame_id(&foot.frame).expect("checked in generate");
            let xs = self.model.frames[fid].placement;
            let gname = names::sole(&foot.name);
            match self.settings.sole {
                SoleShape::Box { thickness } => {
                    let centre = xs.act_point(&Vec3([0.0, 0.0, thickness / 2.0]));
                    let pose = Transform { rot: xs.rot, trans: centre };
                    let _ = writeln!(
                        x,
                        "{pad}  <geom name=\"{gname}\" type=\"box\" size=\"{} {} {}\" {}/>",
                        fmt(foot.length / 2.0),
                        fmt(foot.width / 2.0),
                        fmt(thickness / 2.0),
                        pose_attrs(&pose)
                    );
                }
                SoleShape::CornerSpheres { radius } => {
                    let corners = [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)];
                    for (c, (sx, sy)) in corners.iter().enumerate() {
                        let p = xs.act_point(&Vec3([sx * foot.length / 2.0, sy * foot.width / 2.0, radius]));
                        let _ = writeln!(
                            x,
                            "{pad}  <geom name=\"{gname}_{c}\" type=\"sphere\" size=\"{}\" pos=\"{}\"/>",
                            fmt(radius),
                            fmt3(&p)
                        );
                    }
                }
            }
        }
        if self.soles_of[b].is_empty() && self.crash_radii[b] > 0.0 {
            let _ = writeln!(
                x,
                "{pad}  <geom name=\"{}\" type=\"sphere\" size=\"{}\" mass=\"0\"/>",
                xml_escape(&names::crash(&j.link)),
                fmt(self.crash_radii[b])
            );
        }
        if self.video {
            // The root body (a trunk): a thick capsule from its origin to twice its centre of
            // mass, when that is away from the origin.
            if free && let Some((_, c, _)) = inertia_at_com(&j.inertia) {
                let tip = Vec3([2.0 * c.0[0], 2.0 * c.0[1], 2.0 * c.0[2]]);
                if tip.norm() > 0.1 {
                    let _ = writeln!(
                        x,
                        "{pad}  <geom type=\"capsule\" fromto=\"0 0 0 {}\" size=\"0.09\" contype=\"0\" conaffinity=\"0\" rgba=\"0.45 0.5 0.6 1\"/>",
                        fmt3(&tip)
                    );
                }
            }
            for &c in &self.children[b] {
                let p = self.model.joints[c].placement.trans;
                if p.norm() > 1e-6 {
                    let _ = writeln!(
                        x,
                        "{pad}  <geom type=\"capsule\" fromto=\"0 0 0 {}\" size=\"0.03\" contype=\"0\" conaffinity=\"0\" rgba=\"0.55 0.6 0.68 1\"/>",
                        fmt3(&p)
                    );
                }
            }
        }
        for &c in &self.children[b] {
            self.body(x, c, depth + 1, false)?;
        }
        let _ = writeln!(x, "{pad}</body>");
        Ok(())
    }
}
