//! The report folder: files, plot images, JSON without NaN, and the loaders' rules. Set
//! `LODO_EVAL_KEEP_REPORT=DIR` to keep the fixture report in DIR for looking at the plots.

use std::path::PathBuf;

use lodo_eval::load::{load_dataset, load_pairs};
use lodo_eval::{
    EvalError, ReportOptions, SequenceInput, evaluate, format_tables, metrics_json_string, write_report,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/metrics")
}

#[test]
fn report_folder_has_json_table_and_png_svg_plots() {
    let root = fixtures();
    let (methods, seqs) = load_dataset(&root, &[root.join("results")], &[], &[]).expect("load");
    let eval = evaluate(methods, seqs).expect("evaluate");
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = std::env::var_os("LODO_EVAL_KEEP_REPORT")
        .map(PathBuf::from)
        .unwrap_or_else(|| tmp.path().join("report"));
    let files = write_report(&eval, &out, &ReportOptions::default()).expect("report");
    let json = std::fs::read_to_string(&files.metrics_json).expect("json");
    assert!(!json.contains("NaN") && !json.contains("inf"), "no non-finite numbers");
    let v: serde_json::Value = serde_json::from_str(&json).expect("valid JSON");
    assert_eq!(v["methods"], serde_json::json!(["drifty", "noisy"]));
    assert!(v["pooled"]["drifty"]["t_rel_pct"].as_f64().is_some_and(|t| t > 0.5 && t < 5.0));
    let table = std::fs::read_to_string(&files.table).expect("table");
    assert!(table.contains("t_rel[%]") && table.contains("r_rel[deg/100m]") && table.contains("pooled"));
    let names: Vec<String> =
        files.plots.iter().map(|p| p.file_name().expect("name").to_string_lossy().into_owned()).collect();
    for stem in [
        "trajectory_00",
        "trajectory_02",
        "errors_00",
        "errors_01",
        "errors_pooled",
        "rpe_02",
        "drift_summary",
    ] {
        for ext in ["png", "svg"] {
            assert!(names.contains(&format!("{stem}.{ext}")), "{stem}.{ext} in {names:?}");
        }
    }
    // Sequence 02 has no segment: no error-vs-length plot for it.
    assert!(!names.iter().any(|n| n.starts_with("errors_02")));
    let img = image::open(out.join("plots/trajectory_00.png")).expect("PNG decodes");
    assert_eq!((img.width(), img.height()), (900, 900));
    // Not a blank image: some dark (ground truth) and some coloured pixels.
    let rgb = img.to_rgb8();
    assert!(rgb.pixels().filter(|p| p.0.iter().all(|&c| c < 40)).count() > 1000);
    assert!(rgb.pixels().filter(|p| p.0 == [31, 119, 180]).count() > 500, "method colour present");
    let svg = std::fs::read_to_string(out.join("plots/errors_pooled.svg")).expect("svg");
    assert!(svg.starts_with("<svg") && svg.contains("Path length [m]") && svg.contains("Speed [km/h]"));
    assert!(svg.contains("deg/100 m") && svg.contains("drifty") && svg.contains("noisy"));
    let svg = std::fs::read_to_string(out.join("plots/drift_summary.svg")).expect("svg");
    assert!(svg.contains("log scale") && svg.contains("drifty") && svg.contains("noisy"));

    // One sequence: its drift plot and no pooled copy of it.
    let (methods, seqs) =
        load_dataset(&root, &[root.join("results")], &[], &["00".to_string()]).expect("load one sequence");
    let eval = evaluate(methods, seqs).expect("evaluate");
    let files = write_report(&eval, &tmp.path().join("one"), &ReportOptions::default()).expect("report");
    let names: Vec<String> =
        files.plots.iter().map(|p| p.file_name().expect("name").to_string_lossy().into_owned()).collect();
    assert!(names.contains(&"errors_00.png".to_string()) && names.contains(&"drift_summary.png".to_string()));
    assert!(!names.iter().any(|n| n.starts_with("errors_pooled")), "{names:?}");
}

fn straight(n: usize, step: f64) -> Vec<Isometry3<f64>> {
    (0..n)
        .map(|i| {
            Isometry3::from_parts(Translation3::new(0.0, 0.0, step * i as f64), UnitQuaternion::identity())
        })
        .collect()
}

#[test]
fn evaluate_rejects_inputs_that_do_not_fit() {
    let seq = |est: Vec<Vec<Isometry3<f64>>>| SequenceInput {
        name: "07".into(),
        gt: straight(30, 1.0),
        estimates: est,
    };
    let err = evaluate(vec!["a".into()], vec![seq(vec![straight(29, 1.0)])]).expect_err("count mismatch");
    let msg = err.to_string();
    assert!(msg.contains("sequence 07, a") && msg.contains("30 vs 29"), "{msg}");
    assert!(matches!(
        evaluate(vec!["a".into(), "b".into()], vec![seq(vec![straight(30, 1.0)])]),
        Err(EvalError::Input(_))
    ));
    assert!(matches!(
        evaluate(vec!["a".into(), "a".into()], vec![seq(vec![straight(30, 1.0); 2])]),
        Err(EvalError::Input(_))
    ));
    let mut bad = straight(30, 1.0);
    bad[4].translation.vector = Vector3::new(f64::NAN, 0.0, 0.0);
    let msg = evaluate(vec!["a".into()], vec![seq(vec![bad])]).expect_err("NaN").to_string();
    assert!(msg.contains("estimate pose 4: non-finite"), "{msg}");
}

#[test]
fn no_segment_anywhere_gives_dashes_and_nulls() {
    let s =
        SequenceInput { name: "short".into(), gt: straight(40, 1.0), estimates: vec![straight(40, 1.05)] };
    let eval = evaluate(vec!["m".into()], vec![s]).expect("evaluate");
    let table = format_tables(&eval);
    assert!(!table.to_lowercase().contains("nan"), "{table}");
    let json = metrics_json_string(&eval);
    let v: serde_json::Value = serde_json::from_str(&json).expect("json");
    assert!(v["pooled"]["m"]["t_rel_pct"].is_null());
    assert!(v["pooled"]["m"]["mean_of_sequences_t_rel_pct"].is_null());
    assert_eq!(v["pooled"]["m"]["segments"], 0);
    // 5 cm of extra motion per frame.
    assert!((v["pooled"]["m"]["rpe"]["t_mean_cm"].as_f64().expect("rpe") - 5.0).abs() < 1e-6);
}

#[test]
fn pairs_form_rules() {
    let root = fixtures();
    let gt0 = root.join("poses/00.txt");
    let gt2 = root.join("poses/02.txt");
    let d = |m: &str, s: &str| root.join(format!("results/{m}/{s}.txt"));
    // One method, two sequences: named after the estimates' folder.
    let (methods, seqs) =
        load_pairs(&[gt0.clone(), gt2.clone()], &[d("drifty", "00"), d("drifty", "02")], &[]).expect("load");
    assert_eq!(methods, vec!["drifty"]);
    assert_eq!(seqs.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), vec!["00", "02"]);
    // Two methods on one sequence, labelled.
    let (methods, seqs) = load_pairs(
        std::slice::from_ref(&gt2),
        &[d("drifty", "02"), d("noisy", "02")],
        &["A".into(), "B".into()],
    )
    .expect("load");
    assert_eq!(methods, vec!["A", "B"]);
    assert_eq!(seqs[0].estimates.len(), 2);
    // Wrong counts.
    assert!(matches!(
        load_pairs(&[gt0.clone(), gt2.clone()], &[d("drifty", "00")], &[]),
        Err(EvalError::Input(_))
    ));
    assert!(matches!(
        load_pairs(std::slice::from_ref(&gt2), &[d("drifty", "02")], &["a".into(), "b".into()]),
        Err(EvalError::Input(_))
    ));
    // A pose-count mismatch surfaces at evaluation, naming sequence and method.
    let (methods, seqs) = load_pairs(&[gt0], &[d("drifty", "02")], &[]).expect("load");
    let msg = evaluate(methods, seqs).expect_err("1000 vs 60").to_string();
    assert!(msg.contains("1000 vs 60"), "{msg}");
}

#[test]
fn dataset_form_rules() {
    let root = fixtures();
    // One results folder per method, labels replace names, sequence ids padded like the devkit's %02d.
    let (methods, seqs) = load_dataset(
        &root,
        &[root.join("results/noisy"), root.join("results/drifty")],
        &["N".into(), "D".into()],
        &["2".into()],
    )
    .expect("load");
    assert_eq!(methods, vec!["N", "D"]);
    assert_eq!(seqs.len(), 1);
    assert_eq!(seqs[0].name, "02");
    // A sequence without ground truth, or without results, is a clear error.
    let msg =
        load_dataset(&root, &[root.join("results")], &[], &["09".into()]).expect_err("no 09").to_string();
    assert!(msg.contains("no ground truth"), "{msg}");
    let tmp = tempfile::tempdir().expect("tmp");
    std::fs::create_dir_all(tmp.path().join("m")).expect("mkdir");
    std::fs::copy(root.join("results/noisy/02.txt"), tmp.path().join("m/02.txt")).expect("copy");
    let msg =
        load_dataset(&root, &[tmp.path().join("m")], &[], &["00".into()]).expect_err("no 00").to_string();
    assert!(msg.contains("has no"), "{msg}");
    // Default sequences: only those every method has.
    let (_, seqs) = load_dataset(&root, &[tmp.path().join("m")], &[], &[]).expect("load");
    assert_eq!(seqs.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), vec!["02"]);
}

#[test]
fn kitti_mini_ground_truth_against_itself_in_another_world_frame() {
    let Some(root) = lodo_kitti::testdata::kitti_mini_or_skip("kitti_mini_ground_truth_against_itself")
    else {
        return;
    };
    let gt = lodo_kitti::read_poses(&root.join("poses/00.txt")).expect("real poses");
    // The same trajectory expressed in a world frame 10 m away and turned 30 degrees: relative errors are zero,
    // and the ATE alignment undoes the change of frame.
    let world = Isometry3::from_parts(
        Translation3::new(10.0, -1.0, 3.0),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 30f64.to_radians()),
    );
    let moved: Vec<_> = gt.iter().map(|p| world * p).collect();
    let eval =
        evaluate(vec!["moved".into()], vec![SequenceInput { name: "00".into(), gt, estimates: vec![moved] }])
            .expect("evaluate");
    let m = &eval.sequences[0].metrics[0];
    assert_eq!(m.segments.len(), 0, "10 frames: no 100 m segment");
    let rpe = m.rpe.expect("9 pairs");
    assert_eq!(rpe.pairs, 9);
    assert!(rpe.t_rmse_cm < 1e-6 && rpe.r_rmse_deg < 1e-6, "{rpe:?}");
    // Ten frames of a straight drive are collinear to ~1e-8 m (second and third singular values of the position
    // covariance: 5e-11 and 1e-15 m²), so the rotation about the line is barely determined; the residual is
    // micrometres, not zero.
    assert!(m.ate.rmse_m < 1e-4, "{:?}", m.ate);
    assert!(m.path_length_m > 5.0 && m.path_length_m < 20.0, "10 frames at city speed: {}", m.path_length_m);
}
