//! Recursive Newton–Euler inverse dynamics, thesis (2.10).

use crate::data::Data;
use crate::kinematics::{frame_placement, joint_placement, subspace_dot, subspace_times};
use crate::model::{FrameId, Model};
use crate::scalar::Scalar;
use crate::spatial::{Force, Motion, Vec3};

/// An external wrench applied to the body of a frame: force `lin` and
/// moment `ang` about the frame origin, both in world axes
/// (local-world-aligned), as a contact force `f_i` applied at `p_i`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExternalWrench<S> {
    pub frame: FrameId,
    pub wrench: Force<S>,
}

/// Generalized forces `τ = M(q) a + C(q, v) − Σ J_iᵀ f_i`, i.e. the left
/// side of thesis (2.10) minus the contact term, by RNEA (Featherstone
/// Table 5.1). Gravity enters as a fictitious base acceleration. M includes
/// the actuators' reflected inertia ([`crate::model::Joint::armature`]).
/// The result is `data.tau` (indexed like v); body forces are in `data.f`.
pub fn rnea<'d, S: Scalar>(
    model: &Model,
    data: &'d mut Data<S>,
    q: &[S],
    v: &[S],
    a: &[S],
    fext: &[ExternalWrench<S>],
) -> &'d nalgebra::DVector<S> {
    let a0 = Motion { ang: Vec3::zeros(), lin: -Vec3::lift(&model.gravity) };
    for (i, joint) in model.joints.iter().enumerate() {
        let x = joint_placement(joint, q[joint.idx]);
        data.li_x_i[i] = x;
        let vj = subspace_times(joint, v[joint.idx]);
        let aj = subspace_times(joint, a[joint.idx]);
        let (vi, ai) = match joint.parent {
            Some(p) => {
                data.o_x_i[i] = data.o_x_i[p].compose(&x);
                let vi = x.act_inv_motion(&data.v[p]) + vj;
                (vi, x.act_inv_motion(&data.a_gf[p]) + aj + vi.cross_motion(&vj))
            }
            None => {
                data.o_x_i[i] = x;
                (vj, x.act_inv_motion(&a0) + aj)
            }
        };
        data.v[i] = vi;
        data.a_gf[i] = ai;
        let inertia = crate::spatial::Inertia::lift(&joint.inertia);
        let h = inertia.mul_motion(&vi);
        data.f[i] = inertia.mul_motion(&ai) + vi.cross_force(&h);
    }
    for w in fext {
        let fr = &model.frames[w.frame];
        let Some(b) = fr.parent else { continue };
        // World wrench at the world origin, then into body coordinates.
        let p = frame_placement(model, data, w.frame).trans;
        let world = Force { ang: w.wrench.ang + p.cross(&w.wrench.lin), lin: w.wrench.lin };
        let local = data.o_x_i[b].act_inv_force(&world);
        data.f[b] -= local;
    }
    for (i, joint) in model.joints.iter().enumerate().rev() {
        data.tau[joint.idx] = subspace_dot(joint, &data.f[i]) + S::c(joint.armature) * a[joint.idx];
        if let Some(p) = joint.parent {
            let fp = data.li_x_i[i].act_force(&data.f[i]);
            data.f[p] += fp;
        }
    }
    &data.tau
}

/// Nonlinear effects `C(q, v)` of thesis (2.10): Coriolis, centrifugal and
/// gravity, `RNEA(q, v, 0)`.
pub fn nonlinear_effects<'d, S: Scalar>(
    model: &Model,
    data: &'d mut Data<S>,
    q: &[S],
    v: &[S],
) -> &'d nalgebra::DVector<S> {
    zero_tmp(data);
    let zeros = std::mem::take(&mut data.tmp);
    rnea(model, data, q, v, zeros.as_slice(), &[]);
    data.tmp = zeros;
    &data.tau
}

/// Generalized gravity `G(q) = RNEA(q, 0, 0)`.
pub fn gravity<'d, S: Scalar>(model: &Model, data: &'d mut Data<S>, q: &[S]) -> &'d nalgebra::DVector<S> {
    zero_tmp(data);
    let zeros = std::mem::take(&mut data.tmp);
    rnea(model, data, q, zeros.as_slice(), zeros.as_slice(), &[]);
    data.tmp = zeros;
    &data.tau
}

fn zero_tmp<S: Scalar>(data: &mut Data<S>) {
    data.tmp.iter_mut().for_each(|x| *x = S::zero());
}
