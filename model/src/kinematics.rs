//! Forward kinematics: placements, velocities and accelerations of every
//! body and frame, thesis (2.5).

use crate::data::Data;
use crate::model::{Axis, FrameId, Joint, JointId, JointKind, Model};
use crate::scalar::Scalar;
use crate::spatial::{Mat3, Motion, Transform, Vec3};

/// How a frame quantity is expressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceFrame {
    /// In the frame's own axes, at its origin.
    Local,
    /// In world axes, at the frame's origin (Pinocchio's LOCAL_WORLD_ALIGNED):
    /// the linear part is the classical velocity of the frame origin.
    LocalWorldAligned,
    /// In world axes, at the world origin (spatial velocity).
    World,
}

/// Joint transform `X_J(q)` (joint frame moved by its coordinate).
#[inline(always)]
pub(crate) fn joint_motion_transform<S: Scalar>(joint: &Joint, qi: S) -> Transform<S> {
    match joint.kind {
        JointKind::Revolute => {
            let (s, c) = qi.sin_cos();
            let (o, z) = (S::one(), S::zero());
            let rot = match joint.axis {
                Axis::X => Mat3([[o, z, z], [z, c, -s], [z, s, c]]),
                Axis::Y => Mat3([[c, z, s], [z, o, z], [-s, z, c]]),
                Axis::Z => Mat3([[c, -s, z], [s, c, z], [z, z, o]]),
                Axis::General(a) => Mat3::axis_angle(&a, qi),
            };
            Transform { rot, trans: Vec3::zeros() }
        }
        JointKind::Prismatic => Transform { rot: Mat3::identity(), trans: Vec3::lift(&joint.axis.vector()).scale(qi) },
    }
}

/// Placement of joint `i` in its parent body, `parent_X_i(q)`.
#[inline(always)]
pub(crate) fn joint_placement<S: Scalar>(joint: &Joint, qi: S) -> Transform<S> {
    let xj = joint_motion_transform(joint, qi);
    Transform::lift(&joint.placement).compose(&xj)
}

/// Motion subspace times a scalar, `S_i x`, in body coordinates.
#[inline(always)]
pub(crate) fn subspace_times<S: Scalar>(joint: &Joint, x: S) -> Motion<S> {
    let a = Vec3::lift(&joint.axis.vector()).scale(x);
    match joint.kind {
        JointKind::Revolute => Motion { ang: a, lin: Vec3::zeros() },
        JointKind::Prismatic => Motion { ang: Vec3::zeros(), lin: a },
    }
}

/// `S_iᵀ f` for a spatial force in body coordinates.
#[inline(always)]
pub(crate) fn subspace_dot<S: Scalar>(joint: &Joint, f: &crate::spatial::Force<S>) -> S {
    let v = match joint.kind {
        JointKind::Revolute => &f.ang,
        JointKind::Prismatic => &f.lin,
    };
    match joint.axis {
        Axis::X => v.0[0],
        Axis::Y => v.0[1],
        Axis::Z => v.0[2],
        Axis::General(a) => v.dot(&Vec3::lift(&a)),
    }
}

/// Motion subspace of a joint in world coordinates (at the world origin),
/// given the placement `o_X_i` of its body.
#[inline(always)]
pub(crate) fn world_subspace<S: Scalar>(joint: &Joint, o_x_i: &Transform<S>) -> Motion<S> {
    let r = &o_x_i.rot.0;
    let axis = match joint.axis {
        Axis::X => Vec3([r[0][0], r[1][0], r[2][0]]),
        Axis::Y => Vec3([r[0][1], r[1][1], r[2][1]]),
        Axis::Z => Vec3([r[0][2], r[1][2], r[2][2]]),
        Axis::General(a) => o_x_i.rot.mul_vec(&Vec3::lift(&a)),
    };
    match joint.kind {
        JointKind::Revolute => Motion { ang: axis, lin: o_x_i.trans.cross(&axis) },
        JointKind::Prismatic => Motion { ang: Vec3::zeros(), lin: axis },
    }
}

/// Placements of every body: fills `li_x_i` and `o_x_i`.
pub fn forward_kinematics<S: Scalar>(model: &Model, data: &mut Data<S>, q: &[S]) {
    for i in 0..model.joints.len() {
        placement_step(model, data, q, i);
    }
}

/// [`forward_kinematics`] of the listed joints only (in topological order), the others left as
/// they are in `data`: after a change of `q` at some joints, the list must hold every joint below
/// them (their subtrees), and `data` the others' placements.
pub fn forward_kinematics_of<S: Scalar>(model: &Model, data: &mut Data<S>, q: &[S], joints: &[JointId]) {
    for &i in joints {
        placement_step(model, data, q, i);
    }
}

#[inline(always)]
fn placement_step<S: Scalar>(model: &Model, data: &mut Data<S>, q: &[S], i: JointId) {
    let joint = &model.joints[i];
    let x = joint_placement(joint, q[joint.idx]);
    data.li_x_i[i] = x;
    data.o_x_i[i] = match joint.parent {
        Some(p) => data.o_x_i[p].compose(&x),
        None => x,
    };
}

/// Placements and body velocities (body coordinates).
pub fn forward_kinematics_velocity<S: Scalar>(model: &Model, data: &mut Data<S>, q: &[S], v: &[S]) {
    for i in 0..model.joints.len() {
        velocity_step(model, data, q, v, i);
    }
}

/// [`forward_kinematics_velocity`] of the listed joints only (in topological order), the others
/// left as they are in `data`: after a change of `q` or `v` at some joints, the list must hold
/// every joint below them (their subtrees), and `data` the others' values.
pub fn forward_kinematics_velocity_of<S: Scalar>(
    model: &Model,
    data: &mut Data<S>,
    q: &[S],
    v: &[S],
    joints: &[JointId],
) {
    for &i in joints {
        velocity_step(model, data, q, v, i);
    }
}

#[inline(always)]
fn velocity_step<S: Scalar>(model: &Model, data: &mut Data<S>, q: &[S], v: &[S], i: JointId) {
    let joint = &model.joints[i];
    let x = joint_placement(joint, q[joint.idx]);
    data.li_x_i[i] = x;
    let vj = subspace_times(joint, v[joint.idx]);
    match joint.parent {
        Some(p) => {
            data.o_x_i[i] = data.o_x_i[p].compose(&x);
            data.v[i] = x.act_inv_motion(&data.v[p]) + vj;
        }
        None => {
            data.o_x_i[i] = x;
            data.v[i] = vj;
        }
    }
}

/// Placements, body velocities and body accelerations (no gravity).
pub fn forward_kinematics_acceleration<S: Scalar>(model: &Model, data: &mut Data<S>, q: &[S], v: &[S], a: &[S]) {
    for i in 0..model.joints.len() {
        acceleration_step(model, data, q, v, a, i);
    }
}

/// [`forward_kinematics_acceleration`] of the listed joints only, as
/// [`forward_kinematics_velocity_of`].
pub fn forward_kinematics_acceleration_of<S: Scalar>(
    model: &Model,
    data: &mut Data<S>,
    q: &[S],
    v: &[S],
    a: &[S],
    joints: &[JointId],
) {
    for &i in joints {
        acceleration_step(model, data, q, v, a, i);
    }
}

#[inline(always)]
fn acceleration_step<S: Scalar>(model: &Model, data: &mut Data<S>, q: &[S], v: &[S], a: &[S], i: JointId) {
    let joint = &model.joints[i];
    let x = joint_placement(joint, q[joint.idx]);
    data.li_x_i[i] = x;
    let vj = subspace_times(joint, v[joint.idx]);
    let aj = subspace_times(joint, a[joint.idx]);
    match joint.parent {
        Some(p) => {
            data.o_x_i[i] = data.o_x_i[p].compose(&x);
            let vi = x.act_inv_motion(&data.v[p]) + vj;
            data.a[i] = x.act_inv_motion(&data.a[p]) + aj + vi.cross_motion(&vj);
            data.v[i] = vi;
        }
        None => {
            data.o_x_i[i] = x;
            data.v[i] = vj;
            data.a[i] = aj;
        }
    }
}

/// Placement of a frame in the world, from the placements of
/// [`forward_kinematics`].
pub fn frame_placement<S: Scalar>(model: &Model, data: &Data<S>, frame: FrameId) -> Transform<S> {
    let f = &model.frames[frame];
    let x = Transform::lift(&f.placement);
    match f.parent {
        Some(b) => data.o_x_i[b].compose(&x),
        None => x,
    }
}

/// Spatial velocity of a frame, from [`forward_kinematics_velocity`].
/// With `LocalWorldAligned`, `lin` is the velocity of the frame origin.
pub fn frame_velocity<S: Scalar>(model: &Model, data: &Data<S>, frame: FrameId, rf: ReferenceFrame) -> Motion<S> {
    let f = &model.frames[frame];
    let Some(b) = f.parent else {
        return Motion::zeros();
    };
    let local = Transform::lift(&f.placement).act_inv_motion(&data.v[b]);
    express(model, data, frame, local, rf)
}

/// Classical acceleration of a frame (linear part: the acceleration of its
/// origin, `ω × v` included), from [`forward_kinematics_acceleration`].
/// With zero joint acceleration this is the Jacobian drift `J̇ v`.
pub fn frame_classical_acceleration<S: Scalar>(
    model: &Model,
    data: &Data<S>,
    frame: FrameId,
    rf: ReferenceFrame,
) -> Motion<S> {
    let f = &model.frames[frame];
    let Some(b) = f.parent else {
        return Motion::zeros();
    };
    let x = Transform::lift(&f.placement);
    let v = x.act_inv_motion(&data.v[b]);
    let a = x.act_inv_motion(&data.a[b]);
    let local = Motion { ang: a.ang, lin: a.lin + v.ang.cross(&v.lin) };
    match rf {
        ReferenceFrame::Local => local,
        ReferenceFrame::LocalWorldAligned => {
            let r = frame_placement(model, data, frame).rot;
            Motion { ang: r.mul_vec(&local.ang), lin: r.mul_vec(&local.lin) }
        }
        ReferenceFrame::World => {
            // Spatial acceleration at the world origin.
            let xo = frame_placement(model, data, frame);
            xo.act_motion(&a)
        }
    }
}

/// Re-expresses a frame-local motion.
fn express<S: Scalar>(
    model: &Model,
    data: &Data<S>,
    frame: FrameId,
    local: Motion<S>,
    rf: ReferenceFrame,
) -> Motion<S> {
    match rf {
        ReferenceFrame::Local => local,
        ReferenceFrame::LocalWorldAligned => {
            let r = frame_placement(model, data, frame).rot;
            Motion { ang: r.mul_vec(&local.ang), lin: r.mul_vec(&local.lin) }
        }
        ReferenceFrame::World => frame_placement(model, data, frame).act_motion(&local),
    }
}
