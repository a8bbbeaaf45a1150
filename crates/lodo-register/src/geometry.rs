//! Small SE(3) helpers shared by the solvers.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3, Vector6};

/// The skew-symmetric matrix `[v]×` with `[v]× w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The increment `exp(δ)` for `δ = [ω; t]` (rotation vector first, radians; translation in metres), applied on
/// the left: `T ← exp(δ) · T`. The translation is used as is (a first-order increment; the solvers iterate).
pub fn exp_increment(delta: &Vector6<f64>) -> Isometry3<f64> {
    let omega = Vector3::new(delta[0], delta[1], delta[2]);
    let t = Vector3::new(delta[3], delta[4], delta[5]);
    Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(omega))
}

/// Rotation angle of a pose, radians in [0, π].
pub fn rotation_angle_rad(pose: &Isometry3<f64>) -> f64 {
    pose.rotation.angle()
}

/// Frame-to-frame error of an estimate against ground truth, as the KITTI-mini README defines it:
/// `E = estimate⁻¹ · truth`, returns (‖t_E‖ in metres, angle of R_E in radians).
pub fn relative_error(estimate: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    let e = estimate.inverse() * truth;
    (e.translation.vector.norm(), e.rotation.angle())
}

/// True when every entry of the pose is finite.
pub fn is_finite(pose: &Isometry3<f64>) -> bool {
    pose.translation.vector.iter().all(|v| v.is_finite())
        && pose.rotation.coords.iter().all(|v| v.is_finite())
}

/// A rotation matrix (any orthonormal-with-det-+1 3×3) as an isometry with translation `t`.
pub fn isometry_from_rt(r: &Matrix3<f64>, t: &Vector3<f64>) -> Isometry3<f64> {
    let rot = nalgebra::Rotation3::from_matrix_unchecked(*r);
    Isometry3::from_parts(Translation3::from(*t), UnitQuaternion::from_rotation_matrix(&rot))
}
