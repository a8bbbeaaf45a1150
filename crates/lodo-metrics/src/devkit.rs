//! t_rel / r_rel as the official KITTI odometry devkit computes them (`evaluate_odometry.cpp`, functions
//! `trajectoryDistances`, `lastFrameFromSegmentLength`, `rotationError`, `translationError`,
//! `calcSequenceErrors`, `saveErrorPlots`, `saveStats`).
//!
//! Faithful details, each kept on purpose:
//! - distances along the path come from the ground truth, accumulated in single precision (`float`) as the devkit
//!   does, and the end frame is the first frame whose distance exceeds `dist[first] + len` (strictly), so the same
//!   segments are chosen as by the devkit;
//! - a segment starts every [`STEP_FRAMES`] = 10 frames, for each length in [`SEGMENT_LENGTHS_M`];
//! - `E = (P_est[f]⁻¹ · P_est[l])⁻¹ · (P_gt[f]⁻¹ · P_gt[l])`, `t_err = ‖t_E‖ / len`,
//!   `r_err = acos(clamp(0.5·(trace(R_E) − 1), −1, 1)) / len`;
//! - `speed = len / (0.1 · (l − f + 1))` in m/s (the devkit counts frames inclusively; 10 Hz);
//! - the sequence and overall figures are plain means over all segments (pooled, not per-sequence averages);
//! - the per-length and per-speed breakdowns use the devkit's bins (`|len − L| < 1`, `|speed − s| < 2 m/s` for
//!   s = 2, 4, …, 24 m/s, so speed bins overlap) and drop bins with fewer than [`MIN_SEGMENTS_PER_BIN`] segments.
//!
//! Errors are computed in double precision (the devkit stores them as `float`; the difference is ~1e-7 relative).

use nalgebra::Isometry3;

use crate::Result;
use crate::check_trajectories;

/// The devkit's segment lengths in metres.
pub const SEGMENT_LENGTHS_M: [f64; 8] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0];

/// A segment starts every this many frames (one second of KITTI data).
pub const STEP_FRAMES: usize = 10;

/// The frame period the devkit assumes for speeds (KITTI's 10 Hz).
pub const FRAME_PERIOD_S: f64 = 0.1;

/// The devkit's speed bin centres in m/s (2, 4, …, 24; plotted ×3.6 as km/h).
pub const SPEED_BIN_CENTERS_MPS: [f64; 12] =
    [2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0, 22.0, 24.0];

/// A breakdown bin needs at least this many segments (the devkit's `num > 2.5`).
pub const MIN_SEGMENTS_PER_BIN: usize = 3;

/// The error of one devkit segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentError {
    /// First frame of the segment.
    pub first_frame: usize,
    /// Last frame: the first frame farther than `length_m` along the ground-truth path.
    pub last_frame: usize,
    /// Nominal segment length (100…800 m).
    pub length_m: f64,
    /// ‖t_E‖ / length (metres per metre; ×100 for %).
    pub t_err_ratio: f64,
    /// angle(R_E) / length in radians per metre.
    pub r_err_rad_per_m: f64,
    /// length / (0.1 s · frames in the segment), in m/s, rounded to `f32` as the devkit stores it.
    pub speed_mps: f64,
}

/// Cumulative distance along the path at each frame (metres), in the devkit's single precision.
pub fn trajectory_distances(poses: &[Isometry3<f64>]) -> Vec<f64> {
    distances_f32(poses).into_iter().map(f64::from).collect()
}

fn distances_f32(poses: &[Isometry3<f64>]) -> Vec<f32> {
    let mut dist = Vec::with_capacity(poses.len());
    if poses.is_empty() {
        return dist;
    }
    dist.push(0.0f32);
    for i in 1..poses.len() {
        let a = poses[i - 1].translation.vector;
        let b = poses[i].translation.vector;
        // As the devkit: differences taken in double, stored as float, squared and summed in float.
        let dx = (a.x - b.x) as f32;
        let dy = (a.y - b.y) as f32;
        let dz = (a.z - b.z) as f32;
        dist.push(dist[i - 1] + (dx * dx + dy * dy + dz * dz).sqrt());
    }
    dist
}

/// The first frame at or after `first_frame` whose path distance exceeds `dist[first_frame] + length_m`;
/// `None` when the path ends before (the devkit's `-1`).
pub fn last_frame_from_segment_length(dist: &[f64], first_frame: usize, length_m: f64) -> Option<usize> {
    let start = *dist.get(first_frame)? as f32;
    let target = start + length_m as f32;
    (first_frame..dist.len()).find(|&i| (dist[i] as f32) > target)
}

/// The devkit's rotation error: `acos(clamp(0.5·(trace(R) − 1), −1, 1))` in radians.
pub fn devkit_rotation_error_rad(pose_error: &Isometry3<f64>) -> f64 {
    let r = pose_error.rotation.to_rotation_matrix();
    let m = r.matrix();
    let d = 0.5 * (m[(0, 0)] + m[(1, 1)] + m[(2, 2)] - 1.0);
    d.clamp(-1.0, 1.0).acos()
}

/// All devkit segments of one sequence (the devkit's `calcSequenceErrors`), in the devkit's order: by first
/// frame, then by length. Empty when the ground-truth path is shorter than 100 m.
pub fn segment_errors(gt: &[Isometry3<f64>], est: &[Isometry3<f64>]) -> Result<Vec<SegmentError>> {
    check_trajectories(gt, est)?;
    let dist = trajectory_distances(gt);
    let mut out = Vec::new();
    for first_frame in (0..gt.len()).step_by(STEP_FRAMES) {
        for &length_m in &SEGMENT_LENGTHS_M {
            let Some(last_frame) = last_frame_from_segment_length(&dist, first_frame, length_m) else {
                continue;
            };
            let delta_gt = gt[first_frame].inverse() * gt[last_frame];
            let delta_est = est[first_frame].inverse() * est[last_frame];
            let pose_error = delta_est.inverse() * delta_gt;
            let r_err = devkit_rotation_error_rad(&pose_error);
            let t_err = pose_error.translation.vector.norm();
            let num_frames = (last_frame - first_frame + 1) as f64;
            let speed_mps = f64::from((length_m / (FRAME_PERIOD_S * num_frames)) as f32);
            out.push(SegmentError {
                first_frame,
                last_frame,
                length_m,
                t_err_ratio: t_err / length_m,
                r_err_rad_per_m: r_err / length_m,
                speed_mps,
            });
        }
    }
    Ok(out)
}

/// Pooled drift over a set of segments: the devkit's `saveStats` (a plain mean over segments), in the units
/// papers report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drift {
    /// Number of segments pooled.
    pub segments: usize,
    /// Mean translational error in % (mean of ‖t_E‖ / len, ×100); `None` without segments.
    pub t_rel_pct: Option<f64>,
    /// Mean rotational error in degrees per 100 m; `None` without segments.
    pub r_rel_deg_per_100m: Option<f64>,
}

impl Drift {
    /// Pool the given segments.
    pub fn from_segments<'a>(segments: impl IntoIterator<Item = &'a SegmentError>) -> Self {
        let (mut n, mut t, mut r) = (0usize, 0.0f64, 0.0f64);
        for s in segments {
            n += 1;
            t += s.t_err_ratio;
            r += s.r_err_rad_per_m;
        }
        if n == 0 {
            return Self { segments: 0, t_rel_pct: None, r_rel_deg_per_100m: None };
        }
        let nf = n as f64;
        Self {
            segments: n,
            t_rel_pct: Some(100.0 * t / nf),
            r_rel_deg_per_100m: Some((r / nf).to_degrees() * 100.0),
        }
    }
}

/// One bin of a per-length or per-speed breakdown (only bins with ≥ [`MIN_SEGMENTS_PER_BIN`] segments exist).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriftBin {
    /// Bin centre: segment length in metres, or speed in m/s.
    pub center: f64,
    /// Segments in the bin.
    pub segments: usize,
    /// Mean translational error in %.
    pub t_rel_pct: f64,
    /// Mean rotational error in degrees per 100 m.
    pub r_rel_deg_per_100m: f64,
}

fn bin<'a>(center: f64, members: impl Iterator<Item = &'a SegmentError>) -> Option<DriftBin> {
    let d = Drift::from_segments(members);
    match (d.t_rel_pct, d.r_rel_deg_per_100m) {
        (Some(t_rel_pct), Some(r_rel_deg_per_100m)) if d.segments >= MIN_SEGMENTS_PER_BIN => {
            Some(DriftBin { center, segments: d.segments, t_rel_pct, r_rel_deg_per_100m })
        }
        _ => None,
    }
}

/// Error against path length, as the devkit's `*_tl` / `*_rl` plots: one bin per length in
/// [`SEGMENT_LENGTHS_M`] (centre in metres).
pub fn drift_by_length(segments: &[SegmentError]) -> Vec<DriftBin> {
    SEGMENT_LENGTHS_M
        .iter()
        .filter_map(|&len| bin(len, segments.iter().filter(|s| (s.length_m - len).abs() < 1.0)))
        .collect()
}

/// Error against speed, as the devkit's `*_ts` / `*_rs` plots: bins centred on 2, 4, …, 24 m/s, each holding the
/// segments within ±2 m/s (centre in m/s; the devkit plots it ×3.6 in km/h).
pub fn drift_by_speed(segments: &[SegmentError]) -> Vec<DriftBin> {
    SPEED_BIN_CENTERS_MPS
        .iter()
        .filter_map(|&c| {
            let c32 = c as f32;
            bin(c, segments.iter().filter(move |s| ((s.speed_mps as f32) - c32).abs() < 2.0))
        })
        .collect()
}
