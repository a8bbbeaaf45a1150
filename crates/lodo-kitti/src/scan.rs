use std::path::Path;

use crate::fsutil::write_atomic;
use crate::{KittiError, Result};

/// One LiDAR scan: points `[x, y, z, reflectance]` in the LiDAR frame (metres; reflectance in [0, 1]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scan {
    /// The finite points of the file, in file order.
    pub points: Vec<[f32; 4]>,
    /// How many points of the file had a non-finite coordinate and were dropped.
    pub dropped_non_finite: usize,
}

impl Scan {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }
    /// True when the scan has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
    /// The coordinates only.
    pub fn xyz(&self) -> impl ExactSizeIterator<Item = [f32; 3]> + '_ {
        self.points.iter().map(|p| [p[0], p[1], p[2]])
    }

    /// Raise every point's elevation by `offset_rad` about the sensor (range and azimuth unchanged): the
    /// correction of the HDL-64E intrinsic calibration error in KITTI's odometry scans, whose points lie about
    /// [`KITTI_VERTICAL_OFFSET_DEG`] too low (Deschaud, IMLS-SLAM, ICRA 2018; KISS-ICP applies the same value to
    /// KITTI). Points on the sensor's vertical axis are left as they are. Never for simulated scans: they have
    /// no such error.
    pub fn correct_vertical_angle(&mut self, offset_rad: f64) {
        let (sin, cos) = offset_rad.sin_cos();
        for p in &mut self.points {
            let (x, y, z) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let horizontal = x.hypot(y);
            if horizontal <= f64::EPSILON {
                continue;
            }
            // Rotate (horizontal, z) in the point's vertical plane: elevation + offset.
            let (h, z) = (horizontal * cos - z * sin, horizontal * sin + z * cos);
            let k = h / horizontal;
            *p = [(x * k) as f32, (y * k) as f32, z as f32, p[3]];
        }
    }
}

/// The elevation error of KITTI's HDL-64E scans, degrees: their points lie this much too low
/// ([`Scan::correct_vertical_angle`]).
pub const KITTI_VERTICAL_OFFSET_DEG: f64 = 0.205;

/// Read a KITTI `.bin` scan.
pub fn read_scan(path: &Path) -> Result<Scan> {
    let mut scan = Scan::default();
    read_scan_into(path, &mut scan)?;
    Ok(scan)
}

/// Read a KITTI `.bin` scan into `scan`, reusing its allocation (for loops over long sequences).
pub fn read_scan_into(path: &Path, scan: &mut Scan) -> Result<()> {
    let bytes = std::fs::read(path).map_err(|e| KittiError::io(path, e))?;
    if bytes.len() % 16 != 0 {
        return Err(KittiError::ScanSize { path: path.to_path_buf(), len_bytes: bytes.len() as u64 });
    }
    scan.points.clear();
    scan.points.reserve(bytes.len() / 16);
    scan.dropped_non_finite = 0;
    for chunk in bytes.chunks_exact(16) {
        let mut p = [0f32; 4];
        for (v, b) in p.iter_mut().zip(chunk.chunks_exact(4)) {
            *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
        if p.iter().all(|v| v.is_finite()) {
            scan.points.push(p);
        } else {
            scan.dropped_non_finite += 1;
        }
    }
    Ok(())
}

/// Write points as a KITTI `.bin` scan, atomically.
pub fn write_scan(path: &Path, points: &[[f32; 4]]) -> Result<()> {
    let mut bytes = Vec::with_capacity(points.len() * 16);
    for p in points {
        for v in p {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    write_atomic(path, &bytes)
}

/// Read a SemanticKITTI `.label` file: one u32 per point, class id in the lower 16 bits, instance id in the upper.
/// `expected_points`, when given, must match the label count.
pub fn read_labels(path: &Path, expected_points: Option<usize>) -> Result<Vec<u32>> {
    let bytes = std::fs::read(path).map_err(|e| KittiError::io(path, e))?;
    if bytes.len() % 4 != 0 {
        return Err(KittiError::Labels {
            path: path.to_path_buf(),
            message: format!("{} bytes is not a multiple of 4 (one u32 per point)", bytes.len()),
        });
    }
    let labels: Vec<u32> =
        bytes.chunks_exact(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    if let Some(n) = expected_points
        && n != labels.len()
    {
        return Err(KittiError::Labels {
            path: path.to_path_buf(),
            message: format!("{} labels for a scan of {n} points", labels.len()),
        });
    }
    Ok(labels)
}

/// Write SemanticKITTI labels, atomically.
pub fn write_labels(path: &Path, labels: &[u32]) -> Result<()> {
    let bytes: Vec<u8> = labels.iter().flat_map(|l| l.to_le_bytes()).collect();
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn elevation_deg(p: &[f32; 4]) -> f64 {
        f64::from(p[2]).atan2(f64::from(p[0]).hypot(f64::from(p[1]))).to_degrees()
    }

    /// The correction adds the offset to every elevation, keeps range and azimuth, and leaves points on the
    /// vertical axis (no azimuth) alone.
    #[test]
    fn vertical_correction_raises_elevation_only() {
        let points = vec![
            [10.0, 0.0, 0.0, 0.5],
            [-3.0, 4.0, -1.7, 0.1],
            [20.0, -35.0, 2.0, 0.9],
            [0.0, 0.0, 2.0, 0.3],
        ];
        let mut scan = Scan { points: points.clone(), dropped_non_finite: 0 };
        scan.correct_vertical_angle(KITTI_VERTICAL_OFFSET_DEG.to_radians());
        for (a, b) in points.iter().zip(&scan.points).take(3) {
            let range = |p: &[f32; 4]| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!((range(a) - range(b)).abs() < 1e-4, "{a:?} -> {b:?}");
            let azimuth = |p: &[f32; 4]| f64::from(p[1]).atan2(f64::from(p[0]));
            assert!((azimuth(a) - azimuth(b)).abs() < 1e-6, "{a:?} -> {b:?}");
            let d = elevation_deg(b) - elevation_deg(a);
            assert!((d - KITTI_VERTICAL_OFFSET_DEG).abs() < 1e-4, "{a:?} -> {b:?}: {d}°");
            assert_eq!(a[3], b[3]);
        }
        assert_eq!(scan.points[3], points[3]);
    }
}
