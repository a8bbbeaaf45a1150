//! How fast lodo reads scans: `cargo run --release -p lodo-pointcloud --example read_speed -- SOURCE...`, each
//! SOURCE a folder of scans or a bag. Prints, per source, the time to open it (a bag is indexed: read once for
//! its stamps) and the mean time to read and decode a scan, every scan in order, as `lodo odometry` reads them.
//! Compare a bag with the `.bin` folder of the same scans in one run: these machines drift between sittings.

use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let sources: Vec<String> = std::env::args().skip(1).collect();
    if sources.is_empty() {
        return Err("usage: read_speed SOURCE... (folders of scans or bags)".into());
    }
    println!("| source | scans | open (s) | read + decode per scan (ms) | points per scan |");
    println!("|---|---|---|---|---|");
    for path in sources {
        let t0 = Instant::now();
        let source = lodo_pointcloud::ScanSource::open(std::path::Path::new(&path), None)?;
        let open_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let mut points = 0usize;
        for i in 0..source.len() {
            points += source.read(i)?.len();
        }
        let n = source.len().max(1) as f64;
        println!(
            "| {path} ({}) | {} | {open_s:.2} | {:.2} | {:.0} |",
            source.describe(),
            source.len(),
            t1.elapsed().as_secs_f64() / n * 1e3,
            points as f64 / n
        );
    }
    Ok(())
}
