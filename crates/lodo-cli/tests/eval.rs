//! `lodo eval` from the outside, on the synthetic fixtures of fixtures/metrics: both forms, the report folder,
//! and clear failures on bad input.

use std::path::PathBuf;
use std::process::Command;

fn lodo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lodo"))
}

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/metrics")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lodo-eval-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn dataset_form_prints_the_table_and_writes_the_report() {
    let fx = fixtures();
    let out = scratch("dataset");
    let run = lodo()
        .args(["eval", "--kitti"])
        .arg(&fx)
        .arg("--results")
        .arg(fx.join("results"))
        .args(["--sequences", "00,02", "--no-plots", "--out"])
        .arg(&out)
        .output()
        .expect("run lodo");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{}\n{stdout}", String::from_utf8_lossy(&run.stderr));
    assert!(stdout.contains("t_rel[%]") && stdout.contains("r_rel[deg/100m]"), "{stdout}");
    assert!(stdout.contains("drifty") && stdout.contains("noisy") && stdout.contains("pooled"), "{stdout}");
    // Sequence 00 has t_rel 1.90 % for "drifty" (golden.json: 1.8988); 02 has no segment.
    assert!(stdout.lines().any(|l| l.starts_with("00") && l.contains("1.90")), "{stdout}");
    assert!(stdout.lines().any(|l| l.starts_with("02") && l.contains(" -")), "{stdout}");
    assert!(out.join("metrics.json").is_file() && out.join("table.txt").is_file());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn pairs_form_with_labels_and_json() {
    let fx = fixtures();
    let out = scratch("pairs");
    let json = out.join("m.json");
    let run = lodo()
        .args(["eval", "--gt"])
        .arg(fx.join("poses/02.txt"))
        .arg("--est")
        .arg(fx.join("results/drifty/02.txt"))
        .arg("--est")
        .arg(fx.join("results/noisy/02.txt"))
        .args(["--label", "A", "--label", "B", "--json"])
        .arg(&json)
        .output()
        .expect("run lodo");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let text = std::fs::read_to_string(&json).expect("json written");
    assert!(text.contains("\"A\"") && text.contains("\"B\"") && !text.contains("NaN"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_input_fails_clearly() {
    let fx = fixtures();
    // 1000 ground-truth poses against a 60-pose estimate.
    let run = lodo()
        .args(["eval", "--gt"])
        .arg(fx.join("poses/00.txt"))
        .arg("--est")
        .arg(fx.join("results/drifty/02.txt"))
        .output()
        .expect("run lodo");
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("1000 vs 60"), "{err}");
    // A pose file with a broken rotation.
    let dir = scratch("bad");
    std::fs::create_dir_all(&dir).expect("mkdir");
    let bad = dir.join("bad.txt");
    std::fs::write(&bad, "2 0 0 0 0 1 0 0 0 0 1 0\n").expect("write");
    let run = lodo().args(["eval", "--gt"]).arg(&bad).arg("--est").arg(&bad).output().expect("run lodo");
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("bad.txt:1") && err.contains("not orthonormal"), "{err}");
    // A missing file: named once, and the operating system's reason printed once.
    let missing = dir.join("missing.txt");
    let run = lodo().args(["eval", "--gt"]).arg(&missing).arg("--est").arg(&bad).output().expect("run lodo");
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("missing.txt"), "{err}");
    assert_eq!(err.matches("(os error 2)").count(), 1, "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
