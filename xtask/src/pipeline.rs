//! The pipeline commands: build `lodo` in release mode and drive its subcommands as recorded stages.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use crate::peer::{KISS_ICP_LABEL, KissIcp};
use crate::report::{self, MethodCost};
use crate::setup::{self, Env};
use crate::stages::StageRunner;

/// The environment variable that picks which build of `lodo` the pipeline commands run: unset or `release` (the
/// default) builds the release binary; `test` builds what `cargo test --workspace` builds and runs its `lodo`
/// (the dev profile: dependencies optimised, lodo's own crates at opt-level 1). CI sets `test`: its smoke runs
/// are tiny, and the test step after them then reuses that build instead of CI compiling lodo twice.
pub const BUILD_ENV: &str = "LODO_XTASK_BUILD";

/// Build the `lodo` binary (release, or the test build under `LODO_XTASK_BUILD=test`) and return its path.
pub fn build_lodo(env: &Env) -> Result<PathBuf> {
    let test_build = wants_test_build(std::env::var_os(BUILD_ENV))?;
    let (args, profile): (&[&str], &str) = if test_build {
        (&["test", "--workspace", "--no-run"], "debug")
    } else {
        (&["build", "--release", "-p", "lodo-cli"], "release")
    };
    eprintln!("xtask: cargo {}", args.join(" "));
    let mut cmd = env.cargo();
    cmd.args(args);
    setup::run_checked(&mut cmd)?;
    Ok(target_dir().join(profile).join("lodo"))
}

/// Whether `LODO_XTASK_BUILD` (its value, if set) asks for the test build.
fn wants_test_build(value: Option<std::ffi::OsString>) -> Result<bool> {
    match value.as_ref().map(|v| v.to_str()) {
        None => Ok(false),
        Some(Some("release")) => Ok(false),
        Some(Some("test")) => Ok(true),
        Some(_) => bail!("{BUILD_ENV}={value:?}: expected `release` (the default) or `test`"),
    }
}

/// Cargo's target folder: `CARGO_TARGET_DIR`, else the workspace's `target/`.
pub fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate::workspace_root().join("target"))
}

/// A simulated sequence of the demo.
pub(crate) struct SimSequence {
    pub(crate) id: u32,
    pub(crate) style: &'static str,
    pub(crate) frames: usize,
    pub(crate) seed: u64,
    /// `lodo simulate --route`: `random-walk` (the simulator's default) or `kitti-like`.
    pub(crate) route: &'static str,
}

/// The held-out test drive of `cargo xtask demo` and `cargo xtask compare`.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(crate) enum TestDrive {
    /// The default: sequence 12, a KITTI-like drive ([`KITTI_LIKE_TEST_SEQUENCE`]).
    KittiLike,
    /// `--test-drive classic`: the demo's test sequence before it, sequence 10 ([`CLASSIC_TEST_SEQUENCE`]).
    Classic,
}

impl TestDrive {
    /// Parse `kitti-like` or `classic`.
    pub(crate) fn parse(text: &str) -> Result<Self> {
        match text {
            "kitti-like" => Ok(TestDrive::KittiLike),
            "classic" => Ok(TestDrive::Classic),
            other => bail!("unknown test drive `{other}` (expected kitti-like or classic)"),
        }
    }

    /// The full-size test sequence.
    pub(crate) fn sequence(self) -> SimSequence {
        match self {
            TestDrive::KittiLike => KITTI_LIKE_TEST_SEQUENCE,
            TestDrive::Classic => CLASSIC_TEST_SEQUENCE,
        }
    }

    /// The flag that selects it (empty for the default).
    pub(crate) fn flag(self) -> &'static str {
        match self {
            TestDrive::KittiLike => "",
            TestDrive::Classic => " --test-drive classic",
        }
    }
}

/// The held-out test drive since issue #14: sequence 12, a KITTI-like drive through a suburban world (seed 16,
/// `lodo simulate --route kitti-like`, 2700 frames = 4.5 min at 10 Hz): 2.15 km from rest, 11 turns (7 left, 4
/// right), 3 stops, and back through its start after 1.45 km (see docs/simulation.md).
pub(crate) const KITTI_LIKE_TEST_SEQUENCE: SimSequence =
    SimSequence { id: 12, style: "suburban", frames: 2700, seed: 16, route: "kitti-like" };

/// The demo's test sequence before issue #14, kept reproducible (`--test-drive classic`): sequence 10 (suburban
/// world, seed 10, random walk, 1600 frames, about 1.3 km with one 90° turn).
pub(crate) const CLASSIC_TEST_SEQUENCE: SimSequence =
    SimSequence { id: 10, style: "suburban", frames: 1600, seed: 10, route: "random-walk" };

/// Simulate `s` into `data` as stage `simulate-XX`.
pub(crate) fn simulate_stage(
    stages: &mut StageRunner,
    env: &Env,
    lodo: &std::path::Path,
    data: &std::path::Path,
    s: &SimSequence,
) -> Result<()> {
    let mut cmd = env.command(lodo);
    cmd.arg("simulate").arg("--out").arg(data);
    cmd.args(["--sequences", "1", "--first-sequence-id", &s.id.to_string()]);
    cmd.args([
        "--frames",
        &s.frames.to_string(),
        "--seed",
        &s.seed.to_string(),
        "--style",
        s.style,
        "--force",
    ]);
    // Only a non-default route is passed, so the older sequences' commands stay what they were.
    if s.route != "random-walk" {
        cmd.args(["--route", s.route]);
    }
    stages.run(&format!("simulate-{}", s.name()), cmd)
}

/// How much the demo does.
#[derive(Clone, Copy, PartialEq, Eq)]
enum DemoSize {
    /// The default: 15 minutes of training, the full test drive (KITTI-like: 2700 frames, 2.15 km).
    Full,
    /// `--quick`: 3 minutes of training, the test drive cut to 1100 frames (about 1 km).
    Quick,
    /// `--tiny`: a smoke test of every stage in a few minutes (CI runs it); its figures mean nothing.
    Tiny,
}

impl DemoSize {
    fn flag(self) -> &'static str {
        match self {
            DemoSize::Full => "",
            DemoSize::Quick => " --quick",
            DemoSize::Tiny => " --tiny",
        }
    }
}

impl SimSequence {
    pub(crate) fn name(&self) -> String {
        format!("{:02}", self.id)
    }
}

/// What the demo runs; `--quick` and `--tiny` shrink it.
struct DemoPlan {
    out: PathBuf,
    train: Vec<SimSequence>,
    val: SimSequence,
    test: SimSequence,
    train_minutes: f64,
}

impl DemoPlan {
    fn new(size: DemoSize, drive: TestDrive, out: PathBuf) -> Self {
        // Training and validation worlds are urban and open road; the test world is the suburban style, which no
        // training sequence uses, so the figures measure transfer to an unseen kind of scene (its speeds lie
        // between the two training styles': a PointNet regressor interpolates motions, it does not extrapolate).
        let full = drive.sequence();
        let (train_frames, val_frames, test_frames, minutes) = match size {
            DemoSize::Full => (700, 250, full.frames, 15.0),
            DemoSize::Quick => (250, 120, 1100, 3.0),
            DemoSize::Tiny => (30, 20, 30, 0.3),
        };
        let train = vec![
            SimSequence { id: 0, style: "urban", frames: train_frames, seed: 1, route: "random-walk" },
            SimSequence { id: 1, style: "highway", frames: train_frames, seed: 2, route: "random-walk" },
            SimSequence { id: 2, style: "urban", frames: train_frames, seed: 3, route: "random-walk" },
        ];
        let val = SimSequence { id: 3, style: "highway", frames: val_frames, seed: 4, route: "random-walk" };
        let test = SimSequence { frames: test_frames, ..full };
        Self { out, train, val, test, train_minutes: minutes }
    }

    fn all(&self) -> impl Iterator<Item = &SimSequence> {
        self.train.iter().chain(std::iter::once(&self.val)).chain(std::iter::once(&self.test))
    }
}

/// The methods the demo compares on the test sequence, as (report label, `lodo odometry --method`): every
/// method, LodoNet twice — the model the demo trains in its own budget (`lodonet`, `lodonet-kabsch`) and the
/// model shipped in `crates/lodo/models/lodonet-sim` (`lodonet-shipped`, `lodonet-kabsch-shipped`: no `--model`) — and the
/// sensorless constant-velocity baseline (`cv-prior`, the mean training motion) last.
pub const DEMO_METHODS: [(&str, &str); 11] = [
    ("lodonet", "lodonet"),
    ("lodonet-kabsch", "lodonet-kabsch"),
    ("lodonet-shipped", "lodonet"),
    ("lodonet-kabsch-shipped", "lodonet-kabsch"),
    ("mkp-ransac", "mkp-ransac"),
    ("linearized", "linearized"),
    ("icp-po2po", "icp-po2po"),
    ("icp-po2pl", "icp-po2pl"),
    ("gicp", "gicp"),
    ("hybrid", "hybrid"),
    ("cv-prior", "cv-prior"),
];

/// `cargo xtask demo [--quick|--tiny] [--test-drive kitti-like|classic] [--out DIR]`: the main job on built-in
/// simulated data.
pub fn demo(args: &[String]) -> Result<()> {
    let mut size = DemoSize::Full;
    let mut drive = TestDrive::KittiLike;
    let mut out = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--quick" => size = DemoSize::Quick,
            "--tiny" => size = DemoSize::Tiny,
            "--out" => out = Some(PathBuf::from(it.next().context("--out needs a folder")?)),
            "--test-drive" => drive = TestDrive::parse(it.next().context("--test-drive needs a name")?)?,
            other => bail!(
                "unknown demo argument `{other}` (takes: --quick, --tiny, --test-drive kitti-like|classic, --out DIR)"
            ),
        }
    }
    let default_name = match size {
        DemoSize::Full => "demo",
        DemoSize::Quick => "demo-quick",
        DemoSize::Tiny => "demo-tiny",
    };
    let out = out.unwrap_or_else(|| crate::workspace_root().join("out").join(default_name));
    // The stages run in the workspace root: make a relative --out mean what it meant where the user typed it.
    let out = std::path::absolute(&out).with_context(|| format!("resolving {}", out.display()))?;
    let plan = DemoPlan::new(size, drive, out);
    let env = setup::setup()?;
    let lodo = build_lodo(&env)?;
    let data = plan.out.join("data");
    let cache = plan.out.join("cache");
    let run_dir = plan.out.join("model");
    let results = plan.out.join("results");
    let report_dir = plan.out.join("report");
    let mut stages = StageRunner::new(&plan.out.join("stages"))?;

    for s in plan.all() {
        simulate_stage(&mut stages, &env, &lodo, &data, s)?;
    }

    let train_ids: Vec<String> = plan.train.iter().map(SimSequence::name).collect();
    // The MKPs slide on steep surfaces (`lodo preprocess --vertical-slide`), as the shipped model's corpus does
    // (`cargo xtask pretrain`): the slide takes the MKPs' ring-snapping pitch bias out before the networks see it,
    // the trained model records it, and `lodo odometry --method lodonet` then slides at inference too.
    let mut cmd = env.command(&lodo);
    cmd.arg("preprocess").arg("--kitti").arg(&data).arg("--sequences");
    cmd.arg([train_ids.clone(), vec![plan.val.name()]].concat().join(",")).arg("--out").arg(&cache);
    cmd.arg("--vertical-slide");
    stages.run("preprocess", cmd)?;

    let mut cmd = env.command(&lodo);
    cmd.arg("train")
        .arg("--data")
        .arg(&cache)
        .arg("--train")
        .arg(train_ids.join(","))
        .arg("--val")
        .arg(plan.val.name());
    cmd.arg("--out").arg(&run_dir).arg("--minutes").arg(plan.train_minutes.to_string());
    stages.run("train", cmd)?;

    for (label, method) in DEMO_METHODS {
        let method_dir = results.join(label);
        std::fs::create_dir_all(&method_dir)?;
        let mut cmd = env.command(&lodo);
        cmd.arg("odometry").arg("--kitti").arg(&data).arg("--sequence").arg(plan.test.name());
        cmd.arg("--method")
            .arg(method)
            .arg("--out")
            .arg(method_dir.join(format!("{}.txt", plan.test.name())));
        if method.starts_with("lodonet") && !label.ends_with("-shipped") {
            cmd.arg("--model").arg(&run_dir);
        }
        if method == "cv-prior" {
            cmd.arg("--prior-sequences").arg(train_ids.join(","));
        }
        stages.run(&format!("odometry-{label}"), cmd)?;
    }

    // The peer, KISS-ICP, when it can be installed (`--tiny`: only when it already is, so CI never needs it).
    let peer = if size == DemoSize::Tiny {
        KissIcp::installed().ok_or_else(|| anyhow::anyhow!("not installed (--tiny installs nothing)"))
    } else {
        KissIcp::ensure()
    };
    let mut labels: Vec<&str> = DEMO_METHODS.iter().map(|(label, _)| *label).collect();
    match peer {
        Ok(peer) => {
            let dir = results.join(KISS_ICP_LABEL);
            let cmd =
                peer.command(&data, &plan.test.name(), &dir.join(format!("{}.txt", plan.test.name())), false);
            stages.run(&format!("odometry-{KISS_ICP_LABEL}"), cmd)?;
            labels.push(KISS_ICP_LABEL);
        }
        Err(err) => eprintln!("xtask: demo: skipping the peer KISS-ICP: {err:#}"),
    }

    let mut cmd = env.command(&lodo);
    cmd.arg("eval").arg("--kitti").arg(&data).arg("--sequences").arg(plan.test.name());
    for label in &labels {
        cmd.arg("--results").arg(results.join(label)).arg("--label").arg(label);
    }
    cmd.arg("--out").arg(&report_dir);
    // Evaluation is cheap and its inputs may have changed: always rerun it.
    let _ = std::fs::remove_file(plan.out.join("stages").join("eval.done.json"));
    stages.run("eval", cmd)?;

    let seeds: Vec<String> = plan
        .all()
        .map(|s| {
            format!("sequence {} ({}, {}, {} frames): seed {}", s.name(), s.style, s.route, s.frames, s.seed)
        })
        .collect();
    let costs: Vec<MethodCost> = labels
        .iter()
        .map(|m| {
            let mut cost = MethodCost::new(m, plan.test.frames);
            cost.add(stages.records.iter().find(|r| r.name == format!("odometry-{m}")));
            cost
        })
        .collect();
    let flags = format!("{}{}", size.flag(), drive.flag());
    let page = report::write_demo_report(&report_dir, &stages.records, &costs, &seeds, &flags)?;
    let snippet = crate::readme::write_snippet(&report_dir, &costs, &flags)?;
    eprintln!("xtask: README table: {} (adopt it with `cargo xtask readme`)", snippet.display());
    eprintln!("xtask: demo finished; report: {}", page.display());
    println!("{}", page.display());
    Ok(())
}

/// `cargo xtask reproduce --kitti DIR`: the paper's protocol on real KITTI (see [`crate::reproduce`]).
pub fn reproduce(args: &[String]) -> Result<()> {
    crate::reproduce::run(args)
}

#[cfg(test)]
mod tests {
    use super::wants_test_build;

    #[test]
    fn the_build_variable_takes_release_or_test_and_refuses_anything_else() {
        assert!(!wants_test_build(None).unwrap());
        assert!(!wants_test_build(Some("release".into())).unwrap());
        assert!(wants_test_build(Some("test".into())).unwrap());
        let err = wants_test_build(Some("debug".into())).unwrap_err().to_string();
        assert!(err.contains("LODO_XTASK_BUILD") && err.contains("`test`"), "{err}");
    }
}
