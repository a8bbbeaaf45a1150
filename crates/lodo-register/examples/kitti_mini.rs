//! ICP odometry (local map or scan-to-scan) on kitti-mini (or any KITTI-layout folder), printing the
//! frame-to-frame error of every pair against ground truth. A tuning aid; `lodo odometry` is the real command.
//!
//! `cargo run --release -p lodo-register --example kitti_mini -- [DIR] [po2po|po2pl|gicp]`; settings from the
//! environment: `VOX_T`, `VOX_S`, `MINR`, `RANGE`, `SIGMA0`, `MINCORR`, `WINDOW=1` (the window of the last
//! scans instead of the voxel map), `MAP` (window scans), `MAPVOX`, the voxel map's `MAP_VOXEL`, `MAP_MAXPTS`,
//! `MAP_INSERT`, `MAP_MINNORMAL`, `DESKEW=1`, `START=none` (no GICP start stage), `VCORR` (KISS-ICP's KITTI
//! vertical-angle correction, degrees).

use std::time::Instant;

use lodo_register::geometry::relative_error;
use lodo_register::{IcpMethod, IcpOdometry, IcpOdometryConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args
        .get(1)
        .map(std::path::PathBuf::from)
        .or_else(lodo_kitti::testdata::kitti_mini_dir)
        .ok_or("no dir")?;
    let method = match args.get(2).map(String::as_str) {
        Some("po2po") => IcpMethod::PointToPoint,
        Some("gicp") => IcpMethod::Gicp,
        _ => IcpMethod::PointToPlane,
    };
    let mut cfg = IcpOdometryConfig::default();
    cfg.icp.method = method;
    /// Overwrite `slot` with the value of environment variable `name` when it is set.
    fn env<T: std::str::FromStr>(name: &str, slot: &mut T) -> Result<(), Box<dyn std::error::Error>>
    where
        T::Err: std::error::Error + 'static,
    {
        if let Ok(v) = std::env::var(name) {
            *slot = v.parse()?;
        }
        Ok(())
    }
    env("VOX_T", &mut cfg.prepare.target_voxel_m)?;
    env("VOX_S", &mut cfg.prepare.source_voxel_m)?;
    env("MINR", &mut cfg.prepare.min_range_m)?;
    env("RANGE", &mut cfg.model_range_m)?;
    env("SIGMA0", &mut cfg.initial_sigma_m)?;
    env("MINCORR", &mut cfg.min_correspondence_m)?;
    env("MAP", &mut cfg.local_map_scans)?;
    env("MAPVOX", &mut cfg.local_map_voxel_m)?;
    if let Some(map) = cfg.voxel_map.as_mut() {
        env("MAP_VOXEL", &mut map.voxel_m)?;
        env("MAP_MAXPTS", &mut map.max_points_per_voxel)?;
        env("MAP_INSERT", &mut map.insert_voxel_m)?;
        env("MAP_MINNORMAL", &mut map.min_points_for_normal)?;
    }
    if std::env::var("WINDOW").is_ok() {
        cfg.voxel_map = None; // the window of the last MAP scans instead of the persistent voxel map
    }
    cfg.deskew = std::env::var("DESKEW").is_ok();
    if std::env::var("START").is_ok_and(|v| v == "none") {
        cfg.start_method = None;
    }
    let vcorr_deg: Option<f64> = std::env::var("VCORR").ok().and_then(|v| v.parse().ok());
    let (mut st, mut sr, mut n, mut pairs_time) = (0.0, 0.0, 0, 0.0);
    // Signed yaw error (estimate − truth, about the LiDAR z axis): a systematic bias shows here, not in |r|.
    let mut yaw_bias_deg = 0.0;
    for id in lodo_kitti::list_sequences(&dir)? {
        let seq = lodo_kitti::Sequence::open(&dir, &id)?;
        let gt = lodo_kitti::next_from_prev(&seq.lidar_poses().ok_or("no poses")?);
        let mut odo = IcpOdometry::new(cfg.clone())?;
        for i in 0..seq.len() {
            let scan = seq.scan(i)?;
            let t0 = Instant::now();
            let step = if let Some(deg) = vcorr_deg {
                // KISS-ICP's KITTI correction: rotate every point about (its direction × z) by `deg`.
                let pts: Vec<[f32; 3]> = scan
                    .xyz()
                    .map(|p| {
                        let v = nalgebra::Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                        let axis = v.cross(&nalgebra::Vector3::z());
                        if axis.norm() < 1e-9 {
                            return p;
                        }
                        let r = nalgebra::UnitQuaternion::from_axis_angle(
                            &nalgebra::Unit::new_normalize(axis),
                            deg.to_radians(),
                        );
                        let q = r * v;
                        [q.x as f32, q.y as f32, q.z as f32]
                    })
                    .collect();
                odo.push(pts)?
            } else {
                odo.push(scan.xyz())?
            };
            let dt = t0.elapsed().as_secs_f64();
            if let Some(step) = step {
                pairs_time += dt;
                let (t, r) = relative_error(&step.next_from_prev, &gt[i - 1]);
                st += t;
                sr += r.to_degrees();
                let d = step.next_from_prev.rotation * gt[i - 1].rotation.inverse();
                let (_, _, dyaw) = d.euler_angles();
                yaw_bias_deg += dyaw.to_degrees();
                n += 1;
                let info = match &step.estimate {
                    Ok(reg) => format!(
                        "it {} inl {} rmse {:.3} ratio {:.2e} deg {:?}",
                        reg.iterations,
                        reg.inliers,
                        reg.rmse_m,
                        reg.eigenvalue_ratio.unwrap_or(0.0),
                        reg.degeneracy.as_ref().map(|d| d.directions)
                    ),
                    Err(e) => e.to_string(),
                };
                println!(
                    "{id} {i}: t {:.1} cm r {:.3} deg  sigma {:.3}  {:.0} ms  {info}",
                    t * 100.0,
                    r.to_degrees(),
                    odo.sigma_m(),
                    dt * 1e3
                );
            }
        }
    }
    println!(
        "mean t {:.2} cm  mean r {:.3} deg  mean signed yaw error {:+.4} deg  over {n} pairs, {:.1} pairs/s",
        st / n as f64 * 100.0,
        sr / n as f64,
        yaw_bias_deg / n as f64,
        n as f64 / pairs_time
    );
    Ok(())
}
