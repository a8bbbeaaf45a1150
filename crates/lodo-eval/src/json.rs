//! `metrics.json`: every figure per sequence and method, and pooled per method. Missing figures (no segment, no
//! pair) are `null`; no NaN or infinity is ever written.

use std::collections::BTreeMap;

use lodo_metrics::{Ate, DriftBin, Rpe};
use serde::Serialize;

use crate::Evaluation;

/// A number that is `null` unless finite.
fn fin(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// Bump when a field changes meaning.
pub const SCHEMA_VERSION: u32 = 1;

/// The whole file.
#[derive(Debug, Serialize)]
pub struct MetricsJson {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// What the units and definitions are.
    pub definitions: BTreeMap<&'static str, &'static str>,
    /// Method labels in table order.
    pub methods: Vec<String>,
    /// Per sequence.
    pub sequences: Vec<SequenceJson>,
    /// Per method, over all sequences.
    pub pooled: BTreeMap<String, PooledJson>,
}

/// One sequence.
#[derive(Debug, Serialize)]
pub struct SequenceJson {
    /// Sequence name.
    pub name: String,
    /// Poses.
    pub frames: usize,
    /// Ground-truth path length in metres.
    pub path_length_m: Option<f64>,
    /// Per method label.
    pub methods: BTreeMap<String, MethodJson>,
}

/// One method on one sequence.
#[derive(Debug, Serialize)]
pub struct MethodJson {
    /// Devkit segments evaluated (0: the sequence is shorter than 100 m, t_rel / r_rel are null).
    pub segments: usize,
    /// t_rel in %.
    pub t_rel_pct: Option<f64>,
    /// r_rel in deg / 100 m.
    pub r_rel_deg_per_100m: Option<f64>,
    /// Per segment length.
    pub by_length: Vec<BinJson>,
    /// Per speed.
    pub by_speed: Vec<BinJson>,
    /// Frame-to-frame relative pose error; null for a single pose.
    pub rpe: Option<RpeJson>,
    /// Absolute trajectory error after rigid alignment.
    pub ate: Option<AteJson>,
}

/// One method over all sequences.
#[derive(Debug, Serialize)]
pub struct PooledJson {
    /// Devkit segments pooled.
    pub segments: usize,
    /// t_rel in % over all segments of all sequences (the devkit's figure).
    pub t_rel_pct: Option<f64>,
    /// r_rel in deg / 100 m over all segments of all sequences.
    pub r_rel_deg_per_100m: Option<f64>,
    /// Mean of the per-sequence t_rel (the paper's average row), over `mean_of_sequences_count` sequences.
    pub mean_of_sequences_t_rel_pct: Option<f64>,
    /// Mean of the per-sequence r_rel.
    pub mean_of_sequences_r_rel_deg_per_100m: Option<f64>,
    /// Sequences with at least one segment.
    pub mean_of_sequences_count: usize,
    /// Per segment length, pooled.
    pub by_length: Vec<BinJson>,
    /// Per speed, pooled.
    pub by_speed: Vec<BinJson>,
    /// RPE over every pair of every sequence.
    pub rpe: Option<RpeJson>,
    /// ATE over every pose of every sequence (each aligned on its own).
    pub ate: Option<AteJson>,
}

/// A breakdown bin.
#[derive(Debug, Serialize)]
pub struct BinJson {
    /// Segment length in m (by_length) or speed in m/s (by_speed).
    pub center: f64,
    /// Speed in km/h (by_speed only), as the devkit plots it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub center_kmh: Option<f64>,
    /// Segments in the bin.
    pub segments: usize,
    /// t_rel in %.
    pub t_rel_pct: Option<f64>,
    /// r_rel in deg / 100 m.
    pub r_rel_deg_per_100m: Option<f64>,
}

/// RPE figures.
#[derive(Debug, Serialize)]
pub struct RpeJson {
    /// Consecutive pairs.
    pub pairs: usize,
    /// Mean translation error, cm.
    pub t_mean_cm: Option<f64>,
    /// Median translation error, cm.
    pub t_median_cm: Option<f64>,
    /// RMSE of the translation error, cm.
    pub t_rmse_cm: Option<f64>,
    /// Mean rotation error, degrees.
    pub r_mean_deg: Option<f64>,
    /// Median rotation error, degrees.
    pub r_median_deg: Option<f64>,
    /// RMSE of the rotation error, degrees.
    pub r_rmse_deg: Option<f64>,
    /// Pairs lost: more than 20 cm or 2° off (`lodo_metrics::PairError::is_lost`).
    pub lost_pairs: usize,
}

/// ATE figures.
#[derive(Debug, Serialize)]
pub struct AteJson {
    /// Poses.
    pub poses: usize,
    /// RMSE, m.
    pub rmse_m: Option<f64>,
    /// Mean, m.
    pub mean_m: Option<f64>,
    /// Median, m.
    pub median_m: Option<f64>,
    /// Max, m.
    pub max_m: Option<f64>,
}

fn bins(b: &[DriftBin], speed: bool) -> Vec<BinJson> {
    b.iter()
        .map(|b| BinJson {
            center: b.center,
            center_kmh: speed.then_some(b.center * 3.6),
            segments: b.segments,
            t_rel_pct: fin(b.t_rel_pct),
            r_rel_deg_per_100m: fin(b.r_rel_deg_per_100m),
        })
        .collect()
}

fn rpe(r: &Rpe) -> RpeJson {
    RpeJson {
        pairs: r.pairs,
        t_mean_cm: fin(r.t_mean_cm),
        t_median_cm: fin(r.t_median_cm),
        t_rmse_cm: fin(r.t_rmse_cm),
        r_mean_deg: fin(r.r_mean_deg),
        r_median_deg: fin(r.r_median_deg),
        r_rmse_deg: fin(r.r_rmse_deg),
        lost_pairs: r.lost,
    }
}

fn ate(a: &Ate) -> AteJson {
    AteJson {
        poses: a.poses,
        rmse_m: fin(a.rmse_m),
        mean_m: fin(a.mean_m),
        median_m: fin(a.median_m),
        max_m: fin(a.max_m),
    }
}

/// Build the `metrics.json` document.
pub fn metrics_json(eval: &Evaluation) -> MetricsJson {
    let definitions = BTreeMap::from([
        ("t_rel_pct", "KITTI devkit translational drift: mean over segments of |t_E| / length, in %"),
        (
            "r_rel_deg_per_100m",
            "KITTI devkit rotational drift: mean over segments of angle(R_E) / length, in deg per 100 m",
        ),
        (
            "segments",
            "devkit segments of 100..800 m (step 100) starting every 10 frames; path length from ground truth",
        ),
        ("by_length", "devkit breakdown per segment length (center in m), bins with >= 3 segments"),
        (
            "by_speed",
            "devkit breakdown per speed (center in m/s, +-2 m/s, overlapping), bins with >= 3 segments",
        ),
        (
            "rpe",
            "frame-to-frame relative pose error E = (P_i^-1 P_i+1)_est^-1 (P_i^-1 P_i+1)_gt; t in cm, r in deg",
        ),
        ("ate", "absolute trajectory error of positions after rigid (no scale) Umeyama alignment, in m"),
        ("null", "figure does not exist (e.g. no segment of 100 m in a short sequence)"),
    ]);
    let sequences = eval
        .sequences
        .iter()
        .map(|s| SequenceJson {
            name: s.input.name.clone(),
            frames: s.input.gt.len(),
            path_length_m: s.metrics.first().and_then(|m| fin(m.path_length_m)),
            methods: eval
                .methods
                .iter()
                .zip(&s.metrics)
                .enumerate()
                .map(|(i, (label, m))| {
                    (
                        label.clone(),
                        MethodJson {
                            segments: m.drift.segments,
                            t_rel_pct: m.drift.t_rel_pct.and_then(fin),
                            r_rel_deg_per_100m: m.drift.r_rel_deg_per_100m.and_then(fin),
                            by_length: bins(&s.by_length(i), false),
                            by_speed: bins(&s.by_speed(i), true),
                            rpe: m.rpe.as_ref().map(rpe),
                            ate: Some(ate(&m.ate)),
                        },
                    )
                })
                .collect(),
        })
        .collect();
    let pooled = eval
        .pooled
        .iter()
        .map(|p| {
            (
                p.label.clone(),
                PooledJson {
                    segments: p.drift.segments,
                    t_rel_pct: p.drift.t_rel_pct.and_then(fin),
                    r_rel_deg_per_100m: p.drift.r_rel_deg_per_100m.and_then(fin),
                    mean_of_sequences_t_rel_pct: p.mean_of_sequences.t_rel_pct.and_then(fin),
                    mean_of_sequences_r_rel_deg_per_100m: p
                        .mean_of_sequences
                        .r_rel_deg_per_100m
                        .and_then(fin),
                    mean_of_sequences_count: p.mean_of_sequences.sequences,
                    by_length: bins(&p.by_length, false),
                    by_speed: bins(&p.by_speed, true),
                    rpe: p.rpe.as_ref().map(rpe),
                    ate: p.ate.as_ref().map(ate),
                },
            )
        })
        .collect();
    MetricsJson {
        schema_version: SCHEMA_VERSION,
        definitions,
        methods: eval.methods.clone(),
        sequences,
        pooled,
    }
}

/// `metrics.json` as pretty-printed text (with a trailing newline).
pub fn metrics_json_string(eval: &Evaluation) -> String {
    // Serialising plain structs of numbers, strings and maps with string keys cannot fail.
    let mut s = serde_json::to_string_pretty(&metrics_json(eval))
        .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    s.push('\n');
    s
}
