//! The reader on the real KITTI frames in `shared/data/kitti-mini` (skips, saying so, when absent).

use approx::assert_relative_eq;
use lodo_kitti::testdata::kitti_mini_or_skip;
use lodo_kitti::{Sequence, cam_poses_from_lidar, list_sequences, next_from_prev};

#[test]
fn opens_both_sequences_with_expected_counts() {
    let Some(root) = kitti_mini_or_skip("opens_both_sequences_with_expected_counts") else { return };
    assert_eq!(list_sequences(&root).unwrap(), vec!["00".to_string(), "04".to_string()]);
    for id in ["00", "04"] {
        let seq = Sequence::open(&root, id).unwrap();
        assert_eq!(seq.len(), 10);
        assert_eq!(seq.times_s().unwrap().len(), 10);
        assert_eq!(seq.cam_poses().unwrap().len(), 10);
        for (i, scan) in seq.scans().enumerate() {
            let scan = scan.unwrap();
            // The file size decides the point count: 16 bytes per point, none dropped in real KITTI scans.
            let bytes = std::fs::metadata(seq.scan_path(i).unwrap()).unwrap().len() as usize;
            assert_eq!(scan.len(), bytes / 16);
            assert_eq!(scan.dropped_non_finite, 0);
            assert!((100_000..140_000).contains(&scan.len()), "seq {id} scan {i}: {} points", scan.len());
            let max_range =
                scan.xyz().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).fold(0.0, f32::max);
            assert!(max_range < 130.0 && max_range > 30.0, "max range {max_range}");
        }
    }
}

#[test]
fn first_scan_of_00_has_known_size() {
    let Some(root) = kitti_mini_or_skip("first_scan_of_00_has_known_size") else { return };
    let seq = Sequence::open(&root, "00").unwrap();
    // 1 994 688 bytes / 16.
    assert_eq!(seq.scan(0).unwrap().len(), 124_668);
}

#[test]
fn calibration_matches_the_file() {
    let Some(root) = kitti_mini_or_skip("calibration_matches_the_file") else { return };
    let seq = Sequence::open(&root, "00").unwrap();
    let calib = seq.calibration();
    let m = calib.cam_from_lidar.to_homogeneous();
    // Tr of sequence 00: LiDAR x (forward) becomes camera z, LiDAR y (left) becomes camera -x.
    assert_relative_eq!(m[(0, 1)], -0.9999672484946, epsilon = 1e-6);
    assert_relative_eq!(m[(2, 0)], 0.9999738645903, epsilon = 1e-6);
    assert_relative_eq!(m[(0, 3)], -1.198459927713e-02, epsilon = 1e-9);
    assert_relative_eq!(m[(2, 3)], -2.921968648686e-01, epsilon = 1e-9);
    for p in &calib.projections {
        assert!(p.is_some());
    }
    assert_relative_eq!(calib.projections[0].unwrap()[(0, 0)], 718.856, epsilon = 1e-9);
}

#[test]
fn camera_to_lidar_conversion_moves_forward_along_lidar_x() {
    let Some(root) = kitti_mini_or_skip("camera_to_lidar_conversion_moves_forward_along_lidar_x") else {
        return;
    };
    for id in ["00", "04"] {
        let seq = Sequence::open(&root, id).unwrap();
        let lidar = seq.lidar_poses().unwrap();
        // Frame 0 is the origin in both frames.
        assert_relative_eq!(lidar[0].translation.vector.norm(), 0.0, epsilon = 1e-6);
        // The car drives forward: in the LiDAR frame that is +x, with little lateral or vertical motion.
        for motion in next_from_prev(&lidar) {
            let prev_from_next = motion.inverse();
            let t = prev_from_next.translation.vector;
            assert!(t.x > 0.5, "seq {id}: forward step {t:?}");
            assert!(t.y.abs() < 0.1 * t.x && t.z.abs() < 0.1 * t.x, "seq {id}: step {t:?}");
        }
        // Path length is the same in both frames (a rigid change of frame).
        let cam = seq.cam_poses().unwrap();
        let len = |p: &[nalgebra::Isometry3<f64>]| -> f64 {
            p.windows(2).map(|w| (w[1].translation.vector - w[0].translation.vector).norm()).sum()
        };
        // The LiDAR sits ~0.3 m behind the camera; on a nearly straight path the lengths agree to mm.
        assert_relative_eq!(len(&lidar), len(cam), epsilon = 1e-2);
        // And back: T_cam = Tr · T_lidar · Tr⁻¹ recovers the file's poses.
        let back = cam_poses_from_lidar(&lidar, &seq.calibration().cam_from_lidar);
        for (a, b) in back.iter().zip(cam) {
            assert_relative_eq!(a.to_homogeneous(), b.to_homogeneous(), epsilon = 1e-9);
        }
    }
}
