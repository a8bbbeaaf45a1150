//! Bad input of every reader: a typed error naming the file (and message), never a panic.

mod common;

use std::path::Path;

use common::{XYZI, fixtures, mcap_bytes, point_cloud2_cdr, xyzi};
use lodo_pointcloud::{Bag, PointCloudError, ScanSource, parse_pcd, parse_ply};

const CLOUD: &str = "sensor_msgs/msg/PointCloud2";

fn fixture(rel: &str) -> Vec<u8> {
    std::fs::read(fixtures().join(rel)).expect(rel)
}

#[test]
fn truncated_pcd_is_an_error_naming_the_file() {
    let p = Path::new("cut.pcd");
    for rel in ["pcd-binary/000000.pcd", "pcd-binary-compressed/000000.pcd", "pcd-ascii/000000.pcd"] {
        let bytes = fixture(rel);
        let err = parse_pcd(&bytes[..bytes.len() * 2 / 3], p).expect_err(rel);
        assert!(matches!(err, PointCloudError::Pcd { .. }), "{rel}: {err}");
        assert!(err.to_string().starts_with("cut.pcd: PCD:"), "{err}");
    }
    let err = parse_pcd(b"VERSION 0.7\nFIELDS x y\n", p).expect_err("header only");
    assert!(matches!(err, PointCloudError::Pcd { .. }), "{err}");
}

#[test]
fn pcd_without_z_and_empty_pcd() {
    let p = Path::new("f.pcd");
    let header = |fields: &str, n: usize| {
        let k = fields.split(' ').count();
        let rep = |s: &str| vec![s; k].join(" ");
        format!(
            "VERSION 0.7\nFIELDS {fields}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n",
            rep("4"),
            rep("F"),
            rep("1")
        )
    };
    let no_z = header("x y intensity", 1) + "1 2 3\n";
    match parse_pcd(no_z.as_bytes(), p) {
        Err(PointCloudError::MissingField { field: "z", fields, .. }) => {
            assert_eq!(fields, "x, y, intensity")
        }
        other => panic!("expected MissingField z, got {other:?}"),
    }
    let empty = header("x y z", 0);
    assert!(matches!(parse_pcd(empty.as_bytes(), p), Err(PointCloudError::EmptyCloud { .. })));
    // NaNs are dropped and counted; no intensity field gives 0.
    let nan = header("x y z", 3) + "1 2 3\nnan 0 0\n4 5 6\n";
    let cloud = parse_pcd(nan.as_bytes(), p).expect("two finite points");
    assert_eq!(cloud.points, vec![[1.0, 2.0, 3.0, 0.0], [4.0, 5.0, 6.0, 0.0]]);
    assert_eq!(cloud.dropped_non_finite, 1);
    let all_nan = header("x y z", 1) + "nan nan nan\n";
    assert!(matches!(
        parse_pcd(all_nan.as_bytes(), p),
        Err(PointCloudError::EmptyCloud { dropped_non_finite: 1, .. })
    ));
}

#[test]
fn truncated_or_corrupt_ply() {
    let p = Path::new("f.ply");
    let bytes = fixture("ply-binary/000000.ply");
    let err = parse_ply(&bytes[..bytes.len() / 2], p).expect_err("truncated");
    assert!(matches!(err, PointCloudError::Ply { .. }), "{err}");
    assert!(err.to_string().starts_with("f.ply: PLY:"), "{err}");
    let no_vertex =
        b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n";
    assert!(matches!(parse_ply(no_vertex, p), Err(PointCloudError::Ply { .. })));
    let no_x =
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nproperty float z\nend_header\n1 2\n";
    assert!(matches!(parse_ply(no_x, p), Err(PointCloudError::MissingField { field: "x", .. })));
}

#[test]
fn truncated_mcap_is_an_error_naming_the_file() {
    let bytes = fixture("bag/points.mcap");
    let err = Bag::from_bytes(&bytes[..bytes.len() / 2], Path::new("cut.mcap"), None).expect_err("truncated");
    assert!(matches!(err, PointCloudError::Mcap { .. }), "{err}");
    assert!(err.to_string().starts_with("cut.mcap: MCAP:"), "{err}");
}

#[test]
fn bag_without_point_clouds() {
    let bag = mcap_bytes(&[("/status", "std_msgs/msg/String", 1, vec![0, 1, 0, 0, 1, 0, 0, 0, 0])]);
    match Bag::from_bytes(&bag, Path::new("b.mcap"), None) {
        Err(PointCloudError::NoPointClouds { topics, .. }) => assert_eq!(topics, "/status"),
        other => panic!("expected NoPointClouds, got {other:?}"),
    }
}

#[test]
fn two_point_cloud_topics_need_a_choice() {
    let msg = point_cloud2_cdr((1, 0), &XYZI, 16, &[xyzi([1.0, 2.0, 3.0, 0.5])]);
    let bag = mcap_bytes(&[("/a", CLOUD, 1, msg.clone()), ("/b", CLOUD, 2, msg)]);
    match Bag::from_bytes(&bag, Path::new("b.mcap"), None) {
        Err(PointCloudError::AmbiguousTopic { topics, .. }) => assert_eq!(topics, "/a, /b"),
        other => panic!("expected AmbiguousTopic, got {other:?}"),
    }
    let b = Bag::from_bytes(&bag, Path::new("b.mcap"), Some("/b")).expect("chosen");
    assert_eq!(b.read(0).expect("decodes").points, vec![[1.0, 2.0, 3.0, 0.5]]);
}

#[test]
fn unsorted_and_duplicate_stamps() {
    let at = |sec: i32| point_cloud2_cdr((sec, 0), &XYZI, 16, &[xyzi([1.0, 2.0, 3.0, 0.0])]);
    for (second, what) in [(5, "duplicate"), (4, "unsorted")] {
        let bag = mcap_bytes(&[("/p", CLOUD, 1, at(5)), ("/p", CLOUD, 2, at(second))]);
        match Bag::from_bytes(&bag, Path::new("b.mcap"), None) {
            Err(e @ PointCloudError::Timestamps { index: 1, .. }) => {
                assert!(e.to_string().contains("/p message 1"), "{e}")
            }
            other => panic!("{what}: expected Timestamps, got {other:?}"),
        }
    }
    // A zero header stamp falls back to the MCAP log time.
    let bag = mcap_bytes(&[("/p", CLOUD, 2_500_000_000, at(0))]);
    let b = Bag::from_bytes(&bag, Path::new("b.mcap"), None).expect("bag");
    assert_eq!(b.stamps_s(), &[2.5]);
}

#[test]
fn point_cloud2_without_z_empty_or_truncated() {
    let no_z = point_cloud2_cdr((1, 0), &XYZI[..2], 8, &[vec![0; 8]]);
    let empty = point_cloud2_cdr((2, 0), &XYZI, 16, &[]);
    let nan = point_cloud2_cdr((3, 0), &XYZI, 16, &[xyzi([f32::NAN, 0.0, 0.0, 0.0])]);
    let mut cut = point_cloud2_cdr((4, 0), &XYZI, 16, &[xyzi([1.0, 2.0, 3.0, 0.0])]);
    cut.truncate(cut.len() - 9);
    let bag = mcap_bytes(&[
        ("/p", CLOUD, 1, no_z),
        ("/p", CLOUD, 2, empty),
        ("/p", CLOUD, 3, nan),
        ("/p", CLOUD, 4, cut),
    ]);
    let b = Bag::from_bytes(&bag, Path::new("b.mcap"), None).expect("bag opens; clouds decode on read");
    match b.read(0) {
        Err(e @ PointCloudError::MissingField { field: "z", .. }) => {
            assert_eq!(e.to_string(), "b.mcap /p message 0: no usable `z` field (fields: x, y)")
        }
        other => panic!("expected MissingField, got {other:?}"),
    }
    assert!(matches!(b.read(1), Err(PointCloudError::EmptyCloud { dropped_non_finite: 0, .. })));
    assert!(matches!(b.read(2), Err(PointCloudError::EmptyCloud { dropped_non_finite: 1, .. })));
    match b.read(3) {
        Err(e @ PointCloudError::BadMessage { index: 3, .. }) => {
            assert!(e.to_string().contains("truncated"), "{e}")
        }
        other => panic!("expected BadMessage, got {other:?}"),
    }
    assert!(matches!(b.read(4), Err(PointCloudError::OutOfRange { index: 4, len: 4, .. })));
}

#[test]
fn folders_empty_mixed_and_not_a_source() {
    let dir = tempfile::tempdir().expect("tempdir");
    assert!(matches!(ScanSource::open(dir.path(), None), Err(PointCloudError::NoScans { .. })));
    std::fs::write(dir.path().join("a.pcd"), b"").expect("write");
    std::fs::write(dir.path().join("b.ply"), b"").expect("write");
    assert!(matches!(ScanSource::open(dir.path(), None), Err(PointCloudError::MixedFormats { .. })));
    let txt = dir.path().join("x.txt");
    std::fs::write(&txt, b"").expect("write");
    assert!(matches!(ScanSource::open(&txt, None), Err(PointCloudError::NotASource { .. })));
    // A truncated .bin in a folder: lodo-kitti's error, naming the file.
    let bins = tempfile::tempdir().expect("tempdir");
    std::fs::write(bins.path().join("000000.bin"), [0u8; 20]).expect("write");
    let source = ScanSource::open(bins.path(), None).expect("folder");
    let err = source.read(0).expect_err("20 bytes");
    assert!(err.to_string().contains("000000.bin"), "{err}");
}

#[test]
fn point_cloud2_per_point_time_fields_by_driver() {
    // Ouster's `t` (uint32 ns) and Velodyne's `time` (float32 s): the same times in seconds after the first point.
    let ouster: [common::Field; 4] = [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("t", 12, 6)];
    let velodyne: [common::Field; 4] = [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("time", 12, 7)];
    let point =
        |x: f32, tail: [u8; 4]| [x.to_le_bytes(), 1f32.to_le_bytes(), 0f32.to_le_bytes(), tail].concat();
    let clouds = [
        point_cloud2_cdr(
            (1, 0),
            &ouster,
            16,
            &[point(1.0, 7_000_000u32.to_le_bytes()), point(2.0, 57_000_000u32.to_le_bytes())],
        ),
        point_cloud2_cdr(
            (2, 0),
            &velodyne,
            16,
            &[point(1.0, (-0.05f32).to_le_bytes()), point(2.0, 0f32.to_le_bytes())],
        ),
    ];
    for (k, msg) in clouds.into_iter().enumerate() {
        let bag = mcap_bytes(&[("/p", CLOUD, 1, msg)]);
        let cloud = Bag::from_bytes(&bag, Path::new("t.mcap"), None).expect("bag").read(0).expect("cloud");
        let times = cloud.point_times_s.expect("a time field");
        assert!((times[0] - 0.0).abs() < 1e-7 && (times[1] - 0.05).abs() < 1e-7, "cloud {k}: {times:?}");
    }
    // Without a time field: none.
    let msg = point_cloud2_cdr((1, 0), &XYZI, 16, &[xyzi([1.0, 2.0, 3.0, 4.0])]);
    let bag = mcap_bytes(&[("/p", CLOUD, 1, msg)]);
    assert!(
        Bag::from_bytes(&bag, Path::new("t.mcap"), None).unwrap().read(0).unwrap().point_times_s.is_none()
    );
}
