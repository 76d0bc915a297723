//! The initial guess of a solve from scratch: a kinematically consistent
//! walk. The base moves forward at constant speed and sways over the
//! stance foot; the stance feet rest on their footprints and the swing
//! foot follows a smooth arc to its landing footprint, by inverse
//! kinematics of the legs; velocities and accelerations by finite
//! differences; the weight shared by the contact feet; torques from RNEA.

use nalgebra::{DMatrix, DVector};

use exo_model::spatial::{Force, Mat3, Transform, Vec3};
use exo_model::{
    Data, ExternalWrench, ReferenceFrame, center_of_mass, com_jacobian, forward_kinematics, frame_jacobian,
    frame_placement, rnea,
};

use crate::collocation::Layout;
use crate::problem::{Edge, Problem};

fn smoothstep(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

/// Toe-up pitch [rad] of a foot that lands on its heel in domain `d` (the
/// middle of its `landing_pitch` range), or 0 for a flat landing.
fn landing_pitch(d: &crate::problem::Domain) -> f64 {
    d.spec.landing_pitch.map_or(0.0, |r| 0.5 * (r[0] + r[1]))
}

/// A foot's target: sole origin (x, y, z) and toe-up pitch.
#[derive(Clone, Copy, Debug)]
struct FootTarget {
    origin: [f64; 3],
    pitch: f64,
}

impl FootTarget {
    /// The sole resting on its edge `edge` at `point` (the edge centre),
    /// pitched toe-up by `pitch`.
    fn on_edge(foot: &crate::problem::Foot, edge: Edge, point: [f64; 3], pitch: f64) -> FootTarget {
        let r = -edge.offset(foot.length);
        FootTarget { origin: [point[0] + r * pitch.cos(), point[1], point[2] + r * pitch.sin()], pitch }
    }
}

/// The target of foot `f` at the fraction `tau` of domain `j`. Contact
/// feet rest on their footprints: flat, or rolling on an edge (a heel
/// from the landing pitch down to flat, a toe from flat up to the pitch of
/// the next heel landing); the swing foot goes from where the previous
/// domain left it to its landing along a smooth arc.
fn foot_target(problem: &Problem, j: usize, f: usize, tau: f64) -> FootTarget {
    let d = &problem.domains[j];
    let foot = &problem.feet[f];
    let roll = problem.domains.iter().map(landing_pitch).fold(0.0, f64::max);
    if let Some(k) = d.contacts.iter().position(|&c| c == f) {
        let edge = d.edges[k];
        let point = foot.edge_target(edge, d.footprint_x[f]);
        let pitch = match edge {
            Edge::Flat => 0.0,
            Edge::Heel => {
                let from = j.checked_sub(1).map_or(roll, |i| landing_pitch(&problem.domains[i]));
                from * (1.0 - smoothstep(tau))
            }
            Edge::Toe => -roll * smoothstep(tau),
        };
        return FootTarget::on_edge(foot, edge, point, pitch);
    }
    // Swing: from the end of the previous domain to the landing.
    let from = match j.checked_sub(1) {
        Some(i) => foot_target(problem, i, f, 1.0),
        None => FootTarget { origin: [d.footprint_x[f], foot.lane_y, 0.0], pitch: 0.0 },
    };
    let edge = d.spec.landing;
    let x1 = d.footprint_x[1 - f] + d.spec.step.unwrap_or(0.0);
    let to = FootTarget::on_edge(foot, edge, foot.edge_target(edge, x1), landing_pitch(d));
    let h = d.spec.swing_height.unwrap_or(0.0);
    let s = smoothstep(tau);
    let lerp = |a: f64, b: f64| a + (b - a) * s;
    FootTarget {
        origin: [
            lerp(from.origin[0], to.origin[0]),
            foot.lane_y,
            lerp(from.origin[2], to.origin[2]) + 4.0 * h * tau * (1.0 - tau),
        ],
        pitch: lerp(from.pitch, to.pitch),
    }
}

/// Foot targets of every foot at point `p`.
fn foot_targets(problem: &Problem, layout: &Layout, p: usize) -> Vec<FootTarget> {
    let pt = &layout.points[p];
    let (a, b) = layout.domain_ends[pt.domain];
    let tau = (pt.t - layout.points[a].t) / (layout.points[b].t - layout.points[a].t).max(1e-12);
    (0..problem.feet.len()).map(|f| foot_target(problem, pt.domain, f, tau)).collect()
}

/// Moves the coordinates `cols` of `q` (damped least squares, at most 30
/// steps) until every foot of the problem has its pose in `targets` and,
/// with `com`, the CoM its horizontal position.
pub(crate) fn feet_ik(
    problem: &Problem,
    data: &mut Data<f64>,
    q: &mut [f64],
    cols: &[usize],
    targets: &[Transform<f64>],
    com: Option<[f64; 2]>,
) {
    let model = &problem.model;
    let nf = problem.feet.len();
    for _ in 0..30 {
        forward_kinematics(model, data, q);
        let mut r = DVector::zeros(6 * nf + if com.is_some() { 2 } else { 0 });
        for (f, foot) in problem.feet.iter().enumerate() {
            let x = frame_placement(model, data, foot.frame);
            for k in 0..3 {
                r[6 * f + k] = x.trans.0[k] - targets[f].trans.0[k];
            }
            // Orientation error: the skew part of R R_targetᵀ.
            let e = x.rot.mul_mat(&targets[f].rot.transpose()).0;
            r[6 * f + 3] = 0.5 * (e[2][1] - e[1][2]);
            r[6 * f + 4] = 0.5 * (e[0][2] - e[2][0]);
            r[6 * f + 5] = 0.5 * (e[1][0] - e[0][1]);
        }
        let mut jm = feet_jacobian(problem, data, cols);
        if let Some(c) = com {
            let now = center_of_mass(model, data);
            let jc = com_jacobian(model, data);
            jm = jm.resize_vertically(6 * nf + 2, 0.0);
            for k in 0..2 {
                r[6 * nf + k] = now.0[k] - c[k];
                for (i, &col) in cols.iter().enumerate() {
                    jm[(6 * nf + k, i)] = jc[(k, col)];
                }
            }
        }
        if r.amax() < 1e-10 {
            break;
        }
        let Some(dq) = damped_least_squares(&jm, &r) else { break };
        for (c, &col) in cols.iter().enumerate() {
            q[col] -= dq[c];
        }
    }
}

/// The feet's stacked Jacobians (local-world-aligned, 6 rows per foot of
/// the problem) restricted to the coordinates `cols`, from the placements
/// in `data`.
fn feet_jacobian(problem: &Problem, data: &mut Data<f64>, cols: &[usize]) -> DMatrix<f64> {
    let mut jm = DMatrix::zeros(6 * problem.feet.len(), cols.len());
    for (f, foot) in problem.feet.iter().enumerate() {
        let j = frame_jacobian(&problem.model, data, foot.frame, ReferenceFrame::LocalWorldAligned);
        for row in 0..6 {
            for (c, &col) in cols.iter().enumerate() {
                jm[(6 * f + row, c)] = j[(row, col)];
            }
        }
    }
    jm
}

/// `argmin ‖J x − r‖² + 1e-8 ‖x‖²`.
fn damped_least_squares(jm: &DMatrix<f64>, r: &DVector<f64>) -> Option<DVector<f64>> {
    let jt = jm.transpose();
    let mut h = &jt * jm;
    for i in 0..jm.ncols() {
        h[(i, i)] += 1e-8;
    }
    h.cholesky().map(|c| c.solve(&(&jt * r)))
}

/// Time derivative of per-point values by finite differences over distinct
/// times (central inside a domain sequence, one-sided at the ends).
pub(crate) fn time_derivative(layout: &Layout, xs: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let np = layout.points.len();
    (0..np)
        .map(|p| {
            let t = layout.points[p].t;
            let prev = (0..p).rev().find(|&k| layout.points[k].t < t - 1e-9);
            let next = (p + 1..np).find(|&k| layout.points[k].t > t + 1e-9);
            let (i, j) = match (prev, next) {
                (Some(i), Some(j)) => (i, j),
                (None, Some(j)) => (p, j),
                (Some(i), None) => (i, p),
                (None, None) => (p, p),
            };
            let dt = layout.points[j].t - layout.points[i].t;
            (0..xs[p].len()).map(|k| if dt > 0.0 { (xs[j][k] - xs[i][k]) / dt } else { 0.0 }).collect()
        })
        .collect()
}

/// Physical variable vector of the guess (bounds are applied by the caller).
pub fn kinematic_guess(problem: &Problem, layout: &Layout) -> Vec<f64> {
    let model = &problem.model;
    let mut data = Data::new(model);
    let np = layout.points.len();
    let mut qs: Vec<Vec<f64>> = Vec::with_capacity(np);
    let mut q = problem.q_stand.clone();
    // Leg joints moved by IK: every actuated coordinate.
    let cols: Vec<usize> = std::iter::once(2).chain(model.actuated().map(|j| j.idx)).collect();
    for p in 0..np {
        let pt = &layout.points[p];
        let d = &problem.domains[pt.domain];
        let (a, b) = layout.domain_ends[pt.domain];
        let tau = (pt.t - layout.points[a].t) / (layout.points[b].t - layout.points[a].t).max(1e-12);
        let targets = foot_targets(problem, layout, p);
        // The base between the feet, swaying over the stance foot; its
        // height is left to the inverse kinematics.
        let mid = targets.iter().map(|t| t.origin[0]).sum::<f64>() / targets.len() as f64;
        q[0] = problem.q_stand[0] + mid;
        q[1] = match d.contacts.as_slice() {
            [s] => 0.6 * problem.feet[*s].lane_y * (std::f64::consts::PI * tau).sin(),
            _ => 0.0,
        };
        let poses: Vec<Transform<f64>> = targets
            .iter()
            .map(|t| {
                // The target pitched toe-up (a rotation by −pitch about y).
                let (c, sn) = (t.pitch.cos(), t.pitch.sin());
                Transform { rot: Mat3([[c, 0.0, -sn], [0.0, 1.0, 0.0], [sn, 0.0, c]]), trans: Vec3(t.origin) }
            })
            .collect();
        feet_ik(problem, &mut data, &mut q, &cols, &poses, None);
        qs.push(q.clone());
    }
    let vs = time_derivative(layout, &qs);
    let accs = time_derivative(layout, &vs);
    let weight = model.mass * exo_model::model::STANDARD_GRAVITY;
    let mut x = vec![0.0; layout.n];
    for p in 0..np {
        let pt = &layout.points[p];
        let d = &problem.domains[pt.domain];
        let (a, b) = layout.domain_ends[pt.domain];
        let tau = (pt.t - layout.points[a].t) / (layout.points[b].t - layout.points[a].t).max(1e-12);
        let mut fext = Vec::new();
        for (k, &c) in pt.contacts.iter().enumerate() {
            // The weight moves linearly from where the previous domain left
            // it to where the next one takes it (or the domain unloads it).
            let single = |d: &crate::problem::Domain| (d.contacts.len() == 1).then(|| d.contacts[0]);
            let start = match pt.domain.checked_sub(1).and_then(|j| single(&problem.domains[j])) {
                Some(stance) => f64::from(u8::from(stance == c)),
                None if pt.contacts.len() == 1 => 1.0,
                None => 0.5,
            };
            let end = match (d.unload_at_end, problem.domains.get(pt.domain + 1).and_then(single)) {
                (Some(u), _) => f64::from(u8::from(u != c)),
                (None, Some(stance)) => f64::from(u8::from(stance == c)),
                (None, None) if pt.contacts.len() == 1 => 1.0,
                (None, None) => 0.5,
            };
            let share = if pt.contacts.len() == 1 { 1.0 } else { start + (end - start) * tau };
            let w = layout.wrench(p, k);
            x[w + 2] = share * weight;
            fext.push(ExternalWrench {
                frame: pt.frames[k],
                wrench: Force { lin: Vec3([0.0, 0.0, share * weight]), ang: Vec3([0.0; 3]) },
            });
        }
        store_point(problem, layout, &mut data, &mut x, p, [&qs[p], &vs[p], &accs[p]], &fext);
    }
    x
}

/// Writes point `p`'s q, v, a into `x`, and the actuated torques that make them consistent with
/// the wrenches `fext` by RNEA (thesis (2.10)).
pub(crate) fn store_point(
    problem: &Problem,
    layout: &Layout,
    data: &mut Data<f64>,
    x: &mut [f64],
    p: usize,
    [q, v, a]: [&[f64]; 3],
    fext: &[ExternalWrench<f64>],
) {
    let tau_full = rnea(&problem.model, data, q, v, a, fext);
    for i in 0..layout.nu {
        x[layout.tau(p) + i] = tau_full[6 + i];
    }
    x[layout.q(p)..layout.q(p) + layout.nq].copy_from_slice(q);
    x[layout.v(p)..layout.v(p) + layout.nv].copy_from_slice(v);
    x[layout.a(p)..layout.a(p) + layout.nv].copy_from_slice(a);
}
