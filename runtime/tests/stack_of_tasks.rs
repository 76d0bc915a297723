//! Stack of Tasks (thesis §2.3.3): the hierarchical solver against a
//! lexicographic clarabel reference, strict priority (2.31), hand-computable
//! cases, bounded work, bad input and allocation-free solves.

#![allow(clippy::needless_range_loop)] // dense index arithmetic reads best as loops

use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT, ZeroConeT,
};
use exo_run::qp::QpSettings;
use exo_run::stack_of_tasks::{
    HardConstraints, HierarchicalSolver, Level, SotDims, SotInfo, SotSettings, SotStatus, StackProblem,
};

use std::cell::Cell;

mod common;
use common::{Rng, allocations, dense_to_csc};

// ---------------------------------------------------------------------------
// Owned stacks.

#[derive(Clone, Debug, Default)]
struct OwnedLevel {
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    l: Vec<f64>,
    u: Vec<f64>,
}

impl OwnedLevel {
    fn view(&self) -> Level<'_> {
        Level { eq_matrix: &self.a, eq_rhs: &self.b, ineq_matrix: &self.c, ineq_lower: &self.l, ineq_upper: &self.u }
    }
}

#[derive(Clone, Debug, Default)]
struct Stack {
    n: usize,
    lo: Vec<f64>,
    hi: Vec<f64>,
    g: Vec<f64>,
    g_lo: Vec<f64>,
    g_hi: Vec<f64>,
    levels: Vec<OwnedLevel>,
}

impl Stack {
    fn views(&self) -> Vec<Level<'_>> {
        self.levels.iter().map(OwnedLevel::view).collect()
    }
    fn problem<'a>(&'a self, levels: &'a [Level<'a>]) -> StackProblem<'a> {
        StackProblem {
            n: self.n,
            hard: HardConstraints {
                lower: &self.lo,
                upper: &self.hi,
                matrix: &self.g,
                row_lower: &self.g_lo,
                row_upper: &self.g_hi,
            },
            levels,
        }
    }
    fn dims(&self) -> SotDims {
        SotDims {
            n: self.n,
            max_levels: self.levels.len().max(1),
            max_eq_rows: self.levels.iter().map(|l| l.b.len()).max().unwrap_or(0),
            max_ineq_rows: self.levels.iter().map(|l| l.l.len()).max().unwrap_or(0),
            max_hard_rows: self.g_lo.len(),
        }
    }
    fn truncated(&self, k: usize) -> Stack {
        Stack { levels: self.levels[..k].to_vec(), ..self.clone() }
    }
}

/// `rows × n` matrix of rank at most `rank` (product of Gaussian-like factors).
fn random_matrix(rng: &mut Rng, rows: usize, n: usize, rank: usize) -> Vec<f64> {
    let left: Vec<f64> = (0..rows * rank).map(|_| rng.range(-1.0, 1.0)).collect();
    let right: Vec<f64> = (0..rank * n).map(|_| rng.range(-1.0, 1.0)).collect();
    let mut a = vec![0.0; rows * n];
    for i in 0..rows {
        for j in 0..n {
            a[i * n + j] = (0..rank).map(|k| left[i * rank + k] * right[k * n + j]).sum();
        }
    }
    a
}

fn random_stack(rng: &mut Rng) -> Stack {
    let n = rng.int(3, 16);
    let n_levels = rng.int(2, 4);
    let mut s = Stack { n, ..Stack::default() };
    // Hard bounds containing 0 (so the hard set is never empty), some infinite.
    for _ in 0..n {
        s.lo.push(if rng.chance(0.2) { f64::NEG_INFINITY } else { -rng.range(0.1, 2.0) });
        s.hi.push(if rng.chance(0.2) { f64::INFINITY } else { rng.range(0.1, 2.0) });
    }
    if rng.chance(0.1) {
        s.lo.clear();
        s.hi.clear();
    }
    let m_g = if rng.chance(0.4) { rng.int(1, 3) } else { 0 };
    s.g = random_matrix(rng, m_g, n, m_g.min(n));
    for _ in 0..m_g {
        s.g_lo.push(if rng.chance(0.3) { f64::NEG_INFINITY } else { -rng.range(0.05, 1.0) });
        s.g_hi.push(rng.range(0.05, 1.0));
    }
    for _ in 0..n_levels {
        let p = if rng.chance(0.15) { 0 } else { rng.int(1, n.min(8)) };
        let rank = if rng.chance(0.4) { rng.int(1, p.max(1)) } else { p };
        let mut lvl = OwnedLevel { a: random_matrix(rng, p, n, rank.max(1)), ..OwnedLevel::default() };
        if rng.chance(0.15) && p > 1 {
            // An exactly duplicated row.
            let (r0, r1) = (0, p - 1);
            for j in 0..n {
                lvl.a[r1 * n + j] = lvl.a[r0 * n + j];
            }
        }
        lvl.b = (0..p).map(|_| rng.range(-3.0, 3.0)).collect();
        let m = if rng.chance(0.45) { rng.int(1, 4) } else { 0 };
        lvl.c = random_matrix(rng, m, n, m.min(n));
        for _ in 0..m {
            let centre = rng.range(-3.0, 3.0);
            let half = if rng.chance(0.2) { 0.0 } else { rng.range(0.0, 1.0) };
            lvl.l.push(if rng.chance(0.25) { f64::NEG_INFINITY } else { centre - half });
            lvl.u.push(if rng.chance(0.25) { f64::INFINITY } else { centre + half });
        }
        s.levels.push(lvl);
    }
    if s.levels.iter().all(|l| l.b.is_empty() && l.l.is_empty()) {
        s.levels[0].a = random_matrix(rng, 1, n, 1);
        s.levels[0].b = vec![1.0];
    }
    s
}

fn level_value(level: &OwnedLevel, n: usize, x: &[f64]) -> f64 {
    let mut f = 0.0;
    for (i, b) in level.b.iter().enumerate() {
        let r: f64 = (0..n).map(|j| level.a[i * n + j] * x[j]).sum::<f64>() - b;
        f += r * r;
    }
    for i in 0..level.l.len() {
        let v: f64 = (0..n).map(|j| level.c[i * n + j] * x[j]).sum();
        let viol = (v - level.u[i]).max(level.l[i] - v).max(0.0);
        f += viol * viol;
    }
    f
}

thread_local! {
    static LAST_INFO: Cell<Option<SotInfo>> = const { Cell::new(None) };
}

fn last_info() -> SotInfo {
    LAST_INFO.with(|c| c.get()).unwrap()
}

fn solve(stack: &Stack, settings: SotSettings) -> (SotStatus, Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut solver = HierarchicalSolver::new(stack.dims(), settings);
    let levels = stack.views();
    let st = solver.solve(&stack.problem(&levels));
    LAST_INFO.with(|c| c.set(Some(*solver.info())));
    (st, solver.solution().to_vec(), solver.level_values().to_vec(), solver.level_optima().to_vec())
}

// ---------------------------------------------------------------------------
// Lexicographic clarabel reference: one QP per level, the higher levels'
// optima imposed (equality residuals fixed, violated inequality rows fixed at
// their optimal value, satisfied rows kept satisfied), then the minimum-norm
// point of the final optimal set.

/// Rows of a clarabel problem over `nz` variables: `a z + s = b`, `s ∈ cone`.
#[derive(Default)]
struct Rows {
    eq_a: Vec<Vec<f64>>,
    eq_b: Vec<f64>,
    in_a: Vec<Vec<f64>>,
    in_b: Vec<f64>,
}

impl Rows {
    /// `lo ≤ row·z ≤ hi` (infinite sides skipped).
    fn range(&mut self, row: Vec<f64>, lo: f64, hi: f64) {
        if hi.is_finite() {
            self.in_a.push(row.clone());
            self.in_b.push(hi);
        }
        if lo.is_finite() {
            self.in_a.push(row.iter().map(|v| -v).collect());
            self.in_b.push(-lo);
        }
    }
}

struct Reference {
    optima: Vec<f64>,
    x: Vec<f64>,
}

fn clarabel_qp(nz: usize, p: &[f64], q: &[f64], rows: &Rows) -> Option<Vec<f64>> {
    let h = dense_to_csc(nz, nz, p, true);
    let (ne, ni) = (rows.eq_b.len(), rows.in_b.len());
    let a: Vec<f64> = rows.eq_a.iter().chain(rows.in_a.iter()).flat_map(|r| r.iter().copied()).collect();
    let a = dense_to_csc(ne + ni, nz, &a, false);
    let b: Vec<f64> = rows.eq_b.iter().chain(rows.in_b.iter()).copied().collect();
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    if ne > 0 {
        cones.push(ZeroConeT(ne));
    }
    if ni > 0 {
        cones.push(NonnegativeConeT(ni));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-11)
        .tol_gap_rel(1e-11)
        .tol_feas(1e-11)
        .tol_ktratio(1e-9)
        .max_iter(300)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&h, q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Some(solver.solution.x.clone()),
        _ => None,
    }
}

fn clarabel_reference(s: &Stack) -> Option<Reference> {
    let n = s.n;
    let mut fixed = Rows::default();
    for i in 0..n {
        let mut e = vec![0.0; n];
        e[i] = 1.0;
        fixed.range(e, *s.lo.get(i).unwrap_or(&f64::NEG_INFINITY), *s.hi.get(i).unwrap_or(&f64::INFINITY));
    }
    for i in 0..s.g_lo.len() {
        fixed.range(s.g[i * n..(i + 1) * n].to_vec(), s.g_lo[i], s.g_hi[i]);
    }
    let mut optima = Vec::new();
    let mut x = vec![0.0; n];
    for lvl in &s.levels {
        let (p, m) = (lvl.b.len(), lvl.l.len());
        let nz = n + m;
        let widen = |r: &[f64]| {
            let mut v = r.to_vec();
            v.resize(nz, 0.0);
            v
        };
        let mut rows = Rows {
            eq_a: fixed.eq_a.iter().map(|r| widen(r)).collect(),
            eq_b: fixed.eq_b.clone(),
            in_a: fixed.in_a.iter().map(|r| widen(r)).collect(),
            in_b: fixed.in_b.clone(),
        };
        for i in 0..m {
            let mut r = widen(&lvl.c[i * n..(i + 1) * n]);
            r[n + i] = -1.0;
            rows.range(r, lvl.l[i], lvl.u[i]);
        }
        let mut hess = vec![0.0; nz * nz];
        let mut q = vec![0.0; nz];
        for a in 0..n {
            for b in 0..n {
                hess[a * nz + b] = (0..p).map(|i| lvl.a[i * n + a] * lvl.a[i * n + b]).sum();
            }
            q[a] = -(0..p).map(|i| lvl.a[i * n + a] * lvl.b[i]).sum::<f64>();
        }
        for a in n..nz {
            hess[a * nz + a] = 1.0;
        }
        if p + m > 0 {
            let z = clarabel_qp(nz, &hess, &q, &rows)?;
            x.copy_from_slice(&z[..n]);
        }
        optima.push(level_value(lvl, n, &x));
        // Impose this level's optimum on the levels below.
        for i in 0..p {
            let a = &lvl.a[i * n..(i + 1) * n];
            fixed.eq_a.push(a.to_vec());
            fixed.eq_b.push((0..n).map(|j| a[j] * x[j]).sum());
        }
        for i in 0..m {
            let c = &lvl.c[i * n..(i + 1) * n];
            let v: f64 = (0..n).map(|j| c[j] * x[j]).sum();
            if v > lvl.u[i] + 1e-7 || v < lvl.l[i] - 1e-7 {
                fixed.eq_a.push(c.to_vec());
                fixed.eq_b.push(v);
            } else {
                fixed.range(c.to_vec(), lvl.l[i], lvl.u[i]);
            }
        }
    }
    // Minimum-norm point of the final optimal set.
    let mut eye = vec![0.0; n * n];
    for i in 0..n {
        eye[i * n + i] = 1.0;
    }
    let z = clarabel_qp(n, &eye, &vec![0.0; n], &fixed)?;
    Some(Reference { optima, x: z })
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

// ---------------------------------------------------------------------------
// (1) Random stacks against the lexicographic clarabel reference.

#[test]
fn random_stacks_match_lexicographic_clarabel_reference() {
    let mut rng = Rng::new(2014);
    let (mut compared, mut x_compared, mut skipped) = (0usize, 0usize, 0usize);
    let (mut worst_f, mut worst_x) = (0.0f64, 0.0f64);
    let mut with_ineq_tasks = 0usize;
    let mut deficient = 0usize;
    for case in 0..2000 {
        let stack = random_stack(&mut rng);
        let (st, x, values, optima) = solve(&stack, SotSettings::default());
        assert!(matches!(st, SotStatus::Solved | SotStatus::ProximalLimit), "case {case}: {st:?}");
        assert_eq!(values.len(), stack.levels.len());
        let Some(reference) = clarabel_reference(&stack) else {
            skipped += 1;
            continue;
        };
        compared += 1;
        with_ineq_tasks += usize::from(stack.levels.iter().any(|l| !l.l.is_empty()));
        deficient += usize::from(stack.levels.iter().any(|l| {
            let p = l.b.len();
            p > 0 && rank_of(&l.a, p, stack.n) < p
        }));
        for k in 0..stack.levels.len() {
            let (mine, theirs) = (values[k], reference.optima[k]);
            let err = (mine - theirs).abs() / (1.0 + theirs);
            worst_f = worst_f.max(err);
            assert!(
                err < 1e-5,
                "case {case} level {k}: w = {mine:e}, clarabel w* = {theirs:e} (own optimum {:e})\n{stack:?}",
                optima[k]
            );
        }
        // The minimum-norm point is unique: compare x too.
        let dx: Vec<f64> = x.iter().zip(&reference.x).map(|(a, b)| a - b).collect();
        let err = norm(&dx) / (1.0 + norm(&reference.x));
        worst_x = worst_x.max(err);
        assert!(err < 1e-4, "case {case}: |x − x_ref| / (1 + |x_ref|) = {err:e}\nx = {x:?}\nref = {:?}", reference.x);
        x_compared += 1;
        // The returned point satisfies the hard constraints.
        for i in 0..stack.lo.len() {
            assert!(x[i] >= stack.lo[i] - 1e-8 && x[i] <= stack.hi[i] + 1e-8, "case {case}: bound {i}");
        }
    }
    eprintln!(
        "{compared} stacks compared ({x_compared} with x, {with_ineq_tasks} with inequality tasks, {deficient} \
         rank-deficient), {skipped} skipped (clarabel not solved); worst relative w error {worst_f:e}, \
         worst relative x error {worst_x:e}"
    );
    assert!(compared >= 1900, "only {compared} stacks compared");
    assert!(with_ineq_tasks > 500 && deficient > 300);
}

fn rank_of(a: &[f64], rows: usize, n: usize) -> usize {
    let mut m = a.to_vec();
    let mut rank = 0;
    let scale = a.iter().fold(0.0f64, |s, v| s.max(v.abs())).max(1e-300);
    for col in 0..n {
        let Some(piv) = (rank..rows).max_by(|&i, &j| m[i * n + col].abs().total_cmp(&m[j * n + col].abs())) else {
            break;
        };
        if m[piv * n + col].abs() <= 1e-9 * scale {
            continue;
        }
        for j in 0..n {
            m.swap(rank * n + j, piv * n + j);
        }
        for i in rank + 1..rows {
            let f = m[i * n + col] / m[rank * n + col];
            for j in 0..n {
                m[i * n + j] -= f * m[rank * n + j];
            }
        }
        rank += 1;
    }
    rank
}

// ---------------------------------------------------------------------------
// (2) No lower level degrades a higher one.

#[test]
fn lower_levels_never_degrade_higher_ones() {
    let mut rng = Rng::new(31);
    let mut worst = 0.0f64;
    let mut retries = 0usize;
    for case in 0..1500 {
        let stack = random_stack(&mut rng);
        let (st, _, values, optima) = solve(&stack, SotSettings::default());
        assert!(matches!(st, SotStatus::Solved | SotStatus::ProximalLimit), "case {case}: {st:?}");
        let info = last_info();
        retries += info.margin_retries;
        for k in 0..stack.levels.len() {
            // Level k solved with only the levels above it.
            let (st_k, _, values_k, _) = solve(&stack.truncated(k + 1), SotSettings::default());
            assert!(matches!(st_k, SotStatus::Solved | SotStatus::ProximalLimit));
            let alone = values_k[k];
            let err = (values[k] - alone).abs() / (1.0 + alone);
            worst = worst.max(err);
            assert!(err < 1e-7, "case {case} level {k}: full stack {:e}, truncated {alone:e}", values[k]);
            // And the final point keeps the optimum found for the level
            // (within the constraint margin when a QP had to be retried).
            let slack = if info.margin_retries > 0 { 1e-7 } else { 1e-10 };
            assert!(
                values[k] - optima[k] <= slack * (1.0 + optima[k]),
                "case {case} level {k}: {:e} after the lower levels, {:e} alone ({info:?})",
                values[k],
                optima[k]
            );
        }
    }
    eprintln!("worst relative change of a level's value by the lower levels: {worst:e}; {retries} margin retries");
    assert!(retries < 50, "{retries} QPs retried with the constraint margin");
}

#[test]
fn solves_are_deterministic() {
    let mut rng = Rng::new(5);
    for _ in 0..200 {
        let stack = random_stack(&mut rng);
        let levels = stack.views();
        let problem = stack.problem(&levels);
        let mut solver = HierarchicalSolver::new(stack.dims(), SotSettings::default());
        solver.solve(&problem);
        let first = solver.solution().to_vec();
        // Solve something else in between, then again.
        let other = random_stack(&mut rng);
        let mut solver2 = HierarchicalSolver::new(other.dims(), SotSettings::default());
        let ov = other.views();
        solver2.solve(&other.problem(&ov));
        solver.solve(&problem);
        let again = solver.solution().to_vec();
        let (_, fresh, _, _) = solve(&stack, SotSettings::default());
        assert!(first.iter().zip(&again).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(first.iter().zip(&fresh).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}

// ---------------------------------------------------------------------------
// (3) Hand-computable cases.

fn eq_level(a: &[f64], b: &[f64]) -> OwnedLevel {
    OwnedLevel { a: a.to_vec(), b: b.to_vec(), ..OwnedLevel::default() }
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn conflicting_equalities_higher_level_wins() {
    // Level 0: x0 = 1. Level 1: x0 = 2, x1 = 3 → x = (1, 3), w¹ = 1.
    let s = Stack {
        n: 2,
        levels: vec![eq_level(&[1.0, 0.0], &[1.0]), eq_level(&[1.0, 0.0, 0.0, 1.0], &[2.0, 3.0])],
        ..Stack::default()
    };
    let (st, x, values, _) = solve(&s, SotSettings::default());
    assert_eq!(st, SotStatus::Solved);
    assert!(close(&x, &[1.0, 3.0], 1e-12), "{x:?}");
    assert!(values[0].abs() < 1e-24 && (values[1] - 1.0).abs() < 1e-12, "{values:?}");
    // Reversed priorities: x0 = 2 wins.
    let r = Stack { n: 2, levels: vec![s.levels[1].clone(), s.levels[0].clone()], ..Stack::default() };
    let (_, x, values, _) = solve(&r, SotSettings::default());
    assert!(close(&x, &[2.0, 3.0], 1e-12) && (values[1] - 1.0).abs() < 1e-12, "{x:?}");
}

#[test]
fn two_task_hierarchy_matches_thesis_pseudo_inverse_formula() {
    // (2.35)–(2.37): level 0 x0 + x1 = 2 (J⁰ = [1 1]), level 1 x = (3, 0).
    // J⁰† b⁰ = (1, 1), P⁰ = ½[1 −1; −1 1], q̈¹* = (J¹P⁰)† (b¹ − J¹J⁰†b⁰) → x = (2.5, −0.5).
    let s = Stack {
        n: 2,
        levels: vec![eq_level(&[1.0, 1.0], &[2.0]), eq_level(&[1.0, 0.0, 0.0, 1.0], &[3.0, 0.0])],
        ..Stack::default()
    };
    let (st, x, values, _) = solve(&s, SotSettings::default());
    assert_eq!(st, SotStatus::Solved);
    assert!(close(&x, &[2.5, -0.5], 1e-12), "{x:?}");
    assert!((values[1] - 0.5).abs() < 1e-12);
}

#[test]
fn active_bound_and_inequality_tasks() {
    // Bound x0 ≤ 0.5; level 0: x = (1, 2) → x = (0.5, 2), w⁰ = 0.25.
    let s = Stack {
        n: 2,
        lo: vec![f64::NEG_INFINITY; 2],
        hi: vec![0.5, f64::INFINITY],
        levels: vec![eq_level(&[1.0, 0.0, 0.0, 1.0], &[1.0, 2.0])],
        ..Stack::default()
    };
    let (st, x, values, _) = solve(&s, SotSettings::default());
    assert_eq!(st, SotStatus::Solved);
    assert!(close(&x, &[0.5, 2.0], 1e-12) && (values[0] - 0.25).abs() < 1e-12, "{x:?}");

    // Level 0: inequality task x0 + x1 ≥ 4 with bounds x ≤ 1.5: best violation
    // 1 at x = (1.5, 1.5); level 1 (x0 = 0) cannot change it.
    let ineq = OwnedLevel { c: vec![1.0, 1.0], l: vec![4.0], u: vec![f64::INFINITY], ..OwnedLevel::default() };
    let s = Stack {
        n: 2,
        lo: vec![-10.0; 2],
        hi: vec![1.5; 2],
        levels: vec![ineq.clone(), eq_level(&[1.0, 0.0], &[0.0])],
        ..Stack::default()
    };
    let (st, x, values, _) = solve(&s, SotSettings::default());
    assert_eq!(st, SotStatus::Solved);
    assert!(close(&x, &[1.5, 1.5], 1e-9) && (values[0] - 1.0).abs() < 1e-9 && (values[1] - 2.25).abs() < 1e-9);

    // Satisfiable inequality task x0 ≥ 1 above x = 0: x = (1, 0).
    let ineq = OwnedLevel { c: vec![1.0, 0.0], l: vec![1.0], u: vec![f64::INFINITY], ..OwnedLevel::default() };
    let s = Stack { n: 2, levels: vec![ineq, eq_level(&[1.0, 0.0, 0.0, 1.0], &[0.0, 0.0])], ..Stack::default() };
    let (st, x, values, _) = solve(&s, SotSettings::default());
    assert_eq!(st, SotStatus::Solved);
    assert!(close(&x, &[1.0, 0.0], 1e-9) && values[0] < 1e-18 && (values[1] - 1.0).abs() < 1e-9, "{x:?}");
}

#[test]
fn redundant_and_rank_deficient_tasks() {
    // Level 0 repeats x0 + x1 = 2 three times (one scaled); level 1: x0 = 0
    // and x0 = 0 again; level 2 (x1 = 5) has no freedom left.
    let s = Stack {
        n: 2,
        levels: vec![
            eq_level(&[1.0, 1.0, 1.0, 1.0, 2.0, 2.0], &[2.0, 2.0, 4.0]),
            eq_level(&[1.0, 0.0, 1.0, 0.0], &[0.0, 0.0]),
            eq_level(&[0.0, 1.0], &[5.0]),
        ],
        ..Stack::default()
    };
    let (st, x, values, _) = solve(&s, SotSettings::default());
    assert_eq!(st, SotStatus::Solved);
    assert!(close(&x, &[0.0, 2.0], 1e-12), "{x:?}");
    assert!((values[2] - 9.0).abs() < 1e-10);
    // An all-zero task row and an empty level are harmless.
    let s = Stack {
        n: 2,
        levels: vec![eq_level(&[0.0, 0.0], &[1.0]), OwnedLevel::default(), eq_level(&[1.0, 1.0], &[2.0])],
        ..Stack::default()
    };
    let (st, x, values, _) = solve(&s, SotSettings::default());
    assert_eq!(st, SotStatus::Solved);
    assert!(close(&x, &[1.0, 1.0], 1e-12) && (values[0] - 1.0).abs() < 1e-12, "{x:?}");
}

#[test]
fn minimum_norm_selects_the_unique_point() {
    // x0 + x1 = 2 leaves a line: the minimum-norm point is (1, 1).
    let s = Stack { n: 2, levels: vec![eq_level(&[1.0, 1.0], &[2.0])], ..Stack::default() };
    let (_, x, _, _) = solve(&s, SotSettings::default());
    assert!(close(&x, &[1.0, 1.0], 1e-12), "{x:?}");
    let settings = SotSettings { minimum_norm: false, ..SotSettings::default() };
    let (st, x, values, _) = solve(&s, settings);
    assert_eq!(st, SotStatus::Solved);
    assert!(values[0] < 1e-20 && (x[0] + x[1] - 2.0).abs() < 1e-12);
}

// ---------------------------------------------------------------------------
// (4) Zero allocation per solve.

/// A stack shaped like SoT₁ (thesis §2.3.3): n = 18, feet 12 rows, CoM 2, back 3, posture 18, bounds on all 18.
fn sot1_like(rng: &mut Rng) -> Stack {
    let n = 18;
    let mut s = Stack { n, ..Stack::default() };
    for _ in 0..n {
        s.lo.push(-rng.range(0.5, 3.0));
        s.hi.push(rng.range(0.5, 3.0));
    }
    for rows in [12, 2, 3] {
        s.levels.push(eq_level(
            &random_matrix(rng, rows, n, rows),
            &(0..rows).map(|_| rng.range(-2.0, 2.0)).collect::<Vec<_>>(),
        ));
    }
    let mut eye = vec![0.0; n * n];
    for i in 0..n {
        eye[i * n + i] = 1.0;
    }
    s.levels.push(eq_level(&eye, &(0..n).map(|_| rng.range(-4.0, 4.0)).collect::<Vec<_>>()));
    s
}

#[test]
fn solve_allocates_nothing() {
    let mut rng = Rng::new(77);
    let dims = SotDims { n: 18, max_levels: 4, max_eq_rows: 18, max_ineq_rows: 4, max_hard_rows: 3 };
    let mut solver = HierarchicalSolver::new(dims, SotSettings::default());
    let mut stacks: Vec<Stack> = (0..20).map(|_| sot1_like(&mut rng)).collect();
    while stacks.len() < 60 {
        let s = random_stack(&mut rng);
        if s.levels.iter().all(|l| l.l.len() <= 4 && l.b.len() <= 18) && s.g_lo.len() <= 3 {
            let mut s = s;
            // Pad to n = 18 with zero columns (the same solver serves all).
            let (n0, n) = (s.n, 18);
            let pad = |m: &[f64], rows: usize| {
                let mut out = vec![0.0; rows * n];
                for i in 0..rows {
                    out[i * n..i * n + n0].copy_from_slice(&m[i * n0..(i + 1) * n0]);
                }
                out
            };
            s.g = pad(&s.g, s.g_lo.len());
            for l in &mut s.levels {
                l.a = pad(&l.a, l.b.len());
                l.c = pad(&l.c, l.l.len());
            }
            if !s.lo.is_empty() {
                s.lo.resize(n, -1.0);
                s.hi.resize(n, 1.0);
            }
            s.n = n;
            stacks.push(s);
        }
    }
    let views: Vec<Vec<Level<'_>>> = stacks.iter().map(Stack::views).collect();
    let problems: Vec<StackProblem<'_>> = stacks.iter().zip(&views).map(|(s, v)| s.problem(v)).collect();
    let mut with_ineq = 0;
    let before = allocations();
    for p in &problems {
        let st = solver.solve(p);
        assert!(matches!(st, SotStatus::Solved | SotStatus::ProximalLimit), "{st:?}");
        with_ineq += usize::from(p.levels.iter().any(|l| l.ineq_rows() > 0));
    }
    let after = allocations();
    assert_eq!(after - before, 0, "{} allocations in {} solves", after - before, problems.len());
    assert!(with_ineq > 5);
}

// ---------------------------------------------------------------------------
// (5) Bad input, infeasibility and bounded work never panic.

#[test]
fn nan_and_bad_sizes_are_invalid_input() {
    let base = Stack {
        n: 2,
        lo: vec![-1.0; 2],
        hi: vec![1.0; 2],
        g: vec![1.0, 1.0],
        g_lo: vec![-1.0],
        g_hi: vec![1.0],
        levels: vec![
            eq_level(&[1.0, 0.0], &[0.5]),
            OwnedLevel { c: vec![0.0, 1.0], l: vec![0.0], u: vec![1.0], ..OwnedLevel::default() },
        ],
    };
    let mut solver = HierarchicalSolver::new(base.dims(), SotSettings::default());
    let check = |s: &Stack, solver: &mut HierarchicalSolver, want: SotStatus| {
        let v = s.views();
        assert_eq!(solver.solve(&s.problem(&v)), want, "{s:?}");
        assert_eq!(solver.info().status, want);
    };
    check(&base, &mut solver, SotStatus::Solved);
    const NAN: f64 = f64::NAN;
    type Edit = Box<dyn Fn(&mut Stack)>;
    let edits: Vec<Edit> = vec![
        Box::new(|s| s.levels[0].a[1] = NAN),
        Box::new(|s| s.levels[0].b[0] = NAN),
        Box::new(|s| s.levels[0].a[0] = f64::INFINITY),
        Box::new(|s| s.levels[1].c[0] = NAN),
        Box::new(|s| s.levels[1].l[0] = NAN),
        Box::new(|s| s.levels[1].u[0] = NAN),
        Box::new(|s| s.levels[1].l[0] = 2.0), // l > u
        Box::new(|s| s.lo[0] = NAN),
        Box::new(|s| s.hi[1] = NAN),
        Box::new(|s| s.lo[1] = f64::INFINITY),
        Box::new(|s| s.g[0] = NAN),
        Box::new(|s| s.g_hi[0] = NAN),
        Box::new(|s| s.n = 3),
        Box::new(|s| s.lo.push(0.0)),
        Box::new(|s| s.levels[0].b.push(0.0)),
        Box::new(|s| s.levels[1].u.push(0.0)),
        Box::new(|s| s.levels.push(eq_level(&[1.0, 1.0], &[0.0]))), // too many levels
    ];
    for edit in &edits {
        let mut s = base.clone();
        edit(&mut s);
        check(&s, &mut solver, SotStatus::InvalidInput);
        // The solver recovers on the next good problem.
        check(&base, &mut solver, SotStatus::Solved);
    }
    assert!(solver.solution().iter().all(|v| v.is_finite()));
}

#[test]
fn infeasible_hard_constraints_and_iteration_cap() {
    // x0 ≤ −1 (bound) and x0 + x1 ≥ 3 with x1 ≤ 1 (row): empty.
    let s = Stack {
        n: 2,
        lo: vec![-5.0, -5.0],
        hi: vec![-1.0, 1.0],
        g: vec![1.0, 1.0],
        g_lo: vec![3.0],
        g_hi: vec![f64::INFINITY],
        levels: vec![eq_level(&[1.0, 0.0], &[0.0])],
    };
    let (st, x, _, _) = solve(&s, SotSettings::default());
    assert_eq!(st, SotStatus::Infeasible);
    assert!(x.iter().all(|v| v.is_finite()));
    // Crossed bounds.
    let mut c = s.clone();
    c.lo[0] = 0.0;
    assert_eq!(solve(&c, SotSettings::default()).0, SotStatus::Infeasible);
    // Infeasible with no task at all.
    let mut e = s.clone();
    e.levels.clear();
    assert_eq!(solve(&e, SotSettings::default()).0, SotStatus::Infeasible);

    // One active-set change allowed, many bounds active: MaxIterations.
    let mut rng = Rng::new(3);
    let stack = sot1_like(&mut rng);
    let mut tight = stack.clone();
    for v in tight.lo.iter_mut().chain(tight.hi.iter_mut()) {
        *v *= 0.01;
    }
    let settings =
        SotSettings { qp: QpSettings { max_iter: 1, ..SotSettings::default().qp }, ..SotSettings::default() };
    let levels = tight.views();
    let mut solver = HierarchicalSolver::new(tight.dims(), settings);
    assert_eq!(solver.solve(&tight.problem(&levels)), SotStatus::MaxIterations);
    assert!(solver.info().max_qp_iterations <= 2);
    // Proximal iterations are bounded too.
    let settings = SotSettings {
        max_proximal_iterations: 1,
        proximal_tol: 0.0,
        pseudo_inverse_first: false,
        ..SotSettings::default()
    };
    let levels = stack.views();
    let mut solver = HierarchicalSolver::new(stack.dims(), settings);
    assert_eq!(solver.solve(&stack.problem(&levels)), SotStatus::ProximalLimit);
    assert!(solver.info().proximal_iterations <= stack.levels.len());
}

/// The pseudo-inverse recursion (2.35)–(2.37) against the cascade of QPs it stands in for, on
/// SoT₁-shaped stacks with a redundant level (4 rows of rank 2, inconsistent: a least-squares
/// level): where its point meets the bounds it is taken, solves no QP and agrees with the QPs;
/// where the bounds matter, the QPs solve the stack exactly as with the recursion turned off,
/// and the recursion's point (the stack without bounds) does cross a bound.
#[test]
fn pseudo_inverse_recursion_matches_the_qp_cascade() {
    let mut rng = Rng::new(5);
    let qp_only = SotSettings { pseudo_inverse_first: false, ..SotSettings::default() };
    let (mut taken, mut declined) = (0, 0);
    for trial in 0..120 {
        let mut stack = sot1_like(&mut rng);
        let n = stack.n;
        let redundant = random_matrix(&mut rng, 4, n, 2);
        let rhs: Vec<f64> = (0..4).map(|_| rng.range(-2.0, 2.0)).collect();
        stack.levels.insert(1, eq_level(&redundant, &rhs));
        // Loose bounds every other trial (the recursion's point inside), tight ones otherwise.
        let scale = if trial % 2 == 0 { 1e3 } else { 0.05 };
        for v in stack.lo.iter_mut().chain(stack.hi.iter_mut()) {
            *v *= scale;
        }
        let (st, x, values, optima) = solve(&stack, SotSettings::default());
        let info = last_info();
        let (st_q, x_q, values_q, _) = solve(&stack, qp_only);
        assert!(!last_info().pseudo_inverse);
        if info.pseudo_inverse {
            taken += 1;
            assert_eq!((st, st_q), (SotStatus::Solved, SotStatus::Solved), "{info:?}");
            assert_eq!(info.qp_solves, 0);
            assert_eq!(info.levels_solved, stack.levels.len());
            let d: Vec<f64> = x.iter().zip(&x_q).map(|(a, b)| a - b).collect();
            assert!(norm(&d) <= 1e-8 * (1.0 + norm(&x_q)), "trial {trial}: |x - x_qp| = {:e}", norm(&d));
            for (k, (v, w)) in values.iter().zip(&values_q).enumerate() {
                // The QPs' proximal iterations stop within `proximal_tol` of the level's optimum;
                // the recursion's least squares are exact.
                assert!((v - w).abs() <= 1e-6 * (1.0 + w), "trial {trial} level {k}: {v} vs {w}");
                assert!(v - optima[k] <= 1e-10 * (1.0 + v), "a lower level degraded level {k}");
            }
            assert!(x.iter().zip(&stack.lo).zip(&stack.hi).all(|((v, l), h)| l <= v && v <= h));
        } else {
            declined += 1;
            assert_eq!(st, st_q);
            assert_eq!(x, x_q, "trial {trial}: the QP path must be the same as without the recursion");
            let free = Stack { lo: Vec::new(), hi: Vec::new(), ..stack.clone() };
            let (st_free, x_free, _, _) = solve(&free, SotSettings::default());
            assert!(last_info().pseudo_inverse && st_free == SotStatus::Solved);
            assert!(x_free.iter().zip(&stack.lo).zip(&stack.hi).any(|((v, l), h)| v < l || v > h));
        }
    }
    assert!(taken >= 50 && declined >= 50, "taken {taken}, declined {declined}");
}

/// `level_step` (thesis (2.36) with the higher levels' targets at zero, in the basis of the last
/// solve) against the two-level stack it stands for, solved from scratch: levels 0 and 1 of a
/// SoT₁-shaped stack with level 0's right-hand side zeroed, level 1's replaced, no bounds.
#[test]
fn level_step_matches_the_two_level_stack() {
    let mut rng = Rng::new(21);
    for trial in 0..60 {
        let stack = sot1_like(&mut rng);
        let n = stack.n;
        let levels = stack.views();
        let mut solver = HierarchicalSolver::new(stack.dims(), SotSettings::default());
        assert_eq!(solver.solve(&stack.problem(&levels)), SotStatus::Solved);
        let rhs: Vec<f64> = (0..2).map(|_| rng.range(-3.0, 3.0)).collect();
        let com = Level::equalities(&stack.levels[1].a, &rhs);
        let mut step = vec![f64::NAN; n];
        assert!(solver.level_step(1, &com, &mut step));
        let two = Stack {
            lo: Vec::new(),
            hi: Vec::new(),
            levels: vec![eq_level(&stack.levels[0].a, &[0.0; 12]), eq_level(&stack.levels[1].a, &rhs)],
            ..stack.clone()
        };
        let (st, x, _, _) = solve(&two, SotSettings::default());
        assert_eq!(st, SotStatus::Solved);
        let d: Vec<f64> = step.iter().zip(&x).map(|(a, b)| a - b).collect();
        assert!(norm(&d) <= 1e-12 * (1.0 + norm(&x)), "trial {trial}: {:e}", norm(&d));
        // Level 0's rows stay at zero, level 1's reach the new targets (12 + 2 rows, rank 14).
        for i in 0..12 {
            let r: f64 = (0..n).map(|j| stack.levels[0].a[i * n + j] * step[j]).sum();
            assert!(r.abs() < 1e-10, "trial {trial}: feet row {i} moved by {r}");
        }
        for i in 0..2 {
            let r: f64 = (0..n).map(|j| stack.levels[1].a[i * n + j] * step[j]).sum::<f64>() - rhs[i];
            assert!(r.abs() < 1e-10, "trial {trial}: CoM row {i} misses by {r}");
        }
        // Not past a level the solve did not reach, nor with the wrong sizes.
        assert!(!solver.level_step(4, &com, &mut step));
        assert!(!solver.level_step(1, &com, &mut step[..n - 1]));
        let mut bad = stack.clone();
        bad.levels[0].b[0] = f64::NAN;
        let bad_levels = bad.views();
        assert_eq!(solver.solve(&bad.problem(&bad_levels)), SotStatus::InvalidInput);
        assert!(!solver.level_step(0, &com, &mut step));
    }
}

#[test]
fn sot1_shape_default_solves_converge() {
    let mut rng = Rng::new(11);
    for _ in 0..50 {
        let stack = sot1_like(&mut rng);
        let levels = stack.views();
        let mut solver = HierarchicalSolver::new(stack.dims(), SotSettings::default());
        let st = solver.solve(&stack.problem(&levels));
        let info = solver.info();
        assert_eq!(st, SotStatus::Solved, "{info:?}");
        assert_eq!(info.levels_solved, 4);
        assert!(info.max_degradation <= 1e-10, "{info:?}");
        // Feet (12) + CoM (2) + back (3) fix 17 of the 18 directions when no
        // bound is active in them.
        assert!(info.fixed_rank <= 18);
    }
}
