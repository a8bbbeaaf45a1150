use std::path::Path;

use nalgebra::{Isometry3, Matrix3};

use crate::calib::{isometry_from_3x4, parse_3x4};
use crate::fsutil::write_atomic;
use crate::{KittiError, Result};

/// Tolerance on |RᵀR − I| (Frobenius). KITTI's pose files print 7 significant digits, so their rotations are
/// orthonormal to about 1e-6; anything beyond 1e-3 is a broken file, not rounding.
const ORTHONORMAL_TOLERANCE: f64 = 1e-3;

/// Check that `r` is a proper rotation within the tolerance; on failure return (deviation, determinant).
pub fn check_rotation(r: &Matrix3<f64>) -> std::result::Result<(), (f64, f64)> {
    let deviation = (r.transpose() * r - Matrix3::identity()).norm();
    let det = r.determinant();
    if deviation.is_finite() && deviation <= ORTHONORMAL_TOLERANCE && det > 0.0 {
        Ok(())
    } else {
        Err((deviation, det))
    }
}

/// Read a KITTI pose file: one 3x4 row-major `[R | t]` per line, `cam0_from_cam_i` in the camera frame.
pub fn read_poses(path: &Path) -> Result<Vec<Isometry3<f64>>> {
    let text = std::fs::read_to_string(path).map_err(|e| KittiError::io(path, e))?;
    let mut poses = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let m = parse_3x4(path, i + 1, line)?;
        poses.push(isometry_from_3x4(path, i + 1, &m)?);
    }
    Ok(poses)
}

/// One pose as a KITTI line (12 numbers, row-major, no newline).
pub fn format_pose_line(pose: &Isometry3<f64>) -> String {
    let m = pose.to_homogeneous();
    let mut parts = Vec::with_capacity(12);
    for r in 0..3 {
        for c in 0..4 {
            parts.push(format!("{:.9e}", m[(r, c)]));
        }
    }
    parts.join(" ")
}

/// Write poses in the KITTI format, atomically.
pub fn write_poses(path: &Path, poses: &[Isometry3<f64>]) -> Result<()> {
    let mut text = String::with_capacity(poses.len() * 200);
    for p in poses {
        text.push_str(&format_pose_line(p));
        text.push('\n');
    }
    write_atomic(path, text.as_bytes())
}

/// Camera-frame poses (`cam0_from_cam_i`, as in KITTI's files) to LiDAR-frame poses (`lidar0_from_lidar_i`):
/// `T_lidar = Tr⁻¹ · T_cam · Tr` with `Tr = cam_from_lidar`.
pub fn lidar_poses_from_cam(
    cam_poses: &[Isometry3<f64>],
    cam_from_lidar: &Isometry3<f64>,
) -> Vec<Isometry3<f64>> {
    let lidar_from_cam = cam_from_lidar.inverse();
    cam_poses.iter().map(|p| lidar_from_cam * p * cam_from_lidar).collect()
}

/// LiDAR-frame poses back to KITTI camera-frame poses: `T_cam = Tr · T_lidar · Tr⁻¹`.
pub fn cam_poses_from_lidar(
    lidar_poses: &[Isometry3<f64>],
    cam_from_lidar: &Isometry3<f64>,
) -> Vec<Isometry3<f64>> {
    let lidar_from_cam = cam_from_lidar.inverse();
    lidar_poses.iter().map(|p| cam_from_lidar * p * lidar_from_cam).collect()
}

/// Frame-to-frame motions from absolute poses: element i is `next_from_prev = (world_from_{i+1})⁻¹ · world_from_i`,
/// the transform that maps points of scan i into the frame of scan i+1.
pub fn next_from_prev(world_from_frame: &[Isometry3<f64>]) -> Vec<Isometry3<f64>> {
    world_from_frame.windows(2).map(|w| w[1].inverse() * w[0]).collect()
}

/// The inverse of [`next_from_prev`]: absolute poses `world_from_frame` (frame 0 = the world) from frame-to-frame
/// motions, one more pose than motions.
pub fn poses_from_motions(next_from_prev: &[Isometry3<f64>]) -> Vec<Isometry3<f64>> {
    let mut poses = Vec::with_capacity(next_from_prev.len() + 1);
    poses.push(Isometry3::identity());
    for m in next_from_prev {
        let last = poses[poses.len() - 1];
        poses.push(last * m.inverse());
    }
    poses
}

#[cfg(test)]
mod motion_tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn poses_from_motions_inverts_next_from_prev() {
        let poses: Vec<Isometry3<f64>> = (0..6)
            .map(|i| {
                let k = f64::from(i);
                Isometry3::from_parts(
                    Translation3::new(0.8 * k, 0.05 * k * k, -0.01 * k),
                    UnitQuaternion::from_euler_angles(0.001 * k, -0.002 * k, 0.03 * k),
                )
            })
            .collect();
        let back = poses_from_motions(&next_from_prev(&poses));
        assert_eq!(back.len(), poses.len());
        for (a, b) in poses.iter().zip(&back) {
            assert!((a.to_homogeneous() - b.to_homogeneous()).abs().max() < 1e-12);
        }
        assert_eq!(poses_from_motions(&[]), vec![Isometry3::identity()]);
    }
}
