//! The other sensors: scans simulated with lodo-range's sensor tables project into their own range images (one row
//! per beam), and a scan from another sensor is refused by the fit check, not turned into a bad image.

use lodo_range::{Misfit, RangeError, RangeImage, Sensor};
use lodo_sim::{RenderBuffers, RenderedScan, SensorModel, Style, SweepOptions, build_world, render_scan};

fn scan_of(name: &str, style: Style) -> Vec<[f32; 4]> {
    let sensor = SensorModel::built_in(name).expect("built in");
    let world = build_world(style, 9, 200, 0.1, &sensor).expect("world");
    let mut buf = RenderBuffers::default();
    let mut scan = RenderedScan::default();
    let opts = SweepOptions { t_ref_s: 8.0, motion_skew: false, noise_seed: 1, frame: 80 };
    render_scan(&world, &sensor, &opts, &mut buf, &mut scan);
    scan.points
}

/// Project `points` for `sensor`: the image and the fit check's verdict.
fn project(sensor: &Sensor, points: &[[f32; 4]]) -> (RangeImage, Result<(), RangeError>) {
    let mut img = RangeImage::new(sensor.range_config()).expect("config");
    let stats = img.project(points).expect("project");
    let fit = img.check_fit(&stats);
    (img, fit)
}

#[test]
fn every_model_projects_one_beam_per_row() {
    for sensor in Sensor::ALL {
        let points = scan_of(sensor.name, Style::Urban);
        let (img, fit) = project(&sensor, &points);
        fit.unwrap_or_else(|e| panic!("{sensor}: {e}"));
        assert_eq!(img.height(), sensor.beams(), "{sensor}");
        if sensor.name == "hdl64e" {
            continue; // the paper's uniform 64 rows, not one per (non-uniform) beam
        }
        // The right row of a point: its beam, the nearest elevation (no origin offsets in these models).
        let (mut right, mut valid) = (0usize, 0usize);
        for row in 0..img.height() {
            for col in 0..img.width() {
                let Some(i) = img.index_at(row, col) else { continue };
                let p = points[i as usize];
                let elev = p[2].atan2(p[0].hypot(p[1])).to_degrees();
                let beam = (0..sensor.beams())
                    .min_by(|&a, &b| {
                        let d = |k: usize| (sensor.elevations_deg[k] - elev).abs();
                        d(a).total_cmp(&d(b))
                    })
                    .expect("beams");
                valid += 1;
                right += usize::from(beam == row);
            }
        }
        let share = right as f64 / valid as f64;
        assert!(share > 0.99, "{sensor}: {share:.4} of {valid} pixels in their beam's row");
        let rows = img.stats().rows_with_points;
        assert!(rows as f64 >= 0.75 * sensor.beams() as f64, "{sensor}: {rows} rows hold points");
    }
}

#[test]
fn a_vlp16_scan_makes_a_16_row_image() {
    let points = scan_of("vlp16", Style::Suburban);
    let (img, fit) = project(&Sensor::VLP16, &points);
    fit.expect("fits");
    assert_eq!((img.height(), img.width()), (16, 1024));
    let s = img.stats();
    assert_eq!(s.rows_with_points, 16);
    assert!(s.valid_ratio > 0.5, "fill {}", s.valid_ratio);
}

#[test]
fn a_scan_from_another_sensor_is_refused() {
    let hdl64e = scan_of("hdl64e", Style::Urban);
    let vlp16 = scan_of("vlp16", Style::Urban);
    let misfit = |sensor: &Sensor, points: &[[f32; 4]]| match project(sensor, points).1 {
        Err(RangeError::ScanDoesNotFit { misfit, .. }) => misfit,
        other => panic!("{sensor}: expected a misfit, got {other:?}"),
    };
    // HDL-64E rings below −16°: outside the VLP-16's field of view (19 % of the points).
    let m = misfit(&Sensor::VLP16, &hdl64e);
    assert!(matches!(m, Misfit::OutsideFov { .. }), "{m}");
    // VLP-16 rings above +3°: outside the HDL-64E's (37 %).
    let m = misfit(&Sensor::HDL64E, &vlp16);
    assert!(matches!(m, Misfit::OutsideFov { .. }), "{m}");
    // A VLP-16 scan in the VLP-32C's 32 rows (its field of view holds all of it): every other row void.
    let m = misfit(&Sensor::VLP32C, &vlp16);
    assert!(matches!(m, Misfit::TooFewRings { .. }), "{m}");
    // HDL-64E rings stacked into the HDL-32E's 1.33° rows, or the OS1-64's 0.67° rows.
    let m = misfit(&Sensor::HDL32E, &hdl64e);
    assert!(matches!(m, Misfit::TooManyRings { .. }), "{m}");
    let m = misfit(&Sensor::OS1_64, &hdl64e);
    assert!(matches!(m, Misfit::TooManyRings { .. }), "{m}");
    // The message says what is wrong and what to do.
    let text = project(&Sensor::VLP16, &hdl64e).1.expect_err("misfit").to_string();
    assert!(text.contains("outside the vertical field of view") && text.contains("--sensor"), "{text}");
}

/// `--sensor auto`: a simulated scan of each model fits back to its table (the rings that returned, within
/// 0.05°; their firings per revolution within 2 %), or — the HDL-64E, whose lasers sit off the sensor centre as
/// in kitti-mini — to uniform rows over its field of view, one per beam.
#[test]
fn every_model_is_fitted_back_from_its_scans() {
    for sensor in Sensor::ALL {
        let points = scan_of(sensor.name, Style::Urban);
        let fitted = Sensor::fit_from_points(&points).unwrap_or_else(|e| panic!("{sensor}: {e}"));
        let firings = SensorModel::built_in(sensor.name).expect("built in").azimuth_steps;
        assert!(
            (fitted.sensor.firings_per_rev as f32 / firings as f32 - 1.0).abs() < 0.02,
            "{sensor}: {fitted} ({firings} firings simulated)"
        );
        let cfg = fitted.sensor.range_config();
        if sensor.name == "hdl64e" {
            assert!(matches!(fitted.layout, lodo_range::RowLayout::Uniform { .. }), "{fitted}");
            assert_eq!((cfg.height, cfg.width), (64, 1024), "{fitted}");
        } else {
            assert_eq!(fitted.layout, lodo_range::RowLayout::Rings, "{sensor}: {fitted}");
            let (nearest, worst_deg) =
                fitted.nearest_built_in().unwrap_or_else(|| panic!("{sensor}: {fitted}"));
            assert!(nearest == sensor && worst_deg < 0.05, "{sensor}: {fitted}");
        }
        // Either way the scan fits the fitted image.
        let (_, fit) = project(&fitted.sensor, &points);
        fit.unwrap_or_else(|e| panic!("{sensor}: {e}"));
    }
}
