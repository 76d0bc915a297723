//! Double-support Virtual Guides (thesis Appendix B): the patient's schedule runs through the
//! double-support phases too, every actuated joint on the path of the whole joint trajectory,
//! and the schedule is saturated so that the next single support stays feasible.
//!
//! - **Whole-body Virtual Guides** (B.1)–(B.5): the arc length `s` and the path `P` of the
//!   complete joint trajectory 𝒯 of the phase (a [`crate::virtual_guides::SwingPath`] over every
//!   actuated joint), the torque `τ = K_p (P(σ) − q) + K_d (T(σ) σ̇ − q̇) + τ_GC(q)` (B.3)–(B.4),
//!   σ̇ from the patient (a velocity profile, or (B.5) on the measured joints). No degree of
//!   freedom is left to the CoM: it follows the nominal CoM path, `c(t) = c^nom(η(t))` (B.8), at
//!   the rate of the schedule, `ċ = η̇ dc^nom/dη` (B.9).
//! - **Next-step feasibility** (§B.2), [`NextStepFeasibility`]: the nominal CoM path of a double
//!   support is almost the segment from its first point to its last (thesis Fig. B.1), so the
//!   LIP (2.17) reduces to one axis along that segment, with its CoP on the chord the segment's
//!   line cuts in the double-support polygon, `u ∈ [u₋, u₊]`. Integrating the LIP backward from
//!   the phase's final nominal state `(x_f, v_f)` with the extreme CoPs bounds the set of states
//!   from which it is reachable (thesis Fig. B.2). In closed form, by the orbital energy of the
//!   LIP with a constant CoP (`v² − ω² (x − u)²` is constant), at the position `x < x_f`:
//!
//!   `v_f² + ω² ((x − u₋)² − (x_f − u₋)²) ≤ v² ≤ v_f² + ω² ((x − u₊)² − (x_f − u₊)²)`,
//!
//!   (with a CoP that varies in `[u₋, u₊]`, `d(v²)/dx = 2ω² (x − u)` is bounded by the two
//!   constant ones, so these are the bounds, and every value between is reached by a constant
//!   CoP between). With (B.9), the CoM's velocity is `η̇ x'(η)` (`x'` the nominal CoM velocity
//!   along the segment), so the bounds on `v` are bounds on the schedule's rate `η̇`: the
//!   saturation of thesis Fig. B.3. At the end of the phase both bounds are `v_f / x'(T_f) = 1`:
//!   the schedule is brought back to the nominal velocity (B.11).
//!
//! The thesis computes the bounds along X and along Y and notes they differ (the nominal path is
//! not exactly a segment); here they are computed once, along the segment itself (the thesis'
//! first remark of §B.2: "we only need to solve along one axis").

/// The one-axis LIP of a double support along its CoM segment and the rate bounds of §B.2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NextStepFeasibility {
    /// First point of the nominal CoM segment (world x-y) and its unit direction.
    pub origin: [f64; 2],
    pub direction: [f64; 2],
    /// Final nominal position along the segment (its length) and velocity [m, m/s].
    pub x_f: f64,
    pub v_f: f64,
    /// ω of the LIP (2.17) [1/s].
    pub omega: f64,
    /// The chord of the CoP along the segment's line in the double-support polygon, as positions
    /// along the segment, `u₋ ≤ u₊` [m].
    pub cop: [f64; 2],
}

/// The saturation of the schedule's rate at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RateBounds {
    pub lo: f64,
    pub hi: f64,
    /// False when no velocity at this position reaches the final state (the upper bound of `v²`
    /// is negative): the phase cannot end on its nominal state whatever the rate.
    pub reachable: bool,
}

/// Bounds of the schedule's acceleration η̈ at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AccelerationBounds {
    pub lo: f64,
    pub hi: f64,
}

/// Below this nominal CoM speed along the segment [m/s], the schedule's rate moves the CoM too
/// little for the LIP to bound it: the rate is left free (the start of a walk, the end of a stop).
pub const MIN_NOMINAL_SPEED: f64 = 1e-3;

impl NextStepFeasibility {
    /// The LIP of a double support whose nominal CoM goes from `c0` to `cf` (world x-y), with
    /// final velocity `vf` (world x-y), ω `omega`, and the double-support polygon the convex
    /// hull of `polygon` (each foot's admissible CoP region's corners, world x-y).
    pub fn new(omega: f64, c0: [f64; 2], cf: [f64; 2], vf: [f64; 2], polygon: &[[f64; 2]]) -> Result<Self, String> {
        let d = [cf[0] - c0[0], cf[1] - c0[1]];
        let len = d[0].hypot(d[1]);
        if !(omega.is_finite() && omega > 0.0) {
            return Err(format!("omega = {omega} must be positive"));
        }
        if !(len.is_finite() && len > 1e-6) {
            return Err(format!("the nominal CoM moves {len:.2e} m over the double support: no segment to follow"));
        }
        let e = [d[0] / len, d[1] / len];
        let chord = line_chord(c0, e, polygon)
            .ok_or_else(|| "the line of the CoM segment misses the double-support polygon".to_string())?;
        Ok(NextStepFeasibility {
            origin: c0,
            direction: e,
            x_f: len,
            v_f: e[0] * vf[0] + e[1] * vf[1],
            omega,
            cop: chord,
        })
    }

    /// Position along the segment of the world point `c`.
    pub fn coordinate(&self, c: [f64; 2]) -> f64 {
        self.direction[0] * (c[0] - self.origin[0]) + self.direction[1] * (c[1] - self.origin[1])
    }

    /// Component along the segment of the world vector `v`.
    pub fn along(&self, v: [f64; 2]) -> f64 {
        self.direction[0] * v[0] + self.direction[1] * v[1]
    }

    /// Bounds of `v²` at position `x` from which `(x_f, v_f)` is reachable with a CoP in the
    /// chord (the closed form above).
    pub fn squared_velocity_bounds(&self, x: f64) -> [f64; 2] {
        let w2 = self.omega * self.omega;
        let at = |u: f64| self.v_f * self.v_f + w2 * ((x - u).powi(2) - (self.x_f - u).powi(2));
        let (a, b) = (at(self.cop[0]), at(self.cop[1]));
        [a.min(b), a.max(b)]
    }

    /// The saturation of the schedule's rate η̇ when the CoM is at `c` on its nominal path with
    /// nominal velocity `c_dot` (world x-y, at the nominal rate): `[v_lo, v_hi] / x'`, within
    /// `[0, max_rate]`.
    pub fn rate_bounds(&self, c: [f64; 2], c_dot: [f64; 2], max_rate: f64) -> RateBounds {
        let x = self.coordinate(c);
        let xp = self.along(c_dot);
        let [lo2, hi2] = self.squared_velocity_bounds(x.min(self.x_f));
        if hi2 < 0.0 {
            return RateBounds { lo: 0.0, hi: max_rate, reachable: false };
        }
        if xp < MIN_NOMINAL_SPEED {
            return RateBounds { lo: 0.0, hi: max_rate, reachable: true };
        }
        let (vlo, vhi) = (lo2.max(0.0).sqrt(), hi2.sqrt());
        let lo = (vlo / xp).clamp(0.0, max_rate);
        let hi = (vhi / xp).clamp(lo, max_rate);
        RateBounds { lo, hi, reachable: true }
    }
}

impl NextStepFeasibility {
    /// The schedule's accelerations η̈ that keep the LIP's CoP in the chord (2.17) when the CoM
    /// is at `c` on its nominal path with nominal velocity `c_dot` and acceleration `c_ddot`
    /// (world x-y, at the nominal rate) and the schedule's rate is `rate`: the CoM's acceleration
    /// along the segment is `η̈ x' + η̇² x''` (the derivative of (B.9)), and `ω² (x − u)` for a
    /// CoP `u ∈ [u₋, u₊]`. Unbounded where the nominal CoM barely moves along the segment.
    pub fn acceleration_bounds(&self, c: [f64; 2], c_dot: [f64; 2], c_ddot: [f64; 2], rate: f64) -> AccelerationBounds {
        let x = self.coordinate(c);
        let (xp, xpp) = (self.along(c_dot), self.along(c_ddot));
        if xp < MIN_NOMINAL_SPEED {
            return AccelerationBounds { lo: f64::NEG_INFINITY, hi: f64::INFINITY };
        }
        let w2 = self.omega * self.omega;
        let (a_lo, a_hi) = (w2 * (x - self.cop[1]), w2 * (x - self.cop[0]));
        AccelerationBounds { lo: (a_lo - rate * rate * xpp) / xp, hi: (a_hi - rate * rate * xpp) / xp }
    }
}

/// The chord `[λ₋, λ₊]` of the line `p + λ e` in the convex hull of `points` (`None` when the line
/// misses it): the extreme intersections of the line with the segments between every pair of
/// points (the chord's ends lie on hull edges, which are among those segments, and every such
/// segment lies in the hull). Allocates nothing.
pub fn line_chord(p: [f64; 2], e: [f64; 2], points: &[[f64; 2]]) -> Option<[f64; 2]> {
    let n = [-e[1], e[0]];
    let side = |a: [f64; 2]| n[0] * (a[0] - p[0]) + n[1] * (a[1] - p[1]);
    let along = |a: [f64; 2]| e[0] * (a[0] - p[0]) + e[1] * (a[1] - p[1]);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut add = |l: f64| {
        lo = lo.min(l);
        hi = hi.max(l);
    };
    for (i, &a) in points.iter().enumerate() {
        let sa = side(a);
        if sa.abs() <= 1e-12 {
            add(along(a));
        }
        for &b in &points[i + 1..] {
            let sb = side(b);
            if (sa < 0.0 && sb > 0.0) || (sa > 0.0 && sb < 0.0) {
                let t = sa / (sa - sb);
                add(along([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]));
            }
        }
    }
    (lo <= hi).then_some([lo, hi])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed-form bounds against a backward RK4 integration of the LIP with the extreme
    /// CoPs (thesis Fig. B.2), an independent computation.
    #[test]
    fn bounds_are_the_backward_lip_trajectories_of_the_extreme_cops() {
        let f = NextStepFeasibility {
            origin: [0.0, 0.0],
            direction: [1.0, 0.0],
            x_f: 0.12,
            v_f: 0.35,
            omega: 3.4,
            cop: [-0.02, 0.18],
        };
        for (k, &u) in f.cop.iter().enumerate() {
            // Backward in time from (x_f, v_f): ẍ = ω² (x − u).
            let (mut x, mut v) = (f.x_f, f.v_f);
            let h = -1e-4;
            let acc = |x: f64| f.omega * f.omega * (x - u);
            let mut checked = 0;
            while x > 0.0 && v > 0.0 {
                let (k1x, k1v) = (v, acc(x));
                let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x));
                let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x));
                let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x));
                x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
                v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
                let b = f.squared_velocity_bounds(x);
                // u₋ gives the lower bound, u₊ the upper one.
                assert!((v * v - b[k]).abs() < 1e-9, "u = {u}, x = {x}: v² = {} against {}", v * v, b[k]);
                checked += 1;
            }
            assert!(checked > 100);
        }
    }

    /// A constant CoP inside the chord from a state strictly inside the bounds reaches x_f with a
    /// velocity between the extreme ones; from outside, none does (bisection over u).
    #[test]
    fn states_inside_the_bounds_reach_the_final_state() {
        let f = NextStepFeasibility {
            origin: [0.0, 0.0],
            direction: [1.0, 0.0],
            x_f: 0.1,
            v_f: 0.3,
            omega: 3.3,
            cop: [0.0, 0.15],
        };
        let x = 0.06;
        assert!(f.squared_velocity_bounds(x)[0] > 0.0);
        let [lo2, hi2] = f.squared_velocity_bounds(x);
        let final_v2 = |v: f64, u: f64| v * v + f.omega.powi(2) * ((f.x_f - u).powi(2) - (x - u).powi(2));
        for (v, inside) in
            [((0.5 * (lo2 + hi2)).sqrt(), true), (hi2.sqrt() * 1.05, false), (lo2.max(0.0).sqrt() * 0.9, false)]
        {
            // The final v² is monotone in u: bisection for v_f².
            let (a, b) = (final_v2(v, f.cop[0]) - f.v_f.powi(2), final_v2(v, f.cop[1]) - f.v_f.powi(2));
            assert_eq!(a * b <= 0.0, inside, "v = {v}: {a}, {b}");
        }
    }

    #[test]
    fn the_rate_bounds_close_on_the_nominal_rate_at_the_end() {
        let f = NextStepFeasibility::new(
            3.3,
            [0.0, 0.1],
            [0.1, 0.0],
            [0.2, -0.2],
            &[[-0.05, 0.15], [0.05, 0.15], [0.05, -0.15], [0.2, -0.15], [0.2, 0.0]],
        )
        .expect("a segment in the polygon");
        let b = f.rate_bounds([0.1, 0.0], [0.2, -0.2], 3.0);
        assert!((b.lo - 1.0).abs() < 1e-9 && (b.hi - 1.0).abs() < 1e-9, "{b:?}");
        let early = f.rate_bounds([0.02, 0.08], [0.2, -0.2], 3.0);
        assert!(early.lo < 1.0 && early.hi > 1.0, "{early:?}");
    }

    /// At the bounds of η̈ the LIP CoP `x − c̈/ω²` of the scheduled CoM motion is at the
    /// chord's ends.
    #[test]
    fn the_acceleration_bounds_put_the_cop_on_the_chord_ends() {
        let f = NextStepFeasibility {
            origin: [0.0, 0.0],
            direction: [0.6, 0.8],
            x_f: 0.1,
            v_f: 0.3,
            omega: 3.3,
            cop: [0.02, 0.09],
        };
        let (c, cd, cdd) = ([0.03, 0.04], [0.18, 0.24], [-0.3, 0.1]);
        let rate = 0.8;
        let b = f.acceleration_bounds(c, cd, cdd, rate);
        let x = f.coordinate(c);
        for (eta_ddot, u) in [(b.lo, f.cop[1]), (b.hi, f.cop[0])] {
            let acc = eta_ddot * f.along(cd) + rate * rate * f.along(cdd);
            let cop = x - acc / (f.omega * f.omega);
            assert!((cop - u).abs() < 1e-12, "{cop} against {u}");
        }
        assert!(b.lo < b.hi);
    }

    #[test]
    fn the_chord_of_a_square_and_a_miss() {
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let c = line_chord([-1.0, 0.5], [1.0, 0.0], &sq).unwrap();
        assert!((c[0] - 1.0).abs() < 1e-12 && (c[1] - 2.0).abs() < 1e-12, "{c:?}");
        // The diagonal, through two corners.
        let s2 = std::f64::consts::FRAC_1_SQRT_2;
        let d = line_chord([0.0, 0.0], [s2, s2], &sq).unwrap();
        assert!(d[0].abs() < 1e-12 && (d[1] - 2f64.sqrt()).abs() < 1e-12, "{d:?}");
        assert!(line_chord([0.0, 2.0], [1.0, 0.0], &sq).is_none());
        assert!(NextStepFeasibility::new(3.0, [0.0, 2.0], [1.0, 2.0], [0.0; 2], &sq).is_err());
        assert!(NextStepFeasibility::new(3.0, [0.5, 0.5], [0.5, 0.5], [0.0; 2], &sq).is_err());
    }
}
