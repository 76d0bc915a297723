//! The immutable kinematic tree: joints, bodies, frames.
//!
//! Every joint has one degree of freedom (revolute or prismatic about an
//! axis of its own frame). A floating base is six virtual joints at the
//! root, so that `q ∈ ℝ^{6+n}` is thesis (2.1) with the unactuated
//! coordinates first: `q = (x, y, z, roll, pitch, yaw, q_1 … q_n)`, the
//! base orientation being `Rz(yaw) Ry(pitch) Rx(roll)`, and `v = q̇`.
//! These minimal coordinates make `q̇ = v` hold exactly, so direct
//! collocation and finite differences need no Lie-group integration.

use crate::spatial::{Inertia, Motion, Transform, Vec3};

/// Index of a joint (and of the body it moves) in model order.
pub type JointId = usize;
/// Index of a frame.
pub type FrameId = usize;

/// How the root of the tree is attached to the world.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaseKind {
    /// Six unactuated degrees of freedom (a walking robot).
    Floating,
    /// The root link is welded to the world (a manipulator, a pendulum).
    Fixed,
}

/// Kind of a one-degree-of-freedom joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Prismatic,
}

/// The joint axis, with its axis-aligned special cases.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Axis {
    X,
    Y,
    Z,
    /// A unit vector that is none of the above.
    General(Vec3<f64>),
}

impl Axis {
    /// Classifies a unit vector.
    pub fn from_unit(a: Vec3<f64>) -> Axis {
        let [x, y, z] = a.0;
        let e = 1e-12;
        if (x - 1.0).abs() < e && y.abs() < e && z.abs() < e {
            Axis::X
        } else if x.abs() < e && (y - 1.0).abs() < e && z.abs() < e {
            Axis::Y
        } else if x.abs() < e && y.abs() < e && (z - 1.0).abs() < e {
            Axis::Z
        } else {
            Axis::General(a)
        }
    }
    /// The unit vector.
    pub fn vector(&self) -> Vec3<f64> {
        match self {
            Axis::X => Vec3([1.0, 0.0, 0.0]),
            Axis::Y => Vec3([0.0, 1.0, 0.0]),
            Axis::Z => Vec3([0.0, 0.0, 1.0]),
            Axis::General(a) => *a,
        }
    }
}

/// Position, velocity and effort limits of a joint (from the URDF).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    pub lower: f64,
    pub upper: f64,
    pub velocity: f64,
    pub effort: f64,
}

impl JointLimits {
    /// No limit at all.
    pub const NONE: JointLimits =
        JointLimits { lower: f64::NEG_INFINITY, upper: f64::INFINITY, velocity: f64::INFINITY, effort: f64::INFINITY };
}

/// A one-degree-of-freedom joint and the body it moves.
#[derive(Clone, Debug)]
pub struct Joint {
    /// Joint name (`base_x` … `base_roll` for the virtual base joints).
    pub name: String,
    /// Name of the link this joint moves (the body).
    pub link: String,
    /// Parent joint, `None` for a joint attached to the world.
    pub parent: Option<JointId>,
    /// Placement of the joint frame in the parent body frame at q = 0.
    pub placement: Transform<f64>,
    pub kind: JointKind,
    pub axis: Axis,
    /// Index in q and v.
    pub idx: usize,
    pub limits: JointLimits,
    /// Virtual joint of the floating base (unactuated).
    pub is_base: bool,
    /// Inertia of the body (with every fixed child merged) in the joint frame.
    pub inertia: Inertia<f64>,
    /// Reflected inertia of the joint's actuator, `J_rotor · N²` (kg m², or kg for a prismatic
    /// joint), from the URDF's `<transmission>`: added to the diagonal of M(q) in (2.10), as
    /// MuJoCo's `armature` and Pinocchio's `Model::armature`. Zero without a transmission. On
    /// Atalante, ≈100:1 gearboxes (thesis §2.1.1) make it the dominant inertia of a swing joint.
    pub armature: f64,
}

impl Joint {
    /// Motion subspace `S` of the joint in its own frame.
    pub fn motion_subspace(&self) -> Motion<f64> {
        let a = self.axis.vector();
        match self.kind {
            JointKind::Revolute => Motion { ang: a, lin: Vec3([0.0; 3]) },
            JointKind::Prismatic => Motion { ang: Vec3([0.0; 3]), lin: a },
        }
    }
}

/// A named frame rigidly attached to a body (every URDF link is one).
#[derive(Clone, Debug)]
pub struct Frame {
    pub name: String,
    /// Body the frame is attached to, `None` for the world (fixed root).
    pub parent: Option<JointId>,
    /// Placement of the frame in the body frame.
    pub placement: Transform<f64>,
}

/// Immutable rigid-body model. Algorithms read it and write a [`crate::Data`].
#[derive(Clone, Debug)]
pub struct Model {
    /// Robot name from the URDF.
    pub name: String,
    pub base: BaseKind,
    /// Name of the root link.
    pub root_link: String,
    /// Joints in topological order (parents before children).
    pub joints: Vec<Joint>,
    pub frames: Vec<Frame>,
    /// Gravity acceleration in the world frame.
    pub gravity: Vec3<f64>,
    /// For each joint, the joints on the path from the root to it (inclusive),
    /// root first: the columns a frame Jacobian on that body can fill.
    pub supports: Vec<Vec<JointId>>,
    /// Total mass.
    pub mass: f64,
}

/// Standard gravity (m/s²).
pub const STANDARD_GRAVITY: f64 = 9.81;

impl Model {
    /// Number of position coordinates (equal to `nv`: minimal coordinates).
    pub fn nq(&self) -> usize {
        self.joints.len()
    }
    /// Number of velocity coordinates.
    pub fn nv(&self) -> usize {
        self.joints.len()
    }
    /// Number of unactuated (base) coordinates: 6 or 0.
    pub fn n_base(&self) -> usize {
        match self.base {
            BaseKind::Floating => 6,
            BaseKind::Fixed => 0,
        }
    }
    /// The actuated joints in model order.
    pub fn actuated(&self) -> impl Iterator<Item = &Joint> {
        self.joints.iter().filter(|j| !j.is_base)
    }
    /// Names of the actuated joints in model order.
    pub fn actuated_names(&self) -> Vec<String> {
        self.actuated().map(|j| j.name.clone()).collect()
    }
    /// Joint by name.
    pub fn joint_id(&self, name: &str) -> Option<JointId> {
        self.joints.iter().position(|j| j.name == name)
    }
    /// Frame by name.
    pub fn frame_id(&self, name: &str) -> Option<FrameId> {
        self.frames.iter().position(|f| f.name == name)
    }
    /// Adds a frame rigidly attached to the body of frame `on`, at
    /// `placement` relative to `on` (an operational frame, as Pinocchio's
    /// `addFrame`): e.g. a contact point on a sole. `None` if a frame of
    /// that name exists or `on` is not a frame.
    pub fn add_frame(&mut self, name: &str, on: FrameId, placement: Transform<f64>) -> Option<FrameId> {
        if self.frame_id(name).is_some() {
            return None;
        }
        let parent = self.frames.get(on)?;
        let frame =
            Frame { name: name.to_owned(), parent: parent.parent, placement: parent.placement.compose(&placement) };
        self.frames.push(frame);
        Some(self.frames.len() - 1)
    }
    /// The neutral configuration: zero, clamped into the position limits.
    pub fn neutral(&self) -> Vec<f64> {
        let mut q = vec![0.0; self.nq()];
        for j in &self.joints {
            q[j.idx] = 0.0f64.clamp(j.limits.lower, j.limits.upper);
        }
        q
    }
    /// Names of the virtual base joints, indexed by their coordinate in q.
    pub const BASE_NAMES: [&'static str; 6] = ["base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw"];
}
