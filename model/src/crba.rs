//! Composite Rigid Body Algorithm: the joint-space inertia matrix M(q) of
//! thesis (2.10) (Featherstone Table 6.2, in world coordinates as in
//! Pinocchio, so that composite inertias add without transformation).

use crate::data::Data;
use crate::kinematics::{forward_kinematics, world_subspace};
use crate::model::Model;
use crate::scalar::Scalar;
use crate::spatial::Inertia;

/// Fills `data.m` (full, symmetric) with `M(q)` and returns it, the actuators' reflected
/// inertia ([`crate::model::Joint::armature`]) on the diagonal.
pub fn crba<'d, S: Scalar>(model: &Model, data: &'d mut Data<S>, q: &[S]) -> &'d nalgebra::DMatrix<S> {
    forward_kinematics(model, data, q);
    crba_after_kinematics(model, data);
    &data.m
}

/// CRBA from the placements `data.o_x_i` already computed for the same q
/// (by forward kinematics or RNEA).
pub(crate) fn crba_after_kinematics<S: Scalar>(model: &Model, data: &mut Data<S>) {
    for (i, joint) in model.joints.iter().enumerate() {
        data.s_world[i] = world_subspace(joint, &data.o_x_i[i]);
        data.ycrb[i] = Inertia::lift(&joint.inertia).transformed(&data.o_x_i[i]);
    }
    for (i, joint) in model.joints.iter().enumerate().rev() {
        let f = data.ycrb[i].mul_motion(&data.s_world[i]);
        let ii = joint.idx;
        data.m[(ii, ii)] = data.s_world[i].dot(&f) + S::c(joint.armature);
        let mut k = i;
        while let Some(p) = model.joints[k].parent {
            k = p;
            let mij = data.s_world[k].dot(&f);
            let jj = model.joints[k].idx;
            data.m[(ii, jj)] = mij;
            data.m[(jj, ii)] = mij;
        }
        if let Some(p) = joint.parent {
            let y = data.ycrb[i];
            data.ycrb[p] += y;
        }
    }
}
