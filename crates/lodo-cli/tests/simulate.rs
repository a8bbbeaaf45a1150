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
