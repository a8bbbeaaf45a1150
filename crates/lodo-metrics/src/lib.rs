//! The KITTI odometry metrics, computed exactly as the official devkit (`evaluate_odometry.cpp`) computes them,
//! plus frame-to-frame relative pose error (RPE) and absolute trajectory error (ATE) for short sequences.
//!
//! Poses in, figures out: every function takes trajectories as slices of `nalgebra::Isometry3<f64>`; nothing
//! here reads or writes a file (pose-file I/O is `lodo-kitti`'s, reports and plots `lodo-eval`'s).
//!
//! All functions take poses in one consistent frame, as KITTI pose files hold them (`cam0_from_cam_i`, the camera
//! frame of frame 0); the devkit evaluates camera-frame poses, so pass the poses of a KITTI pose file unchanged.
//!
//! - [`devkit`]: t_rel / r_rel over 100…800 m segments starting every 10 frames ([`segment_errors`]), pooled means
//!   ([`Drift`]), and the devkit's per-length and per-speed breakdowns ([`drift_by_length`], [`drift_by_speed`]).
//! - [`rpe`]: frame-to-frame errors `E = Δ_est⁻¹ · Δ_gt` with `Δ = P_i⁻¹ · P_{i+1}` ([`frame_to_frame_errors`]),
//!   summarised as mean / median / RMSE in cm and degrees ([`Rpe`]).
//! - [`ate`](mod@ate): positions aligned by the rigid (no-scale) Umeyama fit ([`umeyama_rigid`]), then the RMSE etc. of the
//!   position differences ([`Ate`]).
//!
//! [`evaluate_sequence`] runs all three on one sequence. Inputs are checked first ([`check_trajectories`]):
//! different pose counts, empty trajectories, non-finite values and rotations that are not rotations are typed
//! errors ([`MetricsError`]). Where a figure does not exist (no segment long enough, fewer than two poses) it is
//! `None`, never NaN.
//!
//! ```
//! use lodo_metrics::evaluate_sequence;
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion};
//!
//! // A 300 m straight drive along the camera's z axis, 1 m per frame; the estimate overshoots by 1 %.
//! let drive = |step_m: f64| -> Vec<Isometry3<f64>> {
//!     (0..301)
//!         .map(|i| Isometry3::from_parts(Translation3::new(0.0, 0.0, step_m * i as f64), UnitQuaternion::identity()))
//!         .collect()
//! };
//! let m = evaluate_sequence(&drive(1.0), &drive(1.01))?;
//! let t_rel_pct = m.drift.t_rel_pct.expect("the path is longer than 100 m");
//! assert!((t_rel_pct - 1.0).abs() < 0.02, "{t_rel_pct}");
//! assert!(m.drift.r_rel_deg_per_100m.expect("segments") < 1e-9);
//! # Ok::<(), lodo_metrics::MetricsError>(())
//! ```
//!
//! Architecture invariant: depends on no other lodo crate (nalgebra and thiserror only), does no file I/O, and
//! links neither OpenCV nor libtorch.

mod error;

/// The README's example, compiled and run as a doctest.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
pub mod ate;
pub mod devkit;
pub mod rpe;

use nalgebra::{Isometry3, UnitQuaternion};

pub use ate::{Ate, ate, ate_errors, umeyama_rigid};
pub use devkit::{
    Drift, DriftBin, FRAME_PERIOD_S, MIN_SEGMENTS_PER_BIN, SEGMENT_LENGTHS_M, SPEED_BIN_CENTERS_MPS,
    STEP_FRAMES, SegmentError, devkit_rotation_error_rad, drift_by_length, drift_by_speed,
    last_frame_from_segment_length, segment_errors, trajectory_distances,
};
pub use rpe::{LOST_PAIR_R_DEG, LOST_PAIR_T_M, PairError, Rpe, frame_to_frame_errors};

pub use error::MetricsError;

/// Result alias for this crate.
pub type Result<T, E = MetricsError> = std::result::Result<T, E>;

/// Largest accepted deviation of a pose quaternion's norm from 1. An `Isometry3` built by nalgebra's checked
/// constructors is normalised to ~1e-15; a larger deviation means it was built unchecked from bad numbers.
const UNIT_QUATERNION_TOLERANCE: f64 = 1e-6;

/// Check one trajectory: non-empty, every number finite, every rotation a unit quaternion.
pub fn check_trajectory(trajectory: &'static str, poses: &[Isometry3<f64>]) -> Result<()> {
    if poses.is_empty() {
        return Err(MetricsError::EmptyTrajectory { trajectory });
    }
    for (index, p) in poses.iter().enumerate() {
        let q = p.rotation.as_ref().coords;
        let t = p.translation.vector;
        if !(q.iter().all(|v| v.is_finite()) && t.iter().all(|v| v.is_finite())) {
            return Err(MetricsError::BadPose { trajectory, index, problem: "non-finite value".into() });
        }
        let norm = q.norm();
        if (norm - 1.0).abs() > UNIT_QUATERNION_TOLERANCE {
            return Err(MetricsError::BadPose {
                trajectory,
                index,
                problem: format!("rotation is not orthonormal (quaternion norm {norm:.6}, expected 1)"),
            });
        }
    }
    Ok(())
}

/// Check a ground-truth / estimate pair: both valid ([`check_trajectory`]) and of equal length.
///
/// The devkit refuses a result file whose pose count differs from the ground truth; so does this.
pub fn check_trajectories(gt: &[Isometry3<f64>], est: &[Isometry3<f64>]) -> Result<()> {
    check_trajectory("ground truth", gt)?;
    check_trajectory("estimate", est)?;
    if gt.len() != est.len() {
        return Err(MetricsError::LengthMismatch {
            what: "poses (ground truth vs estimate; the devkit needs one estimated pose per ground-truth pose)",
            left: gt.len(),
            right: est.len(),
        });
    }
    Ok(())
}

/// The rotation angle of a unit quaternion in radians, in [0, π], accurate also for tiny angles (unlike the
/// devkit's `acos` of the trace, which loses precision below ~1e-4 rad; the devkit formula is
/// [`devkit_rotation_error_rad`] and is used for t_rel / r_rel only).
pub fn rotation_angle_rad(q: &UnitQuaternion<f64>) -> f64 {
    let c = q.as_ref().coords;
    2.0 * c.xyz().norm().atan2(c.w.abs())
}

/// Every metric of one sequence.
#[derive(Debug, Clone)]
pub struct SequenceMetrics {
    /// Number of poses.
    pub frames: usize,
    /// Length of the ground-truth path in metres (sum of the distances between consecutive positions, in double
    /// precision; the devkit's single-precision sum, used to choose segment ends, drifts by ~1e-5 over 1 km).
    pub path_length_m: f64,
    /// The devkit's segments (empty when the path is shorter than 100 m).
    pub segments: Vec<SegmentError>,
    /// Pooled t_rel / r_rel over [`Self::segments`] (`None` figures when there is no segment).
    pub drift: Drift,
    /// Frame-to-frame errors, one per consecutive pair.
    pub pair_errors: Vec<PairError>,
    /// Summary of [`Self::pair_errors`]; `None` for a single pose.
    pub rpe: Option<Rpe>,
    /// The rigid alignment used for the ATE (`gt ≈ gt_from_est · est`, positions only).
    pub gt_from_est: Isometry3<f64>,
    /// Aligned position error of every pose in metres.
    pub ate_errors_m: Vec<f64>,
    /// Summary of [`Self::ate_errors_m`].
    pub ate: Ate,
}

/// Run every metric on one sequence (poses in the KITTI pose-file frame).
pub fn evaluate_sequence(gt: &[Isometry3<f64>], est: &[Isometry3<f64>]) -> Result<SequenceMetrics> {
    check_trajectories(gt, est)?;
    let path_length_m =
        gt.windows(2).map(|w| (w[1].translation.vector - w[0].translation.vector).norm()).sum();
    let segments = segment_errors(gt, est)?;
    let drift = Drift::from_segments(&segments);
    let pair_errors = frame_to_frame_errors(gt, est)?;
    let rpe = Rpe::from_pairs(&pair_errors);
    let (gt_from_est, ate_errors_m) = ate_errors(gt, est)?;
    let ate = Ate::from_errors(&ate_errors_m)
        .ok_or(MetricsError::EmptyTrajectory { trajectory: "ground truth" })?;
    Ok(SequenceMetrics {
        frames: gt.len(),
        path_length_m,
        segments,
        drift,
        pair_errors,
        rpe,
        gt_from_est,
        ate_errors_m,
        ate,
    })
}

#[cfg(test)]
mod tests;
