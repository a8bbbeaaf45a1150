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
