//! Running the metrics over sequences × methods, and pooling per method.

use lodo_metrics::{
    Ate, Drift, DriftBin, Rpe, SegmentError, SequenceMetrics, check_trajectory, drift_by_length,
    drift_by_speed, evaluate_sequence,
};
use nalgebra::Isometry3;

use crate::EvalError;

/// One sequence to evaluate: its ground truth and one estimate per method (same order as the method labels).
/// Poses are in the KITTI pose-file frame (`cam0_from_cam_i`), as [`lodo_kitti::read_poses`] returns them.
#[derive(Debug, Clone)]
pub struct SequenceInput {
    /// Sequence name, e.g. "07".
    pub name: String,
    /// Ground-truth poses.
    pub gt: Vec<Isometry3<f64>>,
    /// One trajectory per method, each with as many poses as `gt`.
    pub estimates: Vec<Vec<Isometry3<f64>>>,
}

/// The metrics of one sequence for every method.
#[derive(Debug, Clone)]
pub struct SequenceResult {
    /// The input (kept for the plots).
    pub input: SequenceInput,
    /// One entry per method.
    pub metrics: Vec<SequenceMetrics>,
}

/// The mean of the per-sequence t_rel / r_rel (what the "average" row of the paper's Table 1 is), over the
/// sequences that have at least one segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanOfSequences {
    /// Sequences with at least one segment (the others are left out of the mean).
    pub sequences: usize,
    /// Mean t_rel in %; `None` when no sequence has a segment.
    pub t_rel_pct: Option<f64>,
    /// Mean r_rel in deg / 100 m; `None` when no sequence has a segment.
    pub r_rel_deg_per_100m: Option<f64>,
}

/// Everything about one method over all sequences.
#[derive(Debug, Clone)]
pub struct MethodSummary {
    /// The method label.
    pub label: String,
    /// t_rel / r_rel pooled over every segment of every sequence (the devkit's overall figure).
    pub drift: Drift,
    /// The mean of the per-sequence figures.
    pub mean_of_sequences: MeanOfSequences,
    /// Pooled per-length breakdown (the devkit's `avg_tl` / `avg_rl`).
    pub by_length: Vec<DriftBin>,
    /// Pooled per-speed breakdown (the devkit's `avg_ts` / `avg_rs`), centres in m/s.
    pub by_speed: Vec<DriftBin>,
    /// Frame-to-frame RPE pooled over every pair of every sequence.
    pub rpe: Option<Rpe>,
    /// ATE pooled over every pose of every sequence (each sequence aligned on its own).
    pub ate: Option<Ate>,
}

/// The whole evaluation: per sequence and pooled per method.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Method labels, in input order.
    pub methods: Vec<String>,
    /// Per-sequence results, in input order.
    pub sequences: Vec<SequenceResult>,
    /// One summary per method.
    pub pooled: Vec<MethodSummary>,
}

impl SequenceResult {
    /// The per-length breakdown of method `m` on this sequence.
    pub fn by_length(&self, m: usize) -> Vec<DriftBin> {
        drift_by_length(&self.metrics[m].segments)
    }
    /// The per-speed breakdown of method `m` on this sequence (centres in m/s).
    pub fn by_speed(&self, m: usize) -> Vec<DriftBin> {
        drift_by_speed(&self.metrics[m].segments)
    }
}

/// Evaluate every method on every sequence.
///
/// Errors name the sequence and method: a label count that does not match, pose counts that differ, non-finite
/// poses, rotations that are not rotations. Sequences too short for the devkit's segments are not errors: their
/// t_rel / r_rel are `None`, and RPE / ATE still exist.
pub fn evaluate(methods: Vec<String>, sequences: Vec<SequenceInput>) -> Result<Evaluation, EvalError> {
    if methods.is_empty() {
        return Err(EvalError::Input("no method to evaluate".into()));
    }
    if sequences.is_empty() {
        return Err(EvalError::Input("no sequence to evaluate".into()));
    }
    let mut names = std::collections::HashSet::new();
    for m in &methods {
        if !names.insert(m.as_str()) {
            return Err(EvalError::Input(format!("method label `{m}` given twice")));
        }
    }
    let mut results = Vec::with_capacity(sequences.len());
    for input in sequences {
        if input.estimates.len() != methods.len() {
            return Err(EvalError::Input(format!(
                "sequence {}: {} estimates for {} methods",
                input.name,
                input.estimates.len(),
                methods.len()
            )));
        }
        check_trajectory("ground truth", &input.gt).map_err(|source| EvalError::Metrics {
            sequence: input.name.clone(),
            method: "ground truth".into(),
            source,
        })?;
        let mut metrics = Vec::with_capacity(methods.len());
        for (label, est) in methods.iter().zip(&input.estimates) {
            metrics.push(evaluate_sequence(&input.gt, est).map_err(|source| EvalError::Metrics {
                sequence: input.name.clone(),
                method: label.clone(),
                source,
            })?);
        }
        results.push(SequenceResult { input, metrics });
    }
    let pooled = methods.iter().enumerate().map(|(m, label)| summarise(label, m, &results)).collect();
    Ok(Evaluation { methods, sequences: results, pooled })
}

fn summarise(label: &str, m: usize, results: &[SequenceResult]) -> MethodSummary {
    let segments: Vec<SegmentError> =
        results.iter().flat_map(|r| r.metrics[m].segments.iter().copied()).collect();
    let per_seq: Vec<(f64, f64)> = results
        .iter()
        .filter_map(|r| Some((r.metrics[m].drift.t_rel_pct?, r.metrics[m].drift.r_rel_deg_per_100m?)))
        .collect();
    let k = per_seq.len();
    let mean_of_sequences = MeanOfSequences {
        sequences: k,
        t_rel_pct: (k > 0).then(|| per_seq.iter().map(|p| p.0).sum::<f64>() / k as f64),
        r_rel_deg_per_100m: (k > 0).then(|| per_seq.iter().map(|p| p.1).sum::<f64>() / k as f64),
    };
    MethodSummary {
        label: label.to_string(),
        drift: Drift::from_segments(&segments),
        mean_of_sequences,
        by_length: drift_by_length(&segments),
        by_speed: drift_by_speed(&segments),
        rpe: Rpe::from_pairs(results.iter().flat_map(|r| r.metrics[m].pair_errors.iter())),
        ate: Ate::from_errors(results.iter().flat_map(|r| r.metrics[m].ate_errors_m.iter())),
    }
}
