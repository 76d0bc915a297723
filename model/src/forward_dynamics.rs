//! Forward dynamics, thesis (2.13): `a = M⁻¹ (τ − C + Σ J_iᵀ f_i)`.

use crate::crba::crba_after_kinematics;
use crate::data::Data;
use crate::model::Model;
use crate::rnea::{ExternalWrench, rnea};
use crate::scalar::Scalar;
use crate::spatial::{Inertia, Motion};

/// Why forward dynamics failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DynamicsError {
    #[error(
        "the mass matrix is not positive definite at coordinate {0} (massless subtree or singular base orientation)"
    )]
    NotPositiveDefinite(usize),
}

/// Generalized accelerations for generalized forces `tau` (size nv; put
/// zeros on the base coordinates for `H τ` of (2.10)) and external
/// wrenches. Computes `C − Σ Jᵀ f` by RNEA with `a = 0`, `M` by CRBA on the
/// same placements, and solves with the sparse `LᵀL` factorization that
/// the tree structure allows (Featherstone 2008, Tables 6.3–6.4): no
/// fill-in, no allocation. The result is `data.ddq`.
pub fn forward_dynamics<'d, S: Scalar>(
    model: &Model,
    data: &'d mut Data<S>,
    q: &[S],
    v: &[S],
    tau: &[S],
    fext: &[ExternalWrench<S>],
) -> Result<&'d nalgebra::DVector<S>, DynamicsError> {
    data.tmp.fill(S::zero());
    let zeros = std::mem::take(&mut data.tmp);
    rnea(model, data, q, v, zeros.as_slice(), fext);
    data.tmp = zeros;
    crba_after_kinematics(model, data);
    ltl_factorize(model, data)?;
    // Right-hand side in joint order.
    for (k, joint) in model.joints.iter().enumerate() {
        data.tmp[k] = tau[joint.idx] - data.tau[joint.idx];
    }
    ltl_solve(model, &data.ltl, data.tmp.as_mut_slice());
    for (k, joint) in model.joints.iter().enumerate() {
        data.ddq[joint.idx] = data.tmp[k];
    }
    data.tmp.fill(S::zero());
    Ok(&data.ddq)
}

/// A pivot at or below `PIVOT_TOL` times [`pivot_scale`] is a singular M: round-off of a zero,
/// as for a point mass on its joint's axis when the axis is not a coordinate axis (the pivot
/// comes out ~1e-17 of the scale, not 0). A genuine pivot is the subtree's inertia about the
/// joint not taken up by the joints below it; 1e-12 of the scale is far below any body's.
const PIVOT_TOL: f64 = 1e-12;

/// An upper bound of a joint's `sᵀ Y s + armature` (`Y` the composite inertia of its subtree
/// and `s` its world subspace, from CRBA): `(m + 2|h| + tr I_O) |s|² + armature`.
fn pivot_scale<S: Scalar>(y: &Inertia<S>, s: &Motion<S>, armature: f64) -> f64 {
    let i = y.i_o.value();
    let size = y.mass.value().abs() + 2.0 * y.h.value().norm() + (i.0[0][0] + i.0[1][1] + i.0[2][2]).abs();
    size * (s.lin.value().norm_squared() + s.ang.value().norm_squared()) + armature
}

/// Factorizes `data.m = Lᵀ L` into `data.ltl` (joint order, row-major,
/// entry (k, i) for i an ancestor of k or k itself). Needs the composite inertias and world
/// subspaces CRBA leaves in `data` for the pivot test.
pub(crate) fn ltl_factorize<S: Scalar>(model: &Model, data: &mut Data<S>) -> Result<(), DynamicsError> {
    let n = model.joints.len();
    let h = &mut data.ltl;
    for (k, jk) in model.joints.iter().enumerate() {
        for &i in &model.supports[k] {
            h[k * n + i] = data.m[(jk.idx, model.joints[i].idx)];
        }
    }
    for k in (0..n).rev() {
        let d = h[k * n + k];
        if d.value().is_nan()
            || d.value() <= PIVOT_TOL * pivot_scale(&data.ycrb[k], &data.s_world[k], model.joints[k].armature)
        {
            return Err(DynamicsError::NotPositiveDefinite(model.joints[k].idx));
        }
        let d = d.sqrt();
        h[k * n + k] = d;
        let inv = d.recip();
        let mut i = model.joints[k].parent;
        while let Some(ii) = i {
            h[k * n + ii] *= inv;
            i = model.joints[ii].parent;
        }
        let mut i = model.joints[k].parent;
        while let Some(ii) = i {
            let hki = h[k * n + ii];
            let mut j = Some(ii);
            while let Some(jj) = j {
                let hkj = h[k * n + jj];
                h[ii * n + jj] -= hki * hkj;
                j = model.joints[jj].parent;
            }
            i = model.joints[ii].parent;
        }
    }
    Ok(())
}

/// Solves `Lᵀ L x = b` in place (b and x in joint order).
pub(crate) fn ltl_solve<S: Scalar>(model: &Model, h: &[S], b: &mut [S]) {
    let n = model.joints.len();
    for k in (0..n).rev() {
        b[k] /= h[k * n + k];
        let bk = b[k];
        let mut i = model.joints[k].parent;
        while let Some(ii) = i {
            b[ii] -= h[k * n + ii] * bk;
            i = model.joints[ii].parent;
        }
    }
    for k in 0..n {
        let mut s = b[k];
        let mut i = model.joints[k].parent;
        while let Some(ii) = i {
            s -= h[k * n + ii] * b[ii];
            i = model.joints[ii].parent;
        }
        b[k] = s / h[k * n + k];
    }
}
