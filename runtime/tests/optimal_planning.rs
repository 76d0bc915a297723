//! Optimal Planning (thesis chapter 4): QP against clarabel, Problem 4.1
//! verdicts, continuous-time feasibility, Theorem 1, Algorithm 1 safety and
//! optimality, bad input, and allocation-free ticks.

use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT, ZeroConeT,
};
use exo_run::lip::{AxisState, Lip, LipState, foh_terminal_weights};
use exo_run::optimal_planning::feasible_set::{
    FeasibilityEvaluator, FeasibilityModel, FeasibleTimesForm, axis_feasible_continuous, classify_theorem1,
    feasible_sets_at, scan_intervals, time_grid,
};
use exo_run::optimal_planning::op_demo::{SyntheticStep, VelocityProfile, bench_op, run_closed_loop};
use exo_run::optimal_planning::{
    BoundaryConditions, Discretization, FeasibilityOracle, FixedTimeOutcome, FixedTimeSolver, FreeFinalTimePlanner,
    Interval, NominalStep, Plan, PlanSource, PlannerSettings, PlanningError, SupportPolygon, WorkBound,
};
use exo_run::qp::{DenseQp, GoldfarbIdnani, QpDims, QpSettings, QpStatus};

mod common;
use common::{Rng, allocations, dense_to_csc};

// ---------------------------------------------------------------------------
// clarabel reference.

struct Reference {
    status: SolverStatus,
    x: Vec<f64>,
    objective: f64,
}

fn clarabel_solve(qp: &DenseQp<'_>, n: usize, ineq_shift: f64) -> Reference {
    let p = qp.eq_rhs.len();
    let m = qp.ineq_rhs.len();
    let h = dense_to_csc(n, n, qp.hessian, true);
    let mut a = Vec::with_capacity((p + m) * n);
    a.extend_from_slice(qp.eq_matrix);
    a.extend_from_slice(qp.ineq_matrix);
    let a = dense_to_csc(p + m, n, &a, false);
    let mut b = qp.eq_rhs.to_vec();
    b.extend(qp.ineq_rhs.iter().map(|v| v + ineq_shift));
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    if p > 0 {
        cones.push(ZeroConeT(p));
    }
    if m > 0 {
        cones.push(NonnegativeConeT(m));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .max_iter(200)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&h, qp.linear, &a, &b, &cones, settings).unwrap();
    solver.solve();
    Reference { status: solver.solution.status, x: solver.solution.x.clone(), objective: solver.solution.obj_val }
}

fn is_solved(s: SolverStatus) -> bool {
    matches!(s, SolverStatus::Solved | SolverStatus::AlmostSolved)
}

fn is_infeasible(s: SolverStatus) -> bool {
    matches!(s, SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible)
}

/// Verdict that does not flip when the inequalities move by ±`delta`.
#[derive(Debug, PartialEq)]
enum Clear {
    Feasible,
    Infeasible,
    Borderline,
}

fn clear_verdict(qp: &DenseQp<'_>, n: usize, delta: f64) -> Clear {
    let tight = clarabel_solve(qp, n, -delta).status;
    let loose = clarabel_solve(qp, n, delta).status;
    if is_solved(tight) && is_solved(loose) {
        Clear::Feasible
    } else if is_infeasible(tight) && is_infeasible(loose) {
        Clear::Infeasible
    } else {
        Clear::Borderline
    }
}

struct Outcome {
    agree: usize,
    feasible: usize,
    infeasible: usize,
    borderline: usize,
}

/// Checks GI against clarabel on one instance; panics on disagreement.
fn compare_instance(qp: &DenseQp<'_>, n: usize, gi: &mut GoldfarbIdnani, what: &str, out: &mut Outcome) {
    let clear = clear_verdict(qp, n, 1e-7);
    let st = gi.solve_problem(qp);
    match clear {
        Clear::Borderline => out.borderline += 1,
        Clear::Feasible => {
            assert_eq!(st, QpStatus::Solved, "{what}: GI says {st:?}, clarabel feasible");
            let r = clarabel_solve(qp, n, 0.0);
            assert!(is_solved(r.status), "{what}: clarabel {:?}", r.status);
            let f = gi.info().objective;
            assert!(
                (f - r.objective).abs() <= 1e-6 * (1.0 + f.abs()),
                "{what}: objective GI {f} vs clarabel {}",
                r.objective
            );
            let dx = gi.solution().iter().zip(&r.x).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            let scale = 1.0 + r.x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(dx <= 1e-4 * scale, "{what}: |x_GI - x_clarabel| = {dx}");
            // GI's own point is feasible.
            assert!(gi.info().max_violation <= 1e-8, "{what}: violation {}", gi.info().max_violation);
            for k in 0..qp.eq_rhs.len() {
                let row = &qp.eq_matrix[k * n..(k + 1) * n];
                let r: f64 = row.iter().zip(gi.solution()).map(|(a, x)| a * x).sum::<f64>() - qp.eq_rhs[k];
                assert!(r.abs() <= 1e-8, "{what}: equality residual {r}");
            }
            out.feasible += 1;
            out.agree += 1;
        }
        Clear::Infeasible => {
            assert!(
                matches!(st, QpStatus::Infeasible | QpStatus::DependentEqualities),
                "{what}: GI says {st:?}, clarabel infeasible"
            );
            out.infeasible += 1;
            out.agree += 1;
        }
    }
}

/// Goldfarb–Idnani against clarabel on random dense QPs: same verdict, same
/// optimum (objective and point) on every instance whose verdict is not
/// borderline (i.e. does not flip when the inequalities move by ±1e-7).
#[test]
fn goldfarb_idnani_matches_clarabel_on_random_qps() {
    let mut rng = Rng::new(1);
    let mut out = Outcome { agree: 0, feasible: 0, infeasible: 0, borderline: 0 };
    let instances = 2000;
    for it in 0..instances {
        let n = rng.int(1, 10);
        let p = rng.int(0, 2.min(n));
        let m = rng.int(0, 16);
        // H = MᵀM + μI.
        let mm: Vec<f64> = (0..n * n).map(|_| rng.range(-1.0, 1.0)).collect();
        let mu = rng.range(1e-2, 1.0);
        let mut h = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                h[i * n + j] =
                    (0..n).map(|k| mm[k * n + i] * mm[k * n + j]).sum::<f64>() + if i == j { mu } else { 0.0 };
            }
        }
        let q: Vec<f64> = (0..n).map(|_| rng.range(-2.0, 2.0)).collect();
        let aeq: Vec<f64> = (0..p * n).map(|_| rng.range(-1.0, 1.0)).collect();
        let beq: Vec<f64> = (0..p).map(|_| rng.range(-1.0, 1.0)).collect();
        let ain: Vec<f64> = (0..m * n).map(|_| rng.range(-1.0, 1.0)).collect();
        // Offsets around 0: a mix of feasible and infeasible systems.
        let bin: Vec<f64> = (0..m).map(|_| rng.range(-0.6, 1.0)).collect();
        let qp = DenseQp { hessian: &h, linear: &q, eq_matrix: &aeq, eq_rhs: &beq, ineq_matrix: &ain, ineq_rhs: &bin };
        let mut gi = GoldfarbIdnani::new(QpDims { n, n_eq: p, n_ineq: m }, QpSettings::default());
        compare_instance(&qp, n, &mut gi, &format!("random instance {it}"), &mut out);
    }
    assert!(out.borderline * 50 < instances, "too many borderline instances: {}", out.borderline);
    assert!(out.feasible > instances / 5 && out.infeasible > instances / 10, "{} / {}", out.feasible, out.infeasible);
}

/// Builds the Problem 4.1 QP of one axis independently of `FixedTimeSolver`.
struct AxisQp {
    n: usize,
    h: Vec<f64>,
    q: Vec<f64>,
    aeq: Vec<f64>,
    beq: Vec<f64>,
    ain: Vec<f64>,
    bin: Vec<f64>,
}

fn axis_qp(omega: f64, fractions: &[f64], bounds: Interval, x0: AxisState, xf: AxisState, horizon: f64) -> AxisQp {
    let pieces = fractions.len();
    let n = 2 * pieces;
    let mut h = vec![0.0; n * n];
    let mut aeq = vec![0.0; 2 * n];
    let mut t = 0.0;
    for (k, f) in fractions.iter().enumerate() {
        let (i, j) = (2 * k, 2 * k + 1);
        h[i * n + i] = f / 3.0;
        h[j * n + j] = f / 3.0;
        h[i * n + j] = f / 6.0;
        h[j * n + i] = f / 6.0;
        let tb = if k + 1 == pieces { horizon } else { t + horizon * f };
        let w = foh_terminal_weights(omega, t, tb, horizon);
        aeq[i] = w[0][0];
        aeq[j] = w[0][1];
        aeq[n + i] = w[1][0];
        aeq[n + j] = w[1][1];
        t = tb;
    }
    let (d0, df) = (x0.to_diagonal(omega), xf.to_diagonal(omega));
    let e = (-omega * horizon).exp();
    let beq = vec![d0[0] - e * df[0], e * d0[1] - df[1]];
    let mut ain = vec![0.0; 2 * n * n];
    let mut bin = vec![0.0; 2 * n];
    for i in 0..n {
        ain[(2 * i) * n + i] = 1.0;
        bin[2 * i] = bounds.hi;
        ain[(2 * i + 1) * n + i] = -1.0;
        bin[2 * i + 1] = -bounds.lo;
    }
    AxisQp { n, h, q: vec![0.0; n], aeq, beq, ain, bin }
}

fn random_axis_bc(rng: &mut Rng) -> (AxisState, AxisState) {
    (
        AxisState::new(rng.range(-0.15, 0.15), rng.range(-0.6, 0.6)),
        AxisState::new(rng.range(-0.15, 0.15), rng.range(-0.6, 0.6)),
    )
}

/// Problem 4.1 (per axis, P = 4): GI vs clarabel (verdict and optimum), and
/// the closed-form feasibility test of `FixedTimeSolver` gives the same
/// verdict, on random boundary conditions and durations.
#[test]
fn problem_4_1_qp_and_feasibility_test_match_clarabel() {
    let mut rng = Rng::new(2);
    let omega = 3.4;
    let disc = Discretization::graded(4).unwrap();
    let bounds = Interval::new(-0.05, 0.1).unwrap();
    let polygon = SupportPolygon { x: bounds, y: bounds };
    let mut solver = FixedTimeSolver::new(omega, polygon, disc, 0.0, QpSettings::default()).unwrap();
    let mut out = Outcome { agree: 0, feasible: 0, infeasible: 0, borderline: 0 };
    let instances = 1500;
    for it in 0..instances {
        let (x0, xf) = random_axis_bc(&mut rng);
        let horizon = rng.range(0.05, 3.0);
        let a = axis_qp(omega, disc.fractions(), bounds, x0, xf, horizon);
        let qp = DenseQp {
            hessian: &a.h,
            linear: &a.q,
            eq_matrix: &a.aeq,
            eq_rhs: &a.beq,
            ineq_matrix: &a.ain,
            ineq_rhs: &a.bin,
        };
        let mut gi = GoldfarbIdnani::new(QpDims { n: a.n, n_eq: 2, n_ineq: 2 * a.n }, QpSettings::default());
        let clear = clear_verdict(&qp, a.n, 1e-7);
        compare_instance(&qp, a.n, &mut gi, &format!("Problem 4.1 instance {it}"), &mut out);
        let bc = BoundaryConditions { initial: LipState::new(x0, x0), terminal: LipState::new(xf, xf) };
        let closed_form = solver.is_axis_feasible(&bc, horizon, 0);
        match clear {
            Clear::Feasible => assert!(closed_form, "instance {it}: closed form says infeasible"),
            Clear::Infeasible => assert!(!closed_form, "instance {it}: closed form says feasible"),
            Clear::Borderline => {}
        }
        // The solver's own QP gives the same optimum as the independent one.
        if clear == Clear::Feasible {
            assert_eq!(solver.solve_axis(&bc, horizon, 0), QpStatus::Solved);
            let d = solver.qp().solution().iter().zip(gi.solution()).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(d < 1e-9, "instance {it}: solver QP differs by {d}");
        }
    }
    assert!(out.borderline * 50 < instances, "borderline {}", out.borderline);
    assert!(out.feasible > instances / 10 && out.infeasible > instances / 10, "{} / {}", out.feasible, out.infeasible);
}

/// A solved Problem 4.1 meets the LIP dynamics, the CoP bounds and the
/// terminal constraint (residuals of the exact integration).
#[test]
fn problem_4_1_solutions_meet_constraints() {
    let mut rng = Rng::new(3);
    let omega = 3.2;
    let polygon = SupportPolygon { x: Interval::new(-0.08, 0.15).unwrap(), y: Interval::new(-0.05, 0.05).unwrap() };
    let mut solver =
        FixedTimeSolver::new(omega, polygon, Discretization::graded(4).unwrap(), 0.0, QpSettings::default()).unwrap();
    let (mut solved, mut infeasible) = (0, 0);
    for _ in 0..2000 {
        let horizon = rng.range(0.05, 2.5);
        let (x0, mut xf) = random_axis_bc(&mut rng);
        let (y0, mut yf) = random_axis_bc(&mut rng);
        if rng.unit() < 0.7 {
            // Terminal states reached by a random admissible input.
            let lip = Lip::new(omega);
            let (mut sx, mut sy) = (x0, y0);
            for _ in 0..6 {
                let h = horizon / 6.0;
                let (bx, by) = (polygon.x, polygon.y);
                sx = lip.step_foh(sx, rng.range(bx.lo, bx.hi), rng.range(bx.lo, bx.hi), h);
                sy = lip.step_foh(sy, rng.range(by.lo, by.hi), rng.range(by.lo, by.hi), h);
            }
            (xf, yf) = (sx, sy);
        }
        let bc = BoundaryConditions { initial: LipState::new(x0, y0), terminal: LipState::new(xf, yf) };
        let mut plan = Plan::empty();
        match solver.solve(&bc, horizon, &mut plan) {
            FixedTimeOutcome::Solved => {
                let r = plan.residuals(omega, &bc, &polygon);
                assert!(r.terminal_error < 1e-8, "terminal error {}", r.terminal_error);
                assert_eq!(r.cop_violation, 0.0);
                assert!((plan.duration() - horizon).abs() < 1e-12);
                solved += 1;
            }
            FixedTimeOutcome::Infeasible { .. } => infeasible += 1,
            other => panic!("unexpected {other:?}"),
        }
    }
    assert!(solved > 100 && infeasible > 100, "{solved} / {infeasible}");
}

// ---------------------------------------------------------------------------
// Continuous-time feasibility and Theorem 1.

/// The exact continuous-time test of Ω_i ≠ ∅ is exact: terminal states
/// reached by bang-bang inputs with one switch (Lemma 2) lie on the
/// boundary — feasible with the full box, infeasible once the box shrinks —
/// and states reached by random admissible inputs are feasible. The
/// discretized problem is an inner approximation of it.
#[test]
fn continuous_feasibility_is_exact_and_contains_the_discretized_set() {
    let mut rng = Rng::new(4);
    let mut fine = FixedTimeSolver::new(
        3.0,
        SupportPolygon { x: Interval::new(-0.05, 0.1).unwrap(), y: Interval::new(-0.05, 0.1).unwrap() },
        Discretization::uniform(15).unwrap(),
        0.0,
        QpSettings::default(),
    )
    .unwrap();
    let mut discrete_feasible = 0;
    for it in 0..3000 {
        let omega = if it % 2 == 0 { 3.0 } else { rng.range(2.0, 5.0) };
        let lip = Lip::new(omega);
        let lo = rng.range(-0.1, 0.0);
        let bounds = Interval::new(lo, lo + rng.range(0.02, 0.2)).unwrap();
        let x0 = AxisState::new(rng.range(-0.1, 0.15), rng.range(-0.4, 0.4));
        let horizon = rng.range(0.05, 2.5);
        // Bang-bang with one switch.
        let tau = rng.range(0.0, horizon);
        let (first, second) = if rng.unit() < 0.5 { (bounds.hi, bounds.lo) } else { (bounds.lo, bounds.hi) };
        let xf = lip.step_foh(lip.step_foh(x0, first, first, tau), second, second, horizon - tau);
        assert!(
            axis_feasible_continuous(omega, bounds, x0, xf, horizon, 1e-9),
            "bang-bang endpoint reported infeasible"
        );
        let shrink = 1e-3 * bounds.width();
        let inner = Interval::new(bounds.lo + shrink, bounds.hi - shrink).unwrap();
        assert!(
            !axis_feasible_continuous(omega, inner, x0, xf, horizon, 0.0),
            "bang-bang endpoint reachable with a smaller box (omega {omega}, T {horizon}, tau {tau})"
        );
        // Random admissible piecewise-constant input: feasible.
        let mut s = x0;
        let pieces = 7;
        for _ in 0..pieces {
            s = lip.step_foh(
                s,
                rng.range(bounds.lo, bounds.hi),
                rng.range(bounds.lo, bounds.hi),
                horizon / pieces as f64,
            );
        }
        assert!(axis_feasible_continuous(omega, bounds, x0, s, horizon, 1e-9));
        // Inner approximation: discretized-feasible ⇒ continuous-feasible.
        if omega == 3.0 {
            let (y0, yf) = random_axis_bc(&mut rng);
            let b = Interval::new(-0.05, 0.1).unwrap();
            let bc = BoundaryConditions { initial: LipState::new(y0, y0), terminal: LipState::new(yf, yf) };
            if fine.is_axis_feasible(&bc, horizon, 0) {
                discrete_feasible += 1;
                assert!(
                    axis_feasible_continuous(3.0, b, y0, yf, horizon, 1e-9),
                    "discretized feasible, continuous not"
                );
            }
        }
    }
    assert!(discrete_feasible > 50, "{discrete_feasible}");
}

fn theorem1_grid(omega: f64) -> Vec<f64> {
    time_grid(12.0 / omega, 3000)
}

fn feasible_times_continuous(
    omega: f64,
    bounds: Interval,
    x0: AxisState,
    xf: AxisState,
    grid: &[f64],
) -> Vec<(f64, f64)> {
    scan_intervals(grid, |t| axis_feasible_continuous(omega, bounds, x0, xf, t, 0.0))
}

/// Theorem 1, numerically: on many random boundary conditions the set of
/// feasible times is empty, one interval, or `[T_min, A] ∪ [B, +∞[`. Also
/// Lemma 4's bound: with the initial DCM outside `[u_m, u_M]`, 𝕋 is bounded
/// by `(x₁⁰ − x₁ᶠ)/(ω ε)`.
#[test]
fn theorem_1_holds_on_random_boundary_conditions() {
    let mut rng = Rng::new(5);
    let mut counts = [0usize; 4];
    for it in 0..1500 {
        let omega = rng.range(2.0, 5.0);
        let lo = rng.range(-0.1, 0.0);
        let bounds = Interval::new(lo, lo + rng.range(0.03, 0.2)).unwrap();
        let (x0, xf) = random_axis_bc(&mut rng);
        let grid = theorem1_grid(omega);
        let end = *grid.last().unwrap();
        let iv = feasible_times_continuous(omega, bounds, x0, xf, &grid);
        let form = classify_theorem1(&iv, end).unwrap_or_else(|e| panic!("instance {it}: {e}"));
        counts[match form {
            FeasibleTimesForm::Empty => 0,
            FeasibleTimesForm::Bounded { .. } => 1,
            FeasibleTimesForm::Unbounded { .. } => 2,
            FeasibleTimesForm::TwoIntervals { .. } => 3,
        }] += 1;
        // Lemma 4 (x⁰ outside R₂₅₈): x₁ drifts monotonically.
        let d0 = x0.to_diagonal(omega);
        let df = xf.to_diagonal(omega);
        let eps = if d0[0] < bounds.lo {
            bounds.lo - d0[0]
        } else if d0[0] > bounds.hi {
            d0[0] - bounds.hi
        } else {
            0.0
        };
        if eps > 0.0 {
            let bound = (d0[0] - df[0]).abs() / (omega * eps);
            if let Some(last) = iv.last() {
                assert!(
                    last.1 <= bound + end / 3000.0 + 1e-9,
                    "instance {it}: sup T {} > Lemma 4 bound {bound}",
                    last.1
                );
            }
        }
    }
    // The sampling exercises the empty, bounded and unbounded cases.
    assert!(counts[0] > 0 && counts[1] > 0 && counts[2] > 0, "{counts:?}");
}

/// The two-interval case of Theorem 1 exists and has the stated form:
/// boundary conditions sampled in 𝒥⁺ (Appendix A.5) give
/// `[T_min, A] ∪ [B, +∞[`, and never anything else.
#[test]
fn theorem_1_two_interval_case_from_j_plus() {
    let mut rng = Rng::new(6);
    let (mut two, mut tried) = (0, 0);
    for _ in 0..4000 {
        let omega = rng.range(2.0, 5.0);
        let lip = Lip::new(omega);
        let (um, u_big) = (rng.range(-0.1, 0.0), rng.range(0.02, 0.12));
        let bounds = Interval::new(um, u_big).unwrap();
        // x_D, x_d on D ∩ R5 (x₂ = −x₁, u_m < x₁ < u_M), x_d1 > x_D1.
        let a = rng.range(um, u_big);
        let b = rng.range(um, u_big);
        let (xd_1, xdd_1) = (a.min(b), a.max(b));
        let x_cap_d = [xd_1, -xd_1];
        let x_d = [xdd_1, -xdd_1];
        let (t_cap_d, t_d) = (rng.range(0.01, 1.5) / omega, rng.range(0.01, 1.5) / omega);
        let xf_diag = lip.step_zoh_diagonal(x_cap_d, um, t_cap_d);
        let x0_diag = lip.step_zoh_diagonal(x_d, u_big, -t_d);
        // x⁰ ∈ R₂₅ ∩ D⁺, xᶠ ∈ R₅₆ ∩ D⁺.
        let in_d_plus = |x: [f64; 2]| x[1] > -x[0];
        let r25 = |x: [f64; 2]| x[0] > um && x[0] < u_big && x[1] > -u_big;
        let r56 = |x: [f64; 2]| x[0] > um && x[1] > -u_big && x[1] < -um;
        if !(in_d_plus(x0_diag) && in_d_plus(xf_diag) && r25(x0_diag) && r56(xf_diag)) {
            continue;
        }
        tried += 1;
        let x0 = AxisState::from_diagonal(x0_diag, omega);
        let xf = AxisState::from_diagonal(xf_diag, omega);
        let grid = theorem1_grid(omega);
        let iv = feasible_times_continuous(omega, bounds, x0, xf, &grid);
        match classify_theorem1(&iv, *grid.last().unwrap()) {
            Ok(FeasibleTimesForm::TwoIntervals { .. }) => two += 1,
            Ok(_) => {}
            Err(e) => panic!("{e}"),
        }
    }
    assert!(tried > 100, "{tried}");
    assert!(two > 0, "no two-interval case found among {tried} samples of J+");
}

// ---------------------------------------------------------------------------
// Algorithm 1.

fn synthetic() -> SyntheticStep {
    SyntheticStep::default()
}

/// Random, abrupt and partly invalid target velocities: whatever the input,
/// every tick leaves a plan that meets the LIP dynamics, the CoP bounds and
/// the terminal constraint, the outputs stay consistent, and the step ends
/// on the terminal state.
#[test]
fn planner_always_keeps_a_safe_plan() {
    let mut rng = Rng::new(7);
    let syn = synthetic();
    let step = syn.nominal_step();
    let nominal_velocity = step.path_length / step.duration;
    let mut sources = [0usize; 4];
    for run in 0..12 {
        let mut planner = FreeFinalTimePlanner::new(step, PlannerSettings::default()).unwrap();
        let mut sigma_prev = 0.0;
        let mut level = 1.0;
        let mut ticks = 0;
        while !planner.is_finished() {
            if rng.unit() < 0.01 {
                level = rng.range(0.0, 2.5);
            }
            let v = match run % 4 {
                0 => level * nominal_velocity,
                1 => (level + rng.range(-0.5, 0.5)) * nominal_velocity,
                2 if rng.unit() < 0.05 => f64::NAN,
                2 => rng.range(-1.0, 3.0) * nominal_velocity,
                _ => VelocityProfile::figure_4_6().eta_dot(planner.elapsed()) * nominal_velocity * level,
            };
            let out = planner.tick(v).expect("tick before the end of the step");
            ticks += 1;
            sources[match out.source {
                PlanSource::Target => 0,
                PlanSource::Bisection => 1,
                PlanSource::PreviousPlan => 2,
                PlanSource::Committed => 3,
            }] += 1;
            assert_eq!(out.target_valid, v.is_finite());
            // CoP output inside the polygon.
            assert!(step.polygon.x.violation(out.cop[0]) == 0.0 && step.polygon.y.violation(out.cop[1]) == 0.0);
            assert!(out.optimal_time > 0.0 && out.optimal_time <= 4.0 + 1e-9);
            assert!(out.sigma >= sigma_prev && out.sigma <= step.path_length);
            sigma_prev = out.sigma;
            assert_eq!(out.state, planner.state());
            if !planner.is_finished() {
                let bc = planner.boundary();
                let r = planner.plan().residuals(step.omega, &bc, &step.polygon);
                assert!(
                    r.terminal_error < 1e-8,
                    "run {run} tick {ticks}: terminal error {} (T = {}, {:?})",
                    r.terminal_error,
                    planner.remaining_time(),
                    out.source
                );
                assert_eq!(r.cop_violation, 0.0);
                assert!((planner.remaining_time() - (out.optimal_time - 1e-3)).abs() < 1e-9, "(4.11)");
            }
            assert!(ticks < 20_000, "the step never ends");
        }
        let end = planner.state();
        for (a, b) in [
            (end.x.pos, step.terminal.x.pos),
            (end.x.vel, step.terminal.x.vel),
            (end.y.pos, step.terminal.y.pos),
            (end.y.vel, step.terminal.y.vel),
        ] {
            assert!((a - b).abs() < 1e-8, "final state {end:?} vs {:?}", step.terminal);
        }
        assert_eq!(planner.sigma(), step.path_length);
        assert_eq!(planner.tick(nominal_velocity), Err(PlanningError::StepFinished));
    }
    assert!(sources[0] > 0 && sources[1] > 0, "{sources:?}");
}

/// Bisection optimality (§4.2.2): when the discretized 𝕋 is one interval
/// containing T⁰, T^opt is the projection of Tᵗ onto it, up to the
/// bisection resolution and the search grid.
#[test]
fn bisection_finds_the_projection_onto_the_feasible_interval() {
    let syn = synthetic();
    let step = syn.nominal_step();
    let settings = PlannerSettings::default();
    let mut evaluator = FeasibilityEvaluator::new(
        step.omega,
        step.polygon,
        FeasibilityModel::Discretized(Discretization::graded(4).unwrap()),
    )
    .unwrap();
    let grid = time_grid(4.0, 4000);
    let dgrid = grid[1] - grid[0];
    let mut planner = FreeFinalTimePlanner::new(step, settings).unwrap();
    let nominal_velocity = step.path_length / step.duration;
    let targets: [f64; 6] = [0.3, 0.6, 1.0, 1.6, 2.5, 4.0];
    let (mut checked, mut projected) = (0, 0);
    let mut k = 0usize;
    while !planner.is_finished() && planner.remaining_time() > 0.05 {
        if k.is_multiple_of(25) {
            let t0 = planner.remaining_time();
            let sets = feasible_sets_at(&mut evaluator, planner.state(), step.terminal, &grid);
            let both = &sets[2];
            let single = both.len() == 1 && both[0].0 - dgrid <= t0 && t0 <= both[0].1 + dgrid;
            if single {
                for &tt in &targets {
                    let (lo, hi) = both[0];
                    let expected = tt.clamp(lo, hi);
                    let mut probe = planner.clone();
                    let out = probe.tick_with_target_time(tt).unwrap();
                    let resolution = (tt - t0).abs() / 1024.0 + 2.0 * dgrid + 1e-6;
                    assert!(
                        (out.optimal_time - expected).abs() <= resolution,
                        "t = {:.3}: T0 {t0:.4}, target {tt}, set [{lo:.4}, {hi:.4}], T_opt {:.5}",
                        planner.elapsed(),
                        out.optimal_time
                    );
                    checked += 1;
                    if expected != tt {
                        projected += 1;
                    }
                }
            }
        }
        let v = VelocityProfile::figure_4_2().eta_dot(planner.elapsed()) * nominal_velocity;
        planner.tick(v).unwrap();
        k += 1;
    }
    assert!(checked > 100 && projected > 20, "{checked} / {projected}");
}

/// The closed-form feasibility oracle and a full QP per bisection step (as
/// in the thesis) give the same T^opt from the same states.
#[test]
fn zonotope_and_qp_oracles_agree() {
    let syn = synthetic();
    let step = syn.nominal_step();
    let nominal_velocity = step.path_length / step.duration;
    let mut planner = FreeFinalTimePlanner::new(step, PlannerSettings::default()).unwrap();
    let (mut compared, mut differ) = (0, 0);
    while !planner.is_finished() {
        let v = VelocityProfile::figure_4_6().eta_dot(planner.elapsed()) * nominal_velocity;
        let mut a = planner.clone();
        let mut b = planner.clone();
        b.set_oracle(FeasibilityOracle::Qp);
        let (oa, ob) = (a.tick(v).unwrap(), b.tick(v).unwrap());
        compared += 1;
        if (oa.optimal_time - ob.optimal_time).abs() > 1e-6 {
            differ += 1;
        }
        planner.tick(v).unwrap();
    }
    assert!(compared > 500);
    assert!(differ * 200 <= compared, "{differ} of {compared} ticks differ");
}

/// The start-of-exercise check (§4.1.1) and input validation.
#[test]
fn set_up_rejects_infeasible_or_invalid_steps() {
    let step = synthetic().nominal_step();
    assert!(FreeFinalTimePlanner::new(step, PlannerSettings::default()).is_ok());
    // Terminal state unreachable in T_nom (CoM 1 m away).
    let mut far = step;
    far.terminal.x.pos += 1.0;
    assert_eq!(
        FreeFinalTimePlanner::new(far, PlannerSettings::default()).err(),
        Some(PlanningError::NominalStepInfeasible { duration: step.duration })
    );
    let mut bad = step;
    bad.omega = f64::NAN;
    assert!(matches!(FreeFinalTimePlanner::new(bad, PlannerSettings::default()), Err(PlanningError::InvalidInput(_))));
    let mut bad = step;
    bad.initial.y.vel = f64::INFINITY;
    assert!(matches!(FreeFinalTimePlanner::new(bad, PlannerSettings::default()), Err(PlanningError::InvalidInput(_))));
    let mut bad = step;
    bad.polygon.x = Interval { lo: 0.1, hi: -0.1 };
    assert!(matches!(FreeFinalTimePlanner::new(bad, PlannerSettings::default()), Err(PlanningError::InvalidInput(_))));
    let bad_settings = PlannerSettings { dt: 0.0, ..PlannerSettings::default() };
    assert!(FreeFinalTimePlanner::new(step, bad_settings).is_err());
    let bad_settings = PlannerSettings { interior_nodes: 100, ..PlannerSettings::default() };
    assert!(FreeFinalTimePlanner::new(step, bad_settings).is_err());
    // NaN horizon / state into Problem 4.1: a status, no panic.
    let mut solver =
        FixedTimeSolver::new(step.omega, step.polygon, Discretization::graded(4).unwrap(), 0.0, QpSettings::default())
            .unwrap();
    let mut plan = Plan::empty();
    assert_eq!(solver.solve(&step.boundary(), f64::NAN, &mut plan), FixedTimeOutcome::InvalidInput);
    assert!(!solver.is_feasible(&step.boundary(), -1.0));
    let mut nan_bc = step.boundary();
    nan_bc.initial.x.pos = f64::NAN;
    assert_eq!(solver.solve(&nan_bc, 1.0, &mut plan), FixedTimeOutcome::InvalidInput);
    // Target time NaN / negative: committed plan, flagged.
    let mut planner = FreeFinalTimePlanner::new(step, PlannerSettings::default()).unwrap();
    for t in [f64::NAN, -1.0, 0.0, f64::INFINITY] {
        let out = planner.tick_with_target_time(t).unwrap();
        assert!(!out.target_valid);
        assert_eq!(out.source, PlanSource::Committed);
    }
    let n = NominalStep { ..step };
    assert!(n.validate().is_ok());
}

/// Every tick after set-up allocates nothing (counting global allocator),
/// including ticks that bisect and ticks with invalid input.
#[test]
fn ticks_do_not_allocate() {
    let syn = synthetic();
    let step = syn.nominal_step();
    let nominal_velocity = step.path_length / step.duration;
    for oracle in [FeasibilityOracle::Zonotope, FeasibilityOracle::Qp] {
        let settings = PlannerSettings { oracle, ..PlannerSettings::default() };
        let mut planner = FreeFinalTimePlanner::new(step, settings).unwrap();
        let mut bisected = 0;
        let mut k = 0usize;
        let before = allocations();
        while !planner.is_finished() {
            let v = if k.is_multiple_of(97) {
                f64::NAN
            } else {
                VelocityProfile::figure_4_6().eta_dot(planner.elapsed()) * nominal_velocity
            };
            if let Ok(out) = planner.tick(v)
                && out.source == PlanSource::Bisection
            {
                bisected += 1;
            }
            k += 1;
        }
        let after = allocations();
        assert_eq!(after - before, 0, "{oracle:?}: {} allocations in {k} ticks", after - before);
        assert!(bisected > 10);
    }
}

/// The LIP-only demos (Figures 4.6 and 4.2) run to the end with the CoP in
/// the polygon and the terminal constraint met, and the planner intervenes
/// (T^opt ≠ Tᵗ) on some ticks and not on others.
#[test]
fn demo_runs_reproduce_the_figures_qualitatively() {
    for profile in [VelocityProfile::figure_4_6(), VelocityProfile::figure_4_2()] {
        let run = run_closed_loop(&synthetic(), profile, PlannerSettings::default(), 50).unwrap();
        assert!(run.max_terminal_error < 1e-8 && run.max_cop_violation == 0.0);
        let followed = run.rows.iter().filter(|r| r.source == PlanSource::Target).count();
        let filtered = run.rows.iter().filter(|r| (r.eta_opt - r.eta_target).abs() > 0.05).count();
        assert!(followed > run.rows.len() / 2, "{profile:?}: target followed on {followed} ticks");
        assert!(filtered > 10, "{profile:?}: the planner never intervened");
        // The first ticks follow the target exactly (the patient's intent).
        assert!((run.rows[5].eta_opt - run.rows[5].eta_target).abs() < 1e-6);
        assert!(!run.feasible.is_empty());
    }
}

/// `bench op` (no timing asserted): one record per tick of both thesis steps
/// and of the stress steps, the work of every tick within the a-priori bound
/// (N + 2 tests, 3 QPs, 3 · 2 · cap iterations), and the reported slowest
/// and heaviest ticks are those of the records.
#[test]
fn bench_records_every_tick_within_the_work_bound() {
    let settings = PlannerSettings::default();
    assert_eq!(settings.qp_iteration_cap(), 40, "4 (2P + 2) at P = 4");
    let step = synthetic().nominal_step();
    let r = bench_op(&step, settings, 1, 2).unwrap();
    let thesis_ticks: usize = [VelocityProfile::figure_4_6(), VelocityProfile::figure_4_2()]
        .into_iter()
        .map(|p| run_closed_loop(&synthetic(), p, settings, 0).unwrap().rows.len())
        .sum();
    assert_eq!(r.thesis.per_tick.ticks, thesis_ticks);
    assert_eq!(r.thesis.raw.ticks, thesis_ticks);
    let stress = r.stress.expect("two stress steps");
    assert_eq!(r.ticks.len(), thesis_ticks + stress.per_tick.ticks);
    assert_eq!(r.scenarios.len(), 4);
    let b = WorkBound::for_settings(&settings);
    assert_eq!((b.feasibility_checks, b.qp_solves, b.qp_iterations), (12, 3, 240));
    for t in &r.ticks {
        assert!(t.feasibility_checks <= b.feasibility_checks && t.qp_solves <= b.qp_solves, "{t:?}");
        assert!(t.qp_iterations <= b.qp_iterations && t.min_us.is_finite(), "{t:?}");
    }
    for s in [&r.thesis, &stress] {
        assert_eq!(s.slowest.min_us, s.per_tick.max_us);
        assert_eq!(s.most_work.qp_iterations, s.max_work.2);
    }
    // The heaviest ticks of the thesis steps are bisections with a QP.
    assert_eq!(r.thesis.most_work.source, PlanSource::Bisection);
    assert!(r.thesis.max_work.0 > 10 && r.thesis.max_work.1 == 1);
}

/// A constant CoP residual `r` is the support polygon moved by `−r`: the planner with the
/// residual on the polygon and the planner without one on the moved polygon make the same plans
/// tick after tick (same T^opt, σ, u^opt), and the full-body CoP `u^opt + r` is reported. A
/// varying residual keeps `u^opt + offset` in the polygon at every tick, the plan on the LIP
/// dynamics and its terminal state.
#[test]
fn a_constant_cop_residual_is_the_polygon_moved_the_other_way() {
    let syn = synthetic();
    let step = syn.nominal_step();
    let nominal_velocity = step.path_length / step.duration;
    let r0 = [0.012, -0.006];
    let moved = SupportPolygon {
        x: Interval::new(step.polygon.x.lo - r0[0], step.polygon.x.hi - r0[0]).unwrap(),
        y: Interval::new(step.polygon.y.lo - r0[1], step.polygon.y.hi - r0[1]).unwrap(),
    };
    let mut with = FreeFinalTimePlanner::new(step, PlannerSettings::default()).unwrap();
    with.set_cop_residual(&[r0, r0, r0]).unwrap();
    with.restart(step).unwrap();
    let mut without =
        FreeFinalTimePlanner::new(NominalStep { polygon: moved, ..step }, PlannerSettings::default()).unwrap();
    let profile = VelocityProfile::figure_4_6();
    let mut ticks = 0;
    let mut retimed = 0;
    while !with.is_finished() {
        let v = profile.eta_dot(with.elapsed()) * nominal_velocity;
        let (a, b) = (with.tick(v).unwrap(), without.tick(v).unwrap());
        ticks += 1;
        assert_eq!(a.source, b.source, "tick {ticks}");
        assert!((a.optimal_time - b.optimal_time).abs() < 1e-9, "tick {ticks}: {a:?} vs {b:?}");
        assert!((a.sigma - b.sigma).abs() < 1e-9, "tick {ticks}");
        for (k, r) in r0.iter().enumerate() {
            assert!((a.cop[k] - b.cop[k]).abs() < 1e-8, "tick {ticks}: {a:?} vs {b:?}");
            assert!((a.cop_offset[k] - r).abs() < 1e-8, "tick {ticks}: {a:?}");
        }
        assert_eq!(b.cop_offset, [0.0; 2]);
        retimed += usize::from((a.optimal_time - a.target_time).abs() > 1e-6);
        assert!(ticks < 20_000);
    }
    assert!(without.is_finished());
    assert!(retimed > 0, "the oscillation never reached the edge of the feasible set");

    // A residual along the step: the full-body CoP in the polygon at every tick.
    let mut planner = FreeFinalTimePlanner::new(step, PlannerSettings::default()).unwrap();
    let samples: Vec<[f64; 2]> = (0..41)
        .map(|i| {
            let s = i as f64 / 40.0 * std::f64::consts::TAU;
            [0.015 * s.sin(), 0.008 * (2.0 * s).cos()]
        })
        .collect();
    planner.set_cop_residual(&samples).unwrap();
    planner.restart(step).unwrap();
    let (mut inside, mut ticks, mut worst) = (0, 0, 0.0f64);
    while !planner.is_finished() {
        ticks += 1;
        let v = 1.3 * profile.eta_dot(planner.elapsed()) * nominal_velocity;
        let out = planner.tick(v).unwrap();
        let full = [out.cop[0] + out.cop_offset[0], out.cop[1] + out.cop_offset[1]];
        assert!(step.polygon.x.violation(full[0]) == 0.0 && step.polygon.y.violation(full[1]) == 0.0, "{out:?}");
        let r = planner.cop_residual_at(out.sigma);
        // The plan bounds u + r at its input nodes, where r is sampled: between them the clamp
        // takes off what r's curvature adds (sub-millimetre), more on a plan kept from an
        // earlier tick.
        let clamped = (out.cop_offset[0] - r[0]).abs().max((out.cop_offset[1] - r[1]).abs());
        let fresh = matches!(out.source, PlanSource::Target | PlanSource::Bisection);
        assert!(clamped < if fresh { 1e-4 } else { 1e-3 }, "tick {ticks}: clamped by {clamped} ({:?})", out.source);
        worst = worst.max(clamped);
        inside += usize::from(clamped < 1e-9);
        if !planner.is_finished() {
            let res = planner.plan().residuals(step.omega, &planner.boundary(), &step.polygon);
            assert!(res.terminal_error < 1e-8, "{res:?}");
        }
    }
    // Mostly the residual itself (to 1 nm), and the clamp did act.
    assert!(2 * inside >= ticks && worst > 1e-5, "{inside} of {ticks} ticks unclamped, worst clamp {worst}");
    let end = planner.state();
    assert!((end.x.pos - step.terminal.x.pos).abs() < 1e-8 && (end.y.vel - step.terminal.y.vel).abs() < 1e-8);
    // Bad residuals are refused.
    assert!(planner.set_cop_residual(&[[0.0; 2]]).is_err());
    assert!(planner.set_cop_residual(&[[0.0, f64::NAN], [0.0; 2]]).is_err());
    assert!(planner.set_cop_residual(&vec![[0.0; 2]; 65]).is_err());
}
