//! Circular profiles: one value per azimuth bin (a range image's columns, or degrees of azimuth), and the shift
//! between two of them — the yaw between two scans, found without any initial guess ([`circular_shifts`]). The
//! MKP front end guides its matching window with it; ICP's recovery of doubtful pairs takes it as a hypothesis.
//!
//! The same for the rows: each azimuth sector's mean range per row ([`RangeImage::sector_row_profiles`]) moves up
//! or down when the sensor pitches or rolls between two scans, by an amount that follows the azimuth as a sine
//! ([`TiltWave`], [`tilt_wave`]): the tilt between two scans in rows, found without a guess.

use crate::RangeImage;

impl RangeImage {
    /// The mean range of each column's valid pixels, metres (`NaN` for a column without any): the image's
    /// azimuth profile, for [`circular_shifts`].
    pub fn column_profile(&self) -> Vec<f32> {
        let (h, w) = (self.height(), self.width());
        (0..w)
            .map(|c| {
                let (sum, n) = (0..h)
                    .filter_map(|r| self.range_at(r, c))
                    .fold((0.0f64, 0u32), |(s, n), v| (s + f64::from(v), n + 1));
                if n > 0 { (sum / f64::from(n)) as f32 } else { f32::NAN }
            })
            .collect()
    }

    /// The mean range of each row's valid pixels in each of `sectors` equal azimuth sectors (sector `k` holds
    /// columns `k·W/sectors ..`), metres (`NaN` for a row without any): for [`tilt_wave`]. Empty for 0 sectors.
    pub fn sector_row_profiles(&self, sectors: usize) -> Vec<Vec<f32>> {
        let (h, w) = (self.height(), self.width());
        (0..sectors)
            .map(|k| {
                let (c0, c1) = (k * w / sectors, (k + 1) * w / sectors);
                (0..h)
                    .map(|r| {
                        let (sum, n) = (c0..c1)
                            .filter_map(|c| self.range_at(r, c))
                            .fold((0.0f64, 0u32), |(s, n), v| (s + f64::from(v), n + 1));
                        if n > 0 { (sum / f64::from(n)) as f32 } else { f32::NAN }
                    })
                    .collect()
            })
            .collect()
    }
}

/// How far a pair's features move up or down between two range images, in rows, as a function of the column:
/// `rows_at(c) = cos_rows · cos ψ(c) + sin_rows · sin ψ(c) + offset_rows`, ψ(c) the column's azimuth (the image's
/// convention: ψ = π · (1 − 2 (c + ½) / W)). A pitch of the sensor between the scans moves the features in
/// front and behind in opposite directions (`cos_rows`), a roll those to the sides (`sin_rows`); a change of
/// height or the elevation of near objects as the sensor moves, all of them a little (`offset_rows`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltWave {
    /// Rows moved at azimuth 0 (forward) by the tilt, down positive.
    pub cos_rows: f64,
    /// Rows moved at azimuth 90° (left) by the tilt, down positive.
    pub sin_rows: f64,
    /// Rows moved everywhere, down positive.
    pub offset_rows: f64,
    /// Sectors the wave was fitted to (after dropping the ones that disagree).
    pub sectors: usize,
}

impl TiltWave {
    /// Rows a feature at column `col` (of `width`) moves from the first image to the second, down positive.
    pub fn rows_at(&self, col: f32, width: usize) -> f32 {
        let psi = std::f64::consts::PI * (1.0 - 2.0 * (f64::from(col) + 0.5) / width.max(1) as f64);
        (self.cos_rows * psi.cos() + self.sin_rows * psi.sin() + self.offset_rows) as f32
    }

    /// The tilt's largest movement, rows (without the offset).
    pub fn amplitude_rows(&self) -> f64 {
        self.cos_rows.hypot(self.sin_rows)
    }
}

/// The shift `d` (rows, sub-row precision, within ±`max_shift`) for which `next(r) ≈ prev(r + d)`, with its
/// normalized cross-correlation: the best over the rows both profiles have (at least 8). `None` without one.
pub fn row_shift(prev: &[f32], next: &[f32], max_shift: usize) -> Option<(f64, f64)> {
    let n = prev.len().min(next.len()) as isize;
    let m = max_shift as isize;
    // Rows r of `next` whose r + d is a row of `prev`.
    let corr = |d: isize| {
        let rows = (-d).max(0)..(n - d).min(n);
        correlation(rows.map(|r| (prev[(r + d) as usize], next[r as usize])), 8)
    };
    let values: Vec<f64> = (-m..=m).map(corr).collect();
    let (best, &c) =
        values.iter().enumerate().filter(|(_, c)| c.is_finite()).max_by(|a, b| a.1.total_cmp(b.1))?;
    let (l, r) = (
        best.checked_sub(1).map_or(f64::NEG_INFINITY, |i| values[i]),
        values.get(best + 1).copied().unwrap_or(f64::NEG_INFINITY),
    );
    let denom = l - 2.0 * c + r;
    let frac = if l.is_finite() && r.is_finite() && denom < 0.0 { 0.5 * (l - r) / denom } else { 0.0 };
    Some((best as f64 - m as f64 + frac, c))
}

/// Sectors whose row profiles correlate less than this at their best shift are left out of [`tilt_wave`].
const MIN_SECTOR_CORRELATION: f64 = 0.8;

/// The [`TiltWave`] between two images from their sector row profiles ([`RangeImage::sector_row_profiles`],
/// the same number of sectors over the same width): each sector of the first image is compared with the
/// sector of the second that `yaw_shift_cols` (the column profiles' shift, [`circular_shifts`]: `next(c) ≈
/// prev(c + shift)`) brings it to, within ±`max_shift_rows`, and the wave is fitted to the sectors' shifts by
/// least squares, those more than 1.5 rows off the first fit dropped. `None` with fewer than 8 sectors that
/// correlate well (at least 0.8) or a degenerate fit.
pub fn tilt_wave(
    prev: &[Vec<f32>],
    next: &[Vec<f32>],
    yaw_shift_cols: f64,
    width: usize,
    max_shift_rows: usize,
) -> Option<TiltWave> {
    let sectors = prev.len();
    if sectors == 0 || next.len() != sectors || width == 0 {
        return None;
    }
    let sector_cols = width as f64 / sectors as f64;
    // (azimuth of the first image's sector centre, rows moved down from the first image to the second).
    let samples: Vec<(f64, f64)> = (0..sectors)
        .filter_map(|k| {
            let centre = (k as f64 + 0.5) * sector_cols;
            let j = ((centre - yaw_shift_cols) / sector_cols).floor().rem_euclid(sectors as f64) as usize;
            let (d, c) = row_shift(&prev[k], &next[j], max_shift_rows)?;
            let psi = std::f64::consts::PI * (1.0 - 2.0 * centre / width as f64);
            // next(r) ≈ prev(r + d): a feature at row r of the first image is at row r − d of the second.
            (c >= MIN_SECTOR_CORRELATION).then_some((psi, -d))
        })
        .collect();
    let fit = |samples: &[(f64, f64)]| -> Option<TiltWave> {
        if samples.len() < 8 {
            return None;
        }
        let mut ata = [[0.0f64; 3]; 3];
        let mut atb = [0.0f64; 3];
        for &(psi, y) in samples {
            let row = [psi.cos(), psi.sin(), 1.0];
            for i in 0..3 {
                atb[i] += row[i] * y;
                for j in 0..3 {
                    ata[i][j] += row[i] * row[j];
                }
            }
        }
        let [a, b, c] = solve3(ata, atb)?;
        Some(TiltWave { cos_rows: a, sin_rows: b, offset_rows: c, sectors: samples.len() })
    };
    let first = fit(&samples)?;
    let residual = |&(psi, y): &(f64, f64)| {
        (first.cos_rows * psi.cos() + first.sin_rows * psi.sin() + first.offset_rows - y).abs()
    };
    let kept: Vec<(f64, f64)> = samples.iter().copied().filter(|s| residual(s) <= 1.5).collect();
    fit(&kept)
}

/// Solve the 3 × 3 system `a · x = b` by Cramer's rule; `None` when it is (nearly) singular.
fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&a);
    let scale = a.iter().flatten().fold(0.0f64, |s, v| s.max(v.abs()));
    if !(d.abs() > 1e-9 * scale.powi(3)) {
        return None;
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut m = a;
        for i in 0..3 {
            m[i][k] = b[i];
        }
        *o = det(&m) / d;
    }
    Some(out)
}

/// The shifts `s` (in bins, with sub-bin precision, in (−n/2, n/2]) for which `next(φ) ≈ prev(φ + s)`, best
/// first: the `count` highest local maxima of the normalized cross-correlation of the two profiles over the
/// bins both have (`NaN` bins are left out), each shift's correlation with at least a tenth of the bins and 8 of
/// them. Empty when the profiles differ in length or either has fewer than a tenth of its bins filled. A scene
/// turned by ψ bins (a yaw of the sensor) gives a peak at ψ, whatever a translation does to near objects.
pub fn circular_shifts(prev: &[f32], next: &[f32], count: usize) -> Vec<f64> {
    let n = prev.len();
    let min_bins = (n / 10).max(8);
    let filled = |p: &[f32]| p.iter().filter(|v| v.is_finite()).count();
    if n == 0 || next.len() != n || filled(prev) < min_bins || filled(next) < min_bins {
        return Vec::new();
    }
    let corr: Vec<f64> = (0..n)
        .map(|s| correlation(next.iter().enumerate().map(|(phi, &b)| (prev[(phi + s) % n], b)), min_bins))
        .collect();
    let at = |s: usize, d: isize| corr[(s as isize + d).rem_euclid(n as isize) as usize];
    let mut peaks: Vec<(f64, usize)> = (0..n)
        .filter(|&s| corr[s].is_finite() && corr[s] >= at(s, -1) && corr[s] > at(s, 1))
        .map(|s| (corr[s], s))
        .collect();
    peaks.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    peaks
        .into_iter()
        .take(count)
        .map(|(c, s)| {
            // Sub-bin refinement: the vertex of the parabola through the peak and its neighbours.
            let (l, r) = (at(s, -1), at(s, 1));
            let denom = l - 2.0 * c + r;
            let frac =
                if l.is_finite() && r.is_finite() && denom < 0.0 { 0.5 * (l - r) / denom } else { 0.0 };
            let shift = (s as f64 + frac).rem_euclid(n as f64);
            if shift > n as f64 / 2.0 { shift - n as f64 } else { shift }
        })
        .collect()
}

/// The normalized cross-correlation of the pairs `(a, b)` whose both values are finite; −∞ with fewer than
/// `min_pairs` of them or without variance.
fn correlation(pairs: impl Iterator<Item = (f32, f32)>, min_pairs: usize) -> f64 {
    let (mut k, mut sa, mut sb, mut saa, mut sbb, mut sab) = (0usize, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (a, b) in pairs {
        if a.is_finite() && b.is_finite() {
            let (a, b) = (f64::from(a), f64::from(b));
            k += 1;
            sa += a;
            sb += b;
            saa += a * a;
            sbb += b * b;
            sab += a * b;
        }
    }
    if k < min_pairs {
        return f64::NEG_INFINITY;
    }
    let kf = k as f64;
    let var = (saa - sa * sa / kf) * (sbb - sb * sb / kf);
    if var > 0.0 { (sab - sa * sb / kf) / var.sqrt() } else { f64::NEG_INFINITY }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A profile with structure at every scale (walls at varying distance, gaps).
    fn profile(n: usize) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let x = i as f32 / n as f32 * std::f32::consts::TAU;
                if (i / 37) % 5 == 3 {
                    f32::NAN
                } else {
                    12.0 + 6.0 * (3.0 * x).sin() + 3.0 * (7.0 * x).cos() + (i % 11) as f32 * 0.3
                }
            })
            .collect()
    }

    /// A sector's mean range per row: ground-like ranges growing towards the horizon, then walls, different in
    /// every sector; `r` may be fractional (a profile moved by part of a row).
    fn sector_profile(k: usize, r: f64) -> f32 {
        let ground = 60.0 / (1.0 + r);
        let walls = 4.0 * (0.35 * r + k as f64).sin() + 2.0 * (0.9 * r + 0.3 * k as f64).cos();
        (ground + walls + 8.0) as f32
    }

    #[test]
    fn the_tilt_between_two_images_is_found_from_their_sector_profiles() {
        let (sectors, rows, width) = (32usize, 64usize, 1024usize);
        let truth = TiltWave { cos_rows: 4.0, sin_rows: -2.5, offset_rows: 0.5, sectors };
        for yaw_cols in [0.0f64, 90.0] {
            let prev: Vec<Vec<f32>> =
                (0..sectors).map(|k| (0..rows).map(|r| sector_profile(k, r as f64)).collect()).collect();
            // The second image: its sector j holds what the first image's sector k showed (the yaw moves
            // columns by −shift), every feature moved down by the wave's rows at that azimuth.
            let next: Vec<Vec<f32>> = (0..sectors)
                .map(|j| {
                    let centre = (j as f64 + 0.5) * width as f64 / sectors as f64;
                    let k =
                        ((centre + yaw_cols) / (width / sectors) as f64).floor().rem_euclid(sectors as f64);
                    let moved = f64::from(truth.rows_at((centre + yaw_cols) as f32 - 0.5, width));
                    (0..rows).map(|r| sector_profile(k as usize, r as f64 - moved)).collect()
                })
                .collect();
            let found = tilt_wave(&prev, &next, yaw_cols, width, 12).expect("a wave");
            assert!(
                (found.cos_rows - truth.cos_rows).abs() < 0.3
                    && (found.sin_rows - truth.sin_rows).abs() < 0.3
                    && (found.offset_rows - truth.offset_rows).abs() < 0.3,
                "yaw {yaw_cols}: {found:?}"
            );
        }
        // Profiles with nothing in common give no wave.
        let flat: Vec<Vec<f32>> = (0..sectors).map(|_| vec![f32::NAN; rows]).collect();
        assert!(tilt_wave(&flat, &flat, 0.0, width, 12).is_none());
    }

    #[test]
    fn the_shift_between_two_profiles_is_found_both_ways() {
        let prev = profile(1024);
        for shift in [0i64, 7, -100, 300, 511] {
            let next: Vec<f32> =
                (0..1024).map(|phi| prev[(phi as i64 + shift).rem_euclid(1024) as usize]).collect();
            let found = circular_shifts(&prev, &next, 3);
            assert!((found[0] - shift as f64).abs() < 0.5, "shift {shift}: found {found:?}");
        }
    }

    #[test]
    fn empty_or_mismatched_profiles_give_no_shift() {
        let p = profile(360);
        assert!(circular_shifts(&p, &p[..100], 3).is_empty());
        assert!(circular_shifts(&[f32::NAN; 360], &p, 3).is_empty());
        assert!(circular_shifts(&[], &[], 3).is_empty());
    }
}
