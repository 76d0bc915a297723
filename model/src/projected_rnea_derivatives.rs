//! `λᵀ ∂τ/∂(q, v, a)`: the derivatives of inverse dynamics (thesis (2.10)) projected on a
//! multiplier `λ`, in one forward and one backward pass, without the `nv × nv` matrices.
//!
//! An optimizer's Lagrangian needs `λᵀ τ` and its derivatives, not `∂τ/∂q` itself. By the power
//! identity `λᵀτ = Σ_i ⟨V^λ_i, F_i⟩ − Σ_c ⟨V^λ_{b(c)}, F^ext_c⟩` (`V^λ_i = Σ_{k ⪯ i} S_k λ_k`
//! the twist body `i` would have with joint rates `λ`; world coordinates at the world origin;
//! `F_i = I_i A_i + V_i ×* I_i V_i` with `A_i` gravity included; `F^ext_c = (n + p × f, f)` the
//! contact wrench), and since a pairing of two quantities that both move rigidly with joint `j`
//! does not change with `q_j`, only what lies above `j` contributes. With `U_j`, `U^λ_j` and `Ā_j`
//! the twist, λ-twist and acceleration of `j`'s parent body (zero, zero and `−g` at the root),
//! `ζ_j = S_j × U_j` and `β_j = ζ_j × U_j − S_j × Ā_j`:
//!
//! ```text
//! ∂(λᵀτ)/∂q_j = −⟨S_j × U^λ_j, F^C_j⟩ + ⟨β_j, Π_j⟩ + ⟨ζ_j, Θ_j⟩ + (wrenches below j)
//! ∂(λᵀτ)/∂v_j = −⟨S_j, Θ_j⟩ − 2 ⟨S_j × V_j, Π_j⟩
//! ∂(λᵀτ)/∂a_j = ⟨S_j, Π_j⟩ + armature_j λ_j
//! ```
//!
//! with the subtree sums `F^C_j = Σ_{i ⪰ j} F_i`, `Π_j = Σ_{i ⪰ j} I_i V^λ_i` and
//! `Θ_j = Σ_{i ⪰ j} (I_i (V_i × V^λ_i) + V^λ_i ×* I_i V_i − V_i ×* I_i V^λ_i)`; a wrench `c`
//! on a body below `j` adds `−⟨S_j × (V^λ_b − U^λ_j), F^ext_c⟩ − V^λ_{b,ω} · ((ν_j + ω_j × p_c) × f_c)`.
//!
//! Generic over [`Scalar`]: one `Dual64` pass along `q_i` gives a column of the second
//! derivatives `λᵀ ∂²τ/∂(q, v, a)∂q_i` at the cost of a few RNEA passes.

use crate::kinematics::{forward_kinematics, frame_placement, world_subspace};
use crate::model::Model;
use crate::rnea::ExternalWrench;
use crate::scalar::Scalar;
use crate::spatial::{Force, Inertia, Motion, Transform, Vec3};

/// Workspace and outputs of the λ-projected RNEA derivatives, allocated once per model.
#[derive(Clone, Debug)]
pub struct ProjectedRneaDerivatives<S: Scalar = f64> {
    data: crate::data::Data<S>,
    s: Vec<Motion<S>>,
    v: Vec<Motion<S>>,
    v_lambda: Vec<Motion<S>>,
    acc: Vec<Motion<S>>,
    force: Vec<Force<S>>,
    pi: Vec<Force<S>>,
    theta: Vec<Force<S>>,
    /// `λᵀ ∂τ/∂q`, `λᵀ ∂τ/∂v`, `λᵀ ∂τ/∂a` (indexed like v).
    pub dq: Vec<S>,
    pub dv: Vec<S>,
    pub da: Vec<S>,
}

impl<S: Scalar> ProjectedRneaDerivatives<S> {
    pub fn new(model: &Model) -> Self {
        let (nb, nv) = (model.joints.len(), model.nv());
        ProjectedRneaDerivatives {
            data: crate::data::Data::new(model),
            s: vec![Motion::zeros(); nb],
            v: vec![Motion::zeros(); nb],
            v_lambda: vec![Motion::zeros(); nb],
            acc: vec![Motion::zeros(); nb],
            force: vec![Force::zeros(); nb],
            pi: vec![Force::zeros(); nb],
            theta: vec![Force::zeros(); nb],
            dq: vec![S::zero(); nv],
            dv: vec![S::zero(); nv],
            da: vec![S::zero(); nv],
        }
    }

    /// Fills [`Self::dq`], [`Self::dv`] and [`Self::da`] at `(q, v, a)` with the wrenches `fext`
    /// (as [`crate::rnea`] takes them) and the multiplier `lambda`.
    pub fn compute(&mut self, model: &Model, q: &[S], v: &[S], a: &[S], fext: &[ExternalWrench<S>], lambda: &[S]) {
        forward_kinematics(model, &mut self.data, q);
        let a0 = Motion { ang: Vec3::zeros(), lin: -Vec3::lift(&model.gravity) };
        for (i, joint) in model.joints.iter().enumerate() {
            let o_x_i: &Transform<S> = &self.data.o_x_i[i];
            let s = world_subspace(joint, o_x_i);
            let (vp, lp, ap) = match joint.parent {
                Some(p) => (self.v[p], self.v_lambda[p], self.acc[p]),
                None => (Motion::zeros(), Motion::zeros(), a0),
            };
            let k = joint.idx;
            let vi = vp + s.scale(v[k]);
            let li = lp + s.scale(lambda[k]);
            let ai = ap + s.scale(a[k]) + vi.cross_motion(&s).scale(v[k]);
            let inertia = Inertia::lift(&joint.inertia).transformed(o_x_i);
            let h = inertia.mul_motion(&vi);
            let pl = inertia.mul_motion(&li);
            self.s[i] = s;
            self.v[i] = vi;
            self.v_lambda[i] = li;
            self.acc[i] = ai;
            self.force[i] = inertia.mul_motion(&ai) + vi.cross_force(&h);
            self.pi[i] = pl;
            self.theta[i] = inertia.mul_motion(&vi.cross_motion(&li)) + li.cross_force(&h) - vi.cross_force(&pl);
        }
        for (i, joint) in model.joints.iter().enumerate().rev() {
            if let Some(p) = joint.parent {
                let (f, pi, th) = (self.force[i], self.pi[i], self.theta[i]);
                self.force[p] += f;
                self.pi[p] += pi;
                self.theta[p] += th;
            }
        }
        for (j, joint) in model.joints.iter().enumerate() {
            let (up, lp, ap) = match joint.parent {
                Some(p) => (self.v[p], self.v_lambda[p], self.acc[p]),
                None => (Motion::zeros(), Motion::zeros(), a0),
            };
            let s = self.s[j];
            let zeta = s.cross_motion(&up);
            let beta = zeta.cross_motion(&up) - s.cross_motion(&ap);
            let k = joint.idx;
            self.dq[k] = beta.dot(&self.pi[j]) + zeta.dot(&self.theta[j]) - s.cross_motion(&lp).dot(&self.force[j]);
            self.dv[k] = -s.dot(&self.theta[j]) - s.cross_motion(&self.v[j]).dot(&self.pi[j]) * S::c(2.0);
            self.da[k] = s.dot(&self.pi[j]) + S::c(joint.armature) * lambda[k];
        }
        for w in fext {
            let Some(b) = model.frames[w.frame].parent else { continue };
            let p = frame_placement(model, &self.data, w.frame).trans;
            let f = w.wrench.lin;
            let world = Force { ang: w.wrench.ang + p.cross(&f), lin: f };
            let lb = self.v_lambda[b];
            for &j in &model.supports[b] {
                let lp = model.joints[j].parent.map_or(Motion::zeros(), |p| self.v_lambda[p]);
                let s = self.s[j];
                let moved = (s.lin + s.ang.cross(&p)).cross(&f);
                let k = model.joints[j].idx;
                self.dq[k] -= s.cross_motion(&(lb - lp)).dot(&world) + lb.ang.dot(&moved);
            }
        }
    }
}
