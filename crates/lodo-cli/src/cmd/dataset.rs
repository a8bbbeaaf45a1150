//! `lodo dataset --kitti DIR [--sequences 00,04]`: open every sequence, check it, print a summary.

use anyhow::Result;

/// Arguments of `lodo dataset`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    data: super::DatasetArgs,
    /// Also read every scan (checks every file; slower).
    #[arg(long)]
    read_scans: bool,
}

/// Run `lodo dataset`.
pub fn run(args: Args) -> Result<()> {
    let ids = args.data.ids()?;
    if ids.is_empty() {
        anyhow::bail!("{}: no sequences (expected sequences/XX/velodyne/*.bin)", args.data.kitti.display());
    }
    println!(
        "{:<6} {:>7} {:>9} {:>11} {:>12} {:>12}",
        "seq", "scans", "duration", "path [m]", "pts/scan", "non-finite"
    );
    for id in ids {
        let seq = args.data.open(&id)?;
        let duration = seq.times_s().and_then(|t| t.last().copied()).map(|t| format!("{t:.1} s"));
        let path_m = seq.lidar_poses().map(|p| {
            p.windows(2).map(|w| (w[1].translation.vector - w[0].translation.vector).norm()).sum::<f64>()
        });
        let mut dropped = 0usize;
        let points_per_scan = if args.read_scans {
            let mut total = 0usize;
            for scan in seq.scans() {
                let scan = scan?;
                total += scan.len();
                dropped += scan.dropped_non_finite;
            }
            total / seq.len()
        } else {
            seq.scan(0)?.len()
        };
        println!(
            "{:<6} {:>7} {:>9} {:>11} {:>12} {:>12}",
            id,
            seq.len(),
            duration.unwrap_or_else(|| "-".into()),
            path_m.map(|m| format!("{m:.1}")).unwrap_or_else(|| "no poses".into()),
            points_per_scan,
            if args.read_scans { dropped.to_string() } else { "-".into() },
        );
    }
    Ok(())
}
