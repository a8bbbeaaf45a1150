//! `cargo xtask setup`: install what is missing, quickly and idempotently.
//!
//! * Debian packages `libopencv-dev clang libclang-dev` (for the `opencv` crate) and the font packages the plots
//!   need (`pkg-config libfontconfig1-dev fonts-dejavu-core`), with `apt-get` when running as
//!   root; otherwise the exact command to run is printed and setup fails.
//! * libtorch 2.15.0 (for the `tch` crate) from PyPI's `torch==2.15.0` wheel, installed with `pip --target` into a
//!   per-machine cache folder (`$LODO_CACHE_DIR`, else `$XDG_CACHE_HOME/lodo`, else `~/.cache/lodo`), never into the
//!   clone. Only the CPU libraries and the two small CUDA runtime libraries `libtorch_cpu` links against are
//!   installed (1.3 GB instead of 5 GB). A user who already has a libtorch points `LIBTORCH` at it and nothing is
//!   downloaded.
//! * For the interop tests, `plyfile` and numpy (pip `--target`, 40 MB, into the same cache), whose folder
//!   `cargo xtask env` exports as `LODO_INTEROP_PYTHONPATH`: the tests read lodo's maps with the tool users do.
//! * Only with `cargo xtask setup --rerun` (and `cargo xtask viewer`, which needs it): the Rerun SDK for Python,
//!   `rerun-sdk` (pip `--target`, 740 MB with pyarrow, into the same cache; its viewer renders the README's
//!   screenshot), exported as `LODO_RERUN_PYTHONPATH` once installed: the viewer test reads lodo's recordings
//!   back with it.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context, Result, bail};

/// `libopencv-dev clang libclang-dev` for the `opencv` crate; `pkg-config libfontconfig1-dev fonts-dejavu-core` for
/// the plots (plotters renders text with a system TrueType font found through fontconfig).
const DEBIAN_PACKAGES: [&str; 6] =
    ["libopencv-dev", "clang", "libclang-dev", "pkg-config", "libfontconfig1-dev", "fonts-dejavu-core"];
const TORCH_VERSION: &str = "2.15.0";
/// What pip installs: the torch wheel without its dependency set, plus the two CUDA libraries that
/// `libtorch_cpu.so` needs at load time even on a CPU-only machine.
const PIP_PACKAGES: [&str; 3] =
    ["torch==2.15.0", "nvidia-cuda-runtime==13.2.86", "nvidia-cuda-cupti==13.2.86"];
const COMPLETE_MARKER: &str = ".lodo-complete";
/// Python packages the interop tests read lodo's output with (`plyfile` reads the maps `lodo odometry
/// --map-out` writes), installed with `pip --target` into the cache once per machine; its dependency numpy too.
const INTEROP_PIP_PACKAGES: [&str; 2] = ["plyfile==1.1.5", "numpy==2.4.6"];
/// Where the tests find them: exported by `cargo xtask env`, set by every command xtask runs.
pub const INTEROP_PYTHONPATH_VAR: &str = "LODO_INTEROP_PYTHONPATH";
/// The Rerun SDK for Python, the version of the Rust SDK behind lodo-cli's `rerun` feature (a recording reads
/// back with the SDK of its own version).
const RERUN_PIP_PACKAGES: [&str; 1] = ["rerun-sdk==0.36.3"];
/// Where the viewer test finds it, once installed.
pub const RERUN_PYTHONPATH_VAR: &str = "LODO_RERUN_PYTHONPATH";

/// The environment every cargo and lodo command needs once setup has run.
pub struct Env {
    /// The libtorch folder (`include/`, `lib/`), handed to `torch-sys` as `LIBTORCH`.
    pub libtorch: PathBuf,
    /// Folders with shared libraries needed at run time (libtorch's `lib/`, the CUDA runtime stubs).
    pub library_path: Vec<PathBuf>,
    /// The folder of the interop tests' Python packages ([`INTEROP_PIP_PACKAGES`]), for `PYTHONPATH`.
    pub interop_pythonpath: Option<PathBuf>,
    /// The folder of the Rerun SDK for Python ([`RERUN_PIP_PACKAGES`]), where installed.
    pub rerun_pythonpath: Option<PathBuf>,
}

impl Env {
    fn ld_library_path(&self) -> OsString {
        let mut parts: Vec<PathBuf> = self.library_path.clone();
        if let Some(existing) = std::env::var_os("LD_LIBRARY_PATH") {
            // `cargo run` prepends its own target and toolchain folders for xtask itself: not the user's setting.
            let target = crate::workspace_root().join("target");
            for p in std::env::split_paths(&existing) {
                let cargo_added =
                    p.starts_with(&target) || p.to_string_lossy().contains("/.rustup/toolchains/");
                if !cargo_added && !parts.contains(&p) {
                    parts.push(p);
                }
            }
        }
        std::env::join_paths(parts).unwrap_or_default()
    }

    /// `export` lines for `eval "$(cargo xtask env)"`.
    pub fn shell_exports(&self) -> String {
        let mut exports = format!(
            "export LIBTORCH='{}'\nexport LIBTORCH_BYPASS_VERSION_CHECK=1\nexport LD_LIBRARY_PATH='{}'\n",
            self.libtorch.display(),
            self.ld_library_path().to_string_lossy()
        );
        for (var, path) in self.pythonpaths() {
            exports += &format!("export {var}='{}'\n", path.to_string_lossy());
        }
        exports
    }

    /// A command with this environment applied.
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut cmd = Command::new(program);
        cmd.env("LIBTORCH", &self.libtorch)
            .env("LIBTORCH_BYPASS_VERSION_CHECK", "1")
            .env_remove("LIBTORCH_USE_PYTORCH")
            .env("LD_LIBRARY_PATH", self.ld_library_path())
            .current_dir(crate::workspace_root());
        for (var, path) in self.pythonpaths() {
            cmd.env(var, path);
        }
        cmd
    }

    /// The `PYTHONPATH`s of the Python packages installed, with the variables the tests read them from.
    fn pythonpaths(&self) -> Vec<(&'static str, OsString)> {
        let mut paths = Vec::new();
        if let Some(p) = &self.interop_pythonpath {
            paths.push((INTEROP_PYTHONPATH_VAR, p.clone().into_os_string()));
        }
        if let Some(p) = &self.rerun_pythonpath {
            // The wheel puts its packages one folder down and adds that folder with a `.pth` file, which Python
            // reads only in site folders, not on `PYTHONPATH`.
            let joined = std::env::join_paths([p.clone(), p.join("rerun_sdk")]).unwrap_or_default();
            paths.push((RERUN_PYTHONPATH_VAR, joined));
        }
        paths
    }

    /// The Rerun SDK for Python's `PYTHONPATH`, where installed.
    pub fn rerun_pythonpath(&self) -> Option<OsString> {
        self.pythonpaths().into_iter().find(|(var, _)| *var == RERUN_PYTHONPATH_VAR).map(|(_, p)| p)
    }

    /// `cargo` with this environment applied.
    pub fn cargo(&self) -> Command {
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        self.command(cargo)
    }
}

/// Run a command, inheriting stdio; fail with the command line if it fails.
pub fn run_checked(cmd: &mut Command) -> Result<()> {
    let status = cmd.status().with_context(|| format!("could not start {cmd:?}"))?;
    if !status.success() {
        bail!("{} failed ({status})", crate::stages::describe(cmd));
    }
    Ok(())
}

/// Install what is missing and report what is there.
pub fn setup() -> Result<Env> {
    setup_with(true)
}

/// Like [`setup`], but prints nothing on success (for `cargo xtask env`, whose stdout is eval'd).
pub fn setup_quiet() -> Result<Env> {
    setup_with(false)
}

/// [`setup`], then the Rerun SDK for Python (`cargo xtask setup --rerun`).
pub fn setup_rerun() -> Result<Env> {
    let mut env = setup()?;
    env.rerun_pythonpath = Some(ensure_pip_packages("rerun", "the viewer test", &RERUN_PIP_PACKAGES, true)?);
    Ok(env)
}

fn setup_with(verbose: bool) -> Result<Env> {
    ensure_debian_packages(&DEBIAN_PACKAGES, verbose)?;
    let mut env = ensure_libtorch(verbose)?;
    env.interop_pythonpath =
        Some(ensure_pip_packages("interop", "the interop tests", &INTEROP_PIP_PACKAGES, verbose)?);
    // Installed only on request (`setup --rerun`), then used wherever it is.
    let rerun = pip_folder("rerun", &RERUN_PIP_PACKAGES)?;
    env.rerun_pythonpath = rerun.join(COMPLETE_MARKER).is_file().then_some(rerun);
    if verbose {
        eprintln!("xtask: setup complete (libtorch at {})", env.libtorch.display());
    }
    Ok(env)
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

fn missing_debian_packages<'a>(packages: &[&'a str]) -> Result<Vec<&'a str>> {
    let mut missing = Vec::new();
    for &pkg in packages {
        let out = Command::new("dpkg-query")
            .args(["-W", "-f=${db:Status-Abbrev}", pkg])
            .stderr(Stdio::null())
            .output();
        let installed = match out {
            Ok(o) => o.status.success() && String::from_utf8_lossy(&o.stdout).starts_with("ii"),
            Err(err) => bail!(
                "cannot run dpkg-query to check for {pkg} ({err}); lodo's setup supports Debian/Ubuntu: install {} yourself",
                packages.join(" ")
            ),
        };
        if !installed {
            missing.push(pkg);
        }
    }
    Ok(missing)
}

/// Install the Debian `packages` that are missing (as root; otherwise fail with the command to run).
pub fn ensure_debian_packages(packages: &[&str], verbose: bool) -> Result<()> {
    let missing = missing_debian_packages(packages)?;
    if missing.is_empty() {
        if verbose {
            eprintln!("xtask: Debian packages present: {}", packages.join(" "));
        }
        return Ok(());
    }
    let list = missing.join(" ");
    if !is_root() {
        bail!(
            "missing Debian packages: {list}\n  run:  sudo apt-get update && sudo apt-get install -y {list}\n  then run `cargo xtask setup` again"
        );
    }
    eprintln!("xtask: installing Debian packages: {list}");
    run_checked(Command::new("apt-get").args(["update", "-qq"]))?;
    run_checked(
        Command::new("apt-get")
            .env("DEBIAN_FRONTEND", "noninteractive")
            .args(["install", "-y", "-qq", "--no-install-recommends"])
            .args(&missing),
    )?;
    let still = missing_debian_packages(packages)?;
    if !still.is_empty() {
        bail!("apt-get finished but {} is still not installed", still.join(" "));
    }
    Ok(())
}

/// The per-machine cache folder.
pub fn cache_dir() -> Result<PathBuf> {
    if let Some(dir) = std::env::var_os("LODO_CACHE_DIR") {
        return Ok(PathBuf::from(dir));
    }
    if let Some(dir) = std::env::var_os("XDG_CACHE_HOME") {
        return Ok(PathBuf::from(dir).join("lodo"));
    }
    match std::env::var_os("HOME") {
        Some(home) => Ok(PathBuf::from(home).join(".cache").join("lodo")),
        None => bail!("neither LODO_CACHE_DIR, XDG_CACHE_HOME nor HOME is set: cannot choose a cache folder"),
    }
}

fn is_libtorch(dir: &Path) -> bool {
    dir.join("lib").join("libtorch_cpu.so").is_file() && dir.join("include").is_dir()
}

fn ensure_libtorch(verbose: bool) -> Result<Env> {
    if let Some(user) = std::env::var_os("LIBTORCH") {
        let user = PathBuf::from(user);
        if !is_libtorch(&user) {
            bail!(
                "LIBTORCH is set to {} but that folder has no lib/libtorch_cpu.so and include/; unset LIBTORCH to let setup install libtorch {TORCH_VERSION}",
                user.display()
            );
        }
        if verbose {
            eprintln!("xtask: using LIBTORCH={}", user.display());
        }
        return Ok(Env {
            library_path: vec![user.join("lib")],
            libtorch: user,
            interop_pythonpath: None,
            rerun_pythonpath: None,
        });
    }
    let cache = cache_dir()?;
    let install = cache.join(format!("torch-{TORCH_VERSION}"));
    let env = env_for_install(&install);
    if install.join(COMPLETE_MARKER).is_file() && is_libtorch(&env.libtorch) {
        if verbose {
            eprintln!("xtask: libtorch {TORCH_VERSION} present in {}", install.display());
        }
        return Ok(env);
    }
    eprintln!(
        "xtask: installing libtorch {TORCH_VERSION} (pip: {}) into {} — about 1.3 GB, once per machine",
        PIP_PACKAGES.join(" "),
        install.display()
    );
    pip_install_into(&install, &["--no-deps"], &PIP_PACKAGES).context("installing libtorch with pip")?;
    let env = env_for_install(&install);
    if !is_libtorch(&env.libtorch) {
        bail!(
            "pip installed torch into {} but {} has no libtorch_cpu.so",
            install.display(),
            env.libtorch.display()
        );
    }
    Ok(env)
}

fn env_for_install(install: &Path) -> Env {
    let libtorch = install.join("torch");
    let mut library_path = vec![libtorch.join("lib")];
    // The CUDA runtime libraries libtorch_cpu.so is linked against (nvidia/cu13/lib for CUDA 13 wheels).
    if let Ok(entries) = std::fs::read_dir(install.join("nvidia")) {
        let mut dirs: Vec<PathBuf> =
            entries.filter_map(|e| e.ok()).map(|e| e.path().join("lib")).filter(|p| p.is_dir()).collect();
        dirs.sort();
        library_path.extend(dirs);
    }
    Env { libtorch, library_path, interop_pythonpath: None, rerun_pythonpath: None }
}

/// The cache folder of a set of pinned Python packages: `py-KIND-NAME-VERSION-…`.
fn pip_folder(kind: &str, packages: &[&str]) -> Result<PathBuf> {
    let tag = packages.join("-").replace("==", "-");
    Ok(cache_dir()?.join(format!("py-{kind}-{tag}")))
}

/// Python packages for the tests in the cache (installed once: a temporary folder, renamed when complete).
fn ensure_pip_packages(kind: &str, purpose: &str, packages: &[&str], verbose: bool) -> Result<PathBuf> {
    let install = pip_folder(kind, packages)?;
    if install.join(COMPLETE_MARKER).is_file() {
        return Ok(install);
    }
    if verbose {
        eprintln!("xtask: installing {} (pip) into {} for {purpose}", packages.join(" "), install.display());
    }
    pip_install_into(&install, &["--quiet", "--root-user-action=ignore"], packages)
        .with_context(|| format!("installing the Python packages of {purpose} with pip"))?;
    Ok(install)
}

/// `pip install --target` of `packages` into the cache folder `install`: into `install.partial` first, marked
/// complete and renamed when pip succeeds, so an interrupted download never looks complete (a stale `install`
/// without its marker is replaced).
fn pip_install_into(install: &Path, pip_args: &[&str], packages: &[&str]) -> Result<()> {
    let name = install.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let partial = install.with_file_name(format!("{name}.partial"));
    if partial.exists() {
        std::fs::remove_dir_all(&partial).with_context(|| format!("removing {}", partial.display()))?;
    }
    if let Some(cache) = install.parent() {
        std::fs::create_dir_all(cache)
            .with_context(|| format!("creating cache folder {}", cache.display()))?;
    }
    let python = find_python()?;
    run_checked(
        Command::new(&python)
            .args(["-m", "pip", "install", "--disable-pip-version-check"])
            .args(pip_args)
            .arg("--target")
            .arg(&partial)
            .args(packages),
    )?;
    std::fs::write(partial.join(COMPLETE_MARKER), packages.join("\n") + "\n")?;
    if install.exists() {
        std::fs::remove_dir_all(install).with_context(|| format!("removing stale {}", install.display()))?;
    }
    std::fs::rename(&partial, install)
        .with_context(|| format!("renaming {} to {}", partial.display(), install.display()))
}

pub(crate) fn find_python() -> Result<PathBuf> {
    for candidate in ["python3", "python"] {
        let ok = Command::new(candidate)
            .args(["-m", "pip", "--version"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if ok {
            return Ok(PathBuf::from(candidate));
        }
    }
    bail!(
        "no python3 with pip found: install it (Debian: apt-get install -y python3-pip) or point LIBTORCH at a libtorch {TORCH_VERSION}"
    )
}
