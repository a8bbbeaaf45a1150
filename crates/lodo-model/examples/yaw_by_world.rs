//! Where a trained LodoNet's yaw offset on straight driving comes from: on the pairs of MKP datasets whose true
//! yaw is under 0.1° (straight road), the mean yaw error per pair of `lodonet`'s default estimate (mirror
//! average and mirror selection), of its geometric solve alone (the IRLS Kabsch on the selected top k that the
//! regressors correct), of a plain Kabsch on the same top k, and of the oracle rows (residual against the ground
//! truth under 0.3 m) with a plain Kabsch and with the same IRLS; beside them, how many of each set's rows lie
//! right of the car and their mean horizontal range. Prints a markdown table for docs/model.md.
//!
//! `cargo run --release -p lodo-model --example yaw_by_world -- RUN_DIR DATA_DIR SEQ[,SEQ...] [TOP_K]`
//!
//! `TOP_K` replaces the model's `selection.top_k` (the regressors were trained on that many rows).

use std::path::Path;

use lodo_model::LodoNet;
use lodo_model::data::load_sequences;
use lodo_model::model::top_k_of_scores;
use lodo_model::train::{best_weights_path, read_run_config};
use nalgebra::{Isometry3, Point3};

/// Yaw of a motion, degrees (LiDAR frame: about z, counter-clockwise seen from above).
fn yaw_deg(m: &Isometry3<f64>) -> f64 {
    m.rotation.euler_angles().2.to_degrees()
}

/// The mean of a list, 0 when empty.
fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Share of rows right of the car (`y < 0` at scan i) in percent, and their mean horizontal range at scan i.
fn side_and_range(rows: &[[f32; 6]]) -> (f64, f64) {
    let right = rows.iter().filter(|r| r[1] < 0.0).count();
    let range: Vec<f64> = rows.iter().map(|r| (r[0] as f64).hypot(r[1] as f64)).collect();
    (100.0 * right as f64 / rows.len().max(1) as f64, mean(&range))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        return Err("usage: yaw_by_world RUN_DIR DATA_DIR SEQ[,SEQ...] [TOP_K]".into());
    }
    let run_dir = Path::new(&args[0]);
    let mut run = read_run_config(run_dir)?;
    if let Some(k) = args.get(3) {
        run.config.model.selection.top_k = k.parse().map_err(|e| format!("TOP_K `{k}`: {e}"))?;
    }
    let top_k = run.config.model.selection.top_k;
    let prior =
        run.config.model.geometry_prior.clone().ok_or("this model has no geometry prior to look at")?;
    let mut model = LodoNet::from_parts(run.config, &best_weights_path(run_dir))?;
    model.set_mirror_average(true);
    model.set_mirror_selection(true);
    println!("top k = {top_k}; mean yaw error per pair on straight pairs (|true yaw| < 0.1°), degrees");
    println!();
    println!(
        "| dataset | straight pairs | `lodonet` t error | `lodonet` | its geometric solve | top k + Kabsch | oracle + \
         Kabsch | oracle + the IRLS | right of the car: top k / oracle | mean range: top k / oracle |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for name in args[2].split(',') {
        let seq = load_sequences(Path::new(&args[1]), &[name.to_string()])?.remove(0);
        let mut e: [Vec<f64>; 6] = Default::default();
        let (mut side, mut range) = ([Vec::new(), Vec::new()], [Vec::new(), Vec::new()]);
        for (p, gt) in seq.next_from_prev.iter().enumerate() {
            if yaw_deg(gt).abs() >= 0.1 {
                continue;
            }
            let rows: Vec<[f32; 6]> =
                seq.pair_mkps(p).chunks_exact(6).map(|r| std::array::from_fn(|j| r[j])).collect();
            let mask: Vec<bool> = seq.pair_mask(p).iter().map(|&m| m != 0).collect();
            let Ok(estimate) = model.predict(&rows, Some(&mask)) else { continue };
            let nets = model.networks();
            let r = tch::Tensor::from_slice(seq.pair_mkps(p)).view([1, -1, 6]);
            let k = tch::Tensor::from_slice(seq.pair_mask(p)).view([1, -1]).to_kind(tch::Kind::Float);
            let top = top_k_of_scores(&r, &k, &nets.mirror_mean_scores(&r, &k), top_k);
            let Some(solve) = nets.priors(&top)?.and_then(|v| v.into_iter().next()) else { continue };
            let top_flat = Vec::<f32>::try_from(&top.rows.flatten(0, -1))?;
            let top_mask = Vec::<f32>::try_from(&top.mask.flatten(0, -1))?;
            let top_rows: Vec<[f32; 6]> = top_flat
                .chunks_exact(6)
                .zip(&top_mask)
                .filter(|(_, m)| **m > 0.5)
                .map(|(r, _)| std::array::from_fn(|j| r[j]))
                .collect();
            let oracle: Vec<[f32; 6]> = rows
                .iter()
                .zip(&mask)
                .filter(|(r, m)| {
                    let a = Point3::new(r[0] as f64, r[1] as f64, r[2] as f64);
                    let b = Point3::new(r[3] as f64, r[4] as f64, r[5] as f64);
                    **m && (b - gt * a).norm() < 0.3
                })
                .map(|(r, _)| *r)
                .collect();
            let (Ok(top_kabsch), Ok(oracle_kabsch), Ok(oracle_irls)) = (
                lodo_register::kabsch(&top_rows, None),
                lodo_register::kabsch(&oracle, None),
                lodo_register::irls_kabsch(&oracle, None, prior.kernel_m, prior.iterations),
            ) else {
                continue;
            };
            e[0].push(100.0 * (estimate.translation.vector - gt.translation.vector).norm());
            for (i, m) in [estimate, solve, top_kabsch.next_from_prev, oracle_kabsch.next_from_prev]
                .into_iter()
                .chain([oracle_irls.next_from_prev])
                .enumerate()
            {
                e[i + 1].push(yaw_deg(&(m * gt.inverse())));
            }
            for (i, set) in [&top_rows, &oracle].into_iter().enumerate() {
                let (s, d) = side_and_range(set);
                side[i].push(s);
                range[i].push(d);
            }
        }
        println!(
            "| {name} | {} | {:.2} cm | {:+.4} | {:+.4} | {:+.4} | {:+.4} | {:+.4} | {:.1} / {:.1} % | {:.1} / {:.1} m |",
            e[0].len(),
            mean(&e[0]),
            mean(&e[1]),
            mean(&e[2]),
            mean(&e[3]),
            mean(&e[4]),
            mean(&e[5]),
            mean(&side[0]),
            mean(&side[1]),
            mean(&range[0]),
            mean(&range[1]),
        );
    }
    Ok(())
}
