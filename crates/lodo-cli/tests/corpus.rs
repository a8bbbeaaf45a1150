//! `lodo corpus`, `lodo mkp-floor` and the network methods from the outside, at a tiny size: a corpus is
//! deterministic and resumes by skipping finished worlds; the MKP floor reads it; a model trained on it runs as
//! `lodonet` and `lodonet-kabsch`, and the options of the network methods are checked.
#![allow(clippy::unwrap_used)]

use std::path::Path;

mod common;
use common::{lodo, ok};

fn corpus(out: &Path) -> String {
    ok(lodo()
        .args(["corpus", "--worlds", "2", "--val-worlds", "1", "--frames", "5", "--val-frames", "4", "--out"])
        .arg(out)
        .output()
        .unwrap())
}

/// `lodo corpus` of one training and one validation world into `out`, with `extra` flags.
fn one_world_corpus(out: &Path, extra: &[&str]) -> std::process::Output {
    lodo()
        .args(["corpus", "--worlds", "1", "--val-worlds", "1", "--frames", "5", "--val-frames", "4"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn corpus_is_deterministic_resumable_and_trains_the_network_methods() {
    let dir = tempfile::tempdir().unwrap();
    let c = dir.path().join("corpus");
    let first = corpus(&c);
    assert!(first.contains("lodo train --data"), "{first}");
    let names = ["t000", "t001", "v000"];
    let read = |n: &str| lodo_mkp::SequenceDataset::read(&c.join(format!("{n}.safetensors"))).unwrap();
    let before: Vec<lodo_mkp::SequenceDataset> = names.iter().map(|n| read(n)).collect();
    let manifest = std::fs::read_to_string(c.join("corpus.json")).unwrap();
    assert!(manifest.contains("\"t001\"") && manifest.contains("\"v000\""), "{manifest}");
    // A rerun keeps finished worlds; a deleted world is made again with the same content (tensors and metadata;
    // the header's key order follows a hash map, so the bytes may differ).
    std::fs::remove_file(c.join("t001.safetensors")).unwrap();
    let again = corpus(&c);
    assert!(again.contains("2 of 3 worlds already"), "{again}");
    for (n, b) in names.iter().zip(&before) {
        assert!(read(n) == *b, "{n} differs");
    }
    assert!(before[0].mkps != before[1].mkps, "two worlds gave the same MKPs");
    assert!(!c.join("t001.safetensors.tmp").exists());
    // Other settings into the same folder would mix worlds of two front ends: refused, naming the setting.
    let mixed = lodo()
        .args(["corpus", "--worlds", "2", "--val-worlds", "1", "--frames", "5", "--val-frames", "4"])
        .arg("--vertical-slide")
        .arg("--out")
        .arg(&c)
        .output()
        .unwrap();
    assert!(!mixed.status.success());
    let err = String::from_utf8_lossy(&mixed.stderr);
    assert!(err.contains("vertical_slide") && err.contains("corpus.json"), "{err}");

    let floor =
        ok(lodo().args(["mkp-floor", "--sequences", "t000,v000", "--data"]).arg(&c).output().unwrap());
    assert!(floor.contains("| t000 | 4 |") && floor.contains("| v000 | 3 |"), "{floor}");
    let missing = lodo().args(["mkp-floor", "--sequences", "t009", "--data"]).arg(&c).output().unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("t009.safetensors"));

    // A tiny model on the corpus, with the per-network stopping rule.
    let run = dir.path().join("run");
    let trained = ok(lodo()
        .args(["train", "--preset", "tiny", "--train", "t000,t001", "--val", "v000", "--epochs", "3"])
        .args(["--set", "patience=1", "--data"])
        .arg(&c)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap());
    assert!(trained.contains("networks at their best epochs"), "{trained}");
    // The run records the front end its MKPs were made with; a corpus made with the vertical slide gives a model
    // that says so (and lodonet then slides by default).
    let slide_of = |run: &Path| -> bool {
        let config: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap()).unwrap();
        config["config"]["model"]["input"]["vertical_slide"].as_bool().unwrap()
    };
    assert!(!slide_of(&run));
    let slid = dir.path().join("slid");
    ok(one_world_corpus(&slid, &["--vertical-slide"]));
    let slid_run = dir.path().join("slid-run");
    ok(lodo()
        .args(["train", "--preset", "tiny", "--train", "t000", "--val", "v000", "--epochs", "1", "--data"])
        .arg(&slid)
        .arg("--out")
        .arg(&slid_run)
        .output()
        .unwrap());
    assert!(slide_of(&slid_run));
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(slid_run.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["config"]["model"]["input"]["slide_reference"], "ground");
    // The same folder slid against the sensor's plane would mix two front ends: refused.
    let mixed = one_world_corpus(&slid, &["--vertical-slide", "--slide-reference", "sensor"]);
    assert!(!mixed.status.success());
    let err = String::from_utf8_lossy(&mixed.stderr);
    assert!(err.contains("slide_reference") && err.contains("\"ground\""), "{err}");
    // The slide's steepness bound goes from the corpus (its front end's default) into the model, and another bound
    // into the same folder is refused too.
    let default_steepness = f64::from(lodo_mkp::FrontEndConfig::default().slide_steepness);
    let recorded = config["config"]["model"]["input"]["slide_steepness"].as_f64().unwrap();
    assert!((recorded - default_steepness).abs() < 1e-6, "{recorded}");
    let mixed = one_world_corpus(&slid, &["--vertical-slide", "--slide-steepness", "0.15"]);
    assert!(!mixed.status.success());
    let err = String::from_utf8_lossy(&mixed.stderr);
    assert!(err.contains("slide_steepness") && err.contains("0.15"), "{err}");
    // Datasets slid at two bounds do not train one model.
    let steep = dir.path().join("steep");
    ok(one_world_corpus(&steep, &["--vertical-slide", "--slide-steepness", "0.15"]));
    let two_bounds = dir.path().join("two-bounds");
    std::fs::create_dir_all(&two_bounds).unwrap();
    std::fs::copy(slid.join("t000.safetensors"), two_bounds.join("t000.safetensors")).unwrap();
    std::fs::copy(steep.join("v000.safetensors"), two_bounds.join("v000.safetensors")).unwrap();
    let mixed = lodo()
        .args(["train", "--preset", "tiny", "--train", "t000", "--val", "v000", "--epochs", "1", "--data"])
        .arg(&two_bounds)
        .arg("--out")
        .arg(dir.path().join("two-bounds-run"))
        .output()
        .unwrap();
    assert!(!mixed.status.success());
    let err = String::from_utf8_lossy(&mixed.stderr);
    assert!(err.contains("different steepness bounds") && err.contains("v000"), "{err}");

    // Both network methods on a simulated sequence.
    let data = dir.path().join("data");
    ok(lodo()
        .args(["simulate", "--frames", "5", "--style", "urban", "--seed", "3", "--out"])
        .arg(&data)
        .output()
        .unwrap());
    for method in ["lodonet", "lodonet-kabsch"] {
        let out = dir.path().join(format!("{method}.txt"));
        let text = ok(lodo()
            .args(["odometry", "--method", method, "--sequence", "00", "--kitti"])
            .arg(&data)
            .arg("--model")
            .arg(&run)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap());
        assert!(text.contains("frame-to-frame error"), "{method}: {text}");
        assert_eq!(std::fs::read_to_string(&out).unwrap().lines().count(), 5, "{method}");
    }
    for (args, needle) in [
        (vec!["--method", "lodonet", "--irls-kernel-m", "0.2"], "--irls-kernel-m is not used"),
        (vec!["--method", "lodonet-kabsch", "--irls-kernel-m=-1"], "positive"),
        (vec!["--method", "lodonet-kabsch", "--mirror-selection", "true"], "--mirror-selection is not used"),
        (
            vec!["--method", "lodonet", "--mirror-average", "false", "--mirror-selection", "true"],
            "mirror selection needs",
        ),
    ] {
        let run_out = lodo()
            .arg("odometry")
            .args(&args)
            .args(["--sequence", "00", "--kitti"])
            .arg(&data)
            .arg("--model")
            .arg(&run)
            .arg("--out")
            .arg(dir.path().join("x.txt"))
            .output()
            .unwrap();
        assert!(!run_out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&run_out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn corpus_strides_add_the_pairs_of_scans_further_apart_with_their_true_motion() {
    let dir = tempfile::tempdir().unwrap();
    let (one, both) = (dir.path().join("one"), dir.path().join("both"));
    ok(one_world_corpus(&one, &[]));
    let text = ok(one_world_corpus(&both, &["--strides", "2,1"]));
    // 5 scans: 4 consecutive pairs and 3 two scans apart.
    assert!(text.contains("(7 pairs)"), "{text}");
    let read = |c: &Path| lodo_mkp::SequenceDataset::read(&c.join("t000.safetensors")).unwrap();
    let (a, b) = (read(&one), read(&both));
    assert_eq!((a.n_pairs(), b.n_pairs()), (4, 7));
    assert_eq!(b.metadata.get("strides").map(String::as_str), Some("1,2"));
    // Pairs in scan order: (0,1), then (1,2) and (0,2), then (2,3) and (1,3) …; the consecutive ones are those
    // of the stride-1 corpus, and a stride-2 pair's truth is its two consecutive motions composed.
    let (ta, tb) = (a.next_from_prev.unwrap(), b.next_from_prev.unwrap());
    for (k, want) in [(0, ta[0]), (1, ta[1]), (3, ta[2]), (5, ta[3])] {
        assert!((tb[k].to_homogeneous() - want.to_homogeneous()).norm() < 1e-12, "pair {k}");
    }
    for (k, first) in [(2, 0), (4, 1), (6, 2)] {
        let composed = ta[first + 1] * ta[first];
        assert!((tb[k].to_homogeneous() - composed.to_homogeneous()).norm() < 1e-9, "pair {k}");
    }
    let r = 6 * a.rows_per_pair;
    assert!(b.mkps[..r] == a.mkps[..r], "the first consecutive pair's MKPs differ");
    // Strides are whole scans, at least 1 and shorter than a world.
    for bad in ["0", "5", "x"] {
        let out = one_world_corpus(&dir.path().join(format!("bad{bad}")), &["--strides", bad]);
        assert!(!out.status.success(), "--strides {bad}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("--strides"), "--strides {bad}");
    }
}
