//! `lodo mkp-floor --data CACHE --sequences 10`: the ceiling of every method built on the MKPs.
//!
//! A perfect selection — the rows whose ground-truth residual `‖next_from_prev · p − q‖` is below
//! `--threshold-m` — and a plain Kabsch fit on them. No learned or robust estimator can beat this on the same rows,
//! so its drift is the floor of LodoNet, `lodonet-kabsch`, `mkp-ransac` and `linearized` alike. The command prints
//! per sequence: the frame-to-frame error, the KITTI devkit drift of the composed trajectory (LiDAR frame), the
//! mean signed rotation error per axis (roll, pitch, yaw of `estimate · truth⁻¹`: a bias shows here long before it
//! shows in the mean absolute error), and the mean vertical residual `(q − T·p)_z` of the oracle rows ahead of and
//! behind the car, by elevation — the signature of ring-snapped heights (docs/notes/frontend.md, "The MKPs' pitch bias").
//!
//! `--reference RESULTS --kitti ROOT` replaces the ground truth by another trajectory (`RESULTS/XX.txt`, KITTI camera
//! frame, as `lodo odometry` writes it; `ROOT`'s `calib.txt` takes it to the LiDAR frame) for the selection, the
//! errors and the biases, and prints the reference's own bias against the ground truth beside them. Where a
//! dataset's ground truth does not resolve single pairs (kitti-mini 00, docs/methods.md), an independent
//! estimator's trajectory such as `gicp`'s tells whether a bias is the MKPs' or the ground truth's.

use std::path::{Path, PathBuf};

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
    /// Measure against these trajectories instead of the ground truth: a folder of `XX.txt` (KITTI camera frame,
    /// `lodo odometry --out` files), one per sequence. Needs `--kitti` for the calibration.
    #[arg(long, requires = "kitti")]
    reference: Option<PathBuf>,
    /// The KITTI dataset root the cache was made from (its `sequences/XX/calib.txt` takes `--reference` to the
    /// LiDAR frame). Only with `--reference`.
    #[arg(long, requires = "reference")]
    kitti: Option<PathBuf>,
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
    /// With `--reference`: the mean rotation of reference · ground truth⁻¹ per axis, degrees.
    reference_bias_deg: Option<Vector3<f64>>,
}

/// Mean of `a[i] · b[i]⁻¹`'s rotation vector, degrees (roll, pitch, yaw about x, y, z for small angles).
fn rotation_bias_deg(a: &[Isometry3<f64>], b: &[Isometry3<f64>]) -> Vector3<f64> {
    let sum: Vector3<f64> =
        a.iter().zip(b).map(|(a, b)| (a.rotation * b.rotation.inverse()).scaled_axis()).sum();
    sum / a.len().max(1) as f64 * 180.0 / std::f64::consts::PI
}

/// The LiDAR-frame motions of the trajectory file `path` (KITTI camera frame) through the calibration of
/// sequence `id` of `kitti`; as many as the dataset's pairs.
fn reference_motions(path: &Path, kitti: &Path, id: &str, pairs: usize) -> Result<Vec<Isometry3<f64>>> {
    let calib = lodo_kitti::read_calibration(&kitti.join("sequences").join(id).join("calib.txt"))?;
    let cam = lodo_kitti::read_poses(path)?;
    if cam.len() != pairs + 1 {
        bail!(
            "{}: {} poses, but the cache has {pairs} pairs (expected {})",
            path.display(),
            cam.len(),
            pairs + 1
        );
    }
    let lidar = lodo_kitti::lidar_poses_from_cam(&cam, &calib.cam_from_lidar);
    Ok(lodo_kitti::next_from_prev(&lidar))
}

/// The floor of `ds` against `reference` (per pair, LiDAR frame), or against its own ground truth.
fn floor(ds: &SequenceDataset, threshold_m: f32, reference: Option<&[Isometry3<f64>]>) -> Result<Floor> {
    let (Some(res), Some(own_truth)) = (ds.residual_m.as_ref(), ds.next_from_prev.as_ref()) else {
        bail!(
            "the dataset has no ground truth (residual_m / next_from_prev): preprocess a sequence with poses"
        );
    };
    let gt = reference.unwrap_or(own_truth);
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
            if ds.mask[i] != 1 || res[i] < 0.0 {
                continue;
            }
            let row = std::array::from_fn::<f32, 6, _>(|j| ds.mkps[i * 6 + j]);
            let residual_m = match reference {
                None => res[i],
                Some(_) => {
                    let prev = Point3::new(f64::from(row[0]), f64::from(row[1]), f64::from(row[2]));
                    let next = Point3::new(f64::from(row[3]), f64::from(row[4]), f64::from(row[5]));
                    (truth * prev - next).norm() as f32
                }
            };
            if residual_m < threshold_m {
                rows.push(row);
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
        reference_bias_deg: reference.map(|r| rotation_bias_deg(r, own_truth)),
    })
}

/// Run `lodo mkp-floor`.
pub fn run(args: Args) -> Result<()> {
    let against = match &args.reference {
        Some(dir) => format!("the reference trajectories in {}", dir.display()),
        None => "the ground truth".to_string(),
    };
    println!(
        "oracle selection (residual against {against} < {} m) + Kabsch; rotation bias = mean of estimate · \
         reference⁻¹ (LiDAR x forward, y left, z up)",
        args.threshold_m
    );
    let ref_column =
        if args.reference.is_some() { " reference vs ground truth, roll / pitch / yaw [°] |" } else { "" };
    println!(
        "| sequence | pairs | oracle rows / pair | per pair t [cm] / r [°] | t_rel [%] / r_rel [°/100 m] | \
         bias roll / pitch / yaw [°] | no estimate |{ref_column}"
    );
    println!("|---|---:|---:|---|---|---|---:|{}", if ref_column.is_empty() { "" } else { "---|" });
    let rpy = |v: &Vector3<f64>| format!("{:+.4} / {:+.4} / {:+.4}", v.x, v.y, v.z);
    let mut floors = Vec::new();
    for id in &args.sequences {
        let path = args.data.join(format!("{id}.safetensors"));
        let ds = SequenceDataset::read(&path)?;
        let reference = match (&args.reference, &args.kitti) {
            (Some(dir), Some(kitti)) => {
                Some(reference_motions(&dir.join(format!("{id}.txt")), kitti, id, ds.n_pairs())?)
            }
            _ => None,
        };
        let f = floor(&ds, args.threshold_m, reference.as_deref())
            .with_context(|| format!("{}", path.display()))?;
        let fmt = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.2}"));
        println!(
            "| {id} | {} | {:.0} | {:.2} / {:.3} | {} / {} | {} | {} |{}",
            f.pairs,
            f.rows_per_pair,
            f.t_cm,
            f.r_deg,
            fmt(f.t_rel_pct),
            fmt(f.r_rel),
            rpy(&f.rpy_bias_deg),
            f.no_estimate,
            f.reference_bias_deg.as_ref().map_or(String::new(), |b| format!(" {} |", rpy(b)))
        );
        floors.push((id, f));
    }
    println!();
    println!(
        "mean vertical residual (q − T·p)_z of the oracle rows (T: the motion of {against}), cm (rows):"
    );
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
