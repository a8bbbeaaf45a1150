//! Project a LiDAR scan into a range image (64 × 1024 for the default HDL-64E) and back, and check that the scan
//! fits the sensor.
//!
//! ```sh
//! cargo run -p lodo-range --example project                 # a synthetic scan (a 20 m circular wall)
//! cargo run -p lodo-range --example project -- scan.bin     # a KITTI .bin scan (float32 x, y, z, reflectance)
//! cargo run -p lodo-range --example project -- --sensor vlp16 scan.bin   # another sensor model
//! cargo run -p lodo-range --example project -- --sensor auto scan.bin    # a model fitted to the scan itself
//! ```

use lodo_range::{RangeImage, Sensor};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let name = match args.iter().position(|a| a == "--sensor") {
        Some(k) if k + 1 < args.len() => {
            let name = args.remove(k + 1);
            args.remove(k);
            name
        }
        Some(_) => return Err(format!("--sensor needs a name ({}, or auto)", Sensor::names()).into()),
        None => Sensor::default().name.to_string(),
    };
    let points: Vec<[f32; 4]> = match args.first() {
        Some(path) => {
            let bytes = std::fs::read(path)?;
            if bytes.len() % 16 != 0 {
                return Err(
                    format!("{path}: {} bytes is not a whole number of 16-byte points", bytes.len()).into()
                );
            }
            bytes
                .chunks_exact(16)
                .map(|c| {
                    std::array::from_fn(|k| {
                        f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]])
                    })
                })
                .collect()
        }
        None => synthetic_wall(20.0),
    };
    let sensor = if name == "auto" {
        let fitted = Sensor::fit_from_points(&points)?;
        println!("fitted: {fitted}");
        fitted.sensor
    } else {
        Sensor::by_name(&name)?
    };

    let cfg = sensor.range_config();
    let mut image = RangeImage::new(cfg)?;
    let stats = image.project(&points)?;
    println!("{} ({}): {} × {} image", sensor.name, sensor.model, cfg.height, cfg.width);
    println!(
        "{} points: {} pixels filled of {}, {} out of range, {} outside the field of view, {} behind a nearer point",
        stats.n_points,
        stats.n_valid_pixels,
        cfg.len(),
        stats.n_out_of_range,
        stats.n_out_of_fov,
        stats.n_occluded
    );
    let s = image.stats();
    println!(
        "ranges {:.2}…{:.2} m (mean {:.2} m) on {} of {} rows",
        s.min_range_m, s.max_range_m, s.mean_range_m, s.rows_with_points, cfg.height
    );
    match image.check_fit(&stats) {
        Ok(()) => println!("fits the {}", sensor.model),
        Err(e) => println!("{e}"),
    }

    // Every valid pixel names the scan point it came from; back-projecting its range at the pixel centre lands
    // within a pixel's angular size of that point.
    let (row, col) = (cfg.height / 2, cfg.width / 2);
    if let (Some(range_m), Some(index)) = (image.range_at(row, col), image.index_at(row, col)) {
        let p = cfg.back_project(row, col, range_m);
        let q = points[index as usize];
        println!("pixel ({row}, {col}): point {index} at {q:?}, back-projected to {p:?}");
    } else {
        println!("pixel ({row}, {col}) is void");
    }
    Ok(())
}

/// A spinning 64-beam sensor inside a circular wall of radius `radius_m`: beams from +2° to −24.8°, 2048 azimuths.
fn synthetic_wall(radius_m: f32) -> Vec<[f32; 4]> {
    let mut points = Vec::new();
    for beam in 0..64 {
        let pitch = (2.0 - 26.8 * beam as f32 / 63.0).to_radians();
        for step in 0..2048 {
            let yaw = std::f32::consts::TAU * step as f32 / 2048.0;
            let range = radius_m / pitch.cos();
            points.push([
                range * pitch.cos() * yaw.cos(),
                range * pitch.cos() * yaw.sin(),
                range * pitch.sin(),
                0.5,
            ]);
        }
    }
    points
}
