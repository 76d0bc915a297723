//! Problem 4.2 and Algorithm 1 (thesis §4.1.2): free-final-time replanning
//! by bisection on the feasibility of Problem 4.1.
//!
//! At each tick `t_k`, given the current state `χ⁰`, the duration `T⁰` of
//! the plan kept from the previous tick, and a target time `Tᵗ`:
//!
//! 1. if the discretized Problem 4.1 is feasible at `Tᵗ`, `T^opt = Tᵗ`;
//! 2. otherwise bisect `N` times between `T⁰` (feasible) and `Tᵗ`
//!    (infeasible) on the feasibility verdict, and solve Problem 4.1 at the
//!    feasible end;
//! 3. when no better duration is found, keep the previous plan.
//!
//! The previous plan, shifted by `dt`, is a continuous-time solution of
//! Problem 4.1 from the current state for `T⁰` (it meets the LIP dynamics,
//! the CoP bounds and the terminal constraint), whether or not the
//! re-discretized QP at `T⁰` is feasible. So every tick returns a plan that
//! meets the LIP dynamics, the CoP bounds and the terminal constraint — the
//! safety argument of the thesis ("even suboptimal trajectories are safe").
//! The bisection is optimal when `𝕋` is one interval (Theorem 1 and
//! §4.2.2); when it is two, only optimality of `T^opt` may be lost.

use super::fixed_time::{Discretization, FixedTimeOutcome, FixedTimeSolver};
use super::{BoundaryConditions, MAX_PIECES, NominalStep, Plan, PlanningError};
use crate::lip::LipState;
use crate::qp::QpSettings;

/// How the bisection decides that a duration is feasible.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FeasibilityOracle {
    /// Exact closed-form test of the discretized problem (zonotope
    /// membership), then one QP at the end. Default: same verdict, far less
    /// work than a QP per bisection step.
    Zonotope,
    /// A full QP solve at every bisection step, as written in the thesis.
    Qp,
}

/// Planner settings (defaults: the thesis' typical set-up, §4.2.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannerSettings {
    /// Control period `dt` (s), (4.11).
    pub dt: f64,
    /// Interior input nodes `P` per axis (`2P + 2` QP variables per axis).
    pub interior_nodes: usize,
    /// Bisection iterations `N` (the interval shrinks by `2^N`).
    pub bisection_iterations: usize,
    /// Target times are clamped to `[min_replan_horizon, max_horizon]` (s).
    /// The LIP is unstable: integrating any plan open-loop over `T`
    /// amplifies rounding errors by `e^{ωT}` (≈ 10⁶ for 4 s at ω ≈ 3.4), so
    /// very long horizons only add numerical noise to the terminal state.
    /// A patient who stops keeps the step at `max_horizon` from its end.
    pub max_horizon: f64,
    /// Below this remaining duration (s) the planner stops replanning and
    /// follows the committed plan to the end of the step.
    pub min_replan_horizon: f64,
    /// `ε` of the saturation (4.8), in path units per second.
    pub velocity_epsilon: f64,
    /// Box shrink (m) of the closed-form feasibility test.
    pub feasibility_margin: f64,
    /// Feasibility oracle of the bisection.
    pub oracle: FeasibilityOracle,
    /// QP solver settings. The planner caps `max_iter` further at
    /// [`PlannerSettings::qp_iteration_cap`] per axis QP, so that the work of
    /// a tick is bounded (see [`WorkBound`]).
    pub qp: QpSettings,
}

impl PlannerSettings {
    /// Active-set changes allowed to one axis QP of Problem 4.1:
    /// `min(qp.max_iter, 4 (2P + 2))`. An axis QP has `n = 2P + 2` variables,
    /// 2 equalities and `2n` bounds of which at most `n − 2` are active at
    /// once; the dual method adds one row per change and drops one only to
    /// regain dual feasibility. With P = 4 the most seen is 21 (in 1.5 million
    /// closed-loop ticks with random targets, near the end of the step where
    /// the feasible set is thin); the cap is 40. A QP that reaches the cap
    /// fails, and the tick falls back to a safe plan.
    pub fn qp_iteration_cap(&self) -> usize {
        self.qp.max_iter.min(4 * (2 * self.interior_nodes + 2))
    }
}

/// A-priori bound on the work of one tick of Algorithm 1 (zonotope oracle).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WorkBound {
    /// `N + 2` closed-form feasibility tests (`Tᵗ`, `N` bisection steps, `T⁰`).
    pub feasibility_checks: u32,
    /// 3 QPs (at `Tᵗ`, at the bisection's feasible end, at `T⁰`), each a
    /// pair of axis QPs.
    pub qp_solves: u32,
    /// `3 · 2 ·` [`PlannerSettings::qp_iteration_cap`] active-set changes.
    pub qp_iterations: u32,
}

impl WorkBound {
    /// The bound for `settings`.
    pub fn for_settings(settings: &PlannerSettings) -> Self {
        let n = settings.bisection_iterations as u32;
        Self { feasibility_checks: n + 2, qp_solves: 3, qp_iterations: 3 * 2 * settings.qp_iteration_cap() as u32 }
    }
}

impl Default for PlannerSettings {
    fn default() -> Self {
        Self {
            dt: 1e-3,
            interior_nodes: 4,
            bisection_iterations: 10,
            max_horizon: 4.0,
            min_replan_horizon: 0.02,
            velocity_epsilon: 1e-3,
            feasibility_margin: 1e-7,
            oracle: FeasibilityOracle::Zonotope,
            qp: QpSettings::default(),
        }
    }
}

/// Where the plan of a tick comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanSource {
    /// `Tᵗ` is feasible: `T^opt = Tᵗ`.
    Target,
    /// `Tᵗ` is infeasible: `T^opt` from the bisection (possibly `T⁰`
    /// itself, re-optimized).
    Bisection,
    /// Nothing better than the previous plan (kept, shifted by `dt`).
    PreviousPlan,
    /// The remaining time is below `min_replan_horizon`, or the target was
    /// not a finite number: the committed plan is followed.
    Committed,
}

impl PlanSource {
    /// A short name, for logs and CSV.
    pub fn name(self) -> &'static str {
        match self {
            PlanSource::Target => "target",
            PlanSource::Bisection => "bisection",
            PlanSource::PreviousPlan => "previous",
            PlanSource::Committed => "committed",
        }
    }
}

/// Output of one tick of Algorithm 1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickOutput {
    /// Saturated target velocity `σ̇ᵗ` (4.8) (NaN if the input was invalid).
    pub target_velocity: f64,
    /// Target time `Tᵗ` (4.9), after clamping (NaN if invalid).
    pub target_time: f64,
    /// `T^opt` of this tick.
    pub optimal_time: f64,
    /// Optimal velocity `σ̇^opt` (4.13).
    pub sigma_dot: f64,
    /// `σ^opt_k` after integration over `dt`.
    pub sigma: f64,
    /// CoP reference `u^opt_k(dt)` (Algorithm 1 output; `p^OP` of (4.12)): the LIP's input.
    pub cop: [f64; 2],
    /// The step's CoP residual `r(σ)` at the new σ ([`FreeFinalTimePlanner::set_cop_residual`],
    /// zero without one), less what would take `cop + r(σ)` out of the support polygon: the
    /// full-body CoP of the plan is `cop + cop_offset`, always in the polygon.
    pub cop_offset: [f64; 2],
    /// New current state `χ⁰ = χ^{u^opt_k}(dt)` (4.11).
    pub state: LipState,
    /// Where the plan comes from.
    pub source: PlanSource,
    /// False when the target velocity was NaN/inf (the plan was kept).
    pub target_valid: bool,
    /// Closed-form feasibility tests run this tick.
    pub feasibility_checks: u32,
    /// QPs (pairs of axis QPs) solved this tick.
    pub qp_solves: u32,
    /// Goldfarb–Idnani active-set changes summed over this tick's QPs.
    pub qp_iterations: u32,
}

/// Saturated target velocity, thesis (4.8): `σ̇ᵗ = max(ε, σ̇)` where `σ̇` is
/// the Virtual-Guide velocity (3.14). Returns `None` for non-finite input.
pub fn saturated_target_velocity(raw_velocity: f64, epsilon: f64) -> Option<f64> {
    raw_velocity.is_finite().then(|| raw_velocity.max(epsilon))
}

/// The Virtual-Guide velocity (3.14), numerator and denominator of (4.8):
/// `Tᵀ [K_p (q − P(σ)) + K_d q̇] / (Tᵀ K_d T)` with diagonal gains.
/// Returns `None` on length mismatch, non-finite data or a zero denominator.
pub fn virtual_guide_velocity(
    tangent: &[f64],
    q_swing: &[f64],
    path_point: &[f64],
    qdot_swing: &[f64],
    kp: &[f64],
    kd: &[f64],
) -> Option<f64> {
    let n = tangent.len();
    if [q_swing.len(), path_point.len(), qdot_swing.len(), kp.len(), kd.len()].iter().any(|&l| l != n) {
        return None;
    }
    let mut num = 0.0;
    let mut den = 0.0;
    for i in 0..n {
        num += tangent[i] * (kp[i] * (q_swing[i] - path_point[i]) + kd[i] * qdot_swing[i]);
        den += tangent[i] * kd[i] * tangent[i];
    }
    let v = num / den;
    (v.is_finite() && den != 0.0).then_some(v)
}

/// Target time, thesis (4.9): `Tᵗ = (L_max − σ) / σ̇ᵗ`.
pub fn target_time(path_length: f64, sigma: f64, target_velocity: f64) -> f64 {
    (path_length - sigma) / target_velocity
}

/// Optimal schedule velocity, thesis (4.13): `σ̇^opt = (L_max − σ^opt) / T^opt`.
pub fn optimal_velocity(path_length: f64, sigma: f64, optimal_time: f64) -> f64 {
    (path_length - sigma) / optimal_time
}

/// Work counters of one tick.
#[derive(Clone, Copy, Debug, Default)]
struct Work {
    checks: u32,
    solves: u32,
    iterations: u32,
}

/// Free-final-time planner: Problem 4.2 solved by Algorithm 1.
#[derive(Clone, Debug)]
pub struct FreeFinalTimePlanner {
    settings: PlannerSettings,
    step: NominalStep,
    solver: FixedTimeSolver,
    /// Plan from the current state, duration `T⁰`.
    plan: Plan,
    candidate: Plan,
    state: LipState,
    sigma: f64,
    elapsed: f64,
    /// The CoP residual `r(σ)` on a uniform grid over `[0, L]` (`residual_len` samples, none
    /// when 0).
    residual: [[f64; 2]; RESIDUAL_SAMPLES],
    residual_len: usize,
}

/// The most samples of a CoP residual ([`FreeFinalTimePlanner::set_cop_residual`]).
pub const RESIDUAL_SAMPLES: usize = 64;

impl FreeFinalTimePlanner {
    /// Sets the planner up and runs the start-of-exercise check (§4.1.1):
    /// the nominal step must be LIP-feasible over its nominal duration,
    /// otherwise the terminal constraint (4.5) is unsafe and this fails with
    /// [`PlanningError::NominalStepInfeasible`]. All allocation happens here.
    pub fn new(step: NominalStep, settings: PlannerSettings) -> Result<Self, PlanningError> {
        step.validate()?;
        if !(settings.dt.is_finite() && settings.dt > 0.0) {
            return Err(PlanningError::InvalidInput("dt must be finite and positive"));
        }
        if !(settings.max_horizon.is_finite() && settings.max_horizon > settings.min_replan_horizon) {
            return Err(PlanningError::InvalidInput("max_horizon must be finite and > min_replan_horizon"));
        }
        if !(settings.min_replan_horizon.is_finite() && settings.min_replan_horizon >= 0.0) {
            return Err(PlanningError::InvalidInput("min_replan_horizon must be finite and >= 0"));
        }
        if !(settings.velocity_epsilon.is_finite() && settings.velocity_epsilon > 0.0) {
            return Err(PlanningError::InvalidInput("velocity epsilon must be finite and positive"));
        }
        if settings.bisection_iterations > 64 {
            return Err(PlanningError::InvalidInput("bisection_iterations must be <= 64"));
        }
        let disc = Discretization::graded(settings.interior_nodes)?;
        let qp = QpSettings { max_iter: settings.qp_iteration_cap(), ..settings.qp };
        let mut solver = FixedTimeSolver::new(step.omega, step.polygon, disc, settings.feasibility_margin, qp)?;
        let mut plan = Plan::empty();
        match solver.solve(&step.boundary(), step.duration, &mut plan) {
            FixedTimeOutcome::Solved => {}
            _ => {
                return Err(PlanningError::NominalStepInfeasible { duration: step.duration });
            }
        }
        Ok(Self {
            settings,
            step,
            solver,
            plan,
            candidate: Plan::empty(),
            state: step.initial,
            sigma: 0.0,
            elapsed: 0.0,
            residual: [[0.0; 2]; RESIDUAL_SAMPLES],
            residual_len: 0,
        })
    }

    /// A known CoP residual along the step, `r(σ)` sampled on a uniform grid over `[0, L]`
    /// (2 to [`RESIDUAL_SAMPLES`] samples, world-aligned; empty: none): the LIP keeps
    /// `c̈ = ω² (c − u)` and the polygon bounds `u + r(σ)`, with σ at each input node by (4.13)
    /// (`σ + (L − σ) t/T`). In the loop, `r` is the full-body CoP of the nominal motion minus its
    /// LIP CoP `c − c̈/ω²`, so that the full-body CoP `u^opt + r` the robot realises stays in
    /// the polygon. Takes effect at the next [`FreeFinalTimePlanner::restart`] or tick.
    /// Allocates nothing.
    pub fn set_cop_residual(&mut self, samples: &[[f64; 2]]) -> Result<(), PlanningError> {
        if samples.len() == 1 || samples.len() > RESIDUAL_SAMPLES {
            return Err(PlanningError::InvalidInput("a CoP residual needs 2 to RESIDUAL_SAMPLES samples"));
        }
        if samples.iter().flatten().any(|x| !x.is_finite()) {
            return Err(PlanningError::InvalidInput("CoP residual samples must be finite"));
        }
        self.residual[..samples.len()].copy_from_slice(samples);
        self.residual_len = samples.len();
        Ok(())
    }

    /// `r(σ)` by linear interpolation (zero without a residual).
    pub fn cop_residual_at(&self, sigma: f64) -> [f64; 2] {
        let n = self.residual_len;
        if n < 2 {
            return [0.0; 2];
        }
        let l = self.step.path_length;
        let u = if l > 0.0 { (sigma / l).clamp(0.0, 1.0) * (n - 1) as f64 } else { 0.0 };
        let i = (u.floor() as usize).min(n - 2);
        let f = u - i as f64;
        let (a, b) = (self.residual[i], self.residual[i + 1]);
        [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
    }

    /// The solver's CoP offsets at every input node for the current σ.
    fn apply_residual(&mut self) {
        let mut offsets = [[0.0; 2 * MAX_PIECES]; 2];
        if self.residual_len >= 2 {
            let disc = *self.solver.discretization();
            let (l, sigma) = (self.step.path_length, self.sigma);
            let mut start = 0.0;
            for (k, f) in disc.fractions().iter().enumerate() {
                for (e, frac) in [start, start + f].into_iter().enumerate() {
                    let r = self.cop_residual_at(sigma + (l - sigma) * frac);
                    offsets[0][2 * k + e] = r[0];
                    offsets[1][2 * k + e] = r[1];
                }
                start += f;
            }
        }
        let n = self.solver.discretization().variables_per_axis();
        for (a, o) in offsets.iter().enumerate() {
            self.solver.set_cop_offsets(a, &o[..n]);
        }
    }

    /// Starts a new step on the same LIP (`ω` and support polygon equal to those this planner
    /// was built for, else [`PlanningError::InvalidInput`]): the start-of-step check of §4.1.1
    /// from `step`'s boundary states, then σ = 0, χ⁰ = `step.initial`. Allocates nothing. On
    /// error the planner keeps its previous step.
    pub fn restart(&mut self, step: NominalStep) -> Result<(), PlanningError> {
        step.validate()?;
        if step.omega != self.step.omega || step.polygon != self.step.polygon {
            return Err(PlanningError::InvalidInput("restart needs the same omega and support polygon"));
        }
        let (old_step, old_sigma) = (self.step, self.sigma);
        (self.step, self.sigma) = (step, 0.0);
        self.apply_residual();
        let mut plan = Plan::empty();
        match self.solver.solve(&step.boundary(), step.duration, &mut plan) {
            FixedTimeOutcome::Solved => {}
            _ => {
                (self.step, self.sigma) = (old_step, old_sigma);
                self.apply_residual();
                return Err(PlanningError::NominalStepInfeasible { duration: step.duration });
            }
        }
        self.step = step;
        self.plan = plan;
        self.state = step.initial;
        self.sigma = 0.0;
        self.elapsed = 0.0;
        Ok(())
    }

    /// Settings in use.
    pub fn settings(&self) -> &PlannerSettings {
        &self.settings
    }

    /// Switches the feasibility oracle of the bisection (no allocation).
    pub fn set_oracle(&mut self, oracle: FeasibilityOracle) {
        self.settings.oracle = oracle;
    }

    /// The nominal step.
    pub fn step(&self) -> &NominalStep {
        &self.step
    }

    /// Plan from the current state (duration `T⁰`).
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Current state `χ⁰`.
    pub fn state(&self) -> LipState {
        self.state
    }

    /// Current `σ^opt`.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Time since the start of the step (s).
    pub fn elapsed(&self) -> f64 {
        self.elapsed
    }

    /// Remaining duration `T⁰`.
    pub fn remaining_time(&self) -> f64 {
        self.plan.duration()
    }

    /// True once `T⁰ ≤ 0` (the loop of Algorithm 1 ends).
    pub fn is_finished(&self) -> bool {
        self.plan.pieces() == 0 || self.plan.duration() <= 0.0
    }

    /// Boundary conditions `(χ⁰, χᶠ)` of the current query.
    pub fn boundary(&self) -> BoundaryConditions {
        BoundaryConditions { initial: self.state, terminal: self.step.terminal }
    }

    /// The Problem 4.1 solver (for feasible-set queries from the same state).
    pub fn fixed_time_solver(&mut self) -> &mut FixedTimeSolver {
        &mut self.solver
    }

    fn feasible(&mut self, bc: &BoundaryConditions, horizon: f64, work: &mut Work) -> bool {
        match self.settings.oracle {
            FeasibilityOracle::Zonotope => {
                work.checks += 1;
                self.solver.is_feasible(bc, horizon)
            }
            FeasibilityOracle::Qp => self.solve_candidate(bc, horizon, work),
        }
    }

    fn solve_candidate(&mut self, bc: &BoundaryConditions, horizon: f64, work: &mut Work) -> bool {
        work.solves += 1;
        let ok = self.solver.solve(bc, horizon, &mut self.candidate) == FixedTimeOutcome::Solved;
        work.iterations += self.solver.last_solve_iterations() as u32;
        ok
    }

    /// Problem 4.2 from the current state for target time `Tᵗ`: on return
    /// `self.plan` holds the chosen plan. Bounded work ([`WorkBound`]): at
    /// most `N + 2` feasibility tests and 3 QPs (`N + 5` QPs with
    /// [`FeasibilityOracle::Qp`]), each axis QP at most
    /// [`PlannerSettings::qp_iteration_cap`] active-set changes. The third
    /// QP only runs when a QP fails where the closed-form test said
    /// feasible.
    fn solve_free_final_time(&mut self, target: f64, work: &mut Work) -> PlanSource {
        let bc = self.boundary();
        let t0 = self.plan.duration();
        let t_target = target.clamp(self.settings.min_replan_horizon, self.settings.max_horizon);
        if self.feasible(&bc, t_target, work) && self.solve_candidate(&bc, t_target, work) {
            self.plan = self.candidate;
            return PlanSource::Target;
        }
        // Bisection between T⁰ (feasible by construction) and Tᵗ.
        let (mut good, mut bad) = (t0, t_target);
        let mut improved = false;
        for _ in 0..self.settings.bisection_iterations {
            let mid = 0.5 * (good + bad);
            if self.feasible(&bc, mid, work) {
                good = mid;
                improved = true;
            } else {
                bad = mid;
            }
        }
        if improved && self.solve_candidate(&bc, good, work) {
            self.plan = self.candidate;
            return PlanSource::Bisection;
        }
        if self.feasible(&bc, t0, work) && self.solve_candidate(&bc, t0, work) {
            self.plan = self.candidate;
            return PlanSource::Bisection;
        }
        PlanSource::PreviousPlan
    }

    /// One tick of Algorithm 1 from the raw patient velocity `σ̇` of (3.14):
    /// saturation (4.8), target time (4.9), Problem 4.2, schedule (4.13),
    /// updates (4.11). Allocation-free.
    ///
    /// A non-finite `raw_velocity` is reported (`target_valid = false`) and
    /// the committed plan is followed: the controller always gets a plan
    /// meeting the LIP dynamics, the CoP bounds and the terminal constraint.
    pub fn tick(&mut self, raw_velocity: f64) -> Result<TickOutput, PlanningError> {
        let v = saturated_target_velocity(raw_velocity, self.settings.velocity_epsilon);
        let target = v.map(|v| target_time(self.step.path_length, self.sigma, v));
        self.tick_inner(v.unwrap_or(f64::NAN), target)
    }

    /// One tick with the target time `Tᵗ` given directly.
    pub fn tick_with_target_time(&mut self, target_time: f64) -> Result<TickOutput, PlanningError> {
        let ok = target_time.is_finite() && target_time > 0.0;
        let v = if ok { (self.step.path_length - self.sigma) / target_time } else { f64::NAN };
        self.tick_inner(v, ok.then_some(target_time))
    }

    fn tick_inner(&mut self, target_velocity: f64, target: Option<f64>) -> Result<TickOutput, PlanningError> {
        if self.is_finished() {
            return Err(PlanningError::StepFinished);
        }
        let dt = self.settings.dt;
        let mut work = Work::default();
        let t0 = self.plan.duration();
        if self.residual_len >= 2 {
            self.apply_residual();
        }
        let source = match target {
            Some(t) if t0 >= self.settings.min_replan_horizon => self.solve_free_final_time(t, &mut work),
            _ => PlanSource::Committed,
        };
        let t_opt = self.plan.duration();
        let l = self.step.path_length;
        let sigma_dot = optimal_velocity(l, self.sigma, t_opt);
        let step = dt.min(t_opt);
        self.sigma = if dt >= t_opt { l } else { (self.sigma + sigma_dot * dt).min(l) };
        self.state = self.plan.state_at(self.step.omega, self.state, step);
        let cop = self.plan.cop_at(step);
        self.plan.advance(step);
        self.elapsed += step;
        // The full-body CoP `u + r(σ)` held in the polygon: the plan bounds it at its input
        // nodes only, and a plan kept from an earlier tick was bounded with that tick's offsets.
        let r = self.cop_residual_at(self.sigma);
        let cop_offset = [0, 1].map(|a| {
            let b = self.step.polygon.axis(a);
            (cop[a] + r[a]).clamp(b.lo, b.hi) - cop[a]
        });
        Ok(TickOutput {
            target_velocity,
            target_time: target
                .map_or(f64::NAN, |t| t.clamp(self.settings.min_replan_horizon, self.settings.max_horizon)),
            optimal_time: t_opt,
            sigma_dot,
            sigma: self.sigma,
            cop,
            cop_offset,
            state: self.state,
            source,
            target_valid: target.is_some(),
            feasibility_checks: work.checks,
            qp_solves: work.solves,
            qp_iterations: work.iterations,
        })
    }
}
