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
//!
//! Such a pass changes only what moves with joint `i`: the bodies of its subtree, the subtree
//! sums of its ancestors, and the derivatives along those joints (on a tree, two coordinates
//! couple only when one joint supports the other). [`ProjectedRneaDerivatives::compute_base`]
//! keeps a pass's values; [`ProjectedRneaDerivatives::compute_along`] then redoes only that part
//! for a seed on one joint, in the same order of operations, so that its outputs are those of
//! [`ProjectedRneaDerivatives::compute`] to the bit.

use crate::kinematics::{forward_kinematics, forward_kinematics_of, frame_placement, world_subspace};
use crate::model::{JointId, Model};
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
    /// Each joint's own `F_i`, `I_i V^λ_i` and Θ term before the subtree sums (what
    /// [`Self::compute_along`] rebuilds an ancestor's sums from).
    own: Vec<[Force<S>; 3]>,
    /// The base pass, kept by [`Self::compute_base`].
    base: Option<Box<Base<S>>>,
}

/// A pass's values and inputs, kept for the passes along one coordinate.
#[derive(Clone, Debug)]
struct Base<S: Scalar> {
    values: ProjectedRneaDerivatives<S>,
    v: Vec<S>,
    a: Vec<S>,
    lambda: Vec<S>,
    fext: Vec<ExternalWrench<S>>,
}

/// What a pass along one joint's coordinate redoes ([`ProjectedRneaDerivatives::compute_along`]).
#[derive(Clone, Debug)]
pub struct Along {
    /// The joint and its subtree, in topological order.
    subtree: Vec<JointId>,
    /// Its ancestors, deepest first.
    ancestors: Vec<JointId>,
    /// Whether a joint is in the subtree or an ancestor.
    touched: Vec<bool>,
    /// Each ancestor's children, in decreasing order (the order of the full pass's sums).
    children: Vec<Vec<JointId>>,
}

impl Along {
    /// The part of a pass that a seed on the coordinate of `joint` changes.
    pub fn new(model: &Model, joint: JointId) -> Along {
        let nb = model.joints.len();
        let mut in_subtree = vec![false; nb];
        in_subtree[joint] = true;
        for i in joint + 1..nb {
            if let Some(p) = model.joints[i].parent {
                in_subtree[i] = in_subtree[p];
            }
        }
        let subtree: Vec<JointId> = (0..nb).filter(|&i| in_subtree[i]).collect();
        let mut ancestors = Vec::new();
        let mut up = model.joints[joint].parent;
        while let Some(p) = up {
            ancestors.push(p);
            up = model.joints[p].parent;
        }
        let mut touched = in_subtree;
        for &a in &ancestors {
            touched[a] = true;
        }
        let children =
            (0..nb).map(|p| (0..nb).rev().filter(|&c| model.joints[c].parent == Some(p)).collect()).collect();
        Along { subtree, ancestors, touched, children }
    }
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
            own: vec![[Force::zeros(); 3]; nb],
            base: None,
        }
    }

    /// Fills [`Self::dq`], [`Self::dv`] and [`Self::da`] at `(q, v, a)` with the wrenches `fext`
    /// (as [`crate::rnea`] takes them) and the multiplier `lambda`.
    pub fn compute(&mut self, model: &Model, q: &[S], v: &[S], a: &[S], fext: &[ExternalWrench<S>], lambda: &[S]) {
        forward_kinematics(model, &mut self.data, q);
        for i in 0..model.joints.len() {
            self.forward_step(model, i, v, a, lambda);
            self.own[i] = [self.force[i], self.pi[i], self.theta[i]];
        }
        for (i, joint) in model.joints.iter().enumerate().rev() {
            if let Some(p) = joint.parent {
                let (f, pi, th) = (self.force[i], self.pi[i], self.theta[i]);
                self.force[p] += f;
                self.pi[p] += pi;
                self.theta[p] += th;
            }
        }
        for j in 0..model.joints.len() {
            self.derivatives_at(model, j, lambda);
        }
        for w in fext {
            self.subtract_wrench(model, w, |_| true);
        }
    }

    /// [`Self::compute`], keeping its values for [`Self::compute_along`] (typically with no seed,
    /// before one pass per coordinate).
    pub fn compute_base(&mut self, model: &Model, q: &[S], v: &[S], a: &[S], fext: &[ExternalWrench<S>], lambda: &[S]) {
        self.compute(model, q, v, a, fext, lambda);
        // `self.base` is taken: cloning `self` copies its values only.
        let mut base = self.base.take().unwrap_or_else(|| {
            Box::new(Base { values: self.clone(), v: Vec::new(), a: Vec::new(), lambda: Vec::new(), fext: Vec::new() })
        });
        base.values.copy_values_from(self);
        for (keep, x) in [(&mut base.v, v), (&mut base.a, a), (&mut base.lambda, lambda)] {
            keep.clear();
            keep.extend_from_slice(x);
        }
        base.fext.clear();
        base.fext.extend_from_slice(fext);
        self.base = Some(base);
    }

    /// [`Self::compute`] at the inputs of the last [`Self::compute_base`] but `q`, which differs
    /// from that pass's only along the coordinate of `along`'s joint (a seed there, typically):
    /// only that joint's subtree, its ancestors' sums and the derivatives along them are redone,
    /// the rest is the base pass's. The outputs are [`Self::compute`]'s to the bit. Panics
    /// without a base pass.
    pub fn compute_along(&mut self, model: &Model, q: &[S], along: &Along) {
        let base = self.base.take().expect("compute_along needs a compute_base first");
        let (v, a, lambda) = (&base.v[..], &base.a[..], &base.lambda[..]);
        self.copy_values_from(&base.values);
        forward_kinematics_of(model, &mut self.data, q, &along.subtree);
        for &i in &along.subtree {
            self.forward_step(model, i, v, a, lambda);
        }
        // The subtree's sums, in the full pass's order; the joint's own goes to its parent below.
        for &i in along.subtree.iter().skip(1).rev() {
            let p = model.joints[i].parent.expect("below the joint");
            let (f, pi, th) = (self.force[i], self.pi[i], self.theta[i]);
            self.force[p] += f;
            self.pi[p] += pi;
            self.theta[p] += th;
        }
        // Each ancestor's sums again: its own terms, then its children's sums in decreasing order.
        for &p in &along.ancestors {
            let [mut f, mut pi, mut th] = base.values.own[p];
            for &c in &along.children[p] {
                f += self.force[c];
                pi += self.pi[c];
                th += self.theta[c];
            }
            (self.force[p], self.pi[p], self.theta[p]) = (f, pi, th);
        }
        for j in 0..model.joints.len() {
            if along.touched[j] {
                self.derivatives_at(model, j, lambda);
            }
        }
        for w in &base.fext {
            self.subtract_wrench(model, w, |j| along.touched[j]);
        }
        self.base = Some(base);
    }

    /// Joint `i`'s twist, λ-twist, acceleration, and its own `F_i`, `I_i V^λ_i` and Θ term, from
    /// its parent's and its placement in `self.data`.
    #[inline]
    fn forward_step(&mut self, model: &Model, i: JointId, v: &[S], a: &[S], lambda: &[S]) {
        let joint = &model.joints[i];
        let a0 = Motion { ang: Vec3::zeros(), lin: -Vec3::lift(&model.gravity) };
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

    /// The derivatives along joint `j`'s coordinate, from the subtree sums (wrenches aside).
    #[inline]
    fn derivatives_at(&mut self, model: &Model, j: JointId, lambda: &[S]) {
        let joint = &model.joints[j];
        let a0 = Motion { ang: Vec3::zeros(), lin: -Vec3::lift(&model.gravity) };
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

    /// A contact wrench's terms in `λᵀ ∂τ/∂q` along the joints that support its body and
    /// `along` accepts.
    #[inline]
    fn subtract_wrench(&mut self, model: &Model, w: &ExternalWrench<S>, along: impl Fn(JointId) -> bool) {
        let Some(b) = model.frames[w.frame].parent else { return };
        let p = frame_placement(model, &self.data, w.frame).trans;
        let f = w.wrench.lin;
        let world = Force { ang: w.wrench.ang + p.cross(&f), lin: f };
        let lb = self.v_lambda[b];
        for &j in &model.supports[b] {
            if !along(j) {
                continue;
            }
            let lp = model.joints[j].parent.map_or(Motion::zeros(), |p| self.v_lambda[p]);
            let s = self.s[j];
            let moved = (s.lin + s.ang.cross(&p)).cross(&f);
            let k = model.joints[j].idx;
            self.dq[k] -= s.cross_motion(&(lb - lp)).dot(&world) + lb.ang.dot(&moved);
        }
    }

    /// Copies every value (not the base) from `other`, without allocating.
    fn copy_values_from(&mut self, other: &ProjectedRneaDerivatives<S>) {
        self.data.o_x_i.copy_from_slice(&other.data.o_x_i);
        self.data.li_x_i.copy_from_slice(&other.data.li_x_i);
        self.s.copy_from_slice(&other.s);
        self.v.copy_from_slice(&other.v);
        self.v_lambda.copy_from_slice(&other.v_lambda);
        self.acc.copy_from_slice(&other.acc);
        self.force.copy_from_slice(&other.force);
        self.pi.copy_from_slice(&other.pi);
        self.theta.copy_from_slice(&other.theta);
        self.dq.copy_from_slice(&other.dq);
        self.dv.copy_from_slice(&other.dv);
        self.da.copy_from_slice(&other.da);
        self.own.copy_from_slice(&other.own);
    }
}
