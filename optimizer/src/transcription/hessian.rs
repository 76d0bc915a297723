//! Exact Hessian of the Lagrangian of the transcription.
//!
//! Every nonlinear row belongs to one collocation point and depends only on
//! that point's variables, so the Hessian is block diagonal by point. At
//! point p Ipopt's Lagrangian is, up to linear terms,
//!
//! ```text
//! φ_p = σ·cost_p + λ_dynᵀ RNEA(q, v, a, w) + λ_kinᵀ k(q, v)
//! ```
//!
//! with the inverse dynamics of thesis (2.10) and the kinematic rows k
//! (contact pose and velocity, swing corners, waypoints, CoM height).
//! Its second derivatives have a structure that decides how each block is
//! computed:
//! - RNEA is affine in a (`M(q) a`) and in the wrenches (`−J(q)ᵀ w`) and
//!   quadratic in v; the kinematic rows are affine in v except the contact
//!   accelerations `J(q) a + J̇(q, v) v`, affine in a and quadratic in v.
//! - Nothing curves along the base translation: gravity is uniform and the
//!   wrenches act about frame origins, and the kinematic rows are affine in
//!   the base position.
//! - On a kinematic tree, `∂²/∂x_i ∂x_j` of any of these functions vanishes
//!   unless one of the joints of i and j supports the other: each term of
//!   RNEA (body forces carried to a joint) and of a frame placement or the
//!   CoM depends only on the joints of one chain. For a biped the two legs
//!   never couple.
//!
//! So, per point:
//! - `(q, v) × q` of the dynamics, `λ_dynᵀ ∂²τ/∂x ∂q_i`: one pass of the
//!   λ-projected RNEA derivatives ([`exo_model::ProjectedRneaDerivatives`],
//!   `λ_dynᵀ ∂τ/∂(q, v, a)` without the matrices) in `Dual64` per curving
//!   `q_i`, whose dual parts are that whole column;
//! - `(q, v) × q` of the kinematic rows: in closed form
//!   ([`exo_model::KinematicsHessian`]) from the rows' weights on each frame's
//!   placement and velocity and on the CoM ([`super::kinematic_rows::weights`]);
//! - `v × v`: in closed form ([`exo_model::RneaVelocityHessian`]);
//! - `a × q`: `λ_dynᵀ ∂M/∂q_i`, from the same passes;
//! - `w × q`: `−∂(J(q) λ_dyn)/∂q_i` of each contact frame, one `Dual64`
//!   forward-kinematics pass per `q_i` with `v = λ_dyn`;
//! - the cost's diagonal.
//!
//! A point that carries contact-acceleration rows (a domain's first knot) is
//! done by dual numbers instead: the kinematic rows by one hyper-dual pass per
//! pair of coupled coordinates, `v × v` by polarization of
//! `λ_dynᵀ C(q, v) + λ_accᵀ J̇(q, v) v` (real RNEA passes), and `a × q` as
//! `∂(M(q) λ_dyn + Σ_c J_c(q)ᵀ λ_acc,c)/∂q_i`, one `Dual64` RNEA pass per `q_i`
//! with gravity off, `v = 0`, `a = λ_dyn` and the wrenches `−λ_acc,c`.
//!
//! Points are independent: they are shared among the machine's cores.

use num_dual::{Dual64, HyperDual64};

use exo_model::{FrameWeights, KinematicsHessian, ProjectedRneaDerivatives, RneaVelocityHessian, forward_kinematics};

use exo_model::spatial::{Force, Motion, Transform, Vec3};
use exo_model::{
    Data, ExternalWrench, JointKind, Model, ReferenceFrame, Scalar, forward_kinematics_acceleration,
    forward_kinematics_acceleration_of, forward_kinematics_velocity, frame_classical_acceleration, frame_velocity,
    rnea,
};

use super::KinematicsReady;
use super::kinematic_rows::{self, KinematicRow};

use super::Transcription;
use crate::collocation::Layout;
use crate::problem::Problem;

/// Structure of the Hessian, shared by all points.
pub(super) struct HessianStructure {
    /// Coupled pairs of the local `(q, v)` vector (`q_i` is `i`, `v_i` is
    /// `nq + i`), with the first index ≥ the second.
    qv_pairs: Vec<(usize, usize)>,
    /// Per pair, the joints whose placement or motion a seed on its two
    /// coordinates moves (their subtrees, in topological order): the only
    /// ones its hyper-dual kinematic pass recomputes (empty for v × v).
    pair_joints: Vec<Vec<usize>>,
    /// For each coupled-pair list position of `(v_i, v_i)`: where the cost's
    /// velocity weight is added.
    v_diagonal: Vec<usize>,
    /// The coordinates along which something curves, with the
    /// acceleration coordinates each is coupled to.
    curving: Vec<(usize, Vec<usize>)>,
    /// For each curving coordinate, the part of a projected-derivatives pass its seed changes
    /// (its joint's subtree and ancestors).
    alongs: Vec<exo_model::projected_rnea_derivatives::Along>,
    /// Model with gravity off, for `M(q) λ` by RNEA.
    no_gravity: Model,
    /// Which coordinates move each frame: `moves[frame][dof]`.
    moves: Vec<Vec<bool>>,
    /// Global lower-triangle entries, point after point.
    pub(super) pattern: Vec<(usize, usize)>,
    /// Range of each point's entries in `pattern`.
    ranges: Vec<std::ops::Range<usize>>,
    /// After the points: `(variable, duration variable)` of every v, a and
    /// τ, whose products with the domain's duration appear in the defects
    /// (h = T / intervals) and in the cost (weights ∝ T).
    duration_entries: Vec<(usize, usize)>,
}

impl HessianStructure {
    pub(super) fn new(problem: &Problem, layout: &Layout) -> HessianStructure {
        let model = &problem.model;
        let (nq, nv) = (layout.nq, layout.nv);
        // Joint of each coordinate (nq = nv: one coordinate per joint).
        let mut joint_of = vec![0; nv];
        for (j, joint) in model.joints.iter().enumerate() {
            joint_of[joint.idx] = j;
        }
        let coupled = |i: usize, k: usize| {
            let (ji, jk) = (joint_of[i], joint_of[k]);
            model.supports[ji].contains(&jk) || model.supports[jk].contains(&ji)
        };
        let curves = |i: usize| {
            let j = &model.joints[joint_of[i]];
            !(j.is_base && j.kind == JointKind::Prismatic)
        };
        let mut qv_pairs = Vec::new();
        let mut v_diagonal = vec![0; nv];
        for a in 0..nq + nv {
            for b in 0..=a {
                let (ia, ib) = (a % nq, b % nq);
                let (a_is_q, b_is_q) = (a < nq, b < nq);
                if !coupled(ia, ib) || (a_is_q && !curves(ia)) || (b_is_q && !curves(ib)) {
                    continue;
                }
                if a == b && !a_is_q {
                    v_diagonal[a - nq] = qv_pairs.len();
                }
                qv_pairs.push((a, b));
            }
        }
        let subtree = |i: usize| -> Vec<usize> {
            (0..model.joints.len()).filter(|&k| model.supports[k].contains(&joint_of[i])).collect()
        };
        let pair_joints = qv_pairs
            .iter()
            .map(|&(a, b)| {
                if a >= nq && b >= nq {
                    return Vec::new();
                }
                let mut joints = subtree(a % nq);
                joints.extend(subtree(b % nq));
                joints.sort_unstable();
                joints.dedup();
                joints
            })
            .collect();
        let curving: Vec<(usize, Vec<usize>)> =
            (0..nq).filter(|&i| curves(i)).map(|i| (i, (0..nv).filter(|&k| coupled(i, k)).collect())).collect();
        let moves = model
            .frames
            .iter()
            .map(|f| match f.parent {
                Some(b) => (0..nv).map(|i| model.supports[b].contains(&joint_of[i])).collect(),
                None => vec![false; nv],
            })
            .collect();
        let mut no_gravity = model.clone();
        no_gravity.gravity = Vec3::zeros();
        let alongs = curving
            .iter()
            .map(|(i, _)| exo_model::projected_rnea_derivatives::Along::new(model, joint_of[*i]))
            .collect();
        let mut s = HessianStructure {
            qv_pairs,
            pair_joints,
            v_diagonal,
            curving,
            alongs,
            no_gravity,
            moves,
            pattern: Vec::new(),
            ranges: Vec::new(),
            duration_entries: Vec::new(),
        };
        for p in 0..layout.points.len() {
            let start = s.pattern.len();
            let mut entries = std::mem::take(&mut s.pattern);
            s.point_entries(layout, p, |r, c| entries.push((r.max(c), r.min(c))));
            s.pattern = entries;
            s.ranges.push(start..s.pattern.len());
        }
        for (p, pt) in layout.points.iter().enumerate() {
            let t = layout.duration_var[pt.domain];
            for var in (layout.v(p)..layout.v(p) + 2 * layout.nv).chain(layout.tau(p)..layout.tau(p) + layout.nu) {
                s.duration_entries.push((var, t));
                s.pattern.push((t, var));
            }
        }
        s
    }

    /// The entries of point `p`, in the order [`point_values`] fills them.
    fn point_entries(&self, layout: &Layout, p: usize, mut entry: impl FnMut(usize, usize)) {
        let (q0, a0, t0) = (layout.q(p), layout.a(p), layout.tau(p));
        debug_assert_eq!(layout.v(p), q0 + layout.nq, "v follows q");
        for &(a, b) in &self.qv_pairs {
            entry(q0 + a, q0 + b);
        }
        for (i, coupled) in &self.curving {
            for &k in coupled {
                entry(a0 + k, q0 + i);
            }
        }
        for (k, &frame) in layout.points[p].frames.iter().enumerate() {
            let moves = &self.moves[frame];
            let w0 = layout.wrench(p, k);
            for (i, _) in self.curving.iter().filter(|(i, _)| moves[*i]) {
                for r in 0..6 {
                    entry(w0 + r, q0 + i);
                }
            }
        }
        for i in 0..layout.nu {
            entry(t0 + i, t0 + i);
        }
        for i in 0..layout.nv {
            entry(a0 + i, a0 + i);
        }
    }

    pub(super) fn nnz(&self) -> usize {
        self.pattern.len()
    }
}

/// Per-thread workspace of the Hessian passes.
pub(super) struct HessianWorkspace {
    hyper: Data<HyperDual64>,
    dual: Data<Dual64>,
    q: Vec<HyperDual64>,
    v: Vec<HyperDual64>,
    a: Vec<HyperDual64>,
    fext_d: Vec<ExternalWrench<Dual64>>,
    kin: Vec<HyperDual64>,
    qd: Vec<Dual64>,
    lambda_d: Vec<Dual64>,
    zero_d: Vec<Dual64>,
    real: Data<f64>,
    qr: Vec<f64>,
    vr: Vec<f64>,
    zero_r: Vec<f64>,
    /// `Q(e_i)` of the velocity polarization.
    q_unit: Vec<f64>,
    /// `λ_dynᵀ ∂τ/∂(q, v, a)` in `Dual64` (its passes along each curving `q_b` give
    /// `λ_dynᵀ ∂²τ/∂x ∂q_b`), λ_dyn lifted, and `λ_dynᵀ ∂²τ/∂x_a ∂q_b` at `[b (nq + nv) + a]`.
    projected: ProjectedRneaDerivatives<Dual64>,
    lambda_dyn_d: Vec<Dual64>,
    /// Placements and motions of the point with no seed, restored after each pair.
    base_li: Vec<Transform<HyperDual64>>,
    base_o: Vec<Transform<HyperDual64>>,
    base_v: Vec<Motion<HyperDual64>>,
    base_a: Vec<Motion<HyperDual64>>,
    vd: Vec<Dual64>,
    ad: Vec<Dual64>,
    dyn_second: Vec<f64>,
    /// `λ_dynᵀ ∂M/∂q_b` at `[b nv + j]`, from the same passes.
    a_second: Vec<f64>,
    /// The closed-form Hessian of the kinematic rows (points without contact accelerations), dense
    /// `2nv × 2nv`, its workspace and the rows' weights per frame.
    kin_hessian: KinematicsHessian,
    kin_h: Vec<f64>,
    /// The closed-form `∂²(λ_dynᵀ τ)/∂v²` (points without contact accelerations), dense nv × nv.
    rnea_vv: RneaVelocityHessian,
    vv: Vec<f64>,
    frame_weights: Vec<(usize, FrameWeights)>,
}

impl HessianWorkspace {
    pub(super) fn new(model: &Model) -> HessianWorkspace {
        let nv = model.nv();
        HessianWorkspace {
            hyper: Data::new(model),
            dual: Data::new(model),
            q: vec![HyperDual64::from(0.0); nv],
            v: vec![HyperDual64::from(0.0); nv],
            a: vec![HyperDual64::from(0.0); nv],
            fext_d: Vec::with_capacity(2),
            kin: Vec::with_capacity(64),
            qd: vec![Dual64::from(0.0); nv],
            lambda_d: vec![Dual64::from(0.0); nv],
            zero_d: vec![Dual64::from(0.0); nv],
            real: Data::new(model),
            qr: vec![0.0; nv],
            vr: vec![0.0; nv],
            zero_r: vec![0.0; nv],
            q_unit: vec![0.0; nv],
            projected: ProjectedRneaDerivatives::new(model),
            lambda_dyn_d: vec![Dual64::from(0.0); nv],
            base_li: vec![Transform::identity(); model.joints.len()],
            base_o: vec![Transform::identity(); model.joints.len()],
            base_v: vec![Motion::zeros(); model.joints.len()],
            base_a: vec![Motion::zeros(); model.joints.len()],
            vd: vec![Dual64::from(0.0); nv],
            ad: vec![Dual64::from(0.0); nv],
            dyn_second: vec![0.0; nv * 2 * nv],
            a_second: vec![0.0; nv * nv],
            kin_hessian: KinematicsHessian::new(model),
            kin_h: vec![0.0; 4 * nv * nv],
            rnea_vv: RneaVelocityHessian::new(model),
            vv: vec![0.0; nv * nv],
            frame_weights: Vec::with_capacity(4),
        }
    }
}

/// Where the multipliers of a point's nonlinear rows are.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct PointRows {
    /// First dynamics row (nv rows).
    pub dynamics: usize,
    /// First kinematic row.
    pub kinematic: usize,
    /// Number of kinematic rows.
    pub n_kinematic: usize,
}

/// Everything a point's values depend on, read-only.
struct Inputs<'a> {
    problem: &'a Problem,
    layout: &'a Layout,
    structure: &'a HessianStructure,
    rows: &'a [PointRows],
    kinematic: &'a [Vec<KinematicRow>],
    x: &'a [f64],
    sigma: f64,
    lambda: &'a [f64],
}

impl Inputs<'_> {
    /// Fills `vals` (the entries of point `p`, unscaled).
    fn point_values(&self, p: usize, ws: &mut HessianWorkspace, vals: &mut [f64]) {
        let (pb, l, s) = (self.problem, self.layout, self.structure);
        let model = &pb.model;
        let (nq, nv) = (l.nq, l.nv);
        let pt = &l.points[p];
        let x = self.x;
        let (iq, iv, ia) = (l.q(p), l.v(p), l.a(p));
        let rows = self.rows[p];
        let lambda_dyn = &self.lambda[rows.dynamics..rows.dynamics + nv];
        let lambda_kin = &self.lambda[rows.kinematic..rows.kinematic + rows.n_kinematic];
        let mut k = 0;
        // (q, v) × (q, v): hyper-dual passes of the kinematic rows.
        for i in 0..nv {
            ws.q[i] = HyperDual64::from(x[iq + i]);
            ws.v[i] = HyperDual64::from(x[iv + i]);
            ws.a[i] = HyperDual64::from(x[ia + i]);
        }
        // λ of the contact-acceleration rows, the last kinematic rows, as a
        // 6-vector per contact frame (zero on the components not held).
        let acc0 = rows.n_kinematic - Transcription::acceleration_row_count(pb, pt);
        let mut next = acc0;
        let acc_feet: Vec<(usize, [f64; 6])> = Transcription::acceleration_feet(pb, pt)
            .map(|(frame, mask)| {
                let mut lam = [0.0; 6];
                for (r, &held) in mask.iter().enumerate() {
                    if held {
                        lam[r] = lambda_kin[next];
                        next += 1;
                    }
                }
                (frame, lam)
            })
            .collect();
        // v × v: φ is quadratic in v with v-independent curvature. Without contact accelerations
        // that is `λ_dynᵀ C(q, v)` alone, in closed form ([`exo_model::RneaVelocityHessian`]).
        // With them, `λ_dynᵀ C(q, v) + λ_accᵀ J̇(q, v) v` (gravity, a and the wrenches off) comes
        // by polarization of that homogeneous quadratic Q: `H_ii = 2 Q(e_i)`,
        // `H_ij = Q(e_i + e_j) − Q(e_i) − Q(e_j)`, from real RNEA passes.
        ws.qr.copy_from_slice(&x[iq..iq + nv]);
        ws.vr.fill(0.0);
        // Points with contact-acceleration rows (a domain's first knot) take the dual-number
        // passes below; the others the closed forms.
        let accelerations = !acc_feet.is_empty();
        if !accelerations {
            forward_kinematics(model, &mut ws.real, &ws.qr);
            ws.vv.fill(0.0);
            ws.rnea_vv.add(model, &ws.real, lambda_dyn, &mut ws.vv);
        } else {
            for i in 0..nv {
                ws.vr[i] = 1.0;
                ws.q_unit[i] = velocity_quadratic(&s.no_gravity, ws, &acc_feet, lambda_dyn);
                ws.vr[i] = 0.0;
            }
        }
        // (q, v) × q of the dynamics: one dual pass of the λ-projected derivatives per curving q_b.
        for i in 0..nv {
            ws.qd[i] = Dual64::from(x[iq + i]);
            ws.vd[i] = Dual64::from(x[iv + i]);
            ws.ad[i] = Dual64::from(x[ia + i]);
        }
        ws.fext_d.clear();
        for (c, &frame) in pt.frames.iter().enumerate() {
            let w = &x[l.wrench(p, c)..l.wrench(p, c) + 6];
            let d = |i: usize| Dual64::from(w[i]);
            ws.fext_d.push(ExternalWrench {
                frame,
                wrench: Force { lin: Vec3([d(0), d(1), d(2)]), ang: Vec3([d(3), d(4), d(5)]) },
            });
        }
        for (k, &lam) in lambda_dyn.iter().enumerate() {
            ws.lambda_dyn_d[k] = Dual64::from(lam);
        }
        // One pass with no seed, then per curving coordinate only what its seed moves (the same
        // bits as a whole pass; `exo_model::projected_rnea_derivatives`).
        ws.projected.compute_base(model, &ws.qd, &ws.vd, &ws.ad, &ws.fext_d, &ws.lambda_dyn_d);
        for ((b, _), along) in s.curving.iter().zip(&s.alongs) {
            let b = *b;
            ws.qd[b].eps = 1.0;
            ws.projected.compute_along(model, &ws.qd, along);
            ws.qd[b].eps = 0.0;
            let pr = &ws.projected;
            let row = &mut ws.dyn_second[b * (nq + nv)..(b + 1) * (nq + nv)];
            for (a, out) in row.iter_mut().enumerate() {
                *out = if a < nq { pr.dq[a].eps } else { pr.dv[a - nq].eps };
            }
            // And `λ_dynᵀ ∂M/∂q_b` (`∂/∂q_b` of `λ_dynᵀ ∂τ/∂a`), the a × q entries of the dynamics.
            for (j, out) in ws.a_second[b * nv..(b + 1) * nv].iter_mut().enumerate() {
                *out = pr.da[j].eps;
            }
        }
        // The kinematic rows' (q, v) × q entries. Without contact accelerations, in closed form
        // ([`exo_model::kinematics_hessian`]) from the rows' weights on each frame's placement and
        // velocity and on the CoM. With them (a domain's first knot), by hyper-dual passes: forward
        // kinematics once with no seed, then per pair only the subtrees its seeds move, restored
        // afterwards.
        let kin_rows = &self.kinematic[p];
        debug_assert_eq!(accelerations, kinematic_rows::needs_accelerations(kin_rows));
        let closed_form = rows.n_kinematic > 0 && !accelerations;
        if closed_form {
            let n2 = nq + nv;
            ws.kin_h.fill(0.0);
            // `ws.real` holds the placements of q (the v × v block above, closed form there too).
            ws.vr.copy_from_slice(&x[iv..iv + nv]);
            let com = kinematic_rows::weights(kin_rows, lambda_kin, &mut ws.frame_weights);
            for (frame, w) in &ws.frame_weights {
                ws.kin_hessian.add_frame(model, &ws.real, &ws.vr, *frame, w, &mut ws.kin_h);
            }
            if com.0[2] != 0.0 {
                ws.kin_hessian.add_com(model, &ws.real, &com, &mut ws.kin_h);
            }
            debug_assert_eq!(ws.kin_h.len(), n2 * n2);
            ws.vr.fill(0.0);
        } else if rows.n_kinematic > 0 {
            forward_kinematics_acceleration(model, &mut ws.hyper, &ws.q, &ws.v, &ws.a);
            ws.base_li.copy_from_slice(&ws.hyper.li_x_i);
            ws.base_o.copy_from_slice(&ws.hyper.o_x_i);
            ws.base_v.copy_from_slice(&ws.hyper.v);
            ws.base_a.copy_from_slice(&ws.hyper.a);
        }
        for (pair, &(a, b)) in s.qv_pairs.iter().enumerate() {
            if a >= nq && b >= nq {
                let (i, j) = (a - nq, b - nq);
                vals[k] = if !accelerations {
                    ws.vv[i * nv + j]
                } else if i == j {
                    2.0 * ws.q_unit[i]
                } else {
                    ws.vr[i] = 1.0;
                    ws.vr[j] = 1.0;
                    let qij = velocity_quadratic(&s.no_gravity, ws, &acc_feet, lambda_dyn);
                    ws.vr[i] = 0.0;
                    ws.vr[j] = 0.0;
                    qij - ws.q_unit[i] - ws.q_unit[j]
                };
                k += 1;
                continue;
            }
            // b < nq here (a ≥ b and the v × v pairs are done).
            let mut phi = ws.dyn_second[b * (nq + nv) + a];
            if closed_form {
                phi += ws.kin_h[a * (nq + nv) + b];
            } else if rows.n_kinematic > 0 {
                seed(&mut ws.q, &mut ws.v, nq, a, |d| d.eps1 = 1.0);
                seed(&mut ws.q, &mut ws.v, nq, b, |d| d.eps2 = 1.0);
                let joints = &s.pair_joints[pair];
                forward_kinematics_acceleration_of(model, &mut ws.hyper, &ws.q, &ws.v, &ws.a, joints);
                ws.kin.clear();
                let ready = KinematicsReady::Complete;
                kinematic_rows::evaluate(model, kin_rows, &mut ws.hyper, &ws.q, &ws.v, &ws.a, ready, &mut ws.kin);
                debug_assert_eq!(ws.kin.len(), rows.n_kinematic);
                for (r, &lam) in ws.kin.iter().zip(lambda_kin) {
                    phi += lam * r.eps1eps2;
                }
                seed(&mut ws.q, &mut ws.v, nq, a, |d| *d = HyperDual64::from(d.re));
                seed(&mut ws.q, &mut ws.v, nq, b, |d| *d = HyperDual64::from(d.re));
                for &j in joints {
                    ws.hyper.li_x_i[j] = ws.base_li[j];
                    ws.hyper.o_x_i[j] = ws.base_o[j];
                    ws.hyper.v[j] = ws.base_v[j];
                    ws.hyper.a[j] = ws.base_a[j];
                }
            }
            vals[k] = phi;
            k += 1;
        }
        // a × q: ∂(M(q) λ_dyn + Σ J_cᵀ λ_acc,c)/∂q_i. Without contact accelerations, the first
        // term alone, from the projected passes above. With them, the second term comes from the
        // contact-acceleration rows `J_c a + J̇_c v` (the last rows of the kinematic ones): RNEA
        // with gravity off, v = 0, a = λ_dyn and the wrenches −λ_acc,c at the contact frames.
        for i in 0..nv {
            ws.qd[i] = Dual64::from(x[iq + i]);
            ws.lambda_d[i] = Dual64::from(lambda_dyn[i]);
        }
        if !accelerations {
            for (i, coupled) in &s.curving {
                for &j in coupled {
                    vals[k] = ws.a_second[*i * nv + j];
                    k += 1;
                }
            }
        } else {
            ws.fext_d.clear();
            for &(frame, lam) in &acc_feet {
                let d = |r: usize| Dual64::from(-lam[r]);
                ws.fext_d.push(ExternalWrench {
                    frame,
                    wrench: Force { lin: Vec3([d(0), d(1), d(2)]), ang: Vec3([d(3), d(4), d(5)]) },
                });
            }
            for (i, coupled) in &s.curving {
                ws.qd[*i].eps = 1.0;
                let m_lambda = rnea(&s.no_gravity, &mut ws.dual, &ws.qd, &ws.zero_d, &ws.lambda_d, &ws.fext_d);
                for &j in coupled {
                    vals[k] = m_lambda[j].eps;
                    k += 1;
                }
                ws.qd[*i].eps = 0.0;
            }
        }
        // w × q: −∂(J(q) λ_dyn)/∂q_i of each contact frame, from one
        // forward-kinematics pass per coordinate.
        let first_w = k;
        let n_moving: Vec<usize> =
            pt.frames.iter().map(|&f| s.curving.iter().filter(|(i, _)| s.moves[f][*i]).count()).collect();
        let mut seen = vec![0usize; pt.contacts.len()];
        for (i, _) in &s.curving {
            if !pt.frames.iter().any(|&f| s.moves[f][*i]) {
                continue;
            }
            ws.qd[*i].eps = 1.0;
            forward_kinematics_velocity(model, &mut ws.dual, &ws.qd, &ws.lambda_d);
            let mut base = first_w;
            for (c, &frame) in pt.frames.iter().enumerate() {
                if s.moves[frame][*i] {
                    let vel = frame_velocity(model, &ws.dual, frame, ReferenceFrame::LocalWorldAligned);
                    let at = base + 6 * seen[c];
                    for r in 0..3 {
                        vals[at + r] = -vel.lin.0[r].eps;
                        vals[at + 3 + r] = -vel.ang.0[r].eps;
                    }
                    seen[c] += 1;
                }
                base += 6 * n_moving[c];
            }
            ws.qd[*i].eps = 0.0;
        }
        k = first_w + 6 * n_moving.iter().sum::<usize>();
        // The cost's diagonal (2 σ w_p weight), the weight stretched with
        // the domain's duration.
        let cost = &pb.spec.cost;
        let weight = pt.weight * l.ratio(x, pt.domain);
        for _ in 0..l.nu {
            vals[k] = 2.0 * self.sigma * weight * cost.torque;
            k += 1;
        }
        for _ in 0..nv {
            vals[k] = 2.0 * self.sigma * weight * cost.acceleration;
            k += 1;
        }
        for &d in &s.v_diagonal {
            vals[d] += 2.0 * self.sigma * weight * cost.velocity;
        }
        debug_assert_eq!(k, vals.len(), "point {p}: values and structure disagree");
    }
}

/// `Q(v) = λ_dynᵀ C(q, v) + λ_accᵀ J̇(q, v) v` at `(ws.qr, ws.vr)`: the part
/// of φ quadratic in v, by a real RNEA pass with gravity off and the
/// classical accelerations of the contact frames at `a = 0`.
fn velocity_quadratic(
    no_gravity: &Model,
    ws: &mut HessianWorkspace,
    acc_feet: &[(usize, [f64; 6])],
    lambda_dyn: &[f64],
) -> f64 {
    let tau = rnea(no_gravity, &mut ws.real, &ws.qr, &ws.vr, &ws.zero_r, &[]);
    let mut q: f64 = tau.iter().zip(lambda_dyn).map(|(t, l)| t * l).sum();
    if !acc_feet.is_empty() {
        forward_kinematics_acceleration(no_gravity, &mut ws.real, &ws.qr, &ws.vr, &ws.zero_r);
        for &(frame, lam) in acc_feet {
            let acc = frame_classical_acceleration(no_gravity, &ws.real, frame, ReferenceFrame::LocalWorldAligned);
            for r in 0..3 {
                q += lam[r] * acc.lin.0[r] + lam[3 + r] * acc.ang.0[r];
            }
        }
    }
    q
}

/// Applies `f` to local coordinate `idx` of the stacked `(q, v)`.
#[inline]
fn seed<S: Scalar>(q: &mut [S], v: &mut [S], nq: usize, idx: usize, f: impl FnOnce(&mut S)) {
    if idx < nq { f(&mut q[idx]) } else { f(&mut v[idx - nq]) }
}

impl Transcription<'_> {
    /// Hessian of the Lagrangian at the physical point `x`, unscaled, in
    /// the order of the structure's pattern.
    pub(super) fn lagrangian_hessian(&mut self, x: &[f64], sigma: f64, lambda: &[f64], vals: &mut [f64]) {
        let structure = self.hessian.as_ref().expect("hessian structure built with the transcription");
        let inputs = Inputs {
            problem: self.problem,
            layout: &self.layout,
            structure,
            rows: &self.point_rows,
            kinematic: &self.kinematic,
            x,
            sigma,
            lambda,
        };
        let n_points = self.layout.points.len();
        let workers = self.hessian_workspaces.len().clamp(1, n_points.max(1));
        // Contiguous runs of points, one per worker.
        let per = n_points.div_ceil(workers);
        let mut chunks: Vec<(std::ops::Range<usize>, &mut [f64], &mut HessianWorkspace)> = Vec::new();
        let mut rest = vals;
        let mut taken = 0;
        for (w, ws) in self.hessian_workspaces.iter_mut().enumerate().take(workers) {
            let pts = (w * per).min(n_points)..((w + 1) * per).min(n_points);
            let end = if pts.is_empty() { taken } else { structure.ranges[pts.end - 1].end };
            let (mine, tail) = std::mem::take(&mut rest).split_at_mut(end - taken);
            rest = tail;
            taken = end;
            chunks.push((pts, mine, ws));
        }
        let run = |(pts, mine, ws): (std::ops::Range<usize>, &mut [f64], &mut HessianWorkspace)| {
            let base = pts.clone().next().map_or(0, |p| structure.ranges[p].start);
            for p in pts {
                let r = &structure.ranges[p];
                inputs.point_values(p, ws, &mut mine[r.start - base..r.end - base]);
            }
        };
        if chunks.len() == 1 {
            chunks.into_iter().for_each(run);
        } else {
            let run = &run;
            std::thread::scope(|scope| {
                for chunk in chunks {
                    scope.spawn(move || run(chunk));
                }
            });
        }
        self.duration_hessian(x, sigma, lambda, rest);
    }

    /// The `(v, a, τ) × T` entries, in `vals` (the tail of the values after
    /// the points): `σ ∂²cost/∂x∂T` and `λ · ∂²defect/∂x∂T` (the defects'
    /// derivative terms are `h = T / intervals` times their coefficient).
    fn duration_hessian(&mut self, x: &[f64], sigma: f64, lambda: &[f64], vals: &mut [f64]) {
        let structure = self.hessian.as_ref().expect("hessian structure built with the transcription");
        let l = &self.layout;
        let scratch = &mut self.duration_scratch;
        for &(var, _) in &structure.duration_entries {
            scratch[var] = 0.0;
        }
        let w = &self.problem.spec.cost;
        for (p, pt) in l.points.iter().enumerate() {
            let per_t = 2.0 * sigma * pt.weight / l.nominal_duration[pt.domain];
            for (start, len, wt) in
                [(l.tau(p), l.nu, w.torque), (l.v(p), l.nv, w.velocity), (l.a(p), l.nv, w.acceleration)]
            {
                for i in start..start + len {
                    scratch[i] += per_t * wt * x[i];
                }
            }
        }
        // The defect rows, walked in the order `eval` emits them.
        let (nq, nv) = (l.nq, l.nv);
        let mut row = self.defect_row0;
        let unit = crate::collocation::defect_rows(l.method, 1.0);
        for int in &l.intervals {
            let dh_dt = int.h / l.nominal_duration[int.domain];
            let pts = [int.k0, int.mid.unwrap_or(int.k0), int.k1];
            for deriv in [nq, nq + nv] {
                for coef in &unit {
                    for i in 0..nv {
                        for j in [1, 3, 5] {
                            if coef[j] != 0.0 {
                                scratch[l.points[pts[j / 2]].offset + deriv + i] += lambda[row] * coef[j] * dh_dt;
                            }
                        }
                        row += 1;
                    }
                }
            }
        }
        for (v, &(var, _)) in vals.iter_mut().zip(&structure.duration_entries) {
            *v = scratch[var];
        }
    }
}
