//! The pipeline commands: build `lodo` in release mode and drive its subcommands.

use std::path::PathBuf;

use anyhow::{Result, bail};

use crate::setup::{self, Env};

/// Build the `lodo` binary (release) and return its path.
pub fn build_lodo(env: &Env) -> Result<PathBuf> {
    eprintln!("xtask: cargo build --release -p lodo-cli");
    let mut cmd = env.cargo();
    cmd.args(["build", "--release", "--quiet", "-p", "lodo-cli"]);
    setup::run_checked(&mut cmd)?;
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate::workspace_root().join("target"));
    Ok(target.join("release").join("lodo"))
}

/// `cargo xtask demo`: the main job on built-in data.
pub fn demo(args: &[String]) -> Result<()> {
    if let Some(extra) = args.iter().find(|a| a.as_str() != "--quick") {
        bail!("unknown demo argument `{extra}` (takes: --quick)");
    }
    let env = setup::setup()?;
    let lodo = build_lodo(&env)?;
    let mut cmd = env.command(&lodo);
    cmd.args(["--help"]);
    setup::run_checked(&mut cmd)?;
    eprintln!("xtask: demo: only the KITTI reader exists so far; the simulated pipeline arrives with the next stages");
    Ok(())
}

/// `cargo xtask reproduce --kitti DIR`: the paper's protocol on real KITTI.
pub fn reproduce(_args: &[String]) -> Result<()> {
    bail!("`cargo xtask reproduce` is not built yet (issue 8); nothing was run")
}
