//! Odometry evaluation reports for lodo: runs the KITTI metrics of [`lodo_metrics`] over sequences ×
//! methods ([`evaluate`]), prints the results table in the layout of the paper's Table 1 ([`format_tables`]),
//! writes `metrics.json` ([`metrics_json`]) and draws the devkit's plots as PNG and SVG ([`plots`]);
//! [`write_report`] does all of it into one folder. [`load`] finds and reads pose files for the `lodo eval`
//! command (pairs of files, or a KITTI dataset with one results folder per method).
//!
//! ```no_run
//! # fn main() -> Result<(), lodo_eval::EvalError> {
//! use lodo_eval::{SequenceInput, ReportOptions, evaluate, write_report};
//! let gt = lodo_kitti::read_poses("poses/07.txt".as_ref())?;
//! let est = lodo_kitti::read_poses("results/07.txt".as_ref())?;
//! let eval = evaluate(vec!["lodo".into()], vec![SequenceInput { name: "07".into(), gt, estimates: vec![est] }])?;
//! print!("{}", lodo_eval::format_tables(&eval));
//! write_report(&eval, "report".as_ref(), &ReportOptions::default())?;
//! # Ok(()) }
//! ```
//!
//! Plots need a TrueType font found by fontconfig (Debian: `fonts-dejavu-core`); without one, [`write_report`]
//! still writes the numbers and then returns [`EvalError::NoFont`].
//!
//! Architecture invariant: depends on `lodo-metrics` (the figures) and `lodo-kitti` (pose files) only among the
//! lodo crates, and on neither OpenCV nor libtorch; those two stay free of plotting and JSON.

mod error;
mod eval;
mod json;
pub mod load;
pub mod plots;
mod report;
mod table;

pub use error::EvalError;
pub use eval::{Evaluation, MeanOfSequences, MethodSummary, SequenceInput, SequenceResult, evaluate};
pub use json::{
    AteJson, BinJson, MethodJson, MetricsJson, PooledJson, RpeJson, SCHEMA_VERSION, SequenceJson,
    metrics_json, metrics_json_string,
};
pub use report::{ReportFiles, ReportOptions, write_report};
pub use table::{format_drift_table, format_rpe_table, format_tables};
