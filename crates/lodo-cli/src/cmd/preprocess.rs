//! `lodo preprocess --kitti DIR --sequences 00,04 --out CACHE_DIR [--preset default|light] [--sensor NAME|auto]
//! [--force]`: run the front end over whole sequences (rayon across frames) and write one MKP dataset file per
//! sequence (`CACHE_DIR/XX.safetensors`, see `lodo_mkp::dataset`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use lodo_kitti::next_from_prev;
use lodo_mkp::{
    DEFAULT_RESIDUAL_THRESHOLD_M, FrameFeatures, FrameProcessor, FrontEndConfig, PairResult, Preset,
    SequenceDataset, match_frames,
};
use rayon::prelude::*;

/// Arguments of `lodo preprocess`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    data: super::DatasetArgs,
    /// Output folder for `XX.safetensors`.
    #[arg(long)]
    out: PathBuf,
    /// Front-end parameter preset: default or light.
    #[arg(long, default_value = "default")]
    preset: Preset,
    /// The LiDAR that recorded the scans, for the range image (rows, field of view; `lodo_range::Sensor`):
    /// hdl64e, vlp16, vlp32c, hdl32e, os1-64 or os1-128, or `auto`: a model fitted to each sequence's first
    /// scans (its rings, or uniform rows over its field of view; printed; docs/sensors.md).
    #[arg(long, default_value = "hdl64e")]
    sensor: String,
    /// Recompute sequences whose file already exists. Without it such a file is kept when it was made with this
    /// run's settings (preset, sensor, front-end config, vertical correction) and is an error when it was not.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    slide: super::SlideArgs,
}

/// Frames processed together (bounded memory: features of one chunk are held at once).
const CHUNK: usize = 64;

/// Run `lodo preprocess`.
pub fn run(args: Args) -> Result<()> {
    let preset = args.preset;
    let auto = args.sensor.eq_ignore_ascii_case(super::sensor::AUTO);
    let named =
        (!auto).then(|| super::sensor::choose(&args.sensor, 0, |_| Ok(Vec::new()), "")).transpose()?;
    let ids = args.data.ids()?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    lodo_mkp::opencv_single_threaded();
    for id in ids {
        let path = args.out.join(format!("{id}.safetensors"));
        // The range image: the named sensor's, or fitted to this sequence's first scans.
        let sensor = match named {
            Some(s) => s,
            None => {
                let seq = args.data.open(&id)?;
                super::sensor::choose(
                    &args.sensor,
                    seq.len(),
                    |i| Ok(seq.scan(i)?.points),
                    &format!("sequence {id}"),
                )?
            }
        };
        let config = args.slide.apply(FrontEndConfig::preset(preset).with_sensor(&sensor));
        // What this run records in the file: an existing file is kept only if it says the same.
        let made_with: Vec<(&str, String)> = vec![
            ("sequence", id.clone()),
            ("preset", preset.to_string()),
            ("sensor", sensor.name.to_string()),
            ("config", format!("{config:?}")),
            ("kitti_vertical_correction_deg", args.data.correction.kitti_vertical_correction_deg.to_string()),
        ];
        if path.exists() && !args.force {
            let have = SequenceDataset::read_metadata(&path).with_context(|| {
                format!("{} exists but cannot be read: pass --force to remake it", path.display())
            })?;
            let differ: Vec<&str> =
                made_with.iter().filter(|(k, v)| have.get(*k) != Some(v)).map(|(k, _)| *k).collect();
            if !differ.is_empty() {
                anyhow::bail!(
                    "{} was made with other settings than this run ({} differ): pass --force to remake it, or \
                     choose another --out",
                    path.display(),
                    differ.join(", ")
                );
            }
            println!(
                "{id}: {} exists, made with these settings: skipped (--force recomputes)",
                path.display()
            );
            continue;
        }
        let seq = args.data.open(&id)?;
        let gt = seq.lidar_poses().map(|p| next_from_prev(&p));
        let n = seq.len();
        let bar = ProgressBar::new(n as u64);
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} frames {per_sec} eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_prefix(format!("seq {id}"));
        let start = Instant::now();
        let mut dataset = SequenceDataset::new(config.rows_per_pair, gt.is_some());
        dataset.metadata.extend(made_with.into_iter().map(|(k, v)| (k.to_string(), v)));
        let mut prev: Option<FrameFeatures> = None;
        let (mut real, mut good, mut with_mkps) = (0usize, 0usize, 0usize);
        for chunk_start in (0..n).step_by(CHUNK) {
            let chunk_end = (chunk_start + CHUNK).min(n);
            let frames: Vec<FrameFeatures> = (chunk_start..chunk_end)
                .into_par_iter()
                .map_init(
                    || FrameProcessor::new(config),
                    |proc, i| -> Result<FrameFeatures> {
                        let proc = proc.as_mut().map_err(|e| anyhow::anyhow!("{e}"))?;
                        let scan = seq.scan(i)?;
                        let f = proc.process(&scan.points).with_context(|| format!("seq {id} frame {i}"))?;
                        bar.inc(1);
                        Ok(f)
                    },
                )
                .collect::<Result<_>>()?;
            let mut all: Vec<&FrameFeatures> = Vec::with_capacity(frames.len() + 1);
            all.extend(prev.as_ref());
            all.extend(frames.iter());
            let pairs: Vec<PairResult> = all
                .par_windows(2)
                .map(|w| match_frames(w[0], w[1], &config))
                .collect::<lodo_mkp::Result<_>>()?;
            let first_pair = if prev.is_some() { chunk_start - 1 } else { chunk_start };
            for (k, pair) in pairs.iter().enumerate() {
                let t = gt.as_ref().map(|g| g[first_pair + k]);
                dataset.push(pair, t.as_ref())?;
                if let Some(m) = pair.mkps() {
                    with_mkps += 1;
                    real += m.len().min(config.rows_per_pair);
                    if let Some(t) = &t {
                        good += m
                            .rows
                            .iter()
                            .take(config.rows_per_pair)
                            .filter(|r| f64::from(lodo_mkp::residual_m(r, t)) < DEFAULT_RESIDUAL_THRESHOLD_M)
                            .count();
                    }
                }
            }
            prev = frames.into_iter().last();
        }
        dataset.write(&path)?;
        bar.finish_and_clear();
        let secs = start.elapsed().as_secs_f64();
        let n_pairs = dataset.n_pairs();
        print!(
            "{id}: {n} frames in {secs:.1} s = {:.1} frames/s; {n_pairs} pairs, {with_mkps} with MKPs, mean {:.0} real MKPs/pair",
            n as f64 / secs,
            real as f64 / with_mkps.max(1) as f64
        );
        if gt.is_some() {
            print!(
                ", mean {:.0} good (< {DEFAULT_RESIDUAL_THRESHOLD_M} m) = {:.0}%",
                good as f64 / with_mkps.max(1) as f64,
                100.0 * good as f64 / real.max(1) as f64
            );
        } else {
            print!(" (no poses: no residuals)");
        }
        println!(" -> {}", path.display());
    }
    Ok(())
}
