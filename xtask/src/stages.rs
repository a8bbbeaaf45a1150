//! Running pipeline stages: each stage is one child process whose wall time and peak memory are recorded, and
//! whose success is marked by a small JSON file written atomically. A rerun skips every stage whose marker exists
//! with the same command line, so an interrupted demo picks up where it stopped and never mistakes a
//! half-finished stage for a finished one; a stage whose command changed (another test drive, other frames) runs
//! again.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

/// What one stage cost.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StageRecord {
    /// Stage name ("simulate", "train", …).
    pub name: String,
    /// The exact command line.
    pub command: String,
    /// Wall time in seconds.
    pub wall_s: f64,
    /// Peak resident memory of the stage's process in MiB.
    pub peak_rss_mib: f64,
    /// True when this run reused the result of an earlier run.
    #[serde(default)]
    pub reused: bool,
}

/// Records the stages of one pipeline run; markers live in `markers_dir`.
pub struct StageRunner {
    markers_dir: PathBuf,
    /// Every stage run or reused so far, in order.
    pub records: Vec<StageRecord>,
}

/// A command line as text, for reports and for redoing a stage by hand.
pub fn describe(cmd: &Command) -> String {
    let mut s = cmd.get_program().to_string_lossy().into_owned();
    for a in cmd.get_args() {
        let a = a.to_string_lossy();
        s.push(' ');
        if a.contains(' ') {
            s.push_str(&format!("'{a}'"));
        } else {
            s.push_str(&a);
        }
    }
    s
}

impl StageRunner {
    /// A runner whose markers go into `markers_dir`.
    pub fn new(markers_dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(markers_dir)
            .with_context(|| format!("creating {}", markers_dir.display()))?;
        Ok(Self { markers_dir: markers_dir.to_path_buf(), records: Vec::new() })
    }

    fn marker(&self, name: &str) -> PathBuf {
        self.markers_dir.join(format!("{name}.done.json"))
    }

    /// Run `cmd` as stage `name` unless an earlier run finished it with the same command line.
    pub fn run(&mut self, name: &str, mut cmd: Command) -> Result<()> {
        let marker = self.marker(name);
        let command = describe(&cmd);
        if let Ok(text) = std::fs::read_to_string(&marker)
            && let Ok(mut rec) = serde_json::from_str::<StageRecord>(&text)
        {
            if rec.command == command {
                eprintln!("xtask: [{name}] finished in an earlier run ({:.0} s), reusing it", rec.wall_s);
                rec.reused = true;
                self.records.push(rec);
                return Ok(());
            }
            eprintln!(
                "xtask: [{name}] an earlier run had another command ({}); running it again",
                rec.command
            );
        }
        eprintln!("xtask: [{name}] {command}");
        let start = Instant::now();
        let child = cmd.spawn().with_context(|| format!("could not start stage {name}: {command}"))?;
        let (ok, code, peak_rss_mib) = wait_with_rusage(child)?;
        let wall_s = start.elapsed().as_secs_f64();
        if !ok {
            bail!("stage {name} failed ({code}) after {wall_s:.0} s: {command}");
        }
        let rec = StageRecord { name: name.to_string(), command, wall_s, peak_rss_mib, reused: false };
        let tmp = marker.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(&rec)?)?;
        std::fs::rename(&tmp, &marker)?;
        eprintln!("xtask: [{name}] done in {wall_s:.1} s, peak memory {peak_rss_mib:.0} MiB");
        self.records.push(rec);
        Ok(())
    }
}

/// Wait for `child` and return (success, exit description, peak RSS in MiB) using `wait4`, which reports the
/// resource usage of exactly this child.
#[allow(unsafe_code)]
fn wait_with_rusage(child: std::process::Child) -> Result<(bool, String, f64)> {
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: zeroed rusage is a valid value of this plain C struct.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    loop {
        // SAFETY: pid is our own unreaped child (std::process::Child does not reap on drop); the pointers are to
        // live locals.
        let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
        if r == pid {
            break;
        }
        let err = std::io::Error::last_os_error();
        if err.kind() != std::io::ErrorKind::Interrupted {
            return Err(err).context("waiting for a stage");
        }
    }
    drop(child);
    let ok = libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0;
    let code = if libc::WIFEXITED(status) {
        format!("exit code {}", libc::WEXITSTATUS(status))
    } else if libc::WIFSIGNALED(status) {
        format!("killed by signal {}", libc::WTERMSIG(status))
    } else {
        format!("status {status}")
    };
    // ru_maxrss is in KiB on Linux.
    Ok((ok, code, usage.ru_maxrss as f64 / 1024.0))
}
