//! Direct collocation (thesis §2.2.1): the layout of the NLP variables over
//! collocation points, and the defect constraints of Hermite–Simpson
//! (separated form) and trapezoidal transcriptions.

use crate::problem::{Method, Problem};

/// One collocation point: a mesh knot or a Hermite–Simpson midpoint.
///
/// Times, interval lengths and quadrature weights are those of the nominal
/// durations ([`crate::problem::Duration::nominal`]); a domain whose
/// duration is free stretches them all by `T / T_nominal`
/// ([`Layout::ratio`], [`Layout::times`]).
#[derive(Clone, Debug)]
pub struct Point {
    pub domain: usize,
    /// Nominal time [s] from the start of the gait.
    pub t: f64,
    pub is_mid: bool,
    /// First / last mesh knot of its domain.
    pub first: bool,
    pub last: bool,
    /// Offset of the point's variables in x.
    pub offset: usize,
    /// Contact feet of the domain (indices into `Problem::feet`).
    pub contacts: Vec<usize>,
    /// How each contact touches the ground, and the frame its wrench acts
    /// at (parallel to `contacts`; see [`crate::problem::Domain`]).
    pub edges: Vec<crate::problem::Edge>,
    pub frames: Vec<exo_model::FrameId>,
    /// Quadrature weight of the running cost at this point.
    pub weight: f64,
}

/// One collocation interval between mesh knots `k0` and `k1` (point indices).
#[derive(Clone, Copy, Debug)]
pub struct Interval {
    pub domain: usize,
    pub k0: usize,
    pub mid: Option<usize>,
    pub k1: usize,
    pub h: f64,
}

/// Variables of every point, in time order:
/// `[q (nq), v (nv), a (nv), τ (nu), wrenches (6 per contact)]`, then one
/// duration per domain (fixed by its bounds when the domain's is fixed).
/// The mesh is uniform within a domain: `h = T / intervals`.
#[derive(Clone, Debug)]
pub struct Layout {
    pub method: Method,
    pub nq: usize,
    pub nv: usize,
    pub nu: usize,
    pub points: Vec<Point>,
    pub intervals: Vec<Interval>,
    /// Number of variables.
    pub n: usize,
    /// For each domain, its first and last mesh-knot point indices.
    pub domain_ends: Vec<(usize, usize)>,
    /// Index in x of each domain's duration.
    pub duration_var: Vec<usize>,
    /// Each domain's nominal duration.
    pub nominal_duration: Vec<f64>,
}

impl Layout {
    pub fn new(problem: &Problem) -> Layout {
        let method = problem.spec.transcription.method;
        let nq = problem.model.nq();
        let nv = problem.model.nv();
        let nu = problem.model.actuated().count();
        let mut points: Vec<Point> = Vec::new();
        let mut intervals = Vec::new();
        let mut domain_ends = Vec::new();
        let mut offset = 0;
        let mut t0 = 0.0;
        for (j, d) in problem.domains.iter().enumerate() {
            let n = d.spec.intervals;
            let h = d.spec.duration.nominal() / n as f64;
            let mut push = |t: f64, is_mid: bool, first: bool, last: bool, weight: f64, points: &mut Vec<Point>| {
                points.push(Point {
                    domain: j,
                    t,
                    is_mid,
                    first,
                    last,
                    offset,
                    contacts: d.contacts.clone(),
                    edges: d.edges.clone(),
                    frames: d.contact_frames.clone(),
                    weight,
                });
                offset += nq + 2 * nv + nu + 6 * d.contacts.len();
                points.len() - 1
            };
            let (w_end, w_mid) = match method {
                Method::HermiteSimpson => (h / 6.0, 4.0 * h / 6.0),
                Method::Trapezoidal => (h / 2.0, 0.0),
            };
            let first = push(t0, false, true, n == 0, w_end, &mut points);
            let mut k0 = first;
            for i in 0..n {
                let mid = match method {
                    Method::HermiteSimpson => {
                        Some(push(t0 + (i as f64 + 0.5) * h, true, false, false, w_mid, &mut points))
                    }
                    Method::Trapezoidal => None,
                };
                let last = i + 1 == n;
                let k1 = push(t0 + (i + 1) as f64 * h, false, false, last, w_end, &mut points);
                if !last {
                    points[k1].weight += w_end; // shared by two intervals
                }
                intervals.push(Interval { domain: j, k0, mid, k1, h });
                k0 = k1;
            }
            domain_ends.push((first, k0));
            t0 += d.spec.duration.nominal();
        }
        let duration_var = (0..problem.domains.len()).map(|j| offset + j).collect();
        let nominal_duration = problem.domains.iter().map(|d| d.spec.duration.nominal()).collect();
        Layout {
            method,
            nq,
            nv,
            nu,
            points,
            intervals,
            n: offset + problem.domains.len(),
            domain_ends,
            duration_var,
            nominal_duration,
        }
    }
    /// `T / T_nominal` of domain `d` at x: the factor on its interval
    /// lengths and quadrature weights.
    #[inline]
    pub fn ratio(&self, x: &[f64], d: usize) -> f64 {
        x[self.duration_var[d]] / self.nominal_duration[d]
    }
    /// Each domain's duration at x.
    pub fn durations(&self, x: &[f64]) -> Vec<f64> {
        self.duration_var.iter().map(|&i| x[i]).collect()
    }
    /// The time of every point at x (free durations stretch their domain).
    pub fn times(&self, x: &[f64]) -> Vec<f64> {
        let mut start = 0.0;
        let mut out = vec![0.0; self.points.len()];
        for (d, &(a, b)) in self.domain_ends.iter().enumerate() {
            let r = self.ratio(x, d);
            let t0 = self.points[a].t;
            for (o, pt) in out[a..=b].iter_mut().zip(&self.points[a..=b]) {
                *o = start + (pt.t - t0) * r;
            }
            start += x[self.duration_var[d]];
        }
        out
    }
    #[inline]
    pub fn q(&self, p: usize) -> usize {
        self.points[p].offset
    }
    #[inline]
    pub fn v(&self, p: usize) -> usize {
        self.points[p].offset + self.nq
    }
    #[inline]
    pub fn a(&self, p: usize) -> usize {
        self.points[p].offset + self.nq + self.nv
    }
    #[inline]
    pub fn tau(&self, p: usize) -> usize {
        self.points[p].offset + self.nq + 2 * self.nv
    }
    /// Offset of the wrench of the `c`-th contact of point `p`.
    #[inline]
    pub fn wrench(&self, p: usize, c: usize) -> usize {
        self.points[p].offset + self.nq + 2 * self.nv + self.nu + 6 * c
    }
    /// Total duration.
    pub fn duration(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.t)
    }
}

/// The linear defect rows of one interval: for each row, the coefficients
/// on (state at k0, state derivative at k0, state at mid, derivative at
/// mid, state at k1, derivative at k1), where the state is q (derivative v)
/// or v (derivative a). Hermite–Simpson, separated form (Betts 2010 §4.6):
///   x_m − (x_0 + x_1)/2 − h/8 (f_0 − f_1) = 0,
///   x_1 − x_0 − h/6 (f_0 + 4 f_m + f_1) = 0;
/// trapezoidal: x_1 − x_0 − h/2 (f_0 + f_1) = 0.
pub fn defect_rows(method: Method, h: f64) -> Vec<[f64; 6]> {
    match method {
        Method::HermiteSimpson => {
            vec![[-0.5, -h / 8.0, 1.0, 0.0, -0.5, h / 8.0], [-1.0, -h / 6.0, 0.0, -4.0 * h / 6.0, 1.0, -h / 6.0]]
        }
        Method::Trapezoidal => vec![[-1.0, -h / 2.0, 0.0, 0.0, 1.0, -h / 2.0]],
    }
}
