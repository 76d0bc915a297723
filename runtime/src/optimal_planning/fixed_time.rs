//! Problem 4.1 (thesis §4.1.1): for fixed `T`, find the minimum-effort CoP
//! input `u^opt = argmin_{u ∈ Ω(χ⁰, χᶠ, T)} ∫₀ᵀ u² dt`, with Ω of (4.6).
//!
//! Transcription (§4.2.2). The horizon is split by `P` interior nodes into
//! `P + 1` pieces of durations `T·f_k` (fixed fractions `f_k`, see
//! [`Discretization`]). On each piece the input of each axis is affine
//! between two free endpoint values (first-order hold), so an axis has
//! `2P + 2` variables and the two axes `4P + 4`, as in the thesis. Then, per
//! axis (the problem decouples, (4.15)–(4.18)):
//!
//! * the dynamics (4.4) and the terminal constraint (4.5) are exact: two
//!   affine equalities ([`crate::lip::foh_terminal_weights`]),
//! * the CoP bound (4.14)/(4.17) is exact: an affine function stays in a box
//!   iff its endpoints do, so `2P + 2` box constraints,
//! * the cost `∫ u²` is exact: `Σ_k T f_k (a² + ab + b²)/3` per piece.
//!
//! The QP is solved by the dense Goldfarb–Idnani method ([`crate::qp`]).
//! Its Hessian, divided by `T`, does not depend on `T`: it is factorized
//! once at set-up.
//!
//! Feasibility (`Ω ≠ ∅` for the discretized problem) has an exact
//! closed form that costs far less than a QP: the equality right-hand side
//! must lie in the zonotope `E·[u_m, u_M]^{2P+2}` (a convex polygon in ℝ²,
//! tested against the normal of each generator). [`FixedTimeSolver::is_feasible`]
//! uses it; the bisection of Problem 4.2 relies on it (the QP verdict is
//! the same, see the tests).

#![allow(clippy::needless_range_loop)] // dense index arithmetic reads best as loops

use super::{BoundaryConditions, Interval, MAX_PIECES, Plan, PlanningError, SupportPolygon};
use crate::lip::foh_terminal_weights;
use crate::qp::{GoldfarbIdnani, QpDims, QpSettings, QpStatus};

/// Relative durations `f_k` of the `P + 1` input pieces (they sum to 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Discretization {
    pieces: usize,
    fractions: [f64; MAX_PIECES],
}

impl Discretization {
    /// `P` interior nodes with pieces growing linearly in length
    /// (`f_k ∝ k + 1`): denser near the current time, where the plan is
    /// applied, sparser near the end (the thesis' "non-uniform nodes").
    pub fn graded(interior_nodes: usize) -> Result<Self, PlanningError> {
        Self::from_weights_fn(interior_nodes, |k| (k + 1) as f64)
    }

    /// `P` interior nodes, uniform pieces.
    pub fn uniform(interior_nodes: usize) -> Result<Self, PlanningError> {
        Self::from_weights_fn(interior_nodes, |_| 1.0)
    }

    /// Pieces with relative lengths `weights` (positive, finite, at most
    /// [`MAX_PIECES`]).
    pub fn from_weights(weights: &[f64]) -> Result<Self, PlanningError> {
        if weights.is_empty() || weights.len() > MAX_PIECES {
            return Err(PlanningError::InvalidInput("number of pieces must be in 1..=MAX_PIECES"));
        }
        if weights.iter().any(|w| !(w.is_finite() && *w > 0.0)) {
            return Err(PlanningError::InvalidInput("piece weights must be finite and positive"));
        }
        let total: f64 = weights.iter().sum();
        let mut fractions = [0.0; MAX_PIECES];
        for (f, w) in fractions.iter_mut().zip(weights) {
            *f = w / total;
        }
        Ok(Self { pieces: weights.len(), fractions })
    }

    fn from_weights_fn(interior_nodes: usize, f: impl Fn(usize) -> f64) -> Result<Self, PlanningError> {
        if interior_nodes + 1 > MAX_PIECES {
            return Err(PlanningError::InvalidInput("too many interior nodes (P must be < MAX_PIECES)"));
        }
        let w: [f64; MAX_PIECES] = std::array::from_fn(f);
        Self::from_weights(&w[..interior_nodes + 1])
    }

    /// Number of pieces `P + 1`.
    pub fn pieces(&self) -> usize {
        self.pieces
    }

    /// Number of QP variables per axis, `2P + 2`.
    pub fn variables_per_axis(&self) -> usize {
        2 * self.pieces
    }

    /// Relative piece durations.
    pub fn fractions(&self) -> &[f64] {
        &self.fractions[..self.pieces]
    }
}

/// Outcome of [`FixedTimeSolver::solve`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FixedTimeOutcome {
    /// `u^opt` found for both axes.
    Solved,
    /// `Ω(χ⁰, χᶠ, T) = ∅` for the discretized problem (axis 0 = x, 1 = y).
    Infeasible {
        /// First axis found infeasible.
        axis: usize,
    },
    /// The QP solver stopped without a verdict (iteration bound, degenerate
    /// data). Treated as "no plan" by the callers.
    Failed {
        /// Axis concerned.
        axis: usize,
        /// Solver status.
        status: QpStatus,
    },
    /// `T` or the boundary conditions are not finite / positive.
    InvalidInput,
}

/// Problem 4.1 solver: QP workspace and per-`T` assembly, allocated once.
#[derive(Clone, Debug)]
pub struct FixedTimeSolver {
    omega: f64,
    polygon: SupportPolygon,
    disc: Discretization,
    margin: f64,
    qp: GoldfarbIdnani,
    linear: Vec<f64>,
    eq_matrix: Vec<f64>,
    ineq_matrix: Vec<f64>,
    ineq_rhs: [Vec<f64>; 2],
    /// Breaks of the current assembly.
    breaks: [f64; MAX_PIECES + 1],
    assembled_for: f64,
    /// Equality weights, `[row][column]` with columns `(piece, start/end)`.
    weights: [[f64; 2 * MAX_PIECES]; 2],
    exp_neg_horizon: f64,
    /// Active-set changes of the axis QPs of the last [`FixedTimeSolver::solve`].
    last_iterations: usize,
    /// Per variable and axis, a known offset `r` of the CoP: the bound (4.14) is on `u + r`
    /// ([`FixedTimeSolver::set_cop_offsets`]); zero by default.
    offsets: [[f64; 2 * MAX_PIECES]; 2],
}

impl FixedTimeSolver {
    /// Sets up the QP for the given LIP, polygon and discretization.
    /// `feasibility_margin` (m, ≥ 0) shrinks the box in the closed-form
    /// feasibility test so that a "feasible" verdict leaves the QP some room.
    pub fn new(
        omega: f64,
        polygon: SupportPolygon,
        disc: Discretization,
        feasibility_margin: f64,
        qp_settings: QpSettings,
    ) -> Result<Self, PlanningError> {
        if !(omega.is_finite() && omega > 0.0) {
            return Err(PlanningError::InvalidInput("omega must be finite and positive"));
        }
        Interval::new(polygon.x.lo, polygon.x.hi)?;
        Interval::new(polygon.y.lo, polygon.y.hi)?;
        if !(feasibility_margin.is_finite() && feasibility_margin >= 0.0) {
            return Err(PlanningError::InvalidInput("feasibility margin must be finite and >= 0"));
        }
        let n = disc.variables_per_axis();
        let dims = QpDims { n, n_eq: 2, n_ineq: 2 * n };
        let mut qp = GoldfarbIdnani::new(dims, qp_settings);
        // Hessian of ∫u²/T: per piece f_k [[1/3, 1/6], [1/6, 1/3]].
        let mut hessian = vec![0.0; n * n];
        for (k, f) in disc.fractions().iter().enumerate() {
            let (i, j) = (2 * k, 2 * k + 1);
            hessian[i * n + i] = f / 3.0;
            hessian[j * n + j] = f / 3.0;
            hessian[i * n + j] = f / 6.0;
            hessian[j * n + i] = f / 6.0;
        }
        let st = qp.factorize(&hessian);
        if st != QpStatus::Solved {
            return Err(PlanningError::InvalidInput("input-cost Hessian is not positive definite"));
        }
        // Box rows: u_i ≤ u_M and −u_i ≤ −u_m.
        let mut ineq_matrix = vec![0.0; 2 * n * n];
        for i in 0..n {
            ineq_matrix[(2 * i) * n + i] = 1.0;
            ineq_matrix[(2 * i + 1) * n + i] = -1.0;
        }
        let ineq_rhs = [0, 1].map(|a| {
            let b = polygon.axis(a);
            (0..2 * n).map(|r| if r % 2 == 0 { b.hi } else { -b.lo }).collect()
        });
        Ok(Self {
            omega,
            polygon,
            disc,
            margin: feasibility_margin,
            qp,
            linear: vec![0.0; n],
            eq_matrix: vec![0.0; 2 * n],
            ineq_matrix,
            ineq_rhs,
            breaks: [0.0; MAX_PIECES + 1],
            assembled_for: f64::NAN,
            weights: [[0.0; 2 * MAX_PIECES]; 2],
            exp_neg_horizon: 0.0,
            last_iterations: 0,
            offsets: [[0.0; 2 * MAX_PIECES]; 2],
        })
    }

    /// Known offsets `r` of the CoP at the input's variables of `axis` (piece starts and ends, in
    /// order; missing ones zero): the polygon bound (4.14) becomes `u + r ∈ [u_m, u_M]`, the LIP
    /// dynamics (4.4) stay on `u`. With `r` the difference between the full-body CoP and the LIP
    /// CoP of the nominal motion, the plan's full-body CoP `u + r` stays in the polygon.
    /// Allocates nothing.
    pub fn set_cop_offsets(&mut self, axis: usize, offsets: &[f64]) {
        let n = self.disc.variables_per_axis();
        let b = self.polygon.axis(axis);
        for i in 0..n {
            let r = offsets.get(i).copied().filter(|x| x.is_finite()).unwrap_or(0.0);
            self.offsets[axis][i] = r;
            self.ineq_rhs[axis][2 * i] = b.hi - r;
            self.ineq_rhs[axis][2 * i + 1] = -(b.lo - r);
        }
    }

    /// The offsets of [`FixedTimeSolver::set_cop_offsets`] for `axis`.
    pub fn cop_offsets(&self, axis: usize) -> &[f64] {
        &self.offsets[axis][..self.disc.variables_per_axis()]
    }

    /// LIP natural frequency.
    pub fn omega(&self) -> f64 {
        self.omega
    }

    /// Support polygon.
    pub fn polygon(&self) -> &SupportPolygon {
        &self.polygon
    }

    /// Discretization.
    pub fn discretization(&self) -> &Discretization {
        &self.disc
    }

    /// The QP solver (for its info after a solve).
    pub fn qp(&self) -> &GoldfarbIdnani {
        &self.qp
    }

    /// Goldfarb–Idnani active-set changes summed over the axis QPs of the
    /// last [`FixedTimeSolver::solve`] (each axis QP is capped at
    /// `QpSettings::max_iter`, so a solve does at most `2 · max_iter`).
    pub fn last_solve_iterations(&self) -> usize {
        self.last_iterations
    }

    /// Builds the equality weights for horizon `T` (memoized on `T`).
    fn assemble(&mut self, horizon: f64) {
        if horizon == self.assembled_for {
            return;
        }
        let pieces = self.disc.pieces;
        let mut t = 0.0;
        self.breaks[0] = 0.0;
        for k in 0..pieces {
            t += horizon * self.disc.fractions[k];
            self.breaks[k + 1] = t;
        }
        self.breaks[pieces] = horizon;
        for k in 0..pieces {
            let w = foh_terminal_weights(self.omega, self.breaks[k], self.breaks[k + 1], horizon);
            for row in 0..2 {
                self.weights[row][2 * k] = w[row][0];
                self.weights[row][2 * k + 1] = w[row][1];
            }
        }
        self.exp_neg_horizon = (-self.omega * horizon).exp();
        self.assembled_for = horizon;
    }

    /// Right-hand side of the two terminal equalities of axis `a` (see
    /// [`crate::lip::foh_terminal_weights`]).
    fn rhs(&self, bc: &BoundaryConditions, a: usize) -> [f64; 2] {
        let x0 = bc.initial.axis(a).to_diagonal(self.omega);
        let xf = bc.terminal.axis(a).to_diagonal(self.omega);
        let e = self.exp_neg_horizon;
        [x0[0] - e * xf[0], e * x0[1] - xf[1]]
    }

    fn valid(bc: &BoundaryConditions, horizon: f64) -> bool {
        horizon.is_finite() && horizon > 0.0 && bc.initial.is_finite() && bc.terminal.is_finite()
    }

    /// Exact feasibility of axis `a` of the discretized Problem 4.1 (box
    /// shrunk by the margin): is `b ∈ E·[u_m + δ, u_M − δ]^n`?
    fn axis_feasible_assembled(&self, bc: &BoundaryConditions, a: usize) -> bool {
        let n = self.disc.variables_per_axis();
        let b = self.rhs(bc, a);
        let bounds = self.polygon.axis(a);
        let half = 0.5 * bounds.width() - self.margin;
        if half.is_nan() || half <= 0.0 {
            return false;
        }
        let mid = bounds.center();
        let (w0, w1) = (&self.weights[0][..n], &self.weights[1][..n]);
        let r = &self.offsets[a][..n];
        let c0: f64 = w0.iter().zip(r).map(|(w, r)| w * (mid - r)).sum();
        let c1: f64 = w1.iter().zip(r).map(|(w, r)| w * (mid - r)).sum();
        let (r0, r1) = (b[0] - c0, b[1] - c1);
        // Directions: the normal of every generator, plus the two axes.
        let check = |d0: f64, d1: f64| -> bool {
            let mut support = 0.0;
            for k in 0..n {
                support += (d0 * w0[k] + d1 * w1[k]).abs();
            }
            (d0 * r0 + d1 * r1).abs() <= half * support
        };
        if !check(1.0, 0.0) || !check(0.0, 1.0) {
            return false;
        }
        for k in 0..n {
            if !check(-w1[k], w0[k]) {
                return false;
            }
        }
        true
    }

    /// Is the discretized Problem 4.1 feasible for duration `T`? Both axes
    /// must be, (4.18). Allocation-free, `O(P²)`. Returns false on
    /// non-finite input.
    pub fn is_feasible(&mut self, bc: &BoundaryConditions, horizon: f64) -> bool {
        if !Self::valid(bc, horizon) {
            return false;
        }
        self.assemble(horizon);
        self.axis_feasible_assembled(bc, 0) && self.axis_feasible_assembled(bc, 1)
    }

    /// Per-axis feasibility (for the feasible-set tools).
    pub fn is_axis_feasible(&mut self, bc: &BoundaryConditions, horizon: f64, axis: usize) -> bool {
        if !Self::valid(bc, horizon) {
            return false;
        }
        self.assemble(horizon);
        self.axis_feasible_assembled(bc, axis)
    }

    /// Solves the QP of one axis; the solution is in `self.qp.solution()`.
    pub fn solve_axis(&mut self, bc: &BoundaryConditions, horizon: f64, axis: usize) -> QpStatus {
        if !Self::valid(bc, horizon) {
            return QpStatus::InvalidInput;
        }
        self.assemble(horizon);
        let n = self.disc.variables_per_axis();
        self.eq_matrix[..n].copy_from_slice(&self.weights[0][..n]);
        self.eq_matrix[n..].copy_from_slice(&self.weights[1][..n]);
        let b = self.rhs(bc, axis);
        self.qp.solve(&self.linear, &self.eq_matrix, &b, &self.ineq_matrix, &self.ineq_rhs[axis])
    }

    /// Solves Problem 4.1 for duration `T` into `plan` (untouched unless
    /// [`FixedTimeOutcome::Solved`]). Allocation-free. The returned CoP is
    /// clamped into the polygon (the QP meets the bounds to its tolerance),
    /// so the plan meets (4.14) exactly (`u + r` with offsets).
    pub fn solve(&mut self, bc: &BoundaryConditions, horizon: f64, plan: &mut Plan) -> FixedTimeOutcome {
        self.last_iterations = 0;
        if !Self::valid(bc, horizon) {
            return FixedTimeOutcome::InvalidInput;
        }
        let pieces = self.disc.pieces;
        let mut values = [[0.0; 2 * MAX_PIECES]; 2];
        for a in 0..2 {
            let status = self.solve_axis(bc, horizon, a);
            self.last_iterations += self.qp.info().iterations;
            match status {
                QpStatus::Solved => {}
                QpStatus::Infeasible => return FixedTimeOutcome::Infeasible { axis: a },
                status => return FixedTimeOutcome::Failed { axis: a, status },
            }
            let bounds = self.polygon.axis(a);
            for ((v, s), r) in values[a].iter_mut().zip(self.qp.solution()).zip(&self.offsets[a]) {
                *v = s.clamp(bounds.lo - r, bounds.hi - r);
            }
        }
        plan.set_breaks(&self.breaks[..=pieces]);
        for a in 0..2 {
            for k in 0..pieces {
                plan.set_piece(a, k, values[a][2 * k], values[a][2 * k + 1]);
            }
        }
        FixedTimeOutcome::Solved
    }
}
