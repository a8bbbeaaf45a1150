//! `lodo preprocess` from the outside on a tiny simulated sequence: a rerun keeps a file made with its own
//! settings, refuses one made with others (naming what differs) or one it cannot read (cut short, or not a
//! dataset), and `--force` remakes it.
#![allow(clippy::unwrap_used)]

mod common;
use common::{lodo, ok};
use std::path::Path;

fn preprocess(data: &Path, cache: &Path, extra: &[&str]) -> std::process::Output {
    lodo()
        .args(["preprocess", "--sequences", "00", "--kitti"])
        .arg(data)
        .arg("--out")
        .arg(cache)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn a_rerun_keeps_only_files_made_with_its_settings() {
    let dir = tempfile::tempdir().unwrap();
    let (data, cache) = (dir.path().join("data"), dir.path().join("cache"));
    ok(lodo()
        .args(["simulate", "--force", "--frames", "4", "--style", "urban", "--seed", "3", "--out"])
        .arg(&data)
        .output()
        .unwrap());
    let file = cache.join("00.safetensors");
    ok(preprocess(&data, &cache, &[]));
    let made = std::fs::read(&file).unwrap();

    // The same settings: kept as it is.
    let again = ok(preprocess(&data, &cache, &[]));
    assert!(again.contains("made with these settings: skipped"), "{again}");
    assert_eq!(std::fs::read(&file).unwrap(), made);

    // Other settings: refused, naming the file and what differs; the file is left alone.
    let slid = preprocess(&data, &cache, &["--vertical-slide"]);
    assert!(!slid.status.success());
    let err = String::from_utf8_lossy(&slid.stderr);
    assert!(
        err.contains("00.safetensors") && err.contains("other settings") && err.contains("config"),
        "{err}"
    );
    assert_eq!(std::fs::read(&file).unwrap(), made);
    let light = preprocess(&data, &cache, &["--preset", "light"]);
    assert!(String::from_utf8_lossy(&light.stderr).contains("preset, config"), "{light:?}");

    // `--force` remakes it with the new settings.
    ok(preprocess(&data, &cache, &["--vertical-slide", "--force"]));
    let remade = lodo_mkp::SequenceDataset::read(&file).unwrap();
    assert!(lodo_mkp::made_with_vertical_slide(&remade.metadata));

    // A file that cannot be read is not taken for a finished one: one cut short (its header intact, so only
    // its length tells), or not a dataset at all.
    let whole = std::fs::read(&file).unwrap();
    for (what, bytes) in
        [("cut short", &whole[..whole.len() - 100]), ("garbage", b"not a dataset".as_slice())]
    {
        std::fs::write(&file, bytes).unwrap();
        let broken = preprocess(&data, &cache, &["--vertical-slide"]);
        assert!(!broken.status.success(), "{what}");
        let err = String::from_utf8_lossy(&broken.stderr);
        assert!(err.contains("cannot be read") && err.contains("--force"), "{what}: {err}");
    }
}
