//! Golden summaries of the front end on a synthetic scan pair (generated here) and on real KITTI pairs (skipped when
//! kitti-mini is absent). Summaries with tolerances live in `fixtures/frontend/*.json`; regenerate them with
//! `UPDATE_GOLDEN=1 cargo test -p lodo-mkp --test golden` and review the diff.

use std::path::PathBuf;

use lodo_mkp::{
    DEFAULT_RESIDUAL_THRESHOLD_M, FrontEnd, FrontEndConfig, GroundExclusion, NoEstimate, PairFrame,
    PairResult,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde_json::{Value, json};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/frontend").join(name)
}

/// Axis-aligned boxes plus a ground plane, ray-cast by an HDL-64E-like sensor (64 rings over +2°…−24.8°,
/// 2048 azimuth steps) placed at `world_from_lidar`.
fn simulate(world_from_lidar: &Isometry3<f64>) -> Vec<[f32; 4]> {
    let boxes: Vec<([f64; 3], [f64; 3])> = (0..24)
        .map(|k| {
            let a = k as f64 * 0.2618 + 0.1;
            let d = 8.0 + (k % 5) as f64 * 4.5;
            let (cx, cy) = (d * a.cos(), d * a.sin());
            let (sx, sy, sz) =
                (0.8 + (k % 3) as f64 * 0.7, 0.6 + (k % 4) as f64 * 0.5, 0.8 + (k % 6) as f64 * 0.6);
            ([cx - sx, cy - sy, -1.73], [cx + sx, cy + sy, -1.73 + sz])
        })
        .collect();
    let origin = world_from_lidar.translation.vector;
    let mut pts = Vec::new();
    for ring in 0..64 {
        let pitch = (2.0 - 26.8 * ring as f64 / 63.0).to_radians();
        for step in 0..2048 {
            let yaw = step as f64 / 2048.0 * std::f64::consts::TAU - std::f64::consts::PI;
            let dir_l = Vector3::new(pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin());
            let dir = world_from_lidar.rotation * dir_l;
            let mut best = if dir.z < -1e-6 { (-1.73 - origin.z) / dir.z } else { f64::INFINITY };
            for (lo, hi) in &boxes {
                let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
                for ax in 0..3 {
                    let inv = 1.0 / dir[ax];
                    let (mut a, mut b) = ((lo[ax] - origin[ax]) * inv, (hi[ax] - origin[ax]) * inv);
                    if a > b {
                        std::mem::swap(&mut a, &mut b);
                    }
                    t0 = t0.max(a);
                    t1 = t1.min(b);
                }
                if t0 <= t1 && t0 > 0.0 && t0 < best {
                    best = t0;
                }
            }
            if best.is_finite() && best < 80.0 {
                let p = dir_l * best;
                pts.push([p.x as f32, p.y as f32, p.z as f32, 0.5]);
            }
        }
    }
    pts
}

fn summarize(fe_pair: &PairResult, gt: &Isometry3<f64>, fill_ratio: f64, valid_pixels: usize) -> Value {
    let m = fe_pair.mkps().expect("pair has MKPs");
    let good = m.count_good(gt, DEFAULT_RESIDUAL_THRESHOLD_M);
    json!({
        "valid_pixels": valid_pixels,
        "fill_ratio": fill_ratio,
        "keypoints": fe_pair.stats.keypoints_next,
        "matches": fe_pair.stats.matches,
        "real_mkps": m.len(),
        "good_share": good as f64 / m.len() as f64,
    })
}

/// Compare `got` with the fixture: each key must be within ±`rel` (relative) or ±`abs` of the stored value.
fn check_golden(name: &str, got: &Value) {
    let path = fixture(name);
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        let doc = json!({
            "made_by": "UPDATE_GOLDEN=1 cargo test -p lodo-mkp --test golden",
            "tolerance": {"relative": 0.25, "absolute_share": 0.08},
            "values": got,
        });
        std::fs::write(&path, serde_json::to_string_pretty(&doc).expect("json") + "\n")
            .expect("write fixture");
        return;
    }
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(&path).expect("fixture")).expect("json");
    let rel = doc["tolerance"]["relative"].as_f64().expect("rel");
    let abs_share = doc["tolerance"]["absolute_share"].as_f64().expect("abs");
    let want = doc["values"].as_object().expect("values");
    for (k, v) in want {
        let (w, g) = (v.as_f64().expect("number"), got[k].as_f64().unwrap_or(f64::NAN));
        let ok = if k.ends_with("ratio") || k.ends_with("share") {
            (g - w).abs() <= abs_share
        } else {
            (g - w).abs() <= rel * w.abs().max(1.0)
        };
        assert!(ok, "{name}: {k} = {g}, golden {w} (tolerance rel {rel}, abs share {abs_share})");
    }
}

#[test]
fn synthetic_pair_golden() {
    let world_from_0 = Isometry3::identity();
    let world_from_1 = Isometry3::from_parts(
        Translation3::new(0.8, 0.05, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.5f64.to_radians()),
    );
    let next_from_prev = world_from_1.inverse() * world_from_0;
    let (s0, s1) = (simulate(&world_from_0), simulate(&world_from_1));
    assert!(s0.len() > 60_000);
    let mut fe = FrontEnd::new(FrontEndConfig::default()).expect("front end");
    assert!(fe.push(&s0).expect("push").is_none());
    let pair = fe.push(&s1).expect("push").expect("pair");
    let last = fe.last_frame().expect("frame");
    let got = summarize(&pair, &next_from_prev, last.fill_ratio, last.project.n_valid_pixels);
    // Sanity independent of the fixture: the simulated motion is recovered by most MKPs.
    assert!(got["real_mkps"].as_u64().expect("n") >= 30, "{got}");
    // Flat ground looks identical in every frame (each ring hits it at a fixed range), so ground keypoints match
    // "in place" with a residual equal to the motion: the good share is well below 1 even here.
    assert!(got["good_share"].as_f64().expect("share") > 0.15, "{got}");
    // Every MKP's points are real scan points.
    let m = pair.mkps().expect("mkps");
    for (row, info) in m.rows.iter().zip(&m.info) {
        let p = s0[info.point_prev as usize];
        assert_eq!([row[0], row[1], row[2]], [p[0], p[1], p[2]]);
    }
    check_golden("synthetic.json", &got);
}

/// Ground exclusion (the default) must raise the good share over the same front end without it, and leave no
/// keypoint on a ground pixel.
#[test]
fn ground_exclusion_raises_good_share() {
    let world_from_1 = Isometry3::from_parts(
        Translation3::new(0.8, 0.05, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.5f64.to_radians()),
    );
    let next_from_prev = world_from_1.inverse();
    let (s0, s1) = (simulate(&Isometry3::identity()), simulate(&world_from_1));
    let share = |cfg: FrontEndConfig| {
        let mut fe = FrontEnd::new(cfg).expect("front end");
        assert!(fe.push(&s0).expect("push").is_none());
        let pair = fe.push(&s1).expect("push").expect("pair");
        let last = fe.last_frame().expect("frame");
        if matches!(cfg.exclude_ground, GroundExclusion::Detection(_)) {
            assert!(last.n_ground_pixels > 10_000, "{} ground pixels", last.n_ground_pixels);
            assert!(!last.keypoint_ground.iter().any(|&g| g), "a keypoint on a ground pixel");
        }
        let m = pair.mkps().expect("mkps");
        m.count_good(&next_from_prev, DEFAULT_RESIDUAL_THRESHOLD_M) as f64 / m.len() as f64
    };
    // The motion-guided stage off: it would take the in-place ground matches out too, and hide what the
    // exclusion does.
    let plain = FrontEndConfig { guided: None, ..FrontEndConfig::default() };
    let on = share(plain);
    let off = share(FrontEndConfig { exclude_ground: GroundExclusion::Off, ..plain });
    assert!(on > off + 0.03, "good share with ground exclusion {on:.3}, without {off:.3}");
}

#[test]
fn bad_input_gives_typed_results() {
    let mut fe = FrontEnd::new(FrontEndConfig::default()).expect("front end");
    let good = simulate(&Isometry3::identity());
    assert!(fe.push(&good).expect("push").is_none());
    let r = fe.push(&[]).expect("empty scan is not an error");
    assert_eq!(r.expect("pair").no_estimate(), Some(NoEstimate::EmptyScan { frame: PairFrame::Next }));
    let far = vec![[500.0f32, 0.0, 0.0, 0.0]; 100];
    let r = fe.push(&far).expect("push").expect("pair");
    assert_eq!(r.no_estimate(), Some(NoEstimate::EmptyScan { frame: PairFrame::Prev }));
    let r = fe.push(&good).expect("push").expect("pair");
    assert_eq!(r.no_estimate(), Some(NoEstimate::AllOutOfRange { frame: PairFrame::Prev, n_points: 100 }));
    // Three points: a valid image, but no texture to match.
    let tiny = [[10.0f32, 0.0, 0.0, 0.0], [0.0, 10.0, 0.0, 0.0], [0.0, -10.0, -1.0, 0.0]];
    fe.reset();
    assert!(fe.push(&tiny).expect("push").is_none());
    let r = fe.push(&tiny).expect("push").expect("pair");
    assert!(matches!(r.no_estimate(), Some(NoEstimate::TooFewMkps { min: 3, .. })), "{r:?}");
}

#[test]
fn real_pairs_golden() {
    let Some(root) = lodo_kitti::testdata::kitti_mini_or_skip("real_pairs_golden") else { return };
    let mut values = serde_json::Map::new();
    for id in ["00", "04"] {
        let seq = lodo_kitti::Sequence::open(&root, id).expect("sequence");
        let gt = lodo_kitti::next_from_prev(&seq.lidar_poses().expect("poses"));
        let mut fe = FrontEnd::new(FrontEndConfig::default()).expect("front end");
        fe.push(&seq.scan(0).expect("scan").points).expect("push");
        let pair = fe.push(&seq.scan(1).expect("scan").points).expect("push").expect("pair");
        let last = fe.last_frame().expect("frame");
        let s = summarize(&pair, &gt[0], last.fill_ratio, last.project.n_valid_pixels);
        for (k, v) in s.as_object().expect("obj") {
            values.insert(format!("{id}_{k}"), v.clone());
        }
    }
    check_golden("real.json", &Value::Object(values));
}

/// A scan that does not fit the range image after others did (a quarter of its rings: a sensor with fewer
/// beams, or one tilted so most of them miss) is one bad scan: both pairs it is part of have no estimate and the
/// stream goes on; as the first scan of a stream it is an error (the configured sensor is wrong).
#[test]
fn a_misfit_scan_after_a_fitting_one_is_skipped_not_fatal() {
    let good = simulate(&Isometry3::identity());
    let next = simulate(&Isometry3::translation(0.5, 0.0, 0.0));
    let sparse: Vec<[f32; 4]> = good
        .iter()
        .copied()
        .filter(|p| {
            let pitch_deg = f64::from(p[2]).atan2(f64::from(p[0]).hypot(f64::from(p[1]))).to_degrees();
            ((2.0 - pitch_deg) * 63.0 / 26.8).round() as i64 % 4 == 0
        })
        .collect();
    let mut fe = FrontEnd::new(FrontEndConfig::default()).expect("front end");
    let err = fe.push(&sparse).expect_err("a first scan that does not fit is an error");
    assert!(err.to_string().contains("does not fit"), "{err}");
    assert!(fe.push(&good).expect("push").is_none());
    let r = fe.push(&sparse).expect("a later misfit is no error").expect("pair");
    assert_eq!(r.no_estimate(), Some(NoEstimate::DoesNotFit { frame: PairFrame::Next }));
    let r = fe.push(&next).expect("push").expect("pair");
    assert_eq!(r.no_estimate(), Some(NoEstimate::DoesNotFit { frame: PairFrame::Prev }));
    let r = fe.push(&good).expect("push").expect("pair");
    assert!(r.mkps().is_some_and(|m| m.len() > 50), "{:?}", r.stats);
}

/// A turn of 60° between two scans: the ordinary window (±24 columns, ±8°) finds few MKPs, the guided search
/// (the column profiles' shift) finds the turn and many good MKPs; without the search there are next to none.
#[test]
fn the_guided_search_matches_across_a_fast_turn() {
    let prev_pose = Isometry3::identity();
    let next_pose = Isometry3::from_parts(
        Translation3::new(0.3, 0.0, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 60f64.to_radians()),
    );
    let (a, b) = (simulate(&prev_pose), simulate(&next_pose));
    let next_from_prev = next_pose.inverse() * prev_pose;
    // The motion-guided stage finds this turn too (its sweep tries the profiles' yaw): off here, to see the search.
    let run = |search| {
        let mut fe =
            FrontEnd::new(FrontEndConfig { search, guided: None, ..FrontEndConfig::default() }).unwrap();
        fe.push(&a).unwrap();
        fe.push(&b).unwrap().unwrap()
    };
    let searched = run(Some(lodo_mkp::MatchSearch::default()));
    assert!(searched.stats.searched, "{:?}", searched.stats);
    // 60° of 1024 columns: about 171 columns.
    assert!((searched.stats.col_offset.abs() - 171).abs() <= 4, "{:?}", searched.stats);
    let m = searched.mkps().expect("mkps");
    let good = m.count_good(&next_from_prev, DEFAULT_RESIDUAL_THRESHOLD_M);
    // Measured: 157 good of 291 (the boxes repeat, so a wide window finds wrong twins too; RANSAC takes the rest).
    assert!(good >= 100 && good * 10 >= m.len() * 4, "{good} good of {}", m.len());
    let plain = run(None);
    let plain_good = plain.mkps().map_or(0, |m| m.count_good(&next_from_prev, DEFAULT_RESIDUAL_THRESHOLD_M));
    assert!(plain_good < 10, "{plain_good} good MKPs without the search");
}

/// The search runs where the column profiles' shift lies beyond the ordinary window, however many MKPs that
/// window found: a dense sensor turning fast leaves hundreds of wrong MKPs in it (a wide-field handheld sensor
/// turning 30° between keyframes: 350, no RANSAC consensus). Here the MKP count alone never triggers it.
#[test]
fn the_search_runs_where_the_yaw_lies_beyond_the_window() {
    let next_pose = Isometry3::from_parts(
        Translation3::new(0.3, 0.0, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 60f64.to_radians()),
    );
    let (a, b) = (simulate(&Isometry3::identity()), simulate(&next_pose));
    let search = lodo_mkp::MatchSearch { below_mkps: 0, ..lodo_mkp::MatchSearch::default() };
    let mut fe =
        FrontEnd::new(FrontEndConfig { search: Some(search), guided: None, ..FrontEndConfig::default() })
            .unwrap();
    fe.push(&a).unwrap();
    let r = fe.push(&b).unwrap().unwrap();
    assert!(r.stats.searched && (r.stats.col_offset.abs() - 171).abs() <= 4, "{:?}", r.stats);
    let good = r.mkps().expect("mkps").count_good(&next_pose.inverse(), DEFAULT_RESIDUAL_THRESHOLD_M);
    assert!(good >= 100, "{good} good MKPs");
    // A small turn stays with the ordinary window.
    let (c, d) = (simulate(&Isometry3::identity()), simulate(&Isometry3::translation(0.5, 0.0, 0.0)));
    fe.reset();
    fe.push(&c).unwrap();
    let r = fe.push(&d).unwrap().unwrap();
    assert!(!r.stats.searched, "{:?}", r.stats);
}

/// Pitch and roll between two scans (4° and 3°, a handheld sensor): features in front and behind move by some
/// 9 rows, beyond the window's ±2, and the ordinary window keeps few good MKPs; the sector row profiles find the
/// tilt and a pass with every window moved by it matches many. No guess: the motion-guided stage is off.
#[test]
fn a_tilt_between_the_scans_is_found_and_matched_across() {
    let next_pose = Isometry3::from_parts(
        Translation3::new(0.3, 0.1, 0.0),
        UnitQuaternion::from_euler_angles(3f64.to_radians(), 4f64.to_radians(), 2f64.to_radians()),
    );
    let (a, b) = (simulate(&Isometry3::identity()), simulate(&next_pose));
    let run = |search| {
        let mut fe =
            FrontEnd::new(FrontEndConfig { search, guided: None, ..FrontEndConfig::default() }).unwrap();
        fe.push(&a).unwrap();
        fe.push(&b).unwrap().unwrap()
    };
    let good = |r: &lodo_mkp::PairResult| {
        r.mkps().map_or(0, |m| m.count_good(&next_pose.inverse(), DEFAULT_RESIDUAL_THRESHOLD_M))
    };
    let tilted = run(Some(lodo_mkp::MatchSearch::default()));
    assert!(tilted.stats.tilted && tilted.stats.tilt_rows > 6.0, "{:?}", tilted.stats);
    let plain = run(None);
    // Measured: 53 good of 139 MKPs, against 9 good without the search (tilt 10.8 rows).
    assert!(
        good(&tilted) >= 40 && good(&tilted) >= 4 * good(&plain),
        "{} good MKPs, {} without",
        good(&tilted),
        good(&plain)
    );
}

/// A large motion between two scans (3.5 m forward and a 20° turn: every third scan of a car at 75 km/h in a
/// bend): the ordinary window and the search find few good MKPs; the motion-guided stage finds the motion from
/// the pair itself and matches many. Without any guess, and with the search off so it is the guided stage alone.
#[test]
fn the_motion_guided_pass_matches_across_a_large_motion() {
    let prev_pose = Isometry3::identity();
    let next_pose = Isometry3::from_parts(
        Translation3::new(3.5, 0.4, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 20f64.to_radians()),
    );
    let (a, b) = (simulate(&prev_pose), simulate(&next_pose));
    let next_from_prev = next_pose.inverse() * prev_pose;
    let run = |guided| {
        let mut fe =
            FrontEnd::new(FrontEndConfig { search: None, guided, ..FrontEndConfig::default() }).unwrap();
        fe.push(&a).unwrap();
        fe.push(&b).unwrap().unwrap()
    };
    let good_of = |r: &lodo_mkp::PairResult| {
        r.mkps().map_or((0, 0), |m| (m.count_good(&next_from_prev, DEFAULT_RESIDUAL_THRESHOLD_M), m.len()))
    };
    let plain = run(None);
    let guided = run(Some(lodo_mkp::GuidedMatching::default()));
    let ((plain_good, plain_n), (good, n)) = (good_of(&plain), good_of(&guided));
    assert!(guided.stats.guided.ran && guided.stats.guided.replaced, "{:?}", guided.stats.guided);
    // Measured: 6 good of 89 without, 45 good of 94 with the guided stage (the rival RANSAC motion won).
    assert!(plain_good < 15, "{plain_good} good of {plain_n} without the guided stage");
    assert!(good >= 30 && good * 10 >= n * 4, "guided {good} good of {n}, plain {plain_good} of {plain_n}");
}
