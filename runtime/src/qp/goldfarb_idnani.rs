//! Goldfarb–Idnani dual active-set method (Math. Programming 27, 1983),
//! dense, in the numerically stable form with the `J = L⁻ᵀ Q` / `R`
//! factorization updated by Givens rotations (as in QuadProg++/eiquadprog).
//!
//! The iteration starts from the unconstrained minimum `−H⁻¹ q` (which is
//! dual feasible), adds the equalities, then repeatedly adds the most
//! violated inequality, dropping active inequalities whose multiplier would
//! become negative. Infeasibility is detected when a violated row can be
//! neither reached by a primal step nor by dropping a row (the dual is
//! unbounded).

#![allow(clippy::needless_range_loop)] // dense index arithmetic reads best as loops

use super::{DenseQp, QpDims, QpInfo, QpSettings, QpStatus};

/// The solver and its workspace, allocated once by [`GoldfarbIdnani::new`].
#[derive(Clone, Debug)]
pub struct GoldfarbIdnani {
    dims: QpDims,
    settings: QpSettings,
    factorized: bool,
    /// Variables of the factorized problem (`≤ dims.n`): every buffer is used
    /// with this size and row stride.
    n_cur: usize,
    /// Cholesky factor `L` (row-major lower triangle), then unused.
    chol: Vec<f64>,
    /// `J = L⁻ᵀ` at factorization, kept pristine for the next solve.
    j0: Vec<f64>,
    /// Working `J` (row-major `n × n`).
    j: Vec<f64>,
    /// Upper-triangular `R` (row-major `n × n`).
    r_mat: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    r: Vec<f64>,
    np: Vec<f64>,
    x: Vec<f64>,
    x_old: Vec<f64>,
    /// Multipliers of the active rows, in active-set order.
    u: Vec<f64>,
    u_old: Vec<f64>,
    /// Active rows: `k < n_eq` for equality `k`, `n_eq + i` for inequality `i`.
    active: Vec<usize>,
    active_old: Vec<usize>,
    /// Inequality slacks `b_in − A_in x`.
    s: Vec<f64>,
    /// Inequality is inactive and may be added.
    addable: Vec<bool>,
    /// Inequality was found degenerate in the current pass.
    excluded: Vec<bool>,
    /// Multipliers of the inequalities in row order (after a solve).
    ineq_dual: Vec<f64>,
    /// Multipliers of the equalities in row order (after a solve).
    eq_dual: Vec<f64>,
    info: QpInfo,
}

impl GoldfarbIdnani {
    /// Allocates the workspace for problems of the given size.
    pub fn new(dims: QpDims, settings: QpSettings) -> Self {
        let n = dims.n;
        let cap = (dims.n_eq + dims.n_ineq).max(n) + 1;
        Self {
            dims,
            settings,
            factorized: false,
            n_cur: n,
            chol: vec![0.0; n * n],
            j0: vec![0.0; n * n],
            j: vec![0.0; n * n],
            r_mat: vec![0.0; n * n],
            d: vec![0.0; n],
            z: vec![0.0; n],
            r: vec![0.0; cap],
            np: vec![0.0; n],
            x: vec![0.0; n],
            x_old: vec![0.0; n],
            u: vec![0.0; cap],
            u_old: vec![0.0; cap],
            active: vec![0; cap],
            active_old: vec![0; cap],
            s: vec![0.0; dims.n_ineq],
            addable: vec![true; dims.n_ineq],
            excluded: vec![false; dims.n_ineq],
            ineq_dual: vec![0.0; dims.n_ineq],
            eq_dual: vec![0.0; dims.n_eq],
            info: QpInfo::default(),
        }
    }

    /// Problem sizes this solver was built for.
    pub fn dims(&self) -> QpDims {
        self.dims
    }

    /// Settings in use.
    pub fn settings(&self) -> &QpSettings {
        &self.settings
    }

    /// Replaces the settings (no allocation).
    pub fn set_settings(&mut self, settings: QpSettings) {
        self.settings = settings;
    }

    /// Primal solution of the last successful solve (as many entries as the
    /// factorized Hessian has rows).
    pub fn solution(&self) -> &[f64] {
        &self.x[..self.n_cur]
    }

    /// Multipliers of the inequality rows (`≥ 0`) of the last solve.
    pub fn ineq_dual(&self) -> &[f64] {
        &self.ineq_dual
    }

    /// Multipliers of the equality rows of the last solve.
    pub fn eq_dual(&self) -> &[f64] {
        &self.eq_dual
    }

    /// Statistics of the last solve.
    pub fn info(&self) -> &QpInfo {
        &self.info
    }

    /// Factorizes `H` (`k × k`, row-major, symmetric positive definite, any
    /// `k ≤ dims.n`: the problem then has `k` variables, and the solves that
    /// follow take vectors and rows of length `k`) and caches `J = L⁻ᵀ`, so
    /// that several solves with the same Hessian skip it. Allocation-free.
    pub fn factorize(&mut self, hessian: &[f64]) -> QpStatus {
        self.factorized = false;
        let n = hessian.len().isqrt();
        if n * n != hessian.len() || n > self.dims.n || hessian.iter().any(|v| !v.is_finite()) {
            return QpStatus::InvalidInput;
        }
        self.n_cur = n;
        // A trailing identity block (H = diag(H₁, I), as the slack variables of the Stack of
        // Tasks' levels): its rows of L and of J = L⁻ᵀ are those of I, exactly what the general
        // loops would compute from its zeros, so only the leading block is factorized.
        let mut lead = n;
        while lead > 0 {
            let i = lead - 1;
            let row = &hessian[i * n..(i + 1) * n];
            if row[i] != 1.0 || row[..i].iter().chain(&row[i + 1..]).any(|&v| v != 0.0) {
                break;
            }
            lead -= 1;
        }
        // Cholesky H = L Lᵀ, L lower, row-major.
        let l = &mut self.chol[..n * n];
        l.fill(0.0);
        let mut max_diag: f64 = 0.0;
        for i in 0..n {
            max_diag = max_diag.max(hessian[i * n + i].abs());
        }
        for i in lead..n {
            l[i * n + i] = 1.0;
        }
        for i in 0..lead {
            for k in 0..=i {
                let mut sum = hessian[i * n + k];
                for p in 0..k {
                    sum -= l[i * n + p] * l[k * n + p];
                }
                if i == k {
                    if sum.is_nan() || sum <= 1e-14 * max_diag.max(f64::MIN_POSITIVE) {
                        return QpStatus::NotPositiveDefinite;
                    }
                    l[i * n + i] = sum.sqrt();
                } else {
                    l[i * n + k] = sum / l[k * n + k];
                }
            }
        }
        // J = L⁻ᵀ: column c of L⁻ᵀ is row c of L⁻¹. Solve L y = e_c for each c,
        // y is column c of L⁻¹ i.e. J[c][*] = y (J = (L⁻¹)ᵀ ⇒ J[a][c] = L⁻¹[c][a]).
        let j0 = &mut self.j0[..n * n];
        j0.fill(0.0);
        for c in lead..n {
            j0[c * n + c] = 1.0;
        }
        for c in 0..lead {
            // y = L⁻¹ e_c; y[a] = 0 for a < c (and for a ≥ lead, the identity block).
            for a in c..lead {
                let mut sum = if a == c { 1.0 } else { 0.0 };
                for p in c..a {
                    sum -= l[a * n + p] * j0[c * n + p];
                }
                j0[c * n + a] = sum / l[a * n + a];
            }
        }
        // j0 currently holds (L⁻¹)ᵀ row-major by construction: j0[c][a] = L⁻¹[a][c].
        self.factorized = true;
        QpStatus::Solved
    }

    /// Factorizes the Hessian of `qp` and solves it.
    pub fn solve_problem(&mut self, qp: &DenseQp<'_>) -> QpStatus {
        let st = self.factorize(qp.hessian);
        if st != QpStatus::Solved {
            self.info = QpInfo { status: st, ..QpInfo::default() };
            return st;
        }
        self.solve(qp.linear, qp.eq_matrix, qp.eq_rhs, qp.ineq_matrix, qp.ineq_rhs)
    }

    /// Solves the QP whose Hessian was given to [`GoldfarbIdnani::factorize`].
    /// Allocation-free; at most `settings.max_iter` active-set changes.
    pub fn solve(
        &mut self,
        linear: &[f64],
        eq_matrix: &[f64],
        eq_rhs: &[f64],
        ineq_matrix: &[f64],
        ineq_rhs: &[f64],
    ) -> QpStatus {
        let st = self.solve_inner(linear, eq_matrix, eq_rhs, ineq_matrix, ineq_rhs);
        self.info.status = st;
        st
    }

    fn solve_inner(
        &mut self,
        linear: &[f64],
        eq_matrix: &[f64],
        eq_rhs: &[f64],
        ineq_matrix: &[f64],
        ineq_rhs: &[f64],
    ) -> QpStatus {
        // Up to `n_ineq` inequality rows: the caller passes those it has.
        let (n, QpDims { n_eq: p, n_ineq: cap, .. }) = (self.n_cur, self.dims);
        let m = ineq_rhs.len();
        self.info = QpInfo::default();
        if !self.factorized {
            return QpStatus::NotFactorized;
        }
        let finite = |v: &[f64]| v.iter().all(|a| a.is_finite());
        if linear.len() != n
            || eq_matrix.len() != p * n
            || eq_rhs.len() != p
            || m > cap
            || ineq_matrix.len() != m * n
            || !finite(linear)
            || !finite(eq_matrix)
            || !finite(eq_rhs)
            || !finite(ineq_matrix)
            || !finite(ineq_rhs)
        {
            return QpStatus::InvalidInput;
        }
        let tol = self.settings.feasibility_tol;
        let deg2 = self.settings.degeneracy_tol * self.settings.degeneracy_tol;
        let max_iter = self.settings.max_iter;
        self.j[..n * n].copy_from_slice(&self.j0[..n * n]);
        self.r_mat[..n * n].fill(0.0);
        self.u.fill(0.0);
        self.eq_dual.fill(0.0);
        self.ineq_dual.fill(0.0);

        // Unconstrained minimum x = −J Jᵀ q.
        for a in 0..n {
            self.d[a] = (0..n).map(|b| self.j[b * n + a] * linear[b]).sum();
        }
        for a in 0..n {
            self.x[a] = -(0..n).map(|b| self.j[a * n + b] * self.d[b]).sum::<f64>();
        }
        let mut iq = 0usize;
        let mut r_norm = 1.0f64;
        let mut iterations = 0usize;

        // Equalities.
        for k in 0..p {
            let row = &eq_matrix[k * n..(k + 1) * n];
            self.np[..n].copy_from_slice(row);
            self.compute_d();
            self.update_z(iq);
            self.update_r(iq);
            let zn: f64 = dot(&self.z[..n], &self.np[..n]);
            let dd: f64 = dot(&self.d[..n], &self.d[..n]);
            if zn.is_nan() || zn <= deg2 * dd {
                return QpStatus::DependentEqualities;
            }
            let t2 = -(dot(&self.np[..n], &self.x[..n]) - eq_rhs[k]) / zn;
            for a in 0..n {
                self.x[a] += t2 * self.z[a];
            }
            self.u[iq] = t2;
            for a in 0..iq {
                self.u[a] -= t2 * self.r[a];
            }
            self.active[iq] = k;
            if !self.add_constraint(&mut iq, &mut r_norm) {
                return QpStatus::DependentEqualities;
            }
        }

        for i in 0..m {
            self.addable[i] = true;
        }

        // Main loop ("step 1" of Goldfarb–Idnani).
        'outer: loop {
            for a in p..iq {
                self.addable[self.active[a] - p] = false;
            }
            let mut worst = 0.0;
            for i in 0..m {
                self.excluded[i] = false;
                let si = ineq_rhs[i] - dot(&ineq_matrix[i * n..(i + 1) * n], &self.x);
                self.s[i] = si;
                if si < worst {
                    worst = si;
                }
            }
            if worst >= -tol {
                return self.finish(QpStatus::Solved, iq, linear, ineq_matrix, ineq_rhs, iterations);
            }
            self.u_old[..iq].copy_from_slice(&self.u[..iq]);
            self.active_old[..iq].copy_from_slice(&self.active[..iq]);
            self.x_old[..n].copy_from_slice(&self.x[..n]);

            // Choose the most violated addable row.
            'select: loop {
                let mut ss = -tol;
                let mut ip = usize::MAX;
                for i in 0..m {
                    if self.s[i] < ss && self.addable[i] && !self.excluded[i] {
                        ss = self.s[i];
                        ip = i;
                    }
                }
                if ip == usize::MAX {
                    return self.finish(QpStatus::Solved, iq, linear, ineq_matrix, ineq_rhs, iterations);
                }
                // Internal normal n⁺ = −a_ip (row a x ≤ b ⇔ (−a) x + b ≥ 0).
                for a in 0..n {
                    self.np[a] = -ineq_matrix[ip * n + a];
                }
                self.u[iq] = 0.0;
                self.active[iq] = p + ip;

                // "Step 2": determine the step direction and length.
                loop {
                    iterations += 1;
                    if iterations > max_iter {
                        return self.finish(QpStatus::MaxIterations, iq, linear, ineq_matrix, ineq_rhs, iterations);
                    }
                    self.compute_d();
                    self.update_z(iq);
                    self.update_r(iq);
                    // Partial (dual) step length: first active inequality to drop.
                    let mut t1 = f64::INFINITY;
                    let mut l = usize::MAX;
                    for k in p..iq {
                        if self.r[k] > 0.0 {
                            let ratio = self.u[k] / self.r[k];
                            if ratio < t1 {
                                t1 = ratio;
                                l = self.active[k];
                            }
                        }
                    }
                    // Full (primal) step length.
                    let zn = dot(&self.z[..n], &self.np[..n]);
                    let dd = dot(&self.d[..n], &self.d[..n]);
                    let t2 = if zn > deg2 * dd { (-self.s[ip] / zn).max(0.0) } else { f64::INFINITY };
                    let t = t1.min(t2);
                    if !t.is_finite() {
                        return self.finish(QpStatus::Infeasible, iq, linear, ineq_matrix, ineq_rhs, iterations);
                    }
                    if !t2.is_finite() {
                        // Dual step only: drop l and retry with the same row.
                        for k in 0..iq {
                            self.u[k] -= t * self.r[k];
                        }
                        self.u[iq] += t;
                        self.addable[l - p] = true;
                        self.delete_constraint(&mut iq, l);
                        continue;
                    }
                    // Primal and dual step.
                    for a in 0..n {
                        self.x[a] += t * self.z[a];
                    }
                    for k in 0..iq {
                        self.u[k] -= t * self.r[k];
                    }
                    self.u[iq] += t;
                    if t2 <= t1 {
                        // Full step: add row ip.
                        if !self.add_constraint(&mut iq, &mut r_norm) {
                            // Numerically dependent: exclude it and restore.
                            self.excluded[ip] = true;
                            self.delete_constraint(&mut iq, p + ip);
                            for i in 0..m {
                                self.addable[i] = true;
                            }
                            for k in 0..iq {
                                self.active[k] = self.active_old[k];
                                self.u[k] = self.u_old[k];
                                if self.active[k] >= p {
                                    self.addable[self.active[k] - p] = false;
                                }
                            }
                            self.x[..n].copy_from_slice(&self.x_old[..n]);
                            continue 'select;
                        }
                        self.addable[ip] = false;
                        continue 'outer;
                    }
                    // Partial step: drop l, update the slack of ip, retry.
                    self.addable[l - p] = true;
                    self.delete_constraint(&mut iq, l);
                    self.s[ip] = ineq_rhs[ip] - dot(&ineq_matrix[ip * n..(ip + 1) * n], &self.x);
                }
            }
        }
    }

    fn finish(
        &mut self,
        status: QpStatus,
        iq: usize,
        linear: &[f64],
        ineq_matrix: &[f64],
        ineq_rhs: &[f64],
        iterations: usize,
    ) -> QpStatus {
        let (n, p) = (self.n_cur, self.dims.n_eq);
        let m = ineq_rhs.len();
        for k in 0..iq {
            let row = self.active[k];
            if row < p {
                self.eq_dual[row] = self.u[k];
            } else {
                self.ineq_dual[row - p] = self.u[k];
            }
        }
        // Objective ½ xᵀ H x + qᵀ x, with xᵀ H x = ‖L⁻¹... ‖: use H = L Lᵀ.
        let mut quad = 0.0;
        for i in 0..n {
            let mut li = 0.0;
            for k in i..n {
                li += self.chol[k * n + i] * self.x[k];
            }
            quad += li * li;
        }
        let mut max_violation: f64 = 0.0;
        for i in 0..m {
            let si = ineq_rhs[i] - dot(&ineq_matrix[i * n..(i + 1) * n], &self.x);
            max_violation = max_violation.max(-si);
        }
        self.info = QpInfo {
            status,
            iterations,
            active_set_size: iq,
            objective: 0.5 * quad + dot(linear, &self.x[..n]),
            max_violation,
        };
        status
    }

    /// `d = Jᵀ n⁺`.
    fn compute_d(&mut self) {
        let n = self.n_cur;
        for a in 0..n {
            let mut sum = 0.0;
            for b in 0..n {
                sum += self.j[b * n + a] * self.np[b];
            }
            self.d[a] = sum;
        }
    }

    /// `z = J₂ d₂` (columns `iq..n` of `J`).
    fn update_z(&mut self, iq: usize) {
        let n = self.n_cur;
        for a in 0..n {
            let mut sum = 0.0;
            for b in iq..n {
                sum += self.j[a * n + b] * self.d[b];
            }
            self.z[a] = sum;
        }
    }

    /// `r = R⁻¹ d₁` (back substitution on the leading `iq × iq` block).
    fn update_r(&mut self, iq: usize) {
        let n = self.n_cur;
        for i in (0..iq).rev() {
            let mut sum = 0.0;
            for k in i + 1..iq {
                sum += self.r_mat[i * n + k] * self.r[k];
            }
            self.r[i] = (self.d[i] - sum) / self.r_mat[i * n + i];
        }
    }

    /// Appends `d` as the new column of `R` after rotating `d[iq..]` onto
    /// `d[iq]` (and `J` alike). Returns false when the new row is dependent.
    fn add_constraint(&mut self, iq: &mut usize, r_norm: &mut f64) -> bool {
        let n = self.n_cur;
        let d = &mut self.d;
        let jm = &mut self.j;
        let mut jj = n;
        while jj > *iq + 1 {
            jj -= 1;
            // Rotate (d[jj-1], d[jj]) → (h, 0).
            let mut cc = d[jj - 1];
            let mut ss = d[jj];
            let h = cc.hypot(ss);
            if h == 0.0 {
                continue;
            }
            d[jj] = 0.0;
            ss /= h;
            cc /= h;
            if cc < 0.0 {
                cc = -cc;
                ss = -ss;
                d[jj - 1] = -h;
            } else {
                d[jj - 1] = h;
            }
            let xny = ss / (1.0 + cc);
            for k in 0..n {
                let t1 = jm[k * n + jj - 1];
                let t2 = jm[k * n + jj];
                let a = t1 * cc + t2 * ss;
                jm[k * n + jj - 1] = a;
                jm[k * n + jj] = xny * (t1 + a) - t2;
            }
        }
        *iq += 1;
        for i in 0..*iq {
            self.r_mat[i * n + *iq - 1] = d[i];
        }
        let diag = d[*iq - 1].abs();
        if diag <= f64::EPSILON * *r_norm || diag == 0.0 {
            return false;
        }
        *r_norm = r_norm.max(diag);
        true
    }

    /// Removes active row `row` and restores the triangular form of `R`.
    fn delete_constraint(&mut self, iq: &mut usize, row: usize) {
        let n = self.n_cur;
        let p = self.dims.n_eq;
        let mut qq = usize::MAX;
        for i in p..*iq {
            if self.active[i] == row {
                qq = i;
                break;
            }
        }
        if qq == usize::MAX {
            return;
        }
        for i in qq..*iq - 1 {
            self.active[i] = self.active[i + 1];
            self.u[i] = self.u[i + 1];
            for jr in 0..n {
                self.r_mat[jr * n + i] = self.r_mat[jr * n + i + 1];
            }
        }
        self.active[*iq - 1] = self.active[*iq];
        self.u[*iq - 1] = self.u[*iq];
        self.active[*iq] = 0;
        self.u[*iq] = 0.0;
        for jr in 0..*iq {
            self.r_mat[jr * n + *iq - 1] = 0.0;
        }
        *iq -= 1;
        if *iq == 0 {
            return;
        }
        for jc in qq..*iq {
            let mut cc = self.r_mat[jc * n + jc];
            let mut ss = self.r_mat[(jc + 1) * n + jc];
            let h = cc.hypot(ss);
            if h == 0.0 {
                continue;
            }
            cc /= h;
            ss /= h;
            self.r_mat[(jc + 1) * n + jc] = 0.0;
            if cc < 0.0 {
                self.r_mat[jc * n + jc] = -h;
                cc = -cc;
                ss = -ss;
            } else {
                self.r_mat[jc * n + jc] = h;
            }
            let xny = ss / (1.0 + cc);
            for k in jc + 1..*iq {
                let t1 = self.r_mat[jc * n + k];
                let t2 = self.r_mat[(jc + 1) * n + k];
                let a = t1 * cc + t2 * ss;
                self.r_mat[jc * n + k] = a;
                self.r_mat[(jc + 1) * n + k] = xny * (t1 + a) - t2;
            }
            for k in 0..n {
                let t1 = self.j[k * n + jc];
                let t2 = self.j[k * n + jc + 1];
                let a = t1 * cc + t2 * ss;
                self.j[k * n + jc] = a;
                self.j[k * n + jc + 1] = xny * (a + t1) - t2;
            }
        }
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_constrained_projection() {
        // min ½‖x − (2, −3)‖² s.t. −1 ≤ x ≤ 1, x0 + x1 = 0.5
        let h = [1.0, 0.0, 0.0, 1.0];
        let q = [-2.0, 3.0];
        let aeq = [1.0, 1.0];
        let beq = [0.5];
        let ain = [1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0];
        let bin = [1.0, 1.0, 1.0, 1.0];
        let mut s = GoldfarbIdnani::new(QpDims { n: 2, n_eq: 1, n_ineq: 4 }, QpSettings::default());
        let qp = DenseQp { hessian: &h, linear: &q, eq_matrix: &aeq, eq_rhs: &beq, ineq_matrix: &ain, ineq_rhs: &bin };
        assert_eq!(s.solve_problem(&qp), QpStatus::Solved);
        let x = s.solution();
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] + 0.5).abs() < 1e-12, "{x:?}");
        // KKT: H x + q + A_eqᵀ λ + A_inᵀ μ = 0 with our sign conventions.
        let mu = s.ineq_dual();
        assert!(mu[0] > 0.0 && mu.iter().all(|&m| m >= 0.0));
    }

    #[test]
    fn a_trailing_identity_block_gives_what_the_general_factorization_gives() {
        // H = diag(A, I₃) factorized with its identity tail skipped, against the same QP with
        // the variables reversed (the identity block leading: the general loops), and against
        // J Jᵀ = H⁻¹ (J = L⁻ᵀ): the same solution and duals.
        let (d, t) = (3, 3);
        let n = d + t;
        let a = [4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let mut h = vec![0.0; n * n];
        for i in 0..d {
            for j in 0..d {
                h[i * n + j] = a[i * d + j];
            }
        }
        for i in d..n {
            h[i * n + i] = 1.0;
        }
        let q = [1.0, -2.0, 0.5, -1.0, 0.3, 2.0];
        // x0 + x3 ≥ 0.5, x1 − x4 ≤ 0.1, x2 + x5 ≥ −0.2 as C x ≤ d rows.
        let c = [
            -1.0, 0.0, 0.0, -1.0, 0.0, 0.0, //
            0.0, 1.0, 0.0, 0.0, -1.0, 0.0, //
            0.0, 0.0, -1.0, 0.0, 0.0, -1.0,
        ];
        let dv = [-0.5, 0.1, 0.2];
        let rev = |v: &[f64], cols: usize| -> Vec<f64> {
            v.chunks(cols).flat_map(|row| row.iter().rev().copied().collect::<Vec<_>>()).collect()
        };
        let mut hr = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                hr[i * n + j] = h[(n - 1 - i) * n + (n - 1 - j)];
            }
        }
        let qr: Vec<f64> = q.iter().rev().copied().collect();
        let cr = rev(&c, n);
        let dims = QpDims { n, n_eq: 0, n_ineq: 3 };
        let mut s1 = GoldfarbIdnani::new(dims, QpSettings::default());
        let mut s2 = GoldfarbIdnani::new(dims, QpSettings::default());
        let p1 = DenseQp { hessian: &h, linear: &q, eq_matrix: &[], eq_rhs: &[], ineq_matrix: &c, ineq_rhs: &dv };
        let p2 = DenseQp { hessian: &hr, linear: &qr, eq_matrix: &[], eq_rhs: &[], ineq_matrix: &cr, ineq_rhs: &dv };
        assert_eq!(s1.solve_problem(&p1), QpStatus::Solved);
        assert_eq!(s2.solve_problem(&p2), QpStatus::Solved);
        let (x1, x2) = (s1.solution(), s2.solution());
        for i in 0..n {
            assert!((x1[i] - x2[n - 1 - i]).abs() < 1e-12, "{x1:?} vs {x2:?}");
        }
        for (m1, m2) in s1.ineq_dual().iter().zip(s2.ineq_dual()) {
            assert!((m1 - m2).abs() < 1e-12);
        }
        assert!(s1.ineq_dual().iter().any(|&m| m > 1e-6), "no active constraint: the test would not see the duals");
        // J Jᵀ H = I.
        let j = &s1.j0;
        for r in 0..n {
            for col in 0..n {
                let v: f64 =
                    (0..n).map(|k| (0..n).map(|m| j[r * n + m] * j[k * n + m]).sum::<f64>() * h[k * n + col]).sum();
                assert!((v - if r == col { 1.0 } else { 0.0 }).abs() < 1e-12, "({r}, {col}): {v}");
            }
        }
    }

    #[test]
    fn a_smaller_problem_after_a_larger_one_is_solved_as_by_a_solver_of_its_size() {
        // One workspace for n ≤ 4: a 4-variable QP leaves J, R, x, d, z filled; the 2-variable
        // QP that follows must not read any of it (the answer of a fresh 2-variable solver,
        // bit for bit), and a Hessian that is not square or too large is refused.
        let mut big = GoldfarbIdnani::new(QpDims { n: 4, n_eq: 0, n_ineq: 4 }, QpSettings::default());
        let h4 = [4.0, 1.0, 0.0, 0.5, 1.0, 3.0, 0.2, 0.0, 0.0, 0.2, 2.0, 0.1, 0.5, 0.0, 0.1, 1.5];
        let q4 = [1.0, -2.0, 3.0, -1.0];
        let c4 = [-1.0, -1.0, -1.0, -1.0, -1.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 1.0];
        let d4 = [-0.5, -0.3, 0.2];
        let p4 = DenseQp { hessian: &h4, linear: &q4, eq_matrix: &[], eq_rhs: &[], ineq_matrix: &c4, ineq_rhs: &d4 };
        assert_eq!(big.solve_problem(&p4), QpStatus::Solved);
        assert!(big.info().active_set_size > 0);
        let h2 = [2.0, 0.5, 0.5, 1.0];
        let q2 = [-1.0, 2.0];
        let c2 = [-1.0, -1.0, -1.0, 0.0];
        let d2 = [0.0, 0.4];
        let p2 = DenseQp { hessian: &h2, linear: &q2, eq_matrix: &[], eq_rhs: &[], ineq_matrix: &c2, ineq_rhs: &d2 };
        let mut small = GoldfarbIdnani::new(QpDims { n: 2, n_eq: 0, n_ineq: 2 }, QpSettings::default());
        assert_eq!(small.solve_problem(&p2), QpStatus::Solved);
        assert_eq!(big.solve_problem(&p2), QpStatus::Solved);
        assert_eq!(big.solution().len(), 2);
        assert_eq!(big.solution(), small.solution());
        assert_eq!(&big.ineq_dual()[..2], small.ineq_dual());
        assert!(small.ineq_dual().iter().any(|&m| m > 1e-6), "no active row: the test would not see the duals");
        assert_eq!(big.factorize(&[1.0, 0.0, 0.0]), QpStatus::InvalidInput);
        assert_eq!(big.factorize(&[1.0; 25]), QpStatus::InvalidInput);
    }

    #[test]
    fn infeasible_and_invalid() {
        let h = [1.0];
        let q = [0.0];
        let ain = [1.0, -1.0];
        let bin = [-1.0, -1.0]; // x ≤ −1 and x ≥ 1
        let mut s = GoldfarbIdnani::new(QpDims { n: 1, n_eq: 0, n_ineq: 2 }, QpSettings::default());
        let mut qp =
            DenseQp { hessian: &h, linear: &q, eq_matrix: &[], eq_rhs: &[], ineq_matrix: &ain, ineq_rhs: &bin };
        assert_eq!(s.solve_problem(&qp), QpStatus::Infeasible);
        let nan = [f64::NAN];
        qp.linear = &nan;
        assert_eq!(s.solve_problem(&qp), QpStatus::InvalidInput);
        let bad_h = [-1.0];
        qp.hessian = &bad_h;
        assert_eq!(s.solve_problem(&qp), QpStatus::NotPositiveDefinite);
        let mut fresh = GoldfarbIdnani::new(QpDims { n: 1, n_eq: 0, n_ineq: 2 }, QpSettings::default());
        assert_eq!(fresh.solve(&q, &[], &[], &ain, &bin), QpStatus::NotFactorized);
    }
}
