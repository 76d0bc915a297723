//! Left/right mirror symmetry across the sagittal plane (y → −y), used for
//! cyclic gaits (thesis (2.12e)) and for playing mirrored steps.

use crate::data::Data;
use crate::error::ModelError;
use crate::kinematics::forward_kinematics;
use crate::model::{JointKind, Model};
use crate::spatial::Vec3;

/// A signed permutation of the coordinates: `mirror(q)[i] = sign[i] · q[perm[i]]`.
/// The same map applies to v, a and τ.
#[derive(Clone, Debug, PartialEq)]
pub struct SymmetryMap {
    pub perm: Vec<usize>,
    pub sign: Vec<f64>,
    /// Frame pairs (left, right) found by name, each frame once.
    pub frame_pairs: Vec<(usize, usize)>,
}

/// Default tolerance of [`SymmetryMap::derive`]: 1 µm between a joint and
/// the mirror image of its mirror joint, `1 − |cos θ| ≤ 1e-6` between their axes.
pub const DEFAULT_SYMMETRY_TOLERANCE: f64 = 1e-6;

impl SymmetryMap {
    /// Derives the map from the model: joints and frames are paired by
    /// swapping `left` and `right` in their names (e.g. `left_knee` ↔
    /// `right_knee`), the sign of each pair from the geometry of the axes at
    /// the neutral configuration. Fails, naming the joint, when the model is
    /// not mirror-symmetric within [`DEFAULT_SYMMETRY_TOLERANCE`].
    pub fn derive(model: &Model, left: &str, right: &str) -> Result<SymmetryMap, ModelError> {
        Self::derive_within(model, left, right, DEFAULT_SYMMETRY_TOLERANCE)
    }

    /// [`SymmetryMap::derive`] with a tolerance: the largest distance (m)
    /// between a joint origin and the mirror image of its mirror joint's at
    /// the neutral configuration, and the largest `1 − |cos θ|` between their
    /// axes. A refusal names the joint with the largest mismatch, its value
    /// and how many joints exceed the tolerance.
    pub fn derive_within(model: &Model, left: &str, right: &str, tolerance: f64) -> Result<SymmetryMap, ModelError> {
        let err = |message: String| ModelError::Invalid { path: model.name.clone(), message };
        if !(tolerance.is_finite() && tolerance >= 0.0) {
            return Err(err(format!("symmetry tolerance {tolerance} must be a finite number ≥ 0")));
        }
        let nq = model.nq();
        let mut perm = vec![0; nq];
        let mut sign = vec![1.0; nq];
        let mut data = Data::<f64>::new(model);
        let q0 = vec![0.0; nq];
        forward_kinematics(model, &mut data, &q0);
        let swap = |name: &str| -> String {
            if name.contains(left) {
                name.replace(left, right)
            } else if name.contains(right) {
                name.replace(right, left)
            } else {
                name.to_string()
            }
        };
        let mirror_vec = |p: Vec3<f64>| Vec3([p.0[0], -p.0[1], p.0[2]]);
        // The largest position and axis mismatches, with the joints they belong to.
        let (mut worst_pos, mut worst_axis) = ((0.0f64, 0usize, 0usize), (0.0f64, 0usize, 0usize));
        let mut beyond = 0usize;
        for (i, joint) in model.joints.iter().enumerate() {
            if joint.is_base {
                // x, z, pitch are even; y, roll, yaw are odd.
                perm[joint.idx] = joint.idx;
                sign[joint.idx] = match joint.idx {
                    1 | 3 | 5 => -1.0,
                    _ => 1.0,
                };
                continue;
            }
            let other = swap(&joint.name);
            let k = model
                .joint_id(&other)
                .ok_or_else(|| err(format!("joint `{}` has no mirror joint `{other}`", joint.name)))?;
            let xi = &data.o_x_i[i];
            let xk = &data.o_x_i[k];
            let dist = (mirror_vec(xi.trans) - xk.trans).norm();
            let ai = xi.rot.mul_vec(&joint.axis.vector());
            let ak = xk.rot.mul_vec(&model.joints[k].axis.vector());
            let d = ak.dot(&mirror_vec(ai));
            let axis = (d.abs() - 1.0).abs();
            if dist > worst_pos.0 {
                worst_pos = (dist, i, k);
            }
            if axis > worst_axis.0 {
                worst_axis = (axis, i, k);
            }
            beyond += usize::from(dist > tolerance || axis > tolerance);
            // A reflection maps a translation to its image and reverses rotations.
            let s = match joint.kind {
                JointKind::Prismatic => d.signum(),
                JointKind::Revolute => -d.signum(),
            };
            perm[joint.idx] = model.joints[k].idx;
            sign[joint.idx] = s;
        }
        let name = |j: usize| &model.joints[j].name;
        if worst_pos.0 > tolerance {
            let (dist, i, k) = worst_pos;
            return Err(err(format!(
                "joint `{}` at {:?} does not mirror `{}` at {:?}: {dist:.3e} m apart, beyond the symmetry tolerance \
                 {tolerance:e} ({beyond} joint(s) beyond it; largest axis mismatch 1 − |cos θ| = {:.3e})",
                name(i),
                data.o_x_i[i].trans.0,
                name(k),
                data.o_x_i[k].trans.0,
                worst_axis.0
            )));
        }
        if worst_axis.0 > tolerance {
            let (axis, i, k) = worst_axis;
            return Err(err(format!(
                "the axis of joint `{}` does not mirror the axis of `{}`: 1 − |cos θ| = {axis:.3e}, beyond the \
                 symmetry tolerance {tolerance:e} ({beyond} joint(s) beyond it)",
                name(i),
                name(k)
            )));
        }
        let mut frame_pairs = Vec::new();
        for (i, f) in model.frames.iter().enumerate() {
            if f.name.contains(left)
                && let Some(k) = model.frame_id(&swap(&f.name))
            {
                frame_pairs.push((i, k));
            }
        }
        Ok(SymmetryMap { perm, sign, frame_pairs })
    }

    /// Mirrors a coordinate vector (q, v, a or τ) into `out`.
    pub fn mirror_into(&self, x: &[f64], out: &mut [f64]) {
        for i in 0..self.perm.len() {
            out[i] = self.sign[i] * x[self.perm[i]];
        }
    }

    /// Mirrors a coordinate vector.
    pub fn mirror(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; x.len()];
        self.mirror_into(x, &mut out);
        out
    }
}
