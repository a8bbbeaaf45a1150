//! How fast lodo reads scans: `cargo run --release -p lodo-pointcloud --example read_speed -- [--passes N]
//! SOURCE...`, each SOURCE a folder of scans or a bag. Prints, per source, the time to open it (a bag is indexed:
//! read once for its stamps) and the mean time to read and decode a scan, every scan in order, as `lodo odometry`
//! reads them. Each source is opened and read `--passes` times in a row (default 2) and the last pass reported,
//! so its file is in the page cache for every source alike; a source's warnings (a bag cut short) go to stderr.
//! Compare a bag with the `.bin` folder of the same scans in one run: these machines drift between sittings.

use std::time::Instant;

/// One pass over a source.
struct Pass {
    open_s: f64,
    read_ms_per_scan: f64,
    scans: usize,
    points_per_scan: f64,
    describe: String,
    warnings: Vec<String>,
}

fn pass(path: &str) -> Result<Pass, Box<dyn std::error::Error>> {
    let t0 = Instant::now();
    let source = lodo_pointcloud::ScanSource::open(std::path::Path::new(path), None)?;
    let open_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let mut points = 0usize;
    // Kept as `lodo odometry` keeps them: the scan read and the one before. (Dropped at once, every scan's
    // buffers would be the top of the heap, which glibc hands back to the system and faults in again at the
    // next scan: the `.bin` folder then reads at 3 ms a scan instead of 0.4–0.8.)
    let mut kept: [Option<lodo_pointcloud::Cloud>; 2] = [None, None];
    for i in 0..source.len() {
        let cloud = source.read(i)?;
        points += cloud.len();
        kept[i % 2] = Some(cloud);
    }
    let n = source.len().max(1) as f64;
    Ok(Pass {
        open_s,
        read_ms_per_scan: t1.elapsed().as_secs_f64() / n * 1e3,
        scans: source.len(),
        points_per_scan: points as f64 / n,
        describe: source.describe(),
        warnings: source.warnings(),
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut passes = 2usize;
    if let Some(k) = args.iter().position(|a| a == "--passes") {
        passes =
            args.get(k + 1).and_then(|n| n.parse().ok()).filter(|&n| n >= 1).ok_or("--passes N, N ≥ 1")?;
        args.drain(k..k + 2);
    }
    if args.is_empty() {
        return Err("usage: read_speed [--passes N] SOURCE... (folders of scans or bags)".into());
    }
    println!("| source | scans | open (s) | read + decode per scan (ms) | points per scan |");
    println!("|---|---|---|---|---|");
    for path in args {
        let mut last = pass(&path)?;
        for _ in 1..passes {
            last = pass(&path)?;
        }
        for w in &last.warnings {
            eprintln!("{path}: {w}");
        }
        println!(
            "| {path} ({}) | {} | {:.2} | {:.2} | {:.0} |",
            last.describe, last.scans, last.open_s, last.read_ms_per_scan, last.points_per_scan
        );
    }
    Ok(())
}
