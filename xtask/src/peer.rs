//! The peer method in lodo's own reports: KISS-ICP (PyPI `kiss-icp`, Vizzo et al.), installed with pip into the
//! per-machine cache (never into the system Python) and run by the driver script `xtask/peers/kiss_icp_kitti.py`
//! on the same KITTI-layout sequences as lodo's methods.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::setup;

/// The KISS-ICP release the comparison runs.
pub const KISS_ICP_VERSION: &str = "1.3.0";

/// Its label in reports (marked as a peer, not one of lodo's methods).
pub const KISS_ICP_LABEL: &str = "kiss-icp-peer";

const COMPLETE_MARKER: &str = ".lodo-complete";

/// KISS-ICP, installed and ready to run.
pub struct KissIcp {
    python: PathBuf,
    /// The pip `--target` folder (goes on PYTHONPATH).
    site: PathBuf,
}

/// The driver script in the repository.
fn driver() -> PathBuf {
    crate::workspace_root().join("xtask").join("peers").join("kiss_icp_kitti.py")
}

impl KissIcp {
    /// Find KISS-ICP in the cache, or install it there (`pip install --target CACHE/kiss-icp-VERSION`; into a
    /// temporary folder first, renamed when complete).
    pub fn ensure() -> Result<Self> {
        let python = setup::find_python()?;
        let cache = setup::cache_dir()?;
        let site = cache.join(format!("kiss-icp-{KISS_ICP_VERSION}"));
        if site.join(COMPLETE_MARKER).is_file() && site.join("kiss_icp").is_dir() {
            eprintln!("xtask: KISS-ICP {KISS_ICP_VERSION} present in {}", site.display());
            return Ok(Self { python, site });
        }
        let partial = cache.join(format!("kiss-icp-{KISS_ICP_VERSION}.partial"));
        if partial.exists() {
            std::fs::remove_dir_all(&partial).with_context(|| format!("removing {}", partial.display()))?;
        }
        std::fs::create_dir_all(&cache)
            .with_context(|| format!("creating cache folder {}", cache.display()))?;
        eprintln!("xtask: installing KISS-ICP {KISS_ICP_VERSION} (pip) into {}", site.display());
        setup::run_checked(
            Command::new(&python)
                .args(["-m", "pip", "install", "--disable-pip-version-check", "--quiet", "--target"])
                .arg(&partial)
                .arg(format!("kiss-icp=={KISS_ICP_VERSION}")),
        )
        .context("installing KISS-ICP with pip")?;
        std::fs::write(partial.join(COMPLETE_MARKER), format!("kiss-icp=={KISS_ICP_VERSION}\n"))?;
        if site.exists() {
            std::fs::remove_dir_all(&site).with_context(|| format!("removing stale {}", site.display()))?;
        }
        std::fs::rename(&partial, &site)
            .with_context(|| format!("renaming {} to {}", partial.display(), site.display()))?;
        let peer = Self { python, site };
        peer.check()?;
        Ok(peer)
    }

    /// KISS-ICP when it is already in the cache, without installing anything.
    pub fn installed() -> Option<Self> {
        let site = setup::cache_dir().ok()?.join(format!("kiss-icp-{KISS_ICP_VERSION}"));
        let ready = site.join(COMPLETE_MARKER).is_file() && site.join("kiss_icp").is_dir();
        ready.then(|| setup::find_python().ok().map(|python| Self { python, site })).flatten()
    }

    fn check(&self) -> Result<()> {
        let ok = Command::new(&self.python)
            .args(["-c", "import kiss_icp.kiss_icp, kiss_icp.config"])
            .env("PYTHONPATH", &self.site)
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if !ok {
            bail!("KISS-ICP was installed into {} but does not import", self.site.display());
        }
        Ok(())
    }

    /// The command that runs KISS-ICP on sequence `sequence` of `kitti` and writes its camera-frame trajectory to
    /// `out`; `real_kitti`: apply KISS-ICP's vertical-angle correction of real KITTI scans (as its KITTI loader
    /// does).
    pub fn command(&self, kitti: &Path, sequence: &str, out: &Path, real_kitti: bool) -> Command {
        let mut cmd = Command::new(&self.python);
        cmd.arg(driver()).arg("--kitti").arg(kitti).args(["--sequence", sequence]).arg("--out").arg(out);
        if real_kitti {
            cmd.arg("--correct-kitti-scan");
        }
        cmd.env("PYTHONPATH", &self.site);
        cmd
    }
}
