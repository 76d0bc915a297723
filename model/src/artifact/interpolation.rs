//! The collocation's own interpolation between knots (formulas in
//! `docs/artifact-format.md`, "Interpolation"; Kelly 2017, "An Introduction
//! to Trajectory Optimization", SIAM Review 59(4), the interpolation
//! subsections of §3 (trapezoidal) and §4 (Hermite–Simpson)).
//!
//! On a mesh segment [t_k, t_{k+1}], h = t_{k+1} − t_k, s = t − t_k, σ = s/h:
//!
//! - Hermite–Simpson: q cubic Hermite through (q_k, v_k, q_{k+1}, v_{k+1}),
//!   v cubic Hermite through (v_k, a_k, v_{k+1}, a_{k+1}); a, τ, contact
//!   wrenches, CoP and DCM quadratic (Lagrange) through the values at t_k,
//!   the midpoint and t_{k+1}. The CoM position and velocity are Hermite
//!   cubics like q and v, its acceleration quadratic like a.
//! - Trapezoidal: a, τ, wrenches, CoP, DCM linear; v = v_k + a_k s +
//!   (a_{k+1} − a_k) s²/(2h); q = q_k + v_k s + (v_{k+1} − v_k) s²/(2h); the
//!   CoM likewise.
//!
//! The Hermite forms keep q and v continuous at every knot whatever the
//! solver's residual defects; at a converged solution they coincide with
//! Kelly's integrated-quadrature forms.

use super::{Artifact, Knot, Transcription};

/// The trajectory at one instant, as returned by [`Artifact::sample`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sample {
    /// The time sampled, after clamping into [0, T].
    pub t: f64,
    /// Index in [`Artifact::domains`] of the domain active at `t` (the later
    /// one at a boundary).
    pub domain: usize,
    pub q: Vec<f64>,
    pub v: Vec<f64>,
    pub a: Vec<f64>,
    pub tau: Vec<f64>,
    /// One per contact of `domain`.
    pub wrenches: Vec<[f64; 6]>,
    pub com: [f64; 3],
    pub com_vel: [f64; 3],
    pub com_acc: [f64; 3],
    /// CoP (2.9), interpolated (not recomputed from the wrenches).
    pub cop: [f64; 2],
    /// DCM (2.8), interpolated (not recomputed from the CoM).
    pub dcm: [f64; 2],
}

impl Sample {
    /// A sample sized for `artifact`, so that [`Artifact::sample_into`]
    /// never allocates.
    pub fn for_artifact(artifact: &Artifact) -> Sample {
        let h = &artifact.header;
        let max_contacts = artifact.domains.iter().map(|d| d.contacts.len()).max().unwrap_or(0);
        Sample {
            q: vec![0.0; h.nq],
            v: vec![0.0; h.nv],
            a: vec![0.0; h.nv],
            tau: vec![0.0; artifact.actuated.len()],
            wrenches: Vec::with_capacity(max_contacts),
            ..Sample::default()
        }
    }
}

/// Cubic Hermite on the unit interval: value from (x0, dx0, x1, dx1), the
/// derivatives already scaled by h.
#[derive(Clone, Copy)]
struct Hermite([f64; 4]);

impl Hermite {
    fn new(sigma: f64, h: f64) -> Hermite {
        let (s, m) = (sigma, 1.0 - sigma);
        Hermite([(1.0 + 2.0 * s) * m * m, h * s * m * m, s * s * (3.0 - 2.0 * s), -h * s * s * m])
    }
    fn eval(&self, x0: f64, dx0: f64, x1: f64, dx1: f64) -> f64 {
        let b = &self.0;
        b[0] * x0 + b[1] * dx0 + b[2] * x1 + b[3] * dx1
    }
}

/// Weights of a value's interpolation from (start, midpoint, end) — Lagrange
/// quadratic on {0, ½, 1} for Hermite–Simpson, linear for trapezoidal (the
/// midpoint weight is then 0).
#[derive(Clone, Copy)]
struct Weights([f64; 3]);

impl Weights {
    fn eval(&self, x0: f64, xc: f64, x1: f64) -> f64 {
        self.0[0] * x0 + self.0[1] * xc + self.0[2] * x1
    }
}

enum Scheme {
    HermiteSimpson(Hermite),
    /// (s, s²/(2h))
    Trapezoidal(f64, f64),
}

impl Scheme {
    /// Position-like x from its derivative dx (q from v, v from a, c from ċ).
    fn integrate(&self, x0: f64, dx0: f64, x1: f64, dx1: f64) -> f64 {
        match self {
            Scheme::HermiteSimpson(hm) => hm.eval(x0, dx0, x1, dx1),
            Scheme::Trapezoidal(s, s2) => x0 + dx0 * s + (dx1 - dx0) * s2,
        }
    }
}

impl Artifact {
    /// The trajectory at time `t`, clamped into [0, T] (NaN samples 0).
    /// Allocates; see [`Artifact::sample_into`] for the real-time path.
    pub fn sample(&self, t: f64) -> Sample {
        let mut out = Sample::for_artifact(self);
        self.sample_into(t, &mut out);
        out
    }

    /// [`Artifact::sample`] into `out`, without allocating once `out` has
    /// the artifact's sizes ([`Sample::for_artifact`]).
    ///
    /// `self` must satisfy [`Artifact::validate`] (every artifact returned
    /// by [`Artifact::read`] does); otherwise this may panic.
    pub fn sample_into(&self, t: f64, out: &mut Sample) {
        let knots = &self.knots;
        let (first, last) = (&knots[0], &knots[knots.len() - 1]);
        let t = if t.is_nan() { first.t } else { t.clamp(first.t, last.t) };
        if t >= last.t {
            copy_knot(last, t, out);
            return;
        }
        // The last knot with knot.t ≤ t: at a boundary the first knot of the
        // later domain. It is never the last knot of its domain (that one
        // shares its t with the next domain's first knot, or is the end).
        let mut k = knots.partition_point(|k| k.t <= t) - 1;
        if knots[k].is_midpoint {
            k -= 1;
        }
        self.interpolate_from(k, t, out);
    }

    /// [`Artifact::sample_into`] within domain `d`: `t` is clamped into the
    /// domain, and at its end the domain's own last knot is taken (not the
    /// next domain's first one, which shares its time, q and v but not a,
    /// τ or the wrenches). For players that loop a domain.
    pub fn sample_domain_into(&self, d: usize, t: f64, out: &mut Sample) {
        let knots = &self.knots;
        let dom = &self.domains[d];
        let t = if t.is_nan() { dom.t_start } else { t.clamp(dom.t_start, dom.t_start + dom.duration) };
        let end = knots.partition_point(|k| (k.domain as usize) <= d) - 1;
        if t >= knots[end].t {
            copy_knot(&knots[end], t, out);
            return;
        }
        let mut k = knots.partition_point(|k| (k.domain as usize) < d || (k.domain as usize == d && k.t <= t)) - 1;
        if knots[k].is_midpoint {
            k -= 1;
        }
        self.interpolate_from(k, t, out);
    }

    /// The interpolation on the interval starting at mesh knot `k`, at `t`.
    fn interpolate_from(&self, k: usize, t: f64, out: &mut Sample) {
        let knots = &self.knots;
        let hs = self.header.transcription == Transcription::HermiteSimpson;
        let k0 = &knots[k];
        let (kc, k1) = if hs { (&knots[k + 1], &knots[k + 2]) } else { (k0, &knots[k + 1]) };
        let h = k1.t - k0.t;
        let s = t - k0.t;
        let sigma = s / h;
        let (scheme, w) = if hs {
            let l0 = (1.0 - sigma) * (1.0 - 2.0 * sigma);
            let lc = 4.0 * sigma * (1.0 - sigma);
            let l1 = sigma * (2.0 * sigma - 1.0);
            (Scheme::HermiteSimpson(Hermite::new(sigma, h)), Weights([l0, lc, l1]))
        } else {
            (Scheme::Trapezoidal(s, s * s / (2.0 * h)), Weights([1.0 - sigma, 0.0, sigma]))
        };

        out.t = t;
        out.domain = k0.domain as usize;
        out.q.resize(k0.q.len(), 0.0);
        out.v.resize(k0.v.len(), 0.0);
        out.a.resize(k0.a.len(), 0.0);
        out.tau.resize(k0.tau.len(), 0.0);
        out.wrenches.resize(k0.wrenches.len(), [0.0; 6]);
        for i in 0..k0.q.len() {
            out.q[i] = scheme.integrate(k0.q[i], k0.v[i], k1.q[i], k1.v[i]);
        }
        for i in 0..k0.v.len() {
            out.v[i] = scheme.integrate(k0.v[i], k0.a[i], k1.v[i], k1.a[i]);
            out.a[i] = w.eval(k0.a[i], kc.a[i], k1.a[i]);
        }
        for i in 0..k0.tau.len() {
            out.tau[i] = w.eval(k0.tau[i], kc.tau[i], k1.tau[i]);
        }
        for (c, f) in out.wrenches.iter_mut().enumerate() {
            for (j, x) in f.iter_mut().enumerate() {
                *x = w.eval(k0.wrenches[c][j], kc.wrenches[c][j], k1.wrenches[c][j]);
            }
        }
        for i in 0..3 {
            out.com[i] = scheme.integrate(k0.com[i], k0.com_vel[i], k1.com[i], k1.com_vel[i]);
            out.com_vel[i] = scheme.integrate(k0.com_vel[i], k0.com_acc[i], k1.com_vel[i], k1.com_acc[i]);
            out.com_acc[i] = w.eval(k0.com_acc[i], kc.com_acc[i], k1.com_acc[i]);
        }
        for i in 0..2 {
            out.cop[i] = w.eval(k0.cop[i], kc.cop[i], k1.cop[i]);
            out.dcm[i] = w.eval(k0.dcm[i], kc.dcm[i], k1.dcm[i]);
        }
    }
}

fn copy_knot(k: &Knot, t: f64, out: &mut Sample) {
    out.t = t;
    out.domain = k.domain as usize;
    for (dst, src) in [(&mut out.q, &k.q), (&mut out.v, &k.v), (&mut out.a, &k.a), (&mut out.tau, &k.tau)] {
        dst.clear();
        dst.extend_from_slice(src);
    }
    out.wrenches.clear();
    out.wrenches.extend_from_slice(&k.wrenches);
    out.com = k.com;
    out.com_vel = k.com_vel;
    out.com_acc = k.com_acc;
    out.cop = k.cop;
    out.dcm = k.dcm;
}
