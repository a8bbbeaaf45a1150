//! The demo's report: `report.md` and `report.html` (the same content) beside the plots `lodo eval` wrote.
//!
//! Read at a glance: one table with the methods as rows (drift, frame-to-frame error, ATE, frames/s, peak
//! memory; the peer marked), the paper's Table 1 beside it as a labelled reference block (KITTI, not this run),
//! then the plots (drift on a log scale; one set when there is one sequence), per-sequence rows only when there
//! are several sequences, the stages and how to redo them.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::stages::StageRecord;

/// What one method's runs cost: frames processed, wall time and the largest peak memory of its stages.
#[derive(Debug, Clone)]
pub struct MethodCost {
    /// The method's label in `lodo eval`.
    pub label: String,
    /// Frames its stages processed.
    pub frames: usize,
    /// Wall time of its stages, seconds (`None` when a stage was reused from an earlier run).
    pub wall_s: Option<f64>,
    /// Largest peak resident memory of its stages, MiB.
    pub peak_rss_mib: f64,
}

impl MethodCost {
    /// Nothing run yet for `label`, over `frames` frames in all.
    pub fn new(label: &str, frames: usize) -> Self {
        Self { label: label.to_string(), frames, wall_s: Some(0.0), peak_rss_mib: 0.0 }
    }
    /// Add one stage of the method (`None`, or a reused stage: the speed is unknown for this run).
    pub fn add(&mut self, record: Option<&StageRecord>) {
        match record {
            Some(r) if !r.reused => {
                self.wall_s = self.wall_s.map(|w| w + r.wall_s);
                self.peak_rss_mib = self.peak_rss_mib.max(r.peak_rss_mib);
            }
            Some(r) => {
                self.wall_s = None;
                self.peak_rss_mib = self.peak_rss_mib.max(r.peak_rss_mib);
            }
            None => self.wall_s = None,
        }
    }
    /// Frames per second of wall time (`None` when a stage was reused).
    pub fn frames_per_s(&self) -> Option<f64> {
        self.wall_s.filter(|w| *w > 0.0).map(|w| self.frames as f64 / w)
    }
}

/// `lodo eval`'s metrics.json and its method labels, in order.
/// `lodo eval`'s metrics.json and its method labels.
pub(crate) fn read_metrics(metrics: &Path) -> Result<(serde_json::Value, Vec<String>)> {
    let text = std::fs::read_to_string(metrics).with_context(|| format!("reading {}", metrics.display()))?;
    let json: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", metrics.display()))?;
    let methods: Vec<String> = json["methods"]
        .as_array()
        .map(|a| a.iter().filter_map(|m| m.as_str().map(String::from)).collect())
        .unwrap_or_default();
    Ok((json, methods))
}

/// One table, methods as rows, from `lodo eval`'s metrics.json (figures pooled over its sequences): drift,
/// frame-to-frame error, ATE, and each method's frames/s and peak memory from `costs` (rows in metrics order;
/// a method without a cost entry gets "–"; the peer's row says "(peer)").
pub fn methods_table(metrics: &Path, costs: &[MethodCost]) -> Result<String> {
    let (json, methods) = read_metrics(metrics)?;
    let mut md = String::new();
    writeln!(
        md,
        "| method | t_rel [%] | r_rel [deg/100 m] | frame-to-frame t mean / median [cm] | r mean [deg] | \
         ATE RMSE [m] | frames/s | peak memory [MiB] |"
    )?;
    writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|")?;
    for m in &methods {
        let shown = if m == crate::peer::KISS_ICP_LABEL { format!("{m} (peer)") } else { m.clone() };
        let p = &json["pooled"][m];
        let cost = costs.iter().find(|c| &c.label == m);
        let fps = cost.and_then(MethodCost::frames_per_s).map_or("–".into(), |f| format!("{f:.1}"));
        let mib = cost.map_or("–".into(), |c| format!("{:.0}", c.peak_rss_mib));
        writeln!(
            md,
            "| {shown} | {} | {} | {} / {} | {} | {} | {fps} | {mib} |",
            fmt(&p["t_rel_pct"], 2),
            fmt(&p["r_rel_deg_per_100m"], 3),
            fmt(&p["rpe"]["t_mean_cm"], 2),
            fmt(&p["rpe"]["t_median_cm"], 2),
            fmt(&p["rpe"]["r_mean_deg"], 3),
            fmt(&p["ate"]["rmse_m"], 2)
        )?;
    }
    Ok(md)
}

/// The paper's Table 1 (LodoNet, Zheng & Zhu 2020, "Odometry results on KITTI dataset"), as printed: per
/// method, lodo's row that implements it (if any), then t_rel [%] / r_rel [deg/100 m] for the average over
/// 00–10 and for 07 and 08 (the sequences LodoNet was not trained on). `None` = "/" in the paper.
type PaperRow = (&'static str, &'static str, [(Option<f64>, Option<f64>); 3]);
const PAPER_TABLE1_REFERENCE: [PaperRow; 9] = [
    (
        "ICP-po2po",
        "icp-po2po",
        [(Some(7.36), Some(3.41)), (Some(5.17), Some(3.35)), (Some(10.04), Some(4.93))],
    ),
    (
        "ICP-po2pl",
        "icp-po2pl",
        [(Some(4.74), Some(1.93)), (Some(1.55), Some(1.42)), (Some(4.42), Some(2.14))],
    ),
    ("GICP", "gicp", [(Some(1.92), Some(0.73)), (Some(0.64), Some(0.45)), (Some(1.58), Some(0.75))]),
    ("CLS", "", [(Some(2.12), Some(0.91)), (Some(1.04), Some(0.73)), (Some(2.14), Some(1.05))]),
    ("LOAM", "", [(Some(0.84), Some(0.46)), (Some(0.63), Some(0.50)), (Some(1.12), Some(0.44))]),
    ("Velas et al.", "", [(Some(3.15), None), (Some(1.77), None), (Some(2.89), None)]),
    ("DeepPCO (04: 2.84 / 3.07, 10: 2.41 / 6.70 only)", "", [(None, None), (None, None), (None, None)]),
    ("LO-Net", "", [(Some(1.33), Some(0.69)), (Some(1.70), Some(0.89)), (Some(2.12), Some(0.77))]),
    (
        "LodoNet (the paper's)",
        "lodonet",
        [(Some(1.27), Some(0.66)), (Some(1.86), Some(1.64)), (Some(2.04), Some(0.97))],
    ),
];

/// The paper's Table 1 as a labelled reference block, methods as rows: what the paper printed for real KITTI,
/// not comparable run-for-run with the simulated drive above (other scenes, other scans, another implementation).
pub fn paper_reference_block() -> String {
    let cell = |v: Option<f64>| v.map_or("–".to_string(), |x| format!("{x:.2}"));
    let mut md = String::from(
        "**Reference: KITTI, from the paper, not comparable run-for-run.** The LodoNet paper's Table 1 as printed \
         (real KITTI 00–10, each method's own implementation; t_rel [%] / r_rel [deg/100 m], \"–\" = not given, \"/\" in the paper). \
         It shows the scale of the figures on real data, not how the rows above rank: the drive above is simulated.\n\n\
         | method (paper) | lodo's row | average 00–10 | 07 | 08 |\n|---|---|---:|---:|---:|\n",
    );
    for (name, ours, figs) in PAPER_TABLE1_REFERENCE {
        let ours = if ours.is_empty() { "–".to_string() } else { format!("`{ours}`") };
        let cols: Vec<String> = figs.iter().map(|(t, r)| format!("{} / {}", cell(*t), cell(*r))).collect();
        md.push_str(&format!("| {name} | {ours} | {} |\n", cols.join(" | ")));
    }
    md
}

/// A one-line description of this machine (CPU model, cores, memory).
pub fn machine_description() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let mem_gib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemTotal"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse::<f64>().ok()))
        })
        .map(|kib| kib / 1024.0 / 1024.0)
        .unwrap_or(0.0);
    format!("{cpu}, {cores} cores, {mem_gib:.0} GiB")
}

fn sorted_pngs(dir: &Path) -> Vec<PathBuf> {
    let mut pngs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "png"))
                .collect()
        })
        .unwrap_or_default();
    pngs.sort();
    pngs
}

/// Write `report.md` and `report.html` into `report_dir` and return the HTML page's path.
pub fn write_demo_report(
    report_dir: &Path,
    stages: &[StageRecord],
    costs: &[MethodCost],
    seeds: &[String],
    flag: &str,
) -> Result<PathBuf> {
    let mut md = String::new();
    writeln!(
        md,
        "# lodo demo report{}\n",
        if flag.is_empty() { String::new() } else { format!(" ({})", flag.trim()) }
    )?;
    writeln!(md, "Machine: {}.\n", machine_description())?;
    writeln!(
        md,
        "LodoNet and the geometric baselines on a simulated test sequence whose world style was not used for \
         training. KITTI odometry metrics: t_rel in %, r_rel in deg/100 m, over 100–800 m segments.\n"
    )?;
    let metrics = report_dir.join("metrics.json");
    match methods_table(&metrics, costs) {
        Ok(t) => writeln!(
            md,
            "## At a glance\n\nOne row per method, pooled over the test sequences (`{}` is the peer, KISS-ICP, \
             when it could be installed). frames/s = frames over the method's stage wall time, start-up and scan \
             reading included (\"–\": stage reused from an earlier run).\n\n{t}",
            crate::peer::KISS_ICP_LABEL
        )?,
        Err(err) => writeln!(md, "## At a glance\n\n(no table: {err:#})\n")?,
    }
    writeln!(md, "{}", paper_reference_block())?;
    let sequences = match results_tables(&metrics) {
        Ok((n, t)) => {
            if n > 1 {
                writeln!(md, "## Results per sequence\n\n{t}")?;
            }
            n
        }
        Err(err) => {
            writeln!(md, "## Results per sequence\n\n(no results table: {err:#})\n")?;
            0
        }
    };
    // One sequence: its drift plot and the pooled one are the same picture; show it once.
    let pngs: Vec<PathBuf> = sorted_pngs(&report_dir.join("plots"))
        .into_iter()
        .filter(|p| sequences != 1 || p.file_name().is_none_or(|n| n != "errors_pooled.png"))
        .collect();
    if !pngs.is_empty() {
        writeln!(md, "## Plots\n")?;
        for p in &pngs {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            writeln!(md, "![{name}](plots/{name})\n")?;
        }
    }
    writeln!(md, "## Stages\n")?;
    writeln!(md, "| stage | wall time [s] | peak memory [MiB] | note |")?;
    writeln!(md, "|---|---:|---:|---|")?;
    for s in stages {
        writeln!(
            md,
            "| {} | {:.1} | {:.0} | {} |",
            s.name,
            s.wall_s,
            s.peak_rss_mib,
            if s.reused { "reused from an earlier run" } else { "" }
        )?;
    }
    writeln!(md, "\n## How to redo it\n")?;
    writeln!(
        md,
        "`cargo xtask demo{}` reruns everything (finished stages are reused; delete the output folder to start over). The exact commands:\n",
        flag
    )?;
    writeln!(md, "```sh")?;
    for s in stages {
        writeln!(md, "{}", s.command)?;
    }
    writeln!(md, "```\n")?;
    writeln!(md, "Seeds:\n")?;
    for s in seeds {
        writeln!(md, "- {s}")?;
    }
    let md_path = report_dir.join("report.md");
    write_atomic(&md_path, &md)?;

    let parser = pulldown_cmark::Parser::new_ext(&md, pulldown_cmark::Options::ENABLE_TABLES);
    let mut body = String::new();
    pulldown_cmark::html::push_html(&mut body, parser);
    let html = format!(
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>lodo demo report</title>\n<style>\
         body{{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.4}}\
         table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 8px}}\
         img{{max-width:100%}}pre{{background:#f4f4f4;padding:1em;overflow-x:auto}}</style></head>\n<body>\n{body}</body></html>\n"
    );
    let html_path = report_dir.join("report.html");
    write_atomic(&html_path, &html)?;
    Ok(html_path)
}

fn fmt(v: &serde_json::Value, digits: usize) -> String {
    v.as_f64().map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "–".into())
}

/// The per-sequence figures from `lodo eval`'s metrics.json, one row per sequence and method (methods as rows,
/// not one column pair per method), then the mean of the sequences per method (what the paper's Table 1
/// "average" row is). Returns the number of sequences and the table.
pub fn results_tables(metrics: &Path) -> Result<(usize, String)> {
    let (json, methods) = read_metrics(metrics)?;
    let sequences = json["sequences"].as_array().cloned().unwrap_or_default();
    let mut md = String::new();
    writeln!(
        md,
        "KITTI devkit drift over 100–800 m segments (t_rel in %, r_rel in deg/100 m; \"–\": no segment), \
         frame-to-frame error and ATE after SE(3) alignment, per sequence:\n"
    )?;
    writeln!(
        md,
        "| seq | path [m] | method | t_rel [%] | r_rel [deg/100 m] | t mean / median / RMSE [cm] | r mean [deg] | \
         ATE RMSE [m] |"
    )?;
    writeln!(md, "|---|---:|---|---:|---:|---:|---:|---:|")?;
    for s in &sequences {
        for m in &methods {
            let e = &s["methods"][m];
            writeln!(
                md,
                "| {} | {} | {m} | {} | {} | {} / {} / {} | {} | {} |",
                s["name"].as_str().unwrap_or("?"),
                fmt(&s["path_length_m"], 0),
                fmt(&e["t_rel_pct"], 2),
                fmt(&e["r_rel_deg_per_100m"], 3),
                fmt(&e["rpe"]["t_mean_cm"], 2),
                fmt(&e["rpe"]["t_median_cm"], 2),
                fmt(&e["rpe"]["t_rmse_cm"], 2),
                fmt(&e["rpe"]["r_mean_deg"], 3),
                fmt(&e["ate"]["rmse_m"], 2)
            )?;
        }
    }
    writeln!(md, "\nMean of the sequences (as the paper's \"average\" row):\n")?;
    writeln!(md, "| method | t_rel [%] | r_rel [deg/100 m] |\n|---|---:|---:|")?;
    for m in &methods {
        let p = &json["pooled"][m];
        writeln!(
            md,
            "| {m} | {} | {} |",
            fmt(&p["mean_of_sequences_t_rel_pct"], 2),
            fmt(&p["mean_of_sequences_r_rel_deg_per_100m"], 3)
        )?;
    }
    Ok((sequences.len(), md))
}

pub(crate) fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}
