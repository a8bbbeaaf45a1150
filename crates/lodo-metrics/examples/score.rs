//! Score an estimated trajectory against ground truth, both KITTI pose files (12 numbers per line, the 3×4 pose
//! row-major, camera frame of frame 0), and print the devkit's figures, the frame-to-frame error and the ATE.
//!
//! ```sh
//! cargo run -p lodo-metrics --example score -- poses/07.txt results/07.txt
//! ```
//!
//! The files are read with `lodo-kitti` (a dev-dependency: `lodo-metrics` itself reads no files).

use lodo_metrics::{SEGMENT_LENGTHS_M, drift_by_length, evaluate_sequence};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [gt_path, est_path] = &args[..] else {
        return Err("usage: score GROUND_TRUTH.txt ESTIMATE.txt (KITTI pose files)".into());
    };
    let gt = lodo_kitti::read_poses(gt_path.as_ref())?;
    let est = lodo_kitti::read_poses(est_path.as_ref())?;
    let m = evaluate_sequence(&gt, &est)?;
    println!("{} poses, {:.1} m of ground-truth path", m.frames, m.path_length_m);
    match (m.drift.t_rel_pct, m.drift.r_rel_deg_per_100m) {
        (Some(t), Some(r)) => {
            println!("t_rel {t:.2} %, r_rel {r:.2} deg/100 m over {} segments", m.drift.segments)
        }
        _ => println!("t_rel / r_rel: none (no segment of {} m or more)", SEGMENT_LENGTHS_M[0]),
    }
    for bin in drift_by_length(&m.segments) {
        println!(
            "  {:>4.0} m: t_rel {:.2} %, r_rel {:.2} deg/100 m",
            bin.center, bin.t_rel_pct, bin.r_rel_deg_per_100m
        );
    }
    if let Some(rpe) = m.rpe {
        println!(
            "frame to frame: t mean {:.2} cm, median {:.2} cm; r mean {:.3} deg ({} pairs)",
            rpe.t_mean_cm, rpe.t_median_cm, rpe.r_mean_deg, rpe.pairs
        );
    }
    println!("ATE (rigidly aligned): RMSE {:.3} m, max {:.3} m", m.ate.rmse_m, m.ate.max_m);
    Ok(())
}
