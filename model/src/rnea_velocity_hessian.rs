//! The velocity block of the second derivatives of inverse dynamics, `∂²(λᵀτ)/∂v²`, in closed
//! form.
//!
//! RNEA (thesis (2.10)) is quadratic in `v` with a curvature that depends on `q` only, through
//! the Coriolis and centrifugal terms. By the power identity `λᵀτ = Σ_i ⟨V^λ_i, F_i⟩`, with
//! `V^λ_i = Σ_{k ⪯ i} S_k λ_k` the twist body `i` would have with joint rates `λ` and `F_i` the
//! net force on body `i`, everything in world coordinates at the world origin:
//!
//! ```text
//! F_i = I_i A_i + V_i ×* I_i V_i − …,   A_i = Σ_{k ⪯ i} (S_k a_k + (V_k × S_k) v_k)
//! ```
//!
//! (gravity, `a` and the external wrenches do not depend on `v`). The part of `A_i` quadratic
//! in `v` is `Σ_{m ≺ k ⪯ i} (S_m × S_k) v_m v_k`, so for `a ⪯ b`:
//!
//! ```text
//! ∂²(λᵀτ)/∂v_a∂v_b = [a ≺ b] ⟨S_a × S_b, P_b⟩ + S_bᵀ K_b S_a + S_aᵀ K_b S_b
//! P_b = Σ_{i ⪰ b} I_i V^λ_i,   K_b = Σ_{i ⪰ b} I_i [V^λ_i ×]
//! ```
//!
//! (`⟨V, S ×* f⟩ = −⟨S × V, f⟩` turns the `V ×* I V` term into `K`). One forward pass for
//! `V^λ`, one backward pass for the subtree sums `P` and `K`, then a few inner products per pair
//! of joints on a common chain, where a polarization of the quadratic costs one RNEA per pair.

use crate::data::Data;
use crate::kinematics::world_subspace;
use crate::model::Model;
use crate::spatial::{Force, Inertia, Motion};

/// Workspace of the closed-form `∂²(λᵀτ)/∂v²`, allocated once per model.
#[derive(Clone, Debug)]
pub struct RneaVelocityHessian {
    s: Vec<Motion<f64>>,
    v_lambda: Vec<Motion<f64>>,
    p: Vec<Force<f64>>,
    /// `K_b`, six force columns (the images of the angular then linear unit motions).
    k: Vec<[Force<f64>; 6]>,
}

impl RneaVelocityHessian {
    pub fn new(model: &Model) -> RneaVelocityHessian {
        let nb = model.joints.len();
        RneaVelocityHessian {
            s: vec![Motion::zeros(); nb],
            v_lambda: vec![Motion::zeros(); nb],
            p: vec![Force::zeros(); nb],
            k: vec![[Force::zeros(); 6]; nb],
        }
    }

    /// Adds `∂²(λᵀτ)/∂v²` at the placements of `data` ([`crate::forward_kinematics`] of `q`) to
    /// `h`, a dense row-major `nv × nv` matrix indexed by coordinate, both triangles.
    pub fn add(&mut self, model: &Model, data: &Data<f64>, lambda: &[f64], h: &mut [f64]) {
        let stride = model.nv();
        debug_assert_eq!(h.len(), stride * stride);
        for (i, joint) in model.joints.iter().enumerate() {
            let s = world_subspace(joint, &data.o_x_i[i]);
            self.s[i] = s;
            let up = joint.parent.map_or(Motion::zeros(), |p| self.v_lambda[p]);
            let vl = up + s.scale(lambda[joint.idx]);
            self.v_lambda[i] = vl;
            let inertia = Inertia::lift(&joint.inertia).transformed(&data.o_x_i[i]);
            self.p[i] = inertia.mul_motion(&vl);
            let unit = |r: usize| {
                let mut e = Motion::zeros();
                if r < 3 {
                    e.ang.0[r] = 1.0
                } else {
                    e.lin.0[r - 3] = 1.0
                }
                e
            };
            self.k[i] = std::array::from_fn(|r| inertia.mul_motion(&vl.cross_motion(&unit(r))));
        }
        for (i, joint) in model.joints.iter().enumerate().rev() {
            if let Some(p) = joint.parent {
                let (pi, ki) = (self.p[i], self.k[i]);
                self.p[p] += pi;
                for (kp, kc) in self.k[p].iter_mut().zip(ki) {
                    *kp += kc;
                }
            }
        }
        for (b, joint_b) in model.joints.iter().enumerate() {
            let sb = self.s[b];
            let kb = &self.k[b];
            let k_sb = apply(kb, &sb);
            let ib = joint_b.idx;
            for &a in &model.supports[b] {
                let sa = self.s[a];
                let mut val = sa.dot(&k_sb) + sb.dot(&apply(kb, &sa));
                if a != b {
                    val += sa.cross_motion(&sb).dot(&self.p[b]);
                }
                let ia = model.joints[a].idx;
                h[ia * stride + ib] += val;
                if ia != ib {
                    h[ib * stride + ia] += val;
                }
            }
        }
    }
}

/// `K m` for `K` given by its six force columns.
#[inline(always)]
fn apply(k: &[Force<f64>; 6], m: &Motion<f64>) -> Force<f64> {
    let mut f = Force::zeros();
    for r in 0..3 {
        f += k[r].scale(m.ang.0[r]);
        f += k[3 + r].scale(m.lin.0[r]);
    }
    f
}
