//! The metrics against numbers computed independently (fixtures/metrics/make_golden.py: a numpy port of the
//! devkit's evaluate_odometry.cpp for t_rel / r_rel and their bins, evo for RPE and ATE), on the stored synthetic
//! trajectories. No Python is needed here: the numbers are in golden.json.

use std::path::PathBuf;

use lodo_eval::load::load_dataset;
use lodo_eval::{MetricsJson, evaluate, metrics_json};
use serde_json::Value;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/metrics")
}

fn golden() -> Value {
    let text = std::fs::read_to_string(fixtures().join("golden.json")).expect("fixtures/metrics/golden.json");
    serde_json::from_str(&text).expect("golden.json parses")
}

fn close(what: &str, ours: Option<f64>, theirs: &Value, rel: f64) {
    match (ours, theirs.as_f64()) {
        (None, None) => {}
        (Some(a), Some(b)) => {
            let err = (a - b).abs() / b.abs().max(1e-12);
            assert!(err <= rel, "{what}: ours {a} vs golden {b} (relative difference {err:.2e} > {rel:.0e})");
        }
        (a, _) => panic!("{what}: ours {a:?} vs golden {theirs}"),
    }
}

fn ours_json() -> Value {
    let root = fixtures();
    let (methods, seqs) = load_dataset(&root, &[root.join("results")], &[], &[]).expect("fixtures load");
    assert_eq!(methods, vec!["drifty".to_string(), "noisy".to_string()], "one method per subfolder, sorted");
    assert_eq!(seqs.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), vec!["00", "01", "02"]);
    let eval = evaluate(methods, seqs).expect("evaluates");
    let doc: MetricsJson = metrics_json(&eval);
    serde_json::to_value(&doc).expect("serialises")
}

fn compare_bins(what: &str, ours: &Value, theirs: &Value, tol_t: f64, tol_r: f64) {
    let (o, t) = (ours.as_array().expect("array"), theirs.as_array().expect("array"));
    let oc: Vec<(f64, u64)> = o
        .iter()
        .map(|b| (b["center"].as_f64().unwrap_or(-1.0), b["segments"].as_u64().unwrap_or(0)))
        .collect();
    let tc: Vec<(f64, u64)> = t
        .iter()
        .map(|b| (b["center"].as_f64().unwrap_or(-2.0), b["segments"].as_u64().unwrap_or(0)))
        .collect();
    assert_eq!(oc, tc, "{what}: bin centres and segment counts");
    for (a, b) in o.iter().zip(t) {
        let c = &a["center"];
        close(&format!("{what} {c} t_rel"), a["t_rel_pct"].as_f64(), &b["t_rel_pct"], tol_t);
        close(
            &format!("{what} {c} r_rel"),
            a["r_rel_deg_per_100m"].as_f64(),
            &b["r_rel_deg_per_100m"],
            tol_r,
        );
    }
}

#[test]
fn metrics_match_the_independent_implementations() {
    let g = golden();
    let ours = ours_json();
    let tol = &g["tolerance"];
    let (tt, tr) =
        (tol["t_rel_pct_rel"].as_f64().expect("tol"), tol["r_rel_deg_per_100m_rel"].as_f64().expect("tol"));
    let (trpe, tate) = (tol["rpe_rel"].as_f64().expect("tol"), tol["ate_rel"].as_f64().expect("tol"));
    let (bt, br) = (
        tol["bin_t_rel_pct_rel"].as_f64().expect("tol"),
        tol["bin_r_rel_deg_per_100m_rel"].as_f64().expect("tol"),
    );
    let mut checked_segments = 0;
    for seq in ours["sequences"].as_array().expect("sequences") {
        let name = seq["name"].as_str().expect("name");
        let gs = &g["sequences"][name];
        assert_eq!(seq["frames"], gs["frames"], "{name} frames");
        for (method, o) in seq["methods"].as_object().expect("methods") {
            let t = &gs["methods"][method];
            let what = format!("seq {name} {method}");
            assert_eq!(o["segments"], t["drift"]["segments"], "{what}: segment count");
            checked_segments += o["segments"].as_u64().unwrap_or(0);
            close(&format!("{what} t_rel"), o["t_rel_pct"].as_f64(), &t["drift"]["t_rel_pct"], tt);
            close(
                &format!("{what} r_rel"),
                o["r_rel_deg_per_100m"].as_f64(),
                &t["drift"]["r_rel_deg_per_100m"],
                tr,
            );
            compare_bins(&format!("{what} by length"), &o["by_length"], &t["by_length"], bt, br);
            compare_bins(&format!("{what} by speed"), &o["by_speed"], &t["by_speed_mps"], bt, br);
            assert_eq!(o["rpe"]["pairs"], t["rpe"]["pairs"], "{what}: RPE pairs");
            for k in ["t_mean_cm", "t_median_cm", "t_rmse_cm", "r_mean_deg", "r_median_deg", "r_rmse_deg"] {
                close(&format!("{what} RPE {k}"), o["rpe"][k].as_f64(), &t["rpe"][k], trpe);
            }
            assert_eq!(o["ate"]["poses"], t["ate"]["poses"], "{what}: ATE poses");
            for k in ["rmse_m", "mean_m", "median_m", "max_m"] {
                close(&format!("{what} ATE {k}"), o["ate"][k].as_f64(), &t["ate"][k], tate);
            }
        }
    }
    assert!(checked_segments > 1000, "the fixtures exercise many segments ({checked_segments})");
    for (method, o) in ours["pooled"].as_object().expect("pooled") {
        let t = &g["pooled"][method];
        let what = format!("pooled {method}");
        assert_eq!(o["segments"], t["drift"]["segments"], "{what}: segments");
        close(&format!("{what} t_rel"), o["t_rel_pct"].as_f64(), &t["drift"]["t_rel_pct"], tt);
        close(
            &format!("{what} r_rel"),
            o["r_rel_deg_per_100m"].as_f64(),
            &t["drift"]["r_rel_deg_per_100m"],
            tr,
        );
        compare_bins(&format!("{what} by length"), &o["by_length"], &t["by_length"], bt, br);
        compare_bins(&format!("{what} by speed"), &o["by_speed"], &t["by_speed_mps"], bt, br);
        close(&format!("{what} ATE rmse"), o["ate"]["rmse_m"].as_f64(), &t["ate_rmse_m"], tate);
    }
}

#[test]
fn short_sequence_has_null_drift_in_json_and_a_dash_in_the_table() {
    let ours = ours_json();
    let s02 = &ours["sequences"][2];
    assert_eq!(s02["name"], "02");
    for m in s02["methods"].as_object().expect("methods").values() {
        assert_eq!(m["segments"], 0);
        assert!(m["t_rel_pct"].is_null() && m["r_rel_deg_per_100m"].is_null());
        assert!(m["rpe"]["t_mean_cm"].as_f64().is_some_and(|v| v > 0.0));
    }
    let root = fixtures();
    let (methods, seqs) = load_dataset(&root, &[root.join("results")], &[], &["02".into()]).expect("load");
    let eval = evaluate(methods, seqs).expect("evaluates");
    let table = lodo_eval::format_tables(&eval);
    assert!(!table.contains("NaN") && !table.contains("nan"), "{table}");
    assert!(table.contains("-: no segment of 100 m"), "{table}");
}
