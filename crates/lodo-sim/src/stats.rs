//! Realism statistics of a scan, computed the same way for simulated and real scans (no labels needed), so the
//! two can be compared in `docs/simulation.md`.
//!
//! The range image here is a deliberately simple spherical projection (KITTI's vertical field of view, nearest
//! point per pixel); the pipeline's projection lives in `lodo-range`, which this crate must not depend on.

/// Upper limit of bins of [`ScanStats::range_hist`], in metres (the last bin is open-ended).
pub const RANGE_BIN_EDGES_M: [f64; 6] = [5.0, 10.0, 20.0, 40.0, 60.0, 80.0];

/// Vertical field of view of the simple projection: top edge, degrees (KITTI HDL-64E).
pub const FOV_UP_DEG: f64 = 2.0;
/// Vertical field of view of the simple projection: bottom edge, degrees.
pub const FOV_DOWN_DEG: f64 = -24.9;

/// A 2-D grid of ranges (0 = void), row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeImage {
    /// Rows (64 for the paper).
    pub height: usize,
    /// Columns (1024 for the paper).
    pub width: usize,
    /// Range per pixel in metres; 0 where no point fell.
    pub range_m: Vec<f32>,
}

impl RangeImage {
    /// Project points: row from elevation over [`FOV_DOWN_DEG`, `FOV_UP_DEG`], column from `atan2(y, x)` over the
    /// full circle (column 0 looks backwards, the image centre looks forward); the nearest point wins.
    pub fn project(points: &[[f32; 4]], height: usize, width: usize) -> Self {
        let mut range_m = vec![0f32; height * width];
        let up = FOV_UP_DEG.to_radians();
        let fov = (FOV_UP_DEG - FOV_DOWN_DEG).to_radians();
        for p in points {
            let (x, y, z) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let r = (x * x + y * y + z * z).sqrt();
            if r < 1e-3 {
                continue;
            }
            let elev = (z / r).asin();
            let v = (up - elev) / fov * height as f64;
            let u = 0.5 * (1.0 - y.atan2(x) / std::f64::consts::PI) * width as f64;
            if !(0.0..height as f64).contains(&v) {
                continue;
            }
            let row = v as usize;
            let col = (u as usize).min(width - 1);
            let px = &mut range_m[row * width + col];
            if *px == 0.0 || (r as f32) < *px {
                *px = r as f32;
            }
        }
        Self { height, width, range_m }
    }

    /// Share of pixels holding a point.
    pub fn fill_ratio(&self) -> f64 {
        let n = self.range_m.iter().filter(|r| **r > 0.0).count();
        n as f64 / self.range_m.len().max(1) as f64
    }
}

/// The figures compared between simulated and real scans.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanStats {
    /// Number of points.
    pub points: usize,
    /// Share of points per range bin (edges [`RANGE_BIN_EDGES_M`], last bin open), sums to 1.
    pub range_hist: [f64; 7],
    /// Mean range in metres.
    pub mean_range_m: f64,
    /// Share of points classified as ground by [`ground_mask`].
    pub ground_share: f64,
    /// Fill ratio of the 64×1024 range image ([`RangeImage::fill_ratio`]).
    pub fill_ratio_64x1024: f64,
    /// Mean reflectance.
    pub mean_reflectance: f64,
    /// Share of points with reflectance exactly 0 (KITTI has many).
    pub zero_reflectance_share: f64,
}

/// Label-free ground classification, identical for real and simulated scans: points in 1 m × 1 m cells (within
/// 60 m) are ground when they lie within 0.2 m of the lowest point of their cell, that lowest point is at least 1 m
/// below the sensor, and the cell's lowest point is within 0.5 m of the lowest points of the neighbouring cells
/// (which rejects car roofs and walls standing on nothing lower).
pub fn ground_mask(points: &[[f32; 4]]) -> Vec<bool> {
    const CELL_M: f64 = 1.0;
    const REACH_M: f64 = 60.0;
    let n_side = (2.0 * REACH_M / CELL_M) as usize;
    let mut min_z = vec![f32::INFINITY; n_side * n_side];
    let cell = |p: &[f32; 4]| -> Option<usize> {
        let cx = ((f64::from(p[0]) + REACH_M) / CELL_M).floor();
        let cy = ((f64::from(p[1]) + REACH_M) / CELL_M).floor();
        if cx < 0.0 || cy < 0.0 || cx >= n_side as f64 || cy >= n_side as f64 {
            return None;
        }
        Some(cy as usize * n_side + cx as usize)
    };
    for p in points {
        if let Some(c) = cell(p) {
            min_z[c] = min_z[c].min(p[2]);
        }
    }
    // A cell's floor is its own minimum unless a neighbour's is much lower (then it is an object, not ground).
    let mut floor = vec![f32::INFINITY; n_side * n_side];
    for cy in 0..n_side {
        for cx in 0..n_side {
            let own = min_z[cy * n_side + cx];
            if !own.is_finite() {
                continue;
            }
            let mut lowest_nb = own;
            for dy in -2i64..=2 {
                for dx in -2i64..=2 {
                    let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                    if x < 0 || y < 0 || x >= n_side as i64 || y >= n_side as i64 {
                        continue;
                    }
                    lowest_nb = lowest_nb.min(min_z[y as usize * n_side + x as usize]);
                }
            }
            if own - lowest_nb < 0.5 && own < -1.0 {
                floor[cy * n_side + cx] = own;
            }
        }
    }
    points.iter().map(|p| cell(p).is_some_and(|c| floor[c].is_finite() && p[2] - floor[c] < 0.2)).collect()
}

impl ScanStats {
    /// Compute the statistics of one scan.
    pub fn of(points: &[[f32; 4]]) -> Self {
        let mut hist = [0f64; 7];
        let mut sum_r = 0.0;
        let mut sum_refl = 0.0;
        let mut zero_refl = 0usize;
        for p in points {
            let r = (f64::from(p[0]).powi(2) + f64::from(p[1]).powi(2) + f64::from(p[2]).powi(2)).sqrt();
            sum_r += r;
            let bin = RANGE_BIN_EDGES_M.iter().position(|&e| r < e).unwrap_or(RANGE_BIN_EDGES_M.len());
            hist[bin] += 1.0;
            sum_refl += f64::from(p[3]);
            if p[3] == 0.0 {
                zero_refl += 1;
            }
        }
        let n = points.len().max(1) as f64;
        for h in &mut hist {
            *h /= n;
        }
        let ground = ground_mask(points).iter().filter(|g| **g).count();
        Self {
            points: points.len(),
            range_hist: hist,
            mean_range_m: sum_r / n,
            ground_share: ground as f64 / n,
            fill_ratio_64x1024: RangeImage::project(points, 64, 1024).fill_ratio(),
            mean_reflectance: sum_refl / n,
            zero_reflectance_share: zero_refl as f64 / n,
        }
    }

    /// Mean, min and max of each figure over many scans (for the comparison table).
    pub fn summarize(all: &[ScanStats]) -> Option<StatsSummary> {
        if all.is_empty() {
            return None;
        }
        let field = |f: &dyn Fn(&ScanStats) -> f64| -> [f64; 3] {
            let vals: Vec<f64> = all.iter().map(f).collect();
            let mean = vals.iter().sum::<f64>() / vals.len() as f64;
            let min = vals.iter().copied().fold(f64::INFINITY, f64::min);
            let max = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            [mean, min, max]
        };
        let mut range_hist = [[0.0; 3]; 7];
        for (b, h) in range_hist.iter_mut().enumerate() {
            *h = field(&|s| s.range_hist[b]);
        }
        Some(StatsSummary {
            scans: all.len(),
            points: field(&|s| s.points as f64),
            range_hist,
            mean_range_m: field(&|s| s.mean_range_m),
            ground_share: field(&|s| s.ground_share),
            fill_ratio_64x1024: field(&|s| s.fill_ratio_64x1024),
            mean_reflectance: field(&|s| s.mean_reflectance),
            zero_reflectance_share: field(&|s| s.zero_reflectance_share),
        })
    }
}

/// [mean, min, max] of each [`ScanStats`] figure over a set of scans.
#[derive(Debug, Clone, PartialEq)]
pub struct StatsSummary {
    /// Number of scans summarised.
    pub scans: usize,
    /// Points per scan.
    pub points: [f64; 3],
    /// Range histogram shares.
    pub range_hist: [[f64; 3]; 7],
    /// Mean range.
    pub mean_range_m: [f64; 3],
    /// Ground share.
    pub ground_share: [f64; 3],
    /// Fill ratio of 64×1024.
    pub fill_ratio_64x1024: [f64; 3],
    /// Mean reflectance.
    pub mean_reflectance: [f64; 3],
    /// Share of zero-reflectance points.
    pub zero_reflectance_share: [f64; 3],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_ground_is_ground_and_a_wall_is_not() {
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                pts.push([i as f32 * 0.5 - 10.0, j as f32 * 0.5 - 10.0, -1.73, 0.3]);
            }
        }
        let n_ground = pts.len();
        for k in 0..50 {
            pts.push([5.0, 2.0, -1.5 + k as f32 * 0.05, 0.3]); // a pole on the ground
        }
        let g = ground_mask(&pts);
        assert!(g[..n_ground].iter().all(|x| *x));
        assert!(g[n_ground + 10..].iter().all(|x| !*x));
        let s = ScanStats::of(&pts);
        assert_eq!(s.points, pts.len());
        assert!((s.range_hist.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        assert!(s.fill_ratio_64x1024 > 0.0 && s.fill_ratio_64x1024 < 1.0);
    }

    #[test]
    fn projection_keeps_nearest() {
        let pts = [[10.0, 0.0, -0.5, 0.0], [5.0, 0.0, -0.25, 0.0]];
        let img = RangeImage::project(&pts, 64, 1024);
        let nonzero: Vec<f32> = img.range_m.iter().copied().filter(|r| *r > 0.0).collect();
        assert_eq!(nonzero.len(), 1);
        assert!((nonzero[0] - 5.006_246).abs() < 1e-3);
    }
}
