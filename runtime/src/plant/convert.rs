//! The one place where exo's coordinates meet MuJoCo's.
//!
//! exo (docs/model.md, thesis (2.1)): `q = (x, y, z, roll, pitch, yaw, q_1 … q_n)` with the base
//! orientation `R = Rz(yaw) Ry(pitch) Rx(roll)` and `v = q̇` exactly.
//!
//! MuJoCo (free joint): `qpos = (p, quat, joints)` with `quat = (w, x, y, z)` the orientation of
//! the root body in the world, and `qvel = (ṗ in world axes, ω in body axes, q̇_joints)`.
//!
//! Both describe the same root body frame (the URDF root link frame), so
//! `qvel = T(q) v` with `T = diag(1₃, Rᵀ E(rpy), 1ₙ)`, where `ω_world = E(rpy) (roll̇, pitcḣ, yaẇ)`
//! and `E = [Rz Ry x̂ | Rz ŷ | ẑ]`. The generalized forces transform with the transpose,
//! `τ_exo = Tᵀ τ_mj`, and the mass matrices with `M_exo = Tᵀ M_mj T` (equal kinetic energies).
//! `T` is singular at pitch = ±90° (the exo orientation chart's singularity, docs/model.md).

use exo_model::spatial::Mat3;

/// Where exo's actuated joints live in MuJoCo's `qpos` / `qvel` (from `jnt_qposadr`,
/// `jnt_dofadr`), and whether a free joint leads.
#[derive(Clone, Debug, PartialEq)]
pub struct CoordinateMap {
    /// A floating base: exo's first 6 coordinates ↔ MuJoCo's free joint (7 qpos, 6 qvel).
    pub floating: bool,
    /// For exo's actuated joint `k` (exo index `n_base + k`), its MuJoCo qpos address.
    pub qpos_adr: Vec<usize>,
    /// For exo's actuated joint `k`, its MuJoCo dof (qvel) address.
    pub dof_adr: Vec<usize>,
    /// MuJoCo's `nq` and `nv`.
    pub mj_nq: usize,
    pub mj_nv: usize,
}

impl CoordinateMap {
    /// exo's nq (= nv).
    pub fn exo_n(&self) -> usize {
        self.n_base() + self.qpos_adr.len()
    }
    /// 6 for a floating base, else 0.
    pub fn n_base(&self) -> usize {
        if self.floating { 6 } else { 0 }
    }

    /// exo `(q, v)` → MuJoCo `(qpos, qvel)`.
    pub fn exo_to_mujoco(&self, q: &[f64], v: &[f64], qpos: &mut [f64], qvel: &mut [f64]) {
        let nb = self.n_base();
        if self.floating {
            let rpy = [q[3], q[4], q[5]];
            qpos[..3].copy_from_slice(&q[..3]);
            qpos[3..7].copy_from_slice(&rpy_to_quat(rpy));
            qvel[..3].copy_from_slice(&v[..3]);
            qvel[3..6].copy_from_slice(&rpy_rate_to_body_omega(rpy, [v[3], v[4], v[5]]));
        }
        for (k, (&a, &d)) in self.qpos_adr.iter().zip(&self.dof_adr).enumerate() {
            qpos[a] = q[nb + k];
            qvel[d] = v[nb + k];
        }
    }

    /// MuJoCo `(qpos, qvel)` → exo `(q, v)`. The yaw is the principal value in (−π, π], or the
    /// representative nearest `yaw_hint` when given (continuity across ±π).
    pub fn mujoco_to_exo(&self, qpos: &[f64], qvel: &[f64], yaw_hint: Option<f64>, q: &mut [f64], v: &mut [f64]) {
        let nb = self.n_base();
        if self.floating {
            let quat = [qpos[3], qpos[4], qpos[5], qpos[6]];
            let mut rpy = quat_to_rpy(quat);
            if let Some(h) = yaw_hint {
                rpy[2] = unwrap_near(rpy[2], h);
            }
            q[..3].copy_from_slice(&qpos[..3]);
            q[3..6].copy_from_slice(&rpy);
            v[..3].copy_from_slice(&qvel[..3]);
            v[3..6].copy_from_slice(&body_omega_to_rpy_rate(rpy, [qvel[3], qvel[4], qvel[5]]));
        }
        for (k, (&a, &d)) in self.qpos_adr.iter().zip(&self.dof_adr).enumerate() {
            q[nb + k] = qpos[a];
            v[nb + k] = qvel[d];
        }
    }

    /// The Jacobian `T(q)` of `qvel = T v`, row-major `mj_nv × exo_n`.
    pub fn velocity_map(&self, q: &[f64]) -> Vec<f64> {
        let n = self.exo_n();
        let mut t = vec![0.0; self.mj_nv * n];
        let nb = self.n_base();
        if self.floating {
            for i in 0..3 {
                t[i * n + i] = 1.0;
            }
            let b = body_rate_matrix([q[3], q[4], q[5]]);
            for i in 0..3 {
                for j in 0..3 {
                    t[(3 + i) * n + 3 + j] = b[i][j];
                }
            }
        }
        for (k, &d) in self.dof_adr.iter().enumerate() {
            t[d * n + nb + k] = 1.0;
        }
        t
    }
}

/// `y` shifted by a multiple of 2π to be nearest `hint`.
pub fn unwrap_near(y: f64, hint: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    y + two_pi * ((hint - y) / two_pi).round()
}

/// Unit quaternion `(w, x, y, z)` of `Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn rpy_to_quat(rpy: [f64; 3]) -> [f64; 4] {
    let (sr, cr) = (rpy[0] * 0.5).sin_cos();
    let (sp, cp) = (rpy[1] * 0.5).sin_cos();
    let (sy, cy) = (rpy[2] * 0.5).sin_cos();
    [cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr, cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr]
}

/// Rotation matrix (row-major, columns = rotated axes) of a quaternion `(w, x, y, z)`, which
/// need not be normalized.
pub fn quat_to_mat(q: [f64; 4]) -> Mat3<f64> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
    Mat3([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ])
}

/// Unit quaternion `(w, x, y, z)` with `w ≥ 0` of a rotation matrix (Shepperd's method).
pub fn mat_to_quat(m: &Mat3<f64>) -> [f64; 4] {
    let r = &m.0;
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [0.25 * s, (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [(r[2][1] - r[1][2]) / s, 0.25 * s, (r[0][1] + r[1][0]) / s, (r[0][2] + r[2][0]) / s]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [(r[0][2] - r[2][0]) / s, (r[0][1] + r[1][0]) / s, 0.25 * s, (r[1][2] + r[2][1]) / s]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [(r[1][0] - r[0][1]) / s, (r[0][2] + r[2][0]) / s, (r[1][2] + r[2][1]) / s, 0.25 * s]
    };
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
    [sign * q[0] / n, sign * q[1] / n, sign * q[2] / n, sign * q[3] / n]
}

/// `(roll, pitch, yaw)` of a quaternion `(w, x, y, z)`; the yaw is the principal value.
pub fn quat_to_rpy(q: [f64; 4]) -> [f64; 3] {
    quat_to_mat(q).to_rpy()
}

/// `E(rpy)`: `ω_world = E (roll̇, pitcḣ, yaẇ)` for `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn rpy_rate_matrix_world(rpy: [f64; 3]) -> [[f64; 3]; 3] {
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    // Columns: Rz Ry x̂, Rz ŷ, ẑ.
    [[cy * cp, -sy, 0.0], [sy * cp, cy, 0.0], [-sp, 0.0, 1.0]]
}

/// `Rᵀ E(rpy)`: `ω_body = Rᵀ E (roll̇, pitcḣ, yaẇ)`.
pub fn body_rate_matrix(rpy: [f64; 3]) -> [[f64; 3]; 3] {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    // Columns: x̂, Rxᵀ ŷ, Rxᵀ Ryᵀ ẑ (the classical ZYX body-rate matrix).
    [[1.0, 0.0, -sp], [0.0, cr, sr * cp], [0.0, -sr, cr * cp]]
}

/// Body angular velocity from the rpy rates.
pub fn rpy_rate_to_body_omega(rpy: [f64; 3], rate: [f64; 3]) -> [f64; 3] {
    mul3(&body_rate_matrix(rpy), rate)
}

/// The rpy rates from the body angular velocity (singular at pitch = ±90°).
pub fn body_omega_to_rpy_rate(rpy: [f64; 3], w: [f64; 3]) -> [f64; 3] {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let yaw_rate = (sr * w[1] + cr * w[2]) / cp;
    let pitch_rate = cr * w[1] - sr * w[2];
    let roll_rate = w[0] + sp * yaw_rate;
    [roll_rate, pitch_rate, yaw_rate]
}

fn mul3(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use exo_model::spatial::Vec3;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    const RPYS: [[f64; 3]; 5] =
        [[0.0, 0.0, 0.0], [0.3, -0.2, 1.0], [-1.2, 0.7, -2.9], [0.1, 1.4, 3.0], [2.5, -0.4, 0.2]];

    #[test]
    fn quaternion_matches_rpy_matrix() {
        for rpy in RPYS {
            let r = Mat3::from_rpy(rpy[0], rpy[1], rpy[2]);
            let rq = quat_to_mat(rpy_to_quat(rpy));
            for i in 0..3 {
                for j in 0..3 {
                    assert!(close(r.0[i][j], rq.0[i][j], 1e-14), "{rpy:?}");
                }
            }
            let back = quat_to_rpy(rpy_to_quat(rpy));
            for k in 0..3 {
                assert!(close(back[k], rpy[k], 1e-12), "{rpy:?} → {back:?}");
            }
            let q1 = rpy_to_quat(rpy);
            let q2 = mat_to_quat(&r);
            let s = if q1[0] < 0.0 { -1.0 } else { 1.0 };
            for k in 0..4 {
                assert!(close(s * q1[k], q2[k], 1e-14));
            }
        }
    }

    #[test]
    fn rate_matrices_match_finite_differences_of_the_rotation() {
        // ω_world× = Ṙ Rᵀ, checked by central differences along a random rpy rate.
        let h = 1e-6;
        for rpy in RPYS {
            let rate = [0.7, -1.1, 0.4];
            let at = |s: f64| Mat3::from_rpy(rpy[0] + s * rate[0], rpy[1] + s * rate[1], rpy[2] + s * rate[2]);
            let (rp, rm, r) = (at(h), at(-h), at(0.0));
            let mut rdot = Mat3([[0.0; 3]; 3]);
            for i in 0..3 {
                for j in 0..3 {
                    rdot.0[i][j] = (rp.0[i][j] - rm.0[i][j]) / (2.0 * h);
                }
            }
            let wx = rdot.mul_mat(&r.transpose());
            let w_fd = [wx.0[2][1], wx.0[0][2], wx.0[1][0]];
            let w = mul3(&rpy_rate_matrix_world(rpy), rate);
            for k in 0..3 {
                assert!(close(w[k], w_fd[k], 1e-8));
            }
            let wb = r.tr_mul_vec(&Vec3(w)).0;
            let wb2 = rpy_rate_to_body_omega(rpy, rate);
            for k in 0..3 {
                assert!(close(wb[k], wb2[k], 1e-12));
            }
            let back = body_omega_to_rpy_rate(rpy, wb2);
            for k in 0..3 {
                assert!(close(back[k], rate[k], 1e-11));
            }
        }
    }

    #[test]
    fn round_trip_with_joints_and_yaw_unwrapping() {
        let map = CoordinateMap { floating: true, qpos_adr: vec![7, 8], dof_adr: vec![6, 7], mj_nq: 9, mj_nv: 8 };
        let q = [0.1, -0.2, 0.9, 0.05, -0.1, 4.0, 0.3, -0.4];
        let v = [0.5, 0.1, -0.2, 0.3, 0.2, -0.7, 1.0, 2.0];
        let (mut qpos, mut qvel) = (vec![0.0; 9], vec![0.0; 8]);
        map.exo_to_mujoco(&q, &v, &mut qpos, &mut qvel);
        let (mut q2, mut v2) = (vec![0.0; 8], vec![0.0; 8]);
        map.mujoco_to_exo(&qpos, &qvel, Some(3.9), &mut q2, &mut v2);
        for k in 0..8 {
            assert!(close(q[k], q2[k], 1e-12) && close(v[k], v2[k], 1e-12), "{k}");
        }
        // qvel = T v.
        let t = map.velocity_map(&q);
        for i in 0..8 {
            let s: f64 = (0..8).map(|j| t[i * 8 + j] * v[j]).sum();
            assert!(close(s, qvel[i], 1e-14));
        }
        // Without a hint the yaw is the principal value.
        map.mujoco_to_exo(&qpos, &qvel, None, &mut q2, &mut v2);
        assert!(close(q2[5], 4.0 - std::f64::consts::TAU, 1e-12));
    }
}
