//! Realism report: simulate short sequences of every style, compute [`lodo_sim::stats`] on them and on the real
//! KITTI frames in kitti-mini, print the markdown table of `docs/simulation.md`, and write the range-image
//! picture `docs/img/range_sim_vs_real.png` (a simulated and a real 64×1024 range image, one above the other).
//!
//! Run: `cargo run --release -p lodo-sim --example realism -- [FRAMES_PER_STYLE] [PNG_PATH]`
//! (defaults 30 and docs/img/range_sim_vs_real.png). Needs kitti-mini (see `lodo_kitti::testdata`).

use std::path::PathBuf;

use lodo_kitti::Sequence;
use lodo_sim::stats::{RANGE_BIN_EDGES_M, RangeImage, ScanStats, StatsSummary};
use lodo_sim::{SimConfig, Style, StyleChoice, simulate_sequence};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let frames: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(30);
    let png = PathBuf::from(args.get(2).cloned().unwrap_or_else(|| "docs/img/range_sim_vs_real.png".into()));
    let real_root =
        lodo_kitti::testdata::kitti_mini_dir().ok_or("kitti-mini not found (set LODO_KITTI_MINI)")?;
    let tmp = tempfile::tempdir()?;
    let mut columns: Vec<(String, StatsSummary, Option<f64>)> = Vec::new();
    let mut first_sim: Option<Vec<[f32; 4]>> = None;
    let mut speed = Vec::new();
    for (k, style) in [Style::Urban, Style::Suburban, Style::Highway].into_iter().enumerate() {
        let mut config = SimConfig::new(frames, 2024);
        config.style = StyleChoice::Fixed(style);
        let summary = simulate_sequence(&config, tmp.path(), k as u32, &mut |_, _| {})?;
        speed.push(format!(
            "{}: {:.1} scans/s ray casting, {:.1} scans/s end to end ({} static primitives, {} agents, world built in {:.2} s, {:.0} m driven)",
            style.name(),
            summary.render_scans_per_s(),
            summary.scans_per_s(),
            summary.static_primitives,
            summary.agents,
            summary.build_s,
            summary.distance_m
        ));
        // Plus scans spread over a long drive (every 3 s of a 90 s sequence), rendered without writing files.
        let world =
            lodo_sim::build_world(style, lodo_sim::world_seed(2024, k as u32), 900, 0.1, &config.sensor)?;
        let mut buf = lodo_sim::RenderBuffers::default();
        let mut spread = Vec::new();
        for i in 0..30 {
            let mut out = lodo_sim::RenderedScan::default();
            let opts = lodo_sim::SweepOptions {
                t_ref_s: i as f64 * 3.0,
                motion_skew: config.motion_skew,
                noise_seed: 5,
                frame: i,
            };
            lodo_sim::render_scan(&world, &config.sensor, &opts, &mut buf, &mut out);
            spread.push(out);
        }
        let seq = Sequence::open(tmp.path(), &summary.id)?;
        let mut stats = Vec::new();
        let mut labelled_ground = 0usize;
        let mut total = 0usize;
        for i in 0..seq.len() + spread.len() {
            let (points, labels) = if i < seq.len() {
                let scan = seq.scan(i)?;
                let labels = seq.labels(i, scan.len())?.unwrap_or_default();
                (scan.points, labels)
            } else {
                let s = &spread[i - seq.len()];
                (s.points.clone(), s.labels.clone())
            };
            let scan = lodo_kitti::Scan { points, dropped_non_finite: 0 };
            labelled_ground += labels
                .iter()
                .filter(|l| lodo_sim::material::class::GROUND.contains(&((**l & 0xFFFF) as u16)))
                .count();
            total += scan.len();
            if first_sim.is_none() && i == seq.len() + 5 {
                first_sim = Some(scan.points.clone());
            }
            stats.push(ScanStats::of(&scan.points));
        }
        let s = ScanStats::summarize(&stats).ok_or("no scans")?;
        columns.push((
            format!("sim {}", style.name()),
            s,
            Some(labelled_ground as f64 / total.max(1) as f64),
        ));
    }
    let mut first_real: Option<Vec<[f32; 4]>> = None;
    for id in ["00", "04"] {
        let seq = Sequence::open(&real_root, id)?;
        let mut stats = Vec::new();
        for (i, scan) in seq.scans().enumerate() {
            let scan = scan?;
            if id == "00" && i == 0 {
                first_real = Some(scan.points.clone());
            }
            stats.push(ScanStats::of(&scan.points));
        }
        columns.push((format!("real KITTI {id}"), ScanStats::summarize(&stats).ok_or("no scans")?, None));
    }
    // The table.
    let header: Vec<String> = columns.iter().map(|c| c.0.clone()).collect();
    println!("| figure (mean over scans; [min–max]) | {} |", header.join(" | "));
    println!("|---|{}", "---|".repeat(columns.len()));
    let row = |name: &str, f: &dyn Fn(&StatsSummary) -> [f64; 3], scale: f64, digits: usize| {
        let cells: Vec<String> = columns
            .iter()
            .map(|c| {
                let v = f(&c.1);
                format!("{:.d$} [{:.d$}–{:.d$}]", v[0] * scale, v[1] * scale, v[2] * scale, d = digits)
            })
            .collect();
        println!("| {name} | {} |", cells.join(" | "));
    };
    row("points per scan", &|s| s.points, 1.0, 0);
    let mut lo = 0.0;
    for (b, hi) in RANGE_BIN_EDGES_M.iter().map(Some).chain([None]).enumerate() {
        let name = match hi {
            Some(h) => format!("range {lo:.0}–{h:.0} m [%]"),
            None => format!("range ≥ {lo:.0} m [%]"),
        };
        row(&name, &|s| s.range_hist[b], 100.0, 1);
        if let Some(h) = hi {
            lo = *h;
        }
    }
    row("mean range [m]", &|s| s.mean_range_m, 1.0, 1);
    row("ground share (label-free rule) [%]", &|s| s.ground_share, 100.0, 1);
    row("fill ratio of 64×1024 [%]", &|s| s.fill_ratio_64x1024, 100.0, 1);
    row("mean reflectance", &|s| s.mean_reflectance, 1.0, 3);
    row("zero-reflectance points [%]", &|s| s.zero_reflectance_share, 100.0, 1);
    let cells: Vec<String> =
        columns.iter().map(|c| c.2.map_or("–".into(), |g| format!("{:.1}", g * 100.0))).collect();
    println!("| ground share by label [%] | {} |", cells.join(" | "));
    println!();
    for s in speed {
        println!("- {s}");
    }
    // The picture.
    if let (Some(sim), Some(real)) = (first_sim, first_real) {
        write_png(&png, &[RangeImage::project(&sim, 64, 1024), RangeImage::project(&real, 64, 1024)])?;
        println!("\nwrote {}", png.display());
    }
    Ok(())
}

/// Stack range images (each rows doubled for visibility) with a 6-pixel gap; colour by range, black = void.
fn write_png(path: &std::path::Path, images: &[RangeImage]) -> Result<(), Box<dyn std::error::Error>> {
    let w = images.iter().map(|i| i.width).max().unwrap_or(0) as u32;
    let scale = 3u32;
    let gap = 6u32;
    let h: u32 =
        images.iter().map(|i| i.height as u32 * scale).sum::<u32>() + gap * (images.len() as u32 - 1);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    let mut y0 = 0u32;
    for im in images {
        for r in 0..im.height {
            for c in 0..im.width {
                let range = im.range_m[r * im.width + c];
                let px =
                    if range <= 0.0 { [0, 0, 0] } else { colormap((range.ln() - 1.0) / (80f32.ln() - 1.0)) };
                for dy in 0..scale {
                    img.put_pixel(c as u32, y0 + r as u32 * scale + dy, image::Rgb(px));
                }
            }
        }
        y0 += im.height as u32 * scale + gap;
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    img.save(path)?;
    Ok(())
}

/// A perceptual-ish colour ramp (near = yellow, far = dark blue).
fn colormap(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let stops = [
        [253.0, 231.0, 37.0],
        [94.0, 201.0, 98.0],
        [33.0, 145.0, 140.0],
        [59.0, 82.0, 139.0],
        [68.0, 1.0, 84.0],
    ];
    let x = t * (stops.len() - 1) as f32;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = x - i as f32;
    let c = |k: usize| (stops[i][k] + (stops[i + 1][k] - stops[i][k]) * f) as u8;
    [c(0), c(1), c(2)]
}
