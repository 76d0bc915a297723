//! The problem trait implemented by NLPs handed to Ipopt.

use std::fmt;

/// An evaluation failure reported by a problem callback (Ipopt is told `false`, which makes it cut the
/// step back in a line search, or stop with `InvalidNumberDetected` at the initial point).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EvalError {
    /// What went wrong, for diagnostics ([`super::SolveInfo::last_eval_error`]).
    pub message: String,
}

impl EvalError {
    /// Creates an evaluation error with a message.
    pub fn new(message: impl Into<String>) -> Self {
        Self { message: message.into() }
    }
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for EvalError {}

/// Result of one problem evaluation.
pub type EvalResult<T = ()> = Result<T, EvalError>;

/// Sparse matrix structure in coordinate (triplet) form, 0-based: entry `k` is at `(rows[k], cols[k])`.
///
/// Duplicate entries are allowed; Ipopt adds their values.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SparsityPattern {
    /// Row index of each nonzero.
    pub rows: Vec<usize>,
    /// Column index of each nonzero.
    pub cols: Vec<usize>,
}

impl SparsityPattern {
    /// Builds a pattern from parallel row and column index vectors.
    pub fn new(rows: Vec<usize>, cols: Vec<usize>) -> Self {
        Self { rows, cols }
    }

    /// Builds a pattern from `(row, col)` pairs.
    pub fn from_entries(entries: impl IntoIterator<Item = (usize, usize)>) -> Self {
        let (rows, cols) = entries.into_iter().unzip();
        Self { rows, cols }
    }

    /// A dense row-major `nrows × ncols` pattern.
    pub fn dense(nrows: usize, ncols: usize) -> Self {
        Self::from_entries((0..nrows).flat_map(|i| (0..ncols).map(move |j| (i, j))))
    }

    /// The dense lower triangle (row ≥ col) of an `n × n` symmetric matrix, row-major.
    pub fn dense_lower(n: usize) -> Self {
        Self::from_entries((0..n).flat_map(|i| (0..=i).map(move |j| (i, j))))
    }

    /// Number of (structural) nonzeros.
    pub fn nnz(&self) -> usize {
        self.rows.len()
    }
}

/// A smooth nonlinear program for Ipopt:
///
/// ```text
/// min f(x)  s.t.  g_l ≤ g(x) ≤ g_u,  x_l ≤ x ≤ x_u,   x ∈ ℝⁿ, g(x) ∈ ℝᵐ
/// ```
///
/// Infinite bounds are given as `f64::INFINITY` / `f64::NEG_INFINITY`; equality constraints have
/// `g_l[i] == g_u[i]`. Evaluation methods get slices of exactly `n()` / `m()` / `nnz` entries.
/// Non-finite values written by a callback are reported to Ipopt as an evaluation failure.
pub trait NlpProblem {
    /// Number of variables `n`.
    fn n(&self) -> usize;

    /// Number of constraints `m`.
    fn m(&self) -> usize;

    /// Fills the variable bounds (length `n`) and the constraint bounds (length `m`).
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]);

    /// Fills the starting point (length `n`).
    fn initial_point(&self, x: &mut [f64]);

    /// Fills starting multipliers (constraints, lower and upper variable bounds; the sign convention
    /// of [`super::Solution`]) and returns `true`, or returns `false` (the default) when the problem
    /// has none. Ipopt reads them only with `warm_start_init_point = "yes"`.
    fn initial_multipliers(&self, _lambda: &mut [f64], _z_l: &mut [f64], _z_u: &mut [f64]) -> bool {
        false
    }

    /// Called once with each new iterate before the evaluations at it (Ipopt's `new_x`), e.g. to compute
    /// quantities shared by several callbacks. The default does nothing.
    fn new_point(&mut self, _x: &[f64]) -> EvalResult {
        Ok(())
    }

    /// Objective value `f(x)`.
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64>;

    /// Objective gradient `∇f(x)` (length `n`).
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) -> EvalResult;

    /// Constraint values `g(x)` (length `m`).
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult;

    /// Structure of the constraint Jacobian `∂g/∂x` (rows in `0..m`, cols in `0..n`); queried once per solve.
    fn jacobian_structure(&self) -> SparsityPattern;

    /// Jacobian values, in the order of [`NlpProblem::jacobian_structure`].
    fn jacobian_values(&mut self, x: &[f64], vals: &mut [f64]) -> EvalResult;

    /// Structure of the Hessian of the Lagrangian, **lower triangle only** (row ≥ col), queried once per
    /// solve; `None` (the default) means no exact Hessian: Ipopt then uses its limited-memory
    /// quasi-Newton approximation.
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        None
    }

    /// Values of `σ ∇²f(x) + Σᵢ λᵢ ∇²gᵢ(x)` (with `σ = obj_factor`) in the order of
    /// [`NlpProblem::hessian_structure`]. Only called when that returns `Some`.
    fn hessian_values(&mut self, _x: &[f64], _obj_factor: f64, _lambda: &[f64], _vals: &mut [f64]) -> EvalResult {
        Err(EvalError::new("hessian_values is not implemented by this problem"))
    }
}
