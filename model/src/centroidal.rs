//! Momentum of the whole system: linear momentum and the angular momentum
//! about the CoM, thesis (2.7).

use crate::data::Data;
use crate::model::Model;
use crate::scalar::Scalar;
use crate::spatial::{Force, Inertia, Vec3};

/// Total momentum from [`crate::forward_kinematics_velocity`]: returns
/// `(L, P)` with `L` the angular momentum about the CoM, thesis (2.7), and
/// `P = m ċ`, both in world axes. Updates `data.com`.
pub fn centroidal_momentum<S: Scalar>(model: &Model, data: &mut Data<S>) -> (Vec3<S>, Vec3<S>) {
    let mut h = Force::zeros();
    let mut first = Vec3::zeros();
    for (i, joint) in model.joints.iter().enumerate() {
        let x = &data.o_x_i[i];
        let inertia = Inertia::lift(&joint.inertia);
        h += x.act_force(&inertia.mul_motion(&data.v[i]));
        first += x.rot.mul_vec(&inertia.h) + x.trans.scale(inertia.mass);
    }
    let c = first.scale(S::c(1.0 / model.mass));
    data.com = c;
    (h.ang - c.cross(&h.lin), h.lin)
}

/// Kinetic energy `½ Σ v_iᵀ I_i v_i + ½ Σ armature_j v_j²` (bodies, then the actuators'
/// rotors), from the body velocities of [`crate::forward_kinematics_velocity`] and the joint
/// velocities `v` it was given: `½ vᵀ M v` with the M of [`crate::crba`].
pub fn kinetic_energy<S: Scalar>(model: &Model, data: &Data<S>, v: &[S]) -> S {
    model.joints.iter().enumerate().fold(S::zero(), |e, (i, j)| {
        e + Inertia::lift(&j.inertia).kinetic_energy(&data.v[i]) + S::c(0.5 * j.armature) * v[j.idx] * v[j.idx]
    })
}

/// Potential energy `−m gᵀ c`, from [`crate::forward_kinematics`].
pub fn potential_energy<S: Scalar>(model: &Model, data: &mut Data<S>) -> S {
    let c = crate::com::center_of_mass(model, data);
    -(c.dot(&Vec3::lift(&model.gravity)) * S::c(model.mass))
}
