//! Per-scan motion of the platforms (docs/simulation.md, "Platforms, scan rates, frame drops"):
//!
//! `cargo run --release -p lodo-sim --example platform_motion [FRAMES] [SEED]` builds one world per platform and
//! style (no rendering) and prints, from the poses at 10 Hz, the translation per scan (max / mean), the yaw per
//! scan (max / mean), the largest roll and pitch, and the largest yaw rate.
//!
//! `cargo run --release -p lodo-sim --example platform_motion -- --data ROOT SEQ` prints the same figures from a
//! written sequence (`lodo simulate`'s output: `times.txt` and the pose file), rates by its true time gaps.

use lodo_sim::{Platform, SensorModel, Style, WorldVariation, build_world_varied};
use nalgebra::Isometry3;

fn yaw(p: &Isometry3<f64>) -> f64 {
    let r = p.rotation.to_rotation_matrix();
    r[(1, 0)].atan2(r[(0, 0)])
}

/// (max m/scan, mean m/scan, max yaw °/scan, mean yaw °/scan, max yaw rate °/s, max |roll| °, max |pitch| °).
fn figures(times: &[f64], poses: &[Isometry3<f64>]) -> [f64; 7] {
    let mut f = [0.0f64; 7];
    let n = (poses.len() - 1).max(1) as f64;
    for (w, t) in poses.windows(2).zip(times.windows(2)) {
        let step = (w[1].translation.vector - w[0].translation.vector).norm();
        let d = (yaw(&w[1]) - yaw(&w[0]) + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        let d = d.abs().to_degrees();
        f[0] = f[0].max(step);
        f[1] += step / n;
        f[2] = f[2].max(d);
        f[3] += d / n;
        f[4] = f[4].max(d / (t[1] - t[0]));
    }
    for p in poses {
        let (roll, pitch, _) = p.rotation.euler_angles();
        f[5] = f[5].max(roll.abs().to_degrees());
        f[6] = f[6].max(pitch.abs().to_degrees());
    }
    f
}

fn print_row(name: &str, f: &[f64; 7]) {
    println!(
        "{name:<24} {:>7.2} {:>7.2} {:>8.2} {:>8.2} {:>9.1} {:>6.1} {:>6.1}",
        f[0], f[1], f[2], f[3], f[4], f[5], f[6]
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    println!(
        "{:<24} {:>7} {:>7} {:>8} {:>8} {:>9} {:>6} {:>6}",
        "drive", "max m", "mean m", "max yaw°", "mean yaw°", "max °/s", "roll°", "pitch°"
    );
    if args.first().map(String::as_str) == Some("--data") {
        let (Some(root), Some(seq)) = (args.get(1), args.get(2)) else {
            return Err("usage: platform_motion --data ROOT SEQ".into());
        };
        let s = lodo_kitti::Sequence::open(std::path::Path::new(root), seq)?;
        let times = s.times_s().ok_or("no times.txt")?;
        let poses = s.lidar_poses().ok_or("no pose file")?;
        // The pose file is relative to the first scan, whose attitude is not level: roll and pitch are relative.
        print_row(&format!("{root} {seq}"), &figures(times, &poses));
        return Ok(());
    }
    let frames: usize = args.first().map_or(Ok(600), |a| a.parse())?;
    let seed: u64 = args.get(1).map_or(Ok(1), |a| a.parse())?;
    let sensor = SensorModel::hdl64e();
    for platform in Platform::ALL {
        for style in [Style::Urban, Style::Suburban, Style::Highway] {
            let variation = WorldVariation { platform, ..WorldVariation::default() };
            let world = build_world_varied(style, seed, frames, 0.1, &sensor, &variation)?;
            let times: Vec<f64> = (0..frames).map(|k| k as f64 * 0.1).collect();
            let poses: Vec<Isometry3<f64>> = times.iter().map(|&t| world.world_from_lidar(t)).collect();
            print_row(&format!("{} {}", platform.name(), style.name()), &figures(&times, &poses));
        }
    }
    Ok(())
}
