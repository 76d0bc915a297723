//! Transcription of thesis Problem 2.1 into a sparse NLP for Ipopt.
//!
//! Variables per collocation point: q, v, a, τ and the contact wrenches.
//! Constraints, in this order for every point, then per interval, then per
//! domain boundary:
//! - dynamics (2.10) with τ_u = 0: `RNEA(q, v, a, f) − H τ = 0`;
//! - contacts (2.12b): each contact sole on its footprint, flat, still;
//!   friction pyramid and CoP inside the shrunk sole (linear in the wrench
//!   since the sole is held flat);
//! - swing-sole corners above the ground; CoM height;
//! - waypoints (2.12f): swing foot landing on its footprint, flat; swing
//!   height at mid-domain;
//! - collocation defects (Hermite–Simpson or trapezoidal);
//! - continuity between domains without impact map (2.14);
//! - periodicity with mirror symmetry of the cyclic domain (2.12e).
//!
//! Joint position, velocity and torque limits, torso orientation bounds
//! and the fixed initial and final postures are variable bounds.

use num_dual::Dual64;

use exo_model::artifact::Duals;
use exo_model::spatial::{Force, Vec3};
use exo_model::{
    AnalyticalRneaDerivatives, Data, ExternalWrench, ReferenceFrame, forward_kinematics_acceleration,
    forward_kinematics_acceleration_of, forward_kinematics_velocity, forward_kinematics_velocity_of, frame_jacobian,
    rnea,
};

mod hessian;
mod kinematic_rows;

use hessian::{HessianStructure, HessianWorkspace, PointRows};
use kinematic_rows::KinematicRow;

use crate::collocation::{Layout, defect_rows};
use crate::ipopt::{EvalResult, NlpProblem, SparsityPattern};
use crate::problem::{Edge, Problem};

/// Constraint families, for reporting violations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    Dynamics,
    ContactPose,
    ContactVelocity,
    ContactAcceleration,
    Friction,
    CenterOfPressure,
    SwingClearance,
    ComHeight,
    Waypoint,
    Defect,
    Continuity,
    Periodicity,
    BetweenPoints,
}

impl Family {
    pub fn name(&self) -> &'static str {
        match self {
            Family::Dynamics => "dynamics (2.10)",
            Family::ContactPose => "contact pose",
            Family::ContactVelocity => "contact velocity",
            Family::ContactAcceleration => "contact acceleration",
            Family::Friction => "friction pyramid",
            Family::CenterOfPressure => "CoP in shrunk sole",
            Family::SwingClearance => "swing clearance",
            Family::ComHeight => "CoM height",
            Family::Waypoint => "waypoints (2.12f)",
            Family::Defect => "collocation defects",
            Family::Continuity => "domain continuity (2.14)",
            Family::Periodicity => "periodicity (2.12e)",
            Family::BetweenPoints => "limits between points",
        }
    }
}

/// Receives constraint rows and Jacobian entries, in a fixed order.
struct Emit<'a> {
    row: usize,
    g: Option<&'a mut [f64]>,
    bounds: Option<&'a mut Vec<(f64, f64, Family)>>,
    pattern: Option<&'a mut Vec<(usize, usize)>>,
    vals: Option<&'a mut [f64]>,
    k: usize,
}

impl Emit<'_> {
    fn row(&mut self, value: f64, lo: f64, hi: f64, family: Family) -> usize {
        if let Some(g) = self.g.as_deref_mut() {
            g[self.row] = value;
        }
        if let Some(b) = self.bounds.as_deref_mut() {
            b.push((lo, hi, family));
        }
        self.row += 1;
        self.row - 1
    }
    #[inline]
    fn jac(&mut self, row: usize, col: usize, v: f64) {
        if let Some(p) = self.pattern.as_deref_mut() {
            p.push((row, col));
        }
        if let Some(vals) = self.vals.as_deref_mut() {
            vals[self.k] = v;
        }
        self.k += 1;
    }
    fn wants_jacobian(&self) -> bool {
        self.pattern.is_some() || self.vals.is_some()
    }
}

/// What `data` already holds when the kinematic rows are evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum KinematicsReady {
    /// Placements and body velocities (RNEA ran); accelerations still to do if a row needs them.
    Velocities,
    /// Everything the rows read (placements, velocities and, if needed, accelerations).
    Complete,
}

/// The NLP of a walking problem.
pub struct Transcription<'p> {
    pub problem: &'p Problem,
    pub layout: Layout,
    data: Data<f64>,
    dual: Data<Dual64>,
    derivatives: AnalyticalRneaDerivatives,
    fext: Vec<ExternalWrench<f64>>,
    /// Row bounds and families.
    pub rows: Vec<(f64, f64, Family)>,
    x_l: Vec<f64>,
    x_u: Vec<f64>,
    pub x0: Vec<f64>,
    /// Starting multipliers ([`Transcription::set_duals0`]).
    duals0: Option<Duals>,
    pattern: Vec<(usize, usize)>,
    kin: Vec<f64>,
    kin_d: Vec<Dual64>,
    kin_jac: Vec<f64>,
    /// Per coordinate, the joints a seed on it moves (its joint's subtree, in topological
    /// order): the only ones a dual kinematic pass along it recomputes.
    subtrees: Vec<Vec<usize>>,
    /// Placements and motions of the point with no seed, restored after each direction.
    base_li: Vec<exo_model::spatial::Transform<Dual64>>,
    base_o: Vec<exo_model::spatial::Transform<Dual64>>,
    base_v: Vec<exo_model::spatial::Motion<Dual64>>,
    base_a: Vec<exo_model::spatial::Motion<Dual64>>,
    /// Variable scaling: Ipopt sees `x / scale` (forces in units of the
    /// weight, torques in units of 100 N m), so that its steps and its
    /// quasi-Newton updates treat all variables alike.
    scale: Vec<f64>,
    x_phys: Vec<f64>,
    /// Rows of each point's nonlinear constraints.
    point_rows: Vec<PointRows>,
    /// Each point's kinematic rows.
    kinematic: Vec<Vec<KinematicRow>>,
    /// The closed-form derivatives of the kinematic rows, and a row's weights per frame.
    kin_hessian: exo_model::KinematicsHessian,
    frame_weights: Vec<(usize, exo_model::FrameWeights)>,
    /// First collocation-defect row.
    defect_row0: usize,
    /// Scratch of the Hessian's duration entries, one per variable.
    duration_scratch: Vec<f64>,
    hessian: Option<HessianStructure>,
    hessian_workspaces: Vec<HessianWorkspace>,
}

const INF: f64 = f64::INFINITY;
/// Margin kept inside angle ranges (joint positions, torso orientation) [rad].
pub const BOUND_MARGIN_RAD: f64 = 2e-3;
/// Relative margin kept inside velocity and torque limits.
pub const BOUND_MARGIN_FRACTION: f64 = 0.01;

impl<'p> Transcription<'p> {
    pub fn new(problem: &'p Problem) -> Transcription<'p> {
        let layout = Layout::new(problem);
        let model = &problem.model;
        let mut t = Transcription {
            problem,
            data: Data::new(model),
            dual: Data::new(model),
            derivatives: AnalyticalRneaDerivatives::new(model),
            subtrees: {
                let mut joint_of = vec![0; model.nv()];
                for (j, joint) in model.joints.iter().enumerate() {
                    joint_of[joint.idx] = j;
                }
                (0..model.nv())
                    .map(|c| (0..model.joints.len()).filter(|&k| model.supports[k].contains(&joint_of[c])).collect())
                    .collect()
            },
            base_li: vec![exo_model::spatial::Transform::identity(); model.joints.len()],
            base_o: vec![exo_model::spatial::Transform::identity(); model.joints.len()],
            base_v: vec![exo_model::spatial::Motion::zeros(); model.joints.len()],
            base_a: vec![exo_model::spatial::Motion::zeros(); model.joints.len()],
            fext: Vec::with_capacity(2),
            rows: Vec::new(),
            x_l: vec![-INF; layout.n],
            x_u: vec![INF; layout.n],
            x0: vec![0.0; layout.n],
            duals0: None,
            pattern: Vec::new(),
            kin: Vec::with_capacity(64),
            kin_d: Vec::with_capacity(64),
            kin_jac: Vec::with_capacity(64 * 36),
            scale: vec![1.0; layout.n],
            x_phys: vec![0.0; layout.n],
            point_rows: Vec::new(),
            kinematic: (0..layout.points.len()).map(|p| kinematic_rows::point_rows(problem, &layout, p)).collect(),
            kin_hessian: exo_model::KinematicsHessian::new(model),
            frame_weights: Vec::with_capacity(4),
            defect_row0: 0,
            duration_scratch: vec![0.0; layout.n],
            hessian: None,
            hessian_workspaces: Vec::new(),
            layout,
        };
        let weight = model.mass * exo_model::model::STANDARD_GRAVITY;
        for (p, pt) in t.layout.points.iter().enumerate() {
            for i in 0..t.layout.nu {
                t.scale[t.layout.tau(p) + i] = 100.0;
            }
            for k in 0..pt.contacts.len() {
                let w = t.layout.wrench(p, k);
                for i in 0..3 {
                    t.scale[w + i] = weight;
                    t.scale[w + 3 + i] = 0.1 * weight;
                }
            }
        }
        t.variable_bounds();
        t.initial_guess();
        let x0 = t.x0.clone();
        let mut rows = Vec::new();
        let mut pattern = Vec::new();
        t.eval(&x0, Emit { row: 0, g: None, bounds: Some(&mut rows), pattern: Some(&mut pattern), vals: None, k: 0 });
        t.rows = rows;
        t.pattern = pattern;
        t.hessian = Some(HessianStructure::new(problem, &t.layout));
        let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
        t.hessian_workspaces = (0..workers).map(|_| HessianWorkspace::new(model)).collect();
        t
    }

    /// Number of nonzeros of the lower triangle of the Hessian of the
    /// Lagrangian (exact Hessian).
    pub fn hessian_nnz(&self) -> usize {
        self.hessian.as_ref().map_or(0, |h| h.nnz())
    }

    /// Number of Jacobian nonzeros.
    pub fn jacobian_nnz(&self) -> usize {
        self.pattern.len()
    }

    fn variable_bounds(&mut self) {
        let pb = self.problem;
        let model = &pb.model;
        let l = &self.layout;
        let b = &pb.spec.bounds;
        for (d, &i) in l.duration_var.iter().enumerate() {
            (self.x_l[i], self.x_u[i]) = pb.domains[d].spec.duration.bounds();
        }
        for (p, pt) in l.points.iter().enumerate() {
            let (q, v, a, tau) = (l.q(p), l.v(p), l.a(p), l.tau(p));
            // Bounds hold at the collocation points; the trajectory between
            // them may overshoot an active bound by the interpolation error, so
            // the NLP keeps a small margin inside every range.
            let (angle_margin, rate_margin) = (BOUND_MARGIN_RAD, 1.0 - BOUND_MARGIN_FRACTION);
            let shrink = |lo: f64, hi: f64| {
                let m = angle_margin.min(0.25 * (hi - lo));
                (lo + m, hi - m)
            };
            for (k, r) in [b.torso_roll, b.torso_pitch, b.torso_yaw].iter().enumerate() {
                (self.x_l[q + 3 + k], self.x_u[q + 3 + k]) = shrink(r[0], r[1]);
            }
            for (i, j) in model.actuated().enumerate() {
                (self.x_l[q + j.idx], self.x_u[q + j.idx]) = shrink(j.limits.lower, j.limits.upper);
                self.x_l[v + j.idx] = -j.limits.velocity * rate_margin;
                self.x_u[v + j.idx] = j.limits.velocity * rate_margin;
                self.x_l[tau + i] = -j.limits.effort * rate_margin;
                self.x_u[tau + i] = j.limits.effort * rate_margin;
            }
            let c = &pb.spec.contact;
            for k in 0..pt.contacts.len() {
                let w = l.wrench(p, k);
                self.x_l[w + 2] = c.min_normal_force;
                self.x_l[w + 5] = -c.max_yaw_moment;
                self.x_u[w + 5] = c.max_yaw_moment;
                if pt.edges[k] != Edge::Flat {
                    // An edge transmits no moment about itself (world y).
                    self.x_l[w + 4] = 0.0;
                    self.x_u[w + 4] = 0.0;
                }
            }
            let d = &pb.domains[pt.domain];
            if pt.last
                && let Some(f) = d.unload_at_end
            {
                let k = pt.contacts.iter().position(|&c| c == f).expect("validated: unloaded foot is a contact");
                let w = l.wrench(p, k);
                for i in 0..6 {
                    self.x_l[w + i] = 0.0;
                    self.x_u[w + i] = 0.0;
                }
            }
            let fix = |xl: &mut [f64], xu: &mut [f64], at: usize, val: f64| {
                xl[at] = val;
                xu[at] = val;
            };
            // `[posture] held`: the joints the gait does not move.
            for &i in &pb.held {
                fix(&mut self.x_l, &mut self.x_u, q + i, pb.q_stand[i]);
                fix(&mut self.x_l, &mut self.x_u, v + i, 0.0);
                fix(&mut self.x_l, &mut self.x_u, a + i, 0.0);
            }
            if pt.first && pt.domain == 0 && d.spec.initial_posture {
                for i in 0..l.nq {
                    fix(&mut self.x_l, &mut self.x_u, q + i, pb.q_stand[i]);
                    fix(&mut self.x_l, &mut self.x_u, v + i, 0.0);
                }
            }
            if pt.last && pt.domain + 1 == pb.domains.len() && d.spec.final_posture {
                let dist = pb.distance();
                for i in 0..l.nq {
                    let target = pb.q_stand[i] + if i == 0 { dist } else { 0.0 };
                    fix(&mut self.x_l, &mut self.x_u, q + i, target);
                    fix(&mut self.x_l, &mut self.x_u, v + i, 0.0);
                    fix(&mut self.x_l, &mut self.x_u, a + i, 0.0);
                }
            }
        }
    }

    /// The initial guess (`crate::guess`), inside the bounds.
    fn initial_guess(&mut self) {
        self.x0 = crate::guess::kinematic_guess(self.problem, &self.layout);
        for (d, &i) in self.layout.duration_var.iter().enumerate() {
            self.x0[i] = self.layout.nominal_duration[d];
        }
        for i in 0..self.layout.n {
            self.x0[i] = self.x0[i].clamp(self.x_l[i], self.x_u[i]);
        }
    }

    /// Whether contact `k` of point `pt` lies flat at the domain's first knot
    /// after resting on an edge (or landing on its heel) at the end of the
    /// previous domain.
    fn flattens(problem: &Problem, pt: &crate::collocation::Point, k: usize) -> bool {
        if !pt.first || pt.is_mid || pt.domain == 0 || pt.edges[k] != Edge::Flat {
            return false;
        }
        let prev = &problem.domains[pt.domain - 1];
        let c = pt.contacts[k];
        match prev.contacts.iter().position(|&b| b == c) {
            Some(j) => prev.edges[j] != Edge::Flat,
            None => prev.swing == Some(c) && prev.spec.landing != Edge::Flat,
        }
    }

    /// Components of a contact's classical acceleration (linear, angular;
    /// local-world-aligned) held at zero: all six for a flat sole, all but
    /// the pitch rate about the edge (world y) for an edge.
    fn held_components(edge: Edge) -> [bool; 6] {
        match edge {
            Edge::Flat => [true; 6],
            Edge::Heel | Edge::Toe => [true, true, true, true, false, true],
        }
    }

    /// The contact feet whose acceleration rows point `pt` carries: every
    /// contact foot of the domain at its first knot, unless the domain ends
    /// with `a` fixed (the final standing posture): there `J a = 0` at the
    /// last knot already fixes the free mode, and a second row would repeat
    /// it.
    ///
    /// Items: the contact frame and the components held
    /// ([`Self::held_components`]).
    fn acceleration_feet<'a>(
        problem: &'a Problem,
        pt: &'a crate::collocation::Point,
    ) -> impl Iterator<Item = (exo_model::FrameId, [bool; 6])> + 'a {
        let dom = &problem.domains[pt.domain];
        let ends_fixed = pt.domain + 1 == problem.domains.len() && dom.spec.final_posture;
        let active = pt.first && !pt.is_mid && !ends_fixed;
        pt.frames.iter().zip(&pt.edges).filter(move |_| active).map(|(&f, &e)| (f, Self::held_components(e)))
    }

    /// Number of contact-acceleration rows of `pt`.
    fn acceleration_row_count(problem: &Problem, pt: &crate::collocation::Point) -> usize {
        Self::acceleration_feet(problem, pt).map(|(_, m)| m.iter().filter(|&&h| h).count()).sum()
    }

    /// Which kinematic equality rows point `pt` carries, so that no two
    /// rows say the same thing (Ipopt needs linearly independent equality
    /// constraints): `(contact rows, touch-down rows)`.
    /// - A domain's first knot inherits its feet from the previous domain's
    ///   last knot through continuity (contacts there, or the touch-down).
    /// - A cyclic domain's last knot is the mirror of its first knot.
    /// - A knot whose q and v are fixed by the posture carries none.
    fn kinematic_row_set(problem: &Problem, pt: &crate::collocation::Point) -> (bool, bool) {
        let dom = &problem.domains[pt.domain];
        let fixed = (pt.first && pt.domain == 0 && dom.spec.initial_posture)
            || (pt.last && pt.domain + 1 == problem.domains.len() && dom.spec.final_posture);
        if fixed {
            return (false, false);
        }
        let inherited = pt.first && pt.domain > 0;
        let mirrored = pt.last && problem.cycle.as_ref().is_some_and(|c| c.end == pt.domain + 1);
        (!inherited && !mirrored, pt.last && dom.swing.is_some() && !mirrored)
    }

    /// The point closest to the middle of a domain.
    fn mid_domain_point(layout: &Layout, domain: usize) -> Option<usize> {
        let (a, b) = layout.domain_ends[domain];
        let tm = 0.5 * (layout.points[a].t + layout.points[b].t);
        (a..=b).min_by(|&i, &j| (layout.points[i].t - tm).abs().partial_cmp(&(layout.points[j].t - tm).abs()).unwrap())
    }

    /// Walks every constraint in order.
    fn eval(&mut self, x: &[f64], mut e: Emit<'_>) {
        let pb = self.problem;
        let model = &pb.model;
        let l = &self.layout;
        let (nq, nv) = (l.nq, l.nv);
        let jac = e.wants_jacobian();
        let want_meta = e.bounds.is_some();
        for p in 0..l.points.len() {
            let pt = &l.points[p];
            let (iq, iv, ia, it) = (l.q(p), l.v(p), l.a(p), l.tau(p));
            let q = &x[iq..iq + nq];
            let v = &x[iv..iv + nv];
            let a = &x[ia..ia + nv];
            // Dynamics (2.10).
            self.fext.clear();
            for (k, &frame) in pt.frames.iter().enumerate() {
                let w = &x[l.wrench(p, k)..l.wrench(p, k) + 6];
                self.fext.push(ExternalWrench {
                    frame,
                    wrench: Force { lin: Vec3([w[0], w[1], w[2]]), ang: Vec3([w[3], w[4], w[5]]) },
                });
            }
            // RNEA also leaves the placements of q in `self.data`, which the
            // contact Jacobians below use.
            rnea(model, &mut self.data, q, v, a, &self.fext);
            let r0 = e.row;
            for r in 0..nv {
                let act = if r >= 6 { x[it + r - 6] } else { 0.0 };
                e.row(self.data.tau[r] - act, 0.0, 0.0, Family::Dynamics);
            }
            if jac {
                self.derivatives.compute(model, q, v, a, &self.fext);
                for r in 0..nv {
                    for c in 0..nq {
                        e.jac(r0 + r, iq + c, self.derivatives.dtau_dq[(r, c)]);
                    }
                    for c in 0..nv {
                        e.jac(r0 + r, iv + c, self.derivatives.dtau_dv[(r, c)]);
                    }
                    for c in 0..nv {
                        e.jac(r0 + r, ia + c, self.derivatives.dtau_da[(r, c)]);
                    }
                    if r >= 6 {
                        e.jac(r0 + r, it + r - 6, -1.0);
                    }
                }
                for (k, &frame) in pt.frames.iter().enumerate() {
                    let jc = frame_jacobian(model, &mut self.data, frame, ReferenceFrame::LocalWorldAligned);
                    let w = l.wrench(p, k);
                    for r in 0..nv {
                        for i in 0..6 {
                            e.jac(r0 + r, w + i, -jc[(i, r)]);
                        }
                    }
                }
            }
            // Kinematic rows: values, then derivatives by dual numbers.
            let mut kin = std::mem::take(&mut self.kin);
            kin.clear();
            // Taken for the point (and put back below), as `self`'s workspaces are borrowed too.
            let rows = std::mem::take(&mut self.kinematic[p]);
            kinematic_rows::evaluate(model, &rows, &mut self.data, q, v, a, KinematicsReady::Velocities, &mut kin);
            let k0 = e.row;
            let n_acc = Self::acceleration_row_count(pb, pt);
            if want_meta {
                self.point_rows.push(PointRows { dynamics: r0, kinematic: k0, n_kinematic: kin.len() });
            }
            for (i, &val) in kin.iter().enumerate() {
                e.row(val, rows[i].lo, rows[i].hi, rows[i].family);
            }
            if jac {
                // Directions q, v for every row, then a for the contact
                // accelerations (the last `n_acc` rows, the only ones that
                // depend on a).
                let nk = kin.len();
                let nd = nq + nv + nv;
                let mut kin_d = std::mem::take(&mut self.kin_d);
                self.kin_jac.clear();
                self.kin_jac.resize(nk * nd, 0.0);
                let mut qd: Vec<Dual64> = q.iter().map(|&x| Dual64::from(x)).collect();
                let mut vd: Vec<Dual64> = v.iter().map(|&x| Dual64::from(x)).collect();
                let mut ad: Vec<Dual64> = a.iter().map(|&x| Dual64::from(x)).collect();
                debug_assert_eq!(n_acc > 0, kinematic_rows::needs_accelerations(&rows));
                if n_acc == 0 {
                    // In closed form: every row is a component of a frame's placement or velocity
                    // or the CoM height (`exo_model::KinematicsHessian::add_frame_gradient`, the
                    // CoM Jacobian); `self.data` holds the placements of q (RNEA).
                    let nv2 = nq + nv;
                    for (i, row) in rows.iter().enumerate() {
                        let g = &mut self.kin_jac[i * nd..i * nd + nv2];
                        if row.quantity == kinematic_rows::Quantity::ComHeight {
                            let jc = exo_model::com_jacobian(model, &mut self.data);
                            for (c, out) in g[..nq].iter_mut().enumerate() {
                                *out = jc[(2, c)];
                            }
                            continue;
                        }
                        kinematic_rows::weights(&rows[i..=i], &[1.0], &mut self.frame_weights);
                        for (frame, w) in &self.frame_weights {
                            self.kin_hessian.add_frame_gradient(model, &self.data, v, *frame, w, g);
                        }
                    }
                } else {
                    let dirs = if n_acc > 0 { nd } else { nq + nv };
                    // Forward kinematics once with no seed; per direction only the subtree it moves.
                    if n_acc > 0 {
                        forward_kinematics_acceleration(model, &mut self.dual, &qd, &vd, &ad);
                    } else {
                        forward_kinematics_velocity(model, &mut self.dual, &qd, &vd);
                    }
                    self.base_li.copy_from_slice(&self.dual.li_x_i);
                    self.base_o.copy_from_slice(&self.dual.o_x_i);
                    self.base_v.copy_from_slice(&self.dual.v);
                    self.base_a.copy_from_slice(&self.dual.a);
                    for dir in 0..dirs {
                        let slot = |qd: &mut Vec<Dual64>, vd: &mut Vec<Dual64>, ad: &mut Vec<Dual64>, eps: f64| {
                            if dir < nq {
                                qd[dir].eps = eps;
                            } else if dir < nq + nv {
                                vd[dir - nq].eps = eps;
                            } else {
                                ad[dir - nq - nv].eps = eps;
                            }
                        };
                        slot(&mut qd, &mut vd, &mut ad, 1.0);
                        let joints = &self.subtrees[dir % nv];
                        if n_acc > 0 {
                            forward_kinematics_acceleration_of(model, &mut self.dual, &qd, &vd, &ad, joints);
                        } else {
                            forward_kinematics_velocity_of(model, &mut self.dual, &qd, &vd, joints);
                        }
                        kin_d.clear();
                        let ready = KinematicsReady::Complete;
                        kinematic_rows::evaluate(model, &rows, &mut self.dual, &qd, &vd, &ad, ready, &mut kin_d);
                        for (i, kd) in kin_d.iter().enumerate() {
                            self.kin_jac[i * nd + dir] = kd.eps;
                        }
                        slot(&mut qd, &mut vd, &mut ad, 0.0);
                        for &j in joints {
                            self.dual.li_x_i[j] = self.base_li[j];
                            self.dual.o_x_i[j] = self.base_o[j];
                            self.dual.v[j] = self.base_v[j];
                            self.dual.a[j] = self.base_a[j];
                        }
                    }
                }
                for i in 0..nk {
                    let cols = if i >= nk - n_acc { nd } else { nq + nv };
                    for c in 0..cols {
                        let col = if c < nq {
                            iq + c
                        } else if c < nq + nv {
                            iv + c - nq
                        } else {
                            ia + c - nq - nv
                        };
                        e.jac(k0 + i, col, self.kin_jac[i * nd + c]);
                    }
                }
                self.kin_d = kin_d;
            }
            self.kin = kin;
            self.kinematic[p] = rows;
            // Wrench inequalities (linear: the sole is held flat, so its
            // axes are the world's).
            for (k, &foot) in pt.contacts.iter().enumerate() {
                let w0 = l.wrench(p, k);
                if self.x_u[w0 + 2] == 0.0 {
                    continue; // unloaded foot: its wrench is fixed to zero
                }
                let w = &x[w0..w0 + 6];
                let (rows, n) = Self::wrench_rows(pb, foot, pt.edges[k]);
                for &(coef, fam) in &rows[..n] {
                    let val: f64 = coef.iter().zip(w).map(|(a, b)| a * b).sum();
                    let r = e.row(val, -INF, 0.0, fam);
                    if jac {
                        for (i, &cf) in coef.iter().enumerate() {
                            if cf != 0.0 {
                                e.jac(r, w0 + i, cf);
                            }
                        }
                    }
                }
            }
        }
        // Collocation defects, with h = T_d / intervals: bilinear in the
        // duration and the derivatives (v, a).
        if want_meta {
            self.defect_row0 = e.row;
        }
        for iv_ in 0..l.intervals.len() {
            let int = l.intervals[iv_];
            let ratio = l.ratio(x, int.domain);
            let coefs = defect_rows(l.method, int.h * ratio);
            let dh_dt = int.h / l.nominal_duration[int.domain];
            let per_h = defect_rows(l.method, 1.0);
            let t_col = l.duration_var[int.domain];
            // (state, derivative) pairs: (q, v) then (v, a).
            for (state, deriv) in [(0usize, nq), (nq, nq + nv)] {
                for (coef, unit) in coefs.iter().zip(&per_h) {
                    for i in 0..nv {
                        let pts = [int.k0, int.mid.unwrap_or(int.k0), int.k1];
                        let cols = [
                            l.points[pts[0]].offset + state + i,
                            l.points[pts[0]].offset + deriv + i,
                            l.points[pts[1]].offset + state + i,
                            l.points[pts[1]].offset + deriv + i,
                            l.points[pts[2]].offset + state + i,
                            l.points[pts[2]].offset + deriv + i,
                        ];
                        let val: f64 = coef.iter().zip(&cols).map(|(c, &col)| c * x[col]).sum();
                        let r = e.row(val, 0.0, 0.0, Family::Defect);
                        if jac {
                            for (c, &col) in coef.iter().zip(&cols) {
                                if *c != 0.0 {
                                    e.jac(r, col, *c);
                                }
                            }
                            // ∂/∂T: the derivative terms (odd slots) are h times their unit coefficient.
                            let d_t: f64 = (1..6).step_by(2).map(|j| unit[j] * x[cols[j]]).sum();
                            e.jac(r, t_col, d_t * dh_dt);
                        }
                    }
                }
            }
        }
        // Limits between the points (Hermite–Simpson): on an interval τ(t)
        // and the wrenches are the quadratics through their values at the
        // knots and the midpoint. In Bernstein form a quadratic's control
        // points are its end values and `c = 2 x_m − (x_0 + x_1)/2`, and it
        // stays in their convex hull; the ends are held by the point rows
        // and bounds, so rows on c make the torque limits, the friction
        // pyramid, the CoP box and the yaw-moment bound hold for every t
        // (as `exo-opt check` verifies at 1 ms), not only at the points.
        for int in &l.intervals {
            let Some(pm) = int.mid else { continue };
            let ends = [int.k0, pm, int.k1];
            let control = [-0.5, 2.0, -0.5];
            for (i, j) in pb.model.actuated().enumerate() {
                let cols = ends.map(|p| l.tau(p) + i);
                let val: f64 = control.iter().zip(&cols).map(|(c, &col)| c * x[col]).sum();
                let lim = j.limits.effort * (1.0 - BOUND_MARGIN_FRACTION);
                let r = e.row(val, -lim, lim, Family::BetweenPoints);
                if jac {
                    for (&c, &col) in control.iter().zip(&cols) {
                        e.jac(r, col, c);
                    }
                }
            }
            let yaw = pb.spec.contact.max_yaw_moment;
            for (k, &foot) in l.points[pm].contacts.iter().enumerate() {
                let cols0 = ends.map(|p| l.wrench(p, k));
                let c1: [f64; 6] =
                    std::array::from_fn(|i| control.iter().zip(&cols0).map(|(c, &col)| c * x[col + i]).sum());
                let (rows, n) = Self::wrench_rows(pb, foot, l.points[pm].edges[k]);
                let rows = rows[..n].iter().map(|&(coef, _)| (coef, -INF, 0.0));
                let yaw_row = ([0.0, 0.0, 0.0, 0.0, 0.0, 1.0], -yaw, yaw);
                for (coef, lo, hi) in rows.chain(std::iter::once(yaw_row)) {
                    let val: f64 = coef.iter().zip(&c1).map(|(a, b)| a * b).sum();
                    let r = e.row(val, lo, hi, Family::BetweenPoints);
                    if jac {
                        for (i, &cf) in coef.iter().enumerate().filter(|(_, c)| **c != 0.0) {
                            for (&c, &col) in control.iter().zip(&cols0) {
                                e.jac(r, col + i, c * cf);
                            }
                        }
                    }
                }
            }
        }
        // Continuity between domains (2.14): q and v.
        for j in 0..l.domain_ends.len().saturating_sub(1) {
            let (pa, pb_) = (l.domain_ends[j].1, l.domain_ends[j + 1].0);
            for i in 0..nq + nv {
                let (ca, cb) = (l.q(pa) + i, l.q(pb_) + i);
                let r = e.row(x[cb] - x[ca], 0.0, 0.0, Family::Continuity);
                if jac {
                    e.jac(r, cb, 1.0);
                    e.jac(r, ca, -1.0);
                }
            }
        }
        // Periodicity (2.12e) of the cycle: its end state is the mirror
        // image of its start state moved forward by the step.
        if let Some(cycle) = pb.cycle.clone() {
            let (pf, plast) = (l.domain_ends[cycle.start].0, l.domain_ends[cycle.end - 1].1);
            let step = pb.cycle_step();
            let sym = &pb.symmetry;
            for block in [0usize, nq] {
                for i in 0..nq {
                    let shift = if block == 0 && i == 0 { step } else { 0.0 };
                    let (cl, cf) = (l.q(plast) + block + i, l.q(pf) + block + sym.perm[i]);
                    let r = e.row(x[cl] - sym.sign[i] * x[cf] - shift, 0.0, 0.0, Family::Periodicity);
                    if jac {
                        e.jac(r, cl, 1.0);
                        e.jac(r, cf, -sym.sign[i]);
                    }
                }
            }
        }
    }

    /// The wrench inequalities of a contact, linear in its wrench (force
    /// and moment at the contact frame, world axes): the ground is the plane
    /// z = 0 and a contact's frame is held flat, or its edge along the
    /// world's y. Each row is `(coefficients on fx, fy, fz, nx, ny, nz) ·
    /// w ≤ 0`, in an 8-array with the count used: the friction pyramid
    /// inscribed in the cone of μ, and the CoP (2.12b) inside the sole
    /// shrunk by the margin (flat, 8 rows) or on the edge segment shrunk by
    /// the lateral margin (edge, 6 rows; its moment about the edge, n_y, is
    /// zero by a variable bound).
    fn wrench_rows(problem: &Problem, foot: usize, edge: Edge) -> ([([f64; 6], Family); 8], usize) {
        let c = &problem.spec.contact;
        let f = &problem.feet[foot];
        let mu = c.mu / std::f64::consts::SQRT_2;
        let lx = f.length / 2.0 - c.cop_margin[0];
        let ly = f.width / 2.0 - c.cop_margin[1];
        let rows = [
            ([1.0, 0.0, -mu, 0.0, 0.0, 0.0], Family::Friction),
            ([-1.0, 0.0, -mu, 0.0, 0.0, 0.0], Family::Friction),
            ([0.0, 1.0, -mu, 0.0, 0.0, 0.0], Family::Friction),
            ([0.0, -1.0, -mu, 0.0, 0.0, 0.0], Family::Friction),
            // CoP y = n_x / f_z ∈ [−ly, ly]; CoP x = −n_y / f_z ∈ [−lx, lx].
            ([0.0, 0.0, -ly, 1.0, 0.0, 0.0], Family::CenterOfPressure),
            ([0.0, 0.0, -ly, -1.0, 0.0, 0.0], Family::CenterOfPressure),
            ([0.0, 0.0, -lx, 0.0, -1.0, 0.0], Family::CenterOfPressure),
            ([0.0, 0.0, -lx, 0.0, 1.0, 0.0], Family::CenterOfPressure),
        ];
        (rows, if edge == Edge::Flat { 8 } else { 6 })
    }

    /// Value of the running cost.
    fn cost(&self, x: &[f64], grad: Option<&mut [f64]>) -> f64 {
        let l = &self.layout;
        let w = &self.problem.spec.cost;
        let mut f = 0.0;
        let mut grad = grad;
        if let Some(g) = grad.as_deref_mut() {
            g.fill(0.0);
        }
        for (p, pt) in l.points.iter().enumerate() {
            // The quadrature weight scales with the domain's duration.
            let ratio = l.ratio(x, pt.domain);
            let weight = pt.weight * ratio;
            let mut per_t = 0.0;
            for (start, len, wt) in
                [(l.tau(p), l.nu, w.torque), (l.v(p), l.nv, w.velocity), (l.a(p), l.nv, w.acceleration)]
            {
                for i in start..start + len {
                    f += weight * wt * x[i] * x[i];
                    per_t += wt * x[i] * x[i];
                    if let Some(g) = grad.as_deref_mut() {
                        g[i] += 2.0 * weight * wt * x[i];
                    }
                }
            }
            if let Some(g) = grad.as_deref_mut() {
                g[l.duration_var[pt.domain]] += pt.weight / l.nominal_duration[pt.domain] * per_t;
            }
        }
        f
    }

    /// Largest violation of each constraint family at x, with the row.
    pub fn violations(&mut self, x: &[f64]) -> Vec<(Family, f64, usize)> {
        let mut g = vec![0.0; self.rows.len()];
        self.eval(x, Emit { row: 0, g: Some(&mut g), bounds: None, pattern: None, vals: None, k: 0 });
        let mut out: Vec<(Family, f64, usize)> = Vec::new();
        for (r, (&(lo, hi, fam), &v)) in self.rows.iter().zip(&g).enumerate() {
            let viol = (lo - v).max(v - hi).max(0.0);
            match out.iter_mut().find(|(f, _, _)| *f == fam) {
                Some(e) if viol > e.1 => *e = (fam, viol, r),
                Some(_) => {}
                None => out.push((fam, viol, r)),
            }
        }
        out
    }

    /// The variable bounds `(x_l, x_u)`, physical units: joint and torso ranges shrunk by the
    /// margins, rate and effort limits, the posture held (`x_l = x_u`), the wrench bounds.
    pub fn variable_ranges(&self) -> (&[f64], &[f64]) {
        (&self.x_l, &self.x_u)
    }

    /// Largest violation of the variable bounds at x (limits, posture).
    pub fn bound_violation(&self, x: &[f64]) -> f64 {
        x.iter()
            .zip(self.x_l.iter().zip(&self.x_u))
            .map(|(&v, (&lo, &hi))| (lo - v).max(v - hi).max(0.0))
            .fold(0.0, f64::max)
    }
}

impl Transcription<'_> {
    /// Physical variables from Ipopt's scaled ones.
    fn unscale(&mut self, x: &[f64]) -> Vec<f64> {
        let mut xp = std::mem::take(&mut self.x_phys);
        for ((p, &xi), &s) in xp.iter_mut().zip(x).zip(&self.scale) {
            *p = xi * s;
        }
        xp
    }

    /// Ipopt's scaled variables from physical ones.
    pub fn to_scaled(&self, x: &[f64]) -> Vec<f64> {
        x.iter().zip(&self.scale).map(|(a, s)| a / s).collect()
    }

    /// Starting multipliers (physical units, those of a previous solution of the same rows and
    /// variables), given to Ipopt, which reads them with `warm_start_init_point = "yes"`. Refused
    /// (naming both sizes) when they are not one per row and one per variable.
    pub fn set_duals0(&mut self, duals: Duals) -> Result<(), String> {
        let (m, n) = (self.rows.len(), self.layout.n);
        if duals.constraints.len() != m || duals.bounds.len() != n {
            return Err(format!(
                "{} row and {} variable multipliers for {m} rows and {n} variables",
                duals.constraints.len(),
                duals.bounds.len()
            ));
        }
        self.duals0 = Some(duals);
        Ok(())
    }

    /// Whether starting multipliers are set ([`Transcription::set_duals0`]).
    pub fn has_duals0(&self) -> bool {
        self.duals0.is_some()
    }

    /// A solution's multipliers in physical units from Ipopt's: its bound multipliers are those of
    /// the scaled variables `x / scale` (`z_scaled = scale · z`); the rows are not scaled.
    pub fn duals_to_physical(&self, lambda: &[f64], z_l: &[f64], z_u: &[f64]) -> Duals {
        let bounds = z_l.iter().zip(z_u).zip(&self.scale).map(|((l, u), s)| (l - u) / s).collect();
        Duals { constraints: lambda.to_vec(), bounds }
    }

    /// Physical variables from Ipopt's scaled ones.
    pub fn to_physical(&self, x: &[f64]) -> Vec<f64> {
        x.iter().zip(&self.scale).map(|(a, s)| a * s).collect()
    }
}

impl NlpProblem for Transcription<'_> {
    fn n(&self) -> usize {
        self.layout.n
    }
    fn m(&self) -> usize {
        self.rows.len()
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        for i in 0..self.layout.n {
            x_l[i] = self.x_l[i] / self.scale[i];
            x_u[i] = self.x_u[i] / self.scale[i];
        }
        for (i, &(lo, hi, _)) in self.rows.iter().enumerate() {
            g_l[i] = lo;
            g_u[i] = hi;
        }
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&self.to_scaled(&self.x0));
    }

    fn initial_multipliers(&self, lambda: &mut [f64], z_l: &mut [f64], z_u: &mut [f64]) -> bool {
        let Some(d) = &self.duals0 else { return false };
        lambda.copy_from_slice(&d.constraints);
        for (((l, u), &z), s) in z_l.iter_mut().zip(z_u.iter_mut()).zip(&d.bounds).zip(&self.scale) {
            (*l, *u) = ((z * s).max(0.0), (-z * s).max(0.0));
        }
        true
    }
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        let xp = self.unscale(x);
        let f = self.cost(&xp, None);
        self.x_phys = xp;
        Ok(f)
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) -> EvalResult {
        let xp = self.unscale(x);
        self.cost(&xp, Some(grad));
        for (g, s) in grad.iter_mut().zip(&self.scale) {
            *g *= s;
        }
        self.x_phys = xp;
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult {
        let xp = self.unscale(x);
        self.eval(&xp, Emit { row: 0, g: Some(g), bounds: None, pattern: None, vals: None, k: 0 });
        self.x_phys = xp;
        Ok(())
    }
    fn jacobian_structure(&self) -> SparsityPattern {
        SparsityPattern::from_entries(self.pattern.iter().copied())
    }
    fn jacobian_values(&mut self, x: &[f64], vals: &mut [f64]) -> EvalResult {
        let xp = self.unscale(x);
        self.eval(&xp, Emit { row: 0, g: None, bounds: None, pattern: None, vals: Some(vals), k: 0 });
        for (v, &(_, col)) in vals.iter_mut().zip(&self.pattern) {
            *v *= self.scale[col];
        }
        self.x_phys = xp;
        Ok(())
    }
    fn hessian_structure(&self) -> Option<SparsityPattern> {
        self.hessian.as_ref().map(|h| SparsityPattern::from_entries(h.pattern.iter().copied()))
    }
    fn hessian_values(&mut self, x: &[f64], obj_factor: f64, lambda: &[f64], vals: &mut [f64]) -> EvalResult {
        let xp = self.unscale(x);
        self.lagrangian_hessian(&xp, obj_factor, lambda, vals);
        let pattern = &self.hessian.as_ref().expect("built with the transcription").pattern;
        for (v, &(r, c)) in vals.iter_mut().zip(pattern) {
            *v *= self.scale[r] * self.scale[c];
        }
        self.x_phys = xp;
        Ok(())
    }
}
