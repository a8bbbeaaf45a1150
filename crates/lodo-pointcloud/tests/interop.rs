//! lodo's readers on files made by other people's tools (pypcd4, plyfile, mcap-ros2-support; see
//! `fixtures/pointcloud/make_fixtures.py`): the same points as the KITTI `.bin` subsample they were made from.

mod common;

use common::{fixtures, reference_points};
use lodo_pointcloud::{PointCloudError, ScanSource};

const FRAMES: [&str; 2] = ["000000", "000001"];

/// Equal point lists, reporting the first difference (not the whole list). `abs_tol` 0 means bit-exact.
fn assert_close(got: &[[f32; 4]], want: &[[f32; 4]], abs_tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: point count");
    let close = |a: f32, b: f32| a == b || (f64::from(a) - f64::from(b)).abs() <= abs_tol;
    if let Some(i) = (0..got.len()).find(|&i| !(0..4).all(|k| close(got[i][k], want[i][k]))) {
        panic!("{what}: point {i} is {:?}, the .bin has {:?}", got[i], want[i]);
    }
}

fn assert_same(got: &[[f32; 4]], want: &[[f32; 4]], what: &str) {
    assert_close(got, want, 0.0, what);
}

fn assert_same_points(folder: &str, frames: &[&str]) {
    assert_points_within(folder, frames, 0.0);
}

fn assert_points_within(folder: &str, frames: &[&str], abs_tol: f64) {
    let source = ScanSource::open(&fixtures().join(folder), None).expect(folder);
    assert_eq!(source.len(), frames.len(), "{folder}");
    assert!(source.stamps_s().is_none(), "files carry no timestamps");
    for (i, frame) in frames.iter().enumerate() {
        let cloud = source.read(i).expect(folder);
        let want = reference_points(frame);
        assert!(want.len() > 7000, "the fixture subsample has every 16th of ~124k points");
        assert_eq!(cloud.dropped_non_finite, 0);
        assert_close(&cloud.points, &want, abs_tol, &format!("{folder} frame {frame}"));
    }
}

#[test]
fn pcd_ascii_binary_and_compressed_match_the_bin() {
    // pypcd4 writes ASCII floats with "%.10f": exact to f32 precision for |v| ≥ ~1e-2, to 5e-11 m below (a
    // coordinate of -0.00038330033 m is written -0.0003833003).
    assert_points_within("pcd-ascii", &FRAMES, 5e-11);
    assert_same_points("pcd-binary", &FRAMES);
    assert_same_points("pcd-binary-compressed", &FRAMES);
}

#[test]
fn ply_binary_and_ascii_match_the_bin() {
    assert_same_points("ply-binary", &FRAMES);
    assert_same_points("ply-ascii", &FRAMES[..1]);
}

#[test]
fn kitti_bin_folder_reads() {
    assert_same_points("bin", &FRAMES);
}

#[test]
fn ros2_bag_matches_the_bin_with_stamps_and_drops_the_nan_point() {
    let path = fixtures().join("bag/points.mcap");
    // /status (std_msgs/msg/String) is in the bag too: /points is its only point-cloud topic.
    let source = ScanSource::open(&path, None).expect("bag");
    assert_eq!(source.topic(), Some("/points"));
    assert_eq!(source.len(), 2);
    // header.stamp = 1317000000 s + times.txt of kitti-mini 04 (0 and 0.1041284 s).
    let stamps = source.stamps_s().expect("bags have stamps");
    assert!((stamps[0] - 1_317_000_000.0).abs() < 1e-6, "{stamps:?}");
    assert!((stamps[1] - 1_317_000_000.104_128_4).abs() < 1e-6, "{stamps:?}");
    for (i, frame) in FRAMES.iter().enumerate() {
        let cloud = source.read(i).expect("message");
        assert_eq!(cloud.stamp_s, Some(stamps[i]));
        assert_same(&cloud.points, &reference_points(frame), &format!("bag message {i}"));
        // The script appended one all-NaN point to message 1.
        assert_eq!(cloud.dropped_non_finite, i);
    }
    let named = ScanSource::open(&path, Some("/points")).expect("topic by name");
    assert_eq!(named.len(), 2);
    match ScanSource::open(&path, Some("/status")) {
        Err(PointCloudError::NoSuchTopic { available, .. }) => assert_eq!(available, "/points"),
        other => panic!("expected NoSuchTopic, got {other:?}"),
    }
}
