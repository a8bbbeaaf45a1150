//! Odometry evaluation reports for lodo: runs the KITTI metrics of [`lodo_metrics`] over sequences ×
//! methods ([`evaluate`]), prints the results table in the layout of the paper's Table 1 ([`format_tables`]),
//! writes `metrics.json` ([`metrics_json`]) and draws the devkit's plots as PNG and SVG ([`plots`]);
//! [`write_report`] does all of it into one folder. [`load`] finds and reads pose files for the `lodo eval`
//! command (pairs of files, or a KITTI dataset with one results folder per method).
//!
//! ```
//! # fn main() -> Result<(), lodo_eval::EvalError> {
//! use lodo_eval::{ReportOptions, SequenceInput, evaluate, write_report};
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion};
//! // Real use: lodo_kitti::read_poses("poses/07.txt".as_ref())? for the ground truth and each estimate.
//! // Here: 300 m straight ahead at 1 m per frame, and an estimate that moves 1 % too little.
//! let pose = |x: f64| Isometry3::from_parts(Translation3::new(0.0, 0.0, x), UnitQuaternion::identity());
//! let gt: Vec<_> = (0..301).map(|i| pose(i as f64)).collect();
//! let est: Vec<_> = (0..301).map(|i| pose(0.99 * i as f64)).collect();
//! let eval = evaluate(vec!["lodo".into()], vec![SequenceInput { name: "07".into(), gt, estimates: vec![est] }])?;
//! let t_rel = eval.pooled[0].drift.t_rel_pct.expect("segments of 100 and 200 m");
//! assert!((t_rel - 1.0).abs() < 0.02, "t_rel {t_rel}"); // about 1 % (the devkit ends a segment past its length)
//! print!("{}", lodo_eval::format_tables(&eval));
//! let dir = std::env::temp_dir().join(format!("lodo-eval-doc-{}", std::process::id()));
//! write_report(&eval, &dir, &ReportOptions { plots: false, ..ReportOptions::default() })?;
//! assert!(dir.join("metrics.json").exists());
//! # std::fs::remove_dir_all(&dir).ok();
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
