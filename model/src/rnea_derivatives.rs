//! Analytical first-order derivatives of inverse dynamics, `∂τ/∂q`, `∂τ/∂v`
//! and `∂τ/∂a = M(q)`, in one forward and one backward pass, after
//! Carpentier & Mansard, "Analytical derivatives of rigid body dynamics
//! algorithms" (RSS 2018), written here for trees of one-degree-of-freedom
//! joints (our floating base is six of them) and for external wrenches fixed
//! in world axes at their frames (the contact forces `f_i` of thesis (2.10)).
//!
//! Everything is in world axes at the world origin. With `S_j` the world
//! motion subspace of joint `j`, `λ(j)` its parent and `j ⪯ k` meaning "`j`
//! is on the path from the root to body `k`":
//!
//! - `∂S_i/∂q_j = S_j × S_i` (`j ⪯ i`); `v_k = Σ_{j⪯k} S_j q̇_j`;
//!   `a_k = a_λ(k) + S_k q̈_k + (v_k × S_k) q̇_k`, gravity as `a_0 = −g`.
//! - `∂v_k/∂q_j = S_j × v_k + δv_j`, `δv_j = v_λ(j) × S_j`;
//!   `∂a_k/∂q_j = S_j × a_k + A_j + δv_j × v_k`, `A_j = a_λ(j) × S_j − δv_j × v_λ(j)`;
//!   `∂v_k/∂q̇_j = S_j`, `∂a_k/∂q̇_j = D_j − v_k × S_j`, `D_j = 2 v_λ(j) × S_j`.
//! - A body's force `f_k = I_k a_k + v_k ×* I_k v_k` then varies as
//!   `S_j ×* f_k + I_k A_j + Y_k δv_j` (and `I_k D_j + Y_k S_j` in `q̇_j`), with
//!   the linear map `Y_k δ = −I_k (v_k × δ) + δ ×* I_k v_k + v_k ×* I_k δ`:
//!   the `k`-dependent parts are linear in `I_k` and `Y_k`, so they sum over a
//!   subtree into its composite `I^C`, `Y^C` (Pinocchio's `oYcrb`, `doYcrb`).
//! - A world-aligned wrench `(m, l)` at a point `p` of body `k` does not rotate
//!   with the body: its derivative differs from the rigid `S_j ×* w` by
//!   `E_j = (K ω_j + ω_j × m, ω_j × l)`, `K = (p·l) 1 − l pᵀ`, also summed per
//!   subtree.
//!
//! So, with `τ_i = S_iᵀ f_i^C` (+ the armature), `P_i = I_i^C S_i` and
//! `Q_i = Y_i^Cᵀ S_i`:
//!
//! | | `j ⪯ i` | `j ≻ i` (`i ⪯ j`) |
//! |---|---|---|
//! | `∂τ_i/∂q_j` | `P_i·A_j + Q_i·δv_j + S_i·E_j(i)` | `S_i·(S_j ×* f_j^C + I_j^C A_j + Y_j^C δv_j + E_j(j))` |
//! | `∂τ_i/∂q̇_j` | `P_i·D_j + Q_i·S_j` | `S_i·(I_j^C D_j + Y_j^C S_j)` |
//! | `∂τ_i/∂q̈_j` | `P_i·S_j` | `S_i·P_j` |
//!
//! and zero for joints on different branches. The dual-number version
//! ([`crate::derivatives::RneaDerivatives`], 2 nv RNEA passes) is the test
//! oracle of this one.

use nalgebra::DMatrix;

use crate::kinematics::{joint_placement, world_subspace};
use crate::model::Model;
use crate::rnea::ExternalWrench;
use crate::scalar::Scalar;
use crate::spatial::{Force, Inertia, Mat3, Motion, Transform, Vec3};

/// A 6 × 6 matrix mapping motions to forces, (angular, linear) blocks, row-major.
type Mat6<S> = [[S; 6]; 6];

#[inline(always)]
fn motion6<S: Scalar>(m: &Motion<S>) -> [S; 6] {
    [m.ang.0[0], m.ang.0[1], m.ang.0[2], m.lin.0[0], m.lin.0[1], m.lin.0[2]]
}

#[inline(always)]
fn force_of<S: Scalar>(a: &[S; 6]) -> Force<S> {
    Force { ang: Vec3([a[0], a[1], a[2]]), lin: Vec3([a[3], a[4], a[5]]) }
}

#[inline(always)]
fn mat6_mul<S: Scalar>(y: &Mat6<S>, m: &Motion<S>) -> Force<S> {
    let x = motion6(m);
    let mut out = [S::zero(); 6];
    for (o, row) in out.iter_mut().zip(y) {
        *o = row[0] * x[0] + row[1] * x[1] + row[2] * x[2] + row[3] * x[3] + row[4] * x[4] + row[5] * x[5];
    }
    force_of(&out)
}

/// `Yᵀ s` as a 6-vector (to pair with motions by a plain dot product).
#[inline(always)]
fn mat6_tr_mul<S: Scalar>(y: &Mat6<S>, s: &Motion<S>) -> [S; 6] {
    let x = motion6(s);
    let mut out = [S::zero(); 6];
    for (r, row) in y.iter().enumerate() {
        for c in 0..6 {
            out[c] += row[c] * x[r];
        }
    }
    out
}

#[inline(always)]
fn dot6<S: Scalar>(a: &[S; 6], m: &Motion<S>) -> S {
    let x = motion6(m);
    a[0] * x[0] + a[1] * x[1] + a[2] * x[2] + a[3] * x[3] + a[4] * x[4] + a[5] * x[5]
}

/// The wrench terms of a subtree: `K = Σ (p·l) 1 − l pᵀ`, `Σ m`, `Σ l`.
#[derive(Clone, Copy, Debug)]
struct WrenchSums<S> {
    k: Mat3<S>,
    m: Vec3<S>,
    l: Vec3<S>,
}

impl<S: Scalar> WrenchSums<S> {
    fn zeros() -> Self {
        WrenchSums { k: Mat3::zeros(), m: Vec3::zeros(), l: Vec3::zeros() }
    }
    /// `E_j` for a joint of world subspace `s`: zero for a prismatic joint.
    #[inline(always)]
    fn e(&self, s: &Motion<S>) -> Force<S> {
        let w = s.ang;
        Force { ang: self.k.mul_vec(&w) + w.cross(&self.m), lin: w.cross(&self.l) }
    }
}

/// Workspace and result of [`AnalyticalRneaDerivatives::compute`], allocated
/// once for a model (the same outputs as [`crate::derivatives::RneaDerivatives`]).
/// Generic over [`Scalar`] like every algorithm here: with `Dual64` inputs
/// one pass also gives the derivatives of the three matrices along a
/// direction, i.e. second derivatives of τ.
#[derive(Clone, Debug)]
pub struct AnalyticalRneaDerivatives<S: Scalar = f64> {
    o_x_i: Vec<Transform<S>>,
    s: Vec<Motion<S>>,
    v: Vec<Motion<S>>,
    a: Vec<Motion<S>>,
    dv: Vec<Motion<S>>,
    da_q: Vec<Motion<S>>,
    da_v: Vec<Motion<S>>,
    /// Composite inertia `I^C`, then force `f^C`, then `Y^C`, per subtree.
    inertia: Vec<Inertia<S>>,
    force: Vec<Force<S>>,
    y: Vec<Mat6<S>>,
    wrench: Vec<WrenchSums<S>>,
    /// The generalized forces `τ = RNEA(q, v, a, fext)` of the last call.
    pub tau: Vec<S>,
    /// `∂τ/∂q`, nv × nv.
    pub dtau_dq: DMatrix<S>,
    /// `∂τ/∂v`, nv × nv.
    pub dtau_dv: DMatrix<S>,
    /// `∂τ/∂a = M(q)`, nv × nv (armature included).
    pub dtau_da: DMatrix<S>,
}

impl<S: Scalar> AnalyticalRneaDerivatives<S> {
    /// Allocates for `model`.
    pub fn new(model: &Model) -> Self {
        let n = model.joints.len();
        let nv = model.nv();
        AnalyticalRneaDerivatives {
            o_x_i: vec![Transform::identity(); n],
            s: vec![Motion::zeros(); n],
            v: vec![Motion::zeros(); n],
            a: vec![Motion::zeros(); n],
            dv: vec![Motion::zeros(); n],
            da_q: vec![Motion::zeros(); n],
            da_v: vec![Motion::zeros(); n],
            inertia: vec![Inertia::zeros(); n],
            force: vec![Force::zeros(); n],
            y: vec![[[S::zero(); 6]; 6]; n],
            wrench: vec![WrenchSums::zeros(); n],
            tau: vec![S::zero(); nv],
            dtau_dq: DMatrix::from_element(nv, nv, S::zero()),
            dtau_dv: DMatrix::from_element(nv, nv, S::zero()),
            dtau_da: DMatrix::from_element(nv, nv, S::zero()),
        }
    }

    /// Fills `tau` and the three partial derivatives of
    /// `τ = RNEA(q, v, a, fext)`, thesis (2.10) (wrenches in world axes at
    /// their frames, as [`crate::rnea::rnea`] takes them). Allocation-free.
    pub fn compute(&mut self, model: &Model, q: &[S], v: &[S], a: &[S], fext: &[ExternalWrench<S>]) {
        let a0 = Motion { ang: Vec3::zeros(), lin: -Vec3::lift(&model.gravity) };
        // Joints on different branches do not act on each other: those entries stay zero.
        self.dtau_dq.fill(S::zero());
        self.dtau_dv.fill(S::zero());
        self.dtau_da.fill(S::zero());
        // Forward: placements, world subspaces, velocities, accelerations, the bodies' inertias
        // and forces, Y_k, and the k-independent columns δv_j, A_j, D_j.
        for (i, joint) in model.joints.iter().enumerate() {
            let x = joint_placement(joint, q[joint.idx]);
            let (o_x_i, v_p, a_p) = match joint.parent {
                Some(p) => (self.o_x_i[p].compose(&x), self.v[p], self.a[p]),
                None => (x, Motion::zeros(), a0),
            };
            let s = world_subspace(joint, &o_x_i);
            let (qd, qdd) = (v[joint.idx], a[joint.idx]);
            let vi = v_p + s.scale(qd);
            let ai = a_p + s.scale(qdd) + vi.cross_motion(&s).scale(qd);
            let dv = v_p.cross_motion(&s);
            self.dv[i] = dv;
            self.da_q[i] = a_p.cross_motion(&s) - dv.cross_motion(&v_p);
            self.da_v[i] = dv.scale(S::c(2.0));
            let inertia = Inertia::lift(&joint.inertia).transformed(&o_x_i);
            let h = inertia.mul_motion(&vi);
            self.force[i] = inertia.mul_motion(&ai) + vi.cross_force(&h);
            // Y δ = −I (v × δ) + δ ×* h + v ×* (I δ), column by column.
            let y = &mut self.y[i];
            for c in 0..6 {
                let mut e = [S::zero(); 6];
                e[c] = S::one();
                let d = Motion { ang: Vec3([e[0], e[1], e[2]]), lin: Vec3([e[3], e[4], e[5]]) };
                let col = d.cross_force(&h) + vi.cross_force(&inertia.mul_motion(&d))
                    - inertia.mul_motion(&vi.cross_motion(&d));
                for r in 0..3 {
                    y[r][c] = col.ang.0[r];
                    y[r + 3][c] = col.lin.0[r];
                }
            }
            self.o_x_i[i] = o_x_i;
            self.s[i] = s;
            self.v[i] = vi;
            self.a[i] = ai;
            self.inertia[i] = inertia;
            self.wrench[i] = WrenchSums::zeros();
        }
        for w in fext {
            let fr = &model.frames[w.frame];
            let Some(b) = fr.parent else { continue };
            let p = self.o_x_i[b].compose(&Transform::lift(&fr.placement)).trans;
            let (m, l) = (w.wrench.ang, w.wrench.lin);
            self.force[b] -= Force { ang: m + p.cross(&l), lin: l };
            let sums = &mut self.wrench[b];
            let pl = p.dot(&l);
            for r in 0..3 {
                for c in 0..3 {
                    sums.k.0[r][c] += if r == c { pl } else { S::zero() } - l.0[r] * p.0[c];
                }
            }
            sums.m += m;
            sums.l += l;
        }
        // Backward: τ and the three derivative blocks of each joint, then the composites.
        for (i, joint) in model.joints.iter().enumerate().rev() {
            let (ii, s) = (joint.idx, self.s[i]);
            let f = self.force[i];
            let inertia = self.inertia[i];
            let y = self.y[i];
            let sums = self.wrench[i];
            self.tau[ii] = s.dot(&f) + a[ii] * S::c(joint.armature);
            let p_i = inertia.mul_motion(&s);
            let q_i = mat6_tr_mul(&y, &s);
            // Columns j ⪯ i (j = i included): row i.
            let mut anc = Some(i);
            while let Some(j) = anc {
                let jj = model.joints[j].idx;
                let sj = &self.s[j];
                self.dtau_dq[(ii, jj)] = self.da_q[j].dot(&p_i) + dot6(&q_i, &self.dv[j]) + s.dot(&sums.e(sj));
                self.dtau_dv[(ii, jj)] = self.da_v[j].dot(&p_i) + dot6(&q_i, sj);
                self.dtau_da[(ii, jj)] = sj.dot(&p_i);
                anc = model.joints[j].parent;
            }
            self.dtau_da[(ii, ii)] += S::c(joint.armature);
            // Row j ≺ i, column i: the subtree of i moved by q_i, q̇_i, q̈_i.
            let fq = s.cross_force(&f) + inertia.mul_motion(&self.da_q[i]) + mat6_mul(&y, &self.dv[i]) + sums.e(&s);
            let fv = inertia.mul_motion(&self.da_v[i]) + mat6_mul(&y, &s);
            let mut anc = joint.parent;
            while let Some(j) = anc {
                let (jj, sj) = (model.joints[j].idx, &self.s[j]);
                self.dtau_dq[(jj, ii)] = sj.dot(&fq);
                self.dtau_dv[(jj, ii)] = sj.dot(&fv);
                self.dtau_da[(jj, ii)] = sj.dot(&p_i);
                anc = model.joints[j].parent;
            }
            if let Some(p) = joint.parent {
                self.inertia[p] += inertia;
                self.force[p] += f;
                let yp = &mut self.y[p];
                for r in 0..6 {
                    for c in 0..6 {
                        yp[r][c] += y[r][c];
                    }
                }
                let wp = &mut self.wrench[p];
                wp.k = wp.k.add_mat(&sums.k);
                wp.m += sums.m;
                wp.l += sums.l;
            }
        }
    }
}
