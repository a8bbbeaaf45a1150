//! ICP on real KITTI pairs (kitti-mini), against the official poses in the LiDAR frame. Skips without kitti-mini.
#![allow(clippy::unwrap_used)]

use lodo_register::geometry::relative_error;
use lodo_register::{
    IcpConfig, IcpMethod, IcpOdometry, IcpOdometryConfig, PrepareConfig, PreparedScan, register,
};
use nalgebra::Isometry3;

#[test]
fn point_to_plane_on_a_real_pair_matches_ground_truth() {
    let Some(dir) =
        lodo_kitti::testdata::kitti_mini_or_skip("point_to_plane_on_a_real_pair_matches_ground_truth")
    else {
        return;
    };
    let seq = lodo_kitti::Sequence::open(&dir, "04").unwrap();
    let gt = lodo_kitti::next_from_prev(&seq.lidar_poses().unwrap());
    let cfg = PrepareConfig::default();
    let a = PreparedScan::new(seq.scan(0).unwrap().xyz(), &cfg).unwrap();
    let b = PreparedScan::new(seq.scan(1).unwrap().xyz(), &cfg).unwrap();
    // Start 0.4 m and 0.5° away from the truth.
    let guess =
        Isometry3::new(nalgebra::Vector3::new(0.3, -0.2, 0.1), nalgebra::Vector3::new(0.0, 0.0, 0.0087))
            * gt[0];
    for method in [IcpMethod::PointToPlane, IcpMethod::Gicp] {
        let icp = IcpConfig { method, max_correspondence_m: 1.0, kernel_m: 0.2, ..IcpConfig::default() };
        let reg = register(&a, &b, &guess, &icp).unwrap();
        let (t, r) = relative_error(&reg.next_from_prev, &gt[0]);
        assert!(t < 0.05 && r < 0.15f64.to_radians(), "{method:?}: t {t} m, r {}°", r.to_degrees());
    }
}

#[test]
fn streaming_odometry_on_sequence_04_is_accurate() {
    let Some(dir) = lodo_kitti::testdata::kitti_mini_or_skip("streaming_odometry_on_sequence_04_is_accurate")
    else {
        return;
    };
    let seq = lodo_kitti::Sequence::open(&dir, "04").unwrap();
    let gt = lodo_kitti::next_from_prev(&seq.lidar_poses().unwrap());
    let mut odo = IcpOdometry::new(IcpOdometryConfig::default()).unwrap();
    let mut sum_t = 0.0;
    for i in 0..5 {
        if let Some(step) = odo.push(seq.scan(i).unwrap().xyz()).unwrap() {
            assert!(step.estimate.is_ok());
            sum_t += relative_error(&step.next_from_prev, &gt[i - 1]).0;
        }
    }
    // Measured 1.2 cm mean on this highway sequence; 5 cm leaves room for settings changes, not for a bug.
    assert!(sum_t / 4.0 < 0.05, "mean {} m", sum_t / 4.0);
}
