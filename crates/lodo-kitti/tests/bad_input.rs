//! Every kind of bad input gets a typed error naming the file, never a panic.
#![allow(clippy::unwrap_used)] // the helpers outside #[test] functions unwrap too

use std::path::Path;

use lodo_kitti::{KittiError, Sequence, read_calibration, read_labels, read_poses, read_scan, write_poses};
use nalgebra::{Isometry3, Vector3};

const TR: &str = "Tr: 4.276802385584e-04 -9.999672484946e-01 -8.084491683471e-03 -1.198459927713e-02 \
-7.210626507497e-03 8.081198471645e-03 -9.999413164504e-01 -5.403984729748e-02 9.999738645903e-01 \
4.859485810390e-04 -7.206933692422e-03 -2.921968648686e-01\n";
const IDENTITY: &str = "1 0 0 0 0 1 0 0 0 0 1 0\n";

fn scan_bytes(points: &[[f32; 4]]) -> Vec<u8> {
    points.iter().flatten().flat_map(|v| v.to_le_bytes()).collect()
}

/// A tiny valid dataset with `n` frames of 2 points each.
fn make_dataset(root: &Path, n: usize) {
    let seq = root.join("sequences/00");
    std::fs::create_dir_all(seq.join("velodyne")).unwrap();
    std::fs::create_dir_all(root.join("poses")).unwrap();
    for i in 0..n {
        std::fs::write(
            seq.join(format!("velodyne/{i:06}.bin")),
            scan_bytes(&[[1.0, 2.0, 3.0, 0.5], [4.0, 5.0, 6.0, 0.1]]),
        )
        .unwrap();
    }
    std::fs::write(seq.join("calib.txt"), TR).unwrap();
    std::fs::write(
        seq.join("times.txt"),
        (0..n).map(|i| format!("{:.6e}\n", i as f64 * 0.1)).collect::<String>(),
    )
    .unwrap();
    std::fs::write(root.join("poses/00.txt"), IDENTITY.repeat(n)).unwrap();
}

fn error_text(err: &KittiError) -> String {
    err.to_string()
}

#[test]
fn valid_dataset_opens() {
    let dir = tempfile::tempdir().unwrap();
    make_dataset(dir.path(), 3);
    let seq = Sequence::open(dir.path(), "00").unwrap();
    assert_eq!(seq.len(), 3);
    assert_eq!(seq.scan(2).unwrap().points[1], [4.0, 5.0, 6.0, 0.1]);
    assert!(matches!(seq.scan(3), Err(KittiError::FrameOutOfRange { index: 3, len: 3, .. })));
}

#[test]
fn truncated_scan_is_refused_with_its_size() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("000000.bin");
    let mut bytes = scan_bytes(&[[1.0, 2.0, 3.0, 0.5]]);
    bytes.truncate(13);
    std::fs::write(&p, bytes).unwrap();
    let err = read_scan(&p).unwrap_err();
    assert!(matches!(err, KittiError::ScanSize { len_bytes: 13, .. }));
    assert!(error_text(&err).contains("000000.bin"));
}

#[test]
fn non_finite_points_are_dropped_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("000000.bin");
    std::fs::write(
        &p,
        scan_bytes(&[[1.0, 2.0, 3.0, 0.5], [f32::NAN, 0.0, 0.0, 0.0], [0.0, f32::INFINITY, 1.0, 0.0]]),
    )
    .unwrap();
    let scan = read_scan(&p).unwrap();
    assert_eq!(scan.len(), 1);
    assert_eq!(scan.dropped_non_finite, 2);
}

#[test]
fn missing_tr_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("calib.txt");
    std::fs::write(&p, "P0: 1 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
    let err = read_calibration(&p).unwrap_err();
    assert!(matches!(err, KittiError::MissingTr { .. }));
    assert!(error_text(&err).contains("calib.txt"));
}

#[test]
fn pose_line_with_eleven_numbers_names_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("00.txt");
    std::fs::write(&p, format!("{IDENTITY}1 0 0 0 0 1 0 0 0 0 1\n")).unwrap();
    let err = read_poses(&p).unwrap_err();
    assert!(matches!(err, KittiError::Parse { line: 2, .. }), "{err}");
    assert!(error_text(&err).contains("00.txt:2"), "{err}");
}

#[test]
fn garbage_and_nan_in_pose_file_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("00.txt");
    std::fs::write(&p, "1 0 0 0 0 1 0 x 0 0 1 0\n").unwrap();
    assert!(matches!(read_poses(&p), Err(KittiError::Parse { line: 1, .. })));
    std::fs::write(&p, "1 0 0 0 0 1 0 NaN 0 0 1 0\n").unwrap();
    assert!(matches!(read_poses(&p), Err(KittiError::Parse { line: 1, .. })));
}

#[test]
fn non_orthonormal_rotation_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("00.txt");
    std::fs::write(&p, format!("{IDENTITY}1.1 0 0 0 0 1 0 0 0 0 1 0\n")).unwrap();
    let err = read_poses(&p).unwrap_err();
    assert!(matches!(err, KittiError::NotOrthonormal { line: 2, .. }), "{err}");
    // A reflection is orthonormal but not a rotation.
    std::fs::write(&p, "-1 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
    assert!(matches!(read_poses(&p), Err(KittiError::NotOrthonormal { line: 1, .. })));
}

#[test]
fn frame_numbering_gap_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    make_dataset(dir.path(), 3);
    let velodyne = dir.path().join("sequences/00/velodyne");
    std::fs::rename(velodyne.join("000001.bin"), velodyne.join("000005.bin")).unwrap();
    let err = Sequence::open(dir.path(), "00").unwrap_err();
    assert!(matches!(err, KittiError::FrameGap { expected: 1, .. }), "{err}");
    assert!(error_text(&err).contains("expected 000001.bin, found 000002.bin"), "{err}");
}

#[test]
fn badly_named_scan_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    make_dataset(dir.path(), 2);
    std::fs::write(dir.path().join("sequences/00/velodyne/scan.bin"), []).unwrap();
    assert!(matches!(Sequence::open(dir.path(), "00"), Err(KittiError::FrameGap { .. })));
}

#[test]
fn pose_count_mismatch_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    make_dataset(dir.path(), 3);
    std::fs::write(dir.path().join("poses/00.txt"), IDENTITY.repeat(2)).unwrap();
    let err = Sequence::open(dir.path(), "00").unwrap_err();
    assert!(matches!(err, KittiError::CountMismatch { what: "poses", found: 2, expected: 3, .. }), "{err}");
}

#[test]
fn times_count_mismatch_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    make_dataset(dir.path(), 3);
    std::fs::write(dir.path().join("sequences/00/times.txt"), "0.0\n0.1\n0.2\n0.3\n").unwrap();
    let err = Sequence::open(dir.path(), "00").unwrap_err();
    assert!(
        matches!(err, KittiError::CountMismatch { what: "timestamps", found: 4, expected: 3, .. }),
        "{err}"
    );
}

#[test]
fn missing_poses_are_allowed_missing_calibration_is_not() {
    let dir = tempfile::tempdir().unwrap();
    make_dataset(dir.path(), 2);
    std::fs::remove_file(dir.path().join("poses/00.txt")).unwrap();
    let seq = Sequence::open(dir.path(), "00").unwrap();
    assert!(seq.cam_poses().is_none() && seq.lidar_poses().is_none());
    std::fs::remove_file(dir.path().join("sequences/00/calib.txt")).unwrap();
    let err = Sequence::open(dir.path(), "00").unwrap_err();
    assert!(matches!(err, KittiError::Io { .. }) && error_text(&err).contains("calib.txt"), "{err}");
}

#[test]
fn empty_and_absent_sequences_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("sequences/00/velodyne")).unwrap();
    assert!(matches!(Sequence::open(dir.path(), "00"), Err(KittiError::EmptySequence { .. })));
    assert!(matches!(Sequence::open(dir.path(), "01"), Err(KittiError::Io { .. })));
}

#[test]
fn labels_must_match_the_scan() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("000000.label");
    std::fs::write(&p, [0u8; 10]).unwrap();
    assert!(matches!(read_labels(&p, None), Err(KittiError::Labels { .. })));
    std::fs::write(&p, [0u8; 12]).unwrap();
    assert_eq!(read_labels(&p, Some(3)).unwrap().len(), 3);
    assert!(matches!(read_labels(&p, Some(4)), Err(KittiError::Labels { .. })));
}

#[test]
fn poses_round_trip_through_the_file_format() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("est.txt");
    let poses: Vec<Isometry3<f64>> = (0..5)
        .map(|i| {
            Isometry3::new(
                Vector3::new(i as f64, 0.5, -0.25 * i as f64),
                Vector3::new(0.01, 0.2 * i as f64, -0.03),
            )
        })
        .collect();
    write_poses(&p, &poses).unwrap();
    assert!(!dir.path().join("est.txt.tmp").exists());
    let back = read_poses(&p).unwrap();
    assert_eq!(back.len(), 5);
    for (a, b) in back.iter().zip(&poses) {
        approx::assert_relative_eq!(a.to_homogeneous(), b.to_homogeneous(), epsilon = 1e-8);
    }
}

#[test]
fn random_junk_never_panics() {
    // A small deterministic fuzz: random bytes drawn from a pose/calibration-like alphabet.
    let alphabet = b"0123456789.-+eE :\nTrP0aNnIif ";
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("junk.txt");
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for round in 0..300 {
        let len = 1 + (round * 7) % 400;
        let text: Vec<u8> = (0..len)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                alphabet[(state % alphabet.len() as u64) as usize]
            })
            .collect();
        std::fs::write(&p, &text).unwrap();
        let _ = read_poses(&p);
        let _ = read_calibration(&p);
        let _ = read_scan(&p);
        let _ = read_labels(&p, Some(3));
    }
}
