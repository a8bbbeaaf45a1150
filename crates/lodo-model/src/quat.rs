//! The rotation target: the vector part of the unit quaternion with the sign fixed so that w ≥ 0.
//!
//! The paper writes the quaternion `[a, b, c, d]` (a the scalar part) and predicts "the first three components",
//! recovering the last from the unit norm. We predict the *vector part* `(x, y, z)` and recover
//! `w = sqrt(1 − |v|²) ≥ 0`. Why: a rotation between two scans is small (< 5°), so `w ≈ 1` carries no
//! information and `sqrt(1 − a² − b² − c²)` for the last vector component would be ill-conditioned near 0 (its sign
//! is lost). With `w ≥ 0` the map rotation → `v` is one-to-one for angles below 180° and, near identity,
//! `v ≈ axis · angle / 2` is linear in the rotation.

use nalgebra::{Quaternion, Rotation3, UnitQuaternion, Vector3};

/// The vector part `(x, y, z)` of the unit quaternion of `rotation`, with the sign chosen so that `w ≥ 0`.
pub fn vector_from_rotation(rotation: &UnitQuaternion<f64>) -> [f64; 3] {
    let q = rotation.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.i, s * q.j, s * q.k]
}

/// The rotation whose quaternion has vector part `v` and `w = sqrt(1 − |v|²) ≥ 0`. A `v` longer than 1 (a
/// network can output one) is scaled to unit length (a 180° rotation).
pub fn rotation_from_vector(v: [f64; 3]) -> UnitQuaternion<f64> {
    let mut v = Vector3::from(v);
    if !v.iter().all(|x| x.is_finite()) {
        return UnitQuaternion::identity();
    }
    let n2 = v.norm_squared();
    if n2 > 1.0 {
        v /= n2.sqrt();
    }
    let w = (1.0 - v.norm_squared()).max(0.0).sqrt();
    UnitQuaternion::from_quaternion(Quaternion::new(w, v.x, v.y, v.z))
}

/// Rotation about the LiDAR z axis (up) by `yaw_rad`.
pub fn yaw(yaw_rad: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_rad)
}
