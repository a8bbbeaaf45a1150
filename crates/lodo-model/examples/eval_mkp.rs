//! Evaluate a trained LodoNet on an MKP dataset with ground truth, against constant-velocity baselines:
//! KITTI t_rel / r_rel (LiDAR frame) and frame-to-frame errors. Prints a markdown table for docs/model.md.
//!
//! `cargo run --release -p lodo-model --example eval_mkp -- RUN_DIR DATA_DIR TEST_SEQ [TRAIN_SEQ,...]`
//!
//! Baselines: `cv-oracle` repeats the previous pair's *ground-truth* motion (an upper bound no real constant-velocity
//! model reaches: it needs the true previous motion); `cv-prior` applies the mean training motion to every pair
//! (what constant velocity without any sensor is). LodoNet falls back to its own previous estimate (constant
//! velocity) on pairs without enough MKPs, counted.

use std::time::Instant;

use lodo_kitti::metrics::evaluate_sequence;
use lodo_model::LodoNet;
use lodo_model::data::load_sequences;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// CPU seconds (user + system) of this process so far, from `/proc/self/stat` (Linux; `None` elsewhere). Wall time
/// is inflated on a shared machine; CPU time of a 1-thread run is not.
fn cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may hold spaces): state is field 3, utime 14.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0) // USER_HZ is 100 on Linux
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        return Err("usage: eval_mkp RUN_DIR DATA_DIR TEST_SEQ [TRAIN_SEQ,...]".into());
    }
    tch::set_num_threads(1);
    let model = LodoNet::load(std::path::Path::new(&args[0]))?;
    let data = std::path::Path::new(&args[1]);
    let test = load_sequences(data, &[args[2].clone()])?.remove(0);
    let gt = test.next_from_prev.clone();
    let n = gt.len();

    let (mut est, mut fallbacks, mut infer_s) = (Vec::with_capacity(n), 0usize, 0.0f64);
    let cpu0 = cpu_s();
    let mut last = Isometry3::identity();
    let mut prior_only = Vec::new();
    for p in 0..n {
        let rows: Vec<[f32; 6]> =
            test.pair_mkps(p).chunks_exact(6).map(|r| std::array::from_fn(|j| r[j])).collect();
        let mask: Vec<bool> = test.pair_mask(p).iter().map(|&m| m != 0).collect();
        let t0 = Instant::now();
        let m = match model.predict(&rows, Some(&mask)) {
            Ok(m) => m,
            Err(lodo_model::ModelError::TooFewMkps { .. }) => {
                fallbacks += 1;
                last
            }
            Err(e) => return Err(e.into()),
        };
        infer_s += t0.elapsed().as_secs_f64();
        last = m;
        est.push(m);
        if model.config().model.geometry_prior.is_some() {
            // The geometric solve the correction starts from (`lodonet-kabsch` with this model's selection).
            let nets = model.networks();
            let r = tch::Tensor::from_slice(test.pair_mkps(p)).view([1, -1, 6]);
            let k = tch::Tensor::from_slice(test.pair_mask(p)).view([1, -1]).to_kind(tch::Kind::Float);
            let solved = nets.priors(&nets.top_k(&r, &k))?.and_then(|v| v.into_iter().next());
            prior_only.push(solved.unwrap_or(last));
        }
    }
    let cpu_ms = cpu0.zip(cpu_s()).map(|(a, b)| (b - a) / n.max(1) as f64 * 1e3);
    let mut cv_oracle = vec![Isometry3::identity()];
    cv_oracle.extend_from_slice(&gt[..n.saturating_sub(1)]);
    let prior = match args.get(3) {
        Some(list) => {
            let names: Vec<String> = list.split(',').map(String::from).collect();
            let train = load_sequences(data, &names)?;
            let all: Vec<&Isometry3<f64>> = train.iter().flat_map(|s| &s.next_from_prev).collect();
            let k = all.len().max(1) as f64;
            let t: Vector3<f64> = all.iter().map(|m| m.translation.vector).sum::<Vector3<f64>>() / k;
            let r: Vector3<f64> = all.iter().map(|m| m.rotation.scaled_axis()).sum::<Vector3<f64>>() / k;
            Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(r))
        }
        None => Isometry3::identity(),
    };
    let cv_prior = vec![prior; n];

    let gt_poses = lodo_kitti::poses_from_motions(&gt);
    println!(
        "test sequence {} ({} pairs, {:.0} real MKPs/pair); LodoNet fell back to constant velocity on {fallbacks} pairs; \
         inference {:.2} ms/pair wall, {} process CPU (all threads)",
        test.name,
        n,
        test.mean_real_rows(),
        infer_s / n.max(1) as f64 * 1e3,
        cpu_ms.map_or("n/a".to_string(), |c| format!("{c:.2} ms/pair"))
    );
    println!(
        "| method | t_rel (%) | r_rel (°/100 m) | segments | mean t_err (cm) | median t_err (cm) | mean r_err (°) | \
         bias roll / pitch / yaw (°) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut rows = vec![("lodonet", &est)];
    if !prior_only.is_empty() {
        rows.push(("its geometry prior alone", &prior_only));
    }
    rows.extend([
        ("cv-oracle (previous GT motion)", &cv_oracle),
        ("cv-prior (mean training motion)", &cv_prior),
    ]);
    for (name, motions) in rows {
        let bias = motions
            .iter()
            .zip(&gt)
            .map(|(e, g)| (e.rotation * g.rotation.inverse()).scaled_axis())
            .sum::<Vector3<f64>>()
            / n.max(1) as f64;
        let poses = lodo_kitti::poses_from_motions(motions);
        let m = evaluate_sequence(&gt_poses, &poses)?;
        let mut t: Vec<f64> = m.pair_errors.iter().map(|e| e.t_err_m).collect();
        t.sort_by(f64::total_cmp);
        let k = t.len().max(1) as f64;
        let fmt = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.2}"));
        println!(
            "| {name} | {} | {} | {} | {:.2} | {:.2} | {:.3} | {:+.4} / {:+.4} / {:+.4} |",
            fmt(m.drift.t_rel_pct),
            fmt(m.drift.r_rel_deg_per_100m),
            m.drift.segments,
            t.iter().sum::<f64>() / k * 100.0,
            t.get(t.len() / 2).copied().unwrap_or(0.0) * 100.0,
            m.pair_errors.iter().map(|e| e.r_err_rad.to_degrees()).sum::<f64>() / k,
            bias.x.to_degrees(),
            bias.y.to_degrees(),
            bias.z.to_degrees()
        );
    }
    Ok(())
}
