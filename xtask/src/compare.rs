//! `cargo xtask compare`: lodo's ICP methods beside the peer KISS-ICP, measured in one run on the same
//! sequences: the demo's simulated test drive (the KITTI-like sequence 12, or with `--test-drive classic` the
//! older sequence 10) and, when present, the real kitti-mini frames. Every
//! method is one recorded stage (wall time and peak memory, scan reading included), every trajectory goes
//! through the same `lodo eval`, and `compare.md` puts them in one table per dataset, methods as rows.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::peer::{KISS_ICP_LABEL, KissIcp};
use crate::pipeline::{SimSequence, TestDrive, build_lodo, simulate_stage};
use crate::report::{self, MethodCost};
use crate::setup;
use crate::stages::StageRunner;

/// lodo's methods in the comparison: (label, `lodo odometry` method, extra arguments).
const METHODS: [(&str, &str, &[&str]); 3] =
    [("icp-po2pl", "icp-po2pl", &[]), ("gicp", "gicp", &[]), ("hybrid", "hybrid", &[])];

/// One dataset of the comparison.
struct Dataset {
    name: &'static str,
    root: PathBuf,
    sequences: Vec<String>,
    /// Real KITTI scans (KISS-ICP gets its KITTI vertical-angle correction).
    real_kitti: bool,
    /// What the data is, for the section heading.
    note: String,
}

fn frames_of(root: &Path, sequence: &str) -> Result<usize> {
    let dir = root.join("sequences").join(sequence).join("velodyne");
    let entries = std::fs::read_dir(&dir).with_context(|| format!("listing {}", dir.display()))?;
    Ok(entries.filter_map(|e| e.ok()).filter(|e| e.path().extension().is_some_and(|x| x == "bin")).count())
}

/// Where the real kitti-mini frames are by default: `$LODO_KITTI_MINI`, else `../shared/data/kitti-mini` beside
/// the workspace.
pub(crate) fn default_kitti_mini() -> PathBuf {
    match std::env::var_os("LODO_KITTI_MINI") {
        Some(dir) => PathBuf::from(dir),
        None => crate::workspace_root().join("..").join("shared").join("data").join("kitti-mini"),
    }
}

/// `cargo xtask compare [--out DIR] [--frames N] [--test-drive kitti-like|classic] [--kitti-mini DIR |
/// --no-kitti-mini]`.
pub fn compare(args: &[String]) -> Result<()> {
    let mut out = crate::workspace_root().join("out").join("compare");
    let mut frames = None;
    let mut drive = TestDrive::KittiLike;
    let mut kitti_mini: Option<PathBuf> = Some(default_kitti_mini());
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = PathBuf::from(it.next().context("--out needs a folder")?),
            "--frames" => {
                frames = Some(it.next().context("--frames needs a number")?.parse().context("--frames")?);
            }
            "--test-drive" => drive = TestDrive::parse(it.next().context("--test-drive needs a name")?)?,
            "--kitti-mini" => {
                kitti_mini = Some(PathBuf::from(it.next().context("--kitti-mini needs a folder")?))
            }
            "--no-kitti-mini" => kitti_mini = None,
            other => bail!(
                "unknown compare argument `{other}` (takes: --out DIR, --frames N, --test-drive kitti-like|classic, \
                 --kitti-mini DIR, --no-kitti-mini)"
            ),
        }
    }
    let out = std::path::absolute(&out).with_context(|| format!("resolving {}", out.display()))?;
    let env = setup::setup()?;
    let lodo = build_lodo(&env)?;
    let peer = KissIcp::ensure()?;
    let mut stages = StageRunner::new(&out.join("stages"))?;

    let full = drive.sequence();
    let sim = SimSequence { frames: frames.unwrap_or(full.frames), ..full };
    let sim_root = out.join("data");
    simulate_stage(&mut stages, &env, &lodo, &sim_root, &sim)?;
    let mut datasets = vec![Dataset {
        name: "sim",
        root: sim_root,
        sequences: vec![sim.name()],
        real_kitti: false,
        note: format!("{} world, {} route, seed {}", sim.style, sim.route, sim.seed),
    }];
    match kitti_mini.filter(|d| d.join("sequences").is_dir()) {
        Some(root) => {
            datasets.push(Dataset {
                name: "kitti-mini",
                root,
                sequences: vec!["00".into(), "04".into()],
                real_kitti: true,
                note: "real KITTI scans, 10 frames each".into(),
            });
        }
        None => {
            eprintln!("xtask: compare: kitti-mini not found (--kitti-mini DIR or LODO_KITTI_MINI); sim only")
        }
    }
    let methods = METHODS;

    let mut sections = String::new();
    for ds in &datasets {
        let results = out.join("results").join(ds.name);
        let mut costs: Vec<MethodCost> = Vec::new();
        let n_frames: usize = ds.sequences.iter().map(|s| frames_of(&ds.root, s)).sum::<Result<usize>>()?;
        for (label, method, extra) in &methods {
            let dir = results.join(label);
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            let mut cost = MethodCost::new(label, n_frames);
            for seq in &ds.sequences {
                let mut cmd = env.command(&lodo);
                cmd.arg("odometry").arg("--kitti").arg(&ds.root).args([
                    "--sequence",
                    seq,
                    "--method",
                    method,
                ]);
                cmd.args(*extra).arg("--out").arg(dir.join(format!("{seq}.txt")));
                stages.run(&format!("{}-{label}-{seq}", ds.name), cmd)?;
                cost.add(stages.records.last());
            }
            costs.push(cost);
        }
        let dir = results.join(KISS_ICP_LABEL);
        let mut cost = MethodCost::new(KISS_ICP_LABEL, n_frames);
        for seq in &ds.sequences {
            let cmd = peer.command(&ds.root, seq, &dir.join(format!("{seq}.txt")), ds.real_kitti);
            stages.run(&format!("{}-{KISS_ICP_LABEL}-{seq}", ds.name), cmd)?;
            cost.add(stages.records.last());
        }
        costs.push(cost);

        let report_dir = out.join("report").join(ds.name);
        let mut cmd = env.command(&lodo);
        cmd.arg("eval").arg("--kitti").arg(&ds.root).arg("--sequences").arg(ds.sequences.join(","));
        for c in &costs {
            cmd.arg("--results").arg(results.join(&c.label)).arg("--label").arg(&c.label);
        }
        cmd.arg("--out").arg(&report_dir);
        let _ = std::fs::remove_file(out.join("stages").join(format!("eval-{}.done.json", ds.name)));
        stages.run(&format!("eval-{}", ds.name), cmd)?;
        let table = report::methods_table(&report_dir.join("metrics.json"), &costs)?;
        sections.push_str(&format!(
            "## {} (sequences {}, {n_frames} frames; {})\n\n{table}\n",
            ds.name,
            ds.sequences.join(", "),
            ds.note
        ));
    }
    let md = format!(
        "# lodo vs KISS-ICP {}\n\nMachine: {}. One run of `cargo xtask compare{}`; `{KISS_ICP_LABEL}` is the peer \
         (KISS-ICP {}, default configuration), the other rows are lodo's. frames/s = frames over the wall time \
         of the method's processes, start-up and scan reading included; peak memory = the largest process. \
         Drift plots (log scale) and trajectories: `report/<dataset>/plots/`.\n\n{sections}\n{}",
        crate::peer::KISS_ICP_VERSION,
        report::machine_description(),
        drive.flag(),
        crate::peer::KISS_ICP_VERSION,
        report::paper_reference_block(),
    );
    let path = out.join("compare.md");
    report::write_atomic(&path, &md)?;
    print!("{md}");
    eprintln!("xtask: compare finished: {}", path.display());
    Ok(())
}
