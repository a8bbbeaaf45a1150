//! What the kitti-mini examples share (and `tests/examples.rs` runs): one sequence through [`lodo::Odometry`],
//! compared pair by pair with the ground truth.

use std::error::Error;
use std::path::{Path, PathBuf};

use lodo::lodo_register::geometry::relative_error;
use nalgebra::Isometry3;

/// What a run measured.
#[derive(Debug)]
pub struct Summary {
    /// Pose of every scan, LiDAR frame of the first scan.
    pub world_from_lidar: Vec<Isometry3<f64>>,
    /// Pairs that fell back to constant velocity.
    pub fell_back: usize,
    /// Mean frame-to-frame translation error against the ground truth, metres.
    pub mean_error_m: f64,
    /// Mean frame-to-frame rotation error, radians.
    pub mean_error_rad: f64,
}

/// Run `method` (default settings) over KITTI sequence `id` of `root`.
pub fn run(method: lodo::Method, root: &Path, id: &str) -> Result<Summary, Box<dyn Error>> {
    let sequence = lodo_kitti::Sequence::open(root, id)?;
    let truth = sequence.lidar_poses().ok_or("the sequence has no ground-truth poses")?;
    let truth_next_from_prev = lodo_kitti::next_from_prev(&truth);
    let mut odometry = lodo::Odometry::new(method, &lodo::OdometryConfig::default())?;
    let mut summary =
        Summary { world_from_lidar: Vec::new(), fell_back: 0, mean_error_m: 0.0, mean_error_rad: 0.0 };
    for i in 0..sequence.len() {
        let scan = sequence.scan(i)?;
        let stamp_s = sequence.times_s().map_or(i as f64 * 0.1, |t| t[i]);
        let step = odometry.push(&scan.points, stamp_s)?;
        summary.world_from_lidar.push(step.world_from_lidar);
        let Some(next_from_prev) = step.next_from_prev else { continue };
        let (t_m, r_rad) = relative_error(&next_from_prev, &truth_next_from_prev[i - 1]);
        summary.mean_error_m += t_m;
        summary.mean_error_rad += r_rad;
        summary.fell_back += usize::from(step.fell_back.is_some());
        let fell_back = step.fell_back.map(|why| format!(", fell back: {why}")).unwrap_or_default();
        println!("pair {}-{i}: error {:.1} cm, {:.3}°{fell_back}", i - 1, t_m * 100.0, r_rad.to_degrees());
    }
    let pairs = sequence.len().saturating_sub(1).max(1) as f64;
    summary.mean_error_m /= pairs;
    summary.mean_error_rad /= pairs;
    Ok(summary)
}

/// The examples' `main`: `[KITTI_DIR [SEQUENCE]]`, default kitti-mini (found as the tests find it) and 04.
pub fn main(method: lodo::Method) -> Result<(), Box<dyn Error>> {
    let mut args = std::env::args().skip(1);
    let root = match args.next() {
        Some(dir) => PathBuf::from(dir),
        None => lodo_kitti::testdata::kitti_mini_dir()
            .ok_or("kitti-mini not found: pass a KITTI dataset folder, or set LODO_KITTI_MINI")?,
    };
    let id = args.next().unwrap_or_else(|| "04".to_string());
    let summary = run(method, &root, &id)?;
    let end = summary.world_from_lidar.last().map(|p| p.translation.vector).unwrap_or_default();
    println!(
        "{method} on {} sequence {id}: {} scans, mean error {:.2} cm / {:.3}°, {} pairs fell back, last pose at \
         ({:.2}, {:.2}, {:.2}) m",
        root.display(),
        summary.world_from_lidar.len(),
        summary.mean_error_m * 100.0,
        summary.mean_error_rad.to_degrees(),
        summary.fell_back,
        end.x,
        end.y,
        end.z
    );
    Ok(())
}
