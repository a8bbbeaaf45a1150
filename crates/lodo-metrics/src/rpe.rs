//! Frame-to-frame relative pose error (RPE): for each consecutive pair, `E = Δ_est⁻¹ · Δ_gt` with
//! `Δ = P_i⁻¹ · P_{i+1}`; translation error ‖t_E‖, rotation error angle(R_E). Meant for sequences too short for
//! the devkit's 100 m segments (and as a second view on long ones).

use nalgebra::Isometry3;

use crate::Result;
use crate::{check_trajectories, rotation_angle_rad};

/// The error of one consecutive pair of frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairError {
    /// The pair is (frame, frame + 1).
    pub frame: usize,
    /// ‖t_E‖ in metres.
    pub t_err_m: f64,
    /// angle(R_E) in radians.
    pub r_err_rad: f64,
}

/// Frame-to-frame errors, one per consecutive pair (empty for a single pose).
pub fn frame_to_frame_errors(gt: &[Isometry3<f64>], est: &[Isometry3<f64>]) -> Result<Vec<PairError>> {
    check_trajectories(gt, est)?;
    Ok((0..gt.len().saturating_sub(1))
        .map(|i| {
            let delta_gt = gt[i].inverse() * gt[i + 1];
            let delta_est = est[i].inverse() * est[i + 1];
            let e = delta_est.inverse() * delta_gt;
            PairError {
                frame: i,
                t_err_m: e.translation.vector.norm(),
                r_err_rad: rotation_angle_rad(&e.rotation),
            }
        })
        .collect())
}

/// A pair whose translation error exceeds this is lost, metres ([`Rpe::lost`]).
pub const LOST_PAIR_T_M: f64 = 0.2;
/// A pair whose rotation error exceeds this is lost, degrees ([`Rpe::lost`]).
pub const LOST_PAIR_R_DEG: f64 = 2.0;

impl PairError {
    /// The pair is lost: its translation error exceeds [`LOST_PAIR_T_M`] or its rotation error
    /// [`LOST_PAIR_R_DEG`] (an estimate that no later pair can repair).
    pub fn is_lost(&self) -> bool {
        self.t_err_m > LOST_PAIR_T_M || self.r_err_rad.to_degrees() > LOST_PAIR_R_DEG
    }
}

/// Summary of frame-to-frame errors: translation in centimetres, rotation in degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rpe {
    /// Number of pairs.
    pub pairs: usize,
    /// Mean ‖t_E‖ in cm.
    pub t_mean_cm: f64,
    /// Median ‖t_E‖ in cm (mean of the two middle values for an even count).
    pub t_median_cm: f64,
    /// Root mean square of ‖t_E‖ in cm.
    pub t_rmse_cm: f64,
    /// Mean angle(R_E) in degrees.
    pub r_mean_deg: f64,
    /// Median angle(R_E) in degrees.
    pub r_median_deg: f64,
    /// Root mean square of angle(R_E) in degrees.
    pub r_rmse_deg: f64,
    /// Pairs lost ([`PairError::is_lost`]: more than 20 cm or 2° off).
    pub lost: usize,
}

/// Mean, median and RMSE of a non-empty list (`None` when empty).
pub(crate) fn mean_median_rmse(values: &[f64]) -> Option<(f64, f64, f64)> {
    if values.is_empty() {
        return None;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let rmse = (values.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mid = sorted.len() / 2;
    let median = if sorted.len() % 2 == 1 { sorted[mid] } else { 0.5 * (sorted[mid - 1] + sorted[mid]) };
    Some((mean, median, rmse))
}

impl Rpe {
    /// Summarise pair errors (from one sequence or pooled over several); `None` when there is no pair.
    pub fn from_pairs<'a>(pairs: impl IntoIterator<Item = &'a PairError>) -> Option<Self> {
        let mut lost = 0;
        let (t, r): (Vec<f64>, Vec<f64>) = pairs
            .into_iter()
            .inspect(|p| lost += usize::from(p.is_lost()))
            .map(|p| (p.t_err_m * 100.0, p.r_err_rad.to_degrees()))
            .unzip();
        let (t_mean_cm, t_median_cm, t_rmse_cm) = mean_median_rmse(&t)?;
        let (r_mean_deg, r_median_deg, r_rmse_deg) = mean_median_rmse(&r)?;
        Some(Self {
            pairs: t.len(),
            t_mean_cm,
            t_median_cm,
            t_rmse_cm,
            r_mean_deg,
            r_median_deg,
            r_rmse_deg,
            lost,
        })
    }
}
