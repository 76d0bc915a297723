//! Optimal Planning (OP): free-final-time LIP replanning at 1 kHz, thesis
//! chapter 4.
//!
//! * [`fixed_time`] — Problem 4.1: minimum-effort CoP input `u ∈ Ω(χ⁰, χᶠ, T)`
//!   (4.6) for a fixed duration `T`, transcribed as a dense QP per axis
//!   (§4.2.2, decoupling (4.15)–(4.18)).
//! * [`free_final_time`] — Problem 4.2 and Algorithm 1: bisection of the
//!   final time between the previous duration `T⁰` and the target `Tᵗ`.
//! * [`feasible_set`] — the set of feasible times `𝕋` (4.10) and velocities
//!   `𝕍` (4.21), §4.2.1 and Theorem 1.
//! * [`artifact_step`] — the nominal step from the cyclic single-support
//!   domain of a flat-foot trajectory artifact.
//! * [`op_demo`] — the LIP-only closed-loop demonstrations of Figures 4.2
//!   and 4.6 and the `bench op` driver.
//!
//! Frames and units follow the design notes: the local frame lies on the
//! ground under the support foot, X forward, Y left, SI units.

pub mod artifact_step;
pub mod feasible_set;
pub mod fixed_time;
pub mod free_final_time;
pub mod op_demo;

use crate::lip::{Lip, LipState};

pub use fixed_time::{Discretization, FixedTimeOutcome, FixedTimeSolver};
pub use free_final_time::{
    FeasibilityOracle, FreeFinalTimePlanner, PlanSource, PlannerSettings, TickOutput, WorkBound,
};

/// Largest number of input pieces a plan can hold (so `P ≤ MAX_PIECES − 1`).
pub const MAX_PIECES: usize = 16;

/// Errors of the planner set-up and queries.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanningError {
    /// A parameter is out of range or not finite.
    #[error("invalid planner input: {0}")]
    InvalidInput(&'static str),
    /// The start-of-exercise check of §4.1.1 failed.
    #[error(
        "the nominal step is not LIP-feasible over its nominal duration T_nom = {duration} s \
         (thesis §4.1.1); the terminal constraint (4.5) cannot be used"
    )]
    NominalStepInfeasible {
        /// The nominal duration that was checked.
        duration: f64,
    },
    /// The step is over (`T⁰ ≤ 0`, end of Algorithm 1).
    #[error("the step is finished (T0 <= 0)")]
    StepFinished,
}

/// A closed interval `[lo, hi]`, `lo < hi`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

impl Interval {
    /// Checked constructor: both finite and `lo < hi`.
    pub fn new(lo: f64, hi: f64) -> Result<Self, PlanningError> {
        if lo.is_finite() && hi.is_finite() && lo < hi {
            Ok(Self { lo, hi })
        } else {
            Err(PlanningError::InvalidInput("interval bounds must be finite with lo < hi"))
        }
    }

    /// Midpoint.
    pub fn center(&self) -> f64 {
        0.5 * (self.lo + self.hi)
    }

    /// Width `hi − lo`.
    pub fn width(&self) -> f64 {
        self.hi - self.lo
    }

    /// Distance by which `v` lies outside the interval (0 inside).
    pub fn violation(&self, v: f64) -> f64 {
        (self.lo - v).max(v - self.hi).max(0.0)
    }
}

/// Rectangular support polygon `SP = [u_mx, u_Mx] × [u_my, u_My]`, thesis
/// (4.14), in the support-foot frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SupportPolygon {
    /// Sagittal CoP bounds.
    pub x: Interval,
    /// Lateral CoP bounds.
    pub y: Interval,
}

impl SupportPolygon {
    /// The bounds of axis `0 → x`, `1 → y`.
    pub fn axis(&self, i: usize) -> Interval {
        if i == 0 { self.x } else { self.y }
    }
}

/// A nominal step: what the planner needs from the nominal trajectory `𝒯`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NominalStep {
    /// LIP natural frequency `ω` (rad/s), thesis (2.17).
    pub omega: f64,
    /// Support polygon of the step, thesis (4.14).
    pub polygon: SupportPolygon,
    /// Initial state `χ⁰ = 𝓕𝓚∘𝒯(0)`.
    pub initial: LipState,
    /// Terminal state `χᶠ = 𝓕𝓚∘𝒯(T_nom)`, thesis (4.5).
    pub terminal: LipState,
    /// Nominal duration `T_nom` (s).
    pub duration: f64,
    /// Swing-leg path length `L_max`, thesis (3.3).
    pub path_length: f64,
}

impl NominalStep {
    /// Rejects non-finite or out-of-range data.
    pub fn validate(&self) -> Result<(), PlanningError> {
        if !(self.omega.is_finite() && self.omega > 0.0) {
            return Err(PlanningError::InvalidInput("omega must be finite and positive"));
        }
        Interval::new(self.polygon.x.lo, self.polygon.x.hi)?;
        Interval::new(self.polygon.y.lo, self.polygon.y.hi)?;
        if !self.initial.is_finite() || !self.terminal.is_finite() {
            return Err(PlanningError::InvalidInput("boundary states must be finite"));
        }
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return Err(PlanningError::InvalidInput("nominal duration must be finite and positive"));
        }
        if !(self.path_length.is_finite() && self.path_length > 0.0) {
            return Err(PlanningError::InvalidInput("path length L_max must be finite and positive"));
        }
        Ok(())
    }

    /// Boundary conditions `(χ⁰, χᶠ)` of the step.
    pub fn boundary(&self) -> BoundaryConditions {
        BoundaryConditions { initial: self.initial, terminal: self.terminal }
    }
}

/// Boundary conditions `(χ⁰, χᶠ)` of Problems 4.1/4.2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundaryConditions {
    /// `χ⁰`.
    pub initial: LipState,
    /// `χᶠ`, thesis (4.5).
    pub terminal: LipState,
}

/// Residuals of a plan against the constraints of Problem 4.1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanResiduals {
    /// `‖χ^u(T) − χᶠ‖∞` (positions in m, velocities in m/s).
    pub terminal_error: f64,
    /// Largest distance of the CoP outside the support polygon (m).
    pub cop_violation: f64,
}

/// A CoP plan `u` on `[0, T]`: piecewise affine per axis between breaks
/// shared by both axes, possibly discontinuous at the breaks (thesis §4.2.2:
/// "piece-wise C¹ function in between non-uniform nodes").
///
/// Fixed capacity, `Copy`, no heap: cloning and shifting a plan allocate
/// nothing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plan {
    pieces: usize,
    breaks: [f64; MAX_PIECES + 1],
    u_start: [[f64; MAX_PIECES]; 2],
    u_end: [[f64; MAX_PIECES]; 2],
}

impl Default for Plan {
    fn default() -> Self {
        Self::empty()
    }
}

impl Plan {
    /// A plan of zero duration.
    pub const fn empty() -> Self {
        Self {
            pieces: 0,
            breaks: [0.0; MAX_PIECES + 1],
            u_start: [[0.0; MAX_PIECES]; 2],
            u_end: [[0.0; MAX_PIECES]; 2],
        }
    }

    /// Builds a plan from breaks `0 = t₀ < … < t_N` and per-piece endpoint
    /// values `[axis][piece]`. Returns `None` for inconsistent data.
    pub fn from_pieces(breaks: &[f64], start: [&[f64]; 2], end: [&[f64]; 2]) -> Option<Self> {
        let n = breaks.len().checked_sub(1)?;
        if n == 0 || n > MAX_PIECES || breaks[0] != 0.0 {
            return None;
        }
        if breaks.windows(2).any(|w| w[1].is_nan() || w[1] <= w[0] || !w[1].is_finite()) {
            return None;
        }
        let mut plan = Self::empty();
        plan.pieces = n;
        plan.breaks[..=n].copy_from_slice(breaks);
        for a in 0..2 {
            if start[a].len() != n || end[a].len() != n {
                return None;
            }
            plan.u_start[a][..n].copy_from_slice(start[a]);
            plan.u_end[a][..n].copy_from_slice(end[a]);
        }
        Some(plan)
    }

    /// Number of pieces.
    pub fn pieces(&self) -> usize {
        self.pieces
    }

    /// Duration `T`.
    pub fn duration(&self) -> f64 {
        self.breaks[self.pieces]
    }

    /// Break times `t₀ = 0, …, t_N = T`.
    pub fn breaks(&self) -> &[f64] {
        &self.breaks[..=self.pieces]
    }

    /// Input values of piece `k` of axis `a` at its start and end.
    pub fn piece_values(&self, axis: usize, k: usize) -> (f64, f64) {
        (self.u_start[axis][k], self.u_end[axis][k])
    }

    pub(crate) fn set_piece(&mut self, axis: usize, k: usize, start: f64, end: f64) {
        self.u_start[axis][k] = start;
        self.u_end[axis][k] = end;
    }

    pub(crate) fn set_breaks(&mut self, breaks: &[f64]) {
        self.pieces = breaks.len() - 1;
        self.breaks[..breaks.len()].copy_from_slice(breaks);
    }

    /// CoP `u(t)` (right-continuous; clamped to `[0, T]`).
    pub fn cop_at(&self, t: f64) -> [f64; 2] {
        if self.pieces == 0 {
            return [f64::NAN; 2];
        }
        let mut k = 0;
        while k + 1 < self.pieces && t >= self.breaks[k + 1] {
            k += 1;
        }
        let (ta, tb) = (self.breaks[k], self.breaks[k + 1]);
        let s = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
        [0, 1].map(|a| self.u_start[a][k] + s * (self.u_end[a][k] - self.u_start[a][k]))
    }

    /// `χ^u(t)` from `χ(0) = initial`, thesis (4.4), integrated exactly.
    pub fn state_at(&self, omega: f64, initial: LipState, t: f64) -> LipState {
        let lip = Lip::new(omega);
        let mut s = initial;
        let t = t.clamp(0.0, self.duration());
        for k in 0..self.pieces {
            let (ta, tb) = (self.breaks[k], self.breaks[k + 1]);
            if t <= ta {
                break;
            }
            let end = t.min(tb);
            let frac = (end - ta) / (tb - ta);
            for a in 0..2 {
                let (u0, u1) = (self.u_start[a][k], self.u_end[a][k]);
                let ue = u0 + frac * (u1 - u0);
                *s.axis_mut(a) = lip.step_foh(s.axis(a), u0, ue, end - ta);
            }
        }
        s
    }

    /// Drops `[0, dt)` and shifts time so that the remainder starts at 0
    /// (the tail used by the update (4.11)). A plan shorter than `dt`
    /// becomes empty.
    pub fn advance(&mut self, dt: f64) {
        if dt.is_nan() || dt <= 0.0 {
            return;
        }
        let total = self.duration();
        if dt >= total {
            self.pieces = 0;
            self.breaks[0] = 0.0;
            return;
        }
        // First piece that ends after dt (and is not a negligible sliver).
        let mut k = 0;
        while k + 1 < self.pieces && self.breaks[k + 1] <= dt + 1e-12 * total.max(1.0) {
            k += 1;
        }
        let (ta, tb) = (self.breaks[k], self.breaks[k + 1]);
        let s = ((dt - ta) / (tb - ta)).clamp(0.0, 1.0);
        let n = self.pieces - k;
        for a in 0..2 {
            let (u0, u1) = (self.u_start[a][k], self.u_end[a][k]);
            let um = u0 + s * (u1 - u0);
            self.u_start[a].copy_within(k..self.pieces, 0);
            self.u_end[a].copy_within(k..self.pieces, 0);
            self.u_start[a][0] = um;
        }
        self.breaks.copy_within(k..=self.pieces, 0);
        self.breaks[0] = 0.0;
        for b in &mut self.breaks[1..=n] {
            *b -= dt;
        }
        self.pieces = n;
    }

    /// Largest distance of the CoP outside `polygon` (0 when inside). Exact:
    /// on each piece the CoP is affine, so its extrema are at the ends.
    pub fn cop_violation(&self, polygon: &SupportPolygon) -> f64 {
        let mut v: f64 = 0.0;
        for a in 0..2 {
            let b = polygon.axis(a);
            for k in 0..self.pieces {
                v = v.max(b.violation(self.u_start[a][k])).max(b.violation(self.u_end[a][k]));
            }
        }
        if self.pieces > 0 && self.u_start.iter().chain(&self.u_end).flatten().any(|x| x.is_nan()) {
            return f64::INFINITY;
        }
        v
    }

    /// Residuals against LIP dynamics + CoP bounds + terminal constraint.
    /// The dynamics hold by construction (exact integration of (4.4)); the
    /// terminal error measures how well `χ^u(T) = χᶠ` (4.5) holds.
    pub fn residuals(&self, omega: f64, bc: &BoundaryConditions, polygon: &SupportPolygon) -> PlanResiduals {
        let end = self.state_at(omega, bc.initial, self.duration());
        let e = [
            end.x.pos - bc.terminal.x.pos,
            end.x.vel - bc.terminal.x.vel,
            end.y.pos - bc.terminal.y.pos,
            end.y.vel - bc.terminal.y.vel,
        ];
        PlanResiduals {
            terminal_error: e.iter().fold(0.0f64, |m, v| m.max(v.abs())),
            cop_violation: self.cop_violation(polygon),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lip::AxisState;

    #[test]
    fn advance_keeps_the_tail_trajectory() {
        let plan = Plan::from_pieces(
            &[0.0, 0.3, 0.5, 1.2],
            [&[0.01, 0.02, -0.03], &[0.0, 0.01, 0.0]],
            [&[0.02, -0.01, 0.04], &[0.02, -0.02, 0.01]],
        )
        .unwrap();
        let s0 = LipState::new(AxisState::new(-0.1, 0.3), AxisState::new(0.08, -0.2));
        let w = 3.4;
        for dt in [0.001, 0.3, 0.31, 0.9] {
            let mut tail = plan;
            tail.advance(dt);
            assert!((tail.duration() - (1.2 - dt)).abs() < 1e-12);
            let mid = plan.state_at(w, s0, dt);
            let a = plan.state_at(w, s0, 1.2);
            let b = tail.state_at(w, mid, tail.duration());
            assert!((a.x.pos - b.x.pos).abs() < 1e-12 && (a.y.vel - b.y.vel).abs() < 1e-12);
            let (ca, cb) = (plan.cop_at(dt + 0.05), tail.cop_at(0.05));
            assert!((ca[0] - cb[0]).abs() < 1e-12 && (ca[1] - cb[1]).abs() < 1e-12);
        }
        let mut gone = plan;
        gone.advance(2.0);
        assert_eq!(gone.duration(), 0.0);
    }
}
