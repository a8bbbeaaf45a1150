//! Per-row profile of the 64×1024 range image, simulated vs real: fill ratio per row, and per row the share of
//! pixels nearer than 5 m and farther than 40 m. Shows *where* (which elevation) the simulated scans differ from
//! kitti-mini. Run: `cargo run --release -p lodo-sim --example rings -- [urban|suburban|highway] [SCANS] [DUMP_PREFIX]`.

use lodo_kitti::Sequence;
use lodo_sim::stats::RangeImage;
use lodo_sim::{RenderBuffers, RenderedScan, SensorModel, Style, SweepOptions, build_world, render_scan};

const H: usize = 64;
const W: usize = 1024;

/// Per row: (filled, < 5 m, ≥ 40 m) pixel counts, summed over scans.
fn profile(scans: &[Vec<[f32; 4]>]) -> Vec<[f64; 3]> {
    let mut acc = vec![[0.0; 3]; H];
    for s in scans {
        let img = RangeImage::project(s, H, W);
        for (r, row) in acc.iter_mut().enumerate() {
            for c in 0..W {
                let v = img.range_m[r * W + c];
                if v > 0.0 {
                    row[0] += 1.0;
                    if v < 5.0 {
                        row[1] += 1.0;
                    }
                    if v >= 40.0 {
                        row[2] += 1.0;
                    }
                }
            }
        }
    }
    let n = (scans.len() * W) as f64;
    acc.iter().map(|r| [r[0] / n, r[1] / n, r[2] / n]).collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let style = match args.get(1).map(String::as_str) {
        Some("suburban") => Style::Suburban,
        Some("highway") => Style::Highway,
        _ => Style::Urban,
    };
    let n: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(30);
    let sensor = SensorModel::hdl64e();
    let world = build_world(style, 11, n * 30 + 10, 0.1, &sensor)?;
    let mut buf = RenderBuffers::default();
    let mut sim = Vec::new();
    for i in 0..n {
        let mut out = RenderedScan::default();
        let opts =
            SweepOptions { t_ref_s: i as f64 * 3.0, motion_skew: false, noise_seed: 3, frame: i as u64 };
        render_scan(&world, &sensor, &opts, &mut buf, &mut out);
        sim.push(out.points);
    }
    if let Some(path) = args.get(3) {
        // Optionally dump the simulated scans as KITTI .bin files (PATH_0.bin, ...) for outside tools.
        for (i, pts) in sim.iter().enumerate().take(10) {
            let bytes: Vec<u8> = pts.iter().flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes())).collect();
            std::fs::write(format!("{path}_{i}.bin"), bytes)?;
        }
    }
    let root = lodo_kitti::testdata::kitti_mini_dir().ok_or("kitti-mini not found (set LODO_KITTI_MINI)")?;
    let real_id = if style == Style::Urban { "00" } else { "04" };
    let seq = Sequence::open(&root, real_id)?;
    let real: Vec<Vec<[f32; 4]>> =
        (0..seq.len()).map(|i| seq.scan(i).map(|s| s.points)).collect::<Result<_, _>>()?;
    let (ps, pr) = (profile(&sim), profile(&real));
    println!("row | sim fill | real fill | sim <5m | real <5m | sim >=40m | real >=40m");
    let mut tot = [0.0; 6];
    for r in 0..H {
        let (s, q) = (ps[r], pr[r]);
        println!(
            "{r:3} | {:5.3} | {:5.3} | {:5.3} | {:5.3} | {:5.3} | {:5.3}",
            s[0], q[0], s[1], q[1], s[2], q[2]
        );
        for k in 0..3 {
            tot[2 * k] += s[k] / H as f64;
            tot[2 * k + 1] += q[k] / H as f64;
        }
    }
    println!(
        "all | {:5.3} | {:5.3} | {:5.3} | {:5.3} | {:5.3} | {:5.3}",
        tot[0], tot[1], tot[2], tot[3], tot[4], tot[5]
    );
    Ok(())
}
