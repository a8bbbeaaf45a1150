//! A fixed workload for profilers (`valgrind --tool=callgrind`, `perf stat/record`) and quick per-stage timing:
//! kitti-mini 00 frames 0–1. `target/release/examples/profile [preset] [reps] [stage]`, stage one of
//! `all` (default: process both frames and match them, `reps` times), `project`, `ground`, `complete`,
//! `equalize`, `match`, `pair` (one stage only, `reps` times, wall time per call printed); an optional fourth
//! argument overrides the preset's SIFT column tiles (`SiftConfig::tiles`). CPU time is this thread's only: with
//! tiles > 1 read the wall time.
use std::time::Instant;

use lodo_depth::{Completed, DepthCompleter, Equalizer};
use lodo_keypoints::match_features;
use lodo_mkp::{FrameProcessor, FrontEndConfig, Preset, match_frames};
use lodo_range::{RangeImage, segment_ground};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let preset: Preset = args.next().unwrap_or_else(|| "default".into()).parse()?;
    let reps: usize = args.next().map_or(Ok(3), |s| s.parse())?;
    let stage = args.next().unwrap_or_else(|| "all".into());
    let mut cfg = FrontEndConfig::preset(preset);
    if let Some(t) = args.next() {
        cfg.sift.tiles = t.parse()?;
    }
    let root = lodo_kitti::testdata::kitti_mini_dir().ok_or("kitti-mini not found")?;
    let seq = lodo_kitti::Sequence::open(&root, "00")?;
    let (s0, s1) = (seq.scan(0)?, seq.scan(1)?);
    let mut proc = FrameProcessor::new(cfg)?;
    let mut img = RangeImage::new(cfg.range)?;
    img.project(&s0.points)?;
    let mut dc = DepthCompleter::new(cfg.depth)?;
    let mut done = Completed::default();
    dc.complete(&img, &mut done)?;
    let (mut eq, mut ground) = (Vec::new(), Vec::new());
    let gcfg = cfg.exclude_ground.segmentation().copied().unwrap_or_default();
    let (t, c) = (Instant::now(), cpu_ns());
    let mut n = 0usize;
    match stage.as_str() {
        "all" => {
            for _ in 0..reps {
                let f0 = proc.process(&s0.points)?;
                let f1 = proc.process(&s1.points)?;
                n += match_frames(&f0, &f1, &cfg)?.stats.real_mkps;
            }
        }
        "project" => (0..reps).try_for_each(|_| img.project(&s0.points).map(|s| n += s.n_valid_pixels))?,
        "ground" => (0..reps)
            .try_for_each(|_| segment_ground(&img, &s0.points, &gcfg, &mut ground).map(|g| n += g))?,
        "complete" => {
            (0..reps).try_for_each(|_| dc.complete(&img, &mut done).map(|_| n += done.n_filled()))?
        }
        "equalize" => {
            let mut e = Equalizer::new(cfg.hist_bins)?;
            (0..reps).for_each(|_| e.equalize(&done.range_m, &mut eq));
        }
        "match" | "pair" => {
            let f0 = proc.process(&s0.points)?;
            let f1 = proc.process(&s1.points)?;
            let (t, c) = (Instant::now(), cpu_ns());
            for _ in 0..reps {
                n += if stage == "match" {
                    match_features(&f0.features, &f1.features, &cfg.matching)?.len()
                } else {
                    match_frames(&f0, &f1, &cfg)?.stats.real_mkps
                };
            }
            report(&stage, t, c, reps, n);
            return Ok(());
        }
        other => return Err(format!("unknown stage {other}").into()),
    }
    report(&stage, t, c, reps, n);
    Ok(())
}

fn report(stage: &str, t: Instant, c: u64, reps: usize, n: usize) {
    let cpu_ms = (cpu_ns() - c) as f64 * 1e-6 / reps as f64;
    let wall_ms = 1e3 * t.elapsed().as_secs_f64() / reps as f64;
    println!("{stage}: {cpu_ms:.3} ms CPU, {wall_ms:.3} ms wall per call (checksum {n})");
}

/// Nanoseconds this process has run on a CPU (`/proc/self/schedstat`, first field): unlike wall time, not inflated
/// by other processes waiting for the same cores.
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}
