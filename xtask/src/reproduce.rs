//! `cargo xtask reproduce --kitti DIR`: the paper's protocol on the real KITTI odometry dataset.
//!
//! Preprocess the training, validation and test sequences, train LodoNet on 00–06, 09, 10, run it on 07 and 08
//! (from the MKP cache, so the front end runs once per sequence, not once per model), evaluate with the KITTI
//! metrics, and put the paper's Table 1 beside our figures. `--ablation aug` and `--ablation topk`
//! rerun Tables 2 and 3 (one model per setting). Every sequence list is a flag, so the same command runs on a small
//! stand-in laid out like KITTI (CI runs it on `shared/data/kitti-mini`).
//!
//! The front end is the paper's by default (no vertical slide, scans as read). `--vertical-slide` (lodo's slide
//! against the ground plane, as the shipped model was trained) and `--kitti-vertical-correction-deg 0.205` (the
//! HDL-64E elevation error of KITTI's scans) are lodo's own additions; such a run keeps its cache, models, results
//! and report in a folder of its own inside `--out` (`slide-corr0.205/`), so runs of two front ends never mix.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::pipeline::build_lodo;
use crate::setup;
use crate::stages::StageRunner;

/// The paper's Table 1 (t_rel %, r_rel deg/100 m) for the sequences it reports, LodoNet and the ICP baselines.
const PAPER_TABLE1: [(&str, [(f64, f64); 4]); 11] = [
    // seq: [ours (LodoNet), ICP-po2po, ICP-po2pl, GICP]
    ("00", [(1.43, 0.69), (6.88, 2.99), (3.80, 1.73), (1.29, 0.64)]),
    ("01", [(0.96, 0.28), (11.21, 2.58), (13.53, 2.58), (4.39, 0.91)]),
    ("02", [(1.46, 0.57), (8.21, 3.39), (9.00, 2.74), (2.53, 0.77)]),
    ("03", [(2.12, 0.98), (11.07, 5.05), (2.72, 1.63), (1.68, 1.08)]),
    ("04", [(0.65, 0.45), (6.64, 4.02), (2.96, 2.58), (3.76, 1.07)]),
    ("05", [(1.07, 0.59), (3.97, 1.93), (2.29, 1.08), (1.02, 0.54)]),
    ("06", [(0.62, 0.34), (1.95, 1.59), (1.77, 1.00), (0.92, 0.46)]),
    ("07", [(1.86, 1.64), (5.17, 3.35), (1.55, 1.42), (0.64, 0.45)]),
    ("08", [(2.04, 0.97), (10.04, 4.93), (4.42, 2.14), (1.58, 0.75)]),
    ("09", [(0.63, 0.35), (6.93, 2.89), (3.95, 1.71), (1.97, 0.77)]),
    ("10", [(1.18, 0.45), (8.91, 4.74), (6.13, 2.60), (1.31, 0.62)]),
];
const PAPER_METHODS: [&str; 4] = ["lodonet", "icp-po2po", "icp-po2pl", "gicp"];

/// Table 2: augmentation ratio → (07 t, 07 r, 08 t, 08 r). `None` is "without augmentation".
const PAPER_TABLE2: [(Option<f64>, [f64; 4]); 5] = [
    (Some(0.03), [2.99, 1.79, 3.46, 1.47]),
    (Some(0.04), [2.48, 1.58, 2.09, 0.98]),
    (Some(0.05), [1.86, 1.64, 2.04, 0.97]),
    (Some(0.06), [2.09, 1.46, 4.59, 2.01]),
    (None, [3.77, 2.18, 4.33, 1.80]),
];
/// Table 3: top k → (07 t, 07 r, 08 t, 08 r).
const PAPER_TABLE3: [(usize, [f64; 4]); 4] = [
    (50, [3.70, 2.84, 3.20, 1.65]),
    (100, [1.86, 1.64, 2.04, 0.97]),
    (200, [2.97, 1.89, 5.38, 2.04]),
    (300, [4.22, 2.28, 4.09, 2.00]),
];

struct Options {
    kitti: PathBuf,
    out: PathBuf,
    train: Vec<String>,
    val: Vec<String>,
    test: Vec<String>,
    minutes: Option<f64>,
    epochs: Option<usize>,
    ablations: Vec<String>,
    baselines: bool,
    sets: Vec<String>,
    /// lodo's vertical slide (against the ground) in the front end; the paper has none.
    vertical_slide: bool,
    /// Degrees added to every scan point's elevation as it is read (0: as read, the paper's).
    vertical_correction_deg: f64,
}

impl Options {
    /// The front end in words, for the report.
    fn front_end_description(&self) -> String {
        let slide = if self.vertical_slide {
            "lodo's vertical slide against the ground"
        } else {
            "the paper's (no slide)"
        };
        let scans = if self.vertical_correction_deg != 0.0 {
            format!("scan elevations raised by {}°", self.vertical_correction_deg)
        } else {
            "scans as read".to_string()
        };
        format!("{slide}, {scans}")
    }

    /// The folder inside `--out` that holds a run with lodo's front end (`slide`, `corr0.205`, `slide-corr0.205`);
    /// `None` for the paper's, whose run fills `--out` itself.
    fn front_end_folder(&self) -> Option<String> {
        let mut parts = Vec::new();
        if self.vertical_slide {
            parts.push("slide".to_string());
        }
        if self.vertical_correction_deg != 0.0 {
            parts.push(format!("corr{}", self.vertical_correction_deg));
        }
        (!parts.is_empty()).then(|| parts.join("-"))
    }
}

const USAGE: &str = "usage: cargo xtask reproduce --kitti DIR [--out DIR] [--train 00,01,02,03,04,05,06,09,10] \
[--val 07,08] [--test 07,08] [--minutes M] [--epochs E] [--ablation aug|topk]... [--baselines] [--set KEY=VALUE]... \
[--vertical-slide] [--kitti-vertical-correction-deg DEG]";

fn list(v: &str) -> Vec<String> {
    v.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect()
}

fn parse(args: &[String]) -> Result<Options> {
    let mut o = Options {
        kitti: PathBuf::new(),
        out: crate::workspace_root().join("out").join("reproduce"),
        train: list("00,01,02,03,04,05,06,09,10"),
        // The paper validates on its test sequences (07, 08); pass --val with a training sequence for a run whose
        // checkpoint choice never sees the test data.
        val: list("07,08"),
        test: list("07,08"),
        minutes: Some(120.0),
        epochs: None,
        ablations: Vec::new(),
        baselines: false,
        sets: Vec::new(),
        vertical_slide: false,
        vertical_correction_deg: 0.0,
    };
    let mut kitti = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = || it.next().cloned().with_context(|| format!("{a} needs a value\n{USAGE}"));
        match a.as_str() {
            "--kitti" => kitti = Some(PathBuf::from(value()?)),
            "--out" => o.out = PathBuf::from(value()?),
            "--train" => o.train = list(&value()?),
            "--val" => o.val = list(&value()?),
            "--test" => o.test = list(&value()?),
            "--minutes" => o.minutes = Some(value()?.parse().context("--minutes takes a number")?),
            "--epochs" => {
                o.epochs = Some(value()?.parse().context("--epochs takes a whole number")?);
                o.minutes = None;
            }
            "--ablation" => {
                let v = value()?;
                if v != "aug" && v != "topk" {
                    bail!("--ablation takes `aug` (Table 2) or `topk` (Table 3), not `{v}`");
                }
                o.ablations.push(v);
            }
            "--baselines" => o.baselines = true,
            "--set" => o.sets.push(value()?),
            "--vertical-slide" => o.vertical_slide = true,
            "--kitti-vertical-correction-deg" => {
                let v: f64 = value()?.parse().context("--kitti-vertical-correction-deg takes a number")?;
                if !v.is_finite() || v.abs() > 5.0 {
                    bail!(
                        "--kitti-vertical-correction-deg {v}: expected a few tenths of a degree (KITTI's is 0.205)"
                    );
                }
                o.vertical_correction_deg = v;
            }
            "-h" | "--help" => bail!("{USAGE}"),
            other => bail!("unknown argument `{other}`\n{USAGE}"),
        }
    }
    o.kitti = kitti.with_context(|| format!("--kitti DIR is required\n{USAGE}"))?;
    // The stages run in the workspace root: resolve relative paths against the folder the user typed them in.
    o.kitti = std::path::absolute(&o.kitti).with_context(|| format!("resolving {}", o.kitti.display()))?;
    o.out = std::path::absolute(&o.out).with_context(|| format!("resolving {}", o.out.display()))?;
    if o.train.is_empty() || o.val.is_empty() || o.test.is_empty() {
        bail!("--train, --val and --test each need at least one sequence");
    }
    Ok(o)
}

/// Say exactly what is missing and how to get it, before anything runs.
fn check_dataset(o: &Options) -> Result<()> {
    let mut missing = Vec::new();
    let mut all: Vec<&String> = o.train.iter().chain(&o.val).chain(&o.test).collect();
    all.sort();
    all.dedup();
    for id in all {
        let seq = o.kitti.join("sequences").join(id);
        for need in
            [seq.join("velodyne"), seq.join("calib.txt"), o.kitti.join("poses").join(format!("{id}.txt"))]
        {
            if !need.exists() {
                missing.push(need);
            }
        }
    }
    if missing.is_empty() {
        return Ok(());
    }
    let shown: Vec<String> = missing.iter().take(6).map(|p| format!("    {}", p.display())).collect();
    bail!(
        "{} is not a complete KITTI odometry dataset; missing:\n{}{}\n\n\
         Download from the KITTI Vision Benchmark Suite (odometry benchmark): the velodyne laser data \
         (data_odometry_velodyne.zip, 80 GB), the calibration files (data_odometry_calib.zip) and the ground-truth \
         poses (data_odometry_poses.zip). Unpack all three into one folder so that it holds \
         sequences/00/velodyne/000000.bin, sequences/00/calib.txt, sequences/00/times.txt and poses/00.txt, \
         then pass that folder as --kitti.",
        o.kitti.display(),
        shown.join("\n"),
        if missing.len() > 6 { format!("\n    … and {} more", missing.len() - 6) } else { String::new() }
    )
}

/// One training configuration: a name and its `--set` overrides.
struct Variant {
    name: String,
    sets: Vec<String>,
}

fn variants(o: &Options) -> Vec<Variant> {
    let mut v = vec![Variant { name: "base".into(), sets: o.sets.clone() }];
    for ab in &o.ablations {
        if ab == "aug" {
            for (ratio, _) in PAPER_TABLE2 {
                if ratio == Some(0.05) {
                    continue; // the base model
                }
                let value = ratio.map(|r| r.to_string()).unwrap_or_else(|| "null".into());
                let name = ratio.map(|r| format!("aug-{r}")).unwrap_or_else(|| "aug-none".into());
                let mut sets = o.sets.clone();
                sets.push(format!("rotation.aug_ratio={value}"));
                v.push(Variant { name, sets });
            }
        } else {
            for (k, _) in PAPER_TABLE3 {
                if k == 100 {
                    continue;
                }
                let mut sets = o.sets.clone();
                sets.push(format!("selection.top_k={k}"));
                v.push(Variant { name: format!("topk-{k}"), sets });
            }
        }
    }
    v
}

/// Run the protocol.
pub fn run(args: &[String]) -> Result<()> {
    let o = parse(args)?;
    check_dataset(&o)?;
    let env = setup::setup()?;
    let lodo = build_lodo(&env)?;
    // lodo's own front ends get a folder of their own inside --out (cache, models, results, report, stages).
    let base = o.front_end_folder().map_or_else(|| o.out.clone(), |folder| o.out.join(folder));
    let cache = base.join("cache");
    let results = base.join("results");
    let report_dir = base.join("report");
    let mut stages = StageRunner::new(&base.join("stages"))?;

    // The test sequences too: every LodoNet variant then reads their MKPs from the cache (`--mkp-cache`, the same
    // rows as a live front end) instead of running the front end once per variant.
    let mut to_preprocess: Vec<String> = o.train.iter().chain(&o.val).chain(&o.test).cloned().collect();
    to_preprocess.sort();
    to_preprocess.dedup();
    let mut cmd = env.command(&lodo);
    cmd.arg("preprocess").arg("--kitti").arg(&o.kitti).arg("--sequences").arg(to_preprocess.join(","));
    cmd.arg("--out").arg(&cache);
    if o.vertical_slide {
        cmd.arg("--vertical-slide");
    }
    correction_arg(&mut cmd, &o);
    stages.run("preprocess", cmd)?;

    let mut labels: Vec<String> = Vec::new();
    let mut result_dirs: Vec<PathBuf> = Vec::new();
    for variant in variants(&o) {
        let run_dir = base.join("models").join(&variant.name);
        let mut cmd = env.command(&lodo);
        cmd.arg("train").arg("--data").arg(&cache).arg("--train").arg(o.train.join(","));
        cmd.arg("--val").arg(o.val.join(",")).arg("--out").arg(&run_dir);
        if let Some(m) = o.minutes {
            cmd.arg("--minutes").arg(m.to_string());
        }
        if let Some(e) = o.epochs {
            cmd.arg("--epochs").arg(e.to_string());
        }
        for s in &variant.sets {
            cmd.arg("--set").arg(s);
        }
        stages.run(&format!("train-{}", variant.name), cmd)?;
        let label =
            if variant.name == "base" { "lodonet".to_string() } else { format!("lodonet-{}", variant.name) };
        run_odometry(&env, &lodo, &mut stages, &o, &label, "lodonet", Some((&run_dir, &cache)), &results)?;
        result_dirs.push(results.join(&label));
        labels.push(label);
    }
    if o.baselines {
        for method in ["icp-po2po", "icp-po2pl", "gicp", "mkp-ransac", "hybrid"] {
            run_odometry(&env, &lodo, &mut stages, &o, method, method, None, &results)?;
            result_dirs.push(results.join(method));
            labels.push(method.to_string());
        }
    }

    let mut cmd = env.command(&lodo);
    cmd.arg("eval").arg("--kitti").arg(&o.kitti).arg("--sequences").arg(o.test.join(","));
    for (dir, label) in result_dirs.iter().zip(&labels) {
        cmd.arg("--results").arg(dir).arg("--label").arg(label);
    }
    cmd.arg("--out").arg(&report_dir);
    let _ = std::fs::remove_file(base.join("stages").join("eval.done.json"));
    stages.run("eval", cmd)?;

    let comparison = paper_comparison(&report_dir.join("metrics.json"), &o)?;
    let path = report_dir.join("paper_comparison.md");
    std::fs::write(&path, &comparison).with_context(|| format!("writing {}", path.display()))?;
    println!("{comparison}");
    eprintln!("xtask: reproduce finished; report in {}", report_dir.display());
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn run_odometry(
    env: &setup::Env,
    lodo: &Path,
    stages: &mut StageRunner,
    o: &Options,
    label: &str,
    method: &str,
    model_and_cache: Option<(&Path, &Path)>,
    results: &Path,
) -> Result<()> {
    let dir = results.join(label);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    for seq in &o.test {
        let mut cmd = env.command(lodo);
        cmd.arg("odometry")
            .arg("--kitti")
            .arg(&o.kitti)
            .arg("--sequence")
            .arg(seq)
            .arg("--method")
            .arg(method);
        if let Some((model, cache)) = model_and_cache {
            cmd.arg("--model").arg(model).arg("--mkp-cache").arg(cache);
        }
        correction_arg(&mut cmd, o);
        cmd.arg("--out").arg(dir.join(format!("{seq}.txt")));
        stages.run(&format!("odometry-{label}-{seq}"), cmd)?;
    }
    Ok(())
}

/// `--kitti-vertical-correction-deg` for `lodo preprocess` / `lodo odometry` when one is asked for.
fn correction_arg(cmd: &mut std::process::Command, o: &Options) {
    if o.vertical_correction_deg != 0.0 {
        cmd.arg("--kitti-vertical-correction-deg").arg(o.vertical_correction_deg.to_string());
    }
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.2}")).unwrap_or_else(|| "–".into())
}

/// Our figures from `metrics.json` beside the paper's tables.
fn paper_comparison(metrics: &Path, o: &Options) -> Result<String> {
    let text = std::fs::read_to_string(metrics).with_context(|| format!("reading {}", metrics.display()))?;
    let json: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", metrics.display()))?;
    let ours = |seq: &str, label: &str| -> (Option<f64>, Option<f64>) {
        let entry = json["sequences"]
            .as_array()
            .and_then(|a| a.iter().find(|s| s["name"].as_str() == Some(seq)))
            .map(|s| &s["methods"][label]);
        match entry {
            Some(m) => (m["t_rel_pct"].as_f64(), m["r_rel_deg_per_100m"].as_f64()),
            None => (None, None),
        }
    };
    let mut md = String::new();
    writeln!(md, "## Ours beside the paper (Table 1)\n")?;
    writeln!(
        md,
        "t_rel in %, r_rel in deg/100 m, KITTI devkit definitions; \"–\": not reported, or no 100 m segment.\n"
    )?;
    writeln!(md, "Front end: {}.\n", o.front_end_description())?;
    write!(md, "| seq |")?;
    for m in PAPER_METHODS {
        write!(md, " paper {m} t_rel | paper {m} r_rel |")?;
    }
    let our_methods: Vec<&str> =
        PAPER_METHODS.iter().copied().filter(|m| *m == "lodonet" || o.baselines).collect();
    for m in &our_methods {
        write!(md, " ours {m} t_rel | ours {m} r_rel |")?;
    }
    writeln!(md)?;
    writeln!(md, "|---|{}", "---:|".repeat(2 * (PAPER_METHODS.len() + our_methods.len())))?;
    for seq in &o.test {
        write!(md, "| {seq} |")?;
        let paper = PAPER_TABLE1.iter().find(|(s, _)| s == seq).map(|(_, v)| v);
        for i in 0..PAPER_METHODS.len() {
            let (t, r) = paper.map(|p| (Some(p[i].0), Some(p[i].1))).unwrap_or((None, None));
            write!(md, " {} | {} |", fmt_opt(t), fmt_opt(r))?;
        }
        for m in &our_methods {
            let (t, r) = ours(seq, m);
            write!(md, " {} | {} |", fmt_opt(t), fmt_opt(r))?;
        }
        writeln!(md)?;
    }
    for ab in &o.ablations {
        let rows: Vec<(String, String, [f64; 4])> = if ab == "aug" {
            PAPER_TABLE2
                .iter()
                .map(|(r, v)| {
                    let name = r.map(|x| format!("r = {x}")).unwrap_or_else(|| "no augmentation".into());
                    let label = match r {
                        Some(x) if (*x - 0.05).abs() < 1e-9 => "lodonet".to_string(),
                        Some(x) => format!("lodonet-aug-{x}"),
                        None => "lodonet-aug-none".into(),
                    };
                    (name, label, *v)
                })
                .collect()
        } else {
            PAPER_TABLE3
                .iter()
                .map(|(k, v)| {
                    let label = if *k == 100 { "lodonet".to_string() } else { format!("lodonet-topk-{k}") };
                    (format!("top k = {k}"), label, *v)
                })
                .collect()
        };
        let title = if ab == "aug" { "Table 2: rotation augmentation ratio" } else { "Table 3: top-k MKPs" };
        writeln!(md, "\n## {title}\n")?;
        // The paper reports 07 and 08; ours are the sequences this run tested (07, 08 in the paper's protocol).
        write!(md, "| setting | paper 07 t_rel | paper 07 r_rel | paper 08 t_rel | paper 08 r_rel |")?;
        for seq in &o.test {
            write!(md, " ours {seq} t_rel | ours {seq} r_rel |")?;
        }
        writeln!(md)?;
        writeln!(md, "|---|---:|---:|---:|---:|{}", "---:|".repeat(2 * o.test.len()))?;
        for (name, label, p) in rows {
            write!(md, "| {name} | {:.2} | {:.2} | {:.2} | {:.2} |", p[0], p[1], p[2], p[3])?;
            for seq in &o.test {
                let (t, r) = ours(seq, &label);
                write!(md, " {} | {} |", fmt_opt(t), fmt_opt(r))?;
            }
            writeln!(md)?;
        }
    }
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn defaults_are_the_papers_split() {
        let o = parse(&args("--kitti /data")).unwrap();
        assert_eq!(o.train, list("00,01,02,03,04,05,06,09,10"));
        assert_eq!(o.test, list("07,08"));
        assert!(parse(&args("--train 00")).is_err(), "--kitti is required");
        assert!(parse(&args("--kitti /d --ablation nope")).is_err());
    }

    #[test]
    fn lodos_front_ends_get_a_folder_of_their_own() {
        let paper = parse(&args("--kitti /d")).unwrap();
        assert_eq!(paper.front_end_folder(), None);
        assert_eq!(paper.front_end_description(), "the paper's (no slide), scans as read");
        let ours = parse(&args("--kitti /d --vertical-slide --kitti-vertical-correction-deg 0.205")).unwrap();
        assert_eq!(ours.front_end_folder().as_deref(), Some("slide-corr0.205"));
        assert!(ours.front_end_description().contains("raised by 0.205°"));
        assert_eq!(
            parse(&args("--kitti /d --vertical-slide")).unwrap().front_end_folder().as_deref(),
            Some("slide")
        );
        assert!(parse(&args("--kitti /d --kitti-vertical-correction-deg 90")).is_err());
        assert!(parse(&args("--kitti /d --kitti-vertical-correction-deg x")).is_err());
    }

    #[test]
    fn ablations_add_one_model_per_setting_besides_the_base() {
        let o = parse(&args("--kitti /d --ablation aug --ablation topk")).unwrap();
        let names: Vec<String> = variants(&o).into_iter().map(|v| v.name).collect();
        assert_eq!(
            names,
            ["base", "aug-0.03", "aug-0.04", "aug-0.06", "aug-none", "topk-50", "topk-200", "topk-300"]
        );
        let v = variants(&o);
        assert_eq!(v[4].sets, ["rotation.aug_ratio=null"]);
        assert_eq!(v[5].sets, ["selection.top_k=50"]);
    }

    #[test]
    fn missing_dataset_says_what_to_download() {
        let dir = tempfile::tempdir().unwrap();
        let o = parse(&["--kitti".to_string(), dir.path().display().to_string()]).unwrap();
        let err = check_dataset(&o).unwrap_err().to_string();
        assert!(err.contains("data_odometry_velodyne.zip") && err.contains("sequences/00/velodyne"), "{err}");
    }

    #[test]
    fn comparison_puts_our_numbers_beside_the_papers() {
        let dir = tempfile::tempdir().unwrap();
        let metrics = dir.path().join("metrics.json");
        std::fs::write(
            &metrics,
            r#"{"sequences":[{"name":"07","methods":{"lodonet":{"t_rel_pct":3.5,"r_rel_deg_per_100m":1.25}}},
                {"name":"08","methods":{"lodonet":{"t_rel_pct":null,"r_rel_deg_per_100m":null}}}]}"#,
        )
        .unwrap();
        let o = parse(&args("--kitti /d")).unwrap();
        let md = paper_comparison(&metrics, &o).unwrap();
        let row07 = md.lines().find(|l| l.starts_with("| 07 |")).unwrap();
        assert!(row07.contains("| 1.86 | 1.64 |") && row07.ends_with("| 3.50 | 1.25 |"), "{row07}");
        let row08 = md.lines().find(|l| l.starts_with("| 08 |")).unwrap();
        assert!(row08.ends_with("| – | – |"), "{row08}");
    }

    #[test]
    fn ablation_tables_show_the_tested_sequences() {
        let dir = tempfile::tempdir().unwrap();
        let metrics = dir.path().join("metrics.json");
        std::fs::write(
            &metrics,
            r#"{"sequences":[{"name":"10","methods":{"lodonet":{"t_rel_pct":9.0,"r_rel_deg_per_100m":5.0},
                "lodonet-topk-50":{"t_rel_pct":12.0,"r_rel_deg_per_100m":6.0}}}]}"#,
        )
        .unwrap();
        let o = parse(&args("--kitti /d --test 10 --ablation topk")).unwrap();
        let md = paper_comparison(&metrics, &o).unwrap();
        assert!(md.contains("| ours 10 t_rel | ours 10 r_rel |"), "{md}");
        let k50 = md.lines().find(|l| l.starts_with("| top k = 50 |")).unwrap();
        assert!(k50.ends_with("| 12.00 | 6.00 |"), "{k50}");
        let k100 = md.lines().find(|l| l.starts_with("| top k = 100 |")).unwrap();
        assert!(k100.ends_with("| 9.00 | 5.00 |"), "{k100}");
    }
}
