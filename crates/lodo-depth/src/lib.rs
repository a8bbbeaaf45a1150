//! Depth completion and contrast for range images (the paper's Algorithm 1 and its histogram equalization).
//!
//! [`DepthCompleter::complete`] gives every void pixel of a [`lodo_range::RangeImage`] the range of its nearest valid
//! pixel, *exactly* (Euclidean distance in pixel units, optionally anisotropic), in O(H·W): a two-pass
//! Felzenszwalb–Huttenlocher distance transform that carries the index of the nearest valid pixel. The first pass runs
//! down each column (rows do not wrap), the second along each row over the lower envelope of parabolas; with
//! [`DepthConfig::wrap_azimuth`] (default) the row pass sees the row three times side by side, so a pixel in column 0
//! can take its value from column 1023 — the two are neighbours on the sensor — and the result is exactly the
//! nearest pixel under the circular column distance.
//!
//! [`equalize_8bit`] maps the completed ranges to an 8-bit image by histogram equalization (the same mapping as
//! OpenCV's `equalizeHist`, computed on a fine range histogram instead of on already-quantised 8-bit values);
//! [`Equalizer`] does the same with its buffers kept from frame to frame.
//!
//! Architecture invariant: depends only on `lodo-range`; no OpenCV, no libtorch.
//!
//! Completing a range image: every void pixel takes the range of its nearest valid pixel, and is marked filled.
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use lodo_depth::{Completed, DepthCompleter, DepthConfig};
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
//! let mut completer = DepthCompleter::new(DepthConfig::default())?;
//! let mut completed = Completed::default();
//! completer.complete(&image, &mut completed)?;
//! assert_eq!(completed.filled.iter().filter(|&&f| f == 0).count(), stats.n_valid_pixels);
//! assert!(completed.range_m.iter().all(|&r| (r - 10.0).abs() < 1e-4));
//! # Ok(()) }
//! ```
// `!(x > y)` is deliberate throughout: it is also true for NaN, which must be rejected.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use lodo_range::{RangeImage, VOID};

/// Errors of this crate.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DepthError {
    /// No pixel holds a point: there is nothing to fill from.
    #[error(
        "range image has no valid pixel: nothing to complete from (empty scan or every point out of range)"
    )]
    NoValidPixel,
    /// Buffers of different sizes.
    #[error("size mismatch: {what} has {got} values, expected {expected}")]
    SizeMismatch {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The image size.
        expected: usize,
    },
    /// A configuration value out of its domain.
    #[error("invalid depth config: {0}")]
    InvalidConfig(String),
}

/// Parameters of the completion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthConfig {
    /// Treat column 0 and column W−1 as neighbours (the azimuth wraps around). Default true.
    pub wrap_azimuth: bool,
    /// Weight of one row step relative to one column step in the distance (`d² = (row_scale·Δrow)² + Δcol²`).
    /// Default 1.0: plain pixel distance, as in the paper's Algorithm 1. (The HDL-64E's rows are 0.44° apart and its
    /// columns 0.35°; 1.24 would make the distance angular.)
    pub row_scale: f64,
}

impl Default for DepthConfig {
    fn default() -> Self {
        Self { wrap_azimuth: true, row_scale: 1.0 }
    }
}

/// The completed image: ranges everywhere, which pixels were filled, and where each value came from.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Completed {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// Range per pixel, metres, row-major: the measured range on valid pixels, the nearest valid pixel's elsewhere.
    pub range_m: Vec<f32>,
    /// 1 where the pixel was void and filled ("fake"), 0 where it holds a measured point.
    pub filled: Vec<u8>,
    /// Row-major pixel number of the valid pixel each value came from (itself on valid pixels).
    pub source_pixel: Vec<u32>,
}

impl Completed {
    /// Pixels that were filled.
    pub fn n_filled(&self) -> usize {
        self.filled.iter().filter(|&&f| f != 0).count()
    }

    /// Filled pixels / all pixels.
    pub fn fill_ratio(&self) -> f64 {
        if self.filled.is_empty() { 0.0 } else { self.n_filled() as f64 / self.filled.len() as f64 }
    }

    /// Whether `(row, col)` was filled (true outside the image, which holds no measurement either).
    pub fn is_filled(&self, row: usize, col: usize) -> bool {
        if row >= self.height || col >= self.width {
            return true;
        }
        self.filled[row * self.width + col] != 0
    }
}

/// Nearest-valid-pixel depth completion with reusable scratch buffers.
#[derive(Debug, Clone, Default)]
pub struct DepthCompleter {
    config: DepthConfig,
    col_d2: Vec<f64>,
    col_row: Vec<u32>,
    last_row: Vec<u32>,
    gap_d2: Vec<f64>,
    env: Vec<EnvSite>,
}

impl DepthCompleter {
    /// A completer with `config`.
    pub fn new(config: DepthConfig) -> Result<Self, DepthError> {
        if !(config.row_scale.is_finite() && config.row_scale > 0.0) {
            return Err(DepthError::InvalidConfig(format!("row_scale {}", config.row_scale)));
        }
        Ok(Self { config, ..Default::default() })
    }

    /// The configuration.
    pub fn config(&self) -> &DepthConfig {
        &self.config
    }

    /// Fill `image` into `out` (buffers reused). Errors only when the image has no valid pixel.
    pub fn complete(&mut self, image: &RangeImage, out: &mut Completed) -> Result<(), DepthError> {
        let (h, w) = (image.height(), image.width());
        out.filled.clear();
        out.filled.extend(image.index.iter().map(|&i| u8::from(i == VOID)));
        self.nearest_of_filled(h, w, out)?;
        out.range_m.clear();
        out.range_m.extend(out.source_pixel.iter().map(|&s| image.range_m[s as usize]));
        Ok(())
    }

    /// The exact nearest valid pixel of every pixel of an `h × w` grid whose validity is `is_valid(pixel)`.
    /// Fills `out.source_pixel` and `out.filled` (and sizes `out`); leaves `out.range_m` to the caller.
    pub fn nearest(
        &mut self,
        h: usize,
        w: usize,
        is_valid: impl Fn(usize) -> bool,
        out: &mut Completed,
    ) -> Result<(), DepthError> {
        out.filled.clear();
        out.filled.extend((0..h * w).map(|k| u8::from(!is_valid(k))));
        self.nearest_of_filled(h, w, out)
    }

    /// [`Self::nearest`] with the validity already in `out.filled` (0 = valid).
    fn nearest_of_filled(&mut self, h: usize, w: usize, out: &mut Completed) -> Result<(), DepthError> {
        let n = h * w;
        out.height = h;
        out.width = w;
        if out.filled.len() != n {
            return Err(DepthError::SizeMismatch {
                what: "validity mask",
                got: out.filled.len(),
                expected: n,
            });
        }
        if !out.filled.contains(&0) {
            return Err(DepthError::NoValidPixel);
        }
        // Pass 1: down each column, the nearest valid row (1D, exact by two sweeps). Swept row by row over all
        // columns at once (`last_row` per column), so memory is read in order.
        self.col_d2.clear();
        self.col_d2.resize(n, f64::INFINITY);
        self.col_row.clear();
        self.col_row.resize(n, u32::MAX);
        self.last_row.clear();
        self.last_row.resize(w, u32::MAX);
        let sy = self.config.row_scale;
        // (row_scale · gap)² for every row gap, computed as the sweeps below always did (`d = sy · gap; d · d`).
        self.gap_d2.clear();
        self.gap_d2.extend((0..h).map(|g| {
            let d = sy * g as f64;
            d * d
        }));
        for r in 0..h {
            let (filled, d2, src) = (
                &out.filled[r * w..(r + 1) * w],
                &mut self.col_d2[r * w..(r + 1) * w],
                &mut self.col_row[r * w..(r + 1) * w],
            );
            for c in 0..w {
                if filled[c] == 0 {
                    self.last_row[c] = r as u32;
                }
                let lr = self.last_row[c];
                if lr != u32::MAX {
                    d2[c] = self.gap_d2[r - lr as usize];
                    src[c] = lr;
                }
            }
        }
        self.last_row.fill(u32::MAX);
        for r in (0..h).rev() {
            let (filled, d2, src) = (
                &out.filled[r * w..(r + 1) * w],
                &mut self.col_d2[r * w..(r + 1) * w],
                &mut self.col_row[r * w..(r + 1) * w],
            );
            for c in 0..w {
                if filled[c] == 0 {
                    self.last_row[c] = r as u32;
                }
                let lr = self.last_row[c];
                if lr != u32::MAX {
                    let dd = self.gap_d2[lr as usize - r];
                    if dd < d2[c] {
                        d2[c] = dd;
                        src[c] = lr;
                    }
                }
            }
        }
        // Pass 2: along each row, lower envelope of parabolas (Felzenszwalb & Huttenlocher 2012). Sites q run over
        // [lo, hi); each envelope entry keeps q, `f(q) + q²` and q's column, so no modulo is needed.
        // With wrap the sites are the row's columns shifted by multiples of W, restricted to [−⌊W/2⌋, W + ⌊W/2⌋):
        // for a query column x in [0, W) the copy of column c nearest to x lies within W/2 of x, hence in that
        // range, and any copy outside it is strictly farther from every x in [0, W) than a copy inside. So the
        // minimum — and FH's choice among equal minima, the leftmost one, which is never further left than
        // x − W/2 — is the same as over all copies: exactly the nearest pixel under the circular column distance.
        out.source_pixel.clear();
        out.source_pixel.resize(n, 0);
        let wrap = self.config.wrap_azimuth;
        let (lo, hi) = if wrap { (-((w / 2) as i64), (w + w / 2) as i64) } else { (0, w as i64) };
        for r in 0..h {
            let f = &self.col_d2[r * w..(r + 1) * w];
            let src_rows = &self.col_row[r * w..(r + 1) * w];
            let out_row = &mut out.source_pixel[r * w..(r + 1) * w];
            self.env.clear();
            let mut qm = (lo.rem_euclid(w as i64)) as usize;
            for q in lo..hi {
                let fq = f[qm];
                let col = qm as u32;
                qm += 1;
                if qm == w {
                    qm = 0;
                }
                if !fq.is_finite() {
                    continue;
                }
                let gq = fq + (q * q) as f64;
                loop {
                    let Some(last) = self.env.last() else {
                        self.env.push(EnvSite { q, g: gq, z: f64::NEG_INFINITY, col });
                        break;
                    };
                    let s = (gq - last.g) / (2.0 * (q - last.q) as f64);
                    if s <= last.z && self.env.len() > 1 {
                        self.env.pop();
                        continue;
                    }
                    self.env.push(EnvSite { q, g: gq, z: s, col });
                    break;
                }
            }
            // Every column has some finite site (the image has a valid pixel, and pass 1 spreads it down its column).
            let mut k = 0usize;
            let env = self.env.as_slice();
            let last = env.len().saturating_sub(1);
            for (x, o) in out_row.iter_mut().enumerate() {
                let xf = x as f64;
                while k < last && env[k + 1].z < xf {
                    k += 1;
                }
                let q = env[k].col as usize;
                *o = (src_rows[q] as usize * w + q) as u32;
            }
        }
        Ok(())
    }
}

/// One parabola of the lower envelope in [`DepthCompleter::nearest`]'s row pass.
#[derive(Debug, Clone, Copy, Default)]
struct EnvSite {
    /// Site position (may lie outside `[0, W)` with wrap).
    q: i64,
    /// `f(q) + q²`.
    g: f64,
    /// Left end of the site's interval on the envelope.
    z: f64,
    /// The site's column, `q mod W`.
    col: u32,
}

/// Most bins [`equalize_8bit`] accepts (2^22: bin numbers stay exact in the float arithmetic below).
pub const MAX_BINS: usize = 1 << 22;

/// Histogram equalization of ranges to 8 bits.
///
/// `range_m` (e.g. [`Completed::range_m`]) is quantised into `bins` equal bins between its minimum and maximum,
/// and each value is mapped to `round(255 · (cdf(bin) − cdf_min) / (n − cdf_min))` — OpenCV's `equalizeHist`
/// formula on a finer histogram. Near is dark, far is bright. A constant image maps to all zeros. Non-finite values
/// go to the top bin. `bins` must be in `2..=MAX_BINS`.
///
/// Allocates its histogram per call; [`Equalizer`] keeps it (and is what the front end uses per frame).
pub fn equalize_8bit(range_m: &[f32], bins: usize, out: &mut Vec<u8>) -> Result<(), DepthError> {
    Equalizer::new(bins)?.equalize(range_m, out);
    Ok(())
}

/// [`equalize_8bit`] with its buffers (per-pixel bins, histogram, lookup table) kept from call to call.
#[derive(Debug, Clone, Default)]
pub struct Equalizer {
    bins: usize,
    pixel_bin: Vec<u32>,
    hist: Vec<u32>,
    lut: Vec<u8>,
}

impl Equalizer {
    /// An equalizer with `bins` histogram bins (`2..=MAX_BINS`).
    pub fn new(bins: usize) -> Result<Self, DepthError> {
        if !(2..=MAX_BINS).contains(&bins) {
            return Err(DepthError::InvalidConfig(format!("histogram bins {bins} (need 2..={MAX_BINS})")));
        }
        Ok(Self { bins, ..Default::default() })
    }

    /// Histogram bins.
    pub fn bins(&self) -> usize {
        self.bins
    }

    /// Equalize `range_m` into `out` (resized to its length), as [`equalize_8bit`].
    pub fn equalize(&mut self, range_m: &[f32], out: &mut Vec<u8>) {
        let bins = self.bins;
        out.clear();
        if range_m.is_empty() {
            return;
        }
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for &x in range_m {
            // NaN and ±inf fail `is_finite`; selects rather than branches, so this vectorizes.
            let fin = x.is_finite();
            lo = if fin { lo.min(x) } else { lo };
            hi = if fin { hi.max(x) } else { hi };
        }
        if !(hi > lo) {
            out.resize(range_m.len(), 0);
            return;
        }
        let scale = (bins as f32 - 1.0) / (hi - lo);
        let top = (bins - 1) as f32;
        // Bin of every pixel, branch-free: `((x − lo) · scale) as usize` capped at the top bin (x ≥ lo here, so the
        // cast is the floor, computed by the 2^23 rounding), non-finite values in the top bin. Exact because
        // bins ≤ 2^22 (every bin number and `top` are exact floats).
        self.pixel_bin.clear();
        self.pixel_bin.extend(range_m.iter().map(|&x| {
            let v = (x - lo) * scale;
            let v = if x.is_finite() && v < top { v } else { top };
            lodo_range::fastmath::small_to_u32(lodo_range::fastmath::floor_small(v))
        }));
        self.hist.clear();
        self.hist.resize(bins, 0);
        for &b in &self.pixel_bin {
            self.hist[b as usize] += 1;
        }
        self.lut.clear();
        self.lut.resize(bins, 0);
        let n = range_m.len() as f64;
        let cdf_min = f64::from(*self.hist.iter().find(|&&c| c > 0).unwrap_or(&0));
        let mut cdf = 0u64;
        for (l, &c) in self.lut.iter_mut().zip(&self.hist) {
            cdf += u64::from(c);
            let v = if n > cdf_min { ((cdf as f64 - cdf_min) / (n - cdf_min) * 255.0).round() } else { 0.0 };
            *l = v.clamp(0.0, 255.0) as u8;
        }
        out.extend(self.pixel_bin.iter().map(|&b| self.lut[b as usize]));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lodo_range::RangeConfig;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn brute_force_d2(h: usize, w: usize, valid: &[bool], wrap: bool, sy: f64, pix: usize) -> f64 {
        let (r, c) = ((pix / w) as f64, (pix % w) as i64);
        let mut best = f64::INFINITY;
        for (k, &v) in valid.iter().enumerate() {
            if !v {
                continue;
            }
            let (rr, cc) = ((k / w) as f64, (k % w) as i64);
            let mut dc = (c - cc).abs();
            if wrap {
                dc = dc.min(w as i64 - dc);
            }
            let d2 = (sy * (r - rr)).powi(2) + (dc * dc) as f64;
            best = best.min(d2);
        }
        let _ = h;
        best
    }

    fn check_random(h: usize, w: usize, density: f64, wrap: bool, sy: f64, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let valid: Vec<bool> = (0..h * w).map(|_| rng.random_bool(density)).collect();
        if !valid.iter().any(|&v| v) {
            return;
        }
        let mut dc = DepthCompleter::new(DepthConfig { wrap_azimuth: wrap, row_scale: sy }).expect("config");
        let mut out = Completed::default();
        dc.nearest(h, w, |k| valid[k], &mut out).expect("fill");
        for pix in 0..h * w {
            let src = out.source_pixel[pix] as usize;
            assert!(valid[src], "source of {pix} is not valid");
            let (r, c, rs, cs) = ((pix / w) as f64, (pix % w) as i64, (src / w) as f64, (src % w) as i64);
            let mut dcol = (c - cs).abs();
            if wrap {
                dcol = dcol.min(w as i64 - dcol);
            }
            let d2 = (sy * (r - rs)).powi(2) + (dcol * dcol) as f64;
            let best = brute_force_d2(h, w, &valid, wrap, sy, pix);
            assert!((d2 - best).abs() < 1e-9, "pixel {pix}: got d2 {d2}, brute force {best} (wrap {wrap})");
            assert_eq!(out.filled[pix] == 0, valid[pix]);
            if valid[pix] {
                assert_eq!(src, pix);
            }
        }
    }

    #[test]
    fn exact_against_brute_force() {
        for (seed, &(h, w, dens)) in [
            (8, 40, 0.05),
            (16, 64, 0.01),
            (5, 7, 0.2),
            (12, 30, 0.003),
            (3, 50, 0.5),
            (1, 9, 0.25),
            (4, 11, 0.1),
        ]
        .iter()
        .enumerate()
        {
            for wrap in [true, false] {
                for sy in [1.0, 1.24] {
                    check_random(h, w, dens, wrap, sy, seed as u64 * 31 + 7);
                }
            }
        }
    }

    #[test]
    fn wrap_takes_value_across_the_seam() {
        let mut dc = DepthCompleter::new(DepthConfig::default()).expect("config");
        let mut out = Completed::default();
        // one valid pixel in the last column; column 0 must take it at distance 1, not 1023.
        let (h, w) = (4, 1024);
        dc.nearest(h, w, |k| k == 2 * w + (w - 1), &mut out).expect("fill");
        assert_eq!(out.source_pixel[2 * w], (2 * w + w - 1) as u32);
        let mut nowrap =
            DepthCompleter::new(DepthConfig { wrap_azimuth: false, ..Default::default() }).expect("c");
        nowrap.nearest(h, w, |k| k == 2 * w + (w - 1) || k == 2 * w + 500, &mut out).expect("fill");
        assert_eq!(out.source_pixel[2 * w], (2 * w + 500) as u32);
    }

    #[test]
    fn complete_range_image_and_errors_on_empty() {
        let cfg = RangeConfig::default();
        let mut img = RangeImage::new(cfg).expect("config");
        let mut dc = DepthCompleter::new(DepthConfig::default()).expect("config");
        let mut out = Completed::default();
        img.project(&[]).expect("project");
        assert_eq!(dc.complete(&img, &mut out), Err(DepthError::NoValidPixel));
        img.project(&[[10.0, 0.0, 0.0, 0.0], [0.0, -20.0, -3.0, 0.0]]).expect("project");
        dc.complete(&img, &mut out).expect("fill");
        assert_eq!(out.n_filled(), cfg.len() - 2);
        assert!(out.range_m.iter().all(|&r| r == 10.0 || (r - (400.0f32 + 9.0).sqrt()).abs() < 1e-4));
    }

    /// The equalization as first written (two `bin_of` passes with saturating casts): `Equalizer` must agree.
    fn equalize_reference(range_m: &[f32], bins: usize) -> Vec<u8> {
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for &x in range_m.iter().filter(|x| x.is_finite()) {
            lo = lo.min(x);
            hi = hi.max(x);
        }
        if !(hi > lo) {
            return vec![0; range_m.len()];
        }
        let scale = (bins as f32 - 1.0) / (hi - lo);
        let bin_of =
            |x: f32| if x.is_finite() { (((x - lo) * scale) as usize).min(bins - 1) } else { bins - 1 };
        let mut hist = vec![0u32; bins];
        range_m.iter().for_each(|&x| hist[bin_of(x)] += 1);
        let n = range_m.len() as f64;
        let cdf_min = f64::from(*hist.iter().find(|&&c| c > 0).unwrap_or(&0));
        let mut cdf = 0u64;
        let lut: Vec<u8> = hist
            .iter()
            .map(|&c| {
                cdf += u64::from(c);
                let v =
                    if n > cdf_min { ((cdf as f64 - cdf_min) / (n - cdf_min) * 255.0).round() } else { 0.0 };
                v.clamp(0.0, 255.0) as u8
            })
            .collect();
        range_m.iter().map(|&x| lut[bin_of(x)]).collect()
    }

    #[test]
    fn equalizer_equals_the_reference() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut xs: Vec<f32> = (0..50_000).map(|_| 1.0 + rng.random::<f32>().powi(3) * 119.0).collect();
        xs.extend([f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1.0, 120.0, 1.0]);
        let mut e = Equalizer::new(4096).expect("bins");
        let mut out = Vec::new();
        for bins in [2, 255, 4096, 100_003] {
            let mut e2 = Equalizer::new(bins).expect("bins");
            e2.equalize(&xs, &mut out);
            assert_eq!(out, equalize_reference(&xs, bins), "bins {bins}");
        }
        // Reuse across calls of different sizes.
        e.equalize(&xs[..1000], &mut out);
        assert_eq!(out, equalize_reference(&xs[..1000], 4096));
        e.equalize(&xs, &mut out);
        assert_eq!(out, equalize_reference(&xs, 4096));
        assert!(Equalizer::new(MAX_BINS + 1).is_err());
    }

    #[test]
    fn equalization_spreads_and_keeps_order() {
        let xs: Vec<f32> = (0..1000).map(|i| 1.0 + (i as f32 / 1000.0).powi(4) * 80.0).collect();
        let mut out = Vec::new();
        equalize_8bit(&xs, 4096, &mut out).expect("eq");
        assert_eq!(out[0], 0);
        assert_eq!(out[999], 255);
        assert!(out.windows(2).all(|p| p[0] <= p[1]));
        // roughly uniform: the median sample maps near the middle grey.
        assert!((i32::from(out[500]) - 128).abs() < 20, "{}", out[500]);
        equalize_8bit(&[5.0; 10], 256, &mut out).expect("eq");
        assert!(out.iter().all(|&v| v == 0));
        assert!(equalize_8bit(&xs, 1, &mut out).is_err());
    }
}
