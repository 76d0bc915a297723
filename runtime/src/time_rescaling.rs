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
//! In double support the reference is the nominal one (TR acts in single support only).
//!
//! [`TimeRescaling::reference_into`] allocates nothing.

use exo_model::{Data, FrameId, Model, ReferenceFrame, frame_jacobian, frame_placement, rnea};

use crate::playback::{Playback, Reference};

/// What the inverse dynamics of the rescaled motion found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RescaledReference {
    /// The support foot's normal force [N] (single support), NaN in double support.
    pub normal_force: f64,
    /// The rescaled motion needs the ground to pull: its CoP is then left at the support foot's
    /// origin.
    pub pulls_on_ground: bool,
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
        if out.contacts.len() != 1 {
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
}
