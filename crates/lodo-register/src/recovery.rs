//! Recovery of a doubtful ICP pair without an initial guess: where ICP from the constant-velocity prediction
//! gives no estimate, does not converge, is degenerate, lands far from the prediction (a dropped frame, a
//! sudden turn, a standing start) or matches a far smaller share of the scan than the pairs before (a fast turn
//! that stops: ICP stays near the wrong prediction), [`crate::IcpOdometry`] scores a set of guess-free hypotheses — no motion, the
//! yaw of the scan's azimuth profile against the previous one's ([`yaw_candidates_rad`], a circular
//! cross-correlation: a column shift of the range image), the prediction stretched or shrunk, steps along the
//! sensor's forward axis — by how many of the new scan's points land near the target, refines the best few with
//! ICP, and keeps the registration that fits best.
//!
//! Time-aware prediction is here too: [`scale_motion`] turns the motion of one interval into that of another
//! (constant velocity per second).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::Registration;

/// Settings of the recovery of doubtful pairs ([`crate::IcpOdometryConfig::recovery`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryConfig {
    /// Peaks of the azimuth-profile correlation tried as yaw hypotheses (besides no yaw and the predicted yaw).
    pub yaw_peaks: usize,
    /// Factors on the predicted translation tried as hypotheses (besides 0 and 1).
    pub prediction_scales: Vec<f64>,
    /// Steps along the sensor's ±x axis tried as translation hypotheses, metres (a vehicle starting or stopping
    /// without a usable prediction).
    pub forward_steps_m: Vec<f64>,
    /// A hypothesis scores the new scan's (downsampled) points within this distance of the target, metres.
    pub support_m: f64,
    /// Hypotheses refined with ICP, best scores first.
    pub refine: usize,
    /// Of the refined registrations, those with at least this share of the best one's ICP matches compete on
    /// their RMS residual; the lowest wins.
    pub min_support_share: f64,
}

impl Default for RecoveryConfig {
    fn default() -> Self {
        Self {
            yaw_peaks: 3,
            prediction_scales: vec![0.5, 1.5, 2.0, 3.0],
            forward_steps_m: vec![1.0, 2.0, 3.0, 4.5, -1.0, -2.0],
            support_m: 0.5,
            refine: 3,
            min_support_share: 0.6,
        }
    }
}

/// Azimuth bins of a profile (1° each).
pub const PROFILE_BINS: usize = 360;

/// The mean range of a scan's points per degree of azimuth (points nearer than 2 m or farther than 80 m left
/// out; `NaN` where a bin has none): a one-dimensional summary whose circular shift between two scans is their
/// yaw, whatever the translation does to near objects.
pub fn azimuth_profile(points: impl IntoIterator<Item = Vector3<f32>>) -> Vec<f32> {
    let mut sum = vec![0.0f64; PROFILE_BINS];
    let mut count = vec![0u32; PROFILE_BINS];
    for p in points {
        let r = p.norm();
        if !(2.0..=80.0).contains(&r) {
            continue;
        }
        let az = f64::from(p.y).atan2(f64::from(p.x)).to_degrees().rem_euclid(360.0);
        let bin = (az as usize).min(PROFILE_BINS - 1);
        sum[bin] += f64::from(r);
        count[bin] += 1;
    }
    sum.iter().zip(&count).map(|(&s, &n)| if n > 0 { (s / f64::from(n)) as f32 } else { f32::NAN }).collect()
}

/// Yaw hypotheses for `next_from_prev` from two scans' azimuth profiles ([`azimuth_profile`]): the `n` best
/// shifts of [`lodo_range::circular_shifts`], radians. A scan turned by ψ (to the left) sees a point of azimuth
/// θ at θ − ψ, so the profile shifted by ψ matches and `next_from_prev` turns by −ψ. Empty when either profile
/// is too sparse.
pub fn yaw_candidates_rad(prev: &[f32], next: &[f32], n: usize) -> Vec<f64> {
    let bin_rad = std::f64::consts::TAU / PROFILE_BINS as f64;
    lodo_range::circular_shifts(prev, next, n).into_iter().map(|s| -s * bin_rad).collect()
}

/// The guess-free hypotheses for one pair, the prediction first: every yaw of {predicted, 0, `yaws_rad`} with
/// every translation of {0, predicted, predicted × `prediction_scales`, x̂ × `forward_steps_m`}, near duplicates
/// (within 0.1 m and 1°) left out.
pub fn hypotheses(
    predicted: &Isometry3<f64>,
    yaws_rad: &[f64],
    config: &RecoveryConfig,
) -> Vec<Isometry3<f64>> {
    let (_, _, predicted_yaw) = predicted.rotation.euler_angles();
    let mut yaws = vec![predicted_yaw, 0.0];
    yaws.extend_from_slice(yaws_rad);
    let t = predicted.translation.vector;
    let mut translations = vec![t, Vector3::zeros()];
    translations.extend(config.prediction_scales.iter().map(|k| t * *k));
    translations.extend(config.forward_steps_m.iter().map(|d| Vector3::new(-d, 0.0, 0.0)));
    let mut out: Vec<Isometry3<f64>> = vec![*predicted];
    for &yaw in &yaws {
        for t in &translations {
            let h = Isometry3::from_parts(
                Translation3::from(*t),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            );
            let near = |o: &Isometry3<f64>| {
                let d = o.inverse() * h;
                d.translation.vector.norm() < 0.1 && d.rotation.angle() < 1f64.to_radians()
            };
            if !out.iter().any(near) {
                out.push(h);
            }
        }
    }
    out
}

/// Of several registrations of one pair (all with the same ICP settings), the one that fits best: among those
/// with at least `min_support_share` of the most ICP matches, the lowest RMS residual (match counts alone
/// favour no motion, whose ground rings move with the sensor; RMS alone favours a small patch that fits).
pub fn best_fit(candidates: Vec<Registration>, min_support_share: f64) -> Option<Registration> {
    let most = candidates.iter().map(|r| r.inliers).max()?;
    candidates
        .into_iter()
        .filter(|r| r.inliers as f64 >= min_support_share * most as f64)
        .min_by(|a, b| a.rmse_m.total_cmp(&b.rmse_m))
}

/// Constant velocity per second: the motion of an interval `ratio` times as long as the one `motion` took,
/// `exp(ratio · log(motion))` with rotation and translation scaled apart (as the deskew interpolates a sweep).
/// A ratio within 1e-6 of 1 returns `motion` itself, so a stream at a steady rate is exactly per-scan constant
/// velocity; a ratio that is not finite and positive returns `motion` too.
pub fn scale_motion(motion: &Isometry3<f64>, ratio: f64) -> Isometry3<f64> {
    if !(ratio.is_finite() && ratio > 0.0) || (ratio - 1.0).abs() <= 1e-6 {
        return *motion;
    }
    Isometry3::from_parts(
        Translation3::from(motion.translation.vector * ratio),
        UnitQuaternion::from_scaled_axis(motion.rotation.scaled_axis() * ratio),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A street: walls at irregular distances on both sides, a few poles.
    fn street() -> Vec<Vector3<f32>> {
        let mut pts = Vec::new();
        for i in 0..400 {
            let x = -40.0 + i as f32 * 0.2;
            let left = 6.0 + 3.0 * ((x * 0.13).sin() + (x * 0.051).cos()).abs();
            let right = -5.0 - 4.0 * (x * 0.07).sin().abs();
            for k in 0..8 {
                let z = -1.0 + k as f32 * 0.4;
                pts.push(Vector3::new(x, left, z));
                pts.push(Vector3::new(x, right, z));
            }
        }
        for (px, py) in [(8.0, 3.0), (-12.0, -2.5), (20.0, 4.0), (3.0, -3.5)] {
            for k in 0..20 {
                pts.push(Vector3::new(px, py, -1.0 + k as f32 * 0.15));
            }
        }
        pts
    }

    #[test]
    fn the_profile_correlation_finds_a_large_yaw() {
        let prev = street();
        for yaw_deg in [-48.0f64, -20.0, 0.0, 35.0, 90.0] {
            let next_from_prev = Isometry3::from_parts(
                Translation3::new(-0.8, 0.1, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_deg.to_radians()),
            )
            .cast::<f32>();
            let next: Vec<Vector3<f32>> =
                prev.iter().map(|p| (next_from_prev * nalgebra::Point3::from(*p)).coords).collect();
            let yaws = yaw_candidates_rad(
                &azimuth_profile(prev.iter().copied()),
                &azimuth_profile(next.iter().copied()),
                3,
            );
            let best = yaws.iter().map(|y| (y.to_degrees() - yaw_deg).abs()).fold(f64::INFINITY, f64::min);
            assert!(
                best < 3.0,
                "yaw {yaw_deg}°: candidates {:?}",
                yaws.iter().map(|y| y.to_degrees()).collect::<Vec<_>>()
            );
        }
    }

    #[test]
    fn sparse_profiles_give_no_candidates() {
        let few = vec![Vector3::new(5.0f32, 0.0, 0.0); 100];
        let p = azimuth_profile(few);
        assert!(yaw_candidates_rad(&p, &p, 3).is_empty());
        assert!(yaw_candidates_rad(&[], &p, 3).is_empty());
    }

    #[test]
    fn hypotheses_start_with_the_prediction_and_cover_the_yaws() {
        let predicted = Isometry3::translation(-1.0, 0.0, 0.0);
        let h = hypotheses(&predicted, &[0.5], &RecoveryConfig::default());
        assert_eq!(h[0], predicted);
        assert!(h.iter().any(|x| x.translation.vector.norm() < 1e-9 && x.rotation.angle() < 1e-9));
        assert!(h.iter().any(|x| (x.rotation.euler_angles().2 - 0.5).abs() < 1e-9));
        assert!(h.iter().any(|x| (x.translation.x + 4.5).abs() < 1e-9));
        // Yaws {0 (predicted and none), 0.5} × translations {−1 (predicted), 0, −0.5, −1.5, −2, −3, the forward
        // steps −4.5, +1, +2 (−1, −2, −3 are there already)}: near duplicates are left out.
        assert_eq!(h.len(), 2 * 9);
    }

    #[test]
    fn scaling_a_motion_is_constant_velocity_per_second() {
        let m = Isometry3::from_parts(
            Translation3::new(1.0, 0.2, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1),
        );
        assert_eq!(scale_motion(&m, 1.0 + 1e-9), m);
        assert_eq!(scale_motion(&m, f64::NAN), m);
        let twice = scale_motion(&m, 2.0);
        assert!((twice.translation.vector - m.translation.vector * 2.0).norm() < 1e-12);
        assert!((twice.rotation.angle() - 0.2).abs() < 1e-12);
        let half = scale_motion(&m, 0.5);
        assert!((scale_motion(&half, 2.0).rotation.angle() - m.rotation.angle()).abs() < 1e-12);
    }

    #[test]
    fn the_best_fit_needs_support_then_a_low_residual() {
        let reg = |inliers, rmse_m| Registration {
            next_from_prev: Isometry3::identity(),
            inliers,
            candidates: 1000,
            rmse_m,
            iterations: 1,
            converged: true,
            degeneracy: None,
            eigenvalue_ratio: None,
        };
        let best = best_fit(vec![reg(900, 0.10), reg(100, 0.01), reg(800, 0.05)], 0.6).unwrap();
        assert_eq!((best.inliers, best.rmse_m), (800, 0.05));
        assert!(best_fit(Vec::new(), 0.6).is_none());
    }
}
