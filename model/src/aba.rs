//! Articulated-Body Algorithm: forward dynamics of thesis (2.13),
//! `a = M⁻¹ (τ − C + Σ J_iᵀ f_i)`, in `O(n)` without forming `M`
//! (Featherstone 2008, Table 7.1), written in world coordinates as in
//! Pinocchio, so that articulated inertias of a child and its parent add
//! without a 6 × 6 change of frame.
//!
//! The second algorithm beside [`crate::forward_dynamics::forward_dynamics`]
//! (RNEA + CRBA + the tree's sparse `LᵀL`): each is the other's test.

#![allow(clippy::needless_range_loop)] // dense 6 × 6 index arithmetic reads best as loops

use crate::kinematics::{joint_placement, world_subspace};
use crate::model::Model;
use crate::rnea::ExternalWrench;
use crate::spatial::{Force, Motion, Transform, Vec3};

/// A symmetric 6 × 6 articulated inertia, (angular, linear) blocks, row-major.
type Mat6 = [[f64; 6]; 6];

#[inline(always)]
fn six(ang: &Vec3<f64>, lin: &Vec3<f64>) -> [f64; 6] {
    [ang.0[0], ang.0[1], ang.0[2], lin.0[0], lin.0[1], lin.0[2]]
}

#[inline(always)]
fn mul(y: &Mat6, x: &[f64; 6]) -> [f64; 6] {
    let mut out = [0.0; 6];
    for (o, row) in out.iter_mut().zip(y) {
        *o = row[0] * x[0] + row[1] * x[1] + row[2] * x[2] + row[3] * x[3] + row[4] * x[4] + row[5] * x[5];
    }
    out
}

#[inline(always)]
fn dot(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]
}

/// Why the ABA stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AbaError {
    #[error("a coordinate, velocity or force given to the ABA is not finite")]
    NonFinite,
    #[error("the articulated inertia of joint {0} about its axis is not positive (massless subtree)")]
    SingularJoint(usize),
}

/// Workspace and result of [`Aba::compute`], allocated once for a model.
#[derive(Clone, Debug)]
pub struct Aba {
    o_x_i: Vec<Transform<f64>>,
    s: Vec<[f64; 6]>,
    v: Vec<Motion<f64>>,
    /// Velocity-product acceleration `c_i = (v_i × S_i) q̇_i`.
    c: Vec<[f64; 6]>,
    /// Articulated inertia and bias force of each subtree.
    ia: Vec<Mat6>,
    pa: Vec<[f64; 6]>,
    u_vec: Vec<[f64; 6]>,
    d: Vec<f64>,
    u: Vec<f64>,
    acc: Vec<[f64; 6]>,
    /// Generalized accelerations of the last call (indexed like v).
    pub ddq: Vec<f64>,
}

impl Aba {
    /// Allocates for `model`.
    pub fn new(model: &Model) -> Self {
        let n = model.joints.len();
        Aba {
            o_x_i: vec![Transform::identity(); n],
            s: vec![[0.0; 6]; n],
            v: vec![Motion::zeros(); n],
            c: vec![[0.0; 6]; n],
            ia: vec![[[0.0; 6]; 6]; n],
            pa: vec![[0.0; 6]; n],
            u_vec: vec![[0.0; 6]; n],
            d: vec![0.0; n],
            u: vec![0.0; n],
            acc: vec![[0.0; 6]; n],
            ddq: vec![0.0; model.nv()],
        }
    }

    /// Generalized accelerations for generalized forces `tau` (size nv,
    /// zeros on the base coordinates for the underactuated `H τ` of (2.10))
    /// and external wrenches (world axes at their frames, as
    /// [`crate::rnea::rnea`] takes them). Allocation-free.
    pub fn compute(
        &mut self,
        model: &Model,
        q: &[f64],
        v: &[f64],
        tau: &[f64],
        fext: &[ExternalWrench<f64>],
    ) -> Result<&[f64], AbaError> {
        let finite = |x: &[f64]| x.iter().all(|v| v.is_finite());
        if !(finite(q) && finite(v) && finite(tau)) {
            return Err(AbaError::NonFinite);
        }
        // Pass 1: placements, velocities, velocity-product accelerations, rigid inertias as
        // the first articulated ones, bias forces v ×* I v.
        for (i, joint) in model.joints.iter().enumerate() {
            let x = joint_placement(joint, q[joint.idx]);
            let (o_x_i, v_p) = match joint.parent {
                Some(p) => (self.o_x_i[p].compose(&x), self.v[p]),
                None => (x, Motion::zeros()),
            };
            let s = world_subspace(joint, &o_x_i);
            let qd = v[joint.idx];
            let vi = v_p + s.scale(qd);
            let c = vi.cross_motion(&s).scale(qd);
            let inertia = joint.inertia.transformed(&o_x_i);
            let f = vi.cross_force(&inertia.mul_motion(&vi));
            // I = [[I_o, [h]×], [[h]×ᵀ, m 1]].
            let (io, h, m) = (inertia.i_o.0, inertia.h.0, inertia.mass);
            let hx = [[0.0, -h[2], h[1]], [h[2], 0.0, -h[0]], [-h[1], h[0], 0.0]];
            let y = &mut self.ia[i];
            for r in 0..3 {
                for k in 0..3 {
                    y[r][k] = io[r][k];
                    y[r][k + 3] = hx[r][k];
                    y[r + 3][k] = hx[k][r];
                    y[r + 3][k + 3] = if r == k { m } else { 0.0 };
                }
            }
            self.o_x_i[i] = o_x_i;
            self.s[i] = six(&s.ang, &s.lin);
            self.v[i] = vi;
            self.c[i] = six(&c.ang, &c.lin);
            self.pa[i] = six(&f.ang, &f.lin);
        }
        for w in fext {
            let fr = &model.frames[w.frame];
            let Some(b) = fr.parent else { continue };
            let p = self.o_x_i[b].compose(&fr.placement).trans;
            let world = Force { ang: w.wrench.ang + p.cross(&w.wrench.lin), lin: w.wrench.lin };
            let e = six(&world.ang, &world.lin);
            for (pa, e) in self.pa[b].iter_mut().zip(e) {
                *pa -= e;
            }
        }
        // Pass 2: articulated inertias and bias forces, leaves to root.
        for (i, joint) in model.joints.iter().enumerate().rev() {
            let s = self.s[i];
            let uv = mul(&self.ia[i], &s);
            let d = dot(&s, &uv) + joint.armature;
            let scale = self.ia[i][0][0].abs() + self.ia[i][1][1].abs() + self.ia[i][2][2].abs() + self.ia[i][3][3];
            if d.is_nan() || d <= 1e-12 * scale.max(f64::MIN_POSITIVE) * dot(&s, &s) {
                return Err(AbaError::SingularJoint(i));
            }
            let u = tau[joint.idx] - dot(&s, &self.pa[i]);
            self.u_vec[i] = uv;
            self.d[i] = d;
            self.u[i] = u;
            if let Some(p) = joint.parent {
                // Iᵃ = Iᴬ − U Uᵀ / D, pᵃ = pᴬ + Iᵃ c + U u / D, both added to the parent's.
                let mut ia = self.ia[i];
                for r in 0..6 {
                    for k in 0..6 {
                        ia[r][k] -= uv[r] * uv[k] / d;
                    }
                }
                let ic = mul(&ia, &self.c[i]);
                let (pa_i, ud) = (self.pa[i], u / d);
                for r in 0..6 {
                    self.pa[p][r] += pa_i[r] + ic[r] + uv[r] * ud;
                    for k in 0..6 {
                        self.ia[p][r][k] += ia[r][k];
                    }
                }
            }
        }
        // Pass 3: accelerations, root to leaves; gravity as the world's acceleration −g.
        let g = model.gravity;
        let a0 = [0.0, 0.0, 0.0, -g.0[0], -g.0[1], -g.0[2]];
        for (i, joint) in model.joints.iter().enumerate() {
            let a_p = match joint.parent {
                Some(p) => self.acc[p],
                None => a0,
            };
            let mut a = [0.0; 6];
            for r in 0..6 {
                a[r] = a_p[r] + self.c[i][r];
            }
            let qdd = (self.u[i] - dot(&self.u_vec[i], &a)) / self.d[i];
            for r in 0..6 {
                a[r] += self.s[i][r] * qdd;
            }
            self.acc[i] = a;
            self.ddq[joint.idx] = qdd;
        }
        Ok(&self.ddq)
    }
}
