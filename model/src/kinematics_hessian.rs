//! Second derivatives of frame and CoM quantities, in closed form.
//!
//! The Lagrangian of a transcription weights each kinematic constraint row by
//! its multiplier; the rows are components of a frame's world placement
//! `(p, R)`, of its velocity (`ℓ`, the velocity of its origin, and `ω`, both
//! in world axes: thesis (2.5) differentiated once) and of the CoM (2.7). This
//! module gives the Hessian with respect to `(q, v)` of
//!
//! ```text
//! ψ = w_p·p + ⟨W_R, R⟩ + w_ℓ·ℓ + w_ω·ω      (a frame)
//! ψ = w_c·c                                  (the CoM)
//! ```
//!
//! without dual numbers. Every joint has one coordinate, with the motion
//! subspace `S_j = (ω_j, ν_j)` in world coordinates at the world origin. For
//! `i ⪯ j` (joint `i` supports joint `j`), moving `q_i` carries everything
//! below it rigidly, so `∂S_j/∂q_i = S_i × S_j` (zero unless `i ≺ j`), a free
//! vector `a` below `i` moves with `ω_i × a`, and a point with `ν_i + ω_i × x`.
//! Hence, with `u_j = ν_j + ω_j × p` (the point velocity of `p` along `S_j`)
//! and `W_j = Σ_{k ≻ j} S_k v_k` (the frame's velocity from the joints below
//! `j`):
//!
//! - `∂²p/∂q_i∂q_j = ω_i × u_j`;
//! - `∂²R/∂q_i∂q_j = [ω_i × ω_j]× R + [ω_j]× [ω_i]× R`;
//! - the world velocity `V = Σ S_k v_k` has `∂V/∂q_j = S_j × W_j`,
//!   `∂²V/∂q_i∂q_j = S_i × (S_j × W_j)` (Jacobi's identity),
//!   `∂²V/∂q_i∂v_j = S_i × S_j` for `i ≺ j` and zero otherwise; `ω = V_ω`,
//!   `ℓ = V_ν + V_ω × p`, and `∂²/∂v∂v` of both vanish;
//! - `M ∂²c/∂q_i∂q_j = ω_i × (m_j ν_j + ω_j × h_j)`, with `m_j` and `h_j`
//!   the mass and world first moment of the subtree of `j`.
//!
//! Each Hessian costs a few cross products per pair of joints on the frame's
//! chain, where a hyper-dual pass per pair costs a forward kinematics.

use crate::data::Data;
use crate::kinematics::{frame_placement, world_subspace};
use crate::model::{FrameId, Model};
use crate::spatial::{Mat3, Motion, Vec3};

/// Weights of a frame's quantities in ψ (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameWeights {
    /// On the world position of the frame origin.
    pub position: Vec3<f64>,
    /// On the entries of the frame's world rotation (`⟨W_R, R⟩ = Σ W_ab R_ab`).
    pub rotation: Mat3<f64>,
    /// On the velocity of the frame origin, world axes (local-world-aligned).
    pub linear_velocity: Vec3<f64>,
    /// On the angular velocity, world axes.
    pub angular_velocity: Vec3<f64>,
}

impl FrameWeights {
    pub fn zeros() -> FrameWeights {
        FrameWeights {
            position: Vec3::zeros(),
            rotation: Mat3::zeros(),
            linear_velocity: Vec3::zeros(),
            angular_velocity: Vec3::zeros(),
        }
    }
}

/// Workspace of [`KinematicsHessian`], allocated once per model.
#[derive(Clone, Debug)]
pub struct KinematicsHessian {
    nv: usize,
    s: Vec<Motion<f64>>,
    u: Vec<Vec3<f64>>,
    below: Vec<Motion<f64>>,
    dv: Vec<Motion<f64>>,
    subtree_mass: Vec<f64>,
    subtree_h: Vec<Vec3<f64>>,
}

impl KinematicsHessian {
    pub fn new(model: &Model) -> KinematicsHessian {
        let nb = model.joints.len();
        KinematicsHessian {
            nv: model.nv(),
            s: vec![Motion::zeros(); nb],
            u: vec![Vec3::zeros(); nb],
            below: vec![Motion::zeros(); nb],
            dv: vec![Motion::zeros(); nb],
            subtree_mass: vec![0.0; nb],
            subtree_h: vec![Vec3::zeros(); nb],
        }
    }

    /// Adds the Hessian of a frame's ψ with respect to `(q, v)` to `h`, a
    /// dense row-major `2nv × 2nv` matrix (`q_k` at `k`, `v_k` at `nv + k`,
    /// `k` the joint's coordinate index), both triangles. `data` holds the
    /// placements of `q` ([`crate::forward_kinematics`]); the joint velocities
    /// are `v`.
    #[allow(clippy::needless_range_loop)] // pairs (a, b) of the chain, by position
    pub fn add_frame(
        &mut self,
        model: &Model,
        data: &Data<f64>,
        v: &[f64],
        frame: FrameId,
        w: &FrameWeights,
        h: &mut [f64],
    ) {
        let n2 = 2 * self.nv;
        debug_assert_eq!(h.len(), n2 * n2);
        let Some(body) = model.frames[frame].parent else {
            return; // fixed in the world
        };
        let x = frame_placement(model, data, frame);
        let p = x.trans;
        let (g, g_axial) = rotation_weights(w, &x.rot);
        let g_trace = g[0][0] + g[1][1] + g[2][2];
        let chain = &model.supports[body];
        let m = chain.len();
        for (a, &j) in chain.iter().enumerate() {
            let s = world_subspace(&model.joints[j], &data.o_x_i[j]);
            self.s[a] = s;
            self.u[a] = s.lin + s.ang.cross(&p);
        }
        // W_a, suffix sums along the chain, and ∂V/∂q_a = S_a × W_a.
        self.below[m - 1] = Motion::zeros();
        for a in (0..m - 1).rev() {
            let next = self.s[a + 1].scale(v[model.joints[chain[a + 1]].idx]);
            self.below[a] = self.below[a + 1] + next;
        }
        for a in 0..m {
            self.dv[a] = self.s[a].cross_motion(&self.below[a]);
        }
        let vel = self.below[0] + self.s[0].scale(v[model.joints[chain[0]].idx]);
        let (wp, wl, ww) = (&w.position, &w.linear_velocity, &w.angular_velocity);
        for a in 0..m {
            let (sa, ua, ia) = (&self.s[a], &self.u[a], model.joints[chain[a]].idx);
            for b in a..m {
                let (sb, ub, ib) = (&self.s[b], &self.u[b], model.joints[chain[b]].idx);
                // q_a × q_b, a ⪯ b.
                let d2p = sa.ang.cross(ub);
                let c = sa.ang.cross(&sb.ang);
                let rot = c.dot(&g_axial) + bilinear(&g, &sa.ang, &sb.ang) - sa.ang.dot(&sb.ang) * g_trace;
                let d2v = sa.cross_motion(&self.dv[b]);
                let d2l = d2v.lin
                    + d2v.ang.cross(&p)
                    + self.dv[a].ang.cross(ub)
                    + self.dv[b].ang.cross(ua)
                    + vel.ang.cross(&d2p);
                let qq = wp.dot(&d2p) + rot + ww.dot(&d2v.ang) + wl.dot(&d2l);
                h[ia * n2 + ib] += qq;
                if ia != ib {
                    h[ib * n2 + ia] += qq;
                }
            }
            // q_a × v_b for every b of the chain: ∂S_b/∂q_a = S_a × S_b if a ≺ b.
            for b in 0..m {
                let (sb, ib) = (&self.s[b], model.joints[chain[b]].idx);
                let ds = if a < b { sa.cross_motion(sb) } else { Motion::zeros() };
                let d2l = ds.lin + ds.ang.cross(&p) + sb.ang.cross(ua);
                let qv = ww.dot(&ds.ang) + wl.dot(&d2l);
                h[ia * n2 + self.nv + ib] += qv;
                h[(self.nv + ib) * n2 + ia] += qv;
            }
        }
    }

    /// Adds the gradient of a frame's ψ with respect to `(q, v)` to `g` (`2nv` entries, `q_k` at
    /// `k`, `v_k` at `nv + k`), from the same quantities as [`Self::add_frame`]: `∂p/∂q_j = u_j`,
    /// `∂R/∂q_j = [ω_j]× R`, `∂V/∂q_j = S_j × W_j`, `∂V/∂v_j = S_j`, `ℓ = V_ν + V_ω × p`;
    /// `data` holds the placements of `q`.
    pub fn add_frame_gradient(
        &mut self,
        model: &Model,
        data: &Data<f64>,
        v: &[f64],
        frame: FrameId,
        w: &FrameWeights,
        g: &mut [f64],
    ) {
        debug_assert_eq!(g.len(), 2 * self.nv);
        let Some(body) = model.frames[frame].parent else {
            return;
        };
        let x = frame_placement(model, data, frame);
        let p = x.trans;
        let (_, g_axial) = rotation_weights(w, &x.rot);
        let chain = &model.supports[body];
        let mut vel = Motion::zeros();
        for (a, &j) in chain.iter().enumerate() {
            self.s[a] = world_subspace(&model.joints[j], &data.o_x_i[j]);
            vel = vel + self.s[a].scale(v[model.joints[j].idx]);
        }
        let (wp, wl, ww) = (&w.position, &w.linear_velocity, &w.angular_velocity);
        // Walk the chain leaves first, so that `below` is W_a when joint a is reached.
        let mut below = Motion::zeros();
        for (a, &j) in chain.iter().enumerate().rev() {
            let joint = &model.joints[j];
            let s = self.s[a];
            let u = s.lin + s.ang.cross(&p);
            let dv = s.cross_motion(&below);
            let dl = dv.lin + dv.ang.cross(&p) + vel.ang.cross(&u);
            let i = joint.idx;
            g[i] += wp.dot(&u) + s.ang.dot(&g_axial) + ww.dot(&dv.ang) + wl.dot(&dl);
            g[self.nv + i] += ww.dot(&s.ang) + wl.dot(&u);
            below = below + s.scale(v[i]);
        }
    }

    /// Adds the Hessian of `w·c` (the CoM, thesis (2.7)) with respect to `q`
    /// to `h` (as [`Self::add_frame`]); `data` holds the placements of `q`.
    pub fn add_com(&mut self, model: &Model, data: &Data<f64>, w: &Vec3<f64>, h: &mut [f64]) {
        let n2 = 2 * self.nv;
        debug_assert_eq!(h.len(), n2 * n2);
        for (i, joint) in model.joints.iter().enumerate() {
            let x = &data.o_x_i[i];
            self.subtree_mass[i] = joint.inertia.mass;
            self.subtree_h[i] = x.rot.mul_vec(&joint.inertia.h) + x.trans.scale(joint.inertia.mass);
        }
        for (i, joint) in model.joints.iter().enumerate().rev() {
            if let Some(p) = joint.parent {
                let (m, hh) = (self.subtree_mass[i], self.subtree_h[i]);
                self.subtree_mass[p] += m;
                self.subtree_h[p] += hh;
            }
        }
        let w = w.scale(1.0 / model.mass);
        for (j, joint) in model.joints.iter().enumerate() {
            self.s[j] = world_subspace(joint, &data.o_x_i[j]);
        }
        for (j, joint) in model.joints.iter().enumerate() {
            let sj = self.s[j];
            let uj = sj.lin.scale(self.subtree_mass[j]) + sj.ang.cross(&self.subtree_h[j]);
            let ij = joint.idx;
            for &i in &model.supports[j] {
                let si = self.s[i];
                let val = w.dot(&si.ang.cross(&uj));
                let ii = model.joints[i].idx;
                h[ii * n2 + ij] += val;
                if ii != ij {
                    h[ij * n2 + ii] += val;
                }
            }
        }
    }
}

/// `G = W_R Rᵀ` and its axial vector: `⟨W_R, X R⟩ = ⟨X, G⟩`, and `⟨[c]×, G⟩ = c · axial(G)`.
#[inline(always)]
fn rotation_weights(w: &FrameWeights, rot: &Mat3<f64>) -> ([[f64; 3]; 3], Vec3<f64>) {
    let g = w.rotation.mul_mat(&rot.transpose()).0;
    (g, Vec3([g[2][1] - g[1][2], g[0][2] - g[2][0], g[1][0] - g[0][1]]))
}

/// `aᵀ G b`.
#[inline(always)]
fn bilinear(g: &[[f64; 3]; 3], a: &Vec3<f64>, b: &Vec3<f64>) -> f64 {
    g.iter().zip(&a.0).map(|(row, ar)| ar * (row[0] * b.0[0] + row[1] * b.0[1] + row[2] * b.0[2])).sum()
}
