//! `cargo xtask pretrain [--out DIR] [--worlds N] [--frames F] [--minutes M] [--strides LIST] [--no-vertical-slide]
//! [--install]`:
//! the shipped model.
//!
//! Two stages, each resumable: `lodo corpus` (simulated worlds → MKP datasets in one streaming pass) and
//! `lodo train` with the per-network stopping rule on validation worlds of their own seed. `--install` copies
//! the run's `config.json`, `best.safetensors`, `best.json` and `losses.csv` into `crates/lodo/models/lodonet-sim/`, the
//! model `lodo odometry --method lodonet` uses when no `--model` is given (the model card there says how it
//! was made and what it measures). The defaults are the shipped model's recipe.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use crate::pipeline::build_lodo;
use crate::setup;
use crate::stages::StageRunner;

/// The shipped model's recipe (docs/model.md, crates/lodo/models/lodonet-sim/MODEL_CARD.md).
struct Recipe {
    worlds: u32,
    val_worlds: u32,
    frames: usize,
    val_frames: usize,
    seed: u64,
    epochs: usize,
    minutes: f64,
    patience: usize,
    /// The corpus's MKPs slide on steep surfaces (`lodo corpus --vertical-slide`, against each scan's ground plane,
    /// the front end's default reference; the model records both and `lodonet` then slides at inference
    /// the same way).
    vertical_slide: bool,
    /// Scan strides of the corpus's pairs (`lodo corpus --strides`).
    strides: String,
}

impl Default for Recipe {
    fn default() -> Self {
        Self {
            worlds: 30,
            val_worlds: 3,
            frames: 601,
            val_frames: 250,
            seed: 2026,
            epochs: 60,
            minutes: 45.0,
            patience: 6,
            vertical_slide: true,
            strides: "1,2".into(),
        }
    }
}

/// The files of a run that make a shipped model.
pub const MODEL_FILES: [&str; 4] = ["config.json", "best.safetensors", "best.json", "losses.csv"];

/// `cargo xtask pretrain`.
pub fn run(args: &[String]) -> Result<()> {
    let mut r = Recipe::default();
    let mut out = None;
    let mut install = false;
    let mut it = args.iter();
    let num = |v: Option<&String>, flag: &str| -> Result<String> {
        v.cloned().with_context(|| format!("{flag} needs a value"))
    };
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = Some(PathBuf::from(num(it.next(), a)?)),
            "--worlds" => r.worlds = num(it.next(), a)?.parse()?,
            "--val-worlds" => r.val_worlds = num(it.next(), a)?.parse()?,
            "--frames" => r.frames = num(it.next(), a)?.parse()?,
            "--val-frames" => r.val_frames = num(it.next(), a)?.parse()?,
            "--seed" => r.seed = num(it.next(), a)?.parse()?,
            "--epochs" => r.epochs = num(it.next(), a)?.parse()?,
            "--minutes" => r.minutes = num(it.next(), a)?.parse()?,
            "--patience" => r.patience = num(it.next(), a)?.parse()?,
            "--no-vertical-slide" => r.vertical_slide = false,
            "--strides" => r.strides = num(it.next(), a)?,
            "--install" => install = true,
            other => bail!(
                "unknown pretrain argument `{other}` (takes: --out DIR, --worlds N, --val-worlds N, --frames F, \
                 --val-frames F, --seed S, --epochs E, --minutes M, --patience P, --strides LIST, --no-vertical-slide, --install)"
            ),
        }
    }
    if r.val_worlds == 0 {
        bail!("--val-worlds must be at least 1: the stopping rule needs validation worlds");
    }
    let out = out.unwrap_or_else(|| crate::workspace_root().join("out").join("pretrain"));
    let out = std::path::absolute(&out).with_context(|| format!("resolving {}", out.display()))?;
    let env = setup::setup()?;
    let lodo = build_lodo(&env)?;
    let corpus = out.join("corpus");
    let run_dir = out.join("run");
    let mut stages = StageRunner::new(&out.join("stages"))?;

    let mut cmd = env.command(&lodo);
    cmd.arg("corpus").arg("--out").arg(&corpus);
    for (flag, v) in [
        ("--worlds", r.worlds.to_string()),
        ("--val-worlds", r.val_worlds.to_string()),
        ("--frames", r.frames.to_string()),
        ("--val-frames", r.val_frames.to_string()),
        ("--seed", r.seed.to_string()),
        ("--strides", r.strides.clone()),
    ] {
        cmd.arg(flag).arg(v);
    }
    if r.vertical_slide {
        cmd.arg("--vertical-slide");
    }
    stages.run("corpus", cmd)?;

    let train: Vec<String> = (0..r.worlds).map(|k| format!("t{k:03}")).collect();
    let val: Vec<String> = (0..r.val_worlds).map(|k| format!("v{k:03}")).collect();
    let mut cmd = env.command(&lodo);
    cmd.arg("train").arg("--data").arg(&corpus);
    cmd.arg("--train").arg(train.join(",")).arg("--val").arg(val.join(","));
    cmd.arg("--out").arg(&run_dir);
    cmd.args(["--epochs", &r.epochs.to_string(), "--minutes", &r.minutes.to_string()]);
    cmd.args(["--set", &format!("patience={}", r.patience)]);
    stages.run("train", cmd)?;

    if install {
        let dest = crate::workspace_root().join("crates/lodo/models/lodonet-sim");
        std::fs::create_dir_all(&dest).with_context(|| format!("creating {}", dest.display()))?;
        for name in MODEL_FILES {
            let (from, to) = (run_dir.join(name), dest.join(name));
            let tmp = dest.join(format!("{name}.tmp"));
            std::fs::copy(&from, &tmp).with_context(|| format!("copying {}", from.display()))?;
            std::fs::rename(&tmp, &to).with_context(|| format!("writing {}", to.display()))?;
        }
        eprintln!(
            "xtask: installed {} into {} (rebuild lodo to embed it; update MODEL_CARD.md's figures)",
            run_dir.display(),
            dest.display()
        );
    }
    eprintln!("xtask: pretrained model in {}", run_dir.display());
    Ok(())
}
