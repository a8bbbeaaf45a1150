//! Synthetic motions, noise, outliers and degenerate inputs for the MKP solvers and ICP.
#![allow(clippy::unwrap_used)]

use lodo_register::{
    IcpConfig, IcpMethod, LinearizedConfig, Mkp, PrepareConfig, PreparedScan, RansacConfig, RegisterError,
    irls_kabsch, kabsch, linearized, ransac, register,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn motion(yaw_deg: f64, pitch_deg: f64, t: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_euler_angles(0.3f64.to_radians(), pitch_deg.to_radians(), yaw_deg.to_radians()),
    )
}

fn err(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    lodo_register::geometry::relative_error(a, b)
}

/// MKPs of a motion: points spread like a LiDAR scene (5–40 m, ground to 3 m), with Gaussian noise.
fn mkps(truth: &Isometry3<f64>, n: usize, noise_m: f64, seed: u64) -> Vec<Mkp> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, noise_m.max(1e-12)).unwrap();
    (0..n)
        .map(|_| {
            let r: f64 = rng.random_range(5.0..40.0);
            let a: f64 = rng.random_range(-3.1..3.1);
            let p = Point3::new(r * a.cos(), r * a.sin(), rng.random_range(-1.7..1.5));
            let q = truth * p;
            let mut row = [p.x as f32, p.y as f32, p.z as f32, q.x as f32, q.y as f32, q.z as f32];
            if noise_m > 0.0 {
                for v in row.iter_mut().skip(3) {
                    *v += noise.sample(&mut rng) as f32;
                }
            }
            row
        })
        .collect()
}

#[test]
fn kabsch_recovers_exact_motion() {
    let truth = motion(4.0, -1.0, [1.2, -0.1, 0.05]);
    let m = mkps(&truth, 200, 0.0, 1);
    let reg = kabsch(&m, None).unwrap();
    let (t, r) = err(&reg.next_from_prev, &truth);
    assert!(t < 1e-4 && r < 1e-5, "t {t} r {r}");
}

#[test]
fn kabsch_weights_ignore_zero_weight_outliers() {
    let truth = motion(-2.0, 0.5, [0.8, 0.2, 0.0]);
    let mut m = mkps(&truth, 100, 0.0, 2);
    let mut w = vec![1.0f32; 100];
    for i in 0..30 {
        m[i][3] += 5.0;
        w[i] = 0.0;
    }
    let reg = kabsch(&m, Some(&w)).unwrap();
    let (t, r) = err(&reg.next_from_prev, &truth);
    assert!(t < 1e-4 && r < 1e-5, "t {t} r {r}");
    assert!(matches!(kabsch(&m, Some(&w[..10])), Err(RegisterError::InvalidInput(_))));
}

#[test]
fn irls_kabsch_fades_out_outliers_that_prior_weights_only_damp() {
    // 35 % gross outliers (0.5–3 m off) that the prior weights (a selection network's scores) damp to 0.2 but do
    // not remove: the weighted fit is pulled off; the reweighted one finds the motion to the noise level.
    let truth = motion(1.5, -0.3, [0.9, 0.05, 0.01]);
    let mut m = mkps(&truth, 200, 0.01, 7);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut w = vec![0.9f32; 200];
    for i in 0..70 {
        for v in &mut m[i][3..6] {
            *v += rng.random_range(0.5..3.0) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        }
        w[i] = 0.2;
    }
    let (t_w, r_w) = err(&kabsch(&m, Some(&w)).unwrap().next_from_prev, &truth);
    let reg = irls_kabsch(&m, Some(&w), 0.1, 10).unwrap();
    let (t, r) = err(&reg.next_from_prev, &truth);
    assert!(t_w > 0.02, "the weighted fit alone should be pulled off: {t_w} m");
    assert!(
        t < 0.005 && r < 0.02f64.to_radians(),
        "IRLS: t {t} m r {r} rad (weighted fit: {t_w} m, {r_w} rad)"
    );
    assert!((125..=135).contains(&reg.inliers), "inliers {}", reg.inliers);
    assert!(irls_kabsch(&m, Some(&w), 0.0, 10).is_err());
}

#[test]
fn kabsch_handles_planar_points_without_reflection() {
    // All points on the ground plane z = -1.7: a reflection through that plane fits equally well unless the
    // solver corrects the determinant.
    let truth = motion(10.0, 0.0, [1.0, 0.5, 0.0]);
    let mut m = mkps(&truth, 50, 0.0, 3);
    for row in m.iter_mut() {
        let p = Point3::new(row[0] as f64, row[1] as f64, -1.7);
        let q = truth * p;
        *row = [p.x as f32, p.y as f32, p.z as f32, q.x as f32, q.y as f32, q.z as f32];
    }
    let reg = kabsch(&m, None).unwrap();
    assert!(reg.next_from_prev.rotation.to_rotation_matrix().matrix().determinant() > 0.99);
    let (t, r) = err(&reg.next_from_prev, &truth);
    assert!(t < 1e-4 && r < 1e-5, "t {t} r {r}");
}

#[test]
fn noisy_mkps_give_proportionate_error() {
    let truth = motion(3.0, 0.2, [1.0, 0.0, 0.02]);
    let m = mkps(&truth, 500, 0.05, 4);
    let reg = kabsch(&m, None).unwrap();
    let (t, r) = err(&reg.next_from_prev, &truth);
    assert!(t < 0.02 && r < 0.1f64.to_radians(), "t {t} r {}", r.to_degrees());
    assert!((reg.rmse_m - 0.05 * 3f64.sqrt()).abs() < 0.02, "rmse {}", reg.rmse_m);
}

#[test]
fn ransac_finds_motion_with_70_percent_outliers() {
    let truth = motion(5.0, -0.5, [1.3, -0.2, 0.03]);
    let mut m = mkps(&truth, 400, 0.03, 5);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let outliers = 280; // 70 %
    for row in m.iter_mut().take(outliers) {
        // Wrong matches: the "next" point is some other scene point, metres away.
        row[3] = rng.random_range(-40.0..40.0);
        row[4] = rng.random_range(-40.0..40.0);
        row[5] = rng.random_range(-1.7..1.5);
    }
    let cfg = RansacConfig { threshold_m: 0.15, ..RansacConfig::default() };
    let est = ransac(&m, None, &cfg).unwrap();
    let (t, r) = err(&est.registration.next_from_prev, &truth);
    assert!(t < 0.02 && r < 0.1f64.to_radians(), "t {t} r {}", r.to_degrees());
    let true_inliers = est.inlier_mask[outliers..].iter().filter(|b| **b).count();
    let false_inliers = est.inlier_mask[..outliers].iter().filter(|b| **b).count();
    assert!(true_inliers > 110, "{true_inliers}");
    assert!(false_inliers < 5, "{false_inliers}");
    // Deterministic for a seed.
    let again = ransac(&m, None, &cfg).unwrap();
    assert_eq!(est, again);
    // Plain Kabsch on the same rows is far off: RANSAC is doing the work.
    let naive = kabsch(&m, None).unwrap();
    assert!(err(&naive.next_from_prev, &truth).0 > 0.5);
}

#[test]
fn linearized_converges_to_the_motion_and_single_step_is_approximate() {
    let truth = motion(8.0, 1.0, [1.5, 0.3, 0.05]);
    let m = mkps(&truth, 300, 0.0, 7);
    let reg = linearized(&m, None, &LinearizedConfig::default()).unwrap();
    let (t, r) = err(&reg.next_from_prev, &truth);
    assert!(t < 1e-4 && r < 1e-5, "t {t} r {r}");
    assert!(reg.converged);
    let one =
        linearized(&m, None, &LinearizedConfig { max_iterations: 1, ..LinearizedConfig::default() }).unwrap();
    let (t1, _) = err(&one.next_from_prev, &truth);
    assert!(t1 > 1e-3, "a single linear step should not be exact for 8° yaw: {t1}");
}

#[test]
fn linearized_robust_kernel_resists_outliers() {
    let truth = motion(2.0, 0.0, [1.0, 0.0, 0.0]);
    let mut m = mkps(&truth, 300, 0.02, 8);
    for row in m.iter_mut().take(60) {
        row[3] += 3.0;
    }
    let cfg =
        LinearizedConfig { robust_kernel_m: Some(0.2), max_iterations: 50, ..LinearizedConfig::default() };
    let reg = linearized(&m, None, &cfg).unwrap();
    let (t, _) = err(&reg.next_from_prev, &truth);
    assert!(t < 0.05, "{t}");
}

#[test]
fn degenerate_mkps_give_explicit_no_estimate() {
    let truth = motion(1.0, 0.0, [1.0, 0.0, 0.0]);
    let two = mkps(&truth, 2, 0.0, 9);
    for e in
        [kabsch(&two, None).unwrap_err(), linearized(&two, None, &LinearizedConfig::default()).unwrap_err()]
    {
        assert!(matches!(e, RegisterError::TooFewCorrespondences { found: 2, needed: 3 }), "{e}");
        assert!(e.is_no_estimate());
    }
    assert!(matches!(
        ransac(&[], None, &RansacConfig::default()),
        Err(RegisterError::TooFewCorrespondences { .. })
    ));
    // Collinear: points on a line along x.
    let line: Vec<Mkp> = (0..20)
        .map(|i| {
            let p = Point3::new(i as f64, 2.0, 0.0);
            let q = truth * p;
            [p.x as f32, p.y as f32, p.z as f32, q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    assert!(matches!(kabsch(&line, None), Err(RegisterError::DegenerateCorrespondences { .. })));
    assert!(matches!(
        linearized(&line, None, &LinearizedConfig::default()),
        Err(RegisterError::DegenerateCorrespondences { .. })
    ));
    assert!(ransac(&line, None, &RansacConfig::default()).is_err());
    // Coincident points and non-finite rows.
    let same = vec![[1.0f32, 2.0, 3.0, 1.5, 2.0, 3.0]; 10];
    assert!(matches!(kabsch(&same, None), Err(RegisterError::DegenerateCorrespondences { .. })));
    let nan = vec![[f32::NAN; 6]; 10];
    assert!(matches!(kabsch(&nan, None), Err(RegisterError::TooFewCorrespondences { found: 0, .. })));
}

/// A synthetic street: ground, two building walls with windows (boxes), poles. Points in the world frame.
fn street(seed: u64, corridor_only: bool) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pts = Vec::new();
    for _ in 0..40000 {
        pts.push(Vector3::new(rng.random_range(-40.0..40.0), rng.random_range(-8.0..8.0), -1.7));
    }
    for side in [-8.0, 8.0] {
        for _ in 0..20000 {
            pts.push(Vector3::new(rng.random_range(-40.0..40.0), side, rng.random_range(-1.7..6.0)));
        }
    }
    if !corridor_only {
        for k in 0..12 {
            let (cx, cy) = (-35.0 + 6.0 * k as f64, if k % 2 == 0 { -6.0 } else { 5.5 });
            for _ in 0..800 {
                let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                pts.push(Vector3::new(cx + 0.15 * a.cos(), cy + 0.15 * a.sin(), rng.random_range(-1.7..3.0)));
            }
            // a box (parked car / bin)
            for _ in 0..1500 {
                let f = rng.random_range(0..3);
                let (u, v): (f64, f64) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
                let p = match f {
                    0 => Vector3::new(cx + 1.0 + 2.0 * u, cy + 0.8, -1.7 + 1.4 * v),
                    1 => Vector3::new(cx + 1.0, cy + 0.8 - 1.6 * u, -1.7 + 1.4 * v),
                    _ => Vector3::new(cx + 1.0 + 2.0 * u, cy + 0.8 - 1.6 * v, -0.3),
                };
                pts.push(p);
            }
        }
    }
    pts
}

fn view(world: &[Vector3<f64>], world_from_sensor: &Isometry3<f64>, noise: f64, seed: u64) -> Vec<[f32; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = Normal::new(0.0, noise.max(1e-12)).unwrap();
    let sensor_from_world = world_from_sensor.inverse();
    world
        .iter()
        .map(|p| {
            let q = sensor_from_world * Point3::from(*p);
            [
                (q.x + n.sample(&mut rng)) as f32,
                (q.y + n.sample(&mut rng)) as f32,
                (q.z + n.sample(&mut rng)) as f32,
            ]
        })
        .filter(|p| (p[0] * p[0] + p[1] * p[1]).sqrt() < 35.0)
        .collect()
}

fn icp_case(method: IcpMethod) -> (f64, f64) {
    let world = street(10, false);
    let world_from_0 = Isometry3::identity();
    let world_from_1 = motion(2.0, 0.1, [1.1, 0.1, 0.01]);
    let truth = world_from_1.inverse() * world_from_0; // next_from_prev
    let cfg = PrepareConfig::default();
    let s0 = PreparedScan::new(view(&world, &world_from_0, 0.01, 11), &cfg).unwrap();
    let s1 = PreparedScan::new(view(&world, &world_from_1, 0.01, 12), &cfg).unwrap();
    // Start from a guess 30 cm / 0.5° off, as constant velocity typically is.
    let guess = motion(-0.5, 0.0, [0.25, -0.15, 0.0]) * truth;
    let icp = IcpConfig { method, max_correspondence_m: 1.0, kernel_m: 0.3, ..IcpConfig::default() };
    let reg = register(&s0, &s1, &guess, &icp).unwrap();
    assert!(reg.degeneracy.is_none(), "{:?}", reg.degeneracy);
    err(&reg.next_from_prev, &truth)
}

#[test]
fn icp_point_to_plane_recovers_synthetic_motion() {
    let (t, r) = icp_case(IcpMethod::PointToPlane);
    assert!(t < 0.02 && r < 0.05f64.to_radians(), "t {t} r {}", r.to_degrees());
}

#[test]
fn gicp_recovers_synthetic_motion() {
    let (t, r) = icp_case(IcpMethod::Gicp);
    assert!(t < 0.02 && r < 0.05f64.to_radians(), "t {t} r {}", r.to_degrees());
}

#[test]
fn icp_point_to_point_recovers_synthetic_motion() {
    // Point-to-point between voxel centroids is biased by sampling; a looser bound.
    let (t, r) = icp_case(IcpMethod::PointToPoint);
    assert!(t < 0.08 && r < 0.2f64.to_radians(), "t {t} r {}", r.to_degrees());
}

#[test]
fn featureless_corridor_is_flagged_and_keeps_the_guess_along_it() {
    let world = street(13, true);
    let world_from_1 = motion(0.0, 0.0, [1.0, 0.0, 0.0]);
    let truth = world_from_1.inverse();
    let cfg = PrepareConfig::default();
    let s0 = PreparedScan::new(view(&world, &Isometry3::identity(), 0.005, 14), &cfg).unwrap();
    let s1 = PreparedScan::new(view(&world, &world_from_1, 0.005, 15), &cfg).unwrap();
    // Guess wrong by 0.3 m along the corridor (x) and 0.2 m across it (y).
    let guess = Isometry3::translation(-0.3, 0.2, 0.0) * truth;
    let reg = register(&s0, &s1, &guess, &IcpConfig::default()).unwrap();
    let deg = reg.degeneracy.as_ref().expect("corridor must be flagged");
    assert!(deg.directions >= 1, "{deg:?}");
    let t = reg.next_from_prev.translation.vector;
    let g = guess.translation.vector;
    assert!(t.iter().all(|v| v.is_finite()));
    // Across the corridor the walls fix y; along it the guess is kept.
    assert!((t.y - truth.translation.vector.y).abs() < 0.03, "y {}", t.y);
    assert!((t.x - g.x).abs() < 0.05, "x {} vs guess {}", t.x, g.x);
}

#[test]
fn empty_scans_give_no_estimate() {
    let cfg = PrepareConfig::default();
    let empty = PreparedScan::new(std::iter::empty(), &cfg).unwrap();
    let world = street(16, false);
    let full = PreparedScan::new(view(&world, &Isometry3::identity(), 0.01, 17), &cfg).unwrap();
    for (a, b) in [(&empty, &full), (&full, &empty), (&empty, &empty)] {
        let e = register(a, b, &Isometry3::identity(), &IcpConfig::default()).unwrap_err();
        assert!(matches!(e, RegisterError::EmptyScan { .. }), "{e}");
    }
    // NaN points are skipped, not propagated.
    let nan = PreparedScan::new(vec![[f32::NAN; 3]; 100], &cfg).unwrap();
    assert_eq!(nan.kept_points(), 0);
    // Scans that do not overlap at all: too few matches.
    let far = Isometry3::translation(500.0, 0.0, 0.0);
    let e = register(&full, &full, &far, &IcpConfig::default()).unwrap_err();
    assert!(matches!(e, RegisterError::TooFewMatches { .. }), "{e}");
}

/// Streaming odometry along the synthetic street (a gentle left curve at 1 m per scan) scan-to-scan, against
/// the window of the last 5 scans and against the persistent voxel map: all track the motion; both maps compose
/// to a pose closer to the truth than scan-to-scan.
#[test]
fn streaming_odometry_with_local_map_tracks_a_curve() {
    use lodo_register::{IcpOdometry, IcpOdometryConfig};
    let world = street(21, false);
    let step = motion(0.8, 0.0, [1.0, 0.02, 0.0]); // prev_from_next
    let poses: Vec<Isometry3<f64>> = (0..8)
        .scan(Isometry3::translation(-4.0, 0.0, 0.0), |p, _| {
            let cur = *p;
            *p *= step;
            Some(cur)
        })
        .collect();
    let drift = |local_map_scans: usize, voxel_map: bool| {
        let base = IcpOdometryConfig::default();
        let voxel_map = voxel_map.then(lodo_register::VoxelMapConfig::default);
        let cfg = IcpOdometryConfig { local_map_scans, voxel_map, ..base };
        let mut odo = IcpOdometry::new(cfg).unwrap();
        let mut world_from_est = poses[0];
        for (i, p) in poses.iter().enumerate() {
            if let Some(s) = odo.push(view(&world, p, 0.01, 100 + i as u64)).unwrap() {
                assert!(s.estimate.is_ok(), "scan {i}: {:?}", s.estimate);
                world_from_est *= s.next_from_prev.inverse();
            }
        }
        err(&world_from_est, &poses[poses.len() - 1])
    };
    let (t1, r1) = drift(1, false);
    let (t5, r5) = drift(5, false);
    let (tv, rv) = drift(1, true);
    eprintln!(
        "t1 {t1} r1 {} t5 {t5} r5 {} voxel map t {tv} r {}",
        r1.to_degrees(),
        r5.to_degrees(),
        rv.to_degrees()
    );
    assert!(t1 < 0.2 && r1 < 0.3f64.to_radians(), "scan-to-scan: t {t1} r {}", r1.to_degrees());
    // Measured: 10 cm / 0.07° scan-to-scan, 0.4 cm / 0.03° with the map over these 7 m.
    assert!(t5 < 0.03 && r5 < 0.1f64.to_radians(), "local map: t {t5} r {}", r5.to_degrees());
    assert!(t5 < t1, "local map drifts more: {t5} vs {t1}");
    assert!(tv < 0.03 && rv < 0.1f64.to_radians(), "voxel map: t {tv} r {}", rv.to_degrees());
    assert!(tv < t1, "voxel map drifts more: {tv} vs {t1}");
}

/// A prepared scan belongs to the tracker state it was prepared from: pushing it out of turn is an error, not a
/// silent registration against a map in the wrong frame.
#[test]
fn prepared_scans_must_be_pushed_in_turn() {
    use lodo_register::{IcpOdometry, IcpOdometryConfig};
    let world = street(31, false);
    let mut odo = IcpOdometry::new(IcpOdometryConfig::default()).unwrap();
    let a = odo.prepare(view(&world, &Isometry3::identity(), 0.01, 1)).unwrap();
    let b = odo.prepare(view(&world, &Isometry3::translation(1.0, 0.0, 0.0), 0.01, 2)).unwrap();
    assert!(odo.push_prepared(a, None).unwrap().is_none()); // first scan
    let err = odo.push_prepared(b, None).unwrap_err();
    assert!(matches!(err, RegisterError::InvalidInput(_)), "{err}");
    let c = odo.prepare(view(&world, &Isometry3::translation(1.0, 0.0, 0.0), 0.01, 3)).unwrap();
    let step = odo.push_prepared(c, None).unwrap().unwrap();
    assert!(step.estimate.is_ok(), "{:?}", step.estimate);
}

/// A persistent voxel map over 36 scans: every motion's rotation stays a unit quaternion and the track holds.
/// The map's frame is a pose composed scan after scan, and the next guess is built from it: without
/// renormalising, the quaternion's norm error grew threefold per scan (10⁻¹⁶ → 0.2 % by scan 27), a scale in
/// every rotation that lost the demo's simulated drive at frame 25.
#[test]
fn voxel_map_poses_stay_rigid_over_many_scans() {
    use lodo_register::{IcpOdometry, IcpOdometryConfig, VoxelMapConfig};
    let world = street(41, false);
    let step = motion(0.3, 0.0, [0.5, 0.01, 0.0]); // prev_from_next
    let mut odo = IcpOdometry::new(IcpOdometryConfig {
        voxel_map: Some(VoxelMapConfig::default()),
        ..Default::default()
    })
    .unwrap();
    let mut world_from_sensor = Isometry3::translation(-12.0, 0.0, 0.0);
    let mut worst_norm_error = 0.0f64;
    for i in 0..36 {
        if let Some(s) = odo.push(view(&world, &world_from_sensor, 0.01, 500 + i)).unwrap() {
            assert!(s.estimate.is_ok(), "scan {i}: {:?}", s.estimate);
            worst_norm_error =
                worst_norm_error.max((s.next_from_prev.rotation.into_inner().norm() - 1.0).abs());
            let (t, r) = err(&s.next_from_prev, &step.inverse());
            assert!(t < 0.05 && r < 0.1f64.to_radians(), "scan {i}: t {t} m, r {}°", r.to_degrees());
        }
        world_from_sensor *= step;
    }
    assert!(worst_norm_error < 1e-9, "a motion's quaternion is {worst_norm_error:e} off unit norm");
}

/// The voxel map update of a scan runs at the start of the next push (beside that scan's preparation): the
/// motions are the same, to the bit, as when every scan is inserted right away (`flush_map` after each push),
/// and the map holds the latest scan only after `flush_map`.
#[test]
fn deferred_voxel_map_update_changes_nothing_but_timing() {
    use lodo_register::{IcpOdometry, IcpOdometryConfig};
    let world = street(43, false);
    let step = motion(0.4, 0.0, [0.6, 0.02, 0.0]); // prev_from_next
    let mut deferred = IcpOdometry::new(IcpOdometryConfig::default()).unwrap();
    let mut flushed = IcpOdometry::new(IcpOdometryConfig::default()).unwrap();
    let mut world_from_sensor = Isometry3::translation(-10.0, 0.0, 0.0);
    let mut pairs = 0;
    for i in 0..8 {
        let scan = view(&world, &world_from_sensor, 0.01, 700 + i);
        let a = deferred.push(scan.clone()).unwrap();
        let voxels_before = flushed.voxel_map().map_or(0, |m| m.len());
        let b = flushed.push(scan).unwrap();
        // The push inserted the previous scan, not this one: the map grows once more on flush_map.
        let voxels_pushed = flushed.voxel_map().map_or(0, |m| m.len());
        flushed.flush_map();
        let voxels_flushed = flushed.voxel_map().map_or(0, |m| m.len());
        assert!(voxels_flushed > 0 && voxels_pushed == voxels_before, "scan {i}: map not deferred");
        if i == 0 {
            assert!(voxels_flushed > voxels_pushed, "flush_map inserted nothing");
        }
        match (a, b) {
            (None, None) => {}
            (Some(a), Some(b)) => {
                pairs += 1;
                assert_eq!(a.next_from_prev, b.next_from_prev, "scan {i}");
                assert!(a.estimate.is_ok(), "scan {i}: {:?}", a.estimate);
            }
            (a, b) => panic!("scan {i}: {a:?} vs {b:?}"),
        }
        world_from_sensor *= step;
    }
    assert_eq!(pairs, 7);
}

/// A sudden turn: 5 scans straight at 0.5 m per scan, then one scan turned by 40° (a handheld sensor swung
/// round). From constant velocity ICP lands in the wrong basin; the recovery's yaw hypotheses (the azimuth
/// profiles' shift) find the turn, and without recovery the pair is lost.
#[test]
fn recovery_finds_a_sudden_turn_that_constant_velocity_misses() {
    use lodo_register::{IcpOdometry, IcpOdometryConfig};
    let world = street(51, false);
    let straight = motion(0.0, 0.0, [0.5, 0.0, 0.0]); // prev_from_next
    let turn = motion(40.0, 0.0, [0.5, 0.05, 0.0]);
    let mut poses = vec![Isometry3::translation(-6.0, 0.0, 0.0)];
    for _ in 0..5 {
        let last = poses[poses.len() - 1];
        poses.push(last * straight);
    }
    let last = poses[poses.len() - 1];
    poses.push(last * turn);
    let last_pair_error = |recovery: bool| {
        let mut cfg = IcpOdometryConfig::default();
        if !recovery {
            cfg.recovery = None;
        }
        let mut odo = IcpOdometry::new(cfg).unwrap();
        let mut last = None;
        for (i, p) in poses.iter().enumerate() {
            last = odo.push(view(&world, p, 0.01, 900 + i as u64)).unwrap().or(last);
        }
        let step = last.expect("pairs");
        (err(&step.next_from_prev, &turn.inverse()), step.recovered)
    };
    let ((t_on, r_on), recovered) = last_pair_error(true);
    let ((t_off, r_off), not_recovered) = last_pair_error(false);
    assert!(recovered && !not_recovered);
    assert!(t_on < 0.05 && r_on < 0.2f64.to_radians(), "with recovery: t {t_on} r {}", r_on.to_degrees());
    assert!(t_off > 0.2 || r_off > 2f64.to_radians(), "without: t {t_off} r {}", r_off.to_degrees());
}

/// With times, constant velocity is per second: after a dropped frame (twice the interval) the prediction is
/// twice the last motion; without times it is the last motion whatever the gap.
#[test]
fn the_prediction_follows_the_time_between_scans() {
    use lodo_register::{IcpOdometry, IcpOdometryConfig};
    let world = street(61, false);
    let step = motion(1.0, 0.0, [0.6, 0.0, 0.0]); // prev_from_next
    let mut odo = IcpOdometry::new(IcpOdometryConfig::default()).unwrap();
    let mut plain = IcpOdometry::new(IcpOdometryConfig::default()).unwrap();
    let mut world_from_sensor = Isometry3::translation(-8.0, 0.0, 0.0);
    for i in 0..3 {
        odo.stamp_next(i as f64 * 0.1);
        odo.push(view(&world, &world_from_sensor, 0.01, 300 + i)).unwrap();
        plain.push(view(&world, &world_from_sensor, 0.01, 300 + i)).unwrap();
        world_from_sensor *= step;
    }
    // The scan at 0.3 s is dropped: the next one is at 0.4 s.
    odo.stamp_next(0.4);
    let last = plain.predicted();
    assert_eq!(odo.predicted(), lodo_register::recovery::scale_motion(&last, 2.0));
    let (t, r) = err(&odo.predicted(), &(step * step).inverse());
    assert!(t < 0.03 && r < 0.05f64.to_radians(), "the prediction is two steps: t {t} r {}", r.to_degrees());
    let (t, _) = err(&last, &step.inverse());
    assert!(t < 0.02, "the last motion is one step: {t}");
    // And the pair registers from that prediction.
    world_from_sensor *= step;
    let s = odo.push(view(&world, &world_from_sensor, 0.01, 400)).unwrap().unwrap();
    let (t, r) = err(&s.next_from_prev, &(step * step).inverse());
    assert!(t < 0.03 && r < 0.1f64.to_radians(), "t {t} r {}", r.to_degrees());
}

/// Rolling-sweep scans along the synthetic street at constant velocity (1 m and 0.8° per 0.1 s scan, each point
/// seen from the pose at its own time in the sweep). With per-point times (and with the azimuth guess, here the
/// same times), once the map holds deskewed scans (from the fourth pair on: the first scans went in skewed) the
/// pairs are as good as on compensated scans; times of zero change nothing. (At constant velocity
/// every scan is skewed alike, so registering skewed scans without deskewing is as good here: the skew harms
/// where the motion changes, docs/data.md.)
#[test]
fn per_point_times_undo_a_rolling_sweep() {
    use lodo_register::{IcpOdometry, IcpOdometryConfig};
    let world = street(21, false);
    let step = motion(0.8, 0.0, [1.0, 0.02, 0.0]); // prev_from_next over 0.1 s
    let (omega, tv) = (step.rotation.scaled_axis(), step.translation.vector);
    let poses: Vec<Isometry3<f64>> = (0..8)
        .scan(Isometry3::translation(-4.0, 0.0, 0.0), |p, _| Some(std::mem::replace(p, *p * step)))
        .collect();
    // A point at sweep fraction f ∈ [−½, ½] (from its azimuth, the sweep starting behind the sensor) is seen
    // from the pose f of a scan's interval after the scan's mid-sweep pose.
    let skewed = |mid: &[[f32; 3]]| -> (Vec<[f32; 3]>, Vec<f32>) {
        mid.iter()
            .map(|p| {
                let f = 0.5 * (-(f64::from(p[1])).atan2(f64::from(p[0])) / std::f64::consts::PI + 1.0) - 0.5;
                let mid_from_f = Isometry3::from_parts(
                    nalgebra::Translation3::from(tv * f),
                    nalgebra::UnitQuaternion::from_scaled_axis(omega * f),
                );
                let q = mid_from_f.inverse()
                    * nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                ([q.x as f32, q.y as f32, q.z as f32], (0.1 * f) as f32)
            })
            .unzip()
    };
    // Per-pair errors (m) of a run: skewed scans or not, with which times, azimuth deskew or not.
    type Times = fn(&[f32]) -> Vec<f32>;
    let run = |skew: bool, times: Option<Times>, azimuth: bool| -> Vec<f64> {
        let cfg =
            IcpOdometryConfig { deskew: azimuth, deskew_point_times: true, ..IcpOdometryConfig::default() };
        let mut odo = IcpOdometry::new(cfg).unwrap();
        let mut errors = Vec::new();
        for (i, p) in poses.iter().enumerate() {
            let mid = view(&world, p, 0.005, 300 + i as u64);
            let (points, t) = if skew { skewed(&mid) } else { (mid, Vec::new()) };
            odo.stamp_next(0.1 * i as f64);
            let t = times.map(|f| f(&t));
            odo.point_times_next(t.as_deref());
            if let Some(s) = odo.push(points).unwrap() {
                assert!(s.estimate.is_ok(), "scan {i}: {:?}", s.estimate);
                errors.push(err(&s.next_from_prev, &step.inverse()).0);
            }
        }
        errors
    };
    let as_given: Times = |t| t.to_vec();
    let zeros: Times = |t| vec![0.0; t.len()];
    let compensated = run(false, None, false);
    let with_times = run(true, Some(as_given), false);
    let with_azimuth = run(true, None, true);
    let plain = run(true, None, false);
    let zero_times = run(true, Some(zeros), false);
    eprintln!(
        "per pair: compensated {compensated:?}\nwith times {with_times:?}\nazimuth {with_azimuth:?}\nnone {plain:?}"
    );
    assert_eq!(zero_times, plain, "times of zero deskew nothing");
    let mean = |e: &[f64]| e[3..].iter().sum::<f64>() / (e.len() - 3) as f64;
    assert!(
        mean(&with_times) < mean(&compensated) + 0.005,
        "{} vs {} m",
        mean(&with_times),
        mean(&compensated)
    );
}

/// A registration that matches a far smaller share of the scan's points than the pairs before is doubtful
/// (`FIT_SHARE_DROP`), even when it converged near the prediction: the tracker asks for a guess-free guess. On
/// the simulated wide-field handheld drive that is ICP settled near a wrong prediction after a fast turn stops
/// (a third of the points matched against 95 %); here the scan gets a cloud of points the map never saw, which
/// no motion can match, so the motion stays right and only the share drops.
#[test]
fn a_registration_that_matches_few_of_the_points_is_doubtful() {
    use lodo_register::{IcpOdometry, IcpOdometryConfig};
    let world = street(53, false);
    let step = motion(0.5, 0.0, [0.5, 0.0, 0.0]); // prev_from_next
    let mut odo = IcpOdometry::new(IcpOdometryConfig::default()).unwrap();
    let mut world_from_sensor = Isometry3::translation(-6.0, 0.0, 0.0);
    let mut asked = Vec::new();
    for i in 0..7u64 {
        let mut scan = view(&world, &world_from_sensor, 0.01, 950 + i);
        if i == 6 {
            // Three times the scan's points again, on a sphere 20–25 m off (a crowd, a hedge the map lacks).
            let mut rng = ChaCha8Rng::seed_from_u64(7);
            let n = 3 * scan.len();
            scan.extend((0..n).map(|_| {
                let (az, el) = (rng.random_range(0.0..std::f32::consts::TAU), rng.random_range(0.0f32..0.5));
                let r = rng.random_range(20.0f32..25.0);
                [r * el.cos() * az.cos(), r * el.cos() * az.sin(), r * el.sin()]
            }));
        }
        let mut called = false;
        let s = odo.push_or_guess(scan, &mut || {
            called = true;
            None
        });
        if let Some(s) = s.unwrap() {
            let (t, r) = err(&s.next_from_prev, &step.inverse());
            assert!(t < 0.05 && r < 0.2f64.to_radians(), "scan {i}: t {t} r {}°", r.to_degrees());
            asked.push(called);
        }
        world_from_sensor *= step;
    }
    // The first pair is always doubtful (no prediction), the ordinary ones are not, the cluttered one is.
    assert_eq!(asked, [true, false, false, false, false, true]);
}
