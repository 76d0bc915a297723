//! Hierarchical least squares with inequalities for the Stack of Tasks,
//! thesis §2.3.3.
//!
//! A stack of levels over the decision vector `x ∈ ℝⁿ` (the accelerations
//! `q̈` of the robot). Level `k` has equality tasks `A_k x = b_k` and
//! inequality tasks `l_k ≤ C_k x ≤ u_k`, both in the least-squares sense:
//!
//! ```text
//! w^k(x) = ‖A_k x − b_k‖² + ‖v_k(x)‖²,   v_k(x) = C_k x − Π_[l_k, u_k](C_k x)
//! ```
//!
//! (thesis (2.30), the objectives (2.26) being rows of `A_k`), and hard
//! constraints valid at every level, `lo ≤ x ≤ hi` and `g_lo ≤ G x ≤ g_hi`
//! (the `A q̈ ≤ B` of (2.29)/(2.31)). Priorities are strict, thesis (2.31):
//! level `k` minimizes `w^k` over the points where every higher level keeps
//! its optimal value `w^{j*}`. See [`HierarchicalSolver`] for the algorithm
//! and `docs/stack-of-tasks.md` for its guarantees.
//!
//! The layout follows [`crate::qp`] (clarabel.rs-like problem, settings with
//! defaults, status enum and info struct; OpEn-like workspace allocated once
//! by [`HierarchicalSolver::new`], allocation-free
//! [`HierarchicalSolver::solve`]).

mod hierarchical;

pub use hierarchical::HierarchicalSolver;

use crate::qp::{QpSettings, QpStatus};

/// Maximum sizes a [`HierarchicalSolver`] is built for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SotDims {
    /// Number of decision variables `n`.
    pub n: usize,
    /// Maximum number of levels.
    pub max_levels: usize,
    /// Maximum number of equality-task rows in one level.
    pub max_eq_rows: usize,
    /// Maximum number of inequality-task rows in one level.
    pub max_ineq_rows: usize,
    /// Maximum number of general hard rows `g_lo ≤ G x ≤ g_hi`.
    pub max_hard_rows: usize,
}

/// One level of the stack (row-major slices, borrowed from the caller).
///
/// Row counts are `eq_rhs.len()` and `ineq_lower.len()`; either may be zero.
#[derive(Clone, Copy, Debug, Default)]
pub struct Level<'a> {
    /// `A_k`, `p_k × n`.
    pub eq_matrix: &'a [f64],
    /// `b_k`, length `p_k`.
    pub eq_rhs: &'a [f64],
    /// `C_k`, `m_k × n`.
    pub ineq_matrix: &'a [f64],
    /// `l_k`, length `m_k`; `-∞` for none.
    pub ineq_lower: &'a [f64],
    /// `u_k`, length `m_k`; `+∞` for none; `l_k ≤ u_k` row-wise.
    pub ineq_upper: &'a [f64],
}

impl<'a> Level<'a> {
    /// A level of equality tasks only.
    pub fn equalities(eq_matrix: &'a [f64], eq_rhs: &'a [f64]) -> Self {
        Self { eq_matrix, eq_rhs, ..Self::default() }
    }

    /// Number of equality-task rows.
    pub fn eq_rows(&self) -> usize {
        self.eq_rhs.len()
    }

    /// Number of inequality-task rows.
    pub fn ineq_rows(&self) -> usize {
        self.ineq_lower.len()
    }
}

/// Hard constraints, imposed at every level (joint position, velocity and
/// acceleration limits expressed on `q̈`, thesis (2.29)).
#[derive(Clone, Copy, Debug, Default)]
pub struct HardConstraints<'a> {
    /// `lo`, length `n` or empty (no bounds); `-∞` entries for none.
    pub lower: &'a [f64],
    /// `hi`, length `n` or empty; `+∞` entries for none.
    pub upper: &'a [f64],
    /// `G`, `m_g × n`.
    pub matrix: &'a [f64],
    /// `g_lo`, length `m_g`.
    pub row_lower: &'a [f64],
    /// `g_hi`, length `m_g`.
    pub row_upper: &'a [f64],
}

/// A hierarchical least-squares problem, thesis (2.31).
#[derive(Clone, Copy, Debug)]
pub struct StackProblem<'a> {
    /// Number of variables (must equal [`SotDims::n`]).
    pub n: usize,
    /// Hard constraints.
    pub hard: HardConstraints<'a>,
    /// Levels in decreasing priority (level 0 first).
    pub levels: &'a [Level<'a>],
}

/// Solver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SotSettings {
    /// Initial weight `ρ` of the proximal term `½ ρ ‖x − x_t‖²` that makes
    /// each level's QP strictly convex, relative to the level's largest
    /// squared row norm (`ρ = proximal_weight · max(1, max‖row‖²)`). The
    /// proximal iterations converge to the exact level optimum, with a
    /// contraction `ρ / (σ² + ρ)` along a direction of curvature `σ²`.
    pub proximal_weight: f64,
    /// `ρ` is multiplied by this after each proximal iteration …
    pub proximal_decrease: f64,
    /// … down to this (relative, as `proximal_weight`).
    pub min_proximal_weight: f64,
    /// Maximum number of proximal iterations per level.
    pub max_proximal_iterations: usize,
    /// A level is converged when the bound `ρ ‖Δx‖ (1 + ‖x‖)` on the
    /// objective gap `w^k(x) − w^{k*}` (the proximal step is a subgradient)
    /// is below `proximal_tol (1 + w^k + (‖g₀‖ + w^k(x̄)) (1 + ‖x‖))`, `g₀`
    /// the level's gradient at the point `x̄` it starts from: relative to the
    /// level's own scale, and above the rounding floor `ε ‖g₀‖` of the step.
    pub proximal_tol: f64,
    /// The constraints a level inherits (hard constraints and the higher
    /// levels' inequality rows) never exclude the current point, which
    /// satisfies them. When rounding at a degenerate vertex still makes the
    /// QP look infeasible, it is retried with those constraints widened by
    /// this absolute amount (counted in [`SotInfo::margin_retries`]); the
    /// constraints then hold within it.
    pub constraint_margin: f64,
    /// A task row whose component orthogonal to the rows already fixed is
    /// below `rank_tol` times its norm is treated as linearly dependent on
    /// them (rank-deficient or redundant tasks).
    pub rank_tol: f64,
    /// After the last level, pick the minimum-norm `x` among the optimal
    /// points of the whole hierarchy (unique result).
    pub minimum_norm: bool,
    /// Try the pseudo-inverse recursion of thesis (2.35)–(2.37) first: a stack of equality
    /// tasks solved level by level in the null space of the levels above, without any QP. When
    /// its point meets every hard constraint it is the solution of the constrained stack too
    /// (each level's optimal value cannot be lower with constraints, and it is reached), so it is
    /// returned; otherwise, or with inequality tasks, the cascade of QPs solves the stack.
    /// `false` always runs the QPs (their result agrees to `proximal_tol`).
    pub pseudo_inverse_first: bool,
    /// Settings of the Goldfarb–Idnani QP solved per proximal iteration
    /// (`max_iter` bounds its active-set changes).
    pub qp: QpSettings,
}

impl Default for SotSettings {
    fn default() -> Self {
        Self {
            proximal_weight: 1e-6,
            proximal_decrease: 1e-2,
            min_proximal_weight: 1e-10,
            max_proximal_iterations: 20,
            proximal_tol: 1e-12,
            constraint_margin: 1e-9,
            rank_tol: 1e-9,
            minimum_norm: true,
            pseudo_inverse_first: true,
            qp: QpSettings { max_iter: 500, feasibility_tol: 1e-10, degeneracy_tol: 1e-10 },
        }
    }
}

/// Outcome of a solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SotStatus {
    /// Every level solved to its optimum (within `proximal_tol`).
    Solved,
    /// Every level solved, but at least one stopped at
    /// `max_proximal_iterations` before meeting `proximal_tol`; the higher
    /// levels are still exactly preserved by the lower ones.
    ProximalLimit,
    /// A level's QP hit its iteration bound; the returned `x` is the
    /// solution of the levels above it ([`SotInfo::levels_solved`]).
    MaxIterations,
    /// The hard constraints have no common point.
    Infeasible,
    /// A level's QP failed for numerical reasons; the returned `x` is the
    /// solution of the levels above it.
    NumericalError,
    /// Wrong sizes, NaN, infinite matrix entries, `l > u` in a task row.
    InvalidInput,
    /// No solve yet.
    NotSolved,
}

/// Statistics of the last solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SotInfo {
    /// Status of the last solve.
    pub status: SotStatus,
    /// Levels whose optimum was found and imposed on the lower ones.
    pub levels_solved: usize,
    /// The stack was solved by the pseudo-inverse recursion (2.35)–(2.37), whose point met
    /// every hard constraint: no QP was solved ([`SotSettings::pseudo_inverse_first`]).
    pub pseudo_inverse: bool,
    /// QPs solved (one per proximal iteration, plus the minimum-norm stage).
    pub qp_solves: usize,
    /// Active-set changes summed over all QPs.
    pub qp_iterations: usize,
    /// Largest active-set change count of one QP.
    pub max_qp_iterations: usize,
    /// Proximal iterations summed over levels.
    pub proximal_iterations: usize,
    /// Status of the last QP that did not return `Solved` (`Solved` if none).
    pub last_qp_failure: QpStatus,
    /// QPs retried with [`SotSettings::constraint_margin`] after a spurious
    /// infeasibility at a degenerate vertex.
    pub margin_retries: usize,
    /// Rank of all the equality-task rows fixed by the solved levels.
    pub fixed_rank: usize,
    /// Largest increase `w^k(x) − w^{k*}` over levels between the level's
    /// own optimum and the final `x` (zero up to rounding: no lower level
    /// degrades a higher one).
    pub max_degradation: f64,
}

impl Default for SotInfo {
    fn default() -> Self {
        Self {
            status: SotStatus::NotSolved,
            levels_solved: 0,
            pseudo_inverse: false,
            qp_solves: 0,
            qp_iterations: 0,
            max_qp_iterations: 0,
            proximal_iterations: 0,
            last_qp_failure: QpStatus::Solved,
            margin_retries: 0,
            fixed_rank: 0,
            max_degradation: f64::NAN,
        }
    }
}
