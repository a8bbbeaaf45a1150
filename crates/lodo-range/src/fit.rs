//! Does a scan fit the sensor its range image was configured for? ([`RangeImage::check_fit`])
//!
//! A scan from another sensor projects without complaint into any image, and gives a silently bad one: rings
//! beyond the field of view vanish, a sparser sensor leaves every other row void (depth completion then invents
//! them), a denser one stacks several rings into a row. Three tests, on what [`RangeImage::project`] measured
//! anyway, catch that (thresholds in [`ScanFit`], measured in `docs/data.md`):
//! 1. **field of view**: the share of in-range points outside the vertical field of view (an HDL-64E scan in a
//!    VLP-16 image: ~20 %; a matching sensor: under 1 %, from noise and near-range parallax);
//! 2. **too few rings**: void rows *between* the top and bottom rows that hold points (a VLP-16 scan in the
//!    HDL-64E's 64 rows fills ~1 row in 4; a matching sensor fills every row between its extremes — the sky above
//!    the top ring and the ground hidden below the car only trim the span);
//! 3. **too many rings**: points per valid pixel, against the sensor's firings per column (an HDL-64E scan in a
//!    32-row image stacks two rings of ~2 firings each into a pixel: ~6 points where the HDL-32E gives ~2).
//!
//! Scans with few points in range (under [`ScanFit::min_points`]) are not judged: there is nothing to compare.

use crate::{ProjectStats, RangeError, RangeImage, VOID};

/// Thresholds of [`RangeImage::check_fit`]. [`crate::Sensor::range_config`] sets `points_per_pixel` per model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanFit {
    /// Largest share of the in-range points that may lie outside the vertical field of view. Default 0.1.
    pub max_out_of_fov: f32,
    /// Largest share of void rows between the top and bottom rows holding points. Default 0.25.
    pub max_void_row_share: f32,
    /// Points the sensor puts into one pixel at most (its firings per beam and column, at least 1).
    pub points_per_pixel: f32,
    /// Mean points per valid pixel may exceed `points_per_pixel` by this factor at most. Default 1.6.
    pub max_density_ratio: f32,
    /// Scans with fewer points in range are not judged. Default 2000.
    pub min_points: usize,
}

impl Default for ScanFit {
    fn default() -> Self {
        Self {
            max_out_of_fov: 0.1,
            max_void_row_share: 0.25,
            points_per_pixel: 1.0,
            max_density_ratio: 1.6,
            min_points: 2000,
        }
    }
}

/// Why a scan does not fit ([`RangeError::ScanDoesNotFit`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Misfit {
    /// Too many points outside the vertical field of view.
    OutsideFov {
        /// Points in range but outside the field of view.
        n_outside: usize,
        /// Points in range.
        n_in_range: usize,
        /// The largest share allowed.
        max_share: f32,
    },
    /// Void rows between the rows holding points: the scan has fewer rings than the image has rows.
    TooFewRings {
        /// Void rows between the top and bottom rows holding points.
        void_rows: usize,
        /// Rows from the top to the bottom row holding points.
        span_rows: usize,
        /// The largest share allowed.
        max_share: f32,
    },
    /// More points per pixel than the sensor can give: the scan has more rings (or firings) than the model.
    TooManyRings {
        /// Mean points per valid pixel.
        points_per_pixel: f32,
        /// The sensor's firings per beam and column.
        expected: f32,
        /// The largest ratio allowed.
        max_ratio: f32,
    },
}

impl std::fmt::Display for Misfit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Self::OutsideFov { n_outside, n_in_range, max_share } => write!(
                f,
                "{n_outside} of its {n_in_range} points in range ({:.0} %) lie outside the vertical field of view \
                 (at most {:.0} % allowed): a scan from a sensor with a wider field of view? (pick it with --sensor)",
                100.0 * n_outside as f64 / n_in_range.max(1) as f64,
                100.0 * max_share
            ),
            Self::TooFewRings { void_rows, span_rows, max_share } => write!(
                f,
                "{void_rows} of the {span_rows} rows between its top and bottom ring are void (at most {:.0} % \
                 allowed): the scan has fewer rings than the sensor model has beams (pick its sensor with --sensor)",
                100.0 * max_share
            ),
            Self::TooManyRings { points_per_pixel, expected, max_ratio } => write!(
                f,
                "{points_per_pixel:.2} points per valid pixel where the sensor gives {expected:.2} (at most \
                 {max_ratio}× that allowed): the scan has more rings than the sensor model (pick its sensor with \
                 --sensor)"
            ),
        }
    }
}

impl RangeImage {
    /// Check that the scan just projected (`stats` from [`RangeImage::project`]) fits the sensor of this image's
    /// config ([`crate::RangeConfig::fit`]; `Ok` when that is `None`). The tests are in the module docs.
    pub fn check_fit(&self, stats: &ProjectStats) -> Result<(), RangeError> {
        let cfg = *self.config();
        let Some(fit) = cfg.fit else { return Ok(()) };
        let n_in_range = stats.n_points - stats.n_out_of_range;
        if n_in_range < fit.min_points {
            return Ok(());
        }
        let misfit = |misfit| RangeError::ScanDoesNotFit {
            height: cfg.height,
            fov_down_deg: cfg.fov_down_deg,
            fov_up_deg: cfg.fov_up_deg,
            misfit,
        };
        if stats.n_out_of_fov as f32 > fit.max_out_of_fov * n_in_range as f32 {
            return Err(misfit(Misfit::OutsideFov {
                n_outside: stats.n_out_of_fov,
                n_in_range,
                max_share: fit.max_out_of_fov,
            }));
        }
        let w = cfg.width;
        let filled: Vec<bool> =
            (0..cfg.height).map(|r| self.index[r * w..(r + 1) * w].iter().any(|&i| i != VOID)).collect();
        if let (Some(top), Some(bottom)) = (filled.iter().position(|&f| f), filled.iter().rposition(|&f| f)) {
            let span_rows = bottom - top + 1;
            let void_rows = filled[top..=bottom].iter().filter(|&&f| !f).count();
            if void_rows as f32 > fit.max_void_row_share * span_rows as f32 {
                return Err(misfit(Misfit::TooFewRings {
                    void_rows,
                    span_rows,
                    max_share: fit.max_void_row_share,
                }));
            }
        }
        if stats.n_valid_pixels > 0 {
            let per_pixel = (n_in_range - stats.n_out_of_fov) as f32 / stats.n_valid_pixels as f32;
            if per_pixel > fit.max_density_ratio * fit.points_per_pixel {
                return Err(misfit(Misfit::TooManyRings {
                    points_per_pixel: per_pixel,
                    expected: fit.points_per_pixel,
                    max_ratio: fit.max_density_ratio,
                }));
            }
        }
        Ok(())
    }
}
