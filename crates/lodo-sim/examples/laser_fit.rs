//! Per-laser geometry of the real HDL-64E, measured from kitti-mini: each ring of a KITTI scan is one laser, and
//! a laser whose origin sits `vo` above the sensor centre (perpendicular to its beam, in the vertical plane, as
//! in the HDL-64E calibration's `vertOffsetCorrection`) puts every point on the cone `z = ρ·tan v + vo / cos v`
//! (ρ horizontal distance from the sensor axis). A least-squares line per ring over the 20 scans gives the
//! laser's elevation `v` and origin offset `vo`; the numbers printed are the `elevations_deg` and
//! `vertical_offsets_m` of `sensors/hdl64e.json` (upper block per ring; the lower block, whose rings see few
//! obstacles over a short span of distances, with one shared offset and a slope per ring). Ground points are left
//! out (see below).
//!
//! Run: `cargo run --release -p lodo-sim --example laser_fit` (needs kitti-mini).

use lodo_kitti::Sequence;

/// Split a KITTI scan into rings: each ring starts at the forward direction with azimuth rising, so a ring ends
/// where the azimuth jumps from just below 0 to just above it.
fn rings(points: &[[f32; 4]]) -> Vec<Vec<[f32; 4]>> {
    let mut out: Vec<Vec<[f32; 4]>> = vec![Vec::new()];
    let mut prev: Option<f32> = None;
    for p in points {
        let az = p[1].atan2(p[0]);
        if let Some(a) = prev
            && a < 0.0
            && a > -0.6
            && (0.0..0.6).contains(&az)
            && out.last().is_some_and(|r| r.len() > 200)
        {
            out.push(Vec::new());
        }
        prev = Some(az);
        if let Some(r) = out.last_mut() {
            r.push(*p);
        }
    }
    out
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = lodo_kitti::testdata::kitti_mini_dir().ok_or("kitti-mini not found (set LODO_KITTI_MINI)")?;
    // Per ring: sums for the regression z = a·ρ + b.
    let mut acc = vec![[0.0f64; 6]; 64]; // n, Σρ, Σz, Σρ², Σρz, Σz²
    let mut used = 0;
    for id in ["00", "04"] {
        let seq = Sequence::open(&root, id)?;
        for i in 0..seq.len() {
            let scan = seq.scan(i)?;
            let r = rings(&scan.points);
            if r.len() != 64 {
                eprintln!("{id}/{i}: {} rings, skipped", r.len());
                continue;
            }
            used += 1;
            for (k, ring) in r.iter().enumerate() {
                for p in ring {
                    let rho = f64::from(p[0]).hypot(f64::from(p[1]));
                    let z = f64::from(p[2]);
                    // Ground points are left out: the ground is not level around the car (camber, pitch), and a
                    // low ring sees it at nearly one distance, which would bend the fit; obstacles (z above
                    // −1.4 m, ground is at −1.76) sit on the laser's cone whatever their shape.
                    if !(3.0..80.0).contains(&rho) || z < -1.4 {
                        continue;
                    }
                    let a = &mut acc[k];
                    a[0] += 1.0;
                    a[1] += rho;
                    a[2] += z;
                    a[3] += rho * rho;
                    a[4] += rho * z;
                    a[5] += z * z;
                }
            }
        }
    }
    println!("{used} scans; ring | elevation [deg] | vertical offset [m] | rms [m] | points");
    let mut elev = Vec::new();
    let mut offs = Vec::new();
    for (k, a) in acc.iter().enumerate() {
        let n = a[0];
        let (mr, mz) = (a[1] / n, a[2] / n);
        let srr = a[3] / n - mr * mr;
        let srz = a[4] / n - mr * mz;
        let szz = a[5] / n - mz * mz;
        let slope = srz / srr;
        let b = mz - slope * mr;
        let v = slope.atan();
        let vo = b * v.cos();
        let rms = (szz - slope * srz).max(0.0).sqrt();
        println!("{k:2} | {:8.3} | {:7.3} | {rms:.3} | {n}", v.to_degrees(), vo);
        elev.push(format!("{:.3}", v.to_degrees()));
        offs.push(format!("{vo:.3}"));
    }
    // Shared offset per block (rings 0-31 upper, 32-63 lower): the lowest lasers see mostly flat ground, i.e. one
    // ρ per ring, which leaves slope and intercept of a single ring undetermined; a common offset per block with a
    // per-ring slope is determined by the obstacles all the rings of the block see.
    // The JSON: the upper block (rings 0-31, well conditioned: walls at all distances) per ring, the lower block
    // (rings 32-63) with its shared offset.
    for (name, range) in [("upper", 0..32), ("lower", 32..64)] {
        let mut best = (f64::INFINITY, 0.0);
        for step in 0..=400 {
            let vo = -0.1 + 0.001 * f64::from(step);
            let mut sse = 0.0;
            for a in &acc[range.clone()] {
                // slope t minimising Σ(z - b - ρ t)² for b = vo / cos v, iterated on v
                let mut b = vo;
                let mut t = 0.0;
                for _ in 0..3 {
                    t = (a[4] - b * a[1]) / a[3];
                    b = vo / t.atan().cos();
                }
                sse +=
                    a[5] - 2.0 * b * a[2] - 2.0 * t * a[4] + a[0] * b * b + 2.0 * b * t * a[1] + t * t * a[3];
            }
            if sse < best.0 {
                best = (sse, vo);
            }
        }
        let vo = best.1;
        let per: Vec<String> = acc[range.clone()]
            .iter()
            .map(|a| {
                let mut b = vo;
                let mut t = 0.0;
                for _ in 0..3 {
                    t = (a[4] - b * a[1]) / a[3];
                    b = vo / t.atan().cos();
                }
                format!("{:.3}", t.atan().to_degrees())
            })
            .collect();
        println!("{name} block: shared offset {vo:.3} m (sse {:.1}); elevations {}", best.0, per.join(", "));
        if name == "lower" {
            for (k, e) in range.zip(per) {
                elev[k] = e;
                offs[k] = format!("{vo:.3}");
            }
        }
    }
    println!("\"elevations_deg\": [{}],", elev.join(", "));
    println!("\"vertical_offsets_m\": [{}],", offs.join(", "));
    Ok(())
}
