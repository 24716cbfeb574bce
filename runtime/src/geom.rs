//! Small rigid-body helpers on fixed-size nalgebra types (stack only).
//!
//! Rotations are perturbed on the left in world coordinates: `R(ε) = exp([ε]×) R`, so the
//! Jacobian of a rotation-valued quantity is the 3×n matrix mapping dx to ε.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

use crate::program::Pose;

/// The skew-symmetric matrix `[v]×` with `[v]× w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rotation matrix of a `[w, x, y, z]` quaternion (normalised first).
pub fn quat_to_matrix(q: [f64; 4]) -> Matrix3<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])).to_rotation_matrix().into_inner()
}

/// `[w, x, y, z]` of a rotation matrix, in closed form (Shepperd's method: the largest of
/// `4w² = 1 + tr R` and `4x² = 1 + 2R₀₀ − tr R` (and y, z alike) is taken from the diagonal, the
/// other three from the off-diagonal sums and differences divided by it, so no component
/// is found by dividing by a small number), normalised, with `w ≥ 0`.
pub fn matrix_to_quat(r: &Matrix3<f64>) -> [f64; 4] {
    let trace = r[(0, 0)] + r[(1, 1)] + r[(2, 2)];
    let q = if trace >= r[(0, 0)].max(r[(1, 1)]).max(r[(2, 2)]) {
        let s = 2.0 * (1.0 + trace).sqrt();
        [0.25 * s, (r[(2, 1)] - r[(1, 2)]) / s, (r[(0, 2)] - r[(2, 0)]) / s, (r[(1, 0)] - r[(0, 1)]) / s]
    } else if r[(0, 0)] >= r[(1, 1)] && r[(0, 0)] >= r[(2, 2)] {
        let s = 2.0 * (1.0 + 2.0 * r[(0, 0)] - trace).sqrt();
        [(r[(2, 1)] - r[(1, 2)]) / s, 0.25 * s, (r[(0, 1)] + r[(1, 0)]) / s, (r[(0, 2)] + r[(2, 0)]) / s]
    } else if r[(1, 1)] >= r[(2, 2)] {
        let s = 2.0 * (1.0 + 2.0 * r[(1, 1)] - trace).sqrt();
        [(r[(0, 2)] - r[(2, 0)]) / s, (r[(0, 1)] + r[(1, 0)]) / s, 0.25 * s, (r[(1, 2)] + r[(2, 1)]) / s]
    } else {
        let s = 2.0 * (1.0 + 2.0 * r[(2, 2)] - trace).sqrt();
        [(r[(1, 0)] - r[(0, 1)]) / s, (r[(0, 2)] + r[(2, 0)]) / s, (r[(1, 2)] + r[(2, 1)]) / s, 0.25 * s]
    };
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
    q.map(|v| sign * v / norm)
}

/// Position and rotation matrix of a program pose.
pub fn pose_parts(p: &Pose) -> (Vector3<f64>, Matrix3<f64>) {
    (Vector3::from(p.translation), quat_to_matrix(p.rotation))
}

/// A program pose from position and rotation matrix.
pub fn pose_from_parts(t: &Vector3<f64>, r: &Matrix3<f64>) -> Pose {
    Pose { translation: [t.x, t.y, t.z], rotation: matrix_to_quat(r) }
}

/// The pose `(t, R)` as the 6-vector `[t, log R]` (translation, rotation vector).
pub fn pose_vector(t: &Vector3<f64>, r: &Matrix3<f64>) -> [f64; 6] {
    let phi = log_so3(r);
    [t.x, t.y, t.z, phi.x, phi.y, phi.z]
}

/// The pose `P = (t, R)` relative to a frame `F = (t_F, R_F)`, `F⁻¹P`, as the 6-vector
/// `[R_Fᵀ (t − t_F), log(R_Fᵀ R)]`: how an object attached to `F` sits on it.
pub fn relative_pose(t_f: &Vector3<f64>, r_f: &Matrix3<f64>, t: &Vector3<f64>, r: &Matrix3<f64>) -> [f64; 6] {
    pose_vector(&(r_f.transpose() * (t - t_f)), &(r_f.transpose() * r))
}

/// `exp([φ]×)`: the rotation by angle |φ| about φ/|φ| (Rodrigues).
pub fn exp_so3(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let k = skew(phi);
    let (a, b) = if theta2 < 1e-12 {
        (1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0)
    } else {
        let theta = theta2.sqrt();
        (theta.sin() / theta, (1.0 - theta.cos()) / theta2)
    };
    Matrix3::identity() + k * a + k * k * b
}

/// The rotation vector φ with `exp([φ]×) = R`, |φ| ≤ π, accurate for small angles too.
///
/// With `w = vee(R − Rᵀ)/2 = sin θ · axis` and `cos θ = (tr R − 1)/2`: θ = atan2(|w|, cos θ)
/// and φ = w θ / sin θ; near θ = π the axis comes from the symmetric part,
/// `(R + Rᵀ)/2 = cos θ I + (1 − cos θ) a aᵀ`.
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let w = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]) * 0.5;
    let cos = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let sin = w.norm();
    let theta = sin.atan2(cos);
    if cos > -0.9 {
        let k = if sin < 1e-8 { 1.0 + theta * theta / 6.0 } else { theta / sin };
        return w * k;
    }
    // Near π: a aᵀ = ((R + Rᵀ)/2 − cos θ I) / (1 − cos θ); take its best-conditioned column.
    let s = ((r + r.transpose()) * 0.5 - Matrix3::identity() * cos) / (1.0 - cos);
    let i = (0..3).max_by(|&a, &b| s[(a, a)].total_cmp(&s[(b, b)])).unwrap_or(0);
    let mut axis = s.column(i).into_owned() / s[(i, i)].max(1e-300).sqrt();
    if axis.dot(&w) < 0.0 {
        axis = -axis;
    }
    axis.normalize() * theta
}

/// The left Jacobian of SO(3): `exp([φ + δ]×) ≈ exp([J_l(φ) δ]×) exp([φ]×)`.
/// `J_l = I + (1 − cos θ)/θ² [φ]× + (θ − sin θ)/θ³ [φ]×²`.
pub fn left_jacobian_so3(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let k = skew(phi);
    let (a, b) = if theta2 < 1e-10 {
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        let theta = theta2.sqrt();
        ((1.0 - theta.cos()) / theta2, (theta - theta.sin()) / (theta2 * theta))
    };
    Matrix3::identity() + k * a + k * k * b
}

/// Rotation about z by `yaw` [rad].
pub fn rot_z(yaw: f64) -> Matrix3<f64> {
    let (s, c) = yaw.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Rotation from roll, pitch, yaw (URDF convention: `Rz(yaw) Ry(pitch) Rx(roll)`).
pub fn rpy(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw).into_inner()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_and_log_are_inverse() {
        for phi in [
            Vector3::new(0.1, -0.4, 0.2),
            Vector3::new(1e-9, 0.0, 0.0),
            Vector3::new(2e-6, -1e-6, 3e-7),
            Vector3::new(2.0, 1.0, -0.5),
            Vector3::new(0.0, 3.1, 0.0),
            Vector3::new(1.8, -1.8, 1.0),
        ] {
            let r = exp_so3(&phi);
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
            let err = (log_so3(&r) - phi).norm();
            assert!(err < 1e-9, "{phi}: {err}");
        }
    }

    #[test]
    fn left_jacobian_matches_finite_differences() {
        let phi = Vector3::new(0.7, -0.3, 1.1);
        let jl = left_jacobian_so3(&phi);
        let r = exp_so3(&phi);
        let _ = r;
        for i in 0..3 {
            let mut d = Vector3::zeros();
            d[i] = 1e-6;
            let dr = exp_so3(&(phi + d)) * exp_so3(&(phi - d)).transpose();
            let eps = log_so3(&dr) / 2e-6;
            assert!((eps - jl.column(i)).norm() < 1e-8, "{eps} vs {}", jl.column(i));
        }
    }

    #[test]
    fn rpy_matches_urdf_convention() {
        let r = rpy(0.3, -0.2, 1.1);
        let expect = rot_z(1.1)
            * nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), -0.2).into_inner()
            * nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3).into_inner();
        assert!((r - expect).norm() < 1e-12);
    }

    #[test]
    fn a_rotation_matrix_gives_back_its_quaternion() {
        // Rotations of every size about many axes, half turns (w = 0) and near-half turns
        // among them, where one of the four branches has to take over.
        let mut cases = vec![[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
        for k in 0..200 {
            let angle = std::f64::consts::PI * (k as f64 / 199.0);
            let axis =
                Vector3::new((k as f64 * 0.7).sin(), (k as f64 * 1.3).cos(), 0.4 - (k % 7) as f64 * 0.1).normalize();
            let (s, c) = (0.5 * angle).sin_cos();
            cases.push([c, s * axis.x, s * axis.y, s * axis.z]);
        }
        for q in cases {
            let back = matrix_to_quat(&quat_to_matrix(q));
            // q and −q are the same rotation.
            let err = |sign: f64| back.iter().zip(&q).map(|(a, b)| (a - sign * b).abs()).fold(0.0, f64::max);
            let err = err(1.0).min(err(-1.0));
            assert!(err < 1e-14, "{q:?} → {back:?}");
            assert!(back[0] >= 0.0);
        }
    }
}
