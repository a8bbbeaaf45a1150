//! Helpers shared by the `lodo` CLI tests.
#![allow(clippy::unwrap_used, dead_code)]

use std::process::{Command, Output};

/// The `lodo` binary under test.
pub fn lodo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lodo"))
}

/// The stdout of a run that must have succeeded; both streams in the failure message otherwise.
pub fn ok(out: Output) -> String {
    assert!(
        out.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A KITTI layout at `root` holding the given frames of kitti-mini's sequence 04, renumbered (times and poses
/// kept).
pub fn frames_of_04(mini: &std::path::Path, root: &std::path::Path, frames: &[usize]) {
    let seq = root.join("sequences/04");
    std::fs::create_dir_all(seq.join("velodyne")).unwrap();
    std::fs::create_dir_all(root.join("poses")).unwrap();
    let src = mini.join("sequences/04");
    std::fs::copy(src.join("calib.txt"), seq.join("calib.txt")).unwrap();
    let times: Vec<String> =
        std::fs::read_to_string(src.join("times.txt")).unwrap().lines().map(String::from).collect();
    let poses: Vec<String> =
        std::fs::read_to_string(mini.join("poses/04.txt")).unwrap().lines().map(String::from).collect();
    let (mut t, mut p) = (String::new(), String::new());
    for (k, f) in frames.iter().enumerate() {
        std::fs::copy(src.join(format!("velodyne/{f:06}.bin")), seq.join(format!("velodyne/{k:06}.bin")))
            .unwrap();
        t += &format!("{}\n", times[*f]);
        p += &format!("{}\n", poses[*f]);
    }
    std::fs::write(seq.join("times.txt"), t).unwrap();
    std::fs::write(root.join("poses/04.txt"), p).unwrap();
}
