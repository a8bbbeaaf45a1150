//! `lodo corpus --out DIR --worlds 30 --frames 601 --val-worlds 3`: a training corpus at the paper's scale in one
//! streaming pass — simulate a world, run the MKP front end on each scan as it is rendered, keep only the MKP
//! dataset (`DIR/tNNN.safetensors`, `DIR/vNNN.safetensors`: the `lodo preprocess` layout). No scan touches the
//! disk. Worlds are made side by side (rayon), each finished world is written atomically, and a rerun skips the
//! worlds already written, so a killed run resumes where it stopped; the tensors and metadata depend only on the
//! seeds and settings (the safetensors header's key order does not: it follows a hash map). World recipes (style, relief, speeds, stops, turns, sensor mount, platform): `lodo_sim::corpus`; `--platforms car,fast-road,aggressive,handheld`
//! makes the worlds take turns over the platforms, three worlds (urban, suburban, open road) each; `--strides 1,2`
//! adds the pairs of every second scan (real large motion) to the consecutive ones.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use lodo_mkp::{FrameFeatures, FrameProcessor, FrontEndConfig, Preset, SequenceDataset, match_frames};
use lodo_sim::corpus::WorldRecipe;
use lodo_sim::{
    Platform, RenderBuffers, RenderedScan, SensorModel, SweepOptions, build_world_varied, render_scan,
};
use rayon::prelude::*;

/// Arguments of `lodo corpus`.
#[derive(clap::Args)]
pub struct Args {
    /// Output folder (gets `tNNN.safetensors`, `vNNN.safetensors` and `corpus.json`).
    #[arg(long)]
    out: PathBuf,
    /// Training worlds.
    #[arg(long, default_value_t = 30)]
    worlds: u32,
    /// Validation worlds (their own master seed: no training world shares a world seed with them).
    #[arg(long, default_value_t = 3)]
    val_worlds: u32,
    /// Scans per world (10 Hz).
    #[arg(long, default_value_t = 601)]
    frames: usize,
    /// Scans per validation world.
    #[arg(long, default_value_t = 250)]
    val_frames: usize,
    /// Master seed of the training worlds; the validation worlds use seed + 1 000 003.
    #[arg(long, default_value_t = 2026)]
    seed: u64,
    /// Sensor: a built-in name (hdl64e) or a sensor .json file (its mount is perturbed per world).
    #[arg(long, default_value = "hdl64e")]
    sensor: String,
    /// What carries the sensor, as a comma-separated list the worlds take turns over (three worlds, one of each
    /// style, per platform; 3 × the list's length worlds cover every style with every platform): car (default),
    /// fast-road, aggressive, handheld (see `lodo simulate --help`). Car-only worlds are those of before platforms.
    #[arg(long, alias = "platform", default_value = "car")]
    platforms: String,
    /// Scan strides of the pairs, as a comma-separated list: `1` (default) pairs each scan with the one before;
    /// `1,2` also pairs it with the scan two before, so the networks learn from the MKPs of real large motion
    /// (twice the motion per pair, what a dropped frame or every second scan gives), matched as `lodonet` matches
    /// them at inference (the motion-guided pass included), rather than only from the motion augmentation's
    /// moved copies of small-motion MKPs.
    #[arg(long, default_value = "1")]
    strides: String,
    /// Front-end parameter preset: default or light.
    #[arg(long, default_value = "default")]
    preset: Preset,
    /// Worlds made at the same time (each renders with every core; 2 keeps both cores busy during its serial
    /// front-end stages).
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    #[command(flatten)]
    slide: super::SlideArgs,
}

/// The manifest's `slide_reference` (`config`: this run's front end): the plane's name with the slide, `null`
/// without.
fn slide_reference(config: &FrontEndConfig) -> serde_json::Value {
    slide_value(config.vertical_slide, config.slide_reference)
}

/// The manifest's `slide_steepness` (`config`: this run's front end): the bound with the slide, `null` without.
fn slide_steepness(config: &FrontEndConfig) -> serde_json::Value {
    if config.vertical_slide { steepness_value(config.slide_steepness) } else { serde_json::Value::Null }
}

/// An `f32` as the JSON number it reads as (`0.15`, not the `f64` `0.15000000596046448` it widens to).
fn steepness_value(v: f32) -> serde_json::Value {
    v.to_string().parse::<f64>().map_or(serde_json::Value::Null, serde_json::Value::from)
}

fn slide_value(slide: bool, reference: lodo_mkp::SlideReference) -> serde_json::Value {
    if slide { serde_json::Value::String(reference.to_string()) } else { serde_json::Value::Null }
}

/// `--strides`: the scan strides of the pairs, ascending, each once, each at least 1 and below `frames`.
fn parse_strides(text: &str, frames: usize) -> Result<Vec<usize>> {
    let mut strides = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let s: usize =
            part.parse().with_context(|| format!("--strides: {part:?} is not a whole number of scans"))?;
        if s == 0 || s >= frames {
            bail!("--strides: {s} must be at least 1 and below the {frames} scans of a world");
        }
        strides.push(s);
    }
    strides.sort_unstable();
    strides.dedup();
    if strides.is_empty() {
        bail!("--strides: give at least one stride (1: consecutive scans)");
    }
    Ok(strides)
}

/// The validation worlds' master seed for a training seed.
pub fn val_seed(seed: u64) -> u64 {
    seed.wrapping_add(1_000_003)
}

/// One world to make.
struct Job {
    name: String,
    recipe: WorldRecipe,
    frames: usize,
}

/// Pairs a world of `frames` scans gives with these strides.
fn pairs_of(frames: usize, strides: &[usize]) -> usize {
    strides.iter().map(|&s| frames.saturating_sub(s)).sum()
}

/// What one finished world holds.
struct Done {
    name: String,
    pairs: usize,
    mean_mkps: f64,
    good_share: f64,
    distance_m: f64,
    secs: f64,
}

fn make_world(
    job: &Job,
    strides: &[usize],
    config: &FrontEndConfig,
    preset: Preset,
    path: &Path,
    bar: &ProgressBar,
) -> Result<Done> {
    let start = Instant::now();
    let r = &job.recipe;
    let period_s = 0.1;
    let world = build_world_varied(r.style, r.world_seed, job.frames, period_s, &r.sensor, &r.variation)
        .with_context(|| format!("world {} ({})", job.name, r.describe()))?;
    let (times, poses) = lodo_sim::sequence_poses(&world, job.frames, period_s);
    let mut dataset = SequenceDataset::new(config.rows_per_pair, true);
    dataset.metadata.insert("sequence".into(), job.name.clone());
    dataset.metadata.insert("preset".into(), preset.to_string());
    dataset.metadata.insert("config".into(), format!("{config:?}"));
    dataset.metadata.insert("world".into(), r.describe());
    dataset.metadata.insert("world_seed".into(), r.world_seed.to_string());
    dataset.metadata.insert("strides".into(), stride_list(strides));
    let mut processor = FrameProcessor::new(*config)?;
    let (mut buffers, mut scan) = (RenderBuffers::default(), RenderedScan::default());
    // The last scans' features, newest last, as many as the longest stride reaches back.
    let keep = strides.last().copied().unwrap_or(1);
    let mut history: std::collections::VecDeque<FrameFeatures> =
        std::collections::VecDeque::with_capacity(keep);
    let (mut real, mut good, mut with_mkps) = (0usize, 0usize, 0usize);
    for (frame, &t) in times.iter().enumerate() {
        let opts =
            SweepOptions { t_ref_s: t, motion_skew: false, noise_seed: r.noise_seed, frame: frame as u64 };
        render_scan(&world, &r.sensor, &opts, &mut buffers, &mut scan);
        let next = processor.process(&scan.points).with_context(|| format!("{} frame {frame}", job.name))?;
        for &stride in strides {
            let Some(p) = history.len().checked_sub(stride).and_then(|i| history.get(i)) else { continue };
            let pair = match_frames(p, &next, config)?;
            let truth = poses[frame].inverse() * poses[frame - stride];
            dataset.push(&pair, Some(&truth))?;
            if let Some(m) = pair.mkps() {
                with_mkps += 1;
                let rows = &m.rows[..m.rows.len().min(config.rows_per_pair)];
                real += rows.len();
                good += rows
                    .iter()
                    .filter(|row| {
                        f64::from(lodo_mkp::residual_m(row, &truth)) < lodo_mkp::DEFAULT_RESIDUAL_THRESHOLD_M
                    })
                    .count();
            }
        }
        if history.len() == keep {
            history.pop_front();
        }
        history.push_back(next);
        bar.inc(1);
    }
    dataset.write(path)?;
    Ok(Done {
        name: job.name.clone(),
        pairs: dataset.n_pairs(),
        mean_mkps: real as f64 / with_mkps.max(1) as f64,
        good_share: good as f64 / real.max(1) as f64,
        distance_m: world.ego_distance_m(times.last().copied().unwrap_or(0.0)),
        secs: start.elapsed().as_secs_f64(),
    })
}

/// The manifest's and the datasets' record of the strides: `1,2`.
fn stride_list(strides: &[usize]) -> String {
    strides.iter().map(usize::to_string).collect::<Vec<_>>().join(",")
}

/// Run `lodo corpus`.
pub fn run(args: Args) -> Result<()> {
    if args.worlds == 0 || args.frames < 2 || (args.val_worlds > 0 && args.val_frames < 2) {
        bail!("--worlds must be at least 1 and --frames / --val-frames at least 2");
    }
    if args.worlds > 999 || args.val_worlds > 999 {
        bail!("at most 999 training and 999 validation worlds (three-digit names)");
    }
    let shortest = if args.val_worlds > 0 { args.frames.min(args.val_frames) } else { args.frames };
    let strides = parse_strides(&args.strides, shortest)?;
    let preset = args.preset;
    let base = SensorModel::load(&args.sensor)?;
    // The front end's range image is the sensor's own (rows, field of view, range limits), as in `lodo preprocess`.
    let range_sensor = lodo_mkp::Sensor::by_name(&base.name).with_context(|| {
        format!(
            "{}: the front end has no range image for a sensor named {:?} (a sensor file must be named after a \
             built-in sensor: {})",
            args.sensor,
            base.name,
            SensorModel::BUILT_IN.join(", ")
        )
    })?;
    let config = args.slide.apply(FrontEndConfig::preset(preset).with_sensor(&range_sensor));
    let platforms = Platform::parse_list(&args.platforms)?;
    let platform_names: Vec<&str> = platforms.iter().map(|p| p.name()).collect();
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    lodo_mkp::opencv_single_threaded();
    let mut jobs = Vec::new();
    for k in 0..args.worlds {
        jobs.push(Job {
            name: format!("t{k:03}"),
            recipe: WorldRecipe::with_platforms(args.seed, k, &base, &platforms),
            frames: args.frames,
        });
    }
    for k in 0..args.val_worlds {
        let recipe = WorldRecipe::with_platforms(val_seed(args.seed), k, &base, &platforms);
        jobs.push(Job { name: format!("v{k:03}"), recipe, frames: args.val_frames });
    }
    check_existing_manifest(&args, &strides, &config, preset, &base.name, &platform_names)?;
    let path_of = |name: &str| args.out.join(format!("{name}.safetensors"));
    let (done, todo): (Vec<&Job>, Vec<&Job>) = jobs.iter().partition(|j| path_of(&j.name).is_file());
    if !done.is_empty() {
        println!(
            "{} of {} worlds already in {} (kept; delete a file to remake it)",
            done.len(),
            jobs.len(),
            args.out.display()
        );
    }
    let total: u64 = todo.iter().map(|j| j.frames as u64).sum();
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("corpus [{bar:40}] {pos}/{len} scans {per_sec} eta {eta} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let start = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs.max(1))
        .build()
        .context("starting the world threads")?;
    let results: Vec<Result<Done>> = pool.install(|| {
        todo.par_iter()
            .map(|job| {
                let d = make_world(job, &strides, &config, preset, &path_of(&job.name), &bar)?;
                let line = format!(
                    "{}: {} ({}), {} pairs, {:.0} m, {:.0} MKPs/pair, {:.0} % good, {:.0} s",
                    d.name,
                    job.recipe.describe(),
                    job.recipe.world_seed,
                    d.pairs,
                    d.distance_m,
                    d.mean_mkps,
                    100.0 * d.good_share,
                    d.secs
                );
                // A hidden bar (no terminal: logs, CI) drops println: print the line plainly then.
                if bar.is_hidden() {
                    println!("{line}");
                } else {
                    bar.println(line);
                }
                Ok(d)
            })
            .collect()
    });
    bar.finish_and_clear();
    let made: Vec<Done> = results.into_iter().collect::<Result<_>>()?;
    let secs = start.elapsed().as_secs_f64();
    let frames_made: usize = todo.iter().map(|j| j.frames).sum();
    if !made.is_empty() {
        println!(
            "made {} worlds, {frames_made} scans in {:.1} min = {:.1} scans/s (simulation and front end)",
            made.len(),
            secs / 60.0,
            frames_made as f64 / secs
        );
    }
    let train: Vec<String> =
        jobs.iter().filter(|j| j.name.starts_with('t')).map(|j| j.name.clone()).collect();
    let val: Vec<String> = jobs.iter().filter(|j| j.name.starts_with('v')).map(|j| j.name.clone()).collect();
    let manifest = serde_json::json!({
        "format": "lodo-corpus/1",
        "seed": args.seed,
        "val_seed": val_seed(args.seed),
        "frames": args.frames,
        "val_frames": args.val_frames,
        "sensor": base.name,
        "platforms": platform_names,
        "strides": strides,
        "preset": preset.to_string(),
        "vertical_slide": config.vertical_slide,
        "slide_reference": slide_reference(&config),
        "slide_steepness": slide_steepness(&config),
        "train": train,
        "val": val,
        "worlds": jobs.iter().map(|j| serde_json::json!({
            "name": j.name,
            "world_seed": j.recipe.world_seed,
            "recipe": j.recipe.describe(),
            "frames": j.frames,
        })).collect::<Vec<_>>(),
    });
    let manifest_path = args.out.join("corpus.json");
    lodo_kitti::write_atomic(&manifest_path, serde_json::to_string_pretty(&manifest)?.as_bytes())?;
    println!(
        "corpus: {} training worlds ({} pairs), {} validation worlds -> {}\ntrain with: lodo train --data {} --train {} --val {} --out RUN_DIR",
        train.len(),
        train.len() * pairs_of(args.frames, &strides),
        val.len(),
        manifest_path.display(),
        args.out.display(),
        train.join(","),
        val.join(",")
    );
    Ok(())
}

/// A rerun into a folder keeps its finished worlds, so they must have been made with the same settings: compare
/// the folder's `corpus.json` (if any) with this run's.
fn check_existing_manifest(
    args: &Args,
    strides: &[usize],
    config: &FrontEndConfig,
    preset: Preset,
    sensor: &str,
    platforms: &[&str],
) -> Result<()> {
    let path = args.out.join("corpus.json");
    let Ok(text) = std::fs::read_to_string(&path) else { return Ok(()) };
    let old: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not a corpus manifest", path.display()))?;
    // In this order, so that a corpus made without the slide is reported as such, not by its plane.
    let now = [
        ("seed", serde_json::json!(args.seed)),
        ("frames", serde_json::json!(args.frames)),
        ("val_frames", serde_json::json!(args.val_frames)),
        ("sensor", serde_json::json!(sensor)),
        ("platforms", serde_json::json!(platforms)),
        ("strides", serde_json::json!(strides)),
        ("preset", serde_json::json!(preset.to_string())),
        ("vertical_slide", serde_json::json!(config.vertical_slide)),
        ("slide_reference", slide_reference(config)),
        ("slide_steepness", slide_steepness(config)),
    ];
    let old_slide = old.get("vertical_slide").and_then(serde_json::Value::as_bool).unwrap_or(false);
    for (key, want) in &now {
        // Manifests written before `vertical_slide` existed were made without it, those before `slide_reference`
        // existed (3b9861e) slid against the sensor's plane, those before `slide_steepness` (d5fc2c1) at the
        // bound then built in.
        let have = old.get(*key).cloned().unwrap_or_else(|| match *key {
            "slide_reference" => slide_value(old_slide, lodo_mkp::SlideReference::Sensor),
            "slide_steepness" if old_slide => steepness_value(lodo_mkp::LEGACY_SLIDE_STEEPNESS),
            "slide_steepness" => serde_json::Value::Null,
            // Manifests written before platforms existed (2026-12-23) were made with the car.
            "platforms" => serde_json::json!(["car"]),
            // … and those before strides (2026-12-24) with consecutive scans only.
            "strides" => serde_json::json!([1]),
            _ => serde_json::Value::Bool(false),
        });
        if &have != want {
            bail!(
                "{}: the corpus there was made with {key} = {have}, this run asks for {want}; its finished worlds \
                 would be mixed in (use another --out, or the same settings)",
                path.display()
            );
        }
    }
    Ok(())
}
