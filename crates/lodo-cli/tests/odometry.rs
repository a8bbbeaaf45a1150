//! `lodo odometry` from the outside on a tiny simulated dataset: the sensorless `cv-prior` baseline repeats the
//! prior sequence's mean motion, `icp-po2pl` tracks the truth, and argument mistakes are refused.
#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

fn lodo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lodo"))
}

fn simulate(out: &Path, id: &str, seed: &str) {
    let run = lodo()
        .args(["simulate", "--force", "--frames", "6", "--style", "suburban", "--seed", seed])
        .args(["--first-sequence-id", id, "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
}

fn mean_error_cm(stdout: &str) -> f64 {
    let line =
        stdout.lines().find(|l| l.contains("frame-to-frame error")).unwrap_or_else(|| panic!("{stdout}"));
    let after = line.split("mean ").nth(1).unwrap();
    after.split(' ').next().unwrap().parse().unwrap()
}

#[test]
fn cv_prior_and_icp_on_a_simulated_pair_of_sequences() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    simulate(&data, "0", "5");
    simulate(&data, "1", "6");
    let out = dir.path().join("results/cv/01.txt"); // parent folders are created
    let cv = lodo()
        .args(["odometry", "--method", "cv-prior", "--prior-sequences", "00", "--sequence", "01", "--kitti"])
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(cv.status.success(), "{}", String::from_utf8_lossy(&cv.stderr));
    let poses = std::fs::read_to_string(&out).unwrap();
    assert_eq!(poses.lines().count(), 6);
    let cv_cm = mean_error_cm(&String::from_utf8_lossy(&cv.stdout));

    let icp = lodo()
        .args(["odometry", "--method", "icp-po2pl", "--sequence", "01", "--kitti"])
        .arg(&data)
        .arg("--out")
        .arg(dir.path().join("icp.txt"))
        .output()
        .unwrap();
    assert!(icp.status.success(), "{}", String::from_utf8_lossy(&icp.stderr));
    let icp_cm = mean_error_cm(&String::from_utf8_lossy(&icp.stdout));
    // ICP sees the scans, the prior does not: it must be far better than repeating another drive's mean motion.
    assert!(icp_cm < 5.0 && icp_cm < cv_cm, "icp {icp_cm} cm vs cv-prior {cv_cm} cm");

    for (args, needle) in [
        (vec!["--method", "cv-prior"], "--prior-sequences"),
        (vec!["--method", "icp-po2pl", "--prior-sequences", "00"], "only used by cv-prior"),
        (vec!["--method", "cv-prior", "--prior-sequences", "07"], "prior sequence 07"),
    ] {
        let run = lodo()
            .arg("odometry")
            .args(&args)
            .args(["--sequence", "01", "--kitti"])
            .arg(&data)
            .arg("--out")
            .arg(dir.path().join("x.txt"))
            .output()
            .unwrap();
        assert!(!run.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}
