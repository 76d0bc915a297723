//! URDF → [`Model`] (through `urdf-rs`).
//!
//! Revolute, continuous and prismatic joints become model joints; fixed
//! joints are merged: the child's inertia is added to its moving ancestor
//! and the child link stays reachable as a [`Frame`]. Every link is a frame.
//! `<transmission>` elements give the actuators' reflected inertia
//! ([`crate::transmission`]).
//!
//! Geometry (`<visual>`, `<collision>`, meshes with `package://` or `file://` paths) is not
//! needed and never read. Links without `<inertial>` are massless frames; point masses and
//! CAD round-off in inertia tensors are accepted ([`INERTIA_REL_TOL`]). `floating`, `planar`
//! and `<mimic>` joints, and revolute or prismatic joints without `<limit>`, are refused naming
//! the joint. docs/model.md has the table of what each URDF feature becomes.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use quick_xml::Reader;
use quick_xml::events::Event;

use crate::error::ModelError;
use crate::model::{Axis, BaseKind, Frame, Joint, JointKind, JointLimits, Model, STANDARD_GRAVITY};
use crate::spatial::{Inertia, Mat3, Transform, Vec3};

/// Loads a URDF file.
pub fn load_urdf(path: &Path, base: BaseKind) -> Result<Model, ModelError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io { path: p.clone(), source })?;
    parse_urdf(&text, &p, base)
}

/// Parses URDF text; `origin` names it in errors (a file path or `<string>`).
pub fn parse_urdf(text: &str, origin: &str, base: BaseKind) -> Result<Model, ModelError> {
    let path = origin.to_string();
    let robot = urdf_rs::read_from_string(text).map_err(|e| {
        let message = e.to_string();
        // urdf-rs names the missing attribute of a <limit> but not its joint: find it.
        let named = ["effort", "velocity"]
            .into_iter()
            .find(|a| message.contains(&format!("missing field `{a}`")))
            .and_then(|a| {
                let limits = joint_limits(text, &path).ok()?;
                let lacking = limits.into_iter().find(|l| if a == "effort" { !l.effort } else { !l.velocity })?;
                Some((lacking.joint, a))
            });
        match named {
            Some((joint, attr)) => ModelError::BadJoint {
                path: path.clone(),
                joint,
                message: format!("<limit> has no `{attr}` attribute (required before URDF 1.2)"),
            },
            None => ModelError::Malformed { path: path.clone(), message },
        }
    })?;
    let limited: HashSet<String> = joint_limits(text, &path)?.into_iter().map(|l| l.joint).collect();
    let mut model = build(&robot, &path, base, &limited)?;
    for t in crate::transmission::parse_transmissions(text, &path)? {
        let Some(j) = model.joints.iter_mut().find(|j| !j.is_base && j.name == t.joint) else {
            let fixed = robot.joints.iter().any(|j| j.name == t.joint);
            return Err(ModelError::Invalid {
                path,
                message: format!(
                    "transmission `{}` drives joint `{}`, {}",
                    t.name,
                    t.joint,
                    if fixed { "a fixed joint" } else { "which the URDF does not have" }
                ),
            });
        };
        if j.armature != 0.0 {
            return Err(ModelError::Duplicate { path, what: "transmission for joint", name: t.joint });
        }
        j.armature = t.armature();
        if !j.armature.is_finite() {
            return Err(ModelError::Invalid {
                path,
                message: format!(
                    "transmission `{}`: the reflected inertia J N² of rotor inertia {} and gear ratio {} overflows",
                    t.name, t.rotor_inertia, t.gear_ratio
                ),
            });
        }
    }
    Ok(model)
}

/// The URDF spelling of a joint type.
fn type_name(t: &urdf_rs::JointType) -> &'static str {
    use urdf_rs::JointType as T;
    match t {
        T::Revolute => "revolute",
        T::Continuous => "continuous",
        T::Prismatic => "prismatic",
        T::Fixed => "fixed",
        T::Floating => "floating",
        T::Planar => "planar",
        T::Spherical => "spherical",
    }
}

/// A `<limit>` child of a `<joint>` directly under `<robot>` (`<transmission>` and `<gazebo>`
/// have their own), and which of its attributes urdf-rs may need.
struct LimitElement {
    joint: String,
    effort: bool,
    velocity: bool,
}

/// Every joint `<limit>` of the file, in document order, by a plain XML scan. urdf-rs fills a
/// missing `<limit>` with zeros, which would lock a revolute or prismatic joint at 0 without a
/// word (the URDF specification requires it on those joints, urdfdom refuses them too), and it
/// names neither the joint of a `<limit>` that lacks a required attribute: this scan does.
fn joint_limits(text: &str, origin: &str) -> Result<Vec<LimitElement>, ModelError> {
    let malformed = |message: String| ModelError::Malformed { path: origin.to_string(), message };
    let mut reader = Reader::from_str(text);
    let mut depth = 0usize;
    let mut joint: Option<String> = None;
    let mut out = Vec::new();
    let limit = |joint: &Option<String>, e: &quick_xml::events::BytesStart| {
        let has = |key: &[u8]| e.attributes().flatten().any(|a| a.key.as_ref() == key);
        joint.clone().map(|joint| LimitElement { joint, effort: has(b"effort"), velocity: has(b"velocity") })
    };
    loop {
        let event = reader
            .read_event()
            .map_err(|e| malformed(format!("XML error at byte {}: {e}", reader.error_position())))?;
        match event {
            Event::Eof => break,
            Event::Start(e) => {
                depth += 1;
                if depth == 2 && e.name().as_ref() == b"joint" {
                    joint = crate::transmission::attribute(&e, b"name", origin)?;
                } else if depth == 3 && e.name().as_ref() == b"limit" {
                    out.extend(limit(&joint, &e));
                }
            }
            Event::Empty(e) if depth == 2 && e.name().as_ref() == b"limit" => out.extend(limit(&joint, &e)),
            Event::End(_) => {
                if depth == 2 {
                    joint = None;
                }
                depth = depth.saturating_sub(1);
            }
            _ => {}
        }
    }
    Ok(out)
}

/// Whether every number of an `<origin>` is finite.
fn finite_pose(o: &urdf_rs::Pose) -> bool {
    o.xyz.iter().chain(o.rpy.iter()).all(|x| x.is_finite())
}

fn finite_transform(x: &Transform<f64>) -> bool {
    x.trans.0.iter().chain(x.rot.0.iter().flatten()).all(|v| v.is_finite())
}

fn finite_inertia(i: &Inertia<f64>) -> bool {
    i.mass.is_finite() && i.h.0.iter().chain(i.i_o.0.iter().flatten()).all(|v| v.is_finite())
}

fn pose(o: &urdf_rs::Pose) -> Transform<f64> {
    Transform { rot: Mat3::from_rpy(o.rpy[0], o.rpy[1], o.rpy[2]), trans: Vec3([o.xyz[0], o.xyz[1], o.xyz[2]]) }
}

/// Principal moments below zero accepted as round-off, relative to the tensor's largest
/// principal moment (see [`INERTIA_ABS_TOL`]).
///
/// CAD exports and hand-rounded values carry errors around the last printed digit; `1e-6`
/// covers values printed with 7 or more significant digits, and a clamped moment that small
/// changes no dynamics measurably. Anything more negative is a modelling error.
pub const INERTIA_REL_TOL: f64 = 1e-6;

/// Absolute floor (kg m²) added to `INERTIA_REL_TOL · max |λ|`: a tensor that is all round-off
/// (a point mass written as `1e-15`s) is accepted. A 1 g body 1 mm across has 1e-10 kg m².
pub const INERTIA_ABS_TOL: f64 = 1e-12;

/// The link's spatial inertia at the link frame.
///
/// What is checked is what a rigid body can have: mass > 0 and a symmetric rotational inertia
/// at the CoM whose principal moments λ₁ ≤ λ₂ ≤ λ₃ are ≥ 0 and satisfy the triangle inequality
/// λ₁ + λ₂ ≥ λ₃, both to `tol = INERTIA_REL_TOL · λ₃ + INERTIA_ABS_TOL`. Positive *semi*-definite
/// is valid: an all-zero tensor is a point mass (sensor and camera links), and a thin rod has a
/// zero moment. Principal moments in `[-tol, 0)` are clamped to zero. Only the merged moving
/// bodies' inertia matters to the algorithms, and a singular mass matrix is reported by
/// [`crate::forward_dynamics`]. A link without `<inertial>` (mass 0, zero tensor) is a massless
/// frame; mass 0 with a non-zero tensor, or a negative mass, is refused.
fn link_inertia(link: &urdf_rs::Link, path: &str) -> Result<Inertia<f64>, ModelError> {
    let inertial = &link.inertial;
    let m = inertial.mass.value;
    let i = &inertial.inertia;
    let t = nalgebra::Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
    let all_zero = t.iter().all(|x| *x == 0.0);
    if !m.is_finite() || t.iter().any(|x| !x.is_finite()) {
        return Err(ModelError::Malformed {
            path: path.to_string(),
            message: format!("link `{}`: non-finite mass or inertia", link.name),
        });
    }
    if !finite_pose(&inertial.origin) {
        return Err(ModelError::Malformed {
            path: path.to_string(),
            message: format!("link `{}`: non-finite <inertial> <origin>", link.name),
        });
    }
    if m == 0.0 && all_zero {
        // A link without <inertial>: a massless frame.
        return Ok(Inertia::zeros());
    }
    if m <= 0.0 {
        return Err(ModelError::NonPositiveMass { path: path.to_string(), link: link.name.clone(), mass: m });
    }
    let eig = t.symmetric_eigen();
    let mut moments = [eig.eigenvalues[0], eig.eigenvalues[1], eig.eigenvalues[2]];
    moments.sort_by(f64::total_cmp);
    let [a, b, c] = moments;
    let tol = INERTIA_REL_TOL * a.abs().max(c.abs()) + INERTIA_ABS_TOL;
    let bad = |detail: String| ModelError::BadInertia { path: path.to_string(), link: link.name.clone(), detail };
    if a < -tol {
        return Err(bad(format!(
            "principal moments {a:.6e}, {b:.6e}, {c:.6e} kg m²: {a:.3e} is negative (round-off down to -{tol:.3e} is accepted)"
        )));
    }
    if a + b < c - tol {
        return Err(bad(format!(
            "principal moments {a:.6e}, {b:.6e}, {c:.6e} kg m² violate the triangle inequality I1 + I2 >= I3 that every rigid body satisfies"
        )));
    }
    let t = if eig.eigenvalues.iter().any(|&l| l < 0.0) {
        // Round-off: clamp the negative principal moments to zero.
        let d = nalgebra::Matrix3::from_diagonal(&eig.eigenvalues.map(|l| l.max(0.0)));
        let v = eig.eigenvectors;
        let r = v * d * v.transpose();
        (r + r.transpose()) * 0.5
    } else {
        t
    };
    let t =
        Mat3([[t[(0, 0)], t[(0, 1)], t[(0, 2)]], [t[(1, 0)], t[(1, 1)], t[(1, 2)]], [t[(2, 0)], t[(2, 1)], t[(2, 2)]]]);
    // Inertia given at the inertial origin, in the inertial frame.
    let o = pose(&inertial.origin);
    let i_c = o.rot.mul_mat(&t).mul_mat(&o.rot.transpose());
    let out = Inertia::from_com(m, o.trans, i_c);
    if !finite_inertia(&out) {
        return Err(bad("the inertia about the link frame overflows (CoM offset or mass too large)".into()));
    }
    Ok(out)
}

fn build(robot: &urdf_rs::Robot, path: &str, base: BaseKind, limited: &HashSet<String>) -> Result<Model, ModelError> {
    let p = || path.to_string();
    let mut link_index: HashMap<&str, usize> = HashMap::new();
    for (k, l) in robot.links.iter().enumerate() {
        if link_index.insert(l.name.as_str(), k).is_some() {
            return Err(ModelError::Duplicate { path: p(), what: "link", name: l.name.clone() });
        }
    }
    if robot.links.is_empty() {
        return Err(ModelError::Invalid { path: p(), message: "the URDF has no <link>".into() });
    }
    let mut joint_names: HashMap<&str, ()> = HashMap::new();
    let mut parent_of: Vec<Option<usize>> = vec![None; robot.links.len()]; // joint index
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
    for (k, j) in robot.joints.iter().enumerate() {
        if joint_names.insert(j.name.as_str(), ()).is_some() {
            return Err(ModelError::Duplicate { path: p(), what: "joint", name: j.name.clone() });
        }
        let lookup = |name: &str, role: &'static str| {
            link_index.get(name).copied().ok_or_else(|| ModelError::UnknownLink {
                path: p(),
                joint: j.name.clone(),
                role,
                link: name.to_string(),
            })
        };
        let parent = lookup(&j.parent.link, "parent")?;
        let child = lookup(&j.child.link, "child")?;
        if let Some(first) = parent_of[child] {
            return Err(ModelError::TwoParents {
                path: p(),
                link: j.child.link.clone(),
                first: robot.joints[first].name.clone(),
                second: j.name.clone(),
            });
        }
        parent_of[child] = Some(k);
        children[parent].push(k);
    }
    let roots: Vec<usize> = (0..robot.links.len()).filter(|&l| parent_of[l].is_none()).collect();
    match roots.len() {
        0 => {
            return Err(ModelError::Cycle { path: p(), link: robot.links[0].name.clone() });
        }
        1 => {}
        _ => {
            return Err(ModelError::SeveralRoots {
                path: p(),
                roots: roots.iter().map(|&l| robot.links[l].name.clone()).collect(),
            });
        }
    }
    let root = roots[0];
    let root_name = robot.links[root].name.clone();

    let mut joints: Vec<Joint> = Vec::new();
    let frames: Vec<Frame> = Vec::new();
    let n_base = if base == BaseKind::Floating { 6 } else { 0 };
    // The root body: the last virtual base joint, or the world.
    let root_body: Option<usize> = if base == BaseKind::Floating {
        // Chain order x, y, z, yaw, pitch, roll gives R = Rz Ry Rx; q keeps
        // (x, y, z, roll, pitch, yaw).
        let spec: [(JointKind, Axis, usize); 6] = [
            (JointKind::Prismatic, Axis::X, 0),
            (JointKind::Prismatic, Axis::Y, 1),
            (JointKind::Prismatic, Axis::Z, 2),
            (JointKind::Revolute, Axis::Z, 5),
            (JointKind::Revolute, Axis::Y, 4),
            (JointKind::Revolute, Axis::X, 3),
        ];
        for (k, (kind, axis, idx)) in spec.into_iter().enumerate() {
            let name = Model::BASE_NAMES[idx];
            joints.push(Joint {
                name: name.to_string(),
                link: if k == 5 { root_name.clone() } else { format!("{name}_virtual") },
                parent: if k == 0 { None } else { Some(k - 1) },
                placement: Transform::identity(),
                kind,
                axis,
                idx,
                limits: JointLimits::NONE,
                is_base: true,
                inertia: Inertia::zeros(),
                armature: 0.0,
            });
        }
        Some(5)
    } else {
        None
    };

    // Depth-first walk in URDF order, so that model order is preorder
    // (a whole leg, then the other).
    let mut walk = Walk {
        robot,
        path,
        link_index: &link_index,
        children: &children,
        joints,
        frames,
        visited: vec![false; robot.links.len()],
        next_idx: n_base,
        limited,
    };
    walk.visit(root, root_body, Transform::identity())?;
    let Walk { joints, frames, visited, .. } = walk;
    if let Some(l) = (0..robot.links.len()).find(|&l| !visited[l]) {
        return Err(ModelError::Cycle { path: p(), link: robot.links[l].name.clone() });
    }
    let supports = joints
        .iter()
        .enumerate()
        .map(|(i, _)| {
            let mut s = vec![i];
            let mut k = i;
            while let Some(pk) = joints[k].parent {
                s.push(pk);
                k = pk;
            }
            s.reverse();
            s
        })
        .collect();
    let mass: f64 = joints.iter().map(|j| j.inertia.mass).sum();
    if base == BaseKind::Floating && (mass.is_nan() || mass <= 0.0) {
        return Err(ModelError::Invalid {
            path: p(),
            message: "a floating-base model needs a positive total mass".into(),
        });
    }
    Ok(Model {
        name: robot.name.clone(),
        base,
        root_link: root_name,
        joints,
        frames,
        gravity: Vec3([0.0, 0.0, -STANDARD_GRAVITY]),
        supports,
        mass,
    })
}

/// A velocity or effort bound: `0` (how URDFs write "unknown"), a missing value and anything
/// not positive and finite mean unbounded.
fn positive_or_inf(x: f64) -> f64 {
    if x > 0.0 && x.is_finite() { x } else { f64::INFINITY }
}

struct Walk<'a> {
    robot: &'a urdf_rs::Robot,
    path: &'a str,
    link_index: &'a HashMap<&'a str, usize>,
    children: &'a [Vec<usize>],
    joints: Vec<Joint>,
    frames: Vec<Frame>,
    visited: Vec<bool>,
    next_idx: usize,
    /// Joints that have a `<limit>` element.
    limited: &'a HashSet<String>,
}

impl Walk<'_> {
    /// Visits `link`, welded to `body` at `x_body_link`, then its subtree.
    fn visit(&mut self, link: usize, body: Option<usize>, x_body_link: Transform<f64>) -> Result<(), ModelError> {
        let p = || self.path.to_string();
        self.visited[link] = true;
        let l = &self.robot.links[link];
        let inertia = link_inertia(l, self.path)?;
        if let Some(b) = body
            && inertia.mass != 0.0
        {
            // (A massless frame adds nothing; transforming its zeros far away would make NaN.)
            self.joints[b].inertia += inertia.transformed(&x_body_link);
            if !finite_inertia(&self.joints[b].inertia) {
                return Err(ModelError::BadInertia {
                    path: p(),
                    link: l.name.clone(),
                    detail: "the inertia of its body overflows (welded too far away, or too large)".into(),
                });
            }
        } // else welded to the world: no effect on the dynamics
        self.frames.push(Frame { name: l.name.clone(), parent: body, placement: x_body_link });
        for &jk in &self.children[link] {
            let j = &self.robot.joints[jk];
            let child = self.link_index[j.child.link.as_str()];
            if !finite_pose(&j.origin) {
                return Err(ModelError::BadJoint {
                    path: p(),
                    joint: j.name.clone(),
                    message: "non-finite <origin>".into(),
                });
            }
            let x_body_joint = x_body_link.compose(&pose(&j.origin));
            if !finite_transform(&x_body_joint) {
                return Err(ModelError::BadJoint {
                    path: p(),
                    joint: j.name.clone(),
                    message: "its placement overflows (the fixed joints' <origin>s add up beyond f64)".into(),
                });
            }
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => {
                    self.visit(child, body, x_body_joint)?;
                    continue;
                }
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointKind::Revolute,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                ref other => {
                    return Err(ModelError::BadJoint {
                        path: p(),
                        joint: j.name.clone(),
                        message: format!(
                            "joint type `{}` is not supported: joints are revolute, continuous, prismatic or fixed \
                             (the root link's floating base is added by the loader, not written as a joint)",
                            type_name(other)
                        ),
                    });
                }
            };
            if let Some(mimic) = &j.mimic {
                return Err(ModelError::BadJoint {
                    path: p(),
                    joint: j.name.clone(),
                    message: format!(
                        "mimics joint `{}` (multiplier {}, offset {}): mimic joints are not supported; \
                         remove <mimic> to make it an independent joint, or make it fixed",
                        mimic.joint,
                        mimic.multiplier.unwrap_or(1.0),
                        mimic.offset.unwrap_or(0.0)
                    ),
                });
            }
            let a = Vec3(*j.axis.xyz);
            let n = a.norm();
            if !(n.is_finite() && n > 1e-9) {
                return Err(ModelError::BadJoint {
                    path: p(),
                    joint: j.name.clone(),
                    message: "zero or non-finite <axis>".into(),
                });
            }
            let limits = if matches!(j.joint_type, urdf_rs::JointType::Continuous) {
                JointLimits {
                    velocity: positive_or_inf(j.limit.velocity),
                    effort: positive_or_inf(j.limit.effort),
                    ..JointLimits::NONE
                }
            } else {
                if !self.limited.contains(j.name.as_str()) {
                    return Err(ModelError::BadJoint {
                        path: p(),
                        joint: j.name.clone(),
                        message: format!(
                            "a {} joint needs <limit lower=.. upper=.. effort=.. velocity=..> \
                             (use type=\"continuous\" for a revolute joint without position limits)",
                            type_name(&j.joint_type)
                        ),
                    });
                }
                // URDF 1.2 omits a bound to mean none (urdf-rs reads it as ∓∞).
                let (lo, hi) = (j.limit.lower, j.limit.upper);
                if lo > hi {
                    return Err(ModelError::BadJoint {
                        path: p(),
                        joint: j.name.clone(),
                        message: format!("<limit> lower {lo} is above upper {hi}"),
                    });
                }
                if lo.is_nan() || hi.is_nan() || lo == f64::INFINITY || hi == f64::NEG_INFINITY {
                    return Err(ModelError::BadJoint {
                        path: p(),
                        joint: j.name.clone(),
                        message: format!("<limit> lower {lo}, upper {hi} is not a range"),
                    });
                }
                JointLimits {
                    lower: lo,
                    upper: hi,
                    velocity: positive_or_inf(j.limit.velocity),
                    effort: positive_or_inf(j.limit.effort),
                }
            };
            let id = self.joints.len();
            self.joints.push(Joint {
                name: j.name.clone(),
                link: j.child.link.clone(),
                parent: body,
                placement: x_body_joint,
                kind,
                axis: Axis::from_unit(a.scale(1.0 / n)),
                idx: self.next_idx,
                limits,
                is_base: false,
                inertia: Inertia::zeros(),
                armature: 0.0,
            });
            self.next_idx += 1;
            self.visit(child, Some(id), Transform::identity())?;
        }
        Ok(())
    }
}
