//! The cascade of QPs solving the Hierarchical IK (2.31), in the spirit of
//! Escande, Mansard and Wieber (IJRR 2014, "Hierarchical quadratic
//! programming"): each level is minimized in the level set of the levels
//! above it, thesis (2.32)–(2.37) generalized to inequalities.
//!
//! Per level `k`:
//!
//! 1. **Equality tasks of the higher levels are eliminated.** The rows of
//!    every solved `A_j` (`j < k`) span a subspace whose orthonormal basis
//!    `Q` and orthonormal null-space complement `N` are kept in one `n × n`
//!    orthogonal matrix, updated by one Householder reflection per new
//!    independent row (dependent rows, from rank-deficient or redundant
//!    tasks, are detected with [`SotSettings::rank_tol`] and skipped). The
//!    points keeping `A_j x = A_j x_j*` are `x = x̄ + N y`, `x̄` the current
//!    solution: the projector `P⁰` of (2.35) without pseudo-inverses.
//! 2. **Inequality tasks of the higher levels keep their optimal slack.**
//!    Row `i` of `C_j` becomes the hard constraint
//!    `min(l_i, c_i x̄) ≤ c_i x ≤ max(u_i, c_i x̄)`: satisfied rows stay
//!    satisfied and violated rows cannot be violated more. Since `x̄`
//!    minimizes `w^j`, no point of this set can be violated less either, and
//!    the optimal residual of a level is unique (strictly convex in it), so
//!    the set is exactly the level set `w^j = w^{j*}` of (2.31).
//! 3. **The level's QP.** In `z = (y, v)`, `v` the slack of the level's own
//!    inequality rows (`l ≤ C x − v ≤ u`),
//!    `min ½‖A_k (x̄ + N y) − b_k‖² + ½‖v‖²` subject to the hard constraints
//!    and the constraints of steps 1–2, solved by [`GoldfarbIdnani`]. Its
//!    Hessian is only positive semidefinite (rank-deficient tasks), so it is
//!    solved by proximal iterations `+ ½ ρ ‖y − y_t‖²` from `y_0 = 0`, which
//!    converge to an exact minimizer (the proximal step bounds the objective
//!    gap; [`SotSettings::proximal_tol`]).
//!
//! After the last level, an optional minimum-norm stage picks the smallest
//! `x` in the optimal set of the whole stack (a strictly convex QP, solved
//! exactly), so that the result is unique.
//!
//! **First, without QPs.** A stack of equality tasks is first solved by the
//! pseudo-inverse recursion of thesis (2.35)–(2.37), each level's
//! minimum-norm least-squares step in the null space of the levels above
//! (the same Householder basis, one small QR per level). When that point
//! meets every hard constraint it is the constrained stack's solution: no
//! level can do better with constraints than without, and it does as well.
//! The cascade of QPs runs only when a bound would be crossed (or with
//! inequality tasks): on the flat-foot `op` walk the QPs are solved a tenth
//! as often as before
//! ([`SotSettings::pseudo_inverse_first`], [`SotInfo::pseudo_inverse`]).
//!
//! Everything is preallocated by [`HierarchicalSolver::new`] for the largest
//! QP (`n + max_ineq_rows` variables); each level's QP is posed in only the
//! `d = n − rank` coordinates its null space has left plus its own slacks,
//! so the levels below a large equality task cost `O(d²)`, not `O(n²)`.

#![allow(clippy::needless_range_loop)] // dense index arithmetic reads best as loops

use super::{Level, SotDims, SotInfo, SotSettings, SotStatus, StackProblem};
use crate::qp::{GoldfarbIdnani, QpDims, QpStatus};

/// The hierarchical solver and its workspace.
#[derive(Clone, Debug)]
pub struct HierarchicalSolver {
    dims: SotDims,
    settings: SotSettings,
    /// Variables of the QP being built: `d = n − rank` reduced coordinates,
    /// then the current level's slacks (row stride of `hess` and `ain`).
    nq: usize,
    gi: GoldfarbIdnani,
    /// Orthogonal `n × n`; vector `c` is `basis[c n .. (c + 1) n]`. The first
    /// `rank` vectors span the fixed equality rows, the others are `N`.
    basis: Vec<f64>,
    rank: usize,
    x: Vec<f64>,
    /// Reduced coordinates (proximal centre, then solution).
    y: Vec<f64>,
    hess: Vec<f64>,
    lin: Vec<f64>,
    ain: Vec<f64>,
    bin: Vec<f64>,
    /// `A_k N`, `max_eq_rows × n` (row stride `n`).
    m_proj: Vec<f64>,
    /// `A_k x̄ − b_k`.
    e_res: Vec<f64>,
    /// `(A_k N)ᵀ e`.
    mte: Vec<f64>,
    /// Relaxed bounds of the inequality-task rows of solved levels.
    rel_lo: Vec<f64>,
    rel_hi: Vec<f64>,
    /// Projected row `g N` and Householder vector.
    gproj: Vec<f64>,
    hv: Vec<f64>,
    /// Rows of `ain`/`bin` written by the last `build_constraints`.
    rows: usize,
    /// `Nᵀ`-products of a Householder reflection (`fix_row`).
    hu: Vec<f64>,
    /// The basis and its rank after each level of the last pseudo-inverse recursion: the cascade
    /// that may follow fixes the same rows in the same order, so it takes them from here.
    level_basis: Vec<f64>,
    level_rank: Vec<usize>,
    /// Levels recorded in `level_basis` (all of them unless the recursion stopped early).
    recorded_levels: usize,
    optimum: Vec<f64>,
    residual: Vec<f64>,
    info: SotInfo,
}

/// How a level's QP ended.
enum LevelEnd {
    Converged,
    ProximalLimit,
    Failed(SotStatus),
}

impl HierarchicalSolver {
    /// Allocates the workspace for stacks up to `dims`.
    pub fn new(dims: SotDims, settings: SotSettings) -> Self {
        let n = dims.n;
        let nv = n + dims.max_ineq_rows;
        let m_cap = 2 * (n + dims.max_hard_rows + dims.max_levels * dims.max_ineq_rows);
        let mut basis = vec![0.0; n * n];
        for i in 0..n {
            basis[i * n + i] = 1.0;
        }
        let rel = dims.max_levels * dims.max_ineq_rows;
        Self {
            dims,
            settings,
            nq: nv,
            gi: GoldfarbIdnani::new(QpDims { n: nv, n_eq: 0, n_ineq: m_cap }, settings.qp),
            basis,
            rank: 0,
            x: vec![0.0; n],
            y: vec![0.0; n],
            hess: vec![0.0; nv * nv],
            lin: vec![0.0; nv],
            ain: vec![0.0; m_cap * nv],
            bin: vec![0.0; m_cap],
            m_proj: vec![0.0; dims.max_eq_rows * n],
            e_res: vec![0.0; dims.max_eq_rows],
            mte: vec![0.0; n],
            rel_lo: vec![0.0; rel],
            rel_hi: vec![0.0; rel],
            gproj: vec![0.0; n],
            hv: vec![0.0; n],
            hu: vec![0.0; n],
            level_basis: vec![0.0; dims.max_levels * n * n],
            level_rank: vec![0; dims.max_levels],
            recorded_levels: 0,
            rows: 0,
            optimum: vec![f64::NAN; dims.max_levels],
            residual: vec![f64::NAN; dims.max_levels],
            info: SotInfo::default(),
        }
    }

    /// The minimum-norm `x` that keeps the rows of levels `0..k` of the last solve at zero and
    /// fits the rows of its level `k` to other right-hand sides, in the least-squares sense:
    /// `Q_k (A_k Q_k)⁺ b`, `Q_k` the basis vectors the rows of level `k` added — thesis (2.36)
    /// with the higher levels' targets at zero, from the basis the solve built (no QP, no new
    /// basis). `level` must have the matrix of level `k` of that solve. Written to `out`
    /// (length `n`); `false`, `out` untouched, when the last solve did not get past level `k`,
    /// the row count differs, or the least squares fail.
    pub fn level_step(&mut self, k: usize, level: &Level<'_>, out: &mut [f64]) -> bool {
        let n = self.dims.n;
        let pk = level.eq_rows();
        if k >= self.info.levels_solved
            || out.len() != n
            || pk > self.dims.max_eq_rows
            || level.eq_matrix.len() != pk * n
            || level.ineq_rows() != 0
        {
            return false;
        }
        let r0 = if k == 0 { 0 } else { self.level_rank[k - 1] };
        let s = self.level_rank[k] - r0;
        if s > pk {
            return false;
        }
        self.e_res[..pk].copy_from_slice(level.eq_rhs);
        if s > 0 && !self.least_squares_in_basis(level.eq_matrix, r0, s) {
            return false;
        }
        out.fill(0.0);
        add_combination(&self.basis[r0 * n..(r0 + s) * n], &self.y[..s], out);
        true
    }

    /// `y = argmin ‖(A Q) y − e‖` over the basis vectors `Q = q_{r0 .. r0 + s}`, `A` the rows
    /// of `a` and `e` in `e_res` (both overwritten, `A Q` in `m_proj`): the least squares of a
    /// level in the basis its rows added. `false` when they fail.
    fn least_squares_in_basis(&mut self, a: &[f64], r0: usize, s: usize) -> bool {
        let n = self.dims.n;
        let pk = a.len() / n;
        for i in 0..pk {
            let row = &a[i * n..(i + 1) * n];
            for j in 0..s {
                self.m_proj[i * n + j] = dot(row, &self.basis[(r0 + j) * n..(r0 + j + 1) * n]);
            }
        }
        least_squares(&mut self.m_proj, n, pk, s, &mut self.e_res, &mut self.y, self.settings.rank_tol)
    }

    /// Sizes this solver was built for.
    pub fn dims(&self) -> SotDims {
        self.dims
    }

    /// Settings in use.
    pub fn settings(&self) -> &SotSettings {
        &self.settings
    }

    /// Replaces the settings (no allocation).
    pub fn set_settings(&mut self, settings: SotSettings) {
        self.settings = settings;
        self.gi.set_settings(settings.qp);
    }

    /// `x` of the last solve (see [`SotStatus`] for its meaning on failure).
    pub fn solution(&self) -> &[f64] {
        &self.x
    }

    /// Statistics of the last solve.
    pub fn info(&self) -> &SotInfo {
        &self.info
    }

    /// `w^k(x)` at the returned `x`, per level of the last solve (thesis
    /// (2.30)): `‖A_k x − b_k‖² + ‖v_k(x)‖²`.
    pub fn level_values(&self) -> &[f64] {
        &self.residual[..self.info.levels_solved.min(self.residual.len())]
    }

    /// `w^{k*}`, the optimum of level `k` in the level set of the levels
    /// above it, thesis (2.31), as found when level `k` was solved.
    pub fn level_optima(&self) -> &[f64] {
        &self.optimum[..self.info.levels_solved.min(self.optimum.len())]
    }

    /// Solves the hierarchical problem, strict priorities, thesis (2.31).
    /// Allocation-free; at most `max_levels × (max_proximal_iterations + 1)
    /// + 2` QPs (a level's QP may be retried once with the constraint
    /// margin) of at most `qp.max_iter` active-set changes each.
    pub fn solve(&mut self, problem: &StackProblem<'_>) -> SotStatus {
        self.info = SotInfo::default();
        let status = self.solve_inner(problem);
        self.info.status = status;
        self.info.fixed_rank = self.rank;
        status
    }

    fn solve_inner(&mut self, problem: &StackProblem<'_>) -> SotStatus {
        let n = self.dims.n;
        self.x.fill(0.0);
        self.optimum.fill(f64::NAN);
        self.residual.fill(f64::NAN);
        if let Some(st) = self.validate(problem) {
            return st;
        }
        let recursion = self.settings.pseudo_inverse_first && problem.levels.iter().all(|l| l.ineq_rows() == 0);
        if recursion && self.pseudo_inverse_recursion(problem) {
            self.info.pseudo_inverse = true;
            self.finish(problem);
            return SotStatus::Solved;
        }
        // The cascade of QPs, from scratch.
        self.x.fill(0.0);
        self.optimum.fill(f64::NAN);
        self.info.levels_solved = 0;
        self.reset_basis();
        let mut feasible = false;
        let mut proximal_limit = false;
        for k in 0..problem.levels.len() {
            let level = &problem.levels[k];
            let active = level.eq_rows() + level.ineq_rows() > 0 && self.rank < n;
            if active {
                match self.solve_level(problem, k, feasible) {
                    LevelEnd::Converged => {}
                    LevelEnd::ProximalLimit => proximal_limit = true,
                    LevelEnd::Failed(st) => return st,
                }
                feasible = true;
            }
            // Fix the level's optimum for the levels below.
            self.optimum[k] = level_value(level, n, &self.x);
            let base = k * self.dims.max_ineq_rows;
            for i in 0..level.ineq_rows() {
                let v = dot(&level.ineq_matrix[i * n..(i + 1) * n], &self.x);
                self.rel_lo[base + i] = level.ineq_lower[i].min(v);
                self.rel_hi[base + i] = level.ineq_upper[i].max(v);
            }
            if recursion && k < self.recorded_levels {
                // The recursion fixed these rows from the same basis: the same bits.
                self.basis.copy_from_slice(&self.level_basis[k * n * n..(k + 1) * n * n]);
                self.rank = self.level_rank[k];
            } else {
                for i in 0..level.eq_rows() {
                    self.fix_row(&level.eq_matrix[i * n..(i + 1) * n]);
                }
                self.level_rank[k] = self.rank;
            }
            self.info.levels_solved = k + 1;
        }
        if ((self.settings.minimum_norm && self.rank < n) || !feasible)
            && let Err(st) = self.minimum_norm_stage(problem, feasible)
        {
            return st;
        }
        self.finish(problem);
        if proximal_limit { SotStatus::ProximalLimit } else { SotStatus::Solved }
    }

    /// The fixed subspace emptied: `basis = I`, rank 0.
    fn reset_basis(&mut self) {
        let n = self.dims.n;
        self.basis.fill(0.0);
        for i in 0..n {
            self.basis[i * n + i] = 1.0;
        }
        self.rank = 0;
    }

    /// Every level's value at the final `x` and the largest degradation of a level's optimum.
    fn finish(&mut self, problem: &StackProblem<'_>) {
        let n = self.dims.n;
        let mut worst: f64 = 0.0;
        for (k, level) in problem.levels.iter().enumerate() {
            self.residual[k] = level_value(level, n, &self.x);
            worst = worst.max(self.residual[k] - self.optimum[k]);
        }
        self.info.max_degradation = worst;
    }

    /// The hierarchical pseudo-inverse recursion of thesis (2.35)–(2.37) for a stack of equality
    /// tasks: level `k` moves `x̄` by `N (A_k N)⁺ (b_k − A_k x̄)`, in the null space `N` of the
    /// levels above. The new rows are fixed first (Householder, as in the cascade), so that the
    /// step is `Q y` over the `s` basis vectors they add, `y` the least-squares solution of
    /// `(A_k Q) y = b_k − A_k x̄` (a Householder QR of the `p_k × s` matrix, rows the rank test
    /// left out included): the minimum-norm least-squares step, which the cascade's proximal
    /// iterations from `y = 0` converge to when no constraint is active. Then the minimum-norm
    /// point of the last level set (`x̄ − N Nᵀ x̄`) when asked. Returns whether that point meets
    /// every hard constraint (and is finite): it is then the constrained stack's solution.
    /// No QP, no allocation: `O(Σ p_k s_k n)`.
    fn pseudo_inverse_recursion(&mut self, problem: &StackProblem<'_>) -> bool {
        let n = self.dims.n;
        self.x.fill(0.0);
        self.reset_basis();
        self.recorded_levels = 0;
        for (k, level) in problem.levels.iter().enumerate() {
            let pk = level.eq_rows();
            if pk > 0 && self.rank < n {
                let r0 = self.rank;
                for i in 0..pk {
                    self.e_res[i] = level.eq_rhs[i] - dot(&level.eq_matrix[i * n..(i + 1) * n], &self.x);
                }
                for i in 0..pk {
                    self.fix_row(&level.eq_matrix[i * n..(i + 1) * n]);
                }
                let s = self.rank - r0;
                if s > 0 {
                    if !self.least_squares_in_basis(level.eq_matrix, r0, s) {
                        return false;
                    }
                    add_combination(&self.basis[r0 * n..(r0 + s) * n], &self.y[..s], &mut self.x);
                }
            }
            self.optimum[k] = level_value(level, n, &self.x);
            self.info.levels_solved = k + 1;
            self.level_basis[k * n * n..(k + 1) * n * n].copy_from_slice(&self.basis);
            self.level_rank[k] = self.rank;
            self.recorded_levels = k + 1;
        }
        let r = self.rank;
        if self.settings.minimum_norm && r < n {
            for j in r..n {
                self.hv[j - r] = dot(&self.basis[j * n..(j + 1) * n], &self.x);
            }
            for j in r..n {
                let c = self.hv[j - r];
                for (xi, vi) in self.x.iter_mut().zip(&self.basis[j * n..(j + 1) * n]) {
                    *xi -= c * vi;
                }
            }
        }
        let h = &problem.hard;
        for (i, &xi) in self.x.iter().enumerate() {
            let lo = h.lower.get(i).copied().unwrap_or(f64::NEG_INFINITY);
            let hi = h.upper.get(i).copied().unwrap_or(f64::INFINITY);
            if !(xi.is_finite() && xi >= lo && xi <= hi) {
                return false;
            }
        }
        (0..h.row_lower.len()).all(|i| {
            let gx = dot(&h.matrix[i * n..(i + 1) * n], &self.x);
            gx >= h.row_lower[i] && gx <= h.row_upper[i]
        })
    }

    /// Sizes, NaN and infinities; `Some(status)` when the problem cannot be solved.
    fn validate(&self, p: &StackProblem<'_>) -> Option<SotStatus> {
        let n = self.dims.n;
        let bad = Some(SotStatus::InvalidInput);
        if p.n != n || p.levels.len() > self.dims.max_levels {
            return bad;
        }
        let finite = |v: &[f64]| v.iter().all(|a| a.is_finite());
        // Bounds: no NaN, lower ≠ +∞, upper ≠ −∞.
        let bounds_ok = |lo: &[f64], hi: &[f64]| {
            lo.iter().all(|&l| !l.is_nan() && l != f64::INFINITY)
                && hi.iter().all(|&u| !u.is_nan() && u != f64::NEG_INFINITY)
        };
        let h = &p.hard;
        let m_g = h.row_lower.len();
        if (!h.lower.is_empty() && h.lower.len() != n)
            || (!h.upper.is_empty() && h.upper.len() != n)
            || m_g > self.dims.max_hard_rows
            || h.row_upper.len() != m_g
            || h.matrix.len() != m_g * n
            || !finite(h.matrix)
            || !bounds_ok(h.lower, h.upper)
            || !bounds_ok(h.row_lower, h.row_upper)
        {
            return bad;
        }
        for l in p.levels {
            let (pk, mk) = (l.eq_rows(), l.ineq_rows());
            if pk > self.dims.max_eq_rows
                || mk > self.dims.max_ineq_rows
                || l.eq_matrix.len() != pk * n
                || l.ineq_matrix.len() != mk * n
                || l.ineq_upper.len() != mk
                || !finite(l.eq_matrix)
                || !finite(l.eq_rhs)
                || !finite(l.ineq_matrix)
                || !bounds_ok(l.ineq_lower, l.ineq_upper)
                || l.ineq_lower.iter().zip(l.ineq_upper).any(|(a, b)| a > b)
            {
                return bad;
            }
        }
        // Crossed hard bounds: no common point.
        let crossed = |lo: &[f64], hi: &[f64]| lo.iter().zip(hi).any(|(a, b)| a > b);
        if crossed(h.lower, h.upper) || crossed(h.row_lower, h.row_upper) {
            return Some(SotStatus::Infeasible);
        }
        None
    }

    /// Adds `row` to the fixed subspace unless it is (numerically) in it:
    /// one Householder reflection of the null-space vectors.
    fn fix_row(&mut self, row: &[f64]) {
        let n = self.dims.n;
        let r = self.rank;
        let d = n - r;
        if d == 0 {
            return;
        }
        let norm_a = dot(row, row).sqrt();
        if norm_a == 0.0 {
            return;
        }
        for j in 0..d {
            self.hv[j] = dot(row, &self.basis[(r + j) * n..(r + j + 1) * n]);
        }
        let sigma = dot(&self.hv[..d], &self.hv[..d]).sqrt();
        if sigma <= self.settings.rank_tol * norm_a {
            return;
        }
        // v = c + sign(c₀) ‖c‖ e₀, H = I − 2 v vᵀ / vᵀv; N ← N H.
        let s = if self.hv[0] >= 0.0 { sigma } else { -sigma };
        self.hv[0] += s;
        let vtv = dot(&self.hv[..d], &self.hv[..d]);
        // u = Nᵀ… by rows of the basis (contiguous), each u_l summed over j in order as a
        // column walk would; then N ← N − (2 u / vᵀv) vᵀ row by row.
        let u = &mut self.hu[..n];
        u.fill(0.0);
        for j in 0..d {
            let (row, h) = (&self.basis[(r + j) * n..(r + j + 1) * n], self.hv[j]);
            for (ul, b) in u.iter_mut().zip(row) {
                *ul += b * h;
            }
        }
        for ul in u.iter_mut() {
            *ul = 2.0 * *ul / vtv;
        }
        for j in 0..d {
            let h = self.hv[j];
            for (b, f) in self.basis[(r + j) * n..(r + j + 1) * n].iter_mut().zip(self.hu.iter()) {
                *b -= f * h;
            }
        }
        self.rank += 1;
    }

    /// Writes the hard constraints, the relaxed inequality rows of levels
    /// `0..k_fixed` and, when `current` is given, the current level's
    /// inequality rows with their slack columns, in the reduced coordinates;
    /// pads the rest.
    fn build_constraints(
        &mut self,
        problem: &StackProblem<'_>,
        k_fixed: usize,
        current: Option<&Level<'_>>,
        margin: Option<f64>,
    ) {
        let n = self.dims.n;
        let r = self.rank;
        let d = n - r;
        self.nq = d + current.map_or(0, |l| l.ineq_rows());
        let mut cnt = 0usize;
        let h = &problem.hard;
        for i in 0..n {
            let lo = h.lower.get(i).copied().unwrap_or(f64::NEG_INFINITY);
            let hi = h.upper.get(i).copied().unwrap_or(f64::INFINITY);
            if lo == f64::NEG_INFINITY && hi == f64::INFINITY {
                continue;
            }
            for j in 0..d {
                self.gproj[j] = self.basis[(r + j) * n + i];
            }
            cnt = self.push_rows(cnt, d, self.x[i], lo, hi, None, margin);
        }
        for i in 0..h.row_lower.len() {
            let g = &h.matrix[i * n..(i + 1) * n];
            let gx = self.project(g, d);
            cnt = self.push_rows(cnt, d, gx, h.row_lower[i], h.row_upper[i], None, margin);
        }
        for (k, level) in problem.levels[..k_fixed].iter().enumerate() {
            let base = k * self.dims.max_ineq_rows;
            for i in 0..level.ineq_rows() {
                let gx = self.project(&level.ineq_matrix[i * n..(i + 1) * n], d);
                cnt = self.push_rows(cnt, d, gx, self.rel_lo[base + i], self.rel_hi[base + i], None, margin);
            }
        }
        if let Some(level) = current {
            for i in 0..level.ineq_rows() {
                let gx = self.project(&level.ineq_matrix[i * n..(i + 1) * n], d);
                cnt = self.push_rows(cnt, d, gx, level.ineq_lower[i], level.ineq_upper[i], Some(d + i), None);
            }
        }
        self.rows = cnt;
    }

    /// `gproj = g N`; returns `g x̄`.
    fn project(&mut self, g: &[f64], d: usize) -> f64 {
        let n = self.dims.n;
        let r = self.rank;
        for j in 0..d {
            self.gproj[j] = dot(g, &self.basis[(r + j) * n..(r + j + 1) * n]);
        }
        dot(g, &self.x)
    }

    /// Rows `lo ≤ g x̄ + gproj·y − v_slack ≤ hi` as `≤` rows; returns the new
    /// count. With a `margin` (rows inherited by a level below a solved one,
    /// `x̄` feasible), each side is widened by it and never excludes `y = 0`.
    #[allow(clippy::too_many_arguments)]
    fn push_rows(
        &mut self,
        mut cnt: usize,
        d: usize,
        gx: f64,
        lo: f64,
        hi: f64,
        slack: Option<usize>,
        margin: Option<f64>,
    ) -> usize {
        let nq = self.nq;
        for (sign, bound) in [(1.0, hi), (-1.0, lo)] {
            if !bound.is_finite() {
                continue;
            }
            let row = &mut self.ain[cnt * nq..(cnt + 1) * nq];
            row.fill(0.0);
            for j in 0..d {
                row[j] = sign * self.gproj[j];
            }
            if let Some(s) = slack {
                row[s] = -sign;
            }
            let b = sign * (bound - gx);
            self.bin[cnt] = match margin {
                Some(m) => (b + m).max(0.0),
                None => b,
            };
            cnt += 1;
        }
        cnt
    }

    /// Runs one GI solve, accumulating statistics.
    fn run_qp(&mut self) -> QpStatus {
        let (rows, nq) = (self.rows, self.nq);
        let st = self.gi.solve(&self.lin[..nq], &[], &[], &self.ain[..rows * nq], &self.bin[..rows]);
        if st != QpStatus::Solved {
            self.info.last_qp_failure = st;
        }
        let it = self.gi.info().iterations;
        self.info.qp_solves += 1;
        self.info.qp_iterations += it;
        self.info.max_qp_iterations = self.info.max_qp_iterations.max(it);
        st
    }

    fn failure(st: QpStatus, feasible: bool) -> SotStatus {
        match st {
            QpStatus::Infeasible if !feasible => SotStatus::Infeasible,
            QpStatus::MaxIterations => SotStatus::MaxIterations,
            _ => SotStatus::NumericalError,
        }
    }

    /// Level `k` by proximal iterations; on success `x̄ ← x̄ + N y*`.
    fn solve_level(&mut self, problem: &StackProblem<'_>, k: usize, feasible: bool) -> LevelEnd {
        let n = self.dims.n;
        let r = self.rank;
        let d = n - r;
        let level = &problem.levels[k];
        let (pk, mk) = (level.eq_rows(), level.ineq_rows());
        let mut margin = feasible.then_some(0.0);
        self.build_constraints(problem, k, Some(level), margin);
        // The QP in z = (y, v): d + mk variables, row stride nq.
        let nv = self.nq;
        // M = A_k N, e = A_k x̄ − b_k, Mᵀ e; scale of the rows.
        let mut scale: f64 = 1.0;
        for i in 0..pk {
            let a = &level.eq_matrix[i * n..(i + 1) * n];
            scale = scale.max(dot(a, a));
            self.e_res[i] = dot(a, &self.x) - level.eq_rhs[i];
            for j in 0..d {
                self.m_proj[i * n + j] = dot(a, &self.basis[(r + j) * n..(r + j + 1) * n]);
            }
        }
        for i in 0..mk {
            let c = &level.ineq_matrix[i * n..(i + 1) * n];
            scale = scale.max(dot(c, c));
        }
        let mut rho = self.settings.proximal_weight * scale;
        let rho_min = self.settings.min_proximal_weight.min(self.settings.proximal_weight) * scale;
        for j in 0..d {
            self.mte[j] = (0..pk).map(|i| self.m_proj[i * n + j] * self.e_res[i]).sum();
        }
        // H = [MᵀM + ρ I, 0; 0, I].
        self.hess[..nv * nv].fill(0.0);
        // MᵀM row by row of M (contiguous): the upper triangle accumulated over i in order,
        // then mirrored.
        for i in 0..pk {
            let m = &self.m_proj[i * n..i * n + d];
            for a in 0..d {
                let ma = m[a];
                for (h, mb) in self.hess[a * nv + a..a * nv + d].iter_mut().zip(&m[a..]) {
                    *h += ma * mb;
                }
            }
        }
        for a in 0..d {
            for b in a + 1..d {
                self.hess[b * nv + a] = self.hess[a * nv + b];
            }
        }
        for a in d..nv {
            self.hess[a * nv + a] = 1.0;
        }
        self.y[..d].fill(0.0);
        self.lin[..nv].fill(0.0);
        let x_norm = dot(&self.x, &self.x).sqrt();
        // Scale of the level: its value at x̄ and its gradient there (the
        // rounding floor of ρ‖Δy‖ is about ε‖Mᵀe‖, whatever ρ).
        let f0 = level_value(level, n, &self.x);
        let g0 = dot(&self.mte[..d], &self.mte[..d]).sqrt();
        let mut converged = false;
        let mut rho_factorized = 0.0;
        for _ in 0..self.settings.max_proximal_iterations.max(1) {
            if rho != rho_factorized {
                for a in 0..d {
                    self.hess[a * nv + a] += rho - rho_factorized;
                }
                if self.gi.factorize(&self.hess[..nv * nv]) != QpStatus::Solved {
                    return LevelEnd::Failed(SotStatus::NumericalError);
                }
                rho_factorized = rho;
            }
            for j in 0..d {
                self.lin[j] = self.mte[j] - rho * self.y[j];
            }
            let mut st = self.run_qp();
            if st == QpStatus::Infeasible && margin == Some(0.0) {
                margin = Some(self.settings.constraint_margin);
                self.build_constraints(problem, k, Some(level), margin);
                self.info.margin_retries += 1;
                st = self.run_qp();
            }
            self.info.proximal_iterations += 1;
            if st != QpStatus::Solved {
                return LevelEnd::Failed(Self::failure(st, feasible));
            }
            let z = self.gi.solution();
            let mut step2 = 0.0;
            let mut y2 = 0.0;
            for j in 0..d {
                let dj = z[j] - self.y[j];
                step2 += dj * dj;
                self.y[j] = z[j];
                y2 += z[j] * z[j];
            }
            // w^k at the iterate: ‖M y + e‖² + ‖v‖².
            let mut f = 0.0;
            for i in 0..pk {
                let ri = self.e_res[i] + dot(&self.m_proj[i * n..i * n + d], &z[..d]);
                f += ri * ri;
            }
            for i in 0..mk {
                f += z[d + i] * z[d + i];
            }
            let xn = 1.0 + x_norm + y2.sqrt();
            if rho * step2.sqrt() * xn <= self.settings.proximal_tol * (1.0 + f + (g0 + f0) * xn) {
                converged = true;
                break;
            }
            rho = (rho * self.settings.proximal_decrease).max(rho_min);
        }
        self.apply_step(d);
        if converged { LevelEnd::Converged } else { LevelEnd::ProximalLimit }
    }

    /// `x̄ ← x̄ + N y`.
    fn apply_step(&mut self, d: usize) {
        let (n, r) = (self.dims.n, self.rank);
        add_combination(&self.basis[r * n..(r + d) * n], &self.y[..d], &mut self.x);
    }

    /// `min ½‖x̄ + N y‖²` over the optimal set of the whole stack.
    fn minimum_norm_stage(&mut self, problem: &StackProblem<'_>, feasible: bool) -> Result<(), SotStatus> {
        let n = self.dims.n;
        let r = self.rank;
        let d = n - r;
        let margin = feasible.then_some(0.0);
        self.build_constraints(problem, problem.levels.len(), None, margin);
        let nv = self.nq;
        self.hess[..nv * nv].fill(0.0);
        for a in 0..nv {
            self.hess[a * nv + a] = 1.0;
        }
        if self.gi.factorize(&self.hess[..nv * nv]) != QpStatus::Solved {
            return Err(SotStatus::NumericalError);
        }
        self.lin[..nv].fill(0.0);
        for j in 0..d {
            self.lin[j] = dot(&self.basis[(r + j) * n..(r + j + 1) * n], &self.x);
        }
        let mut st = self.run_qp();
        if st == QpStatus::Infeasible && feasible {
            self.build_constraints(problem, problem.levels.len(), None, Some(self.settings.constraint_margin));
            self.info.margin_retries += 1;
            st = self.run_qp();
        }
        if st != QpStatus::Solved {
            return Err(Self::failure(st, feasible));
        }
        self.y[..d].copy_from_slice(&self.gi.solution()[..d]);
        self.apply_step(d);
        Ok(())
    }
}

/// `w^k(x) = ‖A_k x − b_k‖² + ‖v_k(x)‖²`, thesis (2.30).
pub(crate) fn level_value(level: &Level<'_>, n: usize, x: &[f64]) -> f64 {
    let mut f = 0.0;
    for i in 0..level.eq_rows() {
        let r = dot(&level.eq_matrix[i * n..(i + 1) * n], x) - level.eq_rhs[i];
        f += r * r;
    }
    for i in 0..level.ineq_rows() {
        let v = dot(&level.ineq_matrix[i * n..(i + 1) * n], x);
        let viol = if v > level.ineq_upper[i] {
            v - level.ineq_upper[i]
        } else if v < level.ineq_lower[i] {
            level.ineq_lower[i] - v
        } else {
            0.0
        };
        f += viol * viol;
    }
    f
}

/// `out += Σ_j y_j v_j`, `v_j` the rows of `vectors` (each `out.len()` long), in order, the
/// zero coefficients skipped.
fn add_combination(vectors: &[f64], y: &[f64], out: &mut [f64]) {
    for (v, &yj) in vectors.chunks_exact(out.len()).zip(y) {
        if yj != 0.0 {
            for (o, vi) in out.iter_mut().zip(v) {
                *o += yj * vi;
            }
        }
    }
}

/// `y = argmin ‖T y − r‖` by Householder QR, `T` being `rows × cols` (row stride `stride`, at
/// most as many columns as rows); `t` and `r` are overwritten. `false` when a column's part
/// orthogonal to the previous ones is below `tol` times the largest column norm, or the result
/// is not finite.
fn least_squares(
    t: &mut [f64],
    stride: usize,
    rows: usize,
    cols: usize,
    r: &mut [f64],
    y: &mut [f64],
    tol: f64,
) -> bool {
    if cols > rows {
        return false;
    }
    let mut scale: f64 = 0.0;
    for j in 0..cols {
        scale = scale.max((0..rows).map(|i| t[i * stride + j] * t[i * stride + j]).sum::<f64>());
    }
    let scale = scale.sqrt();
    for j in 0..cols {
        let alpha2: f64 = (j..rows).map(|i| t[i * stride + j] * t[i * stride + j]).sum();
        let alpha = alpha2.sqrt();
        // (NaN columns fail too.)
        if alpha.is_nan() || alpha <= tol * scale {
            return false;
        }
        // v = (t_jj − a, t_{j+1..,j}), H = I − 2 v vᵀ / vᵀv maps the column to a e_j.
        let tjj = t[j * stride + j];
        let a = if tjj > 0.0 { -alpha } else { alpha };
        let v0 = tjj - a;
        let vtv = alpha2 - tjj * tjj + v0 * v0;
        for c in j + 1..cols {
            let mut p = v0 * t[j * stride + c];
            for i in j + 1..rows {
                p += t[i * stride + j] * t[i * stride + c];
            }
            let f = 2.0 * p / vtv;
            t[j * stride + c] -= f * v0;
            for i in j + 1..rows {
                t[i * stride + c] -= f * t[i * stride + j];
            }
        }
        let mut p = v0 * r[j];
        for i in j + 1..rows {
            p += t[i * stride + j] * r[i];
        }
        let f = 2.0 * p / vtv;
        r[j] -= f * v0;
        for i in j + 1..rows {
            r[i] -= f * t[i * stride + j];
        }
        t[j * stride + j] = a;
    }
    for j in (0..cols).rev() {
        let mut v = r[j];
        for c in j + 1..cols {
            v -= t[j * stride + c] * y[c];
        }
        y[j] = v / t[j * stride + j];
        if !y[j].is_finite() {
            return false;
        }
    }
    true
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
