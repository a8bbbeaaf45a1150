//! `cargo xtask`: lodo's task runner.
//!
//! It installs what the workspace needs (`setup`), prints the environment a plain `cargo` user needs (`env`), runs
//! the checks CI runs (`test`) and drives the pipeline (`demo`, `reproduce`, `preprocess`, `train`, `eval`).
//!
//! Architecture invariant: xtask links neither OpenCV nor libtorch and depends on no crate of the workspace. It must
//! build and run on a machine where neither is installed yet, because installing them is its first job. Heavy work
//! is done by shelling out to `cargo` and to the `lodo` binary with the right environment.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};

mod compare;
mod load;
mod peer;
mod pipeline;
mod pretrain;
mod readme;
mod report;
mod reproduce;
mod robustness;
mod setup;
mod stages;
mod viewer;

const USAGE: &str = "\
usage: cargo xtask <command> [args]

commands:
  setup [--rerun]       install what lodo needs (Debian packages, libtorch in a per-machine cache); idempotent;
                        --rerun: also the Rerun SDK for Python (for `viewer`)
  env                   print the shell exports a plain cargo user needs: eval \"$(cargo xtask env)\"
  test                  setup, then cargo fmt --check, cargo clippy -D warnings (also of the `rerun` feature),
                        cargo test --workspace, cargo doc with warnings denied, readme --check and
                        cargo publish --dry-run (packaging)
  readme [--check | --from FILE]
                        put the last demo's results table (out/demo/report/readme-results.md, or FILE) into
                        docs/results.md and README.md; --check: fail unless README.md's table is docs/results.md
  demo [--quick|--tiny] [--test-drive kitti-like|classic] [--out DIR]
                        the main job: simulate, preprocess, train, odometry, eval, report (see README); the
                        test drive is the KITTI-like sequence 12 (classic: the old sequence 10)
  reproduce --kitti DIR the paper's protocol on real KITTI data
  pretrain [--install]  the shipped LodoNet: a simulated corpus (lodo corpus) and training to convergence
  compare [--out DIR] [--frames N] [--test-drive kitti-like|classic] [--kitti-mini DIR | --no-kitti-mini]
                        lodo's ICP methods beside the peer KISS-ICP (pip, into the cache) on the demo's test
                        drive and kitti-mini, one table per dataset (out/compare/compare.md)
  robustness [--out DIR] [--frames N] [--methods a,b,…] [--suites a,b,…] [--kitti-mini DIR | --no-kitti-mini]
                        large motion and dropped frames: a fresh simulated drive at every 1st/2nd/3rd/5th
                        scan, 30 % random drops, handheld / aggressive / fast-road platforms, a wide-field
                        handheld sensor kept at 2 Hz, kitti-mini at k = 1, 2, 3; every method
                        and KISS-ICP, one table per suite (out/robustness/robustness.md)
  load-bench [--out DIR] [--frames N] [--copies 1,2,4] [--trials N]
                        N `lodonet` runs at once against one alone, at 1 thread and at a thread per core
                        (out/load-bench/load.md)
  viewer [--screenshot] lodo with the `rerun` feature: its SDK code linted, a recording read back with the
                        Rerun SDK (pip, into the cache); --screenshot: also a simulated run's recording rendered
                        by the Rerun viewer into docs/img/viewer.png
  preprocess|train|eval|odometry|simulate|inspect|corpus|mkp-floor ARGS
                        build lodo (release) and run `lodo <command> ARGS` with the right environment
  bench [ARGS]          setup, then cargo bench --workspace ARGS

environment:
  LODO_XTASK_BUILD=test the pipeline commands (demo, reproduce, ...) run the test build's lodo instead of a
                        release build (what CI does: its test step then reuses that build)
";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("xtask: error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &[String]) -> Result<()> {
    let Some((command, rest)) = args.split_first() else {
        eprint!("{USAGE}");
        bail!("no command given");
    };
    match command.as_str() {
        "setup" => match rest {
            [] => setup::setup().map(|_| ()),
            [flag] if flag == "--rerun" => setup::setup_rerun().map(|_| ()),
            _ => bail!("usage: cargo xtask setup [--rerun]"),
        },
        "env" => {
            let env = setup::setup_quiet()?;
            print!("{}", env.shell_exports());
            Ok(())
        }
        "test" => test(rest),
        "bench" => {
            let env = setup::setup()?;
            let mut cmd = env.cargo();
            cmd.args(["bench", "--workspace"]).args(rest);
            setup::run_checked(&mut cmd)
        }
        "demo" => pipeline::demo(rest),
        "reproduce" => pipeline::reproduce(rest),
        "pretrain" => pretrain::run(rest),
        "readme" => readme::run(rest),
        "compare" => compare::compare(rest),
        "robustness" => robustness::robustness(rest),
        "load-bench" => load::load_bench(rest),
        "viewer" => viewer::run(rest),
        "preprocess" | "train" | "eval" | "odometry" | "simulate" | "inspect" | "corpus" | "mkp-floor" => {
            let env = setup::setup()?;
            let lodo = pipeline::build_lodo(&env)?;
            let mut cmd = env.command(&lodo);
            cmd.arg(command).args(rest);
            setup::run_checked(&mut cmd)
        }
        "help" | "--help" | "-h" => {
            print!("{USAGE}");
            Ok(())
        }
        other => {
            eprint!("{USAGE}");
            bail!("unknown command `{other}`")
        }
    }
}

/// The README's test command: exactly what CI runs.
fn test(rest: &[String]) -> Result<()> {
    if let Some(extra) = rest.first() {
        bail!(
            "`cargo xtask test` takes no arguments (got `{extra}`); run `cargo test` yourself after `eval \"$(cargo xtask env)\"` for a subset"
        );
    }
    // The README's results table is the committed demo snippet (cheap, so first).
    readme::run(&["--check".to_string()])?;
    let env = setup::setup()?;
    // The viewer's code with the Rerun SDK (lodo-cli's `rerun` feature, lodo-rerun's `sdk`) is linted too: the
    // default build leaves it out. (Its recording is read back by `cargo xtask viewer`, which needs the Python SDK.)
    let steps = [
        "fmt --all --check",
        "clippy --workspace --all-targets -- -D warnings",
        "clippy -p lodo-cli -p lodo-rerun --features lodo-cli/rerun --all-targets -- -D warnings",
        "test --workspace",
    ];
    for step in steps {
        eprintln!("xtask: cargo {step}");
        let mut cmd = env.cargo();
        cmd.args(step.split(' '));
        setup::run_checked(&mut cmd)?;
    }
    // The API docs, with every rustdoc warning (a broken intra-doc link, a bad code block) an error.
    eprintln!("xtask: RUSTDOCFLAGS=\"-D warnings\" cargo doc --workspace --no-deps");
    let mut cmd = env.cargo();
    cmd.args(["doc", "--workspace", "--no-deps"]).env("RUSTDOCFLAGS", "-D warnings");
    setup::run_checked(&mut cmd)?;
    // Every crate packages for crates.io: versions on the path dependencies, metadata, the shipped model inside
    // the `lodo` package (no build of the packages: the workspace build above is the same code).
    eprintln!("xtask: cargo publish --workspace --dry-run --no-verify --allow-dirty");
    let mut cmd = env.cargo();
    cmd.args(["publish", "--workspace", "--dry-run", "--no-verify", "--allow-dirty", "--quiet"]);
    setup::run_checked(&mut cmd)?;
    eprintln!("xtask: all checks passed");
    Ok(())
}

/// The workspace root (xtask's parent folder).
pub(crate) fn workspace_root() -> PathBuf {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().map(PathBuf::from).unwrap_or(manifest)
}
