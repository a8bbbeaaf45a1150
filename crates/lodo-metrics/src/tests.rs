//! Hand-checkable trajectories: every expected number below is derived from the geometry in the comment next to
//! it, not by running the code under test.

use approx::assert_relative_eq;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use super::*;
use crate::MetricsError;

/// Camera-frame pose at `position` with heading `yaw_rad` about the camera's y axis (KITTI: y points down, the
/// car drives along z).
fn pose(position: Vector3<f64>, yaw_rad: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(position),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw_rad),
    )
}

/// A straight drive along z, 1 m per frame, `n` poses (path length n − 1 metres).
fn straight(n: usize, step_m: f64) -> Vec<Isometry3<f64>> {
    (0..n).map(|i| pose(Vector3::new(0.0, 0.0, step_m * i as f64), 0.0)).collect()
}

/// Number of devkit segments of length `len` on a straight 1 m/frame path with `n` poses: a segment starting at
/// frame f ends at f + len + 1 (the first frame *beyond* len metres), so it exists iff f + len + 1 ≤ n − 1, for
/// f = 0, 10, 20, …
fn straight_segment_count(n: usize, len: usize) -> usize {
    if n < len + 2 { 0 } else { (n - 2 - len) / STEP_FRAMES + 1 }
}

#[test]
fn pure_translation_drift() {
    // The estimate moves 1.01 m per frame where the truth moves 1 m: over a segment of L metres the truth moves
    // L + 1 m (its end frame is one past L), the estimate 1.01·(L + 1) m, so ‖t_E‖ = 0.01·(L + 1) and
    // t_err = 0.01·(L + 1)/L; no rotation error.
    let n = 1001;
    let gt = straight(n, 1.0);
    let est = straight(n, 1.01);
    let segs = segment_errors(&gt, &est).expect("valid input");

    let mut expected_count = 0;
    let mut expected_sum = 0.0;
    for len in (100..=800).step_by(100) {
        let k = straight_segment_count(n, len);
        expected_count += k;
        expected_sum += k as f64 * 0.01 * (len as f64 + 1.0) / len as f64;
    }
    assert_eq!(segs.len(), expected_count);
    for s in &segs {
        assert_eq!(s.last_frame, s.first_frame + s.length_m as usize + 1, "end frame is the first beyond L");
        assert_relative_eq!(s.t_err_ratio, 0.01 * (s.length_m + 1.0) / s.length_m, max_relative = 1e-9);
        assert!(s.r_err_rad_per_m.abs() < 1e-9);
        // L metres in L + 2 frames (inclusive count) at 0.1 s per frame.
        assert_relative_eq!(s.speed_mps, s.length_m / (0.1 * (s.length_m + 2.0)), max_relative = 1e-6);
    }
    let drift = Drift::from_segments(&segs);
    assert_eq!(drift.segments, expected_count);
    assert_relative_eq!(
        drift.t_rel_pct.expect("segments"),
        100.0 * expected_sum / expected_count as f64,
        max_relative = 1e-9
    );
    assert!(drift.r_rel_deg_per_100m.expect("segments") < 1e-6);

    // Per length: every bin holds the segments of that length.
    let by_len = drift_by_length(&segs);
    assert_eq!(by_len.len(), 8);
    for b in &by_len {
        assert_eq!(b.segments, straight_segment_count(n, b.center as usize));
        assert_relative_eq!(b.t_rel_pct, (b.center + 1.0) / b.center, max_relative = 1e-9);
    }
    // Per speed: every segment runs at 9.80…9.98 m/s, which is within 2 m/s of the 8 and 10 m/s bin centres
    // (the devkit's bins overlap) and of no other.
    let by_speed = drift_by_speed(&segs);
    let centers: Vec<f64> = by_speed.iter().map(|b| b.center).collect();
    assert_eq!(centers, vec![8.0, 10.0]);
    assert!(by_speed.iter().all(|b| b.segments == expected_count));

    // Frame to frame: every pair is off by exactly 1 cm of translation and no rotation.
    let rpe = Rpe::from_pairs(&frame_to_frame_errors(&gt, &est).expect("valid")).expect("pairs");
    assert_eq!(rpe.pairs, n - 1);
    assert_relative_eq!(rpe.t_mean_cm, 1.0, max_relative = 1e-6);
    assert_relative_eq!(rpe.t_median_cm, 1.0, max_relative = 1e-6);
    assert_relative_eq!(rpe.t_rmse_cm, 1.0, max_relative = 1e-6);
    assert!(rpe.r_rmse_deg < 1e-9);
}

#[test]
fn pure_yaw_drift() {
    // Positions exact, heading drifts by δ per frame about y. Over a segment f → l = f + L + 1:
    // R_E = R_y(−(L + 1)·δ), so r_err = (L + 1)·δ / L exactly. The estimated motion expressed in the drifted
    // frame f is R_y(−f·δ)·d with d = (0, 0, L + 1), so ‖t_E‖ = ‖d − R_y(−f·δ)·d‖ = 2·(L + 1)·sin(f·δ / 2).
    let n = 901;
    let delta = 1e-4;
    let gt = straight(n, 1.0);
    let est: Vec<_> =
        gt.iter().enumerate().map(|(i, p)| pose(p.translation.vector, delta * i as f64)).collect();
    let segs = segment_errors(&gt, &est).expect("valid");
    assert!(!segs.is_empty());
    let (mut r_sum, mut t_sum) = (0.0, 0.0);
    for s in &segs {
        let l = s.length_m;
        let expect_r = (l + 1.0) * delta / l;
        let expect_t = 2.0 * (l + 1.0) * (s.first_frame as f64 * delta / 2.0).sin() / l;
        // acos near 1 loses precision: the devkit formula is good to ~1e-8 rad in absolute terms.
        assert!(
            (s.r_err_rad_per_m - expect_r).abs() * l < 1e-7,
            "r_err {} vs {}",
            s.r_err_rad_per_m,
            expect_r
        );
        assert!((s.t_err_ratio - expect_t).abs() < 1e-9, "t_err {} vs {}", s.t_err_ratio, expect_t);
        r_sum += expect_r;
        t_sum += expect_t;
    }
    let drift = Drift::from_segments(&segs);
    let nseg = segs.len() as f64;
    assert_relative_eq!(
        drift.r_rel_deg_per_100m.expect("segs"),
        (r_sum / nseg).to_degrees() * 100.0,
        max_relative = 1e-5
    );
    assert_relative_eq!(drift.t_rel_pct.expect("segs"), 100.0 * t_sum / nseg, max_relative = 1e-7);

    // Frame to frame: Δ_gt = (I, e_z), Δ_est = (R_y(δ), R_y(−iδ)·e_z), so R_E = R_y(−δ) (angle δ) and
    // t_E = R_y(−δ)·(e_z − R_y(−iδ)·e_z), of norm 2·sin(iδ/2) metres.
    let pairs = frame_to_frame_errors(&gt, &est).expect("valid");
    for p in &pairs {
        assert_relative_eq!(p.r_err_rad, delta, max_relative = 1e-6);
        assert_relative_eq!(
            p.t_err_m,
            2.0 * (p.frame as f64 * delta / 2.0).sin(),
            epsilon = 1e-12,
            max_relative = 1e-6
        );
    }
}

/// A closed circular loop of `frames_per_turn` steps (plus the closing pose) whose consecutive positions are
/// `chord_m` apart, the heading following the circle (yaw about y).
fn circle(frames_per_turn: usize, chord_m: f64) -> (Vec<Isometry3<f64>>, f64) {
    let step = std::f64::consts::TAU / frames_per_turn as f64;
    let radius = chord_m / (2.0 * (step / 2.0).sin());
    let poses = (0..=frames_per_turn)
        .map(|i| {
            let a = step * i as f64;
            // Start at the origin heading along +z, turning about y.
            pose(Vector3::new(radius * (1.0 - a.cos()), 0.0, radius * a.sin()), a)
        })
        .collect();
    (poses, radius)
}

#[test]
fn loop_with_scale_error() {
    // A 1000-frame loop with 0.97 m chords (970 m around). The estimate is the loop scaled by s = 1.02 about the
    // start, headings exact: every relative motion has the true rotation and s times the true translation, so
    // R_E = I and ‖t_E‖ = (s − 1)·chord(f, l) with chord(f, l) = 2·r·sin(π·(l − f)/1000). On the loop the chord is
    // shorter than the path, so long segments see little error: this checks that end frames come from the
    // distance *along the path* (l − f = ⌊L / 0.97⌋ + 1, the first frame beyond L metres).
    let turn = 1000;
    let chord = 0.97;
    let s = 1.02;
    let (gt, radius) = circle(turn, chord);
    let est: Vec<_> = gt
        .iter()
        .map(|p| Isometry3::from_parts(Translation3::from(p.translation.vector * s), p.rotation))
        .collect();
    let segs = segment_errors(&gt, &est).expect("valid");
    let last = gt.len() - 1;
    let mut expected = Vec::new();
    for f in (0..gt.len()).step_by(STEP_FRAMES) {
        for len in SEGMENT_LENGTHS_M {
            let frames = (len / chord).floor() as usize + 1;
            if f + frames <= last {
                let c = 2.0 * radius * (std::f64::consts::PI * frames as f64 / turn as f64).sin();
                expected.push((f, f + frames, (s - 1.0) * c / len));
            }
        }
    }
    assert_eq!(segs.len(), expected.len());
    for (seg, (f, l, t)) in segs.iter().zip(&expected) {
        assert_eq!((seg.first_frame, seg.last_frame), (*f, *l));
        assert_relative_eq!(seg.t_err_ratio, *t, max_relative = 1e-9);
        assert!(seg.r_err_rad_per_m < 1e-9);
    }
    // The 800 m segments: the chord over 825 frames of a 1000-frame turn is 2r·sin(0.825π) ≈ 0.527·r·… ≈ 170 m.
    let by_len = drift_by_length(&segs);
    let b800 = by_len.iter().find(|b| b.center == 800.0).expect("800 m bin");
    let c800 = 2.0 * radius * (std::f64::consts::PI * 825.0 / 1000.0).sin();
    assert_relative_eq!(b800.t_rel_pct, 100.0 * 0.02 * c800 / 800.0, max_relative = 1e-9);
    assert!(b800.t_rel_pct < 0.5, "a loop's long segments barely drift: {}", b800.t_rel_pct);

    // The whole evaluation agrees, and the path length is 1000 chords.
    let m = evaluate_sequence(&gt, &est).expect("valid");
    assert_relative_eq!(m.path_length_m, 970.0, max_relative = 1e-12);
    // The devkit sums in single precision: close, not exact.
    assert_relative_eq!(*trajectory_distances(&gt).last().expect("poses"), 970.0, max_relative = 1e-4);
    assert_eq!(m.segments.len(), segs.len());
}

#[test]
fn ate_of_a_rigidly_moved_trajectory_is_zero() {
    // The estimate is the loop expressed in another world frame: alignment recovers that frame exactly.
    let (gt, _) = circle(200, 1.0);
    let world_from_other = pose(Vector3::new(5.0, -2.0, 30.0), 0.7)
        * Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3));
    let est: Vec<_> = gt.iter().map(|p| world_from_other.inverse() * p).collect();
    let (gt_from_est, errors) = ate_errors(&gt, &est).expect("valid");
    assert!(errors.iter().all(|e| *e < 1e-9));
    assert!((gt_from_est.to_homogeneous() - world_from_other.to_homogeneous()).norm() < 1e-9);
    // Relative metrics do not see a change of world frame either.
    let m = evaluate_sequence(&gt, &est).expect("valid");
    assert!(m.rpe.expect("pairs").t_rmse_cm < 1e-7);
    assert!(m.ate.rmse_m < 1e-9);
}

#[test]
fn ate_of_an_offset_square() {
    // Ground truth at the four corners of a 2 m square in the x–z plane; the estimate has each corner pushed
    // 0.1 m outward along x. The best rigid fit cannot undo a stretch: by symmetry it is the identity, and every
    // corner is off by 0.1 m, so RMSE = mean = median = max = 0.1 m.
    let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
    let gt: Vec<_> = corners.iter().map(|&(x, z)| pose(Vector3::new(x, 0.0, z), 0.0)).collect();
    let est: Vec<_> = corners.iter().map(|&(x, z)| pose(Vector3::new(x * 1.1, 0.0, z), 0.0)).collect();
    let a = ate(&gt, &est).expect("valid");
    assert_eq!(a.poses, 4);
    for v in [a.rmse_m, a.mean_m, a.median_m, a.max_m] {
        assert_relative_eq!(v, 0.1, max_relative = 1e-9);
    }
}

#[test]
fn short_path_has_no_segment_but_rpe_and_ate() {
    // 50 m: no 100 m segment. The drift is explicitly absent (None), never NaN; RPE and ATE still exist.
    let gt = straight(51, 1.0);
    let est = straight(51, 1.02);
    let m = evaluate_sequence(&gt, &est).expect("valid");
    assert!(m.segments.is_empty());
    assert_eq!(m.drift, Drift { segments: 0, t_rel_pct: None, r_rel_deg_per_100m: None });
    assert!(drift_by_length(&m.segments).is_empty());
    let rpe = m.rpe.expect("50 pairs");
    assert_eq!(rpe.pairs, 50);
    assert_relative_eq!(rpe.t_mean_cm, 2.0, max_relative = 1e-6);
    assert!(m.ate.rmse_m.is_finite());
    // Exactly 100 m is not enough either: the end frame must lie *beyond* 100 m.
    let gt = straight(101, 1.0);
    assert!(segment_errors(&gt, &gt).expect("valid").is_empty());
    let gt = straight(102, 1.0);
    assert_eq!(segment_errors(&gt, &gt).expect("valid").len(), 1);
}

#[test]
fn single_pose_has_no_rpe() {
    let gt = straight(1, 1.0);
    let m = evaluate_sequence(&gt, &gt).expect("valid");
    assert!(m.rpe.is_none());
    assert_eq!(m.ate.poses, 1);
    assert_eq!(m.ate.rmse_m, 0.0);
}

#[test]
fn bad_input_is_a_typed_error() {
    let gt = straight(20, 1.0);
    // Different pose counts.
    let short = straight(19, 1.0);
    assert!(matches!(
        evaluate_sequence(&gt, &short),
        Err(MetricsError::LengthMismatch { left: 20, right: 19, .. })
    ));
    // Empty.
    assert!(matches!(
        evaluate_sequence(&[], &[]),
        Err(MetricsError::EmptyTrajectory { trajectory: "ground truth" })
    ));
    // Non-finite translation in the estimate.
    let mut nan = gt.clone();
    nan[7].translation.vector.y = f64::NAN;
    let err = evaluate_sequence(&gt, &nan).expect_err("NaN");
    assert!(matches!(err, MetricsError::BadPose { trajectory: "estimate", index: 7, .. }), "{err}");
    assert!(err.to_string().contains("non-finite"));
    let mut inf = gt.clone();
    inf[3].translation.vector.x = f64::INFINITY;
    assert!(matches!(
        segment_errors(&inf, &gt),
        Err(MetricsError::BadPose { trajectory: "ground truth", index: 3, .. })
    ));
    // A "rotation" that is not one: a quaternion of norm 2 smuggled in unchecked.
    let mut skew = gt.clone();
    skew[5].rotation = UnitQuaternion::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0));
    let err = frame_to_frame_errors(&gt, &skew).expect_err("not a rotation");
    assert!(matches!(err, MetricsError::BadPose { index: 5, .. }));
    assert!(err.to_string().contains("not orthonormal"), "{err}");
    // Alignment inputs.
    assert!(matches!(umeyama_rigid(&[], &[]), Err(MetricsError::EmptyTrajectory { .. })));
    assert!(matches!(umeyama_rigid(&[Vector3::zeros()], &[]), Err(MetricsError::LengthMismatch { .. })));
}

#[test]
fn rotation_angle_is_accurate_for_small_and_large_angles() {
    for angle in [0.0, 1e-9, 1e-5, 0.3, 2.0, std::f64::consts::PI - 1e-6] {
        let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), angle);
        assert_relative_eq!(rotation_angle_rad(&q), angle, epsilon = 1e-15, max_relative = 1e-9);
        // The devkit's trace formula agrees where acos is well conditioned.
        if angle > 1e-3 && angle < 3.0 {
            let e = Isometry3::from_parts(Translation3::identity(), q);
            assert_relative_eq!(devkit_rotation_error_rad(&e), angle, max_relative = 1e-9);
        }
    }
    // −q is the same rotation.
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4);
    let neg = UnitQuaternion::new_unchecked(-q.into_inner());
    assert_relative_eq!(rotation_angle_rad(&neg), 0.4, max_relative = 1e-12);
}
