//! Circular profiles: one value per azimuth bin (a range image's columns, or degrees of azimuth), and the shift
//! between two of them — the yaw between two scans, found without any initial guess ([`circular_shifts`]). The
//! MKP front end guides its matching window with it; ICP's recovery of doubtful pairs takes it as a hypothesis.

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
        .map(|s| {
            let (mut k, mut sa, mut sb, mut saa, mut sbb, mut sab) = (0usize, 0.0, 0.0, 0.0, 0.0, 0.0);
            for (phi, &b) in next.iter().enumerate() {
                let a = prev[(phi + s) % n];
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
            if k < min_bins {
                return f64::NEG_INFINITY;
            }
            let kf = k as f64;
            let var = (saa - sa * sa / kf) * (sbb - sb * sb / kf);
            if var > 0.0 { (sab - sa * sb / kf) / var.sqrt() } else { f64::NEG_INFINITY }
        })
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
