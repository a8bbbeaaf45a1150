//! Ground segmentation on the range image, O(H·W), after Bogoslavskyi & Stachniss ("Fast range image-based
//! segmentation of sparse 3D laser scans for online operation", IROS 2016 / 2017).
//!
//! Per column, walk the valid pixels from the bottom row (steepest laser, nearest ground) upward. The lowest point
//! starts the ground if it lies below [`GroundConfig::start_below_z_m`]; each following point is ground while the
//! segment from it to a ground point below has an inclination `atan2(|Δz|, ‖Δ(x, y)‖)` w.r.t. the horizontal plane
//! under [`GroundConfig::max_slope_deg`], and it is at most [`GroundConfig::max_row_gap`] rows above the last ground
//! point. The first steep segment (a curb, a car, a wall) ends the ground of the column: everything above is not
//! ground.
//!
//! Range noise: adjacent rings meet near ground only ~0.1 m apart horizontally, so 2 cm of range noise alone tilts
//! that segment by ~10°. The reference ground point is therefore the nearest one below that is at least
//! [`GroundConfig::min_baseline_m`] away horizontally (the lowest one while none is), and the horizontal run is taken
//! as at least that baseline. A wall still fails within a few rows: its points stack up with no horizontal run, so
//! their height above the reference grows while the baseline does not.
//!
//! Near-ground band: the slope pass misses near-field road where a column's run never started or stopped early
//! (the car body's shadow, a gap of void rows, a curb), and low structures (curbs, verges) that are as static from
//! frame to frame as the road. Every valid point within [`GroundConfig::near_range_m`] horizontally and less than
//! [`GroundConfig::near_band_m`] above the mean height of the slope-segmented ground is therefore ground too.

use crate::{RangeError, RangeImage, VOID};

/// Parameters of [`segment_ground`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundConfig {
    /// Largest inclination of a ground segment w.r.t. the horizontal, degrees. Default 10° (roads have < 6° slope,
    /// plus margin for range noise between adjacent rings; curbs, cars and walls are far steeper).
    pub max_slope_deg: f32,
    /// The lowest valid point of a column starts the ground only below this height in the LiDAR frame, metres.
    /// Default −1.0 m (KITTI's HDL-64E is mounted 1.73 m above the road), so a column that starts on a car roof or
    /// a wall next to the sensor has no ground.
    pub start_below_z_m: f32,
    /// Largest row distance between two consecutive valid points of one ground run. Default 3: more void rows than
    /// that between two returns and the column's ground ends (nothing is known about the gap).
    pub max_row_gap: usize,
    /// Shortest horizontal run over which a slope is measured, metres. Default 0.5 m (≈ 4 ring spacings near the
    /// car; a 2 cm range error then tilts the segment by 2°, not 10°).
    pub min_baseline_m: f32,
    /// Near-ground band, metres: after the slope pass, every valid point within [`Self::near_range_m`]
    /// (horizontally) lying less than this above the mean height of the slope-segmented ground is ground too.
    /// Default 0.2 m: road markings, curbs, verges and the road itself where the slope pass stopped early (body
    /// shadow, a gap, a noisy ring) look the same in every frame, like the road, and match in place. 0 turns it off.
    pub near_band_m: f32,
    /// Horizontal range of the near-ground band, metres. Default 15 m: farther away a few centimetres of road
    /// slope or sensor pitch already exceed the band.
    pub near_range_m: f32,
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self {
            max_slope_deg: 10.0,
            start_below_z_m: -1.0,
            max_row_gap: 3,
            min_baseline_m: 0.5,
            near_band_m: 0.2,
            near_range_m: 15.0,
        }
    }
}

impl GroundConfig {
    /// Check the parameters (slope in (0°, 90°), row gap ≥ 1, height finite).
    pub fn validate(&self) -> Result<(), RangeError> {
        if !(self.max_slope_deg > 0.0 && self.max_slope_deg < 90.0) {
            return Err(RangeError::InvalidConfig(format!("ground max_slope_deg {}", self.max_slope_deg)));
        }
        if self.max_row_gap == 0 || !self.start_below_z_m.is_finite() || !(self.min_baseline_m >= 0.0) {
            return Err(RangeError::InvalidConfig(format!(
                "ground max_row_gap {} / start_below_z_m {} / min_baseline_m {}",
                self.max_row_gap, self.start_below_z_m, self.min_baseline_m
            )));
        }
        let finite_non_negative = |x: f32| x.is_finite() && x >= 0.0;
        if !finite_non_negative(self.near_band_m) || !finite_non_negative(self.near_range_m) {
            return Err(RangeError::InvalidConfig(format!(
                "ground near_band_m {} / near_range_m {}",
                self.near_band_m, self.near_range_m
            )));
        }
        Ok(())
    }
}

/// Label the ground pixels of `image` (projected from `points`): `out[k] = 1` on ground, `0` elsewhere (void pixels
/// are never ground). `out` is resized to `height × width` and reused. Returns the number of ground pixels (slope
/// pass and near-ground band together).
/// Cost O(H·W) plus the backward search for the reference point, which stops after a few ground points on real
/// ground (the horizontal distance grows with every ring).
/// Errors if `config` is invalid or `image` names a point index outside `points`.
pub fn segment_ground(
    image: &RangeImage,
    points: &[[f32; 4]],
    config: &GroundConfig,
    out: &mut Vec<u8>,
) -> Result<usize, RangeError> {
    config.validate()?;
    let (h, w) = (image.height(), image.width());
    out.clear();
    out.resize(h * w, 0);
    let tan_max = config.max_slope_deg.to_radians().tan();
    let mut n_ground = 0usize;
    let mut sum_z = 0f64;
    let b2 = config.min_baseline_m * config.min_baseline_m;
    // The ground points of the current column, bottom first.
    let mut run: Vec<[f32; 3]> = Vec::with_capacity(h);
    for col in 0..w {
        run.clear();
        // Row of the last ground point of this column.
        let mut last: Option<usize> = None;
        for row in (0..h).rev() {
            let k = row * w + col;
            let i = image.index[k];
            if i == VOID {
                if last.is_some_and(|r| r - row > config.max_row_gap) {
                    break;
                }
                continue;
            }
            let p = points.get(i as usize).ok_or_else(|| {
                RangeError::InvalidConfig(format!(
                    "pixel {k} names point {i} of a {}-point scan",
                    points.len()
                ))
            })?;
            let p = [p[0], p[1], p[2]];
            let d2 = |q: &[f32; 3]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            let ground = match run.first() {
                None => p[2] < config.start_below_z_m,
                Some(&lowest) => {
                    let q = run.iter().rev().find(|q| d2(q) >= b2).copied().unwrap_or(lowest);
                    let dz = (p[2] - q[2]).abs();
                    dz <= tan_max * d2(&q).sqrt().max(config.min_baseline_m)
                }
            };
            if !ground {
                break;
            }
            out[k] = 1;
            n_ground += 1;
            sum_z += f64::from(p[2]);
            run.push(p);
            last = Some(row);
        }
    }
    if config.near_band_m > 0.0 && n_ground > 0 {
        // The near-ground band around the mean height of the slope-segmented ground (the road level).
        let z_max = (sum_z / n_ground as f64) as f32 + config.near_band_m;
        let r2_max = config.near_range_m * config.near_range_m;
        for (g, &i) in out.iter_mut().zip(&image.index) {
            if *g != 0 || i == VOID {
                continue;
            }
            // Indices were checked against `points` in the slope pass; `get` keeps it panic-free regardless.
            if let Some(p) = points.get(i as usize)
                && p[2] < z_max
                && p[0] * p[0] + p[1] * p[1] < r2_max
            {
                *g = 1;
                n_ground += 1;
            }
        }
    }
    Ok(n_ground)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RangeConfig;

    /// A flat road 1.73 m below the sensor, with a 2 m high wall 10 m ahead spanning 20° of azimuth around +x.
    fn scene() -> Vec<[f32; 4]> {
        let mut pts = Vec::new();
        for ring in 0..64 {
            let pitch = (2.0 - 26.9 * ring as f32 / 63.0).to_radians();
            for a in 0..2048 {
                let yaw = (a as f32 / 2048.0) * std::f32::consts::TAU - std::f32::consts::PI;
                let d = [pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin()];
                let mut t = f32::INFINITY;
                if d[2] < 0.0 {
                    t = -1.73 / d[2];
                }
                if yaw.abs() < 10f32.to_radians() && d[0] > 0.0 {
                    let tw = 10.0 / d[0];
                    let z = tw * d[2];
                    if z > -1.73 && z < 0.27 && tw < t {
                        t = tw;
                    }
                }
                if t.is_finite() && t < 100.0 {
                    pts.push([t * d[0], t * d[1], t * d[2], 0.0]);
                }
            }
        }
        pts
    }

    #[test]
    fn road_is_ground_wall_is_not() {
        let pts = scene();
        let mut img = RangeImage::new(RangeConfig::default()).unwrap();
        img.project(&pts).unwrap();
        let mut g = Vec::new();
        let n = segment_ground(&img, &pts, &GroundConfig::default(), &mut g).unwrap();
        assert!(n > 0);
        let (mut road, mut road_ground, mut wall, mut wall_ground) = (0, 0, 0, 0);
        for (&gk, &i) in g.iter().zip(&img.index) {
            if i == VOID {
                assert_eq!(gk, 0);
                continue;
            }
            let p = pts[i as usize];
            if p[2] < -1.72 {
                road += 1;
                road_ground += gk as usize;
            } else if p[2] > -1.5 {
                // The wall's foot (within ~20 cm of the road) is ambiguous at the ring spacing; above it is not.
                wall += 1;
                wall_ground += gk as usize;
            }
        }
        assert!(wall > 100 && road > 1000);
        assert_eq!(wall_ground, 0, "wall pixels labelled ground");
        assert!(road_ground as f64 > 0.95 * road as f64, "{road_ground} of {road} road pixels");
    }

    #[test]
    fn near_ground_band_takes_a_low_curb() {
        // The road scene plus a 12 cm high, 1 m deep kerb block 6–7 m to the left: the slope pass stops at its
        // face (steep), the band takes it; without the band it is not ground.
        let mut pts = scene();
        for ring in 0..64 {
            let pitch = (2.0 - 26.9 * ring as f32 / 63.0).to_radians();
            for a in 0..2048 {
                let yaw = (a as f32 / 2048.0) * std::f32::consts::TAU - std::f32::consts::PI;
                let d = [pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin()];
                // Top face of the block: y in [6, 7], |x| < 3, z = −1.61.
                if d[2] < 0.0 {
                    let t = -1.61 / d[2];
                    let (x, y) = (t * d[0], t * d[1]);
                    if (6.0..7.0).contains(&y) && x.abs() < 3.0 {
                        pts.push([x, y, -1.61, 0.0]);
                    }
                }
            }
        }
        let mut img = RangeImage::new(RangeConfig::default()).unwrap();
        img.project(&pts).unwrap();
        let kerb_ground = |cfg: &GroundConfig| {
            let mut g = Vec::new();
            segment_ground(&img, &pts, cfg, &mut g).unwrap();
            let (mut n, mut k) = (0, 0);
            for (&gk, &i) in g.iter().zip(&img.index) {
                if i != VOID && (pts[i as usize][2] + 1.61).abs() < 1e-3 {
                    n += 1;
                    k += usize::from(gk);
                }
            }
            (k, n)
        };
        let (k_on, n) = kerb_ground(&GroundConfig::default());
        assert!(n > 50, "{n} kerb pixels");
        assert!(k_on as f64 > 0.9 * n as f64, "band: {k_on} of {n} kerb pixels ground");
        let (k_off, _) = kerb_ground(&GroundConfig { near_band_m: 0.0, ..Default::default() });
        assert!(k_off < k_on, "without the band {k_off}, with {k_on}");
        assert!(GroundConfig { near_band_m: -1.0, ..Default::default() }.validate().is_err());
    }

    #[test]
    fn bad_config_and_bad_index_are_errors() {
        let img = RangeImage::new(RangeConfig::default()).unwrap();
        let mut g = Vec::new();
        let bad = GroundConfig { max_slope_deg: 0.0, ..Default::default() };
        assert!(segment_ground(&img, &[], &bad, &mut g).is_err());
        let mut img = img;
        img.project(&[[5.0, 0.0, -1.73, 0.0]]).unwrap();
        assert!(segment_ground(&img, &[], &GroundConfig::default(), &mut g).is_err());
        assert_eq!(segment_ground(&img, &[[5.0, 0.0, -1.73, 0.0]], &GroundConfig::default(), &mut g), Ok(1));
    }
}
