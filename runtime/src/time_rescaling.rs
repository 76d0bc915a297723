//! Time Rescaling (thesis §3.2.2): the references of every task synchronised with the patient's
//! schedule by playing the nominal trajectory at a rescaled time.
//!
//! The schedule gives the nominal time reached, `t_r = s⁻¹(σ)`, its rate `ṫ_r` and acceleration
//! `ẗ_r`. Then, thesis (3.33)–(3.34):
//!
//! - `q^TR = 𝒬(t_r)`, `q̇^TR = 𝒬̇(t_r) ṫ_r`, `q̈^TR = 𝒬̈(t_r) ṫ_r² + 𝒬̇(t_r) ẗ_r`;
//! - `x^TR` by the same chain rule on the CoM (a function of q alone, so it is the forward
//!   kinematics of q^TR), and the DCM (2.8) from it;
//! - `p^TR` by **inverse dynamics** of the rescaled motion: RNEA gives `M q̈ + C`, its six base
//!   rows are carried by the support foot's wrench `w` alone, `J_bᵀ w = (M q̈ + C)_b`, and the
//!   CoP is where that wrench's horizontal moment vanishes on the sole plane. The actuated
//!   torques of the rescaled motion, `(M q̈ + C)_a − J_aᵀ w`, replace the nominal τ*.
//!
//! A rescaled motion may need the ground to pull (`f_z ≤ 0`) or put its CoP outside the sole:
//! that is reported ([`RescaledReference`]), not hidden — it is the thesis' point (Fig. 3.17).
//!
//! In double support (used by the double-support Virtual Guides of thesis Appendix B) the same
//! chain rule gives the kinematics; the base rows are carried by the two feet's wrenches, a
//! closed chain that leaves their internal wrench free: the wrenches that carry them with the
//! least actuated torques, among those the contacts can exert (no moment about a rolling foot's
//! edge), are taken
//! ([`TimeRescaling::double_support_torques`]). The CoP, a function of the sum of the wrenches,
//! does not depend on that choice.
//!
//! [`TimeRescaling::reference_into`] allocates nothing.

use exo_model::artifact::ContactKind;
use exo_model::{Data, FrameId, Model, ReferenceFrame, frame_jacobian, frame_placement, rnea};

use crate::playback::{Playback, Reference};

/// What the inverse dynamics of the rescaled motion found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RescaledReference {
    /// The normal force on the ground [N] (both feet's in double support).
    pub normal_force: f64,
    /// The rescaled motion needs the ground to pull: its CoP is then left at the support foot's
    /// origin.
    pub pulls_on_ground: bool,
}

/// What [`TimeRescaling::double_support_torques`] found: the contact wrenches, each about its
/// frame's origin in world axes (force, then moment), their CoP and normal force.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DoubleSupportWrenches {
    pub wrenches: [[f64; 6]; 2],
    pub cop: [f64; 2],
    pub normal_force: f64,
}

/// Inverse dynamics of rescaled references.
#[derive(Clone, Debug)]
pub struct TimeRescaling {
    model: Model,
    data: Data<f64>,
    /// Frame of each contact (index in the artifact's contact frames).
    feet: Vec<FrameId>,
    v_nom: Vec<f64>,
    tau: Vec<f64>,
    /// The first foot's Jacobian (6 × nv, row-major) while the second one is computed.
    jac: Vec<f64>,
    /// Sole half-length of each contact ([`TimeRescaling::set_sole_half_lengths`]).
    sole_half_length: Vec<f64>,
}

impl TimeRescaling {
    /// For `model` and the artifact's contact frames, in order.
    pub fn new(model: &Model, contact_frames: &[String]) -> Result<TimeRescaling, String> {
        if model.n_base() != 6 {
            return Err("time rescaling needs a floating base".into());
        }
        let feet = contact_frames
            .iter()
            .map(|f| model.frame_id(f).ok_or_else(|| format!("no frame `{f}` in model {}", model.name)))
            .collect::<Result<_, _>>()?;
        Ok(TimeRescaling {
            model: model.clone(),
            data: Data::new(model),
            feet,
            v_nom: vec![0.0; model.nv()],
            tau: vec![0.0; model.nv()],
            jac: vec![0.0; 6 * model.nv()],
            sole_half_length: vec![0.0; contact_frames.len()],
        })
    }

    /// The reference at nominal walk time `t_r` travelled at rate `rate` (ṫ_r) with
    /// acceleration `rate_dot` (ẗ_r), into `out` (from [`Playback::reference`]); `out.t` is
    /// `t_r`.
    pub fn reference_into(
        &mut self,
        pb: &Playback,
        t_r: f64,
        rate: f64,
        rate_dot: f64,
        out: &mut Reference,
    ) -> RescaledReference {
        let k = pb.segment_at(t_r);
        self.segment_reference_into(pb, k, t_r - pb.segments()[k].start, rate, rate_dot, out)
    }

    /// As [`TimeRescaling::reference_into`], `local` seconds into segment `k` (both ends of a
    /// segment included: the end of a step is still that step).
    pub fn segment_reference_into(
        &mut self,
        pb: &Playback,
        k: usize,
        local: f64,
        rate: f64,
        rate_dot: f64,
        out: &mut Reference,
    ) -> RescaledReference {
        pb.sample_segment_into(k, local, out);
        if out.contacts.is_empty() || out.contacts.len() > 2 {
            return RescaledReference { normal_force: f64::NAN, pulls_on_ground: false };
        }
        let nv = self.model.nv();
        self.v_nom.copy_from_slice(&out.v);
        for i in 0..nv {
            out.v[i] = self.v_nom[i] * rate;
            out.a[i] = out.a[i] * rate * rate + self.v_nom[i] * rate_dot;
        }
        // ξ = c + ċ/ω (2.8): the nominal ξ* plus the change of ċ over ω.
        let g = exo_model::model::STANDARD_GRAVITY;
        let omega = (g / out.com[2].max(1e-3)).sqrt();
        for k in 0..3 {
            out.com_acc[k] = out.com_acc[k] * rate * rate + out.com_vel[k] * rate_dot;
            let v = out.com_vel[k] * rate;
            if k < 2 {
                out.dcm[k] += (v - out.com_vel[k]) / omega;
            }
            out.com_vel[k] = v;
        }
        if out.contacts.len() == 2 {
            let contacts = [out.contacts[0], out.contacts[1]];
            let kinds = [out.contact_kinds[0], out.contact_kinds[1]];
            let (q, v, a) = (std::mem::take(&mut out.q), std::mem::take(&mut out.v), std::mem::take(&mut out.a));
            let r = self.double_support_torques(&q, &v, &a, contacts, kinds, &mut out.tau);
            (out.q, out.v, out.a) = (q, v, a);
            if let Some(w) = r {
                let pulls = w.normal_force <= 1e-6 * self.model.mass * g;
                if !pulls {
                    out.cop = w.cop;
                }
                return RescaledReference { normal_force: w.normal_force, pulls_on_ground: pulls };
            }
            return RescaledReference { normal_force: f64::NAN, pulls_on_ground: true };
        }
        // Inverse dynamics with the support foot's wrench (3.34).
        rnea(&self.model, &mut self.data, &out.q, &out.v, &out.a, &[]);
        self.tau.copy_from_slice(self.data.tau.as_slice());
        let tau = &self.tau;
        let foot = self.feet[out.contacts[0]];
        let origin = frame_placement(&self.model, &self.data, foot).trans.0;
        let j = frame_jacobian(&self.model, &mut self.data, foot, ReferenceFrame::LocalWorldAligned);
        // J_bᵀ w = τ_b.
        let jbt = nalgebra::Matrix6::from_fn(|r, c| j[(c, r)]);
        let tb = nalgebra::Vector6::from_fn(|r, _| tau[r]);
        let Some(w) = jbt.lu().solve(&tb) else {
            return RescaledReference { normal_force: f64::NAN, pulls_on_ground: true };
        };
        for (k, jj) in self.model.actuated().map(|jt| jt.idx).enumerate() {
            let mut t = tau[jj];
            for r in 0..6 {
                t -= j[(r, jj)] * w[r];
            }
            out.tau[k] = t;
        }
        let (fz, nx, ny) = (w[2], w[3], w[4]);
        let pulls = fz <= 1e-6 * self.model.mass * g;
        out.cop = if pulls { [origin[0], origin[1]] } else { [origin[0] - ny / fz, origin[1] + nx / fz] };
        RescaledReference { normal_force: fz, pulls_on_ground: pulls }
    }

    /// The sole half-length of each contact (artifact order), where a rolling foot's edge is
    /// (`ContactKind::contact_point`); 0 until set (the edge at the frame's origin).
    pub fn set_sole_half_lengths(&mut self, half_lengths: &[f64]) {
        for (s, &h) in self.sole_half_length.iter_mut().zip(half_lengths) {
            *s = h;
        }
    }

    /// Inverse dynamics of `(q, v, a)` in double support on the contacts `contacts` (indices in
    /// the artifact's contact frames) of kinds `kinds`: the actuated torques
    /// `(M q̈ + C)_a − J_aᵀ f` into `tau` (actuated order), with the contact wrenches that carry
    /// the base rows, `J_bᵀ f = (M q̈ + C)_b`, and need the least actuated torques, among those
    /// each contact can exert: any wrench on a flat sole; on a rolling foot, no moment about its
    /// edge (the foot would roll about it). Returns the CoP of the wrenches' sum on the plane of the feet's mean height and
    /// its normal force; `None` when the base rows cannot be carried. With `v = a = 0` the
    /// torques are the double-support gravity compensation of thesis (B.3). Allocates nothing.
    pub fn double_support_torques(
        &mut self,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        contacts: [usize; 2],
        kinds: [ContactKind; 2],
        tau: &mut [f64],
    ) -> Option<DoubleSupportWrenches> {
        use nalgebra::{Matrix6, SMatrix, SVector};
        let nv = self.model.nv();
        let feet = contacts.map(|c| self.feet[c]);
        rnea(&self.model, &mut self.data, q, v, a, &[]);
        self.tau.copy_from_slice(self.data.tau.as_slice());
        let x = feet.map(|f| frame_placement(&self.model, &self.data, f));
        {
            let j0 = frame_jacobian(&self.model, &mut self.data, feet[0], ReferenceFrame::LocalWorldAligned);
            for r in 0..6 {
                for c in 0..nv {
                    self.jac[r * nv + c] = j0[(r, c)];
                }
            }
        }
        let j1 = frame_jacobian(&self.model, &mut self.data, feet[1], ReferenceFrame::LocalWorldAligned);
        let jac0 = &self.jac;
        let jf = |foot: usize, r: usize, c: usize| if foot == 0 { jac0[r * nv + c] } else { j1[(r, c)] };
        // The wrenches each contact can exert, about its frame's origin in world axes: the
        // columns of B_i (6 × 6, a rolling foot's last column zero).
        let mut basis = [SMatrix::<f64, 6, 6>::zeros(); 2];
        for f in 0..2 {
            let r = &x[f].rot.0;
            let col = |k: usize| [r[0][k], r[1][k], r[2][k]];
            let edge = match kinds[f] {
                ContactKind::HeelEdge => Some(-self.sole_half_length[contacts[f]]),
                ContactKind::ToeEdge => Some(self.sole_half_length[contacts[f]]),
                _ => None,
            };
            match edge {
                None => basis[f] = SMatrix::<f64, 6, 6>::identity(),
                Some(e) => {
                    // Force at the edge point d = R (e, 0, 0): moment d × f about the origin;
                    // moments about the sole's x and z axes only.
                    let d = col(0).map(|c| c * e);
                    for k in 0..3 {
                        let mut u = [0.0; 3];
                        u[k] = 1.0;
                        let m = [d[1] * u[2] - d[2] * u[1], d[2] * u[0] - d[0] * u[2], d[0] * u[1] - d[1] * u[0]];
                        for i in 0..3 {
                            basis[f][(i, k)] = u[i];
                            basis[f][(3 + i, k)] = m[i];
                        }
                    }
                    for (k, axis) in [col(0), col(2)].iter().enumerate() {
                        for i in 0..3 {
                            basis[f][(3 + i, 3 + k)] = axis[i];
                        }
                    }
                }
            }
        }
        // The wrenches f = B y that carry the base rows, G y = (M q̈ + C)_b with
        // G = [J_b0ᵀ B_0, J_b1ᵀ B_1] (6 × 12), and give the least actuated torques:
        // min ‖τ_a‖² + ε ‖y‖², τ_a = (M q̈ + C)_a − A y, by its KKT system (18 × 18). The
        // closed chain's internal wrench is then the one a torque-minimising gait generator
        // would pick (ε only regularises the zero columns of a rolling foot).
        let mut gm = SMatrix::<f64, 6, 12>::zeros();
        for (f, b) in basis.iter().enumerate() {
            let jbt = Matrix6::from_fn(|i, r| jf(f, r, i));
            let block = jbt * b;
            gm.fixed_view_mut::<6, 6>(0, 6 * f).copy_from(&block);
        }
        const EPS: f64 = 1e-6;
        let mut kkt = SMatrix::<f64, 18, 18>::zeros();
        let mut rhs = SVector::<f64, 18>::zeros();
        for jj in self.model.actuated().map(|jt| jt.idx) {
            let mut row = SVector::<f64, 12>::zeros();
            for f in 0..2 {
                for c in 0..6 {
                    row[6 * f + c] = (0..6).map(|r| jf(f, r, jj) * basis[f][(r, c)]).sum();
                }
            }
            let t0 = self.tau[jj];
            for i in 0..12 {
                rhs[i] += row[i] * t0;
                for k in 0..12 {
                    kkt[(i, k)] += row[i] * row[k];
                }
            }
        }
        for i in 0..12 {
            kkt[(i, i)] += EPS;
            for r in 0..6 {
                kkt[(12 + r, i)] = gm[(r, i)];
                kkt[(i, 12 + r)] = gm[(r, i)];
            }
        }
        for r in 0..6 {
            rhs[12 + r] = self.tau[r];
        }
        let sol = kkt.lu().solve(&rhs)?;
        if !sol.iter().all(|x| x.is_finite()) {
            return None;
        }
        let mut w = [[0.0f64; 6]; 2];
        for (f, wf) in w.iter_mut().enumerate() {
            let yf = sol.fixed_rows::<6>(6 * f);
            let wv = basis[f] * yf;
            for (r, x) in wf.iter_mut().enumerate() {
                *x = wv[r];
            }
        }
        for (k, jj) in self.model.actuated().map(|jt| jt.idx).enumerate() {
            let mut t = self.tau[jj];
            for (f, wf) in w.iter().enumerate() {
                for (r, x) in wf.iter().enumerate() {
                    t -= jf(f, r, jj) * x;
                }
            }
            tau[k] = t;
        }
        // The sum of the wrenches about the world origin, and its CoP at the feet's mean height.
        let o = x.map(|p| p.trans.0);
        let (mut force, mut moment) = ([0.0f64; 3], [0.0f64; 3]);
        for (wf, of) in w.iter().zip(&o) {
            let fl = [wf[0], wf[1], wf[2]];
            let cross = [of[1] * fl[2] - of[2] * fl[1], of[2] * fl[0] - of[0] * fl[2], of[0] * fl[1] - of[1] * fl[0]];
            for i in 0..3 {
                force[i] += fl[i];
                moment[i] += wf[3 + i] + cross[i];
            }
        }
        let h = 0.5 * (o[0][2] + o[1][2]);
        let fz = force[2];
        let cop = [(h * force[0] - moment[1]) / fz, (moment[0] + h * force[1]) / fz];
        Some(DoubleSupportWrenches { wrenches: w, cop, normal_force: fz })
    }
}
