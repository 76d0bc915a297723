//! The kinematic rows of a collocation point, as data.
//!
//! Each row is one component of a frame's world placement, of its velocity
//! or classical acceleration (local-world-aligned), or of the CoM, less a
//! constant: contact pose and velocity (2.12b), swing-sole corners above the
//! ground, touch-down and swing-height waypoints (2.12f), the CoM height, the
//! contact accelerations. The list of a point is built once
//! ([`point_rows`]); the values, their dual-number derivatives and the
//! closed-form Hessian ([`exo_model::KinematicsHessian`]) all read the same
//! list, so they cannot disagree on what a row is.

use exo_model::spatial::Vec3;
use exo_model::{
    Data, FrameId, FrameWeights, Model, ReferenceFrame, Scalar, center_of_mass, forward_kinematics_acceleration,
    frame_classical_acceleration, frame_placement, frame_velocity,
};

use super::{Family, KinematicsReady, Transcription};
use crate::collocation::Layout;
use crate::problem::{Edge, Problem};

const INF: f64 = f64::INFINITY;

/// What a kinematic row measures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Quantity {
    /// Component of the frame origin's world position.
    Position(usize),
    /// Entry `(row, column)` of the frame's world rotation.
    Rotation(usize, usize),
    /// World height of the point `(x, y, 0)` of the frame (a sole corner).
    Height { x: f64, y: f64 },
    /// Component of the frame origin's velocity, world axes.
    LinearVelocity(usize),
    /// Component of the frame's angular velocity, world axes.
    AngularVelocity(usize),
    /// Component of the frame's classical acceleration, world axes: linear 0–2, angular 3–5.
    Acceleration(usize),
    /// CoM height (2.7).
    ComHeight,
}

/// One kinematic row: `quantity(frame) − offset` within `[lo, hi]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct KinematicRow {
    pub frame: FrameId,
    pub quantity: Quantity,
    pub offset: f64,
    pub lo: f64,
    pub hi: f64,
    pub family: Family,
}

impl KinematicRow {
    fn new(frame: FrameId, quantity: Quantity, offset: f64, lo: f64, hi: f64, family: Family) -> KinematicRow {
        KinematicRow { frame, quantity, offset, lo, hi, family }
    }
}

/// The kinematic rows of point `p`, in the order of the constraint vector:
/// contact pose and velocity, swing corners, touch-down and swing-height
/// waypoints, CoM height, and last the contact accelerations (the only rows
/// that depend on `a`, affinely).
pub(crate) fn point_rows(problem: &Problem, layout: &Layout, p: usize) -> Vec<KinematicRow> {
    let mut rows = Vec::new();
    let pt = &layout.points[p];
    let dom = &problem.domains[pt.domain];
    let (contact_rows, landing_rows) = Transcription::kinematic_row_set(problem, pt);
    // Contact feet on their footprint, flat and at rest, at the mesh
    // knots. Not at the Hermite–Simpson midpoints: with the pose and the
    // velocity held at both knots, the q-defect already gives the foot
    // zero velocity at the midpoint to first order, so midpoint pose or
    // velocity rows are nearly dependent on the knots' rows (tried: Ipopt
    // stalls on the degenerate Jacobian). The acceleration rows below
    // keep the foot still between the knots instead.
    for (k, &c) in pt.contacts.iter().enumerate().filter(|_| contact_rows && !pt.is_mid) {
        let foot = &problem.feet[c];
        let edge = pt.edges[k];
        let target = foot.edge_target(edge, dom.footprint_x[c]);
        contact_at_rest(&mut rows, pt.frames[k], edge, target, None);
        // On an edge, the rest of the sole stays above the ground: the
        // toe up on the heel (the sole's x axis rising, R₂₀ ≥ 0), the
        // heel up on the toe.
        let frame = pt.frames[k];
        match edge {
            Edge::Flat => {}
            Edge::Heel => {
                rows.push(KinematicRow::new(frame, Quantity::Rotation(2, 0), 0.0, 0.0, INF, Family::ContactPose))
            }
            Edge::Toe => {
                rows.push(KinematicRow::new(frame, Quantity::Rotation(2, 0), 0.0, -INF, 0.0, Family::ContactPose))
            }
        }
    }
    // A foot that came off an edge (or landed on its heel) at the end of
    // the previous domain and rests flat in this one: the previous
    // domain's last knot holds its edge still, these two rows lay the
    // sole flat (no pitch, no pitch rate) at this domain's first knot.
    for k in 0..pt.contacts.len() {
        if Transcription::flattens(problem, pt, k) {
            let frame = pt.frames[k];
            rows.push(KinematicRow::new(frame, Quantity::Rotation(2, 0), 0.0, 0.0, 0.0, Family::ContactPose));
            rows.push(KinematicRow::new(frame, Quantity::AngularVelocity(1), 0.0, 0.0, 0.0, Family::ContactVelocity));
        }
    }
    if let Some(s) = dom.swing {
        let foot = &problem.feet[s];
        // At lift-off and touch-down the sole lies flat on the ground
        // (inherited or touch-down rows): corner rows there would be
        // active and dependent on those equalities.
        let clearance = problem.spec.bounds.swing_clearance;
        let corners =
            if pt.first || pt.last { &[][..] } else { &[(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)][..] };
        for &(sx, sy) in corners {
            let corner = Quantity::Height { x: sx * foot.length / 2.0, y: sy * foot.width / 2.0 };
            rows.push(KinematicRow::new(foot.frame, corner, 0.0, clearance, INF, Family::SwingClearance));
        }
        if landing_rows {
            // Touch-down (2.12f): on the footprint, flat and at rest, or
            // its heel edge at rest with the toe up within the range.
            let edge = dom.spec.landing;
            let target = foot.edge_target(edge, dom.footprint_x[1 - s] + dom.spec.step.unwrap_or(0.0));
            contact_at_rest(&mut rows, foot.edge_frame(edge), edge, target, Some(Family::Waypoint));
            if let Some([lo, hi]) = dom.spec.landing_pitch {
                rows.push(KinematicRow::new(
                    foot.frame,
                    Quantity::Rotation(2, 0),
                    0.0,
                    lo.sin(),
                    hi.sin(),
                    Family::Waypoint,
                ));
            }
        }
        if Some(p) == Transcription::mid_domain_point(layout, pt.domain) {
            let h = dom.spec.swing_height.unwrap_or(0.0);
            rows.push(KinematicRow::new(foot.frame, Quantity::Position(2), h, 0.0, 0.0, Family::Waypoint));
        }
    }
    if contact_rows || landing_rows || !pt.first && !pt.last {
        let b = problem.spec.bounds.com_height;
        rows.push(KinematicRow::new(0, Quantity::ComHeight, 0.0, b[0], b[1], Family::ComHeight));
    }
    // Contact feet at rest at the acceleration level, `J a + J̇ v = 0`
    // (the holonomic constraint differentiated twice), once per domain.
    // With the pose and velocity rows at every knot, the defects leave
    // the contact feet one free acceleration mode per domain (to first
    // order): `J a = α` at every knot and `−α/2` at every midpoint. The
    // foot rests at every knot, yet `v(t)`, the Hermite cubic of (v, a),
    // moves it by `h·α·s(1−s)(1−2s)` in between (up to 0.1 h α). One row
    // per domain fixes α; rows at more knots would repeat it (a
    // degenerate Jacobian, on which Ipopt stalls for hundreds of
    // iterations).
    for (frame, mask) in Transcription::acceleration_feet(problem, pt) {
        for (r, &held) in mask.iter().enumerate() {
            if held {
                rows.push(KinematicRow::new(
                    frame,
                    Quantity::Acceleration(r),
                    0.0,
                    0.0,
                    0.0,
                    Family::ContactAcceleration,
                ));
            }
        }
    }
    rows
}

/// The rows of a contact held still on the ground, positions first and
/// velocities second (local-world-aligned), in the pose and velocity
/// families unless `family` names one for all:
/// - flat (12 rows): the sole origin on `target`, flat (`R₂₀ = R₂₁ = 0`
///   and no yaw, `R₁₀ = 0`), linear and angular velocity zero;
/// - on an edge (10 rows): the edge centre on `target`, the edge (the
///   sole's y axis) along the world's y (`R₀₁ = R₂₁ = 0`), the edge
///   centre's velocity and the angular velocity but its pitch rate (about
///   the edge, world y) zero: the foot rolls freely on the edge.
fn contact_at_rest(rows: &mut Vec<KinematicRow>, frame: FrameId, edge: Edge, target: [f64; 3], family: Option<Family>) {
    use Quantity::*;
    let pose: &[Quantity] = match edge {
        Edge::Flat => &[Position(0), Position(1), Position(2), Rotation(2, 0), Rotation(2, 1), Rotation(1, 0)],
        Edge::Heel | Edge::Toe => &[Position(0), Position(1), Position(2), Rotation(0, 1), Rotation(2, 1)],
    };
    let velocity: &[Quantity] = match edge {
        Edge::Flat => &[
            LinearVelocity(0),
            LinearVelocity(1),
            LinearVelocity(2),
            AngularVelocity(0),
            AngularVelocity(1),
            AngularVelocity(2),
        ],
        Edge::Heel | Edge::Toe => {
            &[LinearVelocity(0), LinearVelocity(1), LinearVelocity(2), AngularVelocity(0), AngularVelocity(2)]
        }
    };
    for &q in pose {
        let offset = if let Position(i) = q { target[i] } else { 0.0 };
        rows.push(KinematicRow::new(frame, q, offset, 0.0, 0.0, family.unwrap_or(Family::ContactPose)));
    }
    for &q in velocity {
        rows.push(KinematicRow::new(frame, q, 0.0, 0.0, 0.0, family.unwrap_or(Family::ContactVelocity)));
    }
}

/// Whether any row reads accelerations.
pub(crate) fn needs_accelerations(rows: &[KinematicRow]) -> bool {
    rows.iter().any(|r| matches!(r.quantity, Quantity::Acceleration(_)))
}

/// Values of `rows` at `(q, v, a)`, in any scalar, appended to `out`. With
/// [`KinematicsReady::Velocities`], `data` holds the placements and body
/// velocities of `(q, v)` and the accelerations are computed here if a row
/// needs them; with `Complete`, everything is there.
#[allow(clippy::too_many_arguments)]
pub(crate) fn evaluate<S: Scalar>(
    model: &Model,
    rows: &[KinematicRow],
    data: &mut Data<S>,
    q: &[S],
    v: &[S],
    a: &[S],
    ready: KinematicsReady,
    out: &mut Vec<S>,
) {
    if ready == KinematicsReady::Velocities && needs_accelerations(rows) {
        forward_kinematics_acceleration(model, data, q, v, a);
    }
    // Consecutive rows of one frame (the contact and touch-down groups) share its placement,
    // velocity and acceleration, each computed on first use.
    let mut frame = usize::MAX;
    let mut placed: Option<exo_model::spatial::Transform<S>> = None;
    let mut moving: Option<exo_model::spatial::Motion<S>> = None;
    let mut accelerating: Option<exo_model::spatial::Motion<S>> = None;
    for row in rows {
        if row.quantity != Quantity::ComHeight && row.frame != frame {
            (frame, placed, moving, accelerating) = (row.frame, None, None, None);
        }
        let f = row.frame;
        let mut x = || *placed.get_or_insert_with(|| frame_placement(model, data, f));
        let value = match row.quantity {
            Quantity::Position(i) => x().trans.0[i],
            Quantity::Rotation(i, j) => x().rot.0[i][j],
            Quantity::Height { x: cx, y: cy } => x().act_point(&Vec3([S::c(cx), S::c(cy), S::zero()])).0[2],
            Quantity::LinearVelocity(i) => {
                moving.get_or_insert_with(|| frame_velocity(model, data, f, ReferenceFrame::LocalWorldAligned)).lin.0[i]
            }
            Quantity::AngularVelocity(i) => {
                moving.get_or_insert_with(|| frame_velocity(model, data, f, ReferenceFrame::LocalWorldAligned)).ang.0[i]
            }
            Quantity::Acceleration(i) => {
                let acc = accelerating.get_or_insert_with(|| {
                    frame_classical_acceleration(model, data, f, ReferenceFrame::LocalWorldAligned)
                });
                if i < 3 { acc.lin.0[i] } else { acc.ang.0[i - 3] }
            }
            Quantity::ComHeight => center_of_mass(model, data).0[2],
        };
        out.push(value - S::c(row.offset));
    }
}

/// The weights of `λᵀ rows` on each frame's quantities and on the CoM, for
/// the closed-form Hessian: `(frame, weights)` per frame in `frames`, the
/// CoM's in the return value. The contact accelerations are not covered
/// (their points take the hyper-dual path).
pub(crate) fn weights(rows: &[KinematicRow], lambda: &[f64], frames: &mut Vec<(FrameId, FrameWeights)>) -> Vec3<f64> {
    debug_assert_eq!(rows.len(), lambda.len(), "one multiplier per row");
    frames.clear();
    let mut com = Vec3::zeros();
    for (row, &lam) in rows.iter().zip(lambda) {
        if row.quantity == Quantity::ComHeight {
            com.0[2] += lam;
            continue;
        }
        let at = match frames.iter().position(|(f, _)| *f == row.frame) {
            Some(i) => i,
            None => {
                frames.push((row.frame, FrameWeights::zeros()));
                frames.len() - 1
            }
        };
        let w = &mut frames[at].1;
        match row.quantity {
            Quantity::Position(i) => w.position.0[i] += lam,
            Quantity::Rotation(i, j) => w.rotation.0[i][j] += lam,
            Quantity::Height { x, y } => {
                // (R c + p)_z: the height weighs p_z and the bottom row of R.
                w.position.0[2] += lam;
                w.rotation.0[2][0] += lam * x;
                w.rotation.0[2][1] += lam * y;
            }
            Quantity::LinearVelocity(i) => w.linear_velocity.0[i] += lam,
            Quantity::AngularVelocity(i) => w.angular_velocity.0[i] += lam,
            Quantity::Acceleration(_) | Quantity::ComHeight => unreachable!("not a frame quantity of ψ"),
        }
    }
    com
}
