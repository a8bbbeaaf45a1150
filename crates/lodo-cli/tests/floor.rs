//! `lodo mkp-floor --reference` from the outside on a tiny simulated sequence: the ground truth given as the
//! reference reproduces the floor against the cache's own ground truth, and a reference of the wrong length or
//! without `--kitti` is refused, naming the problem, as is `--kitti` without a reference.
#![allow(clippy::unwrap_used)]

mod common;
use common::{lodo, ok};

/// The row of sequence 00 in the floor table, split into its cells.
fn row_00(stdout: &str) -> Vec<String> {
    let line = stdout.lines().find(|l| l.starts_with("| 00 |")).unwrap_or_else(|| panic!("{stdout}"));
    line.split('|').map(|c| c.trim().to_string()).filter(|c| !c.is_empty()).collect()
}

#[test]
fn the_ground_truth_as_reference_gives_the_same_floor() {
    let dir = tempfile::tempdir().unwrap();
    let (data, cache, reference) =
        (dir.path().join("data"), dir.path().join("cache"), dir.path().join("ref"));
    ok(lodo()
        .args(["simulate", "--force", "--frames", "6", "--style", "urban", "--seed", "3", "--out"])
        .arg(&data)
        .output()
        .unwrap());
    ok(lodo()
        .args(["preprocess", "--sequences", "00", "--kitti"])
        .arg(&data)
        .arg("--out")
        .arg(&cache)
        .output()
        .unwrap());
    std::fs::create_dir_all(&reference).unwrap();
    std::fs::copy(data.join("poses/00.txt"), reference.join("00.txt")).unwrap();

    let own =
        row_00(&ok(lodo().args(["mkp-floor", "--sequences", "00", "--data"]).arg(&cache).output().unwrap()));
    let floor = |extra: &[&str]| {
        lodo()
            .args(["mkp-floor", "--sequences", "00", "--data"])
            .arg(&cache)
            .arg("--reference")
            .arg(&reference)
            .args(extra)
            .output()
            .unwrap()
    };
    let kitti = data.to_str().unwrap();
    let against_truth = ok(floor(&["--kitti", kitti]));
    assert!(against_truth.contains("reference trajectories in"), "{against_truth}");
    let row = row_00(&against_truth);
    // pairs, oracle rows, per-pair error, drift, bias, no-estimate count: the same; then the reference's own bias.
    assert_eq!(row[..7], own[..7], "{against_truth}");
    let zero = |c: &str| c.split(" / ").all(|v| v.parse::<f64>().unwrap().abs() < 5e-4);
    assert!(zero(&row[7]), "the ground truth against itself: {}", row[7]);

    // Without the calibration's dataset: refused by the argument parser.
    let no_kitti = floor(&[]);
    assert!(!no_kitti.status.success());
    assert!(String::from_utf8_lossy(&no_kitti.stderr).contains("--kitti"));
    // `--kitti` without a reference would be unused: refused too.
    let unused = lodo()
        .args(["mkp-floor", "--sequences", "00", "--kitti", kitti, "--data"])
        .arg(&cache)
        .output()
        .unwrap();
    assert!(!unused.status.success());
    assert!(String::from_utf8_lossy(&unused.stderr).contains("--reference"));
    // One pose short: an error naming the file and both counts.
    let poses = std::fs::read_to_string(reference.join("00.txt")).unwrap();
    let short: Vec<&str> = poses.lines().take(5).collect();
    std::fs::write(reference.join("00.txt"), short.join("\n") + "\n").unwrap();
    let short_run = floor(&["--kitti", kitti]);
    assert!(!short_run.status.success());
    let err = String::from_utf8_lossy(&short_run.stderr);
    assert!(err.contains("00.txt") && err.contains("5 poses") && err.contains("5 pairs"), "{err}");
}
