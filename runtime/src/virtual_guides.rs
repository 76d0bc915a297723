//! Virtual Guides on the swing leg (thesis §3.1): the swing-leg joint trajectory of a step
//! reparametrised by its arc length into a path `P(σ)`, its tangent `T(σ)`, the schedule
//! velocity σ̇ of (3.14) and the path PD (3.8).
//!
//! - [`SwingPath::build`] samples the swing trajectory 𝒯^sw (3.2) of one single-support step
//!   (optionally blended at lift-off from the last joint targets, §3.2.3: [`LiftOffBlend`]),
//!   integrates its arc length s (3.3), (3.5) by 3-point Gauss–Legendre on every interval of a
//!   uniform time grid, and fits
//!   - `s(t)`: a monotone cubic Hermite (values `s(tᵢ)`, slopes `‖𝒯̇(tᵢ)‖`, Fritsch–Carlson
//!     limited), so that `s⁻¹(σ)` is one interval search plus a safeguarded Newton iteration
//!     (at most [`INVERSE_ITERATIONS`], bisection when Newton leaves its bracket);
//!   - `P(σ)`: one clamped cubic spline per joint through `(s(tᵢ), 𝒯(tᵢ))` (3.4), with the end
//!     slopes `𝒯̇/ṡ`: P, T = dP/dσ (3.7) and dT/dσ are continuous.
//! - Built once per step (at lift-off), into storage sized at start-up ([`SwingPath::new`]):
//!   neither building nor evaluating allocates.
//!
//! Gains are diagonal (`kp`, `kd` per swing joint), as in the thesis.

/// Newton iterations of `s⁻¹` at most (each halves the bracket when it is not taken).
pub const INVERSE_ITERATIONS: usize = 40;

/// The swing trajectory to build a path from: `sample(t, q, v, a)` writes 𝒯^sw, 𝒯̇^sw, 𝒯̈^sw at
/// `t` from the start of the path.
pub type SwingSample<'a> = dyn FnMut(f64, &mut [f64], &mut [f64], &mut [f64]) + 'a;

/// Errors building a path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VirtualGuidesError {
    #[error("swing path: duration {0} s must be positive and finite")]
    BadDuration(f64),
    #[error("swing path: the trajectory is not finite at t = {0} s")]
    NonFinite(f64),
    /// Thesis §3.1.2 assumes `‖𝒯̇^sw‖ > 0`: an interval without motion cannot be inverted.
    #[error("swing path: the swing leg does not move between t = {0:.4} s and {1:.4} s (arc length {2:.3e} rad)")]
    Standstill(f64, f64, f64),
    #[error("swing path: expected {expected} joints, got {got}")]
    Dimension { expected: usize, got: usize },
}

/// The lift-off smoothing of §3.2.3: `δ(t)` added to 𝒯^sw, 5th-order polynomials per joint from
/// `(δq, δv, δa)` at the start of the path to zero value, velocity and acceleration, so that the
/// swing targets stay C² across the switch SoT₁ → SoT₂. The position and velocity differences
/// are blended over the whole path; the acceleration difference over `acceleration_window`
/// seconds only (0: the whole path), because at lift-off it carries the stance tasks' feedback
/// (docs/rehabilitation-controller.md: up to 130 rad/s², which a blend over a 1 s step turns into
/// a 2 rad detour of the path; over 50 ms, 5 mrad).
#[derive(Clone, Debug, PartialEq)]
pub struct LiftOffBlend {
    /// Last swing targets minus 𝒯^sw at the start (position, velocity, acceleration).
    pub dq: Vec<f64>,
    pub dv: Vec<f64>,
    pub da: Vec<f64>,
    /// Duration of the acceleration blend [s] (0: the whole path).
    pub acceleration_window: f64,
}

impl LiftOffBlend {
    /// `δ(t)`, `δ̇(t)`, `δ̈(t)` of joint `j`, `t` from the start of a path lasting `duration`.
    pub fn eval(&self, j: usize, t: f64, duration: f64) -> [f64; 3] {
        let d = duration;
        let u = (t / d).clamp(0.0, 1.0);
        let (u2, u3, u4, u5) = (u * u, u * u * u, u * u * u * u, u * u * u * u * u);
        // Quintic Hermite basis: value, slope and curvature at 0, all zero at 1.
        let h0 = [
            1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5,
            -30.0 * u2 + 60.0 * u3 - 30.0 * u4,
            -60.0 * u + 180.0 * u2 - 120.0 * u3,
        ];
        let h1 = [
            u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5,
            1.0 - 18.0 * u2 + 32.0 * u3 - 15.0 * u4,
            -36.0 * u + 96.0 * u2 - 60.0 * u3,
        ];
        let w = if self.acceleration_window > 0.0 { self.acceleration_window.min(d) } else { d };
        let ua = (t / w).clamp(0.0, 1.0);
        let (a2, a3, a4, a5) = (ua * ua, ua * ua * ua, ua * ua * ua * ua, ua * ua * ua * ua * ua);
        let h2 = [
            0.5 * (a2 - 3.0 * a3 + 3.0 * a4 - a5),
            0.5 * (2.0 * ua - 9.0 * a2 + 12.0 * a3 - 5.0 * a4),
            0.5 * (2.0 - 18.0 * ua + 36.0 * a2 - 20.0 * a3),
        ];
        let (a, b, c) = (self.dq[j], self.dv[j] * d, self.da[j] * w * w);
        [
            a * h0[0] + b * h1[0] + c * h2[0],
            (a * h0[1] + b * h1[1]) / d + c * h2[1] / w,
            (a * h0[2] + b * h1[2]) / (d * d) + c * h2[2] / (w * w),
        ]
    }
}

/// The path P of one step (3.4), with its arc length (3.3) and inverse.
#[derive(Clone, Debug)]
pub struct SwingPath {
    dof: usize,
    intervals: usize,
    duration: f64,
    /// Knot times from the start of the path, arc length and its rate there.
    t: Vec<f64>,
    s: Vec<f64>,
    sd: Vec<f64>,
    /// Joint positions at the knots and the spline's second derivatives d²P/dσ², row-major
    /// (knot, joint).
    q: Vec<f64>,
    m: Vec<f64>,
    /// Scratch: a sample, and the tridiagonal sweep.
    qs: Vec<f64>,
    vs: Vec<f64>,
    as_: Vec<f64>,
    cp: Vec<f64>,
    dp: Vec<f64>,
    v0: Vec<f64>,
    v1: Vec<f64>,
    built: bool,
}

impl SwingPath {
    /// Storage for paths of `dof` joints on a grid of `intervals` (≥ 2) time intervals.
    pub fn new(dof: usize, intervals: usize) -> SwingPath {
        let intervals = intervals.max(2);
        let k = intervals + 1;
        SwingPath {
            dof,
            intervals,
            duration: 0.0,
            t: vec![0.0; k],
            s: vec![0.0; k],
            sd: vec![0.0; k],
            q: vec![0.0; k * dof],
            m: vec![0.0; k * dof],
            qs: vec![0.0; dof],
            vs: vec![0.0; dof],
            as_: vec![0.0; dof],
            cp: vec![0.0; k],
            dp: vec![0.0; k],
            v0: vec![0.0; dof],
            v1: vec![0.0; dof],
            built: false,
        }
    }

    pub fn dof(&self) -> usize {
        self.dof
    }
    /// Whether [`SwingPath::build`] succeeded since the last [`SwingPath::clear`].
    pub fn is_built(&self) -> bool {
        self.built
    }
    pub fn clear(&mut self) {
        self.built = false;
    }
    /// L_max, the length of the path in joint space [rad].
    pub fn length(&self) -> f64 {
        self.s[self.intervals]
    }
    /// Duration of the swing trajectory the path was built from [s].
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Builds the path of the swing trajectory `sample(t, q, v, a)` (𝒯^sw, 𝒯̇^sw, 𝒯̈^sw at `t`
    /// from the start of the path, `t ∈ [0, duration]`), plus `blend` if given. Allocates
    /// nothing.
    pub fn build(
        &mut self,
        duration: f64,
        sample: &mut SwingSample<'_>,
        blend: Option<&LiftOffBlend>,
    ) -> Result<(), VirtualGuidesError> {
        self.built = false;
        if !(duration.is_finite() && duration > 0.0) {
            return Err(VirtualGuidesError::BadDuration(duration));
        }
        if let Some(b) = blend
            && (b.dq.len() != self.dof || b.dv.len() != self.dof || b.da.len() != self.dof)
        {
            return Err(VirtualGuidesError::Dimension { expected: self.dof, got: b.dq.len() });
        }
        self.duration = duration;
        let (n, dof) = (self.intervals, self.dof);
        let h = duration / n as f64;
        // Gauss–Legendre, 3 points on [0, 1].
        const GL_X: [f64; 3] = [0.112_701_665_379_258_3, 0.5, 0.887_298_334_620_741_7];
        const GL_W: [f64; 3] = [5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0];
        let mut speed_at = |this: &mut SwingPath, t: f64, store: Option<usize>| -> Result<f64, VirtualGuidesError> {
            sample(t, &mut this.qs, &mut this.vs, &mut this.as_);
            let mut n2 = 0.0;
            for j in 0..dof {
                let (mut q, mut v) = (this.qs[j], this.vs[j]);
                if let Some(b) = blend {
                    let d = b.eval(j, t, duration);
                    q += d[0];
                    v += d[1];
                }
                if !(q.is_finite() && v.is_finite()) {
                    return Err(VirtualGuidesError::NonFinite(t));
                }
                n2 += v * v;
                if let Some(k) = store {
                    this.q[k * dof + j] = q;
                    if k == 0 {
                        this.v0[j] = v;
                    } else if k == n {
                        this.v1[j] = v;
                    }
                }
            }
            Ok(n2.sqrt())
        };
        for k in 0..=n {
            let t = if k == n { duration } else { k as f64 * h };
            self.t[k] = t;
            self.sd[k] = speed_at(self, t, Some(k))?;
        }
        self.s[0] = 0.0;
        for k in 0..n {
            let mut ds = 0.0;
            let t0 = self.t[k];
            for (x, w) in GL_X.iter().zip(GL_W) {
                ds += w * speed_at(self, t0 + x * h, None)?;
            }
            self.s[k + 1] = self.s[k] + ds * h;
        }
        let total = self.s[n];
        for k in 0..n {
            let ds = self.s[k + 1] - self.s[k];
            if ds.is_nan() || ds <= 1e-9 * total.max(1e-12) {
                return Err(VirtualGuidesError::Standstill(self.t[k], self.t[k + 1], ds));
            }
        }
        // Fritsch–Carlson: keep s(t) monotone on every interval.
        for k in 0..n {
            let delta = (self.s[k + 1] - self.s[k]) / h;
            let (a, b) = (self.sd[k] / delta, self.sd[k + 1] / delta);
            let r = a * a + b * b;
            if r > 9.0 {
                let tau = 3.0 / r.sqrt();
                self.sd[k] = tau * a * delta;
                self.sd[k + 1] = tau * b * delta;
            }
        }
        // Clamped cubic spline per joint through (s_k, q_k), end slopes 𝒯̇/ṡ (or the chord).
        for j in 0..dof {
            let slope = |v: f64, sd: f64, chord: f64| if sd > 1e-9 { v / sd } else { chord };
            let c0 = (self.q[dof + j] - self.q[j]) / (self.s[1] - self.s[0]);
            let c1 = (self.q[n * dof + j] - self.q[(n - 1) * dof + j]) / (self.s[n] - self.s[n - 1]);
            let d0 = slope(self.v0[j], self.sd[0], c0);
            let d1 = slope(self.v1[j], self.sd[n], c1);
            // Tridiagonal system for the second derivatives M_k (Thomas algorithm).
            let hk = |k: usize| self.s[k + 1] - self.s[k];
            let y = |k: usize| self.q[k * dof + j];
            for k in 0..=n {
                let (a, b, c, r) = if k == 0 {
                    (0.0, hk(0) / 3.0, hk(0) / 6.0, (y(1) - y(0)) / hk(0) - d0)
                } else if k == n {
                    (hk(n - 1) / 6.0, hk(n - 1) / 3.0, 0.0, d1 - (y(n) - y(n - 1)) / hk(n - 1))
                } else {
                    (
                        hk(k - 1) / 6.0,
                        (hk(k - 1) + hk(k)) / 3.0,
                        hk(k) / 6.0,
                        (y(k + 1) - y(k)) / hk(k) - (y(k) - y(k - 1)) / hk(k - 1),
                    )
                };
                if k == 0 {
                    self.cp[0] = c / b;
                    self.dp[0] = r / b;
                } else {
                    let den = b - a * self.cp[k - 1];
                    self.cp[k] = c / den;
                    self.dp[k] = (r - a * self.dp[k - 1]) / den;
                }
            }
            self.m[n * dof + j] = self.dp[n];
            for k in (0..n).rev() {
                self.m[k * dof + j] = self.dp[k] - self.cp[k] * self.m[(k + 1) * dof + j];
            }
        }
        self.built = true;
        Ok(())
    }

    /// Interval of the knot grid holding arc length `sigma` (clamped).
    fn interval_of_sigma(&self, sigma: f64) -> usize {
        let n = self.intervals;
        self.s[1..n].partition_point(|&s| s <= sigma)
    }

    /// `P(σ)`, `T(σ)` and `dT/dσ` into `p`, `tangent`, `curvature` (each `dof` long); σ clamped
    /// into [0, L_max].
    pub fn eval(&self, sigma: f64, p: &mut [f64], tangent: &mut [f64], curvature: &mut [f64]) {
        let sigma = if sigma.is_nan() { 0.0 } else { sigma.clamp(0.0, self.length()) };
        let k = self.interval_of_sigma(sigma);
        let dof = self.dof;
        let h = self.s[k + 1] - self.s[k];
        let (a, b) = ((self.s[k + 1] - sigma) / h, (sigma - self.s[k]) / h);
        for j in 0..dof {
            let (y0, y1) = (self.q[k * dof + j], self.q[(k + 1) * dof + j]);
            let (m0, m1) = (self.m[k * dof + j], self.m[(k + 1) * dof + j]);
            p[j] = a * y0 + b * y1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0;
            tangent[j] = (y1 - y0) / h + ((1.0 - 3.0 * a * a) * m0 + (3.0 * b * b - 1.0) * m1) * h / 6.0;
            curvature[j] = a * m0 + b * m1;
        }
    }

    /// `s(t)` and `ṡ(t)`, `t` from the start of the path (clamped into [0, duration]).
    pub fn arc_length(&self, t: f64) -> (f64, f64) {
        let [s, sd, _] = self.arc_length_derivatives(t);
        (s, sd)
    }

    /// `s(t)`, `ṡ(t)` and `s̈(t)` of the Hermite fit.
    pub fn arc_length_derivatives(&self, t: f64) -> [f64; 3] {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, self.duration) };
        let n = self.intervals;
        let h = self.duration / n as f64;
        let k = ((t / h) as usize).min(n - 1);
        let u = (t - self.t[k]) / h;
        let (p0, p1, m0, m1) = (self.s[k], self.s[k + 1], self.sd[k] * h, self.sd[k + 1] * h);
        let (p, d) = hermite(p0, p1, m0, m1, u);
        let dd = (12.0 * u - 6.0) * p0 + (6.0 * u - 4.0) * m0 + (-12.0 * u + 6.0) * p1 + (6.0 * u - 2.0) * m1;
        [p, d / h, dd / (h * h)]
    }

    /// `s⁻¹(σ)`: the time from the start of the path at which the arc length is σ (clamped into
    /// [0, L_max]); bounded work: an interval search and at most [`INVERSE_ITERATIONS`]
    /// safeguarded Newton steps.
    pub fn time_at(&self, sigma: f64) -> f64 {
        let sigma = if sigma.is_nan() { 0.0 } else { sigma.clamp(0.0, self.length()) };
        let k = self.interval_of_sigma(sigma);
        let h = self.duration / self.intervals as f64;
        let (s0, s1, d0, d1) = (self.s[k], self.s[k + 1], self.sd[k] * h, self.sd[k + 1] * h);
        let (mut lo, mut hi) = (0.0, 1.0);
        let mut u = (sigma - s0) / (s1 - s0);
        for _ in 0..INVERSE_ITERATIONS {
            let (f, df) = hermite(s0, s1, d0, d1, u);
            let r = f - sigma;
            if r.abs() <= 1e-13 * (1.0 + s1.abs()) {
                break;
            }
            if r > 0.0 {
                hi = u;
            } else {
                lo = u;
            }
            let newton = u - r / df;
            u = if df > 0.0 && newton > lo && newton < hi { newton } else { 0.5 * (lo + hi) };
        }
        self.t[k] + u * h
    }

    /// The nearest neighbour of (3.15): `argmin_σ ‖P(σ) − q‖²`, by a scan of the knots and a
    /// golden-section search around the best one (bounded work).
    pub fn nearest_neighbour(&self, q: &[f64]) -> f64 {
        let dof = self.dof;
        let dist = |k: usize| (0..dof).map(|j| (self.q[k * dof + j] - q[j]).powi(2)).sum::<f64>();
        let best = (0..=self.intervals).min_by(|&a, &b| dist(a).total_cmp(&dist(b))).unwrap_or(0);
        let (mut a, mut b) = (self.s[best.saturating_sub(1)], self.s[(best + 1).min(self.intervals)]);
        let mut p = [0.0f64; 32];
        let mut t = [0.0f64; 32];
        let mut c = [0.0f64; 32];
        let mut g = |sigma: f64| {
            let d = dof.min(32);
            self.eval(sigma, &mut p[..d], &mut t[..d], &mut c[..d]);
            (0..d).map(|j| (p[j] - q[j]).powi(2)).sum::<f64>()
        };
        let r = 0.5 * (5f64.sqrt() - 1.0);
        let (mut x1, mut x2) = (b - r * (b - a), a + r * (b - a));
        let (mut f1, mut f2) = (g(x1), g(x2));
        for _ in 0..60 {
            if f1 < f2 {
                b = x2;
                x2 = x1;
                f2 = f1;
                x1 = b - r * (b - a);
                f1 = g(x1);
            } else {
                a = x1;
                x1 = x2;
                f1 = f2;
                x2 = a + r * (b - a);
                f2 = g(x2);
            }
        }
        0.5 * (a + b)
    }
}

/// Cubic Hermite on u ∈ [0, 1] with end values p0, p1 and end slopes (per unit u) m0, m1:
/// value and d/du.
fn hermite(p0: f64, p1: f64, m0: f64, m1: f64, u: f64) -> (f64, f64) {
    let (u2, u3) = (u * u, u * u * u);
    let v = (2.0 * u3 - 3.0 * u2 + 1.0) * p0 + (u3 - 2.0 * u2 + u) * m0 + (-2.0 * u3 + 3.0 * u2) * p1 + (u3 - u2) * m1;
    let d = (6.0 * u2 - 6.0 * u) * p0
        + (3.0 * u2 - 4.0 * u + 1.0) * m0
        + (-6.0 * u2 + 6.0 * u) * p1
        + (3.0 * u2 - 2.0 * u) * m1;
    (v, d)
}

/// The schedule velocity of (3.14): `σ̇ = Tᵀ [K_p (q − P) + K_d q̇] / (Tᵀ K_d T)`, the σ̇ that
/// nullifies the projection of the path PD (3.8) on the tangent (3.13). Diagonal gains. The
/// formula is `optimal_planning::free_final_time::virtual_guide_velocity`'s (the planner's input (4.8)); here a
/// degenerate case (zero denominator, non-finite data, mismatched lengths) gives σ̇ = 0: the
/// guide holds still.
pub fn schedule_velocity(p: &[f64], tangent: &[f64], q: &[f64], v: &[f64], kp: &[f64], kd: &[f64]) -> f64 {
    crate::optimal_planning::free_final_time::virtual_guide_velocity(tangent, q, p, v, kp, kd).unwrap_or(0.0)
}

/// The path PD of (3.8): `τ = K_p (P(σ) − q) + K_d (T(σ) σ̇ − q̇)` into `out`.
#[allow(clippy::too_many_arguments)]
pub fn path_pd(
    p: &[f64],
    tangent: &[f64],
    sigma_dot: f64,
    q: &[f64],
    v: &[f64],
    kp: &[f64],
    kd: &[f64],
    out: &mut [f64],
) {
    for j in 0..p.len() {
        out[j] = kp[j] * (p[j] - q[j]) + kd[j] * (tangent[j] * sigma_dot - v[j]);
    }
}
