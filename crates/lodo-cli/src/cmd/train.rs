//! `lodo train --data CACHE_DIR --train 00,01 --val 02 --out RUN_DIR`: train LodoNet's three networks.
//!
//! Restarted with the same `--out`, it resumes after the last finished epoch (same config required; `--epochs`
//! and `--minutes` may change). Ablations are one `--set` away, e.g. `--set rotation.aug_ratio=0.04`,
//! `--set rotation.aug_ratio=null` (no augmentation), `--set selection.top_k=50`. See docs/model.md.

use std::path::PathBuf;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use lodo_model::LodoConfig;
use lodo_model::data::load_sequences;
use lodo_model::train::{EpochRecord, TrainData, TrainObserver, train};

/// Arguments of `lodo train`.
#[derive(clap::Args)]
pub struct Args {
    /// Folder of MKP datasets (`lodo preprocess` output: one `SEQ.safetensors` per sequence).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Training sequences, comma separated.
    #[arg(long, value_delimiter = ',')]
    train: Vec<String>,
    /// Validation sequences, comma separated (the best checkpoint is chosen on them).
    #[arg(long, value_delimiter = ',')]
    val: Vec<String>,
    /// Run folder: config.json, best.safetensors, losses.csv, resume state.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Maximum epochs (overrides the config).
    #[arg(long)]
    epochs: Option<usize>,
    /// Wall-clock budget in minutes (overrides the config); `0` = no limit.
    #[arg(long)]
    minutes: Option<f64>,
    /// Start from a JSON config file (see --print-config) instead of a preset.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Preset when no --config: `fast` (default: minutes on 2 cores; the regressors correct a geometric solve,
    /// docs/model.md) or `paper` (the paper's widths, batch 128, lr 1e-4, all 1000 rows, its regressors).
    #[arg(long, default_value = "fast")]
    preset: String,
    /// Override one config field, e.g. `rotation.aug_ratio=0.04`, `selection.top_k=50`, `seed=3` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Print the resulting config as JSON and exit.
    #[arg(long)]
    print_config: bool,
}

struct Bar {
    bar: Option<ProgressBar>,
}

impl TrainObserver for Bar {
    fn epoch_start(&mut self, epoch: usize, epochs: usize, steps: usize) {
        let bar = ProgressBar::new(steps as u64);
        if let Ok(style) =
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} steps {msg} ({elapsed})")
        {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_prefix(format!("epoch {epoch}/{epochs}"));
        self.bar = Some(bar);
    }
    fn step(&mut self, step: usize, selection: f64, rotation: f64, translation: f64) {
        if let Some(b) = &self.bar {
            b.set_position(step as u64);
            b.set_message(format!("sel {selection:.4} rot {rotation:.4} trans {translation:.4}"));
        }
    }
    fn epoch_end(&mut self, r: &EpochRecord, is_best: bool) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
        println!(
            "epoch {:3}: train sel {:.4} rot {:.4} trans {:.4} | val sel {:.4} rot {:.4} trans {:.4} | val t_err {:.1} cm \
             r_err {:.3}° top-k inliers {:.0}% | {:.0} pairs/s, {:.0} s{}",
            r.epoch,
            r.train_selection,
            r.train_rotation,
            r.train_translation,
            r.val_selection,
            r.val_rotation,
            r.val_translation,
            r.val_t_err_m * 100.0,
            r.val_r_err_deg,
            r.val_topk_inlier * 100.0,
            r.pairs_per_s,
            r.epoch_s,
            if is_best { "  (best)" } else { "" }
        );
    }
    fn message(&mut self, text: &str) {
        println!("{text}");
    }
}

/// Run `lodo train`.
pub fn run(args: Args) -> Result<()> {
    let mut config = match &args.config {
        Some(path) => LodoConfig::from_file(path)?,
        None => LodoConfig::preset(&args.preset)?,
    };
    for s in &args.sets {
        config.set(s)?;
    }
    if let Some(e) = args.epochs {
        config.train.epochs = e;
    }
    if let Some(m) = args.minutes {
        config.train.max_minutes = (m > 0.0).then_some(m);
    }
    config.validate()?;
    if args.print_config {
        println!("{}", config.to_json());
        return Ok(());
    }
    let data_dir = args.data.context("--data CACHE_DIR is required")?;
    let out = args.out.context("--out RUN_DIR is required")?;
    anyhow::ensure!(
        !args.train.is_empty() && !args.val.is_empty(),
        "--train and --val need at least one sequence"
    );
    let train_seqs = load_sequences(&data_dir, &args.train)?;
    let val_seqs = load_sequences(&data_dir, &args.val)?;
    let thr = config.model.selection.label_threshold_m;
    for s in train_seqs.iter().chain(&val_seqs) {
        println!(
            "sequence {}: {} pairs, {:.0} real MKPs per pair, {:.1}% inliers (residual < {thr} m)",
            s.name,
            s.len(),
            s.mean_real_rows(),
            s.inlier_fraction(thr) * 100.0
        );
    }
    // The front end the MKPs were made with goes into the model's config, so inference can use the same.
    let slid: Vec<&str> =
        train_seqs.iter().chain(&val_seqs).filter(|s| s.vertical_slide).map(|s| s.name.as_str()).collect();
    let all = train_seqs.len() + val_seqs.len();
    anyhow::ensure!(
        slid.is_empty() || slid.len() == all,
        "the sequences of {} were made with the front end's vertical slide ({}) and the others without it: make \
         them all with the same front end",
        data_dir.display(),
        slid.join(", ")
    );
    anyhow::ensure!(
        !slid.is_empty() || !config.model.input.vertical_slide,
        "input.vertical_slide is set, but the sequences of {} were made without the vertical slide",
        data_dir.display()
    );
    config.model.input.vertical_slide = !slid.is_empty();
    if let Some(first) = train_seqs.iter().chain(&val_seqs).find(|s| s.vertical_slide) {
        // The sequences whose slide differs from the first one's in `differs`.
        let other = |differs: &dyn Fn(&lodo_model::data::MkpSequence) -> bool| -> String {
            let names: Vec<&str> =
                train_seqs.iter().chain(&val_seqs).filter(|s| differs(s)).map(|s| s.name.as_str()).collect();
            names.join(", ")
        };
        let planes = other(&|s| s.slide_reference != first.slide_reference);
        anyhow::ensure!(
            planes.is_empty(),
            "the sequences of {} were slid against different planes ({} against the {}'s, {planes} not): make them \
             all with the same front end",
            data_dir.display(),
            first.name,
            first.slide_reference,
        );
        let bounds = other(&|s| s.slide_steepness != first.slide_steepness);
        anyhow::ensure!(
            bounds.is_empty(),
            "the sequences of {} were slid with different steepness bounds ({} at {}, {bounds} not): make them all \
             with the same front end",
            data_dir.display(),
            first.name,
            first.slide_steepness,
        );
        config.model.input.slide_reference = first.slide_reference;
        config.model.input.slide_steepness = first.slide_steepness;
    }
    let data = TrainData { train: &train_seqs, val: &val_seqs };
    let summary = train(&out, &data, &config, &mut Bar { bar: None })?;
    let run_pairs: f64 =
        summary.history.iter().skip(summary.resumed_from).map(|r| r.pairs_per_s).sum::<f64>();
    let mean_pps = run_pairs / summary.epochs_run.max(1) as f64;
    println!(
        "stopped: {} ({} epochs this run, {} in total); mean training throughput {:.0} pairs/s",
        summary.stop_reason,
        summary.epochs_run,
        summary.history.len(),
        mean_pps
    );
    if let Some(best) = &summary.best {
        let which = if config.train.patience.is_some() {
            let [s, r, t] = summary.module_best.map(|e| e.map_or("–".to_string(), |e| e.to_string()));
            format!("networks at their best epochs (selection {s}, rotation {r}, translation {t})")
        } else {
            format!("best epoch {}", best.epoch)
        };
        println!(
            "{which}: val t_err {:.1} cm, r_err {:.3}°, top-k inliers {:.0}% -> {}",
            best.val_t_err_m * 100.0,
            best.val_r_err_deg,
            best.val_topk_inlier * 100.0,
            out.join("best.safetensors").display()
        );
    }
    Ok(())
}
