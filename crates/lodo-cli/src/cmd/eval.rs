//! `lodo eval`: KITTI odometry metrics of one or more methods, as a table, `metrics.json` and plots.
//!
//! ```text
//! lodo eval --gt GT.txt --est EST.txt [--gt … --est …] [--label NAME …] [--out REPORT_DIR] [--json FILE]
//! lodo eval --kitti DIR --results DIR [--results DIR …] [--label NAME …] [--sequences 07,08] [--out …] [--json …]
//! ```
//!
//! Pairs form: estimates are read method by method, one per `--gt` (see `lodo_eval::load`): `--gt a --est x`
//! (one method, one sequence), `--gt a --est x --est y` (two methods on one sequence), `--gt a --gt b --est xa
//! --est xb` (one method, two sequences). Dataset form: ground truth `DIR/poses/XX.txt`; each `--results` folder
//! holds `XX.txt` (or `data/XX.txt`, the devkit layout) for one method, or one subfolder per method.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use lodo_eval::load::{load_dataset, load_pairs};
use lodo_eval::{EvalError, ReportOptions, evaluate, format_tables, metrics_json_string, write_report};

/// Arguments of `lodo eval`.
#[derive(clap::Args)]
pub struct Args {
    /// Ground-truth pose file (KITTI format, camera frame); repeat for several sequences.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["kitti", "results"])]
    gt: Vec<PathBuf>,
    /// Estimated pose file (KITTI format): one per --gt for each method, method by method.
    #[arg(long, value_name = "FILE", requires = "gt")]
    est: Vec<PathBuf>,
    /// KITTI dataset root with ground truth in DIR/poses/XX.txt (or a folder of XX.txt files).
    #[arg(long, value_name = "DIR", requires = "results")]
    kitti: Option<PathBuf>,
    /// Results folder of one method (XX.txt or data/XX.txt), or a folder with one subfolder per method; repeatable.
    #[arg(long, value_name = "DIR", requires = "kitti")]
    results: Vec<PathBuf>,
    /// Comma-separated sequence ids for the dataset form; default: every sequence with ground truth and results.
    #[arg(long, value_delimiter = ',', requires = "kitti")]
    sequences: Vec<String>,
    /// Method names, one per method in order (default: results folder / estimate file names).
    #[arg(long, value_name = "NAME")]
    label: Vec<String>,
    /// Write the report here: metrics.json, table.txt, plots/*.png and *.svg.
    #[arg(long, value_name = "REPORT_DIR")]
    out: Option<PathBuf>,
    /// Also write metrics.json to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Do not draw plots (no font needed).
    #[arg(long)]
    no_plots: bool,
}

/// Run `lodo eval`.
pub fn run(args: Args) -> Result<()> {
    let started = Instant::now();
    let (methods, sequences) = match &args.kitti {
        Some(kitti) => load_dataset(kitti, &args.results, &args.label, &args.sequences)?,
        None => load_pairs(&args.gt, &args.est, &args.label)?,
    };
    let eval = evaluate(methods, sequences)?;
    let frames: usize = eval.sequences.iter().map(|s| s.input.gt.len()).sum();
    let segments: usize = eval.pooled.iter().map(|p| p.drift.segments).sum();
    print!("{}", format_tables(&eval));
    println!(
        "evaluated {} sequence(s) x {} method(s): {frames} frames, {segments} devkit segments, in {:.2} s",
        eval.sequences.len(),
        eval.methods.len(),
        started.elapsed().as_secs_f64()
    );
    if let Some(json) = &args.json {
        if let Some(dir) = json.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        lodo_kitti::write_atomic(json, metrics_json_string(&eval).as_bytes())?;
        println!("wrote {}", json.display());
    }
    if let Some(out) = &args.out {
        let t = Instant::now();
        match write_report(&eval, out, &ReportOptions { plots: !args.no_plots }) {
            Ok(files) => {
                println!(
                    "wrote {}, {} and {} plot files in {} ({:.2} s)",
                    files.metrics_json.display(),
                    files.table.display(),
                    files.plots.len(),
                    out.join("plots").display(),
                    t.elapsed().as_secs_f64()
                );
            }
            Err(e @ EvalError::NoFont { .. }) => {
                return Err(anyhow::Error::new(e).context(format!(
                    "metrics.json and table.txt are in {}, but the plots could not be drawn (pass --no-plots to skip them)",
                    out.display()
                )));
            }
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}
