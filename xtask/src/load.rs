//! `cargo xtask load-bench`: the network method under load. Runs N copies of `lodo odometry --method lodonet`
//! at once on one simulated sequence (N = 1, 2, 4 by default), each copy its own process as a user running
//! several sequences would, and prints every copy's wall time against one copy alone, with lodo's default
//! threads (`--threads 1`) and with libtorch's own default (a thread per core, `--threads` = the core count),
//! so that the slowdown of spinning OpenMP threads cannot come back unnoticed. Writes `load.md`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};

use crate::pipeline::{SimSequence, build_lodo, simulate_stage};
use crate::report;
use crate::setup::{self, Env};
use crate::stages::StageRunner;

/// The sequence the copies run on: 400 scans of a fresh simulated drive.
const SEQUENCE: SimSequence =
    SimSequence { id: 23, style: "suburban", frames: 400, seed: 2033, route: "kitti-like" };

/// `cargo xtask load-bench [--out DIR] [--frames N] [--copies 1,2,4] [--trials N]`.
pub fn load_bench(args: &[String]) -> Result<()> {
    let mut out = crate::workspace_root().join("out").join("load-bench");
    let mut frames = SEQUENCE.frames;
    let mut copies: Vec<usize> = vec![1, 2, 4];
    let mut trials = 2usize;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = PathBuf::from(it.next().context("--out needs a folder")?),
            "--frames" => {
                frames = it.next().context("--frames needs a number")?.parse().context("--frames")?
            }
            "--trials" => {
                trials = it.next().context("--trials needs a number")?.parse().context("--trials")?
            }
            "--copies" => {
                copies = it
                    .next()
                    .context("--copies needs a list")?
                    .split(',')
                    .map(|c| c.parse::<usize>().with_context(|| format!("--copies: `{c}`")))
                    .collect::<Result<_>>()?
            }
            other => bail!(
                "unknown load-bench argument `{other}` (takes: --out DIR, --frames N, --copies 1,2,4, --trials N)"
            ),
        }
    }
    if copies.is_empty() || copies.contains(&0) || trials == 0 || frames < 2 {
        bail!("load-bench needs copies ≥ 1, trials ≥ 1 and frames ≥ 2");
    }
    let out = std::path::absolute(&out).with_context(|| format!("resolving {}", out.display()))?;
    let env = setup::setup()?;
    let lodo = build_lodo(&env)?;
    let mut stages = StageRunner::new(&out.join("stages"))?;
    let seq = SimSequence { frames, ..SEQUENCE };
    let data = out.join("data");
    simulate_stage(&mut stages, &env, &lodo, &data, &seq)?;
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());

    let mut md = String::new();
    writeln!(
        md,
        "# `lodonet` under load\n\nMachine: {}. One run of `cargo xtask load-bench{}`: N copies of `lodo odometry \
         --method lodonet` (the shipped model) at once on a {frames}-scan simulated drive, {trials} trials each; \
         wall time of every copy, and the slowest copy of all trials against the mean of one copy alone.\n",
        report::machine_description(),
        if args.is_empty() { String::new() } else { format!(" {}", args.join(" ")) },
    )?;
    writeln!(md, "| threads per run | copies at once | wall time per copy [s] | slowest / alone |")?;
    writeln!(md, "|---|---:|---|---:|")?;
    let mut digests: Vec<String> = Vec::new();
    for threads in [1, cores] {
        let mut alone_s = None;
        for &n in &copies {
            let mut walls = Vec::new();
            for trial in 0..trials {
                let run = out.join("runs").join(format!("t{threads}-n{n}-{trial}"));
                walls.extend(run_copies(&env, &lodo, &data, &seq.name(), threads, n, &run, &mut digests)?);
            }
            let mean = walls.iter().sum::<f64>() / walls.len() as f64;
            let slowest = walls.iter().copied().fold(0.0, f64::max);
            if n == 1 {
                alone_s = Some(mean);
            }
            let ratio = alone_s.map_or("–".to_string(), |a| format!("{:.2}×", slowest / a));
            let shown: Vec<String> = walls.iter().map(|w| format!("{w:.1}")).collect();
            writeln!(md, "| {threads} | {n} | {} | {ratio} |", shown.join(", "))?;
            eprintln!("xtask: load-bench: {threads} thread(s), {n} at once: {} s", shown.join(", "));
        }
    }
    digests.sort();
    digests.dedup();
    writeln!(
        md,
        "\nTrajectories of all runs: {} (byte-identical whatever the threads and the load).",
        if digests.len() == 1 {
            "one and the same".to_string()
        } else {
            format!("{} different", digests.len())
        }
    )?;
    let path = out.join("load.md");
    report::write_atomic(&path, &md)?;
    print!("{md}");
    Ok(())
}

/// Start `n` copies at once, wait for all, return each one's wall time; the trajectories' contents go into
/// `digests`.
#[allow(clippy::too_many_arguments)]
fn run_copies(
    env: &Env,
    lodo: &Path,
    data: &Path,
    seq: &str,
    threads: usize,
    n: usize,
    dir: &Path,
    digests: &mut Vec<String>,
) -> Result<Vec<f64>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let started = Instant::now();
    let mut children = Vec::new();
    for k in 0..n {
        let traj = dir.join(format!("copy{k}.txt"));
        let mut cmd = env.command(lodo);
        cmd.arg("odometry").arg("--kitti").arg(data).args(["--sequence", seq, "--method", "lodonet"]);
        cmd.args(["--threads", &threads.to_string()]).arg("--out").arg(&traj);
        cmd.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null());
        let child = cmd.spawn().with_context(|| format!("starting {}", lodo.display()))?;
        children.push((child, traj));
    }
    // Each copy's end is seen within 20 ms of it, whichever ends first.
    let mut walls = vec![None; n];
    while walls.iter().any(Option::is_none) {
        for (k, (child, traj)) in children.iter_mut().enumerate() {
            if walls[k].is_some() {
                continue;
            }
            if let Some(status) = child.try_wait().context("waiting for a lodo run")? {
                walls[k] = Some(started.elapsed().as_secs_f64());
                if !status.success() {
                    bail!("a lodo run ended with {status} (trajectory {})", traj.display());
                }
                digests.push(
                    std::fs::read_to_string(&*traj).with_context(|| format!("reading {}", traj.display()))?,
                );
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    Ok(walls.into_iter().flatten().collect())
}
