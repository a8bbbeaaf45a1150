//! Writing a whole report folder.

use std::path::{Path, PathBuf};

use crate::{EvalError, Evaluation, format_tables, metrics_json_string, plots};

/// Options of [`write_report`].
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// Draw the plots (needs a font: see [`plots::check_font`]).
    pub plots: bool,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self { plots: true }
    }
}

/// What [`write_report`] wrote.
#[derive(Debug, Clone)]
pub struct ReportFiles {
    /// `metrics.json`.
    pub metrics_json: PathBuf,
    /// `table.txt` (the tables as printed).
    pub table: PathBuf,
    /// The plots (PNG and SVG), in `plots/`.
    pub plots: Vec<PathBuf>,
}

/// Write `out_dir/metrics.json`, `out_dir/table.txt` and (unless disabled) `out_dir/plots/*.{png,svg}`.
///
/// The folder is created if missing; every file is written atomically. A missing font is an error
/// ([`EvalError::NoFont`]) raised *after* the JSON and the table are written, so the numbers survive.
pub fn write_report(
    eval: &Evaluation,
    out_dir: &Path,
    options: &ReportOptions,
) -> Result<ReportFiles, EvalError> {
    std::fs::create_dir_all(out_dir)
        .map_err(|source| EvalError::Io { path: out_dir.to_path_buf(), source })?;
    let metrics_json = out_dir.join("metrics.json");
    lodo_kitti::write_atomic(&metrics_json, metrics_json_string(eval).as_bytes())?;
    let table = out_dir.join("table.txt");
    lodo_kitti::write_atomic(&table, format_tables(eval).as_bytes())?;
    let plots = if options.plots { plots::write_plots(eval, &out_dir.join("plots"))? } else { Vec::new() };
    Ok(ReportFiles { metrics_json, table, plots })
}
