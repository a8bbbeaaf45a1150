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

/// The bags of the rosbags package (ROS 1 in three chunk compressions, ROS 2 SQLite as a file and as a bag folder,
/// ROS 2 MCAP split in two files): the points of the `.bin`, the stamps of the mcap-ros2-support bag, the NaN
/// point dropped, and `/status` (std_msgs/String) not taken for a point-cloud topic.
#[test]
fn ros1_ros2_sqlite_and_split_mcap_bags_match_the_bin() {
    let reference = ScanSource::open(&fixtures().join("bag/points.mcap"), None).expect("mcap");
    for (bag, describe) in [
        ("bag/points.bag", "ROS 1 bag, topic /points"),
        ("bag/points-bz2.bag", "ROS 1 bag, topic /points"),
        ("bag/points-lz4.bag", "ROS 1 bag, topic /points"),
        ("bag/ros2-sqlite", "ROS 2 bag folder, topic /points"),
        ("bag/ros2-sqlite/ros2-sqlite.db3", "ROS 2 SQLite bag, topic /points"),
        ("bag/ros2-mcap-split", "ROS 2 bag folder of 2 files, topic /points"),
    ] {
        let source = ScanSource::open(&fixtures().join(bag), None).unwrap_or_else(|e| panic!("{bag}: {e}"));
        assert_eq!(source.describe(), describe, "{bag}");
        assert_eq!(source.topic(), Some("/points"), "{bag}");
        assert!(source.warnings().is_empty(), "{bag}: {:?}", source.warnings());
        assert_eq!(source.stamps_s(), reference.stamps_s(), "{bag}: header.stamp of each message");
        // Read twice, the second time backwards: the stream restarts from the start.
        for i in [0, 1, 1, 0] {
            let cloud = source.read(i).unwrap_or_else(|e| panic!("{bag} message {i}: {e}"));
            assert_same(&cloud.points, &reference_points(FRAMES[i]), &format!("{bag} message {i}"));
            assert_eq!(cloud.dropped_non_finite, i, "{bag}: the NaN point of message 1");
        }
        let named = ScanSource::open(&fixtures().join(bag), Some("/points")).expect("topic by name");
        assert_eq!(named.len(), 2);
        match ScanSource::open(&fixtures().join(bag), Some("/status")) {
            Err(PointCloudError::NoSuchTopic { available, .. }) => assert_eq!(available, "/points", "{bag}"),
            other => panic!("{bag}: expected NoSuchTopic, got {other:?}"),
        }
    }
}

/// A bag cut short (a crash, a full disk): read up to its last complete message, with a warning naming the
/// file, where it stopped and how many clouds were read; cut before the first message, it is an error.
///
/// Both fixture scans are in one chunk of each bag file. An uncompressed, lz4 or zstd (MCAP) chunk gives up the
/// messages before the cut, as far as its blocks decompress; a bz2 chunk (one 900 kB block) gives nothing.
#[test]
fn bags_cut_short_read_up_to_their_last_complete_message() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (bag, whole_chunk) in
        [("points.bag", false), ("points-lz4.bag", false), ("points-bz2.bag", true), ("points.mcap", false)]
    {
        let bytes = std::fs::read(fixtures().join("bag").join(bag)).expect("fixture");
        let cut = dir.path().join(format!("cut-{bag}"));
        std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).expect("write");
        match ScanSource::open(&cut, None) {
            Err(e) if whole_chunk => {
                assert!(e.to_string().starts_with(&cut.display().to_string()), "{bag}: {e}")
            }
            Ok(source) => {
                assert_eq!(source.len(), 1, "{bag}: the first message is before the cut");
                let warnings = source.warnings();
                assert_eq!(warnings.len(), 1, "{bag}: {warnings:?}");
                assert!(warnings[0].contains("is cut short or corrupt at byte"), "{}", warnings[0]);
                assert!(warnings[0].contains("read 1 point clouds"), "{}", warnings[0]);
                let cloud = source.read(0).expect("the message before the cut");
                assert_same(&cloud.points, &reference_points(FRAMES[0]), bag);
                assert!(source.read(1).is_err(), "{bag}: no message after the cut");
            }
            Err(e) => panic!("{bag} cut at 60 %: {e}"),
        }
        std::fs::write(&cut, &bytes[..bytes.len() / 5]).expect("write");
        let err = ScanSource::open(&cut, None).expect_err("no complete message");
        assert!(err.to_string().starts_with(&cut.display().to_string()), "{bag}: {err}");
    }
}

/// A split ROS 2 bag whose last file was cut short: the files before it whole, then what the cut file holds.
#[test]
fn a_split_bag_with_its_last_file_cut_short() {
    let dir = tempfile::tempdir().expect("tempdir");
    let split = fixtures().join("bag/ros2-mcap-split");
    for name in ["metadata.yaml", "ros2-mcap-split_0.mcap", "ros2-mcap-split_1.mcap"] {
        std::fs::copy(split.join(name), dir.path().join(name)).expect("copy");
    }
    let last = dir.path().join("ros2-mcap-split_1.mcap");
    let bytes = std::fs::read(&last).expect("read");
    std::fs::write(&last, &bytes[..bytes.len() * 6 / 10]).expect("write");
    let source = ScanSource::open(dir.path(), None).expect("the first file is whole");
    assert_eq!(source.len(), 1);
    let warnings = source.warnings();
    assert!(warnings.len() == 1 && warnings[0].starts_with(&last.display().to_string()), "{warnings:?}");
    assert_same(&source.read(0).expect("message 0").points, &reference_points(FRAMES[0]), "split bag");
    // Without its metadata.yaml (a recording that never closed), the folder's files are read in name order.
    std::fs::remove_file(dir.path().join("metadata.yaml")).expect("remove");
    let source = ScanSource::open(dir.path(), None).expect("bag files without metadata");
    assert_eq!(source.len(), 1);
    let warnings = source.warnings();
    assert!(warnings[0].contains("no metadata.yaml"), "{warnings:?}");
}
