//! `cargo xtask viewer [--screenshot]`: lodo's Rerun recording, built and checked where the default build does
//! not go.
//!
//! 1. `cargo xtask setup --rerun`: the Rerun SDK for Python (`rerun-sdk`, the version of the Rust SDK) in the
//!    cache.
//! 2. `cargo clippy -p lodo-rerun --features sdk`: the recording code with the SDK, linted.
//! 3. `cargo test -p lodo-cli --features rerun --test viewer`: lodo with the viewer, a real run recorded and the
//!    recording read back with the Python SDK (`crates/lodo-cli/tests/read_rrd.py`). Building the Rerun SDK
//!    took 32 minutes on 2 cores (shared) the first time; even its check takes 6.5 min, which is why
//!    `cargo xtask test` (CI) does neither.
//! 4. `--screenshot`: a simulated drive run with `lodonet` and recorded, then rendered by the Rerun viewer of the
//!    same package, headless on the CPU (Mesa's lavapipe Vulkan driver, `mesa-vulkan-drivers`), into
//!    `docs/img/viewer.png`, the README's picture.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use crate::setup::{self, Env};

/// Where the screenshot goes, relative to the workspace root.
const SCREENSHOT: &str = "docs/img/viewer.png";

/// Run `cargo xtask viewer`.
pub fn run(rest: &[String]) -> Result<()> {
    let screenshot = match rest {
        [] => false,
        [flag] if flag == "--screenshot" => true,
        _ => bail!("usage: cargo xtask viewer [--screenshot]"),
    };
    let env = setup::setup_rerun()?;
    eprintln!("xtask: cargo clippy -p lodo-rerun --features sdk --all-targets -- -D warnings");
    let mut cmd = env.cargo();
    cmd.args(["clippy", "-p", "lodo-rerun", "--features", "sdk", "--all-targets", "--", "-D", "warnings"]);
    setup::run_checked(&mut cmd)?;
    eprintln!("xtask: cargo test -p lodo-cli --features rerun --test viewer");
    let mut cmd = env.cargo();
    cmd.args(["test", "-p", "lodo-cli", "--features", "rerun", "--test", "viewer"]);
    setup::run_checked(&mut cmd)?;
    if screenshot {
        render_screenshot(&env)?;
    }
    Ok(())
}

/// The `lodo` binary the test above built (the test profile, with the feature).
fn lodo_with_viewer() -> PathBuf {
    crate::pipeline::target_dir().join("debug").join("lodo")
}

fn render_screenshot(env: &Env) -> Result<()> {
    setup::ensure_debian_packages(&["mesa-vulkan-drivers"], true)?;
    let lodo = lodo_with_viewer();
    let work = tempfile_dir()?;
    let data = work.join("data");
    let rrd = work.join("run.rrd");
    setup::run_checked(
        env.command(&lodo)
            .args(["simulate", "--force", "--frames", "120", "--style", "suburban", "--route", "kitti-like"])
            .args(["--seed", "12", "--out"])
            .arg(&data),
    )?;
    setup::run_checked(
        env.command(&lodo)
            .args(["odometry", "--method", "lodonet", "--sequence", "00", "--kitti"])
            .arg(&data)
            .arg("--out")
            .arg(work.join("lodonet.txt"))
            .arg("--rerun")
            .arg(&rrd),
    )?;
    let pythonpath = env.rerun_pythonpath().context("the Rerun SDK for Python is not installed")?;
    let out = crate::workspace_root().join(SCREENSHOT);
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    eprintln!("xtask: rendering {} with the Rerun viewer (headless, software Vulkan)", out.display());
    let python = setup::find_python()?;
    setup::run_checked(
        env.command(python)
            .args(["-m", "rerun_cli", "--headless", "--window-size", "1600x900", "--screenshot-to"])
            .arg(&out)
            .arg(&rrd)
            .env("PYTHONPATH", &pythonpath)
            // No log notices drawn over the picture.
            .env("RUST_LOG", "error"),
    )?;
    // The viewer renders at twice the window size (HiDPI): half that, in a palette, is enough for the README.
    let shrink = "import sys\nfrom PIL import Image\nim = Image.open(sys.argv[1]).convert('RGB')\n\
                  im = im.resize((im.width // 2, im.height // 2), Image.LANCZOS)\n\
                  im.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(sys.argv[1], optimize=True)";
    setup::run_checked(
        env.command(setup::find_python()?).args(["-c", shrink]).arg(&out).env("PYTHONPATH", &pythonpath),
    )?;
    std::fs::remove_dir_all(&work).with_context(|| format!("removing {}", work.display()))?;
    eprintln!("xtask: wrote {}", out.display());
    Ok(())
}

/// A fresh folder under the system's temporary folder.
fn tempfile_dir() -> Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("lodo-xtask-viewer-{}", std::process::id()));
    if dir.exists() {
        std::fs::remove_dir_all(&dir).with_context(|| format!("removing {}", dir.display()))?;
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_viewer_command_refuses_unknown_arguments() {
        let err = super::run(&["--fast".to_string()]).unwrap_err().to_string();
        assert!(err.contains("cargo xtask viewer [--screenshot]"), "{err}");
    }
}
