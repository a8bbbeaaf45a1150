//! `lodo simulate --out DIR [--sequences N] [--frames F] [--seed S] [--sensor hdl64e] [--style ...] [--route ...]
//! [--platform ...] [--scan-rate-hz HZ] [--drop-rate P] [--drop-bursts P:LEN]`: write simulated KITTI-layout
//! sequences with labels (see `lodo-sim` and docs/simulation.md).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use lodo_sim::{FrameDrops, Platform, SensorModel, SimConfig, StyleChoice, sequence_id, simulate_sequence};

/// Arguments of `lodo simulate`.
#[derive(clap::Args)]
pub struct Args {
    /// Output dataset root (gets `sequences/XX/...` and `poses/XX.txt`).
    #[arg(long)]
    out: PathBuf,
    /// Number of sequences.
    #[arg(long, default_value_t = 1)]
    sequences: u32,
    /// Scans written per sequence (with drops, the sequence lasts longer: dropped scans are not counted).
    #[arg(long, default_value_t = 200)]
    frames: usize,
    /// Master seed: same seed and arguments give byte-identical files.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sensor: a built-in name (hdl64e, vlp16, vlp32c, hdl32e, os1-64, os1-128; geometry from lodo-range's
    /// data-sheet tables) or a sensor .json file.
    #[arg(long, default_value = "hdl64e")]
    sensor: String,
    /// World style: urban, suburban, highway, or mixed (sequence k gets urban/suburban/highway for k mod 3).
    #[arg(long, default_value = "mixed")]
    style: String,
    /// Route of the ego in city styles: random-walk (default) or kitti-like (starts from rest, many turns, at
    /// least one stop, loops back past its start, at most 1.4 m per scan; urban or suburban only).
    #[arg(long, default_value = "random-walk")]
    route: String,
    /// What carries the sensor: car (default; ≤ 1.6 m per scan at 10 Hz), fast-road (25–49 m/s, up to 4.9 m
    /// per scan at 10 Hz), aggressive (sharp corners up to 60°/s, slaloms, hard braking), handheld (a walker at
    /// 1–1.9 m/s, sensor at 1.4–1.6 m, look-around yaw up to 88°/s, pitch and roll of several degrees, shake).
    #[arg(long, default_value = "car")]
    platform: String,
    /// Scans per second, 5–20 (the sensor spins at this rate; times.txt and the poses follow).
    #[arg(long, default_value_t = 10.0)]
    scan_rate_hz: f64,
    /// Probability that a scan is dropped (not written), independently, in [0, 1). Kept scans are numbered
    /// contiguously but keep their true times (times.txt) and poses, so the gaps are whole frame periods.
    #[arg(long, default_value_t = 0.0)]
    drop_rate: f64,
    /// Bursts of dropped scans: P:LEN or P:MIN-MAX, a burst starting at a scan with probability P and dropping
    /// LEN scans (or MIN..=MAX, uniform), e.g. 0.02:5. Deterministic from the seed, like --drop-rate.
    #[arg(long)]
    drop_bursts: Option<String>,
    /// Number of the first sequence ("00" by default).
    #[arg(long, default_value_t = 0)]
    first_sequence_id: u32,
    /// Raw rolling-sweep scans (each column fired from its own pose, as a spinning LiDAR records them) instead of
    /// motion-compensated ones (the default, as in KITTI's odometry benchmark).
    #[arg(long)]
    motion_skew: bool,
    /// Also write each scan as `sequences/XX/pcd/NNNNNN.pcd` with a per-point `time` field (float32 seconds from
    /// the scan's reference time; with --motion-skew each point's firing time): `lodo odometry --scans
    /// .../pcd` deskews with it.
    #[arg(long)]
    point_time_pcd: bool,
    /// Do not write SemanticKITTI labels.
    #[arg(long)]
    no_labels: bool,
    /// Write into a non-empty output folder (replacing the sequences generated).
    #[arg(long)]
    force: bool,
}

/// Run `lodo simulate`.
pub fn run(args: Args) -> Result<()> {
    if args.sequences == 0 {
        bail!("--sequences must be at least 1");
    }
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    let last = args.first_sequence_id.saturating_add(args.sequences - 1);
    if last > 99 {
        bail!("sequence ids {}..={last} do not fit two digits (at most 99)", args.first_sequence_id);
    }
    // Settings are checked before the output folder is touched.
    let mut config = SimConfig::new(args.frames, args.seed);
    config.style = StyleChoice::parse(&args.style)?;
    config.route = lodo_sim::Route::parse(&args.route)?;
    config.platform = Platform::parse(&args.platform)?;
    config.set_scan_rate_hz(args.scan_rate_hz)?;
    config.drops = FrameDrops { rate: args.drop_rate, ..FrameDrops::default() };
    if let Some(bursts) = &args.drop_bursts {
        config.drops.parse_bursts(bursts)?;
    }
    config.sensor = SensorModel::load(&args.sensor)?;
    config.motion_skew = args.motion_skew;
    config.point_time_pcd = args.point_time_pcd;
    config.write_labels = !args.no_labels;
    config.overwrite = args.force;
    config.validate()?;
    if args.out.exists() {
        if !args.out.is_dir() {
            bail!("{}: exists and is not a folder", args.out.display());
        }
        let non_empty = std::fs::read_dir(&args.out)
            .with_context(|| format!("reading {}", args.out.display()))?
            .next()
            .is_some();
        if non_empty && !args.force {
            bail!("{}: exists and is not empty (use --force to write into it)", args.out.display());
        }
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let total = args.frames as u64 * u64::from(args.sequences);
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} scans ({per_sec}, eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let t0 = Instant::now();
    let mut summaries = Vec::new();
    for seq in args.first_sequence_id..=last {
        bar.set_prefix(format!("seq {}", sequence_id(seq)?));
        let summary = simulate_sequence(&config, &args.out, seq, &mut |_, _| bar.inc(1))
            .with_context(|| format!("simulating sequence {seq:02} into {}", args.out.display()))?;
        summaries.push(summary);
    }
    bar.finish_and_clear();
    println!(
        "{:<5} {:<9} {:>7} {:>8} {:>10} {:>11} {:>9} {:>7} {:>13} {:>11}",
        "seq",
        "style",
        "scans",
        "dropped",
        "pts/scan",
        "path [m]",
        "prims",
        "agents",
        "cast scans/s",
        "all scans/s"
    );
    for s in &summaries {
        println!(
            "{:<5} {:<9} {:>7} {:>8} {:>10.0} {:>11.1} {:>9} {:>7} {:>13.1} {:>11.1}",
            s.id,
            s.style.name(),
            s.frames,
            s.dropped,
            s.mean_points,
            s.distance_m,
            s.static_primitives,
            s.agents,
            s.render_scans_per_s(),
            s.scans_per_s()
        );
    }
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "wrote {total} scans to {} in {secs:.1} s: {:.1} scans/s on {} threads (sensor {}, platform {}, {} Hz, \
         seed {})",
        args.out.display(),
        total as f64 / secs.max(1e-9),
        rayon_threads(),
        config.sensor.name,
        config.platform.name(),
        config.scan_rate_hz(),
        args.seed
    );
    Ok(())
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
