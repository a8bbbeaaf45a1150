//! `lodo odometry` from the outside on a tiny simulated dataset: the sensorless `cv-prior` baseline repeats the
//! prior sequence's mean motion, `icp-po2pl` tracks the truth, and argument mistakes are refused.
#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

mod common;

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

/// `lodo odometry --method METHOD` on sequence 04 of the dataset `root`, into `root/METHOD.txt`.
fn odometry_04(root: &Path, method: &str) -> std::process::Output {
    lodo()
        .args(["odometry", "--method", method, "--sequence", "04", "--kitti"])
        .arg(root)
        .arg("--out")
        .arg(root.join(format!("{method}.txt")))
        .output()
        .unwrap()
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

    // The default target is the persistent voxel map; `--map window` is the window of the last scans: as
    // accurate on six frames, and another trajectory (in the merge that added it `--map` was ignored).
    let window = lodo()
        .args(["odometry", "--method", "icp-po2pl", "--map", "window", "--local-map-scans", "3"])
        .args(["--sequence", "01", "--kitti"])
        .arg(&data)
        .arg("--out")
        .arg(dir.path().join("icp-window.txt"))
        .output()
        .unwrap();
    assert!(window.status.success(), "{}", String::from_utf8_lossy(&window.stderr));
    let window_cm = mean_error_cm(&String::from_utf8_lossy(&window.stdout));
    assert!(window_cm < 5.0, "icp-po2pl --map window: {window_cm} cm");
    let read = |name: &str| std::fs::read_to_string(dir.path().join(name)).unwrap();
    assert_ne!(
        read("icp.txt"),
        read("icp-window.txt"),
        "the default target is the window, not the voxel map"
    );

    for (args, needle) in [
        (vec!["--method", "cv-prior"], "--prior-sequences"),
        (vec!["--method", "icp-po2pl", "--prior-sequences", "00"], "only used by cv-prior"),
        (vec!["--method", "cv-prior", "--prior-sequences", "07"], "prior sequence 07"),
        (
            vec!["--method", "cv-prior", "--prior-sequences", "00", "--voxel-m", "0.4"],
            "--voxel-m is not used",
        ),
        (vec!["--method", "icp-po2pl", "--preset", "light"], "--preset is not used"),
        (vec!["--method", "mkp-ransac", "--preset", "fastest"], "unknown preset \"fastest\""),
        (vec!["--method", "gicp", "--mirror-average", "true"], "--mirror-average is not used"),
        (vec!["--method", "mkp-ransac", "--local-map-scans", "3"], "is not used by MkpRansac"),
        (vec!["--method", "icp-po2pl", "--local-map-scans", "3"], "only with the window map"),
        (vec!["--method", "gicp", "--slide-steepness", "0.3"], "--slide-steepness is not used"),
        (vec!["--method", "mkp-ransac", "--slide-steepness", "0.3"], "only used with the vertical slide"),
        (
            vec!["--method", "mkp-ransac", "--vertical-slide", "true", "--slide-steepness", "2"],
            "slide_steepness = 2",
        ),
        (
            vec!["--method", "icp-po2pl", "--mkp-cache", "cache"],
            "--mkp-cache is only used by the network methods",
        ),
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

/// A truncated scan in the middle of a sequence (read on the reader thread, one scan ahead of the estimation)
/// stops the run with the file named, and no trajectory is written.
#[test]
fn a_truncated_scan_stops_the_run_and_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    simulate(&data, "0", "5");
    let bad = data.join("sequences/00/velodyne/000003.bin");
    let bytes = std::fs::read(&bad).unwrap();
    std::fs::write(&bad, &bytes[..bytes.len() - 7]).unwrap();
    let out = dir.path().join("icp.txt");
    let run = lodo()
        .args(["odometry", "--method", "icp-po2pl", "--sequence", "00", "--kitti"])
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("000003.bin") && err.contains("not a multiple of 16"), "{err}");
    assert!(!out.exists(), "a trajectory was written after a read error");
}

/// A sudden change of speed in mid-sequence (frames 0, 1, 2, 3, 6, 9 of the real highway sequence 04: 1.3 m
/// per pair, then 3.9 m): ICP from constant velocity starts 2.6 m off and does not converge on that pair, so
/// the hybrid computes its MKP guess there, and only there, and keeps the track.
#[test]
fn the_hybrid_keeps_the_track_through_a_sudden_change_of_speed() {
    let Some(mini) = lodo_kitti::testdata::kitti_mini_or_skip(
        "the_hybrid_keeps_the_track_through_a_sudden_change_of_speed",
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    common::frames_of_04(&mini, dir.path(), &[0, 1, 2, 3, 6, 9]);
    // Measured: hybrid 2.4 cm, its guess computed for 1 of 5 pairs; icp-po2pl, which has no such guess, 29.7 cm.
    let run = odometry_04(dir.path(), "hybrid");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let out = String::from_utf8_lossy(&run.stdout);
    let cm = mean_error_cm(&out);
    assert!(cm < 10.0, "hybrid: {cm} cm through a change from 1.3 to 3.9 m per pair\n{out}");
    let guesses = out
        .lines()
        .find_map(|l| l.trim().strip_prefix("MKP guess (SIFT front end) computed for "))
        .and_then(|l| l.split(' ').next())
        .and_then(|n| n.parse::<usize>().ok())
        .unwrap_or_else(|| panic!("no MKP guess count in\n{out}"));
    assert!((1..5).contains(&guesses), "MKP guess computed for {guesses} of 5 pairs\n{out}");
}

/// Every third frame of the real highway sequence 04 (≈ 3.9 m per pair, the first pair from a standing start):
/// the ICP methods' GICP start stage reaches such a motion, the hybrid's included (plain point-to-plane or
/// point-to-point ICP from the standing-start guess stays stuck in the zero-motion minimum).
#[test]
fn large_motions_from_a_standing_start_on_real_frames() {
    let Some(mini) =
        lodo_kitti::testdata::kitti_mini_or_skip("large_motions_from_a_standing_start_on_real_frames")
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    common::frames_of_04(&mini, root, &[0, 3, 6, 9]);
    // Measured: hybrid 3.4 cm; icp-po2pl 3.4 cm and icp-po2po 4.9 cm through their GICP start stage (without
    // it 335 and 374 cm, stuck near the standing-start guess).
    for method in ["hybrid", "icp-po2pl", "icp-po2po"] {
        let run = odometry_04(root, method);
        assert!(run.status.success(), "{method}: {}", String::from_utf8_lossy(&run.stderr));
        let cm = mean_error_cm(&String::from_utf8_lossy(&run.stdout));
        assert!(cm < 10.0, "{method}: {cm} cm on 3.9 m motions");
    }
}

/// An empty `.bin` in a KITTI sequence is not an error for `lodo odometry`: the pairs it is part of have no
/// estimate and fall back to constant velocity (the library refuses empty scans unless told to, `EmptyScans`).
#[test]
fn an_empty_scan_falls_back() {
    let Some(mini) = lodo_kitti::testdata::kitti_mini_or_skip("an_empty_scan_falls_back") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let seq = root.join("sequences/04");
    std::fs::create_dir_all(seq.join("velodyne")).unwrap();
    std::fs::create_dir_all(root.join("poses")).unwrap();
    let src = mini.join("sequences/04");
    for f in ["calib.txt", "times.txt"] {
        std::fs::copy(src.join(f), seq.join(f)).unwrap();
    }
    std::fs::copy(mini.join("poses/04.txt"), root.join("poses/04.txt")).unwrap();
    for f in 0..10 {
        let name = format!("velodyne/{f:06}.bin");
        std::fs::copy(src.join(&name), seq.join(&name)).unwrap();
    }
    std::fs::write(seq.join("velodyne/000005.bin"), b"").unwrap();
    // measured: icp-po2pl 1 pair without estimate ("empty scan"), mkp-ransac 2 ("front end: no MKPs")
    for (method, needle) in [("icp-po2pl", "1 × empty scan"), ("mkp-ransac", "2 × front end: no MKPs")] {
        let run = odometry_04(root, method);
        assert!(run.status.success(), "{method}: {}", String::from_utf8_lossy(&run.stderr));
        let stdout = String::from_utf8_lossy(&run.stdout);
        assert!(stdout.contains(needle), "{method}: {stdout}");
        let poses = std::fs::read_to_string(root.join(format!("{method}.txt"))).unwrap();
        assert_eq!(poses.lines().count(), 10);
    }
}

/// `--sensor`: a simulated VLP-16 drive runs through the front end with `--sensor vlp16` or `--sensor auto` (the
/// default for `--scans`), and is refused with the fit error under the default HDL-64E of a KITTI sequence; the
/// ICP methods take no sensor; unknown names list the known ones.
#[test]
fn sensor_flag_selects_the_range_image_and_misfits_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("vlp16");
    let sim = lodo()
        .args([
            "simulate", "--sensor", "vlp16", "--frames", "5", "--style", "suburban", "--seed", "4", "--out",
        ])
        .arg(&data)
        .output()
        .unwrap();
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let odometry = |args: &[&str]| {
        lodo()
            .args(["odometry", "--sequence", "00", "--kitti"])
            .arg(&data)
            .args(args)
            .arg("--out")
            .arg(dir.path().join("x.txt"))
            .output()
            .unwrap()
    };
    let ok = odometry(&["--method", "mkp-ransac", "--sensor", "vlp16"]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let named_cm = mean_error_cm(&String::from_utf8_lossy(&ok.stdout));
    assert!(named_cm < 20.0);
    // `--sensor auto` fits the VLP-16's 16 rings to the first scans and does as well (the same front end on a
    // table of the rings as they are).
    let auto = odometry(&["--method", "mkp-ransac", "--sensor", "auto"]);
    let err = String::from_utf8_lossy(&auto.stderr);
    assert!(auto.status.success(), "{err}");
    assert!(err.contains("--sensor auto, fitted to the first 3 scans") && err.contains("16 rings"), "{err}");
    let auto_cm = mean_error_cm(&String::from_utf8_lossy(&auto.stdout));
    assert!(auto_cm < 20.0 && auto_cm < 1.5 * named_cm, "auto {auto_cm} cm, vlp16 {named_cm} cm");
    // ... and is the default for --scans, where the HDL-64E's image would refuse the scans.
    let scans = lodo()
        .args(["odometry", "--method", "mkp-ransac", "--max-frames", "3", "--scans"])
        .arg(data.join("sequences/00/velodyne"))
        .arg("--out")
        .arg(dir.path().join("y.txt"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&scans.stderr);
    assert!(scans.status.success() && err.contains("16 rings"), "{err}");
    for (args, needle) in [
        (vec!["--method", "mkp-ransac"], "does not fit the range image (64 rows"),
        (vec!["--method", "icp-po2pl", "--sensor", "vlp16"], "--sensor is not used"),
        (
            vec!["--method", "hybrid", "--sensor", "vlp7"],
            "known: hdl64e, vlp16, vlp32c, hdl32e, os1-64, os1-128",
        ),
    ] {
        let run = odometry(&args);
        assert!(!run.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}
