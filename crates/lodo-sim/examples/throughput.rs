//! Scans per second of ray casting (wall clock) for one style: `cargo run --release -p lodo-sim --example
//! throughput -- [urban|suburban|highway] [SCANS]`. Run it under `perf stat -e task-clock` to get CPU time too
//! (useful when the machine is shared).

use std::time::Instant;

use lodo_sim::{RenderBuffers, RenderedScan, SensorModel, Style, SweepOptions, build_world, render_scan};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let style = match args.get(1).map(String::as_str) {
        Some("suburban") => Style::Suburban,
        Some("highway") => Style::Highway,
        _ => Style::Urban,
    };
    let scans: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(40);
    let sensor = SensorModel::hdl64e();
    let t0 = Instant::now();
    let world = build_world(style, 7, scans * 5, 0.1, &sensor)?;
    let build = t0.elapsed().as_secs_f64();
    let mut buf = RenderBuffers::default();
    let mut scan = RenderedScan::default();
    let t1 = Instant::now();
    let mut points = 0;
    for i in 0..scans {
        let opts =
            SweepOptions { t_ref_s: i as f64 * 0.5, motion_skew: true, noise_seed: 1, frame: i as u64 };
        render_scan(&world, &sensor, &opts, &mut buf, &mut scan);
        points += scan.points.len();
    }
    let dt = t1.elapsed().as_secs_f64();
    println!(
        "{}: {} static primitives, {} agents, built in {build:.2} s; {scans} scans in {dt:.2} s = {:.1} scans/s, {:.0} points/scan",
        style.name(),
        world.static_primitives(),
        world.agents.len(),
        scans as f64 / dt,
        points as f64 / scans as f64
    );
    Ok(())
}
