//! `lodo mkp-floor --data CACHE --sequences 10`: the ceiling of every method built on the MKPs.
//!
//! A perfect selection — the rows whose ground-truth residual `‖next_from_prev · p − q‖` is below
//! `--threshold-m` — and a plain Kabsch fit on them. No learned or robust estimator can beat this on the same rows,
//! so its drift is the floor of LodoNet, `lodonet-kabsch`, `mkp-ransac` and `linearized` alike. The command prints
//! per sequence: the frame-to-frame error, the KITTI devkit drift of the composed trajectory (LiDAR frame), the
//! mean signed rotation error per axis (roll, pitch, yaw of `estimate · truth⁻¹`: a bias shows here long before it
//! shows in the mean absolute error), and the mean vertical residual `(q − T·p)_z` of the oracle rows ahead of and
//! behind the car, by elevation — the signature of ring-snapped heights (docs/frontend.md, "Pitch bias").

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use lodo_kitti::metrics::evaluate_sequence;
use lodo_mkp::SequenceDataset;
use lodo_register::kabsch;
use nalgebra::{Isometry3, Point3, Vector3};

/// Arguments of `lodo mkp-floor`.
#[derive(clap::Args)]
pub struct Args {
    /// A `lodo preprocess` cache (holds `XX.safetensors` with ground truth).
    #[arg(long)]
    data: PathBuf,
    /// Comma-separated sequence ids.
    #[arg(long, value_delimiter = ',', required = true)]
    sequences: Vec<String>,
    /// Oracle inlier threshold on the ground-truth residual, metres (the selection label's default).
    #[arg(long, default_value_t = 0.3)]
    threshold_m: f32,
}

/// Elevation bins of the vertical-residual breakdown, degrees (lower, upper).
const ELEVATION_BINS_DEG: [(f64, f64); 4] = [(-3.0, 3.0), (-8.0, -3.0), (-15.0, -8.0), (-25.0, -15.0)];

/// Running mean.
#[derive(Default, Clone, Copy)]
struct Mean {
    sum: f64,
    n: usize,
}

impl Mean {
    fn add(&mut self, v: f64) {
        self.sum += v;
        self.n += 1;
    }
    fn get(&self) -> Option<f64> {
        (self.n > 0).then(|| self.sum / self.n as f64)
    }
    fn cm(&self) -> String {
        self.get().map_or("–".into(), |v| format!("{:+.2} ({})", v * 100.0, self.n))
    }
}

/// The oracle figures of one sequence.
struct Floor {
    pairs: usize,
    rows_per_pair: f64,
    no_estimate: usize,
    t_cm: f64,
    r_deg: f64,
    t_rel_pct: Option<f64>,
    r_rel: Option<f64>,
    rpy_bias_deg: Vector3<f64>,
    dz_ahead: Mean,
    dz_behind: Mean,
    dz_ahead_by_elevation: [Mean; ELEVATION_BINS_DEG.len()],
}

fn floor(ds: &SequenceDataset, threshold_m: f32) -> Result<Floor> {
    let (Some(res), Some(gt)) = (ds.residual_m.as_ref(), ds.next_from_prev.as_ref()) else {
        bail!(
            "the dataset has no ground truth (residual_m / next_from_prev): preprocess a sequence with poses"
        );
    };
    let r = ds.rows_per_pair;
    let (mut est, mut no_estimate, mut rows_used) = (Vec::with_capacity(gt.len()), 0, 0usize);
    let mut rpy = Vector3::zeros();
    let (mut dz_ahead, mut dz_behind) = (Mean::default(), Mean::default());
    let mut by_elev = [Mean::default(); ELEVATION_BINS_DEG.len()];
    let mut last = Isometry3::identity();
    for (p, truth) in gt.iter().enumerate() {
        let mut rows = Vec::new();
        for k in 0..r {
            let i = p * r + k;
            if ds.mask[i] == 1 && res[i] >= 0.0 && res[i] < threshold_m {
                rows.push(std::array::from_fn::<f32, 6, _>(|j| ds.mkps[i * 6 + j]));
            }
        }
        rows_used += rows.len();
        for m in &rows {
            let prev = Point3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
            let next = Vector3::new(f64::from(m[3]), f64::from(m[4]), f64::from(m[5]));
            let dz = (next - (truth * prev).coords).z;
            let elev = prev.z.atan2(prev.x.hypot(prev.y)).to_degrees();
            if prev.x > 5.0 {
                dz_ahead.add(dz);
                for (b, &(lo, hi)) in by_elev.iter_mut().zip(&ELEVATION_BINS_DEG) {
                    if elev >= lo && elev < hi {
                        b.add(dz);
                    }
                }
            } else if prev.x < -5.0 {
                dz_behind.add(dz);
            }
        }
        let m = match kabsch(&rows, None) {
            Ok(reg) => reg.next_from_prev,
            Err(e) if e.is_no_estimate() => {
                no_estimate += 1;
                last
            }
            Err(e) => return Err(e).with_context(|| format!("pair {p}")),
        };
        rpy += (m.rotation * truth.rotation.inverse()).scaled_axis();
        last = m;
        est.push(m);
    }
    let n = gt.len().max(1) as f64;
    let metrics =
        evaluate_sequence(&lodo_kitti::poses_from_motions(gt), &lodo_kitti::poses_from_motions(&est))?;
    let k = metrics.pair_errors.len().max(1) as f64;
    Ok(Floor {
        pairs: gt.len(),
        rows_per_pair: rows_used as f64 / n,
        no_estimate,
        t_cm: metrics.pair_errors.iter().map(|e| e.t_err_m).sum::<f64>() / k * 100.0,
        r_deg: metrics.pair_errors.iter().map(|e| e.r_err_rad.to_degrees()).sum::<f64>() / k,
        t_rel_pct: metrics.drift.t_rel_pct,
        r_rel: metrics.drift.r_rel_deg_per_100m,
        rpy_bias_deg: rpy / n * 180.0 / std::f64::consts::PI,
        dz_ahead,
        dz_behind,
        dz_ahead_by_elevation: by_elev,
    })
}

/// Run `lodo mkp-floor`.
pub fn run(args: Args) -> Result<()> {
    println!(
        "oracle selection (ground-truth residual < {} m) + Kabsch; rotation bias = mean of estimate · truth⁻¹ \
         (LiDAR x forward, y left, z up)",
        args.threshold_m
    );
    println!(
        "| sequence | pairs | oracle rows / pair | per pair t [cm] / r [°] | t_rel [%] / r_rel [°/100 m] | \
         bias roll / pitch / yaw [°] | no estimate |"
    );
    println!("|---|---:|---:|---|---|---|---:|");
    let mut floors = Vec::new();
    for id in &args.sequences {
        let path = args.data.join(format!("{id}.safetensors"));
        let ds = SequenceDataset::read(&path)?;
        let f = floor(&ds, args.threshold_m).with_context(|| format!("{}", path.display()))?;
        let fmt = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.2}"));
        println!(
            "| {id} | {} | {:.0} | {:.2} / {:.3} | {} / {} | {:+.4} / {:+.4} / {:+.4} | {} |",
            f.pairs,
            f.rows_per_pair,
            f.t_cm,
            f.r_deg,
            fmt(f.t_rel_pct),
            fmt(f.r_rel),
            f.rpy_bias_deg.x,
            f.rpy_bias_deg.y,
            f.rpy_bias_deg.z,
            f.no_estimate
        );
        floors.push((id, f));
    }
    println!();
    println!("mean vertical residual (q − T_gt·p)_z of the oracle rows, cm (rows):");
    let bins: Vec<String> =
        ELEVATION_BINS_DEG.iter().map(|(lo, hi)| format!("ahead, {lo:+.0}…{hi:+.0}°")).collect();
    println!("| sequence | ahead (x > 5 m) | behind (x < −5 m) | {} |", bins.join(" | "));
    println!("|---|---|---|{}", "---|".repeat(bins.len()));
    for (id, f) in &floors {
        let e: Vec<String> = f.dz_ahead_by_elevation.iter().map(Mean::cm).collect();
        println!("| {id} | {} | {} | {} |", f.dz_ahead.cm(), f.dz_behind.cm(), e.join(" | "));
    }
    Ok(())
}
