//! Where a trained LodoNet's yaw offset on straight driving comes from: on the pairs of MKP datasets whose true
//! yaw is under 0.1° (straight road), the mean yaw error per pair of `lodonet`'s default estimate (mirror
//! average and mirror selection), of its geometric solve alone (the IRLS Kabsch on the selected top k that the
//! regressors correct), of a plain Kabsch on the same top k, and of the oracle rows (residual against the ground
//! truth under 0.3 m) with a plain Kabsch and with the same IRLS; beside them, how many of each set's rows lie
//! right of the car and their mean horizontal range; then the oracle rows by range band: each band's Kabsch yaw
//! error, and their azimuthal residual right and left of the car. Prints markdown tables for docs/model.md.
//!
//! `cargo run --release -p lodo-model --example yaw_by_world -- RUN_DIR DATA_DIR SEQ[,SEQ...] [TOP_K [MIN_RANGE_M]]`
//!
//! `TOP_K` replaces the model's `selection.top_k` (the regressors were trained on that many rows); with
//! `MIN_RANGE_M` the rows nearer than that (horizontal range at scan i+1) are masked out of every set, the
//! oracle's too.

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
        return Err("usage: yaw_by_world RUN_DIR DATA_DIR SEQ[,SEQ...] [TOP_K [MIN_RANGE_M]]".into());
    }
    let run_dir = Path::new(&args[0]);
    let mut run = read_run_config(run_dir)?;
    if let Some(k) = args.get(3) {
        run.config.model.selection.top_k = k.parse().map_err(|e| format!("TOP_K `{k}`: {e}"))?;
    }
    let min_range_m: f64 = match args.get(4) {
        Some(v) => v.parse().map_err(|e| format!("MIN_RANGE_M `{v}`: {e}"))?,
        None => 0.0,
    };
    let top_k = run.config.model.selection.top_k;
    let prior =
        run.config.model.geometry_prior.clone().ok_or("this model has no geometry prior to look at")?;
    let mut model = LodoNet::from_parts(run.config, &best_weights_path(run_dir))?;
    model.set_mirror_average(true);
    model.set_mirror_selection(true);
    println!(
        "top k = {top_k}, rows nearer than {min_range_m} m (horizontally, at scan i+1) left out; mean yaw error per \
         pair on straight pairs (|true yaw| < 0.1°), degrees"
    );
    println!();
    println!(
        "| dataset | straight pairs | `lodonet` t error | `lodonet` | its geometric solve | top k + Kabsch | oracle + \
         Kabsch | oracle + the IRLS | right of the car: top k / oracle | mean range: top k / oracle |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut by_range_table = Vec::new();
    for name in args[2].split(',') {
        let seq = load_sequences(Path::new(&args[1]), &[name.to_string()])?.remove(0);
        let mut e: [Vec<f64>; 6] = Default::default();
        let (mut side, mut range) = ([Vec::new(), Vec::new()], [Vec::new(), Vec::new()]);
        // The oracle rows by range: the Kabsch yaw error of each band, and their azimuthal residual.
        let mut band_yaw: [Vec<f64>; 3] = Default::default();
        let mut azimuthal: [Vec<f64>; 4] = Default::default();
        for (p, gt) in seq.next_from_prev.iter().enumerate() {
            if yaw_deg(gt).abs() >= 0.1 {
                continue;
            }
            let rows: Vec<[f32; 6]> =
                seq.pair_mkps(p).chunks_exact(6).map(|r| std::array::from_fn(|j| r[j])).collect();
            let mask: Vec<bool> = seq
                .pair_mask(p)
                .iter()
                .zip(&rows)
                .map(|(&m, r)| m != 0 && (r[3] as f64).hypot(r[4] as f64) >= min_range_m)
                .collect();
            let Ok(estimate) = model.predict(&rows, Some(&mask)) else { continue };
            let nets = model.networks();
            let r = tch::Tensor::from_slice(seq.pair_mkps(p)).view([1, -1, 6]);
            let mf: Vec<f32> = mask.iter().map(|&m| f32::from(u8::from(m))).collect();
            let k = tch::Tensor::from_slice(&mf).view([1, -1]);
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
                    **m && f64::from(lodo_mkp::residual_m(r, gt)) < lodo_mkp::DEFAULT_RESIDUAL_THRESHOLD_M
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
            let mut bands: [Vec<[f32; 6]>; 3] = Default::default();
            for r in &oracle {
                let a = Point3::new(r[0] as f64, r[1] as f64, r[2] as f64);
                let b = Point3::new(r[3] as f64, r[4] as f64, r[5] as f64);
                let range_m = b.x.hypot(b.y);
                let band = if range_m < 10.0 {
                    0
                } else if range_m < 20.0 {
                    1
                } else {
                    2
                };
                bands[band].push(*r);
                // (q − T·p) along the counter-clockwise tangent at q, as an angle seen from the sensor.
                let tangent = nalgebra::Vector3::new(-b.y, b.x, 0.0) / range_m;
                let side = 2 * usize::from(b.y >= 0.0) + usize::from(range_m >= 10.0);
                azimuthal[side].push(((b - gt * a).dot(&tangent) / range_m).to_degrees() * 1e3);
            }
            for (band, rows) in bands.iter().enumerate() {
                if rows.len() >= 20
                    && let Ok(k) = lodo_register::kabsch(rows, None)
                {
                    band_yaw[band].push(yaw_deg(&(k.next_from_prev * gt.inverse())));
                }
            }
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
        by_range_table.push(format!(
            "| {name} | {:+.4} ({}) | {:+.4} ({}) | {:+.4} ({}) | {:+.0} | {:+.0} | {:+.0} | {:+.0} |",
            mean(&band_yaw[0]),
            band_yaw[0].len(),
            mean(&band_yaw[1]),
            band_yaw[1].len(),
            mean(&band_yaw[2]),
            band_yaw[2].len(),
            mean(&azimuthal[0]),
            mean(&azimuthal[1]),
            mean(&azimuthal[2]),
            mean(&azimuthal[3]),
        ));
    }
    println!();
    println!(
        "The oracle rows by range (of q, horizontal): Kabsch yaw error per pair [°] of each band (pairs with 20 \
         rows or more in it), and the mean azimuthal residual of q − T·p seen from the sensor [millidegrees, + \
         counter-clockwise]"
    );
    println!();
    println!(
        "| dataset | < 10 m | 10–20 m | > 20 m | right, < 10 m | right, ≥ 10 m | left, < 10 m | left, ≥ 10 m |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for row in by_range_table {
        println!("{row}");
    }
    Ok(())
}
