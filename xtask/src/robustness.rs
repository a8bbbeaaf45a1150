//! `cargo xtask robustness`: large motion, dropped frames and fast turns, every method and the peer KISS-ICP
//! side by side in one run. Suites (each a KITTI-layout dataset, so every method and the peer read the same
//! scans):
//! - `sim-k1`, `sim-k2`, `sim-k3`, `sim-k5`: a fresh simulated drive (a seed no training sequence uses,
//!   suburban, the KITTI-like route from rest) with every k-th scan kept;
//! - `sim-drops30`: the same drive with 30 % of its scans dropped at random (true times and poses kept);
//! - `handheld`, `aggressive`, `fast-road`: simulated platforms (`lodo simulate --platform`: a walker turning
//!   up to 88°/s with pitch and roll; a car cornering at up to 60°/s; a car at up to 4.9 m per scan);
//! - `handheld-wide`: the walker with a 128-beam sensor over ±45°, every 5th scan kept (a recording saved at
//!   2 Hz, up to 37° a pair); the range-image methods fit the sensor from the scans (`--sensor auto`);
//! - `kitti-mini-k1`, `kitti-mini-k2`, `kitti-mini-k3`: the real kitti-mini frames (sequences 00 and 04) with
//!   every k-th scan kept, when they are there.
//!
//! A kept-scan dataset is a folder of links to the source scans with the kept lines of `times.txt` and of the
//! ground truth, and `calib.txt` copied. Every method is one recorded stage (wall time, peak memory); one
//! `lodo eval` per suite gives per-pair mean / median error, lost pairs (more than 20 cm or 2° off), t_rel and
//! the plot of error against the motion of each pair (`report/<suite>/plots/error_vs_motion.png`).
//! `robustness.md` has one table per suite, methods as rows.

use std::ffi::OsStr;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::peer::{KISS_ICP_LABEL, KissIcp};
use crate::pipeline::{SimSequence, build_lodo, simulate_stage};
use crate::report::{self, MethodCost};
use crate::setup::{self, Env};
use crate::stages::StageRunner;

/// lodo's methods in the suites by default.
const DEFAULT_METHODS: [&str; 5] = ["icp-po2pl", "gicp", "hybrid", "mkp-ransac", "lodonet"];

/// The fresh simulated drive: sequence 21, a seed no training sequence of the demo or the shipped model uses.
const DRIVE: SimSequence =
    SimSequence { id: 21, style: "suburban", frames: 600, seed: 2031, route: "kitti-like" };

/// The platform suites (`lodo simulate --platform`): (suite and platform, world style, sequence id, seed, what
/// it is).
const PLATFORMS: [(&str, &str, u32, u64, &str); 3] = [
    (
        "handheld",
        "urban",
        22,
        2032,
        "a handheld sensor walking an urban world (yaw up to 88°/s, pitch and roll)",
    ),
    ("aggressive", "suburban", 24, 2034, "an aggressive car (corners up to 60°/s, slaloms, hard braking)"),
    ("fast-road", "highway", 25, 2035, "a fast road (25–49 m/s, up to 4.9 m per scan)"),
];

/// The wide-field handheld suite: the handheld platform with a 128-beam sensor over ±45° (the sensor file in the
/// repository), every [`WIDE_KEEP_EVERY`]th scan kept, as a handheld recording saved at 2 Hz; sequence id, seed.
const WIDE_HANDHELD: (&str, u32, u64) = ("handheld-wide", 26, 2036);
/// Of the wide-field handheld drive's 10 Hz scans, every this many is kept (2 Hz keyframes, up to 37° a pair).
const WIDE_KEEP_EVERY: usize = 5;
/// The wide-field sensor's file, from the workspace root.
const WIDE_SENSOR: &str = "crates/lodo-sim/sensors/wide128.json";

/// lodo's methods that run the range-image front end: on a suite with its own sensor they get `--sensor auto`
/// (fitted to the scans, as `--scans` does), the ICP methods need none.
const FRONT_END_METHODS: [&str; 5] = ["hybrid", "mkp-ransac", "linearized", "lodonet", "lodonet-kabsch"];

/// A simulated drive of one platform (`lodo simulate --platform`).
struct PlatformDrive<'a> {
    platform: &'a str,
    style: &'a str,
    id: u32,
    seed: u64,
    frames: usize,
}

/// The stage `simulate-{name}`: one sequence of `drive` into `root`, with `extra` arguments (another sensor, no
/// labels).
fn simulate_platform(
    stages: &mut StageRunner,
    env: &Env,
    lodo: &Path,
    root: &Path,
    name: &str,
    drive: &PlatformDrive<'_>,
    extra: &[&OsStr],
) -> Result<()> {
    let mut cmd = env.command(lodo);
    cmd.arg("simulate").arg("--out").arg(root);
    cmd.args(["--sequences", "1", "--first-sequence-id", &drive.id.to_string()]);
    cmd.args(["--frames", &drive.frames.to_string(), "--seed", &drive.seed.to_string()]);
    cmd.args(["--style", drive.style, "--platform", drive.platform, "--force"]);
    cmd.args(extra);
    stages.run(&format!("simulate-{name}"), cmd)
}

/// One suite: a dataset root and its sequences.
struct Suite {
    name: String,
    root: PathBuf,
    sequences: Vec<String>,
    /// Real KITTI scans (KISS-ICP gets its vertical-angle correction).
    real_kitti: bool,
    /// Scans of a sensor other than KITTI's HDL-64E: the front-end methods fit theirs (`--sensor auto`).
    own_sensor: bool,
    note: String,
}

/// `cargo xtask robustness [--out DIR] [--frames N] [--methods a,b,…] [--suites a,b,…] [--kitti-mini DIR |
/// --no-kitti-mini]`.
pub fn robustness(args: &[String]) -> Result<()> {
    let mut out = crate::workspace_root().join("out").join("robustness");
    let mut frames = DRIVE.frames;
    let mut methods: Vec<String> = DEFAULT_METHODS.iter().map(|s| s.to_string()).collect();
    let mut only: Option<Vec<String>> = None;
    let mut kitti_mini: Option<PathBuf> = Some(crate::compare::default_kitti_mini());
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = PathBuf::from(it.next().context("--out needs a folder")?),
            "--frames" => {
                frames = it.next().context("--frames needs a number")?.parse().context("--frames")?
            }
            "--methods" => {
                methods = it.next().context("--methods needs a list")?.split(',').map(String::from).collect()
            }
            "--suites" => {
                only =
                    Some(it.next().context("--suites needs a list")?.split(',').map(String::from).collect())
            }
            "--kitti-mini" => {
                kitti_mini = Some(PathBuf::from(it.next().context("--kitti-mini needs a folder")?))
            }
            "--no-kitti-mini" => kitti_mini = None,
            other => bail!(
                "unknown robustness argument `{other}` (takes: --out DIR, --frames N, --methods a,b,…, --suites \
                 a,b,…, --kitti-mini DIR, --no-kitti-mini)"
            ),
        }
    }
    if frames < 20 {
        bail!("--frames {frames}: at least 20 (the k = 5 suite keeps every 5th scan)");
    }
    let out = std::path::absolute(&out).with_context(|| format!("resolving {}", out.display()))?;
    let env = setup::setup()?;
    let lodo = build_lodo(&env)?;
    let peer = KissIcp::ensure()?;
    let mut stages = StageRunner::new(&out.join("stages"))?;
    let wanted = |name: &str| only.as_ref().is_none_or(|o| o.iter().any(|s| name.starts_with(s.as_str())));

    let data = out.join("data");
    let drive = SimSequence { frames, ..DRIVE };
    let drive_root = data.join("sim");
    let mut suites = Vec::new();
    if ["sim-k1", "sim-k2", "sim-k3", "sim-k5", "sim-drops30"].iter().any(|s| wanted(s)) {
        simulate_stage(&mut stages, &env, &lodo, &drive_root, &drive)?;
        let seq = drive.name();
        for k in [1usize, 2, 3, 5] {
            let name = format!("sim-k{k}");
            if !wanted(&name) {
                continue;
            }
            let root = data.join(&name);
            let kept: Vec<usize> = (0..frames).step_by(k).collect();
            kept_scans(&drive_root, &root, &seq, &kept)?;
            suites.push(Suite {
                name,
                root,
                sequences: vec![seq.clone()],
                real_kitti: false,
                own_sensor: false,
                note: format!(
                    "{} {} drive from rest, seed {}, every {k}{} scan of {frames} ({} scans)",
                    drive.style,
                    drive.route,
                    drive.seed,
                    ordinal(k),
                    kept.len()
                ),
            });
        }
        if wanted("sim-drops30") {
            let root = data.join("sim-drops30");
            let kept = random_drops(frames, 0.3, drive.seed);
            kept_scans(&drive_root, &root, &seq, &kept)?;
            suites.push(Suite {
                name: "sim-drops30".into(),
                root,
                sequences: vec![seq.clone()],
                real_kitti: false,
                own_sensor: false,
                note: format!(
                    "the sim-k1 drive with 30 % of its scans dropped at random ({} of {frames} kept; true times kept)",
                    kept.len()
                ),
            });
        }
    }
    for (platform, style, id, seed, what) in PLATFORMS {
        if !wanted(platform) {
            continue;
        }
        let root = data.join(platform);
        let platform_drive = PlatformDrive { platform, style, id, seed, frames };
        simulate_platform(&mut stages, &env, &lodo, &root, platform, &platform_drive, &[])?;
        suites.push(Suite {
            name: platform.into(),
            root,
            sequences: vec![format!("{id:02}")],
            real_kitti: false,
            own_sensor: false,
            note: format!("{what}, {style} world, seed {seed}, {frames} scans"),
        });
    }
    let (wide, wide_id, wide_seed) = WIDE_HANDHELD;
    if wanted(wide) {
        // Twice the frames at 10 Hz, every fifth kept: 2 Hz keyframes, 0.4 × the frames.
        let source = data.join(format!("{wide}-10hz"));
        let sensor = crate::workspace_root().join(WIDE_SENSOR);
        let drive = PlatformDrive {
            platform: "handheld",
            style: "urban",
            id: wide_id,
            seed: wide_seed,
            frames: 2 * frames,
        };
        let extra = [OsStr::new("--sensor"), sensor.as_os_str(), OsStr::new("--no-labels")];
        simulate_platform(&mut stages, &env, &lodo, &source, wide, &drive, &extra)?;
        let seq = format!("{wide_id:02}");
        let root = data.join(wide);
        let kept: Vec<usize> = (0..2 * frames).step_by(WIDE_KEEP_EVERY).collect();
        kept_scans(&source, &root, &seq, &kept)?;
        suites.push(Suite {
            name: wide.into(),
            root,
            sequences: vec![seq],
            real_kitti: false,
            own_sensor: true,
            note: format!(
                "a handheld sensor with 128 beams over ±45° ({WIDE_SENSOR}) walking an urban world, seed \
                 {wide_seed}: every {WIDE_KEEP_EVERY}th of {} scans at 10 Hz kept, as a recording saved at 2 Hz \
                 ({} scans)",
                2 * frames,
                kept.len()
            ),
        });
    }
    match kitti_mini.filter(|d| d.join("sequences").is_dir()) {
        Some(mini) => {
            for k in [1usize, 2, 3] {
                let name = format!("kitti-mini-k{k}");
                if !wanted(&name) {
                    continue;
                }
                let root = data.join(&name);
                let mut n = 0;
                for seq in ["00", "04"] {
                    let total = count_scans(&mini, seq)?;
                    let kept: Vec<usize> = (0..total).step_by(k).collect();
                    n += kept.len();
                    kept_scans(&mini, &root, seq, &kept)?;
                }
                suites.push(Suite {
                    name,
                    root,
                    sequences: vec!["00".into(), "04".into()],
                    real_kitti: true,
                    own_sensor: false,
                    note: format!(
                        "real KITTI scans, sequences 00 and 04, every {k}{} scan ({n} scans)",
                        ordinal(k)
                    ),
                });
            }
        }
        None => {
            eprintln!("xtask: robustness: kitti-mini not found (--kitti-mini DIR); its suites are skipped")
        }
    }
    if suites.is_empty() {
        bail!("no suite to run (--suites matched none)");
    }

    let mut sections = String::new();
    let mut overview: Vec<(String, Vec<(String, String)>)> = Vec::new();
    for suite in &suites {
        let (table, cells) = run_suite(&mut stages, &env, &lodo, &peer, &out, suite, &methods)?;
        writeln!(
            sections,
            "## {} ({}; sequences {})\n\n{table}\nPlot: `report/{}/plots/error_vs_motion.png`.\n",
            suite.name,
            suite.note,
            suite.sequences.join(", "),
            suite.name
        )?;
        overview.push((suite.name.clone(), cells));
    }
    let md = format!(
        "# Robustness: large motion, dropped frames, fast turns\n\nMachine: {}. One run of `cargo xtask \
         robustness{}`; `{KISS_ICP_LABEL}` is the peer (KISS-ICP {}, default configuration), the other rows are \
         lodo's. Per pair: frame-to-frame error against the ground truth; lost: pairs more than 20 cm or 2° off; \
         t_rel: KITTI devkit drift (\"–\" where a suite is shorter than 100 m); frames/s: frames over the wall time \
         of the method's processes, start-up and scan reading included.\n\n## Overview: per pair mean [cm] / lost \
         pairs\n\n{}\n{sections}",
        report::machine_description(),
        if args.is_empty() { String::new() } else { format!(" {}", args.join(" ")) },
        crate::peer::KISS_ICP_VERSION,
        overview_table(&overview)?,
    );
    let path = out.join("robustness.md");
    report::write_atomic(&path, &md)?;
    print!("{md}");
    eprintln!("xtask: robustness finished: {}", path.display());
    Ok(())
}

/// Run every method and the peer on one suite, evaluate, and return its table and the overview cells
/// (method, "mean / lost").
fn run_suite(
    stages: &mut StageRunner,
    env: &Env,
    lodo: &Path,
    peer: &KissIcp,
    out: &Path,
    suite: &Suite,
    methods: &[String],
) -> Result<(String, Vec<(String, String)>)> {
    let results = out.join("results").join(&suite.name);
    let n_frames: usize =
        suite.sequences.iter().map(|s| count_scans(&suite.root, s)).sum::<Result<usize>>()?;
    let mut costs: Vec<MethodCost> = Vec::new();
    for method in methods {
        let dir = results.join(method);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let mut cost = MethodCost::new(method, n_frames);
        for seq in &suite.sequences {
            let mut cmd = env.command(lodo);
            cmd.arg("odometry").arg("--kitti").arg(&suite.root);
            cmd.args(["--sequence", seq, "--method", method])
                .arg("--out")
                .arg(dir.join(format!("{seq}.txt")));
            if suite.own_sensor && FRONT_END_METHODS.contains(&method.as_str()) {
                cmd.args(["--sensor", "auto"]);
            }
            stages.run(&format!("{}-{method}-{seq}", suite.name), cmd)?;
            cost.add(stages.records.last());
        }
        costs.push(cost);
    }
    let dir = results.join(KISS_ICP_LABEL);
    let mut cost = MethodCost::new(KISS_ICP_LABEL, n_frames);
    for seq in &suite.sequences {
        let cmd = peer.command(&suite.root, seq, &dir.join(format!("{seq}.txt")), suite.real_kitti);
        stages.run(&format!("{}-{KISS_ICP_LABEL}-{seq}", suite.name), cmd)?;
        cost.add(stages.records.last());
    }
    costs.push(cost);

    let report_dir = out.join("report").join(&suite.name);
    let mut cmd = env.command(lodo);
    cmd.arg("eval").arg("--kitti").arg(&suite.root).arg("--sequences").arg(suite.sequences.join(","));
    for c in &costs {
        cmd.arg("--results").arg(results.join(&c.label)).arg("--label").arg(&c.label);
    }
    cmd.arg("--out").arg(&report_dir);
    // The evaluation is cheap and reads what the methods wrote: always run it again.
    let _ = std::fs::remove_file(out.join("stages").join(format!("eval-{}.done.json", suite.name)));
    stages.run(&format!("eval-{}", suite.name), cmd)?;
    suite_table(&report_dir.join("metrics.json"), &costs)
}

/// One suite's table, methods as rows: per pair mean / median (cm), r mean (deg), lost pairs, t_rel, frames/s.
fn suite_table(metrics: &Path, costs: &[MethodCost]) -> Result<(String, Vec<(String, String)>)> {
    let (json, _) = report::read_metrics(metrics)?;
    let num = |v: &serde_json::Value, digits: usize| {
        v.as_f64().map_or_else(|| "–".to_string(), |x| format!("{x:.digits$}"))
    };
    let mut md = String::new();
    writeln!(
        md,
        "| method | per pair t mean / median [cm] | r mean [deg] | lost pairs | t_rel [%] | r_rel [deg/100 m] | \
         frames/s |"
    )?;
    writeln!(md, "|---|---:|---:|---:|---:|---:|---:|")?;
    let mut cells = Vec::new();
    for c in costs {
        let p = &json["pooled"][&c.label];
        let rpe = &p["rpe"];
        let lost = format!(
            "{} of {}",
            rpe["lost_pairs"].as_u64().map_or("–".into(), |v| v.to_string()),
            rpe["pairs"].as_u64().map_or("–".into(), |v| v.to_string())
        );
        let fps = c.frames_per_s().map_or("–".into(), |f| format!("{f:.1}"));
        let shown = if c.label == KISS_ICP_LABEL { format!("{} (peer)", c.label) } else { c.label.clone() };
        writeln!(
            md,
            "| {shown} | {} / {} | {} | {lost} | {} | {} | {fps} |",
            num(&rpe["t_mean_cm"], 2),
            num(&rpe["t_median_cm"], 2),
            num(&rpe["r_mean_deg"], 3),
            num(&p["t_rel_pct"], 2),
            num(&p["r_rel_deg_per_100m"], 3),
        )?;
        let lost_n = rpe["lost_pairs"].as_u64().map_or("–".into(), |v| v.to_string());
        cells.push((c.label.clone(), format!("{} / {lost_n}", num(&rpe["t_mean_cm"], 1))));
    }
    Ok((md, cells))
}

/// Methods as rows, suites as columns.
fn overview_table(overview: &[(String, Vec<(String, String)>)]) -> Result<String> {
    let mut md = String::new();
    let mut methods: Vec<&str> = Vec::new();
    for (_, cells) in overview {
        for (m, _) in cells {
            if !methods.contains(&m.as_str()) {
                methods.push(m);
            }
        }
    }
    write!(md, "| method |")?;
    for (suite, _) in overview {
        write!(md, " {suite} |")?;
    }
    writeln!(md)?;
    writeln!(md, "|---|{}", "---:|".repeat(overview.len()))?;
    for m in methods {
        let shown = if m == KISS_ICP_LABEL { format!("{m} (peer)") } else { m.to_string() };
        write!(md, "| {shown} |")?;
        for (_, cells) in overview {
            let cell = cells.iter().find(|(l, _)| l == m).map_or("–", |(_, c)| c.as_str());
            write!(md, " {cell} |")?;
        }
        writeln!(md)?;
    }
    Ok(md)
}

fn ordinal(k: usize) -> &'static str {
    match k {
        1 => "st",
        2 => "nd",
        3 => "rd",
        _ => "th",
    }
}

/// Scans (`.bin` files) of sequence `seq` under `root`.
fn count_scans(root: &Path, seq: &str) -> Result<usize> {
    let dir = root.join("sequences").join(seq).join("velodyne");
    let entries = std::fs::read_dir(&dir).with_context(|| format!("listing {}", dir.display()))?;
    Ok(entries.filter_map(|e| e.ok()).filter(|e| e.path().extension().is_some_and(|x| x == "bin")).count())
}

/// The scans kept of `frames` when each is dropped with probability `rate` (the first always kept), from a
/// counter-based hash of `seed`: the same list every run.
fn random_drops(frames: usize, rate: f64, seed: u64) -> Vec<usize> {
    let uniform = |i: usize| {
        let mut z = seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..frames).filter(|&i| i == 0 || uniform(i) >= rate).collect()
}

/// Make `dest` a KITTI-layout dataset of the scans `kept` of sequence `seq` of `source`: links to the scans,
/// the kept lines of `times.txt` and `poses/SEQ.txt`, `calib.txt` copied. Written into a temporary folder,
/// then renamed, so a dataset that is there is whole.
fn kept_scans(source: &Path, dest: &Path, seq: &str, kept: &[usize]) -> Result<()> {
    let src_seq = source.join("sequences").join(seq);
    let dst_seq = dest.join("sequences").join(seq);
    let gt_line = |path: &Path| -> Result<Vec<String>> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Ok(text.lines().map(String::from).collect())
    };
    let times = gt_line(&src_seq.join("times.txt"))?;
    let poses = gt_line(&source.join("poses").join(format!("{seq}.txt")))?;
    let pick = |lines: &[String], what: &str| -> Result<String> {
        kept.iter()
            .map(|&i| {
                lines
                    .get(i)
                    .cloned()
                    .with_context(|| format!("{what} has {} lines, scan {i} asked for", lines.len()))
            })
            .map(|l| l.map(|l| l + "\n"))
            .collect()
    };
    let (times, poses) = (pick(&times, "times.txt")?, pick(&poses, "the ground truth")?);
    let tmp = dest.join(format!(".{seq}.partial"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).with_context(|| format!("removing {}", tmp.display()))?;
    }
    let velodyne = tmp.join("velodyne");
    std::fs::create_dir_all(&velodyne).with_context(|| format!("creating {}", velodyne.display()))?;
    for (j, &i) in kept.iter().enumerate() {
        let scan = std::path::absolute(src_seq.join("velodyne").join(format!("{i:06}.bin")))?;
        if !scan.is_file() {
            bail!("{} is missing", scan.display());
        }
        let link = velodyne.join(format!("{j:06}.bin"));
        std::os::unix::fs::symlink(&scan, &link)
            .with_context(|| format!("linking {} to {}", link.display(), scan.display()))?;
    }
    std::fs::copy(src_seq.join("calib.txt"), tmp.join("calib.txt"))
        .with_context(|| format!("copying {}", src_seq.join("calib.txt").display()))?;
    std::fs::write(tmp.join("times.txt"), times)?;
    let poses_dir = dest.join("poses");
    std::fs::create_dir_all(&poses_dir).with_context(|| format!("creating {}", poses_dir.display()))?;
    report::write_atomic(&poses_dir.join(format!("{seq}.txt")), &poses)?;
    if dst_seq.exists() {
        std::fs::remove_dir_all(&dst_seq).with_context(|| format!("removing {}", dst_seq.display()))?;
    }
    std::fs::create_dir_all(dest.join("sequences"))
        .with_context(|| format!("creating {}", dest.join("sequences").display()))?;
    std::fs::rename(&tmp, &dst_seq)
        .with_context(|| format!("renaming {} to {}", tmp.display(), dst_seq.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_drops_keep_the_first_scan_and_about_the_rate() {
        let kept = random_drops(10_000, 0.3, 7);
        assert_eq!(kept[0], 0);
        let share = kept.len() as f64 / 10_000.0;
        assert!((share - 0.7).abs() < 0.02, "{share}");
        assert_eq!(kept, random_drops(10_000, 0.3, 7));
        assert_ne!(kept, random_drops(10_000, 0.3, 8));
    }

    #[test]
    fn kept_scans_link_the_scans_and_keep_their_times_and_poses() {
        let dir = std::env::temp_dir().join(format!("lodo-xtask-kept-{}", std::process::id()));
        let src = dir.join("src");
        let seq = src.join("sequences").join("07");
        std::fs::create_dir_all(seq.join("velodyne")).unwrap();
        std::fs::create_dir_all(src.join("poses")).unwrap();
        let (mut times, mut poses) = (String::new(), String::new());
        for i in 0..7 {
            std::fs::write(seq.join("velodyne").join(format!("{i:06}.bin")), [i as u8; 16]).unwrap();
            times.push_str(&format!("{}\n", i as f64 * 0.1));
            poses.push_str(&format!("1 0 0 {i} 0 1 0 0 0 0 1 0\n"));
        }
        std::fs::write(seq.join("times.txt"), times).unwrap();
        std::fs::write(seq.join("calib.txt"), "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
        std::fs::write(src.join("poses").join("07.txt"), poses).unwrap();
        let dest = dir.join("dest");
        kept_scans(&src, &dest, "07", &[0, 3, 6]).unwrap();
        let out = dest.join("sequences").join("07");
        assert_eq!(std::fs::read(out.join("velodyne").join("000001.bin")).unwrap(), [3u8; 16]);
        assert_eq!(
            std::fs::read_to_string(out.join("times.txt")).unwrap(),
            "0\n0.30000000000000004\n0.6000000000000001\n"
        );
        let gt = std::fs::read_to_string(dest.join("poses").join("07.txt")).unwrap();
        assert_eq!(gt.lines().map(|l| l.split(' ').nth(3).unwrap()).collect::<Vec<_>>(), ["0", "3", "6"]);
        assert!(kept_scans(&src, &dest, "07", &[0, 9]).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
