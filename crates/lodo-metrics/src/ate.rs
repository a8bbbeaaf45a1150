//! Absolute trajectory error (ATE): the estimated positions are rigidly aligned to the ground truth (rotation and
//! translation, no scale: Umeyama 1991 with `c = 1`), then the position differences are summarised.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::check_trajectories;
use crate::rpe::mean_median_rmse;
use crate::{MetricsError, Result};

/// Absolute trajectory error summary: of one sequence, or pooled over several (each aligned on its own).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ate {
    /// Number of poses.
    pub poses: usize,
    /// Root mean square of the aligned position errors in metres.
    pub rmse_m: f64,
    /// Mean aligned position error in metres.
    pub mean_m: f64,
    /// Median aligned position error in metres.
    pub median_m: f64,
    /// Largest aligned position error in metres.
    pub max_m: f64,
}

impl Ate {
    /// Summarise aligned position errors (metres); `None` when there is none.
    pub fn from_errors<'a>(errors_m: impl IntoIterator<Item = &'a f64>) -> Option<Self> {
        let errors: Vec<f64> = errors_m.into_iter().copied().collect();
        let (mean_m, median_m, rmse_m) = mean_median_rmse(&errors)?;
        let max_m = errors.iter().copied().fold(0.0, f64::max);
        Some(Self { poses: errors.len(), rmse_m, mean_m, median_m, max_m })
    }
}

/// The rigid transform `T` minimising `Σ ‖dst_i − T · src_i‖²` (Umeyama's method without scale).
///
/// With a single point it is a pure translation; with collinear points the rotation about their line is not
/// determined and one of the minimisers is returned (the residuals are the same for all of them).
pub fn umeyama_rigid(src: &[Vector3<f64>], dst: &[Vector3<f64>]) -> Result<Isometry3<f64>> {
    if src.len() != dst.len() {
        return Err(MetricsError::LengthMismatch {
            what: "points to align (source vs target)",
            left: src.len(),
            right: dst.len(),
        });
    }
    if src.is_empty() {
        return Err(MetricsError::EmptyTrajectory { trajectory: "points to align" });
    }
    let n = src.len() as f64;
    let mu_s = src.iter().sum::<Vector3<f64>>() / n;
    let mu_d = dst.iter().sum::<Vector3<f64>>() / n;
    let mut sigma = Matrix3::zeros();
    for (s, d) in src.iter().zip(dst) {
        sigma += (d - mu_d) * (s - mu_s).transpose();
    }
    sigma /= n;
    let svd = sigma.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(MetricsError::BadPose {
            trajectory: "points to align",
            index: 0,
            problem: "SVD failed".into(),
        });
    };
    let mut s = Matrix3::identity();
    if u.determinant() * v_t.determinant() < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let r = u * s * v_t;
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = mu_d - rot * mu_s;
    let out = Isometry3::from_parts(Translation3::from(t), rot);
    if out.translation.vector.iter().chain(out.rotation.as_ref().coords.iter()).all(|v| v.is_finite()) {
        Ok(out)
    } else {
        Err(MetricsError::BadPose {
            trajectory: "points to align",
            index: 0,
            problem: "alignment is not finite".into(),
        })
    }
}

/// The alignment and the per-pose aligned position errors (metres).
pub fn ate_errors(gt: &[Isometry3<f64>], est: &[Isometry3<f64>]) -> Result<(Isometry3<f64>, Vec<f64>)> {
    check_trajectories(gt, est)?;
    let p_gt: Vec<Vector3<f64>> = gt.iter().map(|p| p.translation.vector).collect();
    let p_est: Vec<Vector3<f64>> = est.iter().map(|p| p.translation.vector).collect();
    let gt_from_est = umeyama_rigid(&p_est, &p_gt)?;
    let errors = p_gt
        .iter()
        .zip(&p_est)
        .map(|(g, e)| (g - gt_from_est.transform_vector(e) - gt_from_est.translation.vector).norm())
        .collect();
    Ok((gt_from_est, errors))
}

/// Absolute trajectory error of one sequence.
pub fn ate(gt: &[Isometry3<f64>], est: &[Isometry3<f64>]) -> Result<Ate> {
    let (_, errors) = ate_errors(gt, est)?;
    Ate::from_errors(&errors).ok_or(MetricsError::EmptyTrajectory { trajectory: "ground truth" })
}
