//! Integration tests of lodo-sim: determinism, KITTI read-back, labels, long trajectories, the KITTI-like route,
//! bad settings.

use std::path::Path;

use lodo_kitti::Sequence;
use lodo_sim::material::class;
use lodo_sim::stats::ScanStats;
use lodo_sim::{
    RenderBuffers, RenderedScan, Route, SensorModel, SimConfig, SimError, Style, StyleChoice, SweepOptions,
    WorldVariation, build_world, build_world_varied, render_scan, simulate_sequence,
};

/// A small sensor (16 beams, 1/8 of the firings) so tests stay fast.
fn small_config(frames: usize, seed: u64, style: Style) -> SimConfig {
    let mut c = SimConfig::new(frames, seed);
    c.sensor = SensorModel::hdl64e().reduced(4, 8);
    c.style = StyleChoice::Fixed(style);
    c
}

fn all_files(root: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read_dir") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(root).expect("prefix").to_string_lossy().into_owned();
                out.push((rel, std::fs::read(&p).expect("read")));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_gives_byte_identical_output_and_another_seed_does_not() {
    let a = tempfile::tempdir().expect("tmp");
    let b = tempfile::tempdir().expect("tmp");
    let c = tempfile::tempdir().expect("tmp");
    let cfg = small_config(3, 42, Style::Urban);
    simulate_sequence(&cfg, a.path(), 0, &mut |_, _| {}).expect("sim a");
    simulate_sequence(&cfg, b.path(), 0, &mut |_, _| {}).expect("sim b");
    let fa = all_files(a.path());
    let fb = all_files(b.path());
    assert_eq!(
        fa.len(),
        3 + 3 + 3,
        "3 scans, 3 label files, calib, times, poses: {:?}",
        fa.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    assert!(fa == fb, "same seed must give identical bytes");
    simulate_sequence(&small_config(3, 43, Style::Urban), c.path(), 0, &mut |_, _| {}).expect("sim c");
    let fc = all_files(c.path());
    let scan = |f: &[(String, Vec<u8>)]| f.iter().find(|x| x.0.ends_with("000001.bin")).map(|x| x.1.clone());
    assert_ne!(scan(&fa), scan(&fc), "another seed must give another world");
}

#[test]
fn output_reads_back_through_lodo_kitti() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = small_config(4, 7, Style::Suburban);
    let mut calls = Vec::new();
    let summary =
        simulate_sequence(&cfg, dir.path(), 3, &mut |done, total| calls.push((done, total))).expect("sim");
    assert_eq!(summary.id, "03");
    assert_eq!(calls, vec![(1, 4), (2, 4), (3, 4), (4, 4)]);
    let ids = lodo_kitti::list_sequences(dir.path()).expect("list");
    assert_eq!(ids, vec!["03".to_string()]);
    let seq = Sequence::open(dir.path(), "03").expect("open");
    assert_eq!(seq.len(), 4);
    let times = seq.times_s().expect("times");
    for (i, t) in times.iter().enumerate() {
        assert!((t - 0.1 * i as f64).abs() < 1e-9, "10 Hz: {t}");
    }
    // Tr is KITTI 00's; the LiDAR-frame poses start at identity and move forward at a plausible speed.
    let tr = seq.calibration().cam_from_lidar;
    assert!((tr.translation.vector.z - (-0.2921968648686)).abs() < 1e-9);
    assert!(seq.calibration().projections.iter().all(Option::is_some));
    let poses = seq.lidar_poses().expect("poses");
    assert!(poses[0].translation.vector.norm() < 1e-6);
    for w in poses.windows(2) {
        let step = (w[1].translation.vector - w[0].translation.vector).norm();
        assert!(step <= 1.6, "at most 15 m/s (+ bounce): {step}");
    }
    for i in 0..seq.len() {
        let scan = seq.scan(i).expect("scan");
        assert!(scan.len() > 1000, "{} points", scan.len());
        let labels = seq.labels(i, scan.len()).expect("labels").expect("label file");
        assert_eq!(labels.len(), scan.len());
        assert!(scan.points.iter().all(|p| (0.0..=1.0).contains(&p[3])));
    }
}

#[test]
fn labels_use_semantickitti_classes_and_instances() {
    let sensor = SensorModel::hdl64e().reduced(2, 4);
    let world = build_world(Style::Urban, 11, 100, 0.1, &sensor).expect("world");
    let known: Vec<u16> = vec![
        class::CAR,
        class::PERSON,
        class::ROAD,
        class::PARKING,
        class::SIDEWALK,
        class::OTHER_GROUND,
        class::BUILDING,
        class::FENCE,
        class::VEGETATION,
        class::TRUNK,
        class::TERRAIN,
        class::POLE,
        class::TRAFFIC_SIGN,
        class::OTHER_OBJECT,
        class::MOVING_CAR,
        class::MOVING_BICYCLIST,
        class::MOVING_PERSON,
    ];
    let mut buf = RenderBuffers::default();
    let mut scan = RenderedScan::default();
    let mut seen = std::collections::BTreeSet::new();
    for f in 0..5u64 {
        let opts = SweepOptions { t_ref_s: f as f64 * 2.0, motion_skew: true, noise_seed: 3, frame: f };
        render_scan(&world, &sensor, &opts, &mut buf, &mut scan);
        assert_eq!(scan.points.len(), scan.labels.len());
        for l in &scan.labels {
            let cls = (*l & 0xFFFF) as u16;
            let inst = *l >> 16;
            assert!(known.contains(&cls), "unknown class {cls}");
            if [class::ROAD, class::BUILDING, class::SIDEWALK].contains(&cls) {
                assert_eq!(inst, 0, "stuff classes carry no instance");
            }
            if [class::CAR, class::MOVING_CAR, class::MOVING_PERSON].contains(&cls) {
                assert_ne!(inst, 0, "things carry an instance id");
            }
            seen.insert(cls);
        }
    }
    for must in [class::ROAD, class::SIDEWALK, class::BUILDING, class::CAR, class::POLE] {
        assert!(seen.contains(&must), "class {must} never seen; saw {seen:?}");
    }
    assert!(!world.agents.is_empty());
}

#[test]
fn long_sequences_drive_over_a_kilometre_like_a_vehicle() {
    for style in [Style::Urban, Style::Suburban, Style::Highway] {
        let world = build_world(style, 5, 1500, 0.1, &SensorModel::hdl64e()).expect("world");
        let dist = world.ego_distance_m(149.9);
        assert!(dist > 1000.0, "{}: {dist:.0} m in 150 s", style.name());
        let mut prev = world.world_from_lidar(0.0);
        let mut max_tilt: f64 = 0.0;
        for k in 1..1500 {
            let p = world.world_from_lidar(k as f64 * 0.1);
            let speed = (p.translation.vector - prev.translation.vector).norm() / 0.1;
            assert!(speed <= 15.5, "{}: {speed} m/s", style.name());
            let up = p.rotation * nalgebra::Vector3::z();
            max_tilt = max_tilt.max(up.z.clamp(-1.0, 1.0).acos());
            prev = p;
        }
        assert!(max_tilt > 1e-3 && max_tilt < 0.1, "{}: small pitch and roll, got {max_tilt}", style.name());
    }
}

#[test]
fn a_full_hdl64e_scan_looks_like_kitti() {
    let sensor = SensorModel::hdl64e();
    for style in [Style::Urban, Style::Highway] {
        let world = build_world(style, 9, 200, 0.1, &sensor).expect("world");
        let mut buf = RenderBuffers::default();
        let mut scan = RenderedScan::default();
        let opts = SweepOptions { t_ref_s: 8.0, motion_skew: true, noise_seed: 1, frame: 80 };
        render_scan(&world, &sensor, &opts, &mut buf, &mut scan);
        let s = ScanStats::of(&scan.points);
        // Real KITTI (kitti-mini): 121–125k points, fill 75–78 %, ground 52–73 %, reflectance 0.25–0.30.
        assert!((90_000..140_000).contains(&s.points), "{}: {} points", style.name(), s.points);
        assert!(
            (0.6..0.9).contains(&s.fill_ratio_64x1024),
            "{}: fill {}",
            style.name(),
            s.fill_ratio_64x1024
        );
        assert!((0.35..0.92).contains(&s.ground_share), "{}: ground {}", style.name(), s.ground_share);
        assert!((0.15..0.4).contains(&s.mean_reflectance), "{}: refl {}", style.name(), s.mean_reflectance);
        assert!(s.range_hist[6] < 0.01, "almost nothing beyond 80 m");
        // KITTI point order: ring by ring, azimuth rising from the front.
        let az: Vec<f32> = scan.points[..20].iter().map(|p| p[1].atan2(p[0])).collect();
        assert!((0.0..1.0).contains(&az[0]), "first point looks forward-left: {}", az[0]);
        assert!(az.windows(2).all(|w| w[1] > w[0]), "azimuth rises along the ring: {az:?}");
    }
}

#[test]
fn motion_skew_changes_points_only_when_moving() {
    let sensor = SensorModel::hdl64e().reduced(4, 8);
    let world = build_world(Style::Highway, 2, 200, 0.1, &sensor).expect("world");
    let t = 10.0;
    assert!(world.ego_speed_mps(t) > 5.0);
    let render = |skew: bool| {
        let mut buf = RenderBuffers::default();
        let mut scan = RenderedScan::default();
        render_scan(
            &world,
            &sensor,
            &SweepOptions { t_ref_s: t, motion_skew: skew, noise_seed: 1, frame: 1 },
            &mut buf,
            &mut scan,
        );
        scan
    };
    assert_ne!(render(true).points, render(false).points);
}

#[test]
fn bad_settings_give_clear_errors() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = small_config(0, 1, Style::Urban);
    let err = simulate_sequence(&cfg, dir.path(), 0, &mut |_, _| {}).expect_err("0 frames");
    assert!(matches!(err, SimError::BadConfig(_)), "{err}");
    cfg.frames = 1;
    let err = simulate_sequence(&cfg, dir.path(), 100, &mut |_, _| {}).expect_err("3 digits");
    assert!(err.to_string().contains("two digits"), "{err}");
    simulate_sequence(&cfg, dir.path(), 1, &mut |_, _| {}).expect("first run");
    let err = simulate_sequence(&cfg, dir.path(), 1, &mut |_, _| {}).expect_err("exists");
    assert!(matches!(err, SimError::OutputExists { .. }), "{err}");
    cfg.overwrite = true;
    simulate_sequence(&cfg, dir.path(), 1, &mut |_, _| {}).expect("overwrite");
    assert!(matches!(SensorModel::load("vlp99"), Err(SimError::UnknownSensor { .. })));
    assert!(StyleChoice::parse("martian").is_err());
    let mut bad = SensorModel::hdl64e();
    bad.azimuth_steps = 0;
    cfg.sensor = bad;
    assert!(matches!(
        simulate_sequence(&cfg, dir.path(), 2, &mut |_, _| {}),
        Err(SimError::BadSensor { .. })
    ));
}

#[test]
fn simulated_and_real_scans_agree_on_the_coarse_figures() {
    let Some(root) =
        lodo_kitti::testdata::kitti_mini_or_skip("simulated_and_real_scans_agree_on_the_coarse_figures")
    else {
        return;
    };
    let real = Sequence::open(&root, "00").expect("kitti 00");
    let r = ScanStats::of(&real.scan(0).expect("scan").points);
    let sensor = SensorModel::hdl64e();
    let world = build_world(Style::Urban, 3, 100, 0.1, &sensor).expect("world");
    let mut buf = RenderBuffers::default();
    let mut scan = RenderedScan::default();
    render_scan(
        &world,
        &sensor,
        &SweepOptions { t_ref_s: 5.0, motion_skew: true, noise_seed: 1, frame: 50 },
        &mut buf,
        &mut scan,
    );
    let s = ScanStats::of(&scan.points);
    let ratio = s.points as f64 / r.points as f64;
    assert!((0.75..1.25).contains(&ratio), "points sim {} real {}", s.points, r.points);
    assert!(
        (s.fill_ratio_64x1024 - r.fill_ratio_64x1024).abs() < 0.1,
        "fill sim {} real {}",
        s.fill_ratio_64x1024,
        r.fill_ratio_64x1024
    );
    assert!((s.mean_reflectance - r.mean_reflectance).abs() < 0.1);
}

#[test]
fn points_of_an_offset_laser_lie_on_its_cone() {
    // One upward and one downward laser with the HDL-64E's kind of origin offset (0.21 m / 0.14 m): every point
    // satisfies z = ρ·tan v + vo / cos v (range noise moves a point along its beam, which stays on the cone); near
    // points therefore appear above the laser's own elevation.
    let mut sensor = SensorModel::hdl64e();
    sensor.elevations_deg = vec![1.5, -12.0];
    sensor.vertical_offsets_m = vec![0.21, 0.14];
    sensor.beam_return_rate = Vec::new();
    sensor.ego_blocked = Vec::new();
    sensor.azimuth_steps = 1085;
    sensor.validate().expect("valid sensor");
    let world = build_world(Style::Urban, 4, 100, 0.1, &sensor).expect("world");
    let mut buf = RenderBuffers::default();
    let mut scan = RenderedScan::default();
    let opts = SweepOptions { t_ref_s: 3.0, motion_skew: false, noise_seed: 1, frame: 0 };
    render_scan(&world, &sensor, &opts, &mut buf, &mut scan);
    let mut checked = [0usize; 2];
    let mut lifted = 0usize;
    for p in &scan.points {
        let rho = f64::from(p[0]).hypot(f64::from(p[1]));
        let z = f64::from(p[2]);
        // Which laser: the one whose cone the point is nearest to.
        let resid = |b: usize| {
            let (v, vo) = (sensor.elevations_deg[b].to_radians(), sensor.vertical_offsets_m[b]);
            z - (rho * v.tan() + vo / v.cos())
        };
        let b = if resid(0).abs() < resid(1).abs() { 0 } else { 1 };
        assert!(resid(b).abs() < 2e-3 * (1.0 + rho / 10.0), "point {p:?} off its cone by {}", resid(b));
        checked[b] += 1;
        let apparent = z.atan2(rho).to_degrees();
        if b == 0 && rho < 15.0 && apparent > sensor.elevations_deg[0] + 0.5 {
            lifted += 1;
        }
    }
    assert!(checked[0] > 300 && checked[1] > 300, "{checked:?}");
    assert!(lifted > 50, "near points of the upper laser appear higher ({lifted})");
}

/// Figures of a drive, from its per-scan poses (10 Hz).
#[derive(Debug)]
struct DriveFigures {
    length_m: f64,
    max_step_m: f64,
    first_step_m: f64,
    /// Longest run of standing scans after the first 50 m, seconds.
    longest_stop_s: f64,
    stops: usize,
    left_turns: usize,
    right_turns: usize,
    max_yaw_rate_deg_s: f64,
    /// Closest approach to the start after 300 m driven, and where (distance driven).
    loop_gap_m: f64,
    loop_at_m: f64,
}

fn drive_figures(world: &lodo_sim::World, frames: usize) -> DriveFigures {
    let (_, poses) = lodo_sim::sequence_poses(world, frames, 0.1);
    let xy: Vec<[f64; 2]> = poses.iter().map(|p| [p.translation.vector.x, p.translation.vector.y]).collect();
    let yaw: Vec<f64> = poses
        .iter()
        .map(|p| {
            let r = p.rotation.to_rotation_matrix();
            r[(1, 0)].atan2(r[(0, 0)])
        })
        .collect();
    let steps: Vec<f64> = xy.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).collect();
    let mut driven = vec![0.0];
    for s in &steps {
        driven.push(driven.last().expect("starts with 0") + s);
    }
    // Stops: runs of scans moving less than 5 mm, counted from 50 m on (the start from rest is not a stop).
    let (mut run, mut longest, mut stops) = (0usize, 0usize, 0usize);
    for (k, s) in steps.iter().enumerate() {
        if *s < 0.005 && driven[k] > 50.0 {
            run += 1;
            if run == 20 {
                stops += 1;
            }
            longest = longest.max(run);
        } else {
            run = 0;
        }
    }
    // Turns: runs of scans turning faster than 0.5° per scan (gaps of up to 5 scans bridged), at least 45° in all.
    let dyaw: Vec<f64> = yaw
        .windows(2)
        .map(|w| {
            (w[1] - w[0] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
        })
        .collect();
    let (mut left, mut right) = (0usize, 0usize);
    let (mut acc, mut gap) = (0.0f64, 0usize);
    for d in dyaw.iter().chain(std::iter::repeat_n(&0.0, 6)) {
        if d.abs() > 0.5f64.to_radians() {
            acc += d;
            gap = 0;
        } else {
            gap += 1;
            if gap > 5 && acc != 0.0 {
                if acc > 45f64.to_radians() {
                    left += 1;
                } else if acc < -45f64.to_radians() {
                    right += 1;
                }
                acc = 0.0;
            }
        }
    }
    let max_yaw_rate_deg_s = dyaw.iter().fold(0.0f64, |m, d| m.max(d.abs())).to_degrees() / 0.1;
    let (mut loop_gap_m, mut loop_at_m) = (f64::INFINITY, f64::NAN);
    for (k, p) in xy.iter().enumerate() {
        let gap = p[0].hypot(p[1]);
        if driven[k] > 300.0 && gap < loop_gap_m {
            loop_gap_m = gap;
            loop_at_m = driven[k];
        }
    }
    DriveFigures {
        length_m: *driven.last().expect("starts with 0"),
        max_step_m: steps.iter().fold(0.0, |m: f64, s| m.max(*s)),
        first_step_m: steps[0],
        longest_stop_s: longest as f64 * 0.1,
        stops,
        left_turns: left,
        right_turns: right,
        max_yaw_rate_deg_s,
        loop_gap_m,
        loop_at_m,
    }
}

#[test]
fn the_kitti_like_route_is_long_turns_stops_and_loops_back_past_its_start() {
    let sensor = SensorModel::hdl64e();
    let variation = WorldVariation { route: Route::KittiLike, ..WorldVariation::default() };
    // The demo's test drive (sequence 12 of seed 16, 2700 frames: 2.1 km) and two other worlds with 5 minutes of
    // drive (how far they get depends on their stops: the urban one stops at 12 crossings).
    let cases = [
        (Style::Suburban, lodo_sim::world_seed(16, 12), 2700, 2000.0),
        (Style::Suburban, 3, 3000, 1800.0),
        (Style::Urban, 4, 3000, 1800.0),
    ];
    for (style, seed, frames, min_length_m) in cases {
        let world = build_world_varied(style, seed, frames, 0.1, &sensor, &variation).expect("world");
        let f = drive_figures(&world, frames);
        eprintln!("{} seed {seed}: {f:?}", style.name());
        let what = format!("{} seed {seed}: {f:?}", style.name());
        assert!(f.length_m >= min_length_m, "at least {min_length_m} m: {what}");
        assert!(f.max_step_m <= 1.4 + 1e-6, "at most 1.4 m per scan: {what}");
        assert!(f.first_step_m < 0.05, "starts from rest: {what}");
        assert!(f.stops >= 1 && f.longest_stop_s >= 3.5, "a full stop of a few seconds: {what}");
        assert!(f.left_turns >= 3 && f.right_turns >= 3, "turns both ways: {what}");
        assert!(f.left_turns + f.right_turns >= 10, "many turns: {what}");
        assert!(f.max_yaw_rate_deg_s < 45.0, "yaw rates of a car in a city: {what}");
        assert!(f.loop_gap_m < 5.0, "back past the start: {what}");
        assert!(f.loop_at_m < f.length_m - 100.0, "the loop closes before the end: {what}");
    }
    // Deterministic for its seed.
    let a = build_world_varied(Style::Suburban, 3, 300, 0.1, &sensor, &variation).expect("world");
    let b = build_world_varied(Style::Suburban, 3, 300, 0.1, &sensor, &variation).expect("world");
    assert_eq!(lodo_sim::sequence_poses(&a, 300, 0.1), lodo_sim::sequence_poses(&b, 300, 0.1));
    // No street grid on the open road.
    assert!(matches!(
        build_world_varied(Style::Highway, 3, 100, 0.1, &sensor, &variation),
        Err(SimError::BadConfig(_))
    ));
    assert_eq!(Route::parse("kitti-like").expect("parse"), Route::KittiLike);
    assert!(Route::parse("figure-eight").is_err());
}
