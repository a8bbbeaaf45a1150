//! `lodo odometry --scans` on the interop fixtures (files written by pypcd4, plyfile, mcap-ros2-support and
//! rosbags from two kitti-mini scans, `fixtures/pointcloud/make_fixtures.py`): every format gives the `.bin` folder's
//! icp-po2pl motion, that motion is the KITTI ground truth's to a few centimetres, and TUM output carries the
//! bag's timestamps.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/pointcloud")
}

/// Run `lodo odometry --scans SCANS --method icp-po2pl --out OUT` plus `extra`; returns stdout.
fn odometry(scans: &Path, out: &Path, extra: &[&str]) -> String {
    let run = Command::new(env!("CARGO_BIN_EXE_lodo"))
        .args(["odometry", "--method", "icp-po2pl", "--scans"])
        .arg(scans)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}: {}", scans.display(), String::from_utf8_lossy(&run.stderr));
    String::from_utf8_lossy(&run.stdout).into_owned()
}

/// The motion `next_from_prev` between the two poses of a 2-pose KITTI-format trajectory.
fn motion(poses: &[Isometry3<f64>]) -> Isometry3<f64> {
    assert_eq!(poses.len(), 2);
    poses[1].inverse() * poses[0]
}

#[test]
fn every_format_gives_the_bin_motion_and_the_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("bin.txt");
    let stdout = odometry(&fixtures().join("bin"), &reference, &[]);
    assert!(stdout.contains("LiDAR frame of scan 0"), "{stdout}");
    let bin = motion(&lodo_kitti::read_poses(&reference).unwrap());

    // The ground truth, converted to the LiDAR frame the --scans trajectory is in.
    let calib = lodo_kitti::read_calibration(&fixtures().join("gt/calib.txt")).unwrap();
    let gt_cam = lodo_kitti::read_poses(&fixtures().join("gt/poses.txt")).unwrap();
    let gt = motion(&lodo_kitti::lidar_poses_from_cam(&gt_cam, &calib.cam_from_lidar));
    let err = bin.inverse() * gt;
    let (t_err_m, r_err_deg) = (err.translation.vector.norm(), err.rotation.angle().to_degrees());
    // 1.31 m of true motion; ICP on every 16th point of the scans lands within a few cm of it.
    assert!(gt.translation.vector.norm() > 1.0);
    assert!(t_err_m < 0.05 && r_err_deg < 0.2, "icp-po2pl vs ground truth: {t_err_m} m, {r_err_deg}°");

    // The same points give the same motion; 1e-12 allows for the 10 digits of the KITTI trajectory files.
    for (folder, tol_m) in [
        ("pcd-binary", 1e-12),
        ("pcd-binary-compressed", 1e-12),
        ("ply-binary", 1e-12),
        ("bag/points.mcap", 1e-12),
        // The rosbags package's bags: ROS 1 (three chunk compressions), ROS 2 SQLite (file and folder), ROS 2
        // MCAP split in two files.
        ("bag/points.bag", 1e-12),
        ("bag/points-bz2.bag", 1e-12),
        ("bag/points-lz4.bag", 1e-12),
        ("bag/ros2-sqlite", 1e-12),
        ("bag/ros2-sqlite/ros2-sqlite.db3", 1e-12),
        ("bag/ros2-mcap-split", 1e-12),
        // pypcd4 writes ASCII with "%.10f": a few coordinates below 1e-2 m differ by < 5e-11 m.
        ("pcd-ascii", 1e-6),
    ] {
        let out = dir.path().join(format!("{}.txt", folder.replace('/', "_")));
        odometry(&fixtures().join(folder), &out, &[]);
        let m = motion(&lodo_kitti::read_poses(&out).unwrap());
        let d = m.inverse() * bin;
        let (dt, dr) = (d.translation.vector.norm(), d.rotation.angle());
        assert!(dt <= tol_m && dr <= tol_m, "{folder}: differs from the .bin run by {dt} m, {dr} rad");
    }
}

#[test]
fn tum_output_of_a_bag_has_its_timestamps() {
    let dir = tempfile::tempdir().unwrap();
    let bag = fixtures().join("bag/points.mcap");
    let tum = dir.path().join("traj.tum");
    let stdout = odometry(&bag, &tum, &["--format", "tum", "--topic", "/points"]);
    assert!(!stdout.contains("no timestamps"), "{stdout}");
    let kitti = dir.path().join("traj.txt");
    odometry(&bag, &kitti, &[]);
    let kitti_poses = lodo_kitti::read_poses(&kitti).unwrap();

    let text = std::fs::read_to_string(&tum).unwrap();
    let rows: Vec<Vec<f64>> =
        text.lines().map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 2);
    // header.stamp of the two messages: 1317000000 s + kitti-mini 04's times.txt (0, 0.1041284 s).
    assert!((rows[0][0] - 1_317_000_000.0).abs() < 1e-6, "{}", rows[0][0]);
    assert!((rows[1][0] - 1_317_000_000.104_128_4).abs() < 1e-6, "{}", rows[1][0]);
    for (row, kp) in rows.iter().zip(&kitti_poses) {
        assert_eq!(row.len(), 8);
        let q = UnitQuaternion::from_quaternion(Quaternion::new(row[7], row[4], row[5], row[6]));
        let p = Isometry3::from_parts(Translation3::new(row[1], row[2], row[3]), q);
        let d = p.inverse() * kp;
        assert!(d.translation.vector.norm() < 1e-6 && d.rotation.angle() < 1e-6, "TUM and KITTI rows differ");
    }

    // A folder has no timestamps: TUM times are 0.1 s apart, and the run says so.
    let stdout = odometry(&fixtures().join("ply-binary"), &tum, &["--format", "tum"]);
    assert!(stdout.contains("no timestamps"), "{stdout}");
    let t: Vec<f64> = std::fs::read_to_string(&tum)
        .unwrap()
        .lines()
        .map(|l| l.split_whitespace().next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(t, vec![0.0, 0.1]);
}

#[test]
fn a_bag_cut_short_runs_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(fixtures().join("bag/points.bag")).unwrap();
    let cut = dir.path().join("cut.bag");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let out = dir.path().join("t.txt");
    let stdout = odometry(&cut, &out, &[]);
    assert!(stdout.contains("warning: ") && stdout.contains("cut short or corrupt at byte"), "{stdout}");
    assert!(stdout.contains("read 1 point clouds"), "{stdout}");
    assert_eq!(lodo_kitti::read_poses(&out).unwrap().len(), 1, "the pose of the one message before the cut");
}

#[test]
fn scans_argument_mistakes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.txt");
    let bag = fixtures().join("bag/points.mcap");
    for (args, needle) in [
        (vec!["--scans", bag.to_str().unwrap(), "--topic", "/status"], "no PointCloud2 topic \"/status\""),
        (vec!["--scans", bag.to_str().unwrap(), "--kitti", "x", "--sequence", "00"], "cannot be used with"),
        (vec!["--topic", "/points", "--kitti", "x", "--sequence", "00"], "--scans"),
        (vec!["--scans", fixtures().join("gt").to_str().unwrap()], "no point-cloud files"),
    ] {
        let run = Command::new(env!("CARGO_BIN_EXE_lodo"))
            .args(["odometry", "--method", "icp-po2pl", "--out"])
            .arg(&out)
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success() && stderr.contains(needle), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?}: no trajectory written on failure");
    }
    let run = Command::new(env!("CARGO_BIN_EXE_lodo"))
        .args(["odometry", "--method", "cv-prior", "--prior-sequences", "00", "--out"])
        .arg(&out)
        .arg("--scans")
        .arg(&bag)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && stderr.contains("needs a KITTI dataset"), "{stderr}");
}

/// `--map-out`: the map of the two fixture scans as PLY and PCD, read back by lodo and by the `plyfile` package
/// (installed by `cargo xtask setup` into the cache; `LODO_INTEROP_PYTHONPATH`, exported by `cargo xtask env`).
#[test]
fn the_map_reads_back_in_lodo_and_in_plyfile() {
    let dir = tempfile::tempdir().unwrap();
    let scans = fixtures().join("bin");
    let mut counts = Vec::new();
    for name in ["map.ply", "map.pcd"] {
        let map = dir.path().join(name);
        let stdout = odometry(
            &scans,
            &dir.path().join("t.txt"),
            &["--map-out", map.to_str().unwrap(), "--map-voxel-m", "0.5"],
        );
        assert!(stdout.contains("map: ") && stdout.contains("LiDAR frame of scan 0"), "{stdout}");
        let cloud = lodo_pointcloud::read_file(&map).unwrap();
        // Two scans of every 16th point, one point per 0.5 m voxel: fewer than the scans', more than a few.
        let first = lodo_pointcloud::read_file(&scans.join("000000.bin")).unwrap();
        assert!(cloud.len() > 1000 && cloud.len() < 2 * first.len(), "{} map points", cloud.len());
        // In the frame of scan 0: its points' extent.
        let mean_x = |c: &[[f32; 4]]| c.iter().map(|p| f64::from(p[0])).sum::<f64>() / c.len() as f64;
        assert!((mean_x(&cloud.points) - mean_x(&first.points)).abs() < 2.0);
        counts.push(cloud.len());
    }
    assert_eq!(counts[0], counts[1], "the same map in both formats");
    let pythonpath = std::env::var("LODO_INTEROP_PYTHONPATH")
        .expect("LODO_INTEROP_PYTHONPATH is not set: run the tests with `cargo xtask test`, or eval \"$(cargo xtask env)\" first");
    let script = "import sys, plyfile\nv = plyfile.PlyData.read(sys.argv[1])['vertex']\n\
                  print(len(v), ' '.join(p.name for p in v.properties))";
    let run = Command::new("python3")
        .args(["-c", script])
        .arg(dir.path().join("map.ply"))
        .env("PYTHONPATH", pythonpath)
        .output()
        .unwrap();
    assert!(run.status.success(), "plyfile: {}", String::from_utf8_lossy(&run.stderr));
    assert_eq!(String::from_utf8_lossy(&run.stdout).trim(), format!("{} x y z intensity", counts[0]));
    let run = Command::new(env!("CARGO_BIN_EXE_lodo"))
        .args(["odometry", "--method", "icp-po2pl", "--scans"])
        .arg(&scans)
        .arg("--out")
        .arg(dir.path().join("t.txt"))
        .args(["--map-out", dir.path().join("map.xyz").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!run.status.success() && String::from_utf8_lossy(&run.stderr).contains(".ply or .pcd"));
}
