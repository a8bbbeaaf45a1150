//! `lodo inspect --kitti DIR --sequence XX --frame N --out DIR`: PNGs of the front end's stages for frame N and the
//! matches of pair (N, N+1) — the pictures of the paper's Figures 4 and 5.
//!
//! Written: `range_raw_N.png` (void black, near bright), `range_completed_N.png`, `range_equalized_N.png`, the same
//! for N+1, and `matches_N_N+1.png`: frame N's equalized image above frame N+1's (rows ×3), one line per MKP,
//! green where the ground-truth residual is < 0.3 m, orange < 1 m, red beyond (blue without ground truth).

use std::path::PathBuf;

use anyhow::{Context, Result};
use image::{GrayImage, Luma, Rgb, RgbImage};
use lodo_kitti::{Sequence, next_from_prev};
use lodo_mkp::{DEFAULT_RESIDUAL_THRESHOLD_M, FrameProcessor, FrontEndConfig, Preset, match_frames};

/// Arguments of `lodo inspect`.
#[derive(clap::Args)]
pub struct Args {
    /// Dataset root.
    #[arg(long)]
    kitti: PathBuf,
    /// Sequence id.
    #[arg(long)]
    sequence: String,
    /// First frame of the pair.
    #[arg(long)]
    frame: usize,
    /// Output folder for the PNGs.
    #[arg(long)]
    out: PathBuf,
    /// Front-end parameter preset: default or light.
    #[arg(long, default_value = "default")]
    preset: String,
}

const ROW_SCALE: u32 = 3;

fn range_png(range_m: &[f32], valid: impl Fn(usize) -> bool, h: usize, w: usize, max_m: f32) -> GrayImage {
    GrayImage::from_fn(w as u32, h as u32, |x, y| {
        let k = y as usize * w + x as usize;
        if !valid(k) {
            return Luma([0]);
        }
        // log scale, near bright: 1 m → 255, max_m → 30.
        let t = (range_m[k].max(1.0).ln() / max_m.ln()).clamp(0.0, 1.0);
        Luma([(255.0 - 225.0 * t) as u8])
    })
}

fn line(img: &mut RgbImage, (x0, y0): (i64, i64), (x1, y1): (i64, i64), c: Rgb<u8>) {
    let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
    let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let (mut x, mut y, mut err) = (x0, y0, dx + dy);
    loop {
        if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
            img.put_pixel(x as u32, y as u32, c);
        }
        if x == x1 && y == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// Run `lodo inspect`.
pub fn run(args: Args) -> Result<()> {
    let preset: Preset = args.preset.parse()?;
    let config = FrontEndConfig::preset(preset);
    let seq = Sequence::open(&args.kitti, &args.sequence)?;
    let n = args.frame;
    if n + 1 >= seq.len() {
        anyhow::bail!("sequence {} has {} frames: no pair ({n}, {})", args.sequence, seq.len(), n + 1);
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let gt = seq.lidar_poses().map(|p| next_from_prev(&p)[n]);
    let (h, w) = (config.range.height, config.range.width);
    let mut proc = FrameProcessor::new(config)?;
    let mut frames = Vec::new();
    let mut equalized = Vec::new();
    for i in [n, n + 1] {
        let scan = seq.scan(i)?;
        let f = proc.process(&scan.points)?;
        let img = proc.range_image();
        let max_m = config.range.max_range_m;
        let save = |name: String, im: GrayImage| -> Result<()> {
            let p = args.out.join(name);
            im.save(&p).with_context(|| format!("writing {}", p.display()))
        };
        save(
            format!("range_raw_{i}.png"),
            range_png(&img.range_m, |k| img.index[k] != u32::MAX, h, w, max_m),
        )?;
        if proc.equalized().is_empty() {
            anyhow::bail!("frame {i}: {:?} — nothing to complete or match", f.status);
        }
        let c = proc.completed();
        save(format!("range_completed_{i}.png"), range_png(&c.range_m, |_| true, h, w, max_m))?;
        let eq = GrayImage::from_raw(w as u32, h as u32, proc.equalized().to_vec())
            .context("equalized image size")?;
        save(format!("range_equalized_{i}.png"), eq.clone())?;
        equalized.push(eq);
        frames.push(f);
    }
    let pair = match_frames(&frames[0], &frames[1], &config)?;
    let gap = 12u32;
    let hh = h as u32 * ROW_SCALE;
    let mut canvas = RgbImage::from_pixel(w as u32, 2 * hh + gap, Rgb([255, 255, 255]));
    for (k, eq) in equalized.iter().enumerate() {
        let y_off = k as u32 * (hh + gap);
        for y in 0..hh {
            for x in 0..w as u32 {
                let v = eq.get_pixel(x, y / ROW_SCALE)[0];
                canvas.put_pixel(x, y + y_off, Rgb([v, v, v]));
            }
        }
    }
    let (mut n_good, mut n_mid, mut n_bad) = (0, 0, 0);
    if let Some(m) = pair.mkps() {
        let res = gt.map(|t| m.residuals_m(&t));
        // Draw bad first, good last, so good lines stay visible.
        let mut order: Vec<usize> = (0..m.len()).collect();
        if let Some(r) = &res {
            order.sort_by(|&a, &b| r[b].total_cmp(&r[a]));
        }
        for k in order {
            let inf = &m.info[k];
            let colour = match res.as_ref().map(|r| f64::from(r[k])) {
                None => Rgb([40, 90, 255]),
                Some(r) if r < DEFAULT_RESIDUAL_THRESHOLD_M => {
                    n_good += 1;
                    Rgb([0, 200, 0])
                }
                Some(r) if r < 1.0 => {
                    n_mid += 1;
                    Rgb([255, 150, 0])
                }
                Some(_) => {
                    n_bad += 1;
                    Rgb([230, 0, 0])
                }
            };
            let p0 =
                (inf.pixel_prev[0].round() as i64, ((inf.pixel_prev[1] + 0.5) * ROW_SCALE as f32) as i64);
            // A match across the azimuth seam is drawn the short way (leaving the picture at its edge).
            let mut x1 = inf.pixel_next[0].round() as i64;
            let dx = x1 - p0.0;
            if dx > w as i64 / 2 {
                x1 -= w as i64;
            } else if dx < -(w as i64) / 2 {
                x1 += w as i64;
            }
            let p1 = (x1, ((inf.pixel_next[1] + 0.5) * ROW_SCALE as f32) as i64 + i64::from(hh + gap));
            line(&mut canvas, p0, p1, colour);
        }
    }
    let mpath = args.out.join(format!("matches_{n}_{}.png", n + 1));
    canvas.save(&mpath).with_context(|| format!("writing {}", mpath.display()))?;
    let s = pair.stats;
    println!(
        "seq {} pair ({n}, {}): keypoints {} / {}, matches {}, real MKPs {}{}",
        args.sequence,
        n + 1,
        s.keypoints_prev,
        s.keypoints_next,
        s.matches,
        s.real_mkps,
        if gt.is_some() {
            format!("; residual < 0.3 m: {n_good}, 0.3–1 m: {n_mid}, > 1 m: {n_bad}")
        } else {
            String::new()
        }
    );
    let g = s.guided;
    if g.ran {
        println!(
            "motion-guided matching: coarse motion {:.2} m ({}), its MKPs {}",
            g.translation_m,
            if g.sweep_won {
                "from the sweep"
            } else if g.rival_won {
                "from a rival RANSAC motion"
            } else {
                "from RANSAC"
            },
            if g.replaced { "replaced the first pass's" } else { "did not beat the first pass's" }
        );
    }
    if let Some(r) = pair.no_estimate() {
        println!("no estimate: {r}");
    }
    println!("wrote PNGs to {}", args.out.display());
    Ok(())
}
