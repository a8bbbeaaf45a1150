//! `lodo odometry --rerun run.rrd`: without the `rerun` feature it says how to get the viewer and writes
//! nothing; with it, the recording of a real run is read back with the Rerun SDK (`rerun-sdk` from PyPI,
//! installed by `cargo xtask setup --rerun` into the cache; `LODO_RERUN_PYTHONPATH`, exported by `cargo xtask
//! env`) and checked against what the run printed and wrote.
#![allow(clippy::unwrap_used)]

use std::path::Path;

mod common;
use common::lodo;

#[cfg(not(feature = "rerun"))]
#[test]
fn without_the_feature_rerun_says_how_to_build_the_viewer() {
    let dir = tempfile::tempdir().unwrap();
    let scans = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/pointcloud/bin");
    let rrd = dir.path().join("run.rrd");
    let run = lodo()
        .args(["odometry", "--method", "icp-po2pl", "--scans"])
        .arg(&scans)
        .arg("--out")
        .arg(dir.path().join("t.txt"))
        .arg("--rerun")
        .arg(&rrd)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && stderr.contains("--features rerun"), "{stderr}");
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none(), "something was written");
    let run = lodo()
        .args(["odometry", "--method", "icp-po2pl", "--scans"])
        .arg(&scans)
        .arg("--out")
        .arg(dir.path().join("t.txt"))
        .args(["--rerun", "run.mcap"])
        .output()
        .unwrap();
    assert!(!run.status.success() && String::from_utf8_lossy(&run.stderr).contains(".rrd"));
}

/// The components of one entity of the recording's summary (tests/read_rrd.py).
#[cfg(feature = "rerun")]
fn component<'a>(summary: &'a serde_json::Value, entity: &str, name: &str) -> &'a serde_json::Value {
    summary.get(entity).and_then(|e| e["components"].get(name)).unwrap_or_else(|| {
        panic!("no {entity} {name} in the recording: {:?}", summary.as_object().map(|o| o.keys()))
    })
}

#[cfg(feature = "rerun")]
fn numbers(values: &serde_json::Value) -> Vec<Vec<f64>> {
    values
        .as_array()
        .unwrap()
        .iter()
        .map(|row| row.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect())
        .collect()
}

/// The hybrid through a sudden change of speed on real frames (kitti-mini 04's frames 0, 1, 2, 3, 6, 9: 1.3 m
/// per pair, then 3.9 m; see tests/odometry.rs): the recording holds every scan at its pose, thinned; the
/// trajectory and the ground truth; the MKPs of the one pair the hybrid computed them for; the per-pair errors
/// the run printed; and the map.
#[cfg(feature = "rerun")]
#[test]
fn the_recording_of_a_run_reads_back_with_the_rerun_sdk() {
    let Some(mini) =
        lodo_kitti::testdata::kitti_mini_or_skip("the_recording_of_a_run_reads_back_with_the_rerun_sdk")
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    common::frames_of_04(&mini, &root, &[0, 1, 2, 3, 6, 9]);

    let rrd = dir.path().join("view/run.rrd"); // the folder is created
    let run = lodo()
        .args(["odometry", "--method", "hybrid", "--sequence", "04", "--verbose", "--kitti"])
        .arg(&root)
        .arg("--out")
        .arg(dir.path().join("hybrid.txt"))
        .arg("--rerun")
        .arg(&rrd)
        .args(["--rerun-scan-points", "3000", "--map-voxel-m", "0.5"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&run.stderr));
    assert!(stdout.contains(&format!("recording: {}", rrd.display())), "{stdout}");
    assert!(!dir.path().join("view/run.rrd.partial").exists(), "the partial recording was left behind");

    let pythonpath = std::env::var("LODO_RERUN_PYTHONPATH").expect(
        "LODO_RERUN_PYTHONPATH is not set: install rerun-sdk with `cargo xtask setup --rerun`, then eval \"$(cargo \
         xtask env)\"",
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_rrd.py");
    let read = std::process::Command::new("python3")
        .arg(&script)
        .arg(&rrd)
        .env("PYTHONPATH", pythonpath)
        .output()
        .unwrap();
    assert!(read.status.success(), "read_rrd.py: {}", String::from_utf8_lossy(&read.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();

    // Every scan, at its pose, thinned to at most 3000 points.
    let scan = component(&summary, "/world/lidar/scan", "Points3D:positions");
    let counts: Vec<u64> = scan["counts"].as_array().unwrap().iter().map(|c| c.as_u64().unwrap()).collect();
    assert_eq!(counts.len(), 6, "{counts:?}");
    assert!(counts.iter().all(|&n| (2000..=3000).contains(&n)), "{counts:?}");
    assert_eq!(summary["/world/lidar"]["frame"], serde_json::json!([0, 1, 2, 3, 4, 5]));
    let translations = numbers(&component(&summary, "/world/lidar", "Transform3D:translation")["values"]);

    // The trajectory strip goes through the logged poses; the ground truth ends within 10 cm of the estimate
    // over the 11.7 m.
    let estimate =
        numbers(&component(&summary, "/world/trajectory/estimate", "LineStrips3D:strips")["values"]);
    let truth =
        numbers(&component(&summary, "/world/trajectory/ground_truth", "LineStrips3D:strips")["values"]);
    assert_eq!((estimate[0].len(), truth[0].len()), (18, 18));
    for (k, t) in translations.iter().enumerate() {
        for a in 0..3 {
            assert!((estimate[0][3 * k + a] - t[a]).abs() < 1e-4, "pose {k}: {t:?} against the strip");
        }
    }
    let end_gap_m = (0..3).map(|a| (estimate[0][15 + a] - truth[0][15 + a]).powi(2)).sum::<f64>().sqrt();
    let length_m = (0..3).map(|a| truth[0][15 + a].powi(2)).sum::<f64>().sqrt();
    assert!(end_gap_m < 0.1 && (10.0..13.0).contains(&length_m), "end {end_gap_m} m off, after {length_m} m");

    // MKPs only where the hybrid computed its guess (once, printed in the summary); the other pairs clear them.
    let guesses: usize = stdout
        .lines()
        .find_map(|l| l.trim().strip_prefix("MKP guess (SIFT front end) computed for "))
        .and_then(|l| l.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no MKP guess count in\n{stdout}"));
    let mkps = component(&summary, "/world/mkps", "LineStrips3D:strips");
    let with_mkps =
        mkps["counts"].as_array().unwrap().iter().filter(|c| c.as_u64().is_some_and(|n| n > 50)).count();
    assert!(guesses >= 1 && with_mkps == guesses, "{guesses} guesses, {with_mkps} pairs with MKPs");
    assert_eq!(summary["/world/mkps"]["rows"], serde_json::json!(5), "a row per pair");

    // The per-pair errors are the ones the run printed (--verbose, on stderr: "t_err 2.4 cm").
    let printed: Vec<f64> = String::from_utf8_lossy(&run.stderr)
        .lines()
        .filter_map(|l| l.split("t_err ").nth(1))
        .map(|l| l.split(' ').next().unwrap().parse().unwrap())
        .collect();
    let logged = numbers(&component(&summary, "/plots/error/translation_cm", "Scalars:scalars")["values"]);
    assert_eq!(printed.len(), 5);
    for (p, l) in printed.iter().zip(&logged) {
        assert!((p - l[0]).abs() < 0.051, "printed {p} cm, logged {l:?}");
    }

    // The map, static, in the frame of the first scan.
    let map = component(&summary, "/world/map", "Points3D:positions");
    assert_eq!(summary["/world/map"]["static"], serde_json::json!(true));
    assert!(map["counts"][0].as_u64().unwrap() > 5000, "{:?}", map["counts"]);
}
