//! LIP-only closed-loop demonstration of Optimal Planning (thesis §4.2.3,
//! Figures 4.2 and 4.6), the feasible sets along the nominal CoM
//! trajectory (Figures 4.4/4.5), and the `bench op` driver.
//!
//! "LIP-only closed loop": the plant is the LIP itself; at each tick the
//! planner (Algorithm 1) receives the simulated patient's target velocity
//! and advances its own state by `dt` along the optimal plan.
//!
//! # The nominal step
//!
//! Given a flat-foot trajectory artifact, the nominal step is taken from its
//! cyclic single-support domain ([`super::artifact_step`]). Otherwise it is
//! a documented closed-form LIP step ([`SyntheticStep`]): a single-support step of
//! duration `T_nom` in the support-foot frame, symmetric in time (so that it
//! is cyclic when mirrored), with
//!
//! * sagittal axis: CoP ramping linearly heel-to-toe from `−a` to `+a`, CoM
//!   from `−ℓ/2` to `+ℓ/2`:
//!   `c_x(t) = u_x(t) + E sinh(ω(t − T/2))`, `E = (ℓ/2 − a) / sinh(ωT/2)`;
//! * lateral axis: CoP at the foot center, CoM swaying toward the support
//!   foot and back:
//!   `c_y(t) = d cosh(ω(t − T/2)) / cosh(ωT/2)`;
//! * swing-leg path abscissa `s(t) = L_max t / T_nom` (uniform nominal
//!   velocity, so the normalized velocity is `η̇ = σ̇ T_nom / L_max`).
//!
//! Both satisfy (2.17) exactly with the CoP inside the polygon, so the
//! step passes the start-of-exercise check of §4.1.1.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use exo_plot::{Panel, Series, colors, write_png};

use super::feasible_set::{FeasibilityEvaluator, FeasibilityModel, feasible_sets_at, time_grid};
use super::fixed_time::Discretization;
use super::free_final_time::{FreeFinalTimePlanner, PlanSource, PlannerSettings, TickOutput, WorkBound};
use super::{Interval, NominalStep, PlanningError, SupportPolygon};
use crate::lip::{AxisState, LipState, natural_frequency};

/// Parameters of the synthetic LIP step (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SyntheticStep {
    /// CoM height `c_z` (m); `ω = √(g/c_z)`.
    pub com_height: f64,
    /// Nominal single-support duration `T_nom` (s).
    pub duration: f64,
    /// Step length `ℓ` (m): the CoM goes from `−ℓ/2` to `+ℓ/2`.
    pub step_length: f64,
    /// Lateral CoM offset `d` (m) at the start and end of the step.
    pub lateral_offset: f64,
    /// Half-amplitude `a` (m) of the heel-to-toe CoP ramp.
    pub cop_ramp: f64,
    /// Support polygon (4.14) (m).
    pub polygon: SupportPolygon,
    /// Swing-leg path length `L_max` (path units; 1 = normalized).
    pub path_length: f64,
}

impl Default for SyntheticStep {
    /// An Atalante-like flat-foot step: 20 cm in 1.2 s of single support
    /// (≈ 17 cm/s), CoM at 0.85 m, a 26 cm × 10 cm foot polygon.
    fn default() -> Self {
        Self {
            com_height: 0.85,
            duration: 1.0,
            step_length: 0.20,
            lateral_offset: 0.08,
            cop_ramp: 0.03,
            polygon: SupportPolygon { x: Interval { lo: -0.09, hi: 0.17 }, y: Interval { lo: -0.04, hi: 0.04 } },
            path_length: 1.0,
        }
    }
}

impl SyntheticStep {
    /// `ω`.
    pub fn omega(&self) -> f64 {
        natural_frequency(self.com_height).unwrap_or(f64::NAN)
    }

    /// Nominal CoP `u(t)`.
    pub fn cop_at(&self, t: f64) -> [f64; 2] {
        [self.cop_ramp * (2.0 * t / self.duration - 1.0), 0.0]
    }

    /// Nominal CoM state `χᵗ = 𝓕𝓚∘𝒯(t)`, (4.20).
    pub fn state_at(&self, t: f64) -> LipState {
        let w = self.omega();
        let half = 0.5 * self.duration;
        let e = (0.5 * self.step_length - self.cop_ramp) / (w * half).sinh();
        let ramp_rate = 2.0 * self.cop_ramp / self.duration;
        let x = AxisState::new(
            self.cop_at(t)[0] + e * (w * (t - half)).sinh(),
            ramp_rate + e * w * (w * (t - half)).cosh(),
        );
        let c = self.lateral_offset / (w * half).cosh();
        let y = AxisState::new(c * (w * (t - half)).cosh(), c * w * (w * (t - half)).sinh());
        LipState::new(x, y)
    }

    /// Path abscissa `s(t)`.
    pub fn abscissa(&self, t: f64) -> f64 {
        self.path_length * t / self.duration
    }

    /// The nominal step handed to the planner.
    pub fn nominal_step(&self) -> NominalStep {
        NominalStep {
            omega: self.omega(),
            polygon: self.polygon,
            initial: self.state_at(0.0),
            terminal: self.state_at(self.duration),
            duration: self.duration,
            path_length: self.path_length,
        }
    }
}

/// Simulated patient velocity profiles `η̇ᵗ(t)` (1 = nominal), (4.22).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VelocityProfile {
    /// Figure 4.6: `1 + A sin(2π t / period)`.
    Oscillating {
        /// Relative amplitude (0.5 for ±50 %).
        amplitude: f64,
        /// Period (s).
        period: f64,
    },
    /// Figure 4.2 / §3.3.1: nominal, then `η̄` from `t_η` for `Δτ`, then
    /// nominal again; the square is smoothed by a Gaussian filter of
    /// standard deviation `smoothing` (s).
    SlowDown {
        /// Start `t_η` (s).
        t_eta: f64,
        /// Duration `Δτ` (s).
        delta_tau: f64,
        /// Custom velocity `η̄`.
        eta_bar: f64,
        /// Gaussian smoothing (s).
        smoothing: f64,
    },
}

impl VelocityProfile {
    /// The ±50 % oscillation of Figure 4.6.
    pub fn figure_4_6() -> Self {
        Self::Oscillating { amplitude: 0.5, period: 0.5 }
    }

    /// The 60 % slow-down of Figure 4.2 (`t_η = 0.2 s`, `Δτ = 0.9 s`, `η̄ = 0.6`).
    pub fn figure_4_2() -> Self {
        Self::SlowDown { t_eta: 0.2, delta_tau: 0.9, eta_bar: 0.6, smoothing: 0.05 }
    }

    /// `η̇ᵗ(t)`.
    pub fn eta_dot(&self, t: f64) -> f64 {
        match *self {
            Self::Oscillating { amplitude, period } => 1.0 + amplitude * (std::f64::consts::TAU * t / period).sin(),
            Self::SlowDown { t_eta, delta_tau, eta_bar, smoothing } => {
                let phi = |z: f64| 0.5 * (1.0 + erf(z / std::f64::consts::SQRT_2));
                let s = smoothing.max(1e-9);
                1.0 + (eta_bar - 1.0) * (phi((t - t_eta) / s) - phi((t - t_eta - delta_tau) / s))
            }
        }
    }
}

/// Error function (Abramowitz–Stegun 7.1.26, |error| < 1.5e-7).
fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t + 0.254_829_592)
            * t
            * (-x * x).exp();
    if x >= 0.0 { y } else { -y }
}

/// One logged tick of the closed loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DemoRow {
    /// Time at the start of the tick (s).
    pub time: f64,
    /// Target normalized velocity `η̇ᵗ`.
    pub eta_target: f64,
    /// Optimal normalized velocity `η̇^opt`.
    pub eta_opt: f64,
    /// `Tᵗ` (s).
    pub target_time: f64,
    /// `T^opt` (s).
    pub optimal_time: f64,
    /// CoP reference (m).
    pub cop: [f64; 2],
    /// CoM state after the tick.
    pub state: LipState,
    /// Plan source.
    pub source: PlanSource,
}

/// Feasible velocity set sampled during the closed loop.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoFeasibleSample {
    /// Time (s).
    pub time: f64,
    /// `𝕍` in normalized velocity, as intervals.
    pub eta_intervals: Vec<(f64, f64)>,
}

/// Result of a closed-loop run.
#[derive(Clone, Debug)]
pub struct DemoRun {
    /// Profile used.
    pub profile: VelocityProfile,
    /// The nominal step.
    pub step: NominalStep,
    /// One row per tick.
    pub rows: Vec<DemoRow>,
    /// Feasible sets every `feasible_every` ticks.
    pub feasible: Vec<DemoFeasibleSample>,
    /// Largest terminal-constraint residual of the plans (m, m/s).
    pub max_terminal_error: f64,
    /// Largest CoP excursion outside the polygon over the plans (m).
    pub max_cop_violation: f64,
}

/// Runs Algorithm 1 over one step of `synthetic` under `profile`. When
/// `feasible_every > 0`, the feasible velocities (4.21) are estimated by
/// exhaustive search (on the planner's discretization) every that many
/// ticks, from the planner's current state (the green dots of Figure 4.6).
pub fn run_closed_loop(
    synthetic: &SyntheticStep,
    profile: VelocityProfile,
    settings: PlannerSettings,
    feasible_every: usize,
) -> Result<DemoRun, PlanningError> {
    run_closed_loop_step(synthetic.nominal_step(), profile, settings, feasible_every)
}

/// [`run_closed_loop`] for any nominal step (e.g. one taken from an
/// artifact by [`super::artifact_step::load_artifact_step`]).
pub fn run_closed_loop_step(
    step: NominalStep,
    profile: VelocityProfile,
    settings: PlannerSettings,
    feasible_every: usize,
) -> Result<DemoRun, PlanningError> {
    let mut planner = FreeFinalTimePlanner::new(step, settings)?;
    let nominal_velocity = step.path_length / step.duration;
    let mut evaluator = FeasibilityEvaluator::new(
        step.omega,
        step.polygon,
        FeasibilityModel::Discretized(Discretization::graded(settings.interior_nodes)?),
    )?;
    let grid = time_grid(4.0 * step.duration, 600);
    let mut rows = Vec::new();
    let mut feasible = Vec::new();
    let (mut max_terminal_error, mut max_cop_violation) = (0.0f64, 0.0f64);
    let mut k = 0usize;
    while !planner.is_finished() {
        let time = planner.elapsed();
        if feasible_every > 0 && k.is_multiple_of(feasible_every) {
            let sets = feasible_sets_at(&mut evaluator, planner.state(), step.terminal, &grid);
            let r = step.path_length - planner.sigma();
            let eta_intervals =
                sets[2].iter().rev().map(|&(a, b)| (r / b / nominal_velocity, r / a / nominal_velocity)).collect();
            feasible.push(DemoFeasibleSample { time, eta_intervals });
        }
        let eta_target = profile.eta_dot(time);
        let before = planner.boundary();
        let out = planner.tick(eta_target * nominal_velocity)?;
        // The plan chosen this tick, re-assembled: the remaining plan starts
        // from the new state, so check it against (χ⁰ = out.state, χᶠ).
        let res = planner.plan().residuals(
            step.omega,
            &super::BoundaryConditions { initial: out.state, terminal: before.terminal },
            &step.polygon,
        );
        if planner.plan().pieces() > 0 {
            max_terminal_error = max_terminal_error.max(res.terminal_error);
            max_cop_violation = max_cop_violation.max(res.cop_violation);
        }
        rows.push(DemoRow {
            time,
            eta_target,
            eta_opt: out.sigma_dot / nominal_velocity,
            target_time: out.target_time,
            optimal_time: out.optimal_time,
            cop: out.cop,
            state: out.state,
            source: out.source,
        });
        k += 1;
    }
    Ok(DemoRun { profile, step, rows, feasible, max_terminal_error, max_cop_violation })
}

/// CSV of a run: one row per tick.
pub fn run_csv(run: &DemoRun) -> String {
    let mut s =
        String::from("time,eta_target,eta_opt,target_time,optimal_time,cop_x,cop_y,com_x,com_y,com_vx,com_vy,source\n");
    for r in &run.rows {
        let _ = writeln!(
            s,
            "{:.4},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{}",
            r.time,
            r.eta_target,
            r.eta_opt,
            r.target_time,
            r.optimal_time,
            r.cop[0],
            r.cop[1],
            r.state.x.pos,
            r.state.y.pos,
            r.state.x.vel,
            r.state.y.vel,
            r.source.name()
        );
    }
    s
}

/// CSV of the feasible sets sampled during a run.
pub fn run_feasible_csv(run: &DemoRun) -> String {
    let mut s = String::from("time,eta_lo,eta_hi\n");
    for f in &run.feasible {
        for &(a, b) in &f.eta_intervals {
            let _ = writeln!(s, "{:.4},{:.6},{:.6}", f.time, a, b);
        }
    }
    s
}

/// The figure of a run: velocities with the feasible set, then the CoP and
/// CoM along y and x with the polygon bounds.
pub fn run_panels(run: &DemoRun, title: &str) -> Vec<Panel> {
    let t: Vec<f64> = run.rows.iter().map(|r| r.time).collect();
    let pts =
        |f: &dyn Fn(&DemoRow) -> f64| -> Vec<(f64, f64)> { t.iter().zip(&run.rows).map(|(&t, r)| (t, f(r))).collect() };
    let segments =
        run.feasible.iter().flat_map(|f| f.eta_intervals.iter().map(move |&(a, b)| (f.time, a, b.min(3.0)))).collect();
    let vel = Panel {
        title: format!("{title}: target vs optimal velocity"),
        x_label: "time (s)".into(),
        y_label: "normalized velocity".into(),
        y_range: Some((0.0, 2.5)),
        series: vec![
            Series::VSegments { label: "feasible set V (exhaustive search)".into(), segments, color: colors::GREEN },
            Series::Line { label: "target".into(), points: pts(&|r| r.eta_target), color: colors::BLUE, dashed: true },
            Series::Line {
                label: "optimal (OP)".into(),
                points: pts(&|r| r.eta_opt),
                color: colors::BLACK,
                dashed: false,
            },
        ],
    };
    let axis_panel = |a: usize, name: &str| {
        let b = run.step.polygon.axis(a);
        Panel {
            title: format!("{title}: CoP and CoM along {name}"),
            x_label: "time (s)".into(),
            y_label: format!("{name} (m)"),
            y_range: None,
            series: vec![
                Series::HLine { label: "support polygon".into(), y: b.lo, color: colors::GREY },
                Series::HLine { label: String::new(), y: b.hi, color: colors::GREY },
                Series::Line {
                    label: format!("CoP u_{name}"),
                    points: pts(&|r| r.cop[a]),
                    color: colors::ORANGE,
                    dashed: false,
                },
                Series::Line {
                    label: format!("CoM c_{name}"),
                    points: pts(&|r| r.state.axis(a).pos),
                    color: colors::RED,
                    dashed: false,
                },
            ],
        }
    };
    vec![vel, axis_panel(1, "y"), axis_panel(0, "x")]
}

/// Writes `<name>.csv`, `<name>_feasible.csv` and `<name>.png` into `dir`.
pub fn write_run(run: &DemoRun, dir: &Path, name: &str, title: &str) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    std::fs::write(dir.join(format!("{name}.csv")), run_csv(run))?;
    std::fs::write(dir.join(format!("{name}_feasible.csv")), run_feasible_csv(run))?;
    write_png(&dir.join(format!("{name}.png")), &run_panels(run, title), 1100, 1200)
}

/// Per-tick timing statistics (µs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchStats {
    /// Ticks timed.
    pub ticks: usize,
    /// Mean.
    pub mean_us: f64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Maximum.
    pub max_us: f64,
}

impl BenchStats {
    fn from_samples(samples: &mut [f64]) -> Option<Self> {
        if samples.is_empty() {
            return None;
        }
        let mean = samples.iter().sum::<f64>() / samples.len() as f64;
        samples.sort_by(f64::total_cmp);
        let q = |p: f64| samples[((samples.len() - 1) as f64 * p).round() as usize];
        Some(Self {
            ticks: samples.len(),
            mean_us: mean,
            p50_us: q(0.5),
            p99_us: q(0.99),
            max_us: samples[samples.len() - 1],
        })
    }
}

/// What drives the target velocity of a benchmark step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BenchScenario {
    /// A thesis profile (Figure 4.6 or 4.2).
    Profile(VelocityProfile),
    /// Stress: piecewise-constant random targets, a new normalized target
    /// velocity uniform in `[0.05, 3]` every `h` ticks, `h ∈ 1..=50` drawn
    /// from the seed (deterministic: every repetition sees the same targets).
    RandomTargets {
        /// Seed.
        seed: u64,
    },
}

/// SplitMix64 (a fixed, portable hash for the stress targets).
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl BenchScenario {
    /// Normalized target velocity `η̇ᵗ` at tick `k`, time `t`.
    pub fn eta_dot(&self, k: usize, t: f64) -> f64 {
        match *self {
            Self::Profile(p) => p.eta_dot(t),
            Self::RandomTargets { seed } => {
                let hold = 1 + splitmix64(seed) % 50;
                let u = (splitmix64(seed ^ splitmix64(k as u64 / hold)) >> 11) as f64 / (1u64 << 53) as f64;
                0.05 + 2.95 * u
            }
        }
    }

    /// Short name (CSV, JSON).
    pub fn name(&self) -> String {
        match *self {
            Self::Profile(VelocityProfile::Oscillating { .. }) => "figure_4_6".into(),
            Self::Profile(VelocityProfile::SlowDown { .. }) => "figure_4_2".into(),
            Self::RandomTargets { seed } => format!("random_{seed}"),
        }
    }
}

/// One tick index of a benchmark step: its timing and its work.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchTick {
    /// Index in [`BenchReport::scenarios`].
    pub scenario: usize,
    /// Tick index within the step (0 = first tick after set-up).
    pub index: usize,
    /// Time since the start of the step at the tick (s).
    pub time: f64,
    /// Fastest of the repetitions of this tick (µs).
    pub min_us: f64,
    /// Plan source of the tick.
    pub source: PlanSource,
    /// Closed-form feasibility tests run.
    pub feasibility_checks: u32,
    /// QPs (pairs of axis QPs) solved.
    pub qp_solves: u32,
    /// Goldfarb–Idnani active-set changes summed over the tick's QPs.
    pub qp_iterations: u32,
}

/// Statistics of a set of benchmark steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchSection {
    /// Per tick index, the fastest of the repetitions of the whole step (the
    /// same tick from the same state, so the same work each time; the
    /// minimum drops the preemptions and interrupts of a shared machine,
    /// which do not hit the same tick of every repetition). Statistics over
    /// the tick indices; their max is the slowest tick of the algorithm.
    pub per_tick: BenchStats,
    /// Every tick of every repetition, timed once as it ran (includes OS noise).
    pub raw: BenchStats,
    /// The tick index whose fastest time is the largest (`per_tick.max_us`).
    pub slowest: BenchTick,
    /// The tick index with the most work (QP iterations, then QP solves,
    /// then feasibility tests).
    pub most_work: BenchTick,
    /// Largest feasibility tests, QP solves and QP iterations of a tick.
    pub max_work: (u32, u32, u32),
}

impl BenchSection {
    fn from_ticks(ticks: &[BenchTick], raw: &mut [f64]) -> Option<Self> {
        let slowest = *ticks.iter().max_by(|a, b| a.min_us.total_cmp(&b.min_us))?;
        let most_work = *ticks.iter().max_by_key(|t| (t.qp_iterations, t.qp_solves, t.feasibility_checks))?;
        let max_work = ticks
            .iter()
            .fold((0, 0, 0), |m, t| (m.0.max(t.feasibility_checks), m.1.max(t.qp_solves), m.2.max(t.qp_iterations)));
        let mut per: Vec<f64> = ticks.iter().map(|t| t.min_us).collect();
        Some(Self {
            per_tick: BenchStats::from_samples(&mut per)?,
            raw: BenchStats::from_samples(raw)?,
            slowest,
            most_work,
            max_work,
        })
    }
}

/// Result of [`bench_op`].
#[derive(Clone, Debug, PartialEq)]
pub struct BenchReport {
    /// The Figure 4.6 and Figure 4.2 steps.
    pub thesis: BenchSection,
    /// The random-target steps, if any were run.
    pub stress: Option<BenchSection>,
    /// Repetitions of each step.
    pub repetitions: usize,
    /// The a-priori bound on the work of one tick.
    pub bound: WorkBound,
    /// The scenarios, thesis profiles first.
    pub scenarios: Vec<BenchScenario>,
    /// Per tick index of every scenario.
    pub ticks: Vec<BenchTick>,
}

/// The timed call of [`bench_op`]: one [`FreeFinalTimePlanner::tick`], never
/// inlined, so that the timed region is exactly this call (and profilers
/// such as `valgrind --tool=callgrind --dump-after=…::bench_tick` can count
/// the instructions of each tick).
#[inline(never)]
pub fn bench_tick(planner: &mut FreeFinalTimePlanner, raw_velocity: f64) -> Result<TickOutput, PlanningError> {
    std::hint::black_box(planner.tick(std::hint::black_box(raw_velocity)))
}

/// Runs the step of `scenario` once from a fresh planner (set up outside
/// the timed region), timing every tick through [`bench_tick`]. The first
/// run (`ticks` empty) records one [`BenchTick`] per tick index; later runs
/// check that they do the same work tick by tick and keep the fastest time.
/// Every timing is appended to `raw` when `timed`.
fn bench_run(
    step: &NominalStep,
    settings: PlannerSettings,
    index: usize,
    scenario: BenchScenario,
    ticks: &mut Vec<BenchTick>,
    times: &mut Vec<f64>,
) -> Result<(), PlanningError> {
    let nominal_velocity = step.path_length / step.duration;
    let not_deterministic = PlanningError::InvalidInput("the benchmark step is not deterministic");
    let record = ticks.is_empty();
    let mut planner = FreeFinalTimePlanner::new(*step, settings)?;
    times.clear();
    let mut k = 0usize;
    while !planner.is_finished() {
        let time = planner.elapsed();
        let v = scenario.eta_dot(k, time) * nominal_velocity;
        let t0 = Instant::now();
        let out = bench_tick(&mut planner, v);
        let el = t0.elapsed().as_secs_f64() * 1e6;
        let out = out?;
        times.push(el);
        if record {
            ticks.push(BenchTick {
                scenario: index,
                index: k,
                time,
                min_us: f64::INFINITY,
                source: out.source,
                feasibility_checks: out.feasibility_checks,
                qp_solves: out.qp_solves,
                qp_iterations: out.qp_iterations,
            });
        } else {
            let t = ticks.get_mut(k).ok_or(not_deterministic.clone())?;
            if (t.source, t.qp_iterations, t.feasibility_checks)
                != (out.source, out.qp_iterations, out.feasibility_checks)
            {
                return Err(not_deterministic);
            }
            t.min_us = t.min_us.min(el);
        }
        k += 1;
    }
    if k != ticks.len() {
        return Err(not_deterministic);
    }
    Ok(())
}

/// Times `planner.tick` over the nominal step `step`: the Figure 4.6 and
/// Figure 4.2 steps ([`BenchReport::thesis`]) and `stress_steps` steps of
/// random targets ([`BenchReport::stress`]). Each step is run once untimed
/// (warm-up), then `repetitions` times from a fresh planner, every tick
/// timed once (through [`bench_tick`]); the repetitions go round all the
/// steps, so those of one step are spread over the whole benchmark. The planner is deterministic, so
/// tick `k` of every repetition starts from the same state and does the
/// same work (checked: the work counters must agree); per tick index the
/// fastest repetition is kept, and all timings go to the raw statistics.
pub fn bench_op(
    step: &NominalStep,
    settings: PlannerSettings,
    repetitions: usize,
    stress_steps: usize,
) -> Result<BenchReport, PlanningError> {
    if repetitions == 0 {
        return Err(PlanningError::InvalidInput("at least one repetition is needed"));
    }
    let mut scenarios = vec![
        BenchScenario::Profile(VelocityProfile::figure_4_6()),
        BenchScenario::Profile(VelocityProfile::figure_4_2()),
    ];
    scenarios.extend((0..stress_steps as u64).map(|seed| BenchScenario::RandomTargets { seed }));
    // Warm-up: one untimed run of each step records its work. Then the
    // repetitions go round all the steps, so that the runs of one step are
    // spread over the whole benchmark rather than back to back (a burst of
    // load on the machine then slows only some of them).
    let mut per_scenario: Vec<Vec<BenchTick>> = vec![Vec::new(); scenarios.len()];
    let (mut raw, mut raw_stress, mut times) = (Vec::new(), Vec::new(), Vec::new());
    for (i, sc) in scenarios.iter().enumerate() {
        bench_run(step, settings, i, *sc, &mut per_scenario[i], &mut times)?;
    }
    for _ in 0..repetitions {
        for (i, sc) in scenarios.iter().enumerate() {
            bench_run(step, settings, i, *sc, &mut per_scenario[i], &mut times)?;
            if i < 2 { &mut raw } else { &mut raw_stress }.extend_from_slice(&times);
        }
    }
    let ticks: Vec<BenchTick> = per_scenario.into_iter().flatten().collect();
    let split = ticks.iter().position(|t| t.scenario >= 2).unwrap_or(ticks.len());
    let thesis =
        BenchSection::from_ticks(&ticks[..split], &mut raw).ok_or(PlanningError::InvalidInput("no tick was timed"))?;
    let stress = BenchSection::from_ticks(&ticks[split..], &mut raw_stress);
    Ok(BenchReport { thesis, stress, repetitions, bound: WorkBound::for_settings(&settings), scenarios, ticks })
}

/// Which Problem 4.1 the `feasible-set` report uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReportModel {
    /// The planner's discretization with `P` interior nodes.
    Discretized {
        /// `P`.
        interior_nodes: usize,
    },
    /// Continuous time (exact).
    Continuous,
}

/// Feasible sets along the nominal CoM trajectory of `synthetic`
/// (Figures 4.4 and 4.5): `samples` instants in `[0, T_nom)`, durations on a
/// grid of `grid` points over `(0, 4 T_nom]`.
pub fn feasible_set_report(
    synthetic: &SyntheticStep,
    model: ReportModel,
    samples: usize,
    grid: usize,
) -> Result<Vec<super::feasible_set::FeasibleSetSample>, PlanningError> {
    if samples == 0 || grid < 2 {
        return Err(PlanningError::InvalidInput("samples must be >= 1 and grid >= 2"));
    }
    let step = synthetic.nominal_step();
    let model = match model {
        ReportModel::Discretized { interior_nodes } => {
            FeasibilityModel::Discretized(Discretization::graded(interior_nodes)?)
        }
        ReportModel::Continuous => FeasibilityModel::Continuous,
    };
    let mut evaluator = FeasibilityEvaluator::new(step.omega, step.polygon, model)?;
    let times = time_grid(4.0 * step.duration, grid);
    let pts: Vec<(f64, f64, LipState)> = (0..samples)
        .map(|k| {
            let t = step.duration * k as f64 / samples as f64;
            (t, synthetic.abscissa(t), synthetic.state_at(t))
        })
        .collect();
    Ok(super::feasible_set::feasible_sets_along(&mut evaluator, &step, &pts, &times))
}

/// Writes `feasible_set.csv` and `feasible_set.png` (panels `𝕍_x`, `𝕍_y`,
/// `𝕍 = 𝕍_x ∩ 𝕍_y` in normalized velocity) into `dir`.
pub fn write_feasible_set(
    synthetic: &SyntheticStep,
    report: &[super::feasible_set::FeasibleSetSample],
    dir: &Path,
    label: &str,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let step = synthetic.nominal_step();
    std::fs::write(dir.join("feasible_set.csv"), super::feasible_set::feasible_sets_csv(report, &step))?;
    let nominal_velocity = step.path_length / step.duration;
    let names = ["V_x (x axis)", "V_y (y axis)", "V = V_x ∩ V_y"];
    let panels: Vec<Panel> = (0..3)
        .map(|k| {
            let segments = report
                .iter()
                .flat_map(|s| {
                    s.velocities(step.path_length)[k]
                        .iter()
                        .map(|&(a, b)| (s.time, a / nominal_velocity, (b / nominal_velocity).min(3.0)))
                        .collect::<Vec<_>>()
                })
                .collect();
            Panel {
                title: format!("Feasible velocities {} along the nominal CoM trajectory ({label})", names[k]),
                x_label: "time along the nominal step (s)".into(),
                y_label: "normalized velocity".into(),
                y_range: Some((0.0, 3.0)),
                series: vec![
                    Series::VSegments { label: "feasible".into(), segments, color: colors::GREEN },
                    Series::HLine { label: "nominal velocity".into(), y: 1.0, color: colors::BLACK },
                ],
            }
        })
        .collect();
    write_png(&dir.join("feasible_set.png"), &panels, 1100, 1200)
}
