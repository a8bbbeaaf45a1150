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

/// Registration against a voxel map does not depend on where the map's frame is: the same pair registered
/// with the map's origin at the first scan and a kilometre away (rotated) gives the same motion.
#[test]
fn voxel_map_registration_does_not_depend_on_the_map_frame() {
    let Some(dir) =
        lodo_kitti::testdata::kitti_mini_or_skip("voxel_map_registration_does_not_depend_on_the_map_frame")
    else {
        return;
    };
    let seq = lodo_kitti::Sequence::open(&dir, "04").unwrap();
    let gt = lodo_kitti::next_from_prev(&seq.lidar_poses().unwrap());
    let cfg = PrepareConfig::default();
    let a: Vec<[f32; 3]> = seq.scan(0).unwrap().xyz().collect();
    let b = PreparedScan::new(seq.scan(1).unwrap().xyz(), &cfg).unwrap();
    let icp = IcpConfig { max_correspondence_m: 1.0, kernel_m: 0.2, ..IcpConfig::default() };
    let far =
        Isometry3::new(nalgebra::Vector3::new(800.0, -600.0, 30.0), nalgebra::Vector3::new(0.01, -0.02, 0.7));
    for map_from_a in [Isometry3::identity(), far] {
        let mut map = lodo_register::VoxelMap::new(lodo_register::VoxelMapConfig::default()).unwrap();
        map.insert(&a, &map_from_a);
        let reg = lodo_register::register_to_map(&map, &b, &(gt[0] * map_from_a.inverse()), &icp).unwrap();
        let b_from_a = reg.next_from_prev * map_from_a;
        let (t, r) = relative_error(&b_from_a, &gt[0]);
        eprintln!(
            "map_from_a {:?}: t {t} m, r {}°, {} inliers",
            map_from_a.translation.vector,
            r.to_degrees(),
            reg.inliers
        );
        assert!(t < 0.05 && r < 0.15f64.to_radians(), "t {t} m, r {}°", r.to_degrees());
    }
}
