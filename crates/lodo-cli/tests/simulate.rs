//! `lodo simulate` from the outside: a tiny run, refusal of a non-empty folder, bad arguments.

use std::process::Command;

fn lodo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lodo"))
}

#[test]
fn simulate_writes_a_sequence_and_refuses_to_overwrite() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("sim");
    let run = lodo()
        .args(["simulate", "--out"])
        .arg(&out)
        .args(["--frames", "2", "--seed", "3", "--style", "highway", "--first-sequence-id", "7"])
        .output()
        .expect("run lodo");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("scans/s"), "{stdout}");
    assert!(out.join("sequences/07/velodyne/000001.bin").is_file());
    assert!(out.join("sequences/07/labels/000001.label").is_file());
    assert!(out.join("poses/07.txt").is_file());
    let again = lodo().args(["simulate", "--out"]).arg(&out).args(["--frames", "2"]).output().expect("run");
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    let forced = lodo()
        .args(["simulate", "--force", "--frames", "1", "--style", "urban", "--out"])
        .arg(&out)
        .output()
        .expect("run");
    assert!(forced.status.success(), "{}", String::from_utf8_lossy(&forced.stderr));
}

#[test]
fn simulate_rejects_bad_arguments() {
    let dir = tempfile::tempdir().expect("tmp");
    for (args, needle) in [
        (vec!["--frames", "0"], "frames"),
        (vec!["--style", "lunar"], "style"),
        (vec!["--sensor", "vlp99"], "sensor"),
        (vec!["--sequences", "5", "--first-sequence-id", "98"], "two digits"),
    ] {
        let out =
            lodo().args(["simulate", "--out"]).arg(dir.path().join("x")).args(&args).output().expect("run");
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// `--motion-skew --point-time-pcd`: the raw scans with each point's firing time, in PCD files beside the `.bin`
/// ones, which `lodo odometry --deskew auto` deskews with (and says so).
#[test]
fn simulated_point_times_reach_the_deskew() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("sim");
    let run = lodo()
        .args(["simulate", "--out"])
        .arg(&out)
        .args([
            "--frames",
            "3",
            "--seed",
            "5",
            "--style",
            "highway",
            "--motion-skew",
            "--point-time-pcd",
            "--no-labels",
        ])
        .output()
        .expect("run lodo");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let pcd = out.join("sequences/00/pcd");
    let bin = lodo_kitti::read_scan(&out.join("sequences/00/velodyne/000001.bin")).expect("bin");
    let cloud = lodo_pointcloud::read_file(&pcd.join("000001.pcd")).expect("pcd");
    assert_eq!(cloud.points, bin.points, "the same points as the .bin");
    // One 10 Hz sweep: firing times over (almost) 0.1 s.
    let times = cloud.point_times_s.expect("per-point times");
    let span = times.iter().copied().fold(0.0f32, f32::max);
    assert!(span > 0.09 && span <= 0.1, "sweep of {span} s");
    for (deskew, needle) in
        [("auto", "deskew: with per-point time (3 of 3 scans had it)"), ("off", "deskew: off (3 of 3")]
    {
        let run = lodo()
            .args(["odometry", "--method", "icp-po2pl", "--deskew", deskew, "--scans"])
            .arg(&pcd)
            .arg("--out")
            .arg(dir.path().join("t.txt"))
            .output()
            .expect("run lodo");
        let stdout = String::from_utf8_lossy(&run.stdout);
        assert!(
            run.status.success() && stdout.contains(needle),
            "{deskew}: {stdout}{}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
}
