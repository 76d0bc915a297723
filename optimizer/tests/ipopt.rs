//! Tests of the Ipopt binding (`exo_opt::ipopt`) on small problems with known solutions.

use exo_opt::ipopt::{
    EvalError, EvalResult, HessianMode, Interrupt, IpoptError, NlpProblem, OptionValue, Settings, SolveStatus, Solver,
    SparsityPattern, StopReason, check_derivatives, check_hessian, solve,
};
use nalgebra::{DMatrix, DVector};

/// Hock–Schittkowski problem 71 (Ipopt's C example).
#[derive(Default)]
struct Hs071 {
    /// Provide the exact Hessian.
    hessian: bool,
    /// Corrupt one Jacobian value (for the derivative checker).
    jacobian_bug: bool,
    /// Omit one Jacobian entry from the structure.
    missing_entry: bool,
    /// Start from this point and these multipliers (λ, z_l, z_u) instead of Ipopt's example's.
    start: Option<Start>,
}

type Start = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

impl NlpProblem for Hs071 {
    fn n(&self) -> usize {
        4
    }
    fn m(&self) -> usize {
        2
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        x_l.fill(1.0);
        x_u.fill(5.0);
        g_l[0] = 25.0;
        g_u[0] = f64::INFINITY;
        g_l[1] = 40.0;
        g_u[1] = 40.0;
    }
    fn initial_point(&self, x: &mut [f64]) {
        match &self.start {
            Some((x0, ..)) => x.copy_from_slice(x0),
            None => x.copy_from_slice(&[1.0, 5.0, 5.0, 1.0]),
        }
    }
    fn initial_multipliers(&self, lambda: &mut [f64], z_l: &mut [f64], z_u: &mut [f64]) -> bool {
        let Some((_, l, zl, zu)) = &self.start else { return false };
        lambda.copy_from_slice(l);
        z_l.copy_from_slice(zl);
        z_u.copy_from_slice(zu);
        true
    }
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        Ok(x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2])
    }
    fn gradient(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
        g[0] = x[3] * (2.0 * x[0] + x[1] + x[2]);
        g[1] = x[0] * x[3];
        g[2] = x[0] * x[3] + 1.0;
        g[3] = x[0] * (x[0] + x[1] + x[2]);
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
        g[0] = x[0] * x[1] * x[2] * x[3];
        g[1] = x.iter().map(|v| v * v).sum();
        Ok(())
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        let mut s = SparsityPattern::dense(2, 4);
        if self.missing_entry {
            s.rows.pop();
            s.cols.pop();
        }
        s
    }
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) -> EvalResult {
        let full = [
            x[1] * x[2] * x[3],
            x[0] * x[2] * x[3],
            x[0] * x[1] * x[3],
            x[0] * x[1] * x[2],
            2.0 * x[0],
            2.0 * x[1],
            2.0 * x[2],
            2.0 * x[3],
        ];
        let k = v.len();
        v.copy_from_slice(&full[..k]);
        if self.jacobian_bug {
            v[5] *= 1.01; // ∂g1/∂x1
        }
        Ok(())
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        self.hessian.then(|| SparsityPattern::dense_lower(4))
    }
    fn hessian_values(&mut self, x: &[f64], s: f64, l: &[f64], v: &mut [f64]) -> EvalResult {
        // Entries (0,0) (1,0) (1,1) (2,0) (2,1) (2,2) (3,0) (3,1) (3,2) (3,3).
        v[0] = s * 2.0 * x[3] + l[1] * 2.0;
        v[1] = s * x[3] + l[0] * x[2] * x[3];
        v[2] = l[1] * 2.0;
        v[3] = s * x[3] + l[0] * x[1] * x[3];
        v[4] = l[0] * x[0] * x[3];
        v[5] = l[1] * 2.0;
        v[6] = s * (2.0 * x[0] + x[1] + x[2]) + l[0] * x[1] * x[2];
        v[7] = s * x[0] + l[0] * x[0] * x[2];
        v[8] = s * x[0] + l[0] * x[0] * x[1];
        v[9] = l[1] * 2.0;
        Ok(())
    }
}

const HS071_F: f64 = 17.014_017_3;
const HS071_X: [f64; 4] = [1.0, 4.742_999_64, 3.821_149_98, 1.379_408_29];

fn quiet() -> Settings {
    Settings { progress: false, ..Settings::default() }
}

fn assert_hs071(sol: &exo_opt::ipopt::Solution) {
    assert_eq!(sol.status, SolveStatus::SolveSucceeded, "{}", sol.status);
    assert!((sol.objective - HS071_F).abs() < 1e-6, "f = {}", sol.objective);
    for (a, b) in sol.x.iter().zip(HS071_X) {
        assert!((a - b).abs() < 1e-5, "x = {:?}", sol.x);
    }
    // Constraints satisfied at the returned point (Ipopt relaxes bounds by bound_relax_factor = 1e-8, relative).
    assert!(sol.g[0] >= 25.0 - 1e-6 && (sol.g[1] - 40.0).abs() < 1e-7, "g = {:?}", sol.g);
    // Stationarity: ∇f + Jᵀλ − z_l + z_u = 0.
    let mut p = Hs071::default();
    let mut grad = [0.0; 4];
    let mut jac = [0.0; 8];
    p.gradient(&sol.x, &mut grad).unwrap();
    p.jacobian_values(&sol.x, &mut jac).unwrap();
    for j in 0..4 {
        let r = grad[j] + jac[j] * sol.lambda[0] + jac[4 + j] * sol.lambda[1] - sol.z_l[j] + sol.z_u[j];
        assert!(r.abs() < 1e-6, "stationarity residual {r} at {j}");
    }
}

#[test]
fn hs071_exact_hessian() {
    let mut p = Hs071 { hessian: true, ..Default::default() };
    let sol = solve(&mut p, &quiet()).unwrap();
    assert_hs071(&sol);
    assert_eq!(sol.info.hessian, HessianMode::Exact);
    assert!(sol.info.iterations > 3 && sol.info.iterations < 30, "iterations {}", sol.info.iterations);
    let ev = &sol.info.evals;
    assert!(ev.f.calls > 0 && ev.grad.calls > 0 && ev.g.calls > 0 && ev.jac.calls > 0 && ev.hess.calls > 0);
    assert!(sol.info.wall_time >= ev.eval_time());
    assert_eq!(ev.failures(), 0);
    assert!(sol.info.stop_reason.is_none());
}

/// A warm start from a solution's point and multipliers (`initial_multipliers`, read with
/// `warm_start_init_point`) converges again at once; from the point alone, with the same
/// options, Ipopt starts from zero multipliers and needs more iterations. A non-finite
/// multiplier is refused before Ipopt runs.
#[test]
fn hs071_warm_start_from_its_multipliers() {
    let cold = solve(&mut Hs071 { hessian: true, ..Default::default() }, &quiet()).unwrap();
    assert_hs071(&cold);
    let mut settings = quiet();
    for (name, value) in [
        ("mu_init", 1e-9),
        ("warm_start_bound_push", 1e-9),
        ("warm_start_bound_frac", 1e-9),
        ("warm_start_slack_bound_push", 1e-9),
        ("warm_start_slack_bound_frac", 1e-9),
        ("warm_start_mult_bound_push", 1e-9),
    ] {
        settings.options.insert(name.into(), OptionValue::Num(value));
    }
    settings.options.insert("warm_start_init_point".into(), OptionValue::Str("yes".into()));
    let start = (cold.x.clone(), cold.lambda.clone(), cold.z_l.clone(), cold.z_u.clone());
    let warm =
        solve(&mut Hs071 { hessian: true, start: Some(start.clone()), ..Default::default() }, &settings).unwrap();
    assert_hs071(&warm);
    let zero = (cold.x.clone(), vec![0.0; 2], vec![0.0; 4], vec![0.0; 4]);
    let point_only = solve(&mut Hs071 { hessian: true, start: Some(zero), ..Default::default() }, &settings).unwrap();
    assert_hs071(&point_only);
    assert!(
        warm.info.iterations <= 2 && warm.info.iterations < point_only.info.iterations,
        "{} iterations from the multipliers, {} from the point alone, {} cold",
        warm.info.iterations,
        point_only.info.iterations,
        cold.info.iterations
    );
    let mut bad = start;
    bad.1[1] = f64::NAN;
    let err = solve(&mut Hs071 { hessian: true, start: Some(bad), ..Default::default() }, &settings).unwrap_err();
    assert!(matches!(&err, IpoptError::InvalidProblem(m) if m.contains("lambda[1]")), "{err}");
}

#[test]
fn hs071_limited_memory_by_default_without_hessian() {
    let mut p = Hs071::default();
    let sol = solve(&mut p, &quiet()).unwrap();
    assert_hs071(&sol);
    assert_eq!(sol.info.hessian, HessianMode::LimitedMemory);
    assert_eq!(sol.info.evals.hess.calls, 0);
}

#[test]
fn hs071_limited_memory_selected_explicitly() {
    let mut p = Hs071 { hessian: true, ..Default::default() };
    let settings = Settings { hessian: HessianMode::LimitedMemory, ..quiet() };
    let sol = solve(&mut p, &settings).unwrap();
    assert_hs071(&sol);
    assert_eq!(sol.info.hessian, HessianMode::LimitedMemory);
    assert_eq!(sol.info.evals.hess.calls, 0);
}

#[test]
fn exact_hessian_requested_but_missing_is_an_error() {
    let mut p = Hs071::default();
    let settings = Settings { hessian: HessianMode::Exact, ..quiet() };
    let err = solve(&mut p, &settings).unwrap_err();
    assert!(matches!(err, IpoptError::InvalidProblem(ref m) if m.contains("hessian")), "{err}");
}

#[test]
fn hs071_progress_printer_runs() {
    // Default settings print the compact progress line to stderr (captured by the test harness).
    let mut p = Hs071 { hessian: true, ..Default::default() };
    let sol = solve(&mut p, &Settings::default()).unwrap();
    assert_hs071(&sol);
}

/// min ½xᵀQx + cᵀx  s.t.  Ax = b, free variables, exact Hessian.
struct EqQp {
    q: DMatrix<f64>,
    c: DVector<f64>,
    a: DMatrix<f64>,
    b: DVector<f64>,
}

impl EqQp {
    fn new() -> Self {
        let n = 5;
        let l = DMatrix::from_fn(n, n, |i, j| if i >= j { 1.0 + ((i * 7 + j * 3) % 5) as f64 * 0.3 } else { 0.0 });
        let q = &l * l.transpose() + DMatrix::identity(n, n);
        let c = DVector::from_vec(vec![1.0, -2.0, 0.5, 3.0, -1.0]);
        let a = DMatrix::from_row_slice(2, n, &[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, -1.0, 2.0, 0.0, 0.5]);
        let b = DVector::from_vec(vec![1.0, -2.0]);
        Self { q, c, a, b }
    }

    /// Solves the KKT system [Q Aᵀ; A 0] [x; ν] = [−c; b].
    fn kkt(&self) -> (DVector<f64>, DVector<f64>) {
        let (n, m) = (self.q.nrows(), self.a.nrows());
        let mut k = DMatrix::zeros(n + m, n + m);
        k.view_mut((0, 0), (n, n)).copy_from(&self.q);
        k.view_mut((0, n), (n, m)).copy_from(&self.a.transpose());
        k.view_mut((n, 0), (m, n)).copy_from(&self.a);
        let mut rhs = DVector::zeros(n + m);
        rhs.rows_mut(0, n).copy_from(&(-&self.c));
        rhs.rows_mut(n, m).copy_from(&self.b);
        let sol = k.lu().solve(&rhs).unwrap();
        (sol.rows(0, n).into_owned(), sol.rows(n, m).into_owned())
    }
}

impl NlpProblem for EqQp {
    fn n(&self) -> usize {
        self.q.nrows()
    }
    fn m(&self) -> usize {
        self.a.nrows()
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        x_l.fill(f64::NEG_INFINITY);
        x_u.fill(f64::INFINITY);
        g_l.copy_from_slice(self.b.as_slice());
        g_u.copy_from_slice(self.b.as_slice());
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.fill(0.0);
    }
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        let x = DVector::from_column_slice(x);
        Ok(0.5 * x.dot(&(&self.q * &x)) + self.c.dot(&x))
    }
    fn gradient(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
        let x = DVector::from_column_slice(x);
        g.copy_from_slice((&self.q * x + &self.c).as_slice());
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
        g.copy_from_slice((&self.a * DVector::from_column_slice(x)).as_slice());
        Ok(())
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        // Only the structural nonzeros of A.
        SparsityPattern::from_entries(
            (0..self.a.nrows())
                .flat_map(|i| (0..self.a.ncols()).map(move |j| (i, j)))
                .filter(|&(i, j)| self.a[(i, j)] != 0.0),
        )
    }
    fn jacobian_values(&mut self, _x: &[f64], v: &mut [f64]) -> EvalResult {
        let s = self.jacobian_structure();
        for (k, (&i, &j)) in s.rows.iter().zip(&s.cols).enumerate() {
            v[k] = self.a[(i, j)];
        }
        Ok(())
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        Some(SparsityPattern::dense_lower(self.q.nrows()))
    }
    fn hessian_values(&mut self, _x: &[f64], s: f64, _l: &[f64], v: &mut [f64]) -> EvalResult {
        let n = self.q.nrows();
        let mut k = 0;
        for i in 0..n {
            for j in 0..=i {
                v[k] = s * self.q[(i, j)];
                k += 1;
            }
        }
        Ok(())
    }
}

#[test]
fn equality_constrained_qp_matches_kkt_solution() {
    let mut p = EqQp::new();
    let (x_star, nu) = p.kkt();
    let settings = Settings { tol: 1e-12, ..quiet() };
    let sol = solve(&mut p, &settings).unwrap();
    assert_eq!(sol.status, SolveStatus::SolveSucceeded, "{}", sol.status);
    for (a, b) in sol.x.iter().zip(x_star.iter()) {
        assert!((a - b).abs() < 1e-8, "x = {:?}, x* = {:?}", sol.x, x_star.as_slice());
    }
    // Ipopt's λ: ∇f + Aᵀλ = 0, the KKT ν above satisfies Qx + c + Aᵀν = 0: same sign.
    for (a, b) in sol.lambda.iter().zip(nu.iter()) {
        assert!((a - b).abs() < 1e-7, "λ = {:?}, ν = {:?}", sol.lambda, nu.as_slice());
    }
    let f_star = 0.5 * x_star.dot(&(&p.q * &x_star)) + p.c.dot(&x_star);
    assert!((sol.objective - f_star).abs() < 1e-9);
    assert!(sol.z_l.iter().chain(&sol.z_u).all(|z| z.abs() < 1e-9), "free variables have no bound multipliers");
}

/// x₁² + x₂² ≤ 1 and x₁ + x₂ ≥ 3: infeasible.
struct Infeasible;

impl NlpProblem for Infeasible {
    fn n(&self) -> usize {
        2
    }
    fn m(&self) -> usize {
        2
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        x_l.fill(f64::NEG_INFINITY);
        x_u.fill(f64::INFINITY);
        g_l.copy_from_slice(&[f64::NEG_INFINITY, 3.0]);
        g_u.copy_from_slice(&[1.0, f64::INFINITY]);
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&[0.5, 0.2]);
    }
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        Ok(x[0] * x[0] + 2.0 * x[1] * x[1])
    }
    fn gradient(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
        g.copy_from_slice(&[2.0 * x[0], 4.0 * x[1]]);
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
        g.copy_from_slice(&[x[0] * x[0] + x[1] * x[1], x[0] + x[1]]);
        Ok(())
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        SparsityPattern::dense(2, 2)
    }
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) -> EvalResult {
        v.copy_from_slice(&[2.0 * x[0], 2.0 * x[1], 1.0, 1.0]);
        Ok(())
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        Some(SparsityPattern::from_entries([(0, 0), (1, 1)]))
    }
    fn hessian_values(&mut self, _x: &[f64], s: f64, l: &[f64], v: &mut [f64]) -> EvalResult {
        v.copy_from_slice(&[2.0 * s + 2.0 * l[0], 4.0 * s + 2.0 * l[0]]);
        Ok(())
    }
}

#[test]
fn infeasible_problem_is_detected() {
    let sol = solve(&mut Infeasible, &quiet()).unwrap();
    assert_eq!(sol.status, SolveStatus::InfeasibleProblemDetected, "{}", sol.status);
    assert!(!sol.status.is_success());
    assert!(sol.status.to_string().contains("infeasible"));
}

#[test]
fn iteration_limit() {
    let mut p = Hs071 { hessian: true, ..Default::default() };
    let settings = Settings { max_iter: 3, ..quiet() };
    let sol = solve(&mut p, &settings).unwrap();
    assert_eq!(sol.status, SolveStatus::MaximumIterationsExceeded, "{}", sol.status);
    assert_eq!(sol.info.iterations, 3);
    assert!(sol.status.to_string().contains("max_iter"));
}

#[test]
fn progress_callback_can_stop() {
    let mut p = Hs071 { hessian: true, ..Default::default() };
    let mut seen = Vec::new();
    let sol = Solver::new(quiet())
        .progress(|it: &exo_opt::ipopt::Iteration| {
            seen.push((it.iter, it.objective, it.inf_pr));
            it.iter < 2
        })
        .solve(&mut p)
        .unwrap();
    assert_eq!(sol.status, SolveStatus::UserRequestedStop, "{}", sol.status);
    assert_eq!(sol.info.stop_reason, Some(StopReason::Progress));
    assert_eq!(sol.info.iterations, 2);
    assert_eq!(seen.iter().map(|s| s.0).collect::<Vec<_>>(), vec![0, 1, 2]);
    // Iteration 0 reports the initial point (1,5,5,1), f = 16, |g2 − 40| = 12, after Ipopt pushed it
    // strictly inside the bounds (bound_push = 1e-2).
    assert!((seen[0].1 - 16.0).abs() < 0.2 && (seen[0].2 - 12.0).abs() < 1.0, "{:?}", seen[0]);
}

#[test]
fn interrupt_flag_stops_cleanly() {
    let mut p = Hs071 { hessian: true, ..Default::default() };
    let stop = Interrupt::new();
    let trigger = stop.clone();
    let sol = Solver::new(quiet())
        .interrupt(stop.clone())
        .progress(move |it: &exo_opt::ipopt::Iteration| {
            if it.iter == 1 {
                trigger.trigger(); // as the Ctrl-C handler would
            }
            true
        })
        .solve(&mut p)
        .unwrap();
    assert_eq!(sol.status, SolveStatus::UserRequestedStop);
    assert_eq!(sol.info.stop_reason, Some(StopReason::Interrupt));
    assert_eq!(sol.info.iterations, 1);
    assert!(sol.x.iter().all(|v| v.is_finite()));
    stop.reset();
    assert!(!stop.is_triggered());
}

#[test]
fn ctrl_c_handle_installs_once() {
    let a = Interrupt::ctrl_c().unwrap();
    let b = Interrupt::ctrl_c().unwrap();
    assert!(!a.is_triggered() && !b.is_triggered());
}

#[test]
fn unknown_option_is_reported_by_name() {
    let settings = quiet().with_option("no_such_ipopt_option", 1.5);
    let err = settings.validate().unwrap_err();
    assert!(matches!(&err, IpoptError::InvalidOption { name, .. } if name == "no_such_ipopt_option"), "{err:?}");
    assert!(err.to_string().contains("no_such_ipopt_option"));
    // The same error comes out of solve, before any evaluation.
    let err = solve(&mut Hs071::default(), &settings).unwrap_err();
    assert!(err.to_string().contains("no_such_ipopt_option"), "{err}");
}

#[test]
fn bad_option_value_is_reported_by_name() {
    let settings = quiet().with_option("nlp_scaling_method", "sideways");
    let err = settings.validate().unwrap_err();
    assert!(matches!(&err, IpoptError::InvalidOption { name, .. } if name == "nlp_scaling_method"), "{err:?}");
    let settings = Settings { mu_strategy: "sideways".into(), ..quiet() };
    assert!(settings.validate().unwrap_err().to_string().contains("mu_strategy"));
}

#[test]
fn toml_table_passthrough() {
    let s = Settings::from_toml_str(
        r#"
        tol = 1e-6
        max_iter = 200
        hessian = "limited-memory"
        progress = false
        acceptable_tol = 1e-4
        acceptable_iter = 5
        bound_push = 1
        nlp_scaling_method = "none"
        honor_original_bounds = true
        "#,
    )
    .unwrap();
    assert_eq!(s.tol, 1e-6);
    assert_eq!(s.max_iter, 200);
    assert_eq!(s.hessian, HessianMode::LimitedMemory);
    assert!(!s.progress);
    assert_eq!(s.options["acceptable_tol"], OptionValue::Num(1e-4));
    assert_eq!(s.options["acceptable_iter"], OptionValue::Int(5));
    assert_eq!(s.options["nlp_scaling_method"], OptionValue::Str("none".into()));
    assert_eq!(s.options["honor_original_bounds"], OptionValue::Str("yes".into()));
    // An integer for a numeric option (bound_push) is accepted too.
    s.validate().unwrap();
    let sol = solve(&mut Hs071::default(), &s).unwrap();
    assert!(sol.status.is_success(), "{}", sol.status);

    let err = Settings::from_toml_str("max_iter = \"many\"").unwrap_err();
    assert!(err.to_string().contains("max_iter"), "{err}");
    let err = Settings::from_toml_str("hessian = \"approximate\"").unwrap_err();
    assert!(err.to_string().contains("hessian"), "{err}");
    let err = Settings::from_toml_str("bogus_option = 3").unwrap().validate().unwrap_err();
    assert!(err.to_string().contains("bogus_option"), "{err}");
}

/// min (x − 2)² with an objective that fails (NaN) or panics.
struct Faulty {
    nan_objective: bool,
    panic_in_gradient: bool,
}

impl NlpProblem for Faulty {
    fn n(&self) -> usize {
        1
    }
    fn m(&self) -> usize {
        0
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], _g_l: &mut [f64], _g_u: &mut [f64]) {
        x_l[0] = -10.0;
        x_u[0] = 10.0;
    }
    fn initial_point(&self, x: &mut [f64]) {
        x[0] = 0.0;
    }
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        if self.nan_objective { Ok(f64::NAN) } else { Ok((x[0] - 2.0).powi(2)) }
    }
    fn gradient(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
        if self.panic_in_gradient {
            panic!("gradient exploded");
        }
        g[0] = 2.0 * (x[0] - 2.0);
        Ok(())
    }
    fn constraints(&mut self, _x: &[f64], _g: &mut [f64]) -> EvalResult {
        Ok(())
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        SparsityPattern::default()
    }
    fn jacobian_values(&mut self, _x: &[f64], _v: &mut [f64]) -> EvalResult {
        Ok(())
    }
}

#[test]
fn unconstrained_bounded_problem_solves() {
    let sol = solve(&mut Faulty { nan_objective: false, panic_in_gradient: false }, &quiet()).unwrap();
    assert!(sol.status.is_success(), "{}", sol.status);
    assert!((sol.x[0] - 2.0).abs() < 1e-7);
    assert!(sol.g.is_empty() && sol.lambda.is_empty());
}

#[test]
fn nan_objective_is_handled_without_panic() {
    let sol = solve(&mut Faulty { nan_objective: true, panic_in_gradient: false }, &quiet()).unwrap();
    assert_eq!(sol.status, SolveStatus::InvalidNumberDetected, "{}", sol.status);
    assert!(sol.info.evals.f.failures > 0);
    assert!(sol.info.last_eval_error.as_deref().unwrap().contains("not finite"));
}

#[test]
fn panic_in_callback_becomes_an_error() {
    let err = solve(&mut Faulty { nan_objective: false, panic_in_gradient: true }, &quiet()).unwrap_err();
    assert!(matches!(&err, IpoptError::CallbackPanicked(m) if m.contains("gradient exploded")), "{err:?}");
}

/// Wraps HS071 with a broken definition.
struct Broken {
    inner: Hs071,
    kind: u8,
}

impl NlpProblem for Broken {
    fn n(&self) -> usize {
        4
    }
    fn m(&self) -> usize {
        2
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        self.inner.bounds(x_l, x_u, g_l, g_u);
        if self.kind == 2 {
            x_l[3] = 6.0;
        }
    }
    fn initial_point(&self, x: &mut [f64]) {
        self.inner.initial_point(x);
        if self.kind == 3 {
            x[1] = f64::NAN;
        }
    }
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        self.inner.objective(x)
    }
    fn gradient(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
        self.inner.gradient(x, g)
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
        self.inner.constraints(x, g)
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        let mut s = self.inner.jacobian_structure();
        if self.kind == 0 {
            s.rows[3] = 2; // m = 2: out of range
        }
        s
    }
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) -> EvalResult {
        self.inner.jacobian_values(x, v)
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        let mut s = SparsityPattern::dense_lower(4);
        if self.kind == 1 {
            s.rows[1] = 0;
            s.cols[1] = 1; // upper triangle
        }
        Some(s)
    }
    fn hessian_values(&mut self, _x: &[f64], _s: f64, _l: &[f64], _v: &mut [f64]) -> EvalResult {
        Err(EvalError::new("not used"))
    }
}

#[test]
fn invalid_definitions_are_rejected_before_ipopt() {
    let expect = |kind: u8, needle: &str| {
        let err = solve(&mut Broken { inner: Hs071::default(), kind }, &quiet()).unwrap_err();
        assert!(matches!(err, IpoptError::InvalidProblem(_)), "{err:?}");
        assert!(err.to_string().contains(needle), "kind {kind}: {err}");
    };
    expect(0, "Jacobian structure: entry 3 at (2, 3)");
    expect(1, "above the diagonal");
    expect(2, "variable bounds 3");
    expect(3, "x[1]");
}

#[test]
fn derivative_check_on_hs071() {
    let x = [1.3, 4.1, 3.7, 1.9];
    let check = check_derivatives(&mut Hs071::default(), &x, 1e-6).unwrap();
    assert!(check.max_error() < 1e-7, "{check:?}");

    let check = check_derivatives(&mut Hs071 { jacobian_bug: true, ..Default::default() }, &x, 1e-6).unwrap();
    let worst = check.jacobian.unwrap();
    assert_eq!((worst.row, worst.col), (1, 1), "{check:?}");
    assert!(worst.error > 1e-3 && worst.in_structure);

    let check = check_derivatives(&mut Hs071 { missing_entry: true, ..Default::default() }, &x, 1e-6).unwrap();
    let worst = check.jacobian.unwrap();
    assert_eq!((worst.row, worst.col, worst.in_structure), (1, 3, false), "{check:?}");
    assert!((worst.finite_difference - 2.0 * x[3]).abs() < 1e-6);
}

#[test]
fn hessian_check_on_hs071() {
    let x = [1.3, 4.1, 3.7, 1.9];
    let lambda = [0.7, -1.3];
    let mut p = Hs071 { hessian: true, ..Default::default() };
    let worst = check_hessian(&mut p, &x, 0.8, &lambda, 1e-5).unwrap().unwrap();
    assert!(worst.error < 1e-7, "{worst:?}");
    assert!(check_hessian(&mut Hs071::default(), &x, 1.0, &lambda, 1e-5).unwrap().is_none());
    // A wrong Hessian (the QP's with a corrupted entry) is located.
    struct Wrong(EqQp);
    impl NlpProblem for Wrong {
        fn n(&self) -> usize {
            self.0.n()
        }
        fn m(&self) -> usize {
            self.0.m()
        }
        fn bounds(&self, a: &mut [f64], b: &mut [f64], c: &mut [f64], d: &mut [f64]) {
            self.0.bounds(a, b, c, d)
        }
        fn initial_point(&self, x: &mut [f64]) {
            self.0.initial_point(x)
        }
        fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
            self.0.objective(x)
        }
        fn gradient(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
            self.0.gradient(x, g)
        }
        fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
            self.0.constraints(x, g)
        }
        fn jacobian_structure(&self) -> SparsityPattern {
            self.0.jacobian_structure()
        }
        fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) -> EvalResult {
            self.0.jacobian_values(x, v)
        }
        fn hessian_structure(&self) -> Option<SparsityPattern> {
            self.0.hessian_structure()
        }
        fn hessian_values(&mut self, x: &[f64], s: f64, l: &[f64], v: &mut [f64]) -> EvalResult {
            self.0.hessian_values(x, s, l, v)?;
            v[4] += 0.5; // entry (2, 1) of the lower triangle
            Ok(())
        }
    }
    let worst = check_hessian(&mut Wrong(EqQp::new()), &[0.1; 5], 1.0, &[0.0, 0.0], 1e-5).unwrap().unwrap();
    assert_eq!((worst.row, worst.col), (2, 1), "{worst:?}");
    assert!((worst.error - 0.5 / worst.finite_difference.abs().max(1.0)).abs() < 1e-6, "{worst:?}");
}

#[test]
fn options_file_only_when_asked() {
    // Ipopt's own `ipopt.opt` mechanism is off by default (no dependence on the working directory) and
    // still reachable through the passthrough `option_file_name`.
    let path = std::env::temp_dir().join(format!("exo-ipopt-test-{}.opt", std::process::id()));
    std::fs::write(&path, "max_iter 2\n").unwrap();
    let settings = quiet().with_option("option_file_name", path.to_str().unwrap());
    let sol = solve(&mut Hs071 { hessian: true, ..Default::default() }, &settings).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(sol.status, SolveStatus::MaximumIterationsExceeded, "{}", sol.status);
    assert_eq!(sol.info.iterations, 2);
}

#[test]
fn statuses_have_messages_and_codes() {
    for code in [0, 1, 2, 3, 4, 5, 6, -1, -2, -3, -4, -10, -11, -12, -13, -100, -101, -102, -199] {
        let s = SolveStatus::from_raw(code);
        assert!(!matches!(s, SolveStatus::Unknown(_)), "code {code}");
        assert_eq!(s.code(), code);
        assert!(!s.message().is_empty());
        assert!(s.to_string().contains(s.ipopt_name()));
    }
    assert!(SolveStatus::SolveSucceeded.is_success() && SolveStatus::SolvedToAcceptableLevel.is_success());
    assert!(!SolveStatus::FeasiblePointFound.is_success());
    assert_eq!(SolveStatus::from_raw(42), SolveStatus::Unknown(42));
}
