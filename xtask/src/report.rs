//! The demo's report: `report.md` and `report.html` (the same content) beside the plots `lodo eval` wrote.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::stages::StageRecord;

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
    seeds: &[String],
    quick: bool,
) -> Result<PathBuf> {
    let mut md = String::new();
    writeln!(md, "# lodo demo report{}\n", if quick { " (quick mode)" } else { "" })?;
    writeln!(md, "Machine: {}.\n", machine_description())?;
    writeln!(
        md,
        "LodoNet and the geometric baselines on a simulated test sequence whose world style was not used for \
         training. KITTI odometry metrics: t_rel in %, r_rel in deg/100 m, over 100–800 m segments.\n"
    )?;
    let table = report_dir.join("table.md");
    match std::fs::read_to_string(&table) {
        Ok(t) => {
            writeln!(md, "## Results\n\n{t}\n")?;
        }
        Err(_) => writeln!(md, "## Results\n\n(`lodo eval` wrote no table.md; see metrics.json)\n")?,
    }
    let pngs = sorted_pngs(report_dir);
    if !pngs.is_empty() {
        writeln!(md, "## Plots\n")?;
        for p in &pngs {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            writeln!(md, "![{name}]({name})\n")?;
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
        if quick { " --quick" } else { "" }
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

fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}
