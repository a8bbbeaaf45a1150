//! Spherical projection of a LiDAR scan into a range image, and back-projection of pixels to 3D.
//!
//! A scan (`&[[f32; 4]]`: x, y, z in the LiDAR frame, reflectance — the layout of `lodo_kitti::Scan::points`) becomes
//! an `H × W` image (default 64 × 1024, the KITTI HDL-64E) whose pixel holds the range of the *nearest* point that
//! falls into it and the index of that point in the scan, so every valid pixel maps back to a real 3D point exactly.
//!
//! Geometry (the convention of RangeNet++, with the paper's half-circle `arcsin` replaced by `atan2`):
//! - azimuth `yaw = atan2(y, x)` ∈ (−π, π]; column `u = floor(0.5 · (1 − yaw/π) · W)` (mod W), so column 0 looks
//!   backwards (yaw ≈ +π), column W/2 looks forward along +x, and yaw decreases (turns right) as u grows;
//! - elevation `pitch = asin(z / r)`; row `v = floor((fov_up − pitch) / (fov_up − fov_down) · H)`, row 0 at the top.
//!   The vertical field of view is a sensor parameter ([`RangeConfig`]), never the scan's own extremes; points outside
//!   it are dropped and counted, not clamped onto the border rows.
//! - [`RangeConfig::pixel_ray`] / [`RangeConfig::back_project`] invert this at the pixel centre.
//! - [`Sensor`]: LiDAR models as data (HDL-64E, VLP-16, VLP-32C, HDL-32E, OS1-64, OS1-128) and their range images
//!   ([`Sensor::range_config`]); [`RangeImage::check_fit`] refuses a scan from another sensor
//!   ([`RangeError::ScanDoesNotFit`]). [`Sensor::fit_from_scans`] fits a model to the scans themselves (its ring
//!   elevations, or uniform rows over its field of view where the rings are not separable; `--sensor auto`).
//! - [`segment_ground`] labels ground pixels (per-column slope propagation, O(H·W), plus a near-ground height band).
//!
//! Architecture invariant: no OpenCV, no libtorch, no other lodo crate (not even `lodo-kitti`): downstream crates
//! reuse the projection alone.
//!
//! A scan in, a range image out, and back to the point:
//!
//! ```
//! # fn main() -> Result<(), lodo_range::RangeError> {
//! use lodo_range::{RangeConfig, RangeImage};
//! // A ring of points 10 m around the sensor at the horizon, one per degree.
//! let points: Vec<[f32; 4]> = (0..360)
//!     .map(|deg| {
//!         let yaw = (deg as f32).to_radians();
//!         [10.0 * yaw.cos(), 10.0 * yaw.sin(), 0.0, 0.5]
//!     })
//!     .collect();
//! let mut image = RangeImage::new(RangeConfig::default())?;
//! let stats = image.project(&points)?;
//! assert_eq!((image.height(), image.width()), (64, 1024));
//! assert_eq!(stats.n_valid_pixels, 360);
//! // The point straight ahead (+x) lands in the middle column, in the row of elevation 0.
//! assert_eq!(image.range_at(6, 512), Some(10.0));
//! assert_eq!(image.index_at(6, 512), Some(0));
//! # Ok(()) }
//! ```
// `!(x > y)` is deliberate throughout: it is also true for NaN, which must be rejected.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::f32::consts::PI;

/// The README's example, compiled and run as a doctest.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;

mod autofit;
pub mod fastmath;
mod fit;
mod ground;
pub mod profile;
mod sensor;
pub use autofit::{AutoFitConfig, FitFailure, FittedSensor, RowLayout};
use fastmath::{floor_small, small_to_u32};
pub use fit::{Misfit, ScanFit};
pub use ground::{GroundConfig, segment_ground};
pub use profile::{TiltWave, circular_shifts, tilt_wave};
pub use sensor::Sensor;

/// Index value of a void pixel in [`RangeImage::index`].
pub const VOID: u32 = u32::MAX;

/// Errors of this crate.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RangeError {
    /// A configuration that cannot describe a sensor.
    #[error("invalid range-image config: {0}")]
    InvalidConfig(String),
    /// A scan with more points than a `u32` index can name.
    #[error("scan has {0} points; at most u32::MAX - 1 can be indexed")]
    TooManyPoints(usize),
    /// A sensor name [`Sensor::by_name`] does not know.
    #[error("unknown sensor {name:?} (known: {known})")]
    UnknownSensor {
        /// The name asked for.
        name: String,
        /// The names it knows, comma-separated.
        known: String,
    },
    /// A scan that the configured sensor cannot have recorded ([`RangeImage::check_fit`]): projecting it would give
    /// a silently bad image.
    #[error(
        "the scan does not fit the range image ({height} rows, vertical fov {fov_down_deg:.2}…{fov_up_deg:.2}°): {misfit}"
    )]
    ScanDoesNotFit {
        /// Image rows.
        height: usize,
        /// Lower edge of the field of view, degrees.
        fov_down_deg: f32,
        /// Upper edge of the field of view, degrees.
        fov_up_deg: f32,
        /// What is wrong.
        misfit: Misfit,
    },
    /// No sensor model could be fitted to the scans ([`Sensor::fit_from_scans`]).
    #[error("cannot fit a sensor model to the scans: {0}")]
    CannotFitSensor(FitFailure),
}

/// Sensor and image parameters of the spherical projection. Defaults: KITTI's Velodyne HDL-64E.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeConfig {
    /// Image rows (laser rings). Default 64.
    pub height: usize,
    /// Image columns (azimuth bins over 360°). Default 1024.
    pub width: usize,
    /// Upper edge of the vertical field of view, degrees. Default +3.0 (HDL-64E spec +2.0°, plus margin, as in
    /// RangeNet++).
    pub fov_up_deg: f32,
    /// Lower edge of the vertical field of view, degrees. Default −25.0 (HDL-64E spec −24.9°).
    pub fov_down_deg: f32,
    /// Points nearer than this are dropped (returns off the ego vehicle / sensor housing). Default 1.0 m.
    pub min_range_m: f32,
    /// Points farther than this are dropped. Default 120 m (HDL-64E spec).
    pub max_range_m: f32,
    /// Non-uniform rows: the elevation (degrees, top to bottom, one per row) at each row's centre; elevations
    /// between two centres map linearly between them, and the image edges stay `fov_up_deg` / `fov_down_deg`.
    /// `None` (the default): rows uniform over the field of view. See [`Sensor::range_config`].
    pub row_elevations_deg: Option<&'static [f32]>,
    /// The test [`RangeImage::check_fit`] applies (`None`, the default: none; the [`Sensor`] configs set it).
    pub fit: Option<ScanFit>,
}

impl Default for RangeConfig {
    fn default() -> Self {
        Self {
            height: 64,
            width: 1024,
            fov_up_deg: 3.0,
            fov_down_deg: -25.0,
            min_range_m: 1.0,
            max_range_m: 120.0,
            row_elevations_deg: None,
            fit: None,
        }
    }
}

impl RangeConfig {
    /// Check that the config describes a sensor (size 1..=[`MAX_SIDE`] each way and under 2^32 − 2 pixels,
    /// fov_up > fov_down, 0 ≤ min < max range).
    pub fn validate(&self) -> Result<(), RangeError> {
        // At most 2^22 columns/rows and fewer than 2^32 − 2 pixels: pixel numbers and codes fit a u32, and the
        // projection's float floor (exact below 2^23) stays exact.
        let too_big = self.height > MAX_SIDE
            || self.width > MAX_SIDE
            || (self.height as u64) * (self.width as u64) >= u64::from(CODE_OUT_OF_FOV);
        if self.height == 0 || self.width == 0 || too_big {
            return Err(RangeError::InvalidConfig(format!("image size {}x{}", self.height, self.width)));
        }
        if !(self.fov_up_deg > self.fov_down_deg) || self.fov_up_deg > 90.0 || self.fov_down_deg < -90.0 {
            return Err(RangeError::InvalidConfig(format!(
                "vertical fov [{}, {}] deg",
                self.fov_down_deg, self.fov_up_deg
            )));
        }
        if !(self.min_range_m >= 0.0 && self.max_range_m > self.min_range_m) {
            return Err(RangeError::InvalidConfig(format!(
                "range limits [{}, {}] m",
                self.min_range_m, self.max_range_m
            )));
        }
        if let Some(t) = self.row_elevations_deg {
            let inside = t.first().is_some_and(|&top| top < self.fov_up_deg)
                && t.last().is_some_and(|&bottom| bottom > self.fov_down_deg);
            if t.len() != self.height || !inside || !t.windows(2).all(|w| w[0] > w[1]) {
                return Err(RangeError::InvalidConfig(format!(
                    "row elevations: need {} strictly decreasing values inside the vertical fov, got {t:?}",
                    self.height
                )));
            }
        }
        Ok(())
    }

    /// Number of pixels, `height · width`.
    pub fn len(&self) -> usize {
        self.height * self.width
    }

    /// True when the image has no pixels (never for a validated config).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn fov_rad(&self) -> (f32, f32) {
        (self.fov_up_deg.to_radians(), self.fov_down_deg.to_radians())
    }

    /// Continuous image coordinates `(u, v)` (column, row; pixel `(c, r)` covers `[c, c+1) × [r, r+1)`) of a
    /// direction, and its range. `u` is in `[0, W)`; `v` may fall outside `[0, H)` for points outside the vertical
    /// field of view. `None` for the origin.
    pub fn image_coords(&self, x: f32, y: f32, z: f32) -> Option<(f32, f32, f32)> {
        let range = (x * x + y * y + z * z).sqrt();
        if !(range > 0.0) {
            return None;
        }
        let (up, down) = self.fov_rad();
        let yaw = fast_atan2(y, x);
        let pitch = fast_atan2(z, (x * x + y * y).sqrt());
        let mut u = 0.5 * (1.0 - yaw / PI) * self.width as f32;
        if u >= self.width as f32 {
            u -= self.width as f32;
        }
        if u < 0.0 {
            u += self.width as f32;
        }
        let v = match self.row_elevations_deg {
            None => (up - pitch) / (up - down) * self.height as f32,
            Some(t) => table_row(t, self.fov_up_deg, self.fov_down_deg, pitch.to_degrees()),
        };
        Some((u, v, range))
    }

    /// Azimuth (yaw, rad) and elevation (pitch, rad) of the ray through continuous image coordinates `(u, v)`.
    /// Pixel `(col, row)` has its centre at `(col + 0.5, row + 0.5)`.
    pub fn ray_angles(&self, u: f32, v: f32) -> (f32, f32) {
        let (up, down) = self.fov_rad();
        let yaw = PI * (1.0 - 2.0 * u / self.width as f32);
        let pitch = match self.row_elevations_deg {
            None => up - v / self.height as f32 * (up - down),
            Some(t) => table_pitch_deg(t, self.fov_up_deg, self.fov_down_deg, v).to_radians(),
        };
        (yaw, pitch)
    }

    /// Unit direction of the ray through the centre of pixel `(row, col)`.
    pub fn pixel_ray(&self, row: usize, col: usize) -> [f32; 3] {
        let (yaw, pitch) = self.ray_angles(col as f32 + 0.5, row as f32 + 0.5);
        [pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin()]
    }

    /// The 3D point (LiDAR frame) at `range_m` along the ray through the centre of pixel `(row, col)`.
    /// For a valid pixel, prefer the exact source point ([`RangeImage::index`]); this is for filled pixels and
    /// synthetic rays. Its angular error is at most half a pixel.
    pub fn back_project(&self, row: usize, col: usize, range_m: f32) -> [f32; 3] {
        let d = self.pixel_ray(row, col);
        [d[0] * range_m, d[1] * range_m, d[2] * range_m]
    }
}

/// Knot `j` (0..=n+1) of a row table's piecewise-linear map: `(v, elevation_deg)`: the top edge, the n row
/// centres, the bottom edge.
fn table_knot(t: &[f32], up: f32, down: f32, j: usize) -> (f32, f32) {
    if j == 0 {
        (0.0, up)
    } else if j > t.len() {
        (t.len() as f32, down)
    } else {
        (j as f32 - 0.5, t[j - 1])
    }
}

/// Continuous row `v` of elevation `pitch_deg` through a row table (see [`RangeConfig::row_elevations_deg`]);
/// outside `[0, n)` beyond the field of view (linearly extended from the edge rows).
fn table_row(t: &[f32], up: f32, down: f32, pitch_deg: f32) -> f32 {
    let n = t.len();
    // The last knot j with elevation >= pitch (knots decrease), clamped so the segment [j, j+1] exists.
    let above = t.partition_point(|&e| e >= pitch_deg); // knots 1..=above have e >= pitch
    let j = if pitch_deg > up { 0 } else { above.min(n) };
    let (v0, e0) = table_knot(t, up, down, j);
    let (v1, e1) = table_knot(t, up, down, j + 1);
    v0 + (e0 - pitch_deg) / (e0 - e1) * (v1 - v0)
}

/// Elevation (degrees) at continuous row `v` through a row table: the inverse of [`table_row`].
fn table_pitch_deg(t: &[f32], up: f32, down: f32, v: f32) -> f32 {
    let n = t.len();
    // Knot v's are 0, 0.5, 1.5, …, n − 0.5, n: segment j covers [v_j, v_{j+1}].
    let j = if v < 0.5 { 0 } else { ((v - 0.5).floor() as usize + 1).min(n) };
    let (v0, e0) = table_knot(t, up, down, j);
    let (v1, e1) = table_knot(t, up, down, j + 1);
    e0 + (v - v0) / (v1 - v0) * (e1 - e0)
}

/// `atan2(y, x)` by a degree-11 minimax polynomial: |error| < 1e-5 rad (a pixel of the default image is 6e-3 rad),
/// about 4× faster than `f32::atan2`, so projecting 120k points takes ~1–2 ms.
#[inline]
pub fn fast_atan2(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den, swap) = if ay > ax { (ax, ay, true) } else { (ay, ax, false) };
    if den == 0.0 {
        return if x.is_sign_negative() {
            if y.is_sign_negative() { -PI } else { PI }
        } else {
            0.0f32.copysign(y)
        };
    }
    let t = num / den;
    let t2 = t * t;
    let mut a = t
        * (0.999_977_26
            + t2 * (-0.332_623_47
                + t2 * (0.193_543_46 + t2 * (-0.116_432_87 + t2 * (0.052_653_32 + t2 * -0.011_721_2)))));
    if swap {
        a = std::f32::consts::FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 { -a } else { a }
}

thread_local! {
    /// [`RangeImage::project`]'s per-pixel keys, reused from call to call (no per-frame allocation once warm).
    static KEYS: std::cell::RefCell<Vec<u64>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Largest image height or width [`RangeConfig::validate`] accepts (2^22).
pub const MAX_SIDE: usize = 1 << 22;

/// Points per block of the vectorized pixel computation in [`RangeImage::project`].
const BLOCK: usize = 64;
/// Pixel code of a point with a range outside the limits (or non-finite coordinates).
const CODE_OUT_OF_RANGE: u32 = u32::MAX;
/// Pixel code of a point outside the vertical field of view.
const CODE_OUT_OF_FOV: u32 = u32::MAX - 1;

/// The constants of the projection, and a branch-free, vectorizable version of [`RangeConfig::image_coords`] plus
/// the range / field-of-view checks of [`RangeImage::project`] that produces bit-identical results.
struct Geometry {
    up: f32,
    fov: f32,
    w: f32,
    h: f32,
    wi: u32,
    min_r: f32,
    max_r: f32,
    /// Row table (non-uniform rows), with the field of view in degrees.
    table: Option<(&'static [f32], f32, f32)>,
}

impl Geometry {
    fn new(cfg: &RangeConfig) -> Self {
        let (up, down) = cfg.fov_rad();
        Self {
            up,
            fov: up - down,
            w: cfg.width as f32,
            h: cfg.height as f32,
            wi: cfg.width as u32,
            min_r: cfg.min_range_m,
            max_r: cfg.max_range_m,
            table: cfg.row_elevations_deg.map(|t| (t, cfg.fov_up_deg, cfg.fov_down_deg)),
        }
    }

    /// For each point of `block` (at most [`BLOCK`]), its row-major pixel number or a `CODE_*`, and its range.
    #[inline(never)]
    fn pixels(&self, block: &[[f32; 4]], code: &mut [u32; BLOCK], range: &mut [f32; BLOCK]) {
        let n = block.len().min(BLOCK);
        let (mut xs, mut ys, mut zs) = ([0f32; BLOCK], [0f32; BLOCK], [0f32; BLOCK]);
        for (l, p) in block.iter().take(n).enumerate() {
            xs[l] = p[0];
            ys[l] = p[1];
            zs[l] = p[2];
        }
        for l in 0..BLOCK {
            let (x, y, z) = (xs[l], ys[l], zs[l]);
            let rxy2 = x * x + y * y;
            let r = (rxy2 + z * z).sqrt();
            let yaw = atan2_branchless(y, x);
            let pitch = atan2_branchless(z, rxy2.sqrt());
            let mut u = 0.5 * (1.0 - yaw / PI) * self.w;
            u = if u >= self.w { u - self.w } else { u };
            u = if u < 0.0 { u + self.w } else { u };
            let v = (self.up - pitch) / self.fov * self.h;
            let in_range = r > 0.0 && r >= self.min_r && r <= self.max_r;
            let in_fov = v >= 0.0 && v < self.h;
            // Only used where the checks pass (u in [0, W), v in [0, H)), where this is `as usize` then `min`.
            let col = floor_small(u).min(self.w - 1.0);
            let row = floor_small(v).min(self.h - 1.0);
            let k = small_to_u32(row).wrapping_mul(self.wi).wrapping_add(small_to_u32(col));
            code[l] = if !in_range {
                CODE_OUT_OF_RANGE
            } else if !in_fov {
                CODE_OUT_OF_FOV
            } else {
                k
            };
            range[l] = r;
        }
        if let Some((t, up, down)) = self.table {
            // Non-uniform rows: the row through the table, for the points that passed the range check (the loop
            // above stays branch-free and vectorized for uniform rows).
            for l in 0..n {
                if code[l] == CODE_OUT_OF_RANGE {
                    continue;
                }
                let (x, y, z) = (xs[l], ys[l], zs[l]);
                let yaw = atan2_branchless(y, x);
                let pitch = atan2_branchless(z, (x * x + y * y).sqrt());
                let mut u = 0.5 * (1.0 - yaw / PI) * self.w;
                u = if u >= self.w { u - self.w } else { u };
                u = if u < 0.0 { u + self.w } else { u };
                let v = table_row(t, up, down, pitch.to_degrees());
                code[l] = if v >= 0.0 && v < self.h {
                    let col = floor_small(u).min(self.w - 1.0);
                    let row = floor_small(v).min(self.h - 1.0);
                    small_to_u32(row) * self.wi + small_to_u32(col)
                } else {
                    CODE_OUT_OF_FOV
                };
            }
        }
    }
}

/// [`fast_atan2`] without branches (same operations, same result bit for bit, selects instead of jumps), so loops
/// over it vectorize.
#[inline(always)]
fn atan2_branchless(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let num = if swap { ax } else { ay };
    let den = if swap { ay } else { ax };
    let t = num / den;
    let t2 = t * t;
    let mut a = t
        * (0.999_977_26
            + t2 * (-0.332_623_47
                + t2 * (0.193_543_46 + t2 * (-0.116_432_87 + t2 * (0.052_653_32 + t2 * -0.011_721_2)))));
    a = if swap { std::f32::consts::FRAC_PI_2 - a } else { a };
    a = if x < 0.0 { PI - a } else { a };
    a = if y < 0.0 { -a } else { a };
    // den == 0 means x = y = 0 (t is NaN): the special values of fast_atan2.
    let zero = (if x.is_sign_negative() { PI } else { 0.0 }).copysign(y);
    if den == 0.0 { zero } else { a }
}

/// What happened to the points of one scan during [`RangeImage::project`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ProjectStats {
    /// Points in the scan.
    pub n_points: usize,
    /// Points dropped for a range outside `[min_range_m, max_range_m]` (or non-finite coordinates).
    pub n_out_of_range: usize,
    /// Points dropped for an elevation outside the vertical field of view.
    pub n_out_of_fov: usize,
    /// Points that fell into a pixel already holding a nearer point.
    pub n_occluded: usize,
    /// Pixels that hold a point after projection.
    pub n_valid_pixels: usize,
}

impl ProjectStats {
    /// True when no pixel received a point (empty scan, or everything out of range / field of view).
    pub fn is_empty(&self) -> bool {
        self.n_valid_pixels == 0
    }
}

/// A range image: per pixel, the range of the nearest point (metres; `0.0` where void) and the index of that point
/// in the scan ([`VOID`] where void). Row-major, `height × width`.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeImage {
    config: RangeConfig,
    /// Range per pixel, metres; `0.0` on void pixels. Row-major.
    pub range_m: Vec<f32>,
    /// Source point index per pixel; [`VOID`] on void pixels. Row-major.
    pub index: Vec<u32>,
}

impl RangeImage {
    /// An all-void image for `config`.
    pub fn new(config: RangeConfig) -> Result<Self, RangeError> {
        config.validate()?;
        let n = config.len();
        Ok(Self { config, range_m: vec![0.0; n], index: vec![VOID; n] })
    }

    /// The projection parameters.
    pub fn config(&self) -> &RangeConfig {
        &self.config
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.config.height
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.config.width
    }

    /// Make every pixel void again (keeps the allocations).
    pub fn clear(&mut self) {
        self.range_m.fill(0.0);
        self.index.fill(VOID);
    }

    /// Project `points` (x, y, z, reflectance) into this image, replacing its content and reusing its buffers.
    /// Each pixel keeps its nearest point. Ties keep the lower index, so the result does not depend on point order
    /// beyond that.
    ///
    /// The pixel of every point is exactly the one [`RangeConfig::image_coords`] gives (same floating-point
    /// operations in the same order), computed branch-free over blocks of points so that the compiler vectorizes it,
    /// then scattered into the image with a branch-free nearest-point update.
    pub fn project(&mut self, points: &[[f32; 4]]) -> Result<ProjectStats, RangeError> {
        if points.len() >= VOID as usize {
            return Err(RangeError::TooManyPoints(points.len()));
        }
        let cfg = self.config;
        let mut stats = ProjectStats { n_points: points.len(), ..Default::default() };
        let geo = Geometry::new(&cfg);
        let n_pixels = self.range_m.len();
        KEYS.with(|keys| {
            let mut fresh = Vec::new();
            let mut borrowed = keys.try_borrow_mut();
            // Re-entrance is impossible here; a fresh buffer keeps it correct anyway.
            let keys: &mut Vec<u64> = match borrowed.as_deref_mut() {
                Ok(k) => k,
                Err(_) => &mut fresh,
            };
            // Per pixel the key `range bits << 32 | point index`: ranges are positive, so their bits order like
            // the ranges, and the smallest key is the nearest point, the lower index among equal ranges (as when
            // a strictly nearer point replaces the pixel's point in index order). u64::MAX = void.
            keys.clear();
            keys.resize(n_pixels, u64::MAX);
            let (mut code, mut range) = ([0u32; BLOCK], [0f32; BLOCK]);
            for (b, block) in points.chunks(BLOCK).enumerate() {
                geo.pixels(block, &mut code, &mut range);
                let base = (b * BLOCK) as u64;
                for l in 0..block.len() {
                    let k = code[l];
                    if k < CODE_OUT_OF_FOV {
                        let key = (u64::from(range[l].to_bits()) << 32) | (base + l as u64);
                        if let Some(slot) = keys.get_mut(k as usize) {
                            *slot = (*slot).min(key);
                        }
                    } else if k == CODE_OUT_OF_RANGE {
                        stats.n_out_of_range += 1;
                    } else {
                        stats.n_out_of_fov += 1;
                    }
                }
            }
            let mut n_valid = 0usize;
            for ((r, i), &key) in self.range_m.iter_mut().zip(self.index.iter_mut()).zip(keys.iter()) {
                let void = key == u64::MAX;
                n_valid += usize::from(!void);
                *r = if void { 0.0 } else { f32::from_bits((key >> 32) as u32) };
                *i = if void { VOID } else { key as u32 };
            }
            stats.n_valid_pixels = n_valid;
        });
        // Every point that reached the image either opened a pixel or met one already holding a point.
        stats.n_occluded = stats.n_points - stats.n_out_of_range - stats.n_out_of_fov - stats.n_valid_pixels;
        Ok(stats)
    }

    /// Range at `(row, col)`, `None` where void or outside the image.
    pub fn range_at(&self, row: usize, col: usize) -> Option<f32> {
        let k = self.pixel(row, col)?;
        (self.index[k] != VOID).then_some(self.range_m[k])
    }

    /// Source point index at `(row, col)`, `None` where void or outside the image.
    pub fn index_at(&self, row: usize, col: usize) -> Option<u32> {
        let k = self.pixel(row, col)?;
        (self.index[k] != VOID).then_some(self.index[k])
    }

    /// Whether `(row, col)` holds a real point.
    pub fn is_valid(&self, row: usize, col: usize) -> bool {
        self.index_at(row, col).is_some()
    }

    /// Row-major pixel number of `(row, col)`, `None` outside the image.
    pub fn pixel(&self, row: usize, col: usize) -> Option<usize> {
        (row < self.config.height && col < self.config.width).then_some(row * self.config.width + col)
    }

    /// Number of valid pixels.
    pub fn n_valid(&self) -> usize {
        self.index.iter().filter(|&&i| i != VOID).count()
    }

    /// Summary statistics of the valid pixels (for tests and reports).
    pub fn stats(&self) -> RangeImageStats {
        let mut n = 0usize;
        let (mut sum, mut min, mut max) = (0.0f64, f32::INFINITY, 0.0f32);
        let mut rows_with_points = 0usize;
        for r in 0..self.config.height {
            let mut any = false;
            for c in 0..self.config.width {
                let k = r * self.config.width + c;
                if self.index[k] != VOID {
                    any = true;
                    n += 1;
                    let x = self.range_m[k];
                    sum += f64::from(x);
                    min = min.min(x);
                    max = max.max(x);
                }
            }
            rows_with_points += usize::from(any);
        }
        RangeImageStats {
            n_valid: n,
            valid_ratio: n as f64 / self.config.len() as f64,
            mean_range_m: if n > 0 { sum / n as f64 } else { 0.0 },
            min_range_m: if n > 0 { min } else { 0.0 },
            max_range_m: max,
            rows_with_points,
        }
    }
}

/// Summary of a range image's valid pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeImageStats {
    /// Valid pixels.
    pub n_valid: usize,
    /// Valid pixels / all pixels.
    pub valid_ratio: f64,
    /// Mean range of valid pixels, metres (0 when none).
    pub mean_range_m: f64,
    /// Smallest range, metres (0 when none).
    pub min_range_m: f32,
    /// Largest range, metres (0 when none).
    pub max_range_m: f32,
    /// Rows holding at least one point.
    pub rows_with_points: usize,
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn forward_point_lands_mid_image_and_round_trips() {
        let cfg = RangeConfig::default();
        let mut img = RangeImage::new(cfg).expect("config");
        // Straight ahead, on the horizon: column W/2, row at pitch 0.
        let pts = [[10.0, 0.0, 0.0, 0.5]];
        let s = img.project(&pts).expect("project");
        assert_eq!(s.n_valid_pixels, 1);
        let row = ((3.0f32) / 28.0 * 64.0) as usize;
        assert_eq!(img.index_at(row, 512), Some(0));
        assert_abs_diff_eq!(img.range_at(row, 512).expect("valid"), 10.0);
    }

    #[test]
    fn full_circle_azimuth_and_wrap() {
        let cfg = RangeConfig::default();
        let mut img = RangeImage::new(cfg).expect("config");
        // behind (yaw ≈ ±π) goes to column 0 or W-1; left (+y, yaw=+π/2) to W/4; right to 3W/4.
        let pts = [
            [0.0, 10.0, 0.0, 0.0],
            [0.0, -10.0, 0.0, 0.0],
            [-10.0, 1e-4, 0.0, 0.0],
            [-10.0, -1e-4, 0.0, 0.0],
        ];
        img.project(&pts).expect("project");
        let row = (3.0f32 / 28.0 * 64.0) as usize;
        assert_eq!(img.index_at(row, 256), Some(0));
        assert_eq!(img.index_at(row, 768), Some(1));
        assert_eq!(img.index_at(row, 0), Some(2));
        assert_eq!(img.index_at(row, 1023), Some(3));
    }

    #[test]
    fn nearest_point_wins_and_counts() {
        let mut img = RangeImage::new(RangeConfig::default()).expect("config");
        let pts = [[20.0, 0.0, 0.0, 0.0], [10.0, 0.0, 0.0, 0.0], [30.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0]];
        let s = img.project(&pts).expect("project");
        assert_eq!((s.n_valid_pixels, s.n_occluded, s.n_out_of_range), (1, 2, 1));
        assert_eq!(img.index.iter().find(|&&i| i != VOID), Some(&1));
    }

    #[test]
    fn out_of_fov_is_dropped_not_clamped() {
        let mut img = RangeImage::new(RangeConfig::default()).expect("config");
        let pts = [[10.0, 0.0, 5.0, 0.0], [10.0, 0.0, -10.0, 0.0]];
        let s = img.project(&pts).expect("project");
        assert_eq!((s.n_out_of_fov, s.n_valid_pixels), (2, 0));
        assert!(s.is_empty());
    }

    #[test]
    fn back_projection_inverts_projection_within_half_a_pixel() {
        let cfg = RangeConfig::default();
        let mut img = RangeImage::new(cfg).expect("config");
        let mut pts = Vec::new();
        for k in 0..500 {
            let yaw = k as f32 * 0.0127 - 3.1;
            let pitch = (k % 50) as f32 * -0.009 + 0.03;
            let r = 5.0 + (k % 7) as f32;
            pts.push([r * pitch.cos() * yaw.cos(), r * pitch.cos() * yaw.sin(), r * pitch.sin(), 0.0]);
        }
        img.project(&pts).expect("project");
        let half_pixel_rad = (28.0f32 / 64.0).max(360.0 / 1024.0).to_radians() * 0.75;
        for row in 0..cfg.height {
            for col in 0..cfg.width {
                if let Some(i) = img.index_at(row, col) {
                    let p = pts[i as usize];
                    let r = img.range_at(row, col).expect("valid");
                    let q = cfg.back_project(row, col, r);
                    let err = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                    assert!(err <= r * half_pixel_rad, "pixel ({row},{col}): {err} m");
                }
            }
        }
    }

    #[test]
    fn reprojecting_reuses_and_clears() {
        let mut img = RangeImage::new(RangeConfig::default()).expect("config");
        img.project(&[[10.0, 0.0, 0.0, 0.0]]).expect("project");
        let s = img.project(&[]).expect("project");
        assert!(s.is_empty());
        assert_eq!(img.n_valid(), 0);
    }

    /// The projection as it was written before vectorizing: per point `image_coords`, the checks, and a branchy
    /// nearest-point update. `project` must agree with it exactly.
    fn project_reference(cfg: &RangeConfig, points: &[[f32; 4]]) -> (Vec<f32>, Vec<u32>, ProjectStats) {
        let (w, h) = (cfg.width, cfg.height);
        let (mut range, mut index) = (vec![0.0f32; w * h], vec![VOID; w * h]);
        let mut st = ProjectStats { n_points: points.len(), ..Default::default() };
        for (i, p) in points.iter().enumerate() {
            let Some((u, v, r)) = cfg.image_coords(p[0], p[1], p[2]) else {
                st.n_out_of_range += 1;
                continue;
            };
            if !(r >= cfg.min_range_m && r <= cfg.max_range_m) {
                st.n_out_of_range += 1;
                continue;
            }
            if !(v >= 0.0 && v < h as f32) {
                st.n_out_of_fov += 1;
                continue;
            }
            let k = (v as usize).min(h - 1) * w + (u as usize).min(w - 1);
            if index[k] == VOID {
                range[k] = r;
                index[k] = i as u32;
            } else {
                st.n_occluded += 1;
                if r < range[k] {
                    range[k] = r;
                    index[k] = i as u32;
                }
            }
        }
        st.n_valid_pixels = index.iter().filter(|&&i| i != VOID).count();
        (range, index, st)
    }

    #[test]
    fn project_equals_the_reference_bit_for_bit() {
        // Pseudo-random points over all directions and ranges, duplicates (ties), and special values.
        let mut x = 0x9e37_79b9_u32;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x as f32 / u32::MAX as f32
        };
        let mut pts = Vec::new();
        for _ in 0..20_000 {
            let (a, b, c) = (rnd() * 2.0 - 1.0, rnd() * 2.0 - 1.0, rnd() * 0.8 - 0.5);
            let s = 0.5 + rnd() * 130.0;
            pts.push([a * s, b * s, c * s, 0.0]);
        }
        let dup: Vec<[f32; 4]> = pts[..500].to_vec();
        pts.extend(dup);
        pts.extend([
            [0.0, 0.0, 0.0, 0.0],
            [-0.0, 0.0, -3.0, 0.0],
            [0.0, -0.0, 2.0, 0.0],
            [f32::NAN, 1.0, 1.0, 0.0],
            [f32::INFINITY, 0.0, 0.0, 0.0],
            [-10.0, 0.0, 0.0, 0.0],
            [-10.0, -0.0, 0.0, 0.0],
            [10.0, 0.0, 10.0f32 * 3.0f32.to_radians().tan(), 0.0],
            [1e-3, 1e-3, -1e-3, 0.0],
        ]);
        for cfg in [
            RangeConfig::default(),
            RangeConfig { width: 999, height: 37, ..Default::default() },
            Sensor::VLP16.range_config(),
            Sensor::VLP32C.range_config(),
        ] {
            let mut img = RangeImage::new(cfg).expect("config");
            let st = img.project(&pts).expect("project");
            let (range, index, want) = project_reference(&cfg, &pts);
            assert_eq!(st, want);
            assert_eq!(img.index, index);
            assert!(img.range_m.iter().zip(&range).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
    }

    #[test]
    fn row_table_maps_beams_to_row_centres_and_back() {
        let cfg = Sensor::VLP32C.range_config();
        let t = cfg.row_elevations_deg.expect("non-uniform");
        for (row, &elev) in t.iter().enumerate() {
            // The ray through a row's centre has the beam's elevation.
            let (_, pitch) = cfg.ray_angles(0.5, row as f32 + 0.5);
            assert_abs_diff_eq!(pitch.to_degrees(), elev, epsilon = 1e-4);
        }
        // Row edges: halfway between neighbouring beams, the image edges at the field of view.
        for v in [0.0f32, 0.25, 3.0, 11.7, 31.5, 32.0] {
            let pitch_deg = table_pitch_deg(t, cfg.fov_up_deg, cfg.fov_down_deg, v);
            assert_abs_diff_eq!(table_row(t, cfg.fov_up_deg, cfg.fov_down_deg, pitch_deg), v, epsilon = 1e-4);
        }
        assert_abs_diff_eq!(table_pitch_deg(t, cfg.fov_up_deg, cfg.fov_down_deg, 1.0), (15.0 + 10.333) / 2.0);
        assert!(table_row(t, cfg.fov_up_deg, cfg.fov_down_deg, cfg.fov_up_deg + 1.0) < 0.0);
        assert!(table_row(t, cfg.fov_up_deg, cfg.fov_down_deg, cfg.fov_down_deg - 1.0) > 32.0);
        // A table that does not match the rows is a config error.
        let bad = RangeConfig { height: 31, ..cfg };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn misfit_scans_are_errors_and_fitting_ones_are_not() {
        // A synthetic 16-beam sensor inside a 20 m cylinder: the VLP-16's beams, 1800 firings.
        let ring = |elevations: &[f32], firings: usize| -> Vec<[f32; 4]> {
            let mut pts = Vec::new();
            for &e in elevations {
                let p = e.to_radians();
                for k in 0..firings {
                    let yaw = std::f32::consts::TAU * k as f32 / firings as f32;
                    let r = 20.0 / p.cos();
                    pts.push([r * p.cos() * yaw.cos(), r * p.cos() * yaw.sin(), r * p.sin(), 0.0]);
                }
            }
            pts
        };
        let check = |sensor: Sensor, pts: &[[f32; 4]]| {
            let mut img = RangeImage::new(sensor.range_config()).expect("config");
            let stats = img.project(pts).expect("project");
            img.check_fit(&stats)
        };
        let vlp16 = ring(Sensor::VLP16.elevations_deg, 1800);
        assert_eq!(check(Sensor::VLP16, &vlp16), Ok(()));
        let hdl64e = ring(Sensor::HDL64E.elevations_deg, 2083);
        assert_eq!(check(Sensor::HDL64E, &hdl64e), Ok(()));
        let misfit = |r: Result<(), RangeError>| match r {
            Err(RangeError::ScanDoesNotFit { misfit, .. }) => misfit,
            other => panic!("expected a misfit, got {other:?}"),
        };
        assert!(matches!(misfit(check(Sensor::VLP16, &hdl64e)), Misfit::OutsideFov { .. }));
        assert!(matches!(misfit(check(Sensor::HDL64E, &vlp16)), Misfit::OutsideFov { .. }));
        assert!(matches!(
            misfit(check(Sensor::OS1_128, &ring(Sensor::OS1_64.elevations_deg, 1024))),
            Misfit::TooFewRings { .. }
        ));
        assert!(matches!(
            misfit(check(Sensor::OS1_64, &ring(Sensor::OS1_128.elevations_deg, 1024))),
            Misfit::TooManyRings { .. }
        ));
        // No fit check configured, or too few points to judge: no error.
        let mut img = RangeImage::new(RangeConfig::default()).expect("config");
        let stats = img.project(&vlp16).expect("project");
        assert_eq!(img.check_fit(&stats), Ok(()));
        assert_eq!(check(Sensor::VLP16, &hdl64e[..1000]), Ok(()));
    }

    #[test]
    fn fast_atan2_is_accurate() {
        let mut worst = 0.0f32;
        for i in 0..2000 {
            for j in 0..50 {
                let a = i as f32 / 2000.0 * 2.0 * PI - PI;
                let r = 0.01 + j as f32;
                let (y, x) = (r * a.sin(), r * a.cos());
                let mut e = (fast_atan2(y, x) - y.atan2(x)).abs();
                if e > PI {
                    e = 2.0 * PI - e;
                }
                worst = worst.max(e);
            }
        }
        assert!(worst < 1e-5, "worst error {worst}");
        assert_eq!(fast_atan2(0.0, 1.0), 0.0);
        assert!((fast_atan2(1.0, 0.0) - PI / 2.0).abs() < 1e-6);
        assert!((fast_atan2(0.0, -1.0) - PI).abs() < 1e-6);
    }

    #[test]
    fn bad_config_is_an_error() {
        let cfg = RangeConfig { fov_up_deg: -30.0, ..Default::default() };
        assert!(RangeImage::new(cfg).is_err());
        let cfg = RangeConfig { width: 0, ..Default::default() };
        assert!(RangeImage::new(cfg).is_err());
        let cfg = RangeConfig { width: MAX_SIDE + 1, ..Default::default() };
        assert!(cfg.validate().is_err());
        let cfg = RangeConfig { width: MAX_SIDE, height: MAX_SIDE, ..Default::default() };
        assert!(cfg.validate().is_err());
    }
}
