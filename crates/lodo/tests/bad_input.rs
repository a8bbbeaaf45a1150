//! Bad input for every method: a typed error (never a panic) that leaves the odometry usable; odd but valid
//! input (a handful of points, identical scans) never panics either.
#![allow(clippy::unwrap_used)]

use lodo::{LodoError, Method, ModelSource, Odometry, OdometryConfig};
use nalgebra::Isometry3;

fn config() -> OdometryConfig {
    OdometryConfig {
        cv_prior_next_from_prev: Some(Isometry3::translation(-1.0, 0.0, 0.0)),
        ..Default::default()
    }
}

/// A small synthetic scene: a ring of walls 10–30 m away and a ground plane, `[x, y, z, intensity]`, within the
/// HDL-64E's vertical field of view (+2.3° at the top of the walls), which the front end checks.
fn scene() -> Vec<[f32; 4]> {
    let mut points = Vec::new();
    for k in 0..3600 {
        let a = k as f32 * std::f32::consts::TAU / 3600.0;
        let r = 10.0 + 20.0 * (0.5 + 0.5 * (3.0 * a).sin());
        let top = 0.04 * r;
        for z in 0..8 {
            points.push([r * a.cos(), r * a.sin(), -1.7 + (top + 1.7) * z as f32 / 7.0, 0.5]);
        }
        let g = 4.0 + (k % 40) as f32 * 0.2;
        points.push([g * a.cos(), g * a.sin(), -1.73, 0.2]);
    }
    points
}

#[test]
fn bad_input_is_a_typed_error_and_changes_nothing() {
    let good = scene();
    for method in Method::ALL {
        let mut odometry = Odometry::new(method, &config()).unwrap();
        let empty = odometry.push(&[], 0.0);
        assert!(matches!(empty, Err(LodoError::EmptyScan { frame: 0 })), "{method}: {empty:?}");
        let mut nan = good.clone();
        nan[7][1] = f32::NAN;
        let err = odometry.push(&nan, 0.0);
        assert!(
            matches!(err, Err(LodoError::NonFinitePoint { frame: 0, index: 7, .. })),
            "{method}: {err:?}"
        );
        let mut inf = good.clone();
        inf[3][3] = f32::INFINITY;
        assert!(
            matches!(odometry.push(&inf, 0.0), Err(LodoError::NonFinitePoint { index: 3, .. })),
            "{method}"
        );
        let err = odometry.push(&good, f64::NAN);
        assert!(matches!(err, Err(LodoError::BadTimestamp { prev_stamp_s: None, .. })), "{method}: {err:?}");
        assert_eq!(odometry.frames(), 0, "{method}: a refused scan counts");

        let first = odometry.push(&good, 1.0).unwrap();
        assert_eq!((first.frame, first.next_from_prev), (0, None), "{method}");
        for stamp_s in [1.0, 0.5] {
            let err = odometry.push(&good, stamp_s);
            assert!(
                matches!(err, Err(LodoError::BadTimestamp { prev_stamp_s: Some(p), .. }) if p == 1.0),
                "{method}: {err:?}"
            );
        }
        assert!(matches!(odometry.push(&[], 1.1), Err(LodoError::EmptyScan { frame: 1 })), "{method}");
        // the same scene again: every method gives a pair (an estimate, or the fallback with its reason)
        let second = odometry.push(&good, 1.1).unwrap();
        assert_eq!(second.frame, 1);
        let motion = second.next_from_prev.unwrap();
        assert!(motion.translation.vector.iter().all(|v| v.is_finite()), "{method}: {motion:?}");
        if let Some(why) = &second.fell_back {
            assert!(!why.label.is_empty() && !why.message.is_empty(), "{method}: {why:?}");
        }
        assert_eq!(odometry.frames(), 2);
    }
}

#[test]
fn empty_scans_can_fall_back() {
    let good = scene();
    let cfg = OdometryConfig { empty_scans: lodo::EmptyScans::FallBack, ..config() };
    for method in Method::ALL {
        let mut odometry = Odometry::new(method, &cfg).unwrap();
        for (i, points) in [&good[..], &good[..], &[], &good[..]].into_iter().enumerate() {
            let step = odometry.push(points, i as f64).unwrap_or_else(|e| panic!("{method}, scan {i}: {e}"));
            if i == 2 && method != Method::CvPrior {
                assert!(step.fell_back.is_some(), "{method}: {step:?}");
            }
        }
        assert_eq!(odometry.frames(), 4);
    }
}

#[test]
fn a_few_points_never_panic() {
    for method in Method::ALL {
        let mut odometry = Odometry::new(method, &config()).unwrap();
        for (i, points) in
            [vec![[5.0, 0.0, 0.0, 0.1]], vec![[5.0, 0.1, 0.0, 0.1]; 3], vec![[0.0; 4]]].iter().enumerate()
        {
            // Ok (an estimate or a fallback) or a typed error, but no panic and nothing non-finite
            if let Ok(step) = odometry.push(points, i as f64) {
                let t = step.world_from_lidar.translation.vector;
                assert!(t.iter().all(|v| v.is_finite()), "{method}: {t:?}");
            }
        }
    }
}

#[test]
fn bad_configs_are_refused() {
    let err = Odometry::new(Method::CvPrior, &OdometryConfig::default()).unwrap_err();
    assert!(matches!(err, LodoError::InvalidConfig { method: Method::CvPrior, .. }), "{err:?}");
    let mut cfg = config();
    cfg.lodonet_kabsch.kernel_m = -1.0;
    let err = Odometry::new(Method::LodonetKabsch, &cfg).unwrap_err();
    assert!(err.to_string().contains("positive"), "{err}");
    let mut mirror = config();
    mirror.mirror_selection = Some(true);
    let err = Odometry::new(Method::LodonetKabsch, &mirror).unwrap_err();
    assert!(err.to_string().contains("mirror selection"), "{err}");
    mirror.mirror_average = Some(false);
    let err = Odometry::new(Method::Lodonet, &mirror).unwrap_err();
    assert!(err.to_string().contains("mirror selection"), "{err}");
    mirror.mirror_average = None;
    Odometry::new(Method::Lodonet, &mirror).unwrap();
    cfg.model = ModelSource::Dir("/nonexistent/lodo-model".into());
    let err = Odometry::new(Method::Lodonet, &cfg).unwrap_err();
    assert!(matches!(err, LodoError::LoadModel { .. }), "{err:?}");
    assert!(err.to_string().contains("/nonexistent/lodo-model"), "{err}");
    assert!(matches!("icp-po2pl".parse(), Ok(Method::IcpPo2pl)));
    assert!(matches!("kiss-icp".parse::<Method>(), Err(LodoError::UnknownMethod(_))));
    for m in Method::ALL {
        assert_eq!(m.name().parse::<Method>().unwrap(), m);
    }
}

#[test]
fn mean_motion_of_nothing_is_none() {
    assert!(lodo::mean_motion(&[]).is_none());
    let m = [Isometry3::translation(1.0, 0.0, 0.0), Isometry3::translation(3.0, 0.0, 0.0)];
    assert_eq!(lodo::mean_motion(&m).unwrap().translation.x, 2.0);
}
