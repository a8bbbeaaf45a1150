//! The kitti-mini examples' code (`examples/common`), run as tests so CI runs them: the hybrid and LodoNet on
//! the real frames of sequence 04 (skipped when kitti-mini is absent).
#![allow(clippy::unwrap_used)]

#[allow(dead_code)]
#[path = "../examples/common/mod.rs"]
mod common;

fn run(method: lodo::Method) -> Option<common::Summary> {
    let root = lodo_kitti::testdata::kitti_mini_or_skip(&format!("{method}_kitti_mini"))?;
    Some(common::run(method, &root, "04").unwrap())
}

#[test]
fn hybrid_kitti_mini() {
    let Some(s) = run(lodo::Method::Hybrid) else { return };
    assert_eq!(s.world_from_lidar.len(), 10);
    assert_eq!(s.fell_back, 0);
    // 1.31 cm / 0.040° measured with `lodo odometry --method hybrid` (the same code path).
    assert!(s.mean_error_m < 0.03 && s.mean_error_rad.to_degrees() < 0.1, "{s:?}");
    // sequence 04 drives straight ahead along x, about 1.3 m per scan
    let end = s.world_from_lidar[9].translation.vector;
    assert!((10.0..14.0).contains(&end.x) && end.y.abs() < 1.0, "{end:?}");
}

#[test]
fn lodonet_kitti_mini() {
    let Some(s) = run(lodo::Method::Lodonet) else { return };
    assert_eq!(s.world_from_lidar.len(), 10);
    assert_eq!(s.fell_back, 0);
    // the shipped model is trained on simulated data only: a looser bound than the hybrid's
    assert!(s.mean_error_m < 0.25, "{s:?}");
    assert!(s.world_from_lidar[9].translation.x > 8.0, "{:?}", s.world_from_lidar[9]);
}
