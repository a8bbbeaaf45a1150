//! Motion-guided matching: a pair's own MKPs give a coarse motion, the range images decide between competing
//! ones, and a second matching pass looks for each keypoint where that motion puts it.
//!
//! Why: the ordinary window searches a keypoint's match near its own pixel. Past about 1.5 m per pair (every
//! second scan of a car at 50 km/h, a dropped frame) near structure moves farther than the window, the share of
//! correct MKPs falls from ~45 % to ~15 %, and matches that stay in place — walls and kerbs parallel to the
//! motion look the same from one scan to the next, so their keypoints match at the same pixel and the same 3D
//! point — become as many. RANSAC then settles on "no motion" about a pair in six. Here:
//! 1. RANSAC on all MKPs gives a first motion; RANSAC again on the MKPs the motions before leave out gives up
//!    to [`GuidedMatching::rivals`] rivals.
//! 2. Each is scored on a sample of the first scan's non-ground points (the ground looks the same under any
//!    planar motion): which of them it carries onto a measured range of the second scan's range image (within
//!    0.1 m + 1 % of the range). Two motions are compared on the points only one of them fits — a wall or a
//!    guard rail along the road fits both and tells nothing — and a rival wins only where it fits clearly more.
//! 3. Where the motion found is small, contested or fits poorly, a sweep of straight motions (forward and back
//!    along the sensor's x axis at the column profiles' yaws) is compared the same way; a sweep motion that wins
//!    is refined by RANSAC on the MKPs near it.
//! 4. Where the winner moves the sensor by more than the ordinary window covers (or a rival or the sweep won),
//!    every keypoint of the first frame is searched for in a narrow window around its point's predicted pixel.
//!    The guided MKPs replace the first pass's when more of them agree with the motion.
//!
//! Nothing here is a guess from outside the pair: the motion comes from the pair's own keypoints.

use lodo_keypoints::{MatchConfig, match_features_guided};
use lodo_range::RangeConfig;
use lodo_register::{Mkp, RansacConfig, ransac};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};

use crate::frontend::{FrameFeatures, FrontEndConfig};
use crate::mkps::{Mkps, residual_m};

/// [`FrontEndConfig::guided`]: when and how the second, motion-guided matching pass runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidedMatching {
    /// RANSAC for the coarse motions (its threshold is also what "agrees with the motion" means for the MKPs).
    pub ransac: RansacConfig,
    /// The guided pass runs when the coarse motion translates at least this far, metres (default 1.5: up to
    /// about that the ordinary window of ±24 columns holds the matches, and the networks were trained on its
    /// MKPs: at 1.0 m the guided MKPs took `lodonet` on kitti-mini 04 from 1.82 to 2.47 cm per pair). The
    /// sweep also runs for a motion below this.
    pub min_translation_m: f64,
    /// … or rotates at least this much, degrees (default 3).
    pub min_rotation_deg: f64,
    /// Rival motions tried, each RANSAC on the MKPs the motions before it leave out (default 4).
    pub rivals: usize,
    /// A rival (or sweep) motion wins when, of the check points only one of the two motions fits, it fits more
    /// than this many times as many as the motion it competes with, and at least 1 % of all (default 1.1).
    pub rival_margin: f64,
    /// Where the best RANSAC motion carries fewer than this share of the check points onto the second scan
    /// (default 0.55; a right motion carries 60–85 %, a wrong one 30–50 %), where it moves less than
    /// [`Self::min_translation_m`], or where a rival won, a sweep of motions is scored too:
    /// every yaw of {0, the column profiles' best shifts} with every straight translation of
    /// [`Self::sweep_steps_m`] along the sensor's x axis (a vehicle moves mostly forward). A sweep motion that
    /// wins is refined by a guided pass with twice the window and RANSAC before the guided pass proper.
    pub sweep_below_share: f64,
    /// The sweep's translations along x, metres (default −2 to 8 in steps of 0.5; the refinement after it
    /// searches twice the guided window, which holds a motion 0.25 m off).
    pub sweep_steps_m: SweepSteps,
    /// Half-width of the guided window in columns (default 8).
    pub window_cols: usize,
    /// Half-height of the guided window in rows (default 1, as the ordinary window: matches two rows away are
    /// mostly wrong).
    pub window_rows: usize,
    /// Points of each scan kept for scoring motions (non-ground, spread over the image; default 4000).
    pub check_points: usize,
}

impl Default for GuidedMatching {
    fn default() -> Self {
        Self {
            ransac: RansacConfig::default(),
            min_translation_m: 1.5,
            min_rotation_deg: 3.0,
            rivals: 4,
            rival_margin: 1.1,
            sweep_below_share: 0.55,
            sweep_steps_m: SweepSteps { from_m: -2.0, to_m: 8.0, step_m: 0.5 },
            window_cols: 8,
            window_rows: 1,
            check_points: 4000,
        }
    }
}

/// Evenly spaced translations of [`GuidedMatching::sweep_steps_m`], `from_m` to `to_m` inclusive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepSteps {
    /// First translation, metres.
    pub from_m: f64,
    /// Last translation, metres.
    pub to_m: f64,
    /// Spacing, metres (> 0; else no sweep).
    pub step_m: f64,
}

impl SweepSteps {
    fn values(&self) -> impl Iterator<Item = f64> + '_ {
        let n = if self.step_m > 0.0 && self.to_m >= self.from_m {
            ((self.to_m - self.from_m) / self.step_m + 1e-9).floor() as usize + 1
        } else {
            0
        };
        (0..n.min(10_000)).map(|k| self.from_m + k as f64 * self.step_m)
    }
}

/// What the guided stage did for one pair ([`crate::PairStats::guided`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GuidedStats {
    /// A coarse motion was found (RANSAC reached a consensus on the first pass's MKPs).
    pub coarse: bool,
    /// A rival motion (from the MKPs the first RANSAC motion left out) won on the range images.
    pub rival_won: bool,
    /// The sweep ran ([`GuidedMatching::sweep_below_share`]) and its motion won.
    pub sweep_won: bool,
    /// The guided matching pass ran.
    pub ran: bool,
    /// Its MKPs replaced the first pass's.
    pub replaced: bool,
    /// The coarse motion's translation, metres (0 without one).
    pub translation_m: f64,
}

/// Hypotheses of each rival RANSAC at most: 99 % confidence of an all-inlier sample at 16 % inliers.
const RIVAL_ITERATIONS: usize = 1100;

/// The sweep scores its hypotheses on at most this many check points.
const SWEEP_POINTS: usize = 500;

/// The sweep's motion is refined on the MKPs of a wider guided pass within this distance of it, metres.
const SWEEP_REFINE_M: f64 = 1.0;

/// A scored coarse motion.
struct Scored {
    next_from_prev: Isometry3<f64>,
    /// Per check point of the first scan, whether the motion carries it onto the second scan ([`fits`]).
    fits: Vec<bool>,
    /// How many do.
    agreement: usize,
}

/// The per-frame data the check needs: the raw range image (0 where void) and a sample of non-ground points.
pub(crate) fn check_sample(
    image: &lodo_range::RangeImage,
    points: &[[f32; 4]],
    ground: &[u8],
    wanted: usize,
) -> (Vec<f32>, Vec<[f32; 3]>) {
    let (h, w) = (image.height(), image.width());
    let mut range_m = vec![0.0f32; h * w];
    let mut candidates = 0usize;
    for r in 0..h {
        for c in 0..w {
            if let Some(v) = image.range_at(r, c) {
                range_m[r * w + c] = v;
                if ground.get(r * w + c).is_none_or(|&g| g == 0) {
                    candidates += 1;
                }
            }
        }
    }
    let stride = candidates.div_ceil(wanted.max(1)).max(1);
    let mut sample = Vec::with_capacity(wanted.min(candidates));
    let mut k = 0usize;
    for r in 0..h {
        for c in 0..w {
            if ground.get(r * w + c).is_some_and(|&g| g != 0) {
                continue;
            }
            if let Some(i) = image.index_at(r, c) {
                if k.is_multiple_of(stride) {
                    let p = points[i as usize];
                    sample.push([p[0], p[1], p[2]]);
                }
                k += 1;
            }
        }
    }
    (range_m, sample)
}

/// Which of `prev`'s check points `t` (next_from_prev) carries onto a measured range of `next`'s image: the
/// predicted pixel or a horizontal neighbour holds a range within 0.1 m + 1 % of the point's predicted range.
/// Every `stride`-th check point only with `stride` > 1 (the sweep's many hypotheses).
fn fits(
    prev: &FrameFeatures,
    next: &FrameFeatures,
    range: &RangeConfig,
    t: &Isometry3<f64>,
    stride: usize,
) -> Vec<bool> {
    let (h, w) = (range.height, range.width);
    let points = prev.check_xyz.iter().step_by(stride.max(1));
    if next.check_range_m.len() != h * w {
        return vec![false; points.len()];
    }
    let t = t.cast::<f32>();
    points
        .map(|p| {
            let q = t * Point3::new(p[0], p[1], p[2]);
            let Some((u, v, r)) = range.image_coords(q.x, q.y, q.z) else { return false };
            if !(v >= 0.0 && v < h as f32) {
                return false;
            }
            let (row, col) = (v as usize, u as usize % w);
            let tol = 0.1 + 0.01 * r;
            [col + w - 1, col, col + 1].into_iter().any(|c| {
                let m = next.check_range_m[row * w + c % w];
                m > 0.0 && (m - r).abs() < tol
            })
        })
        .collect()
}

impl Scored {
    /// `self` explains clearly more of the scan than `other`: of the check points exactly one of them fits (a
    /// wall along the road or the ground fits both, and tells nothing), `self` fits more than `margin` times as
    /// many, and at least 1 % of all check points.
    fn beats(&self, other: &Scored, margin: f64) -> bool {
        let (mine, theirs) = self.exclusive(other);
        mine as f64 > margin * theirs as f64 && mine * 100 >= self.fits.len()
    }

    /// (check points only `self` fits, check points only `other` fits).
    fn exclusive(&self, other: &Scored) -> (usize, usize) {
        let (mut mine, mut theirs) = (0usize, 0usize);
        for (&a, &b) in self.fits.iter().zip(&other.fits) {
            mine += usize::from(a && !b);
            theirs += usize::from(b && !a);
        }
        (mine, theirs)
    }

    /// How many more check points only `self` fits than only `other` does.
    fn gain_over(&self, other: &Scored) -> i64 {
        let (mine, theirs) = self.exclusive(other);
        mine as i64 - theirs as i64
    }
}

/// The coarse motion of a pair from its MKPs: RANSAC's, a rival's or the sweep's, whichever the range images
/// prefer (`stats.sweep_won` says whether it came from the sweep). `None` without a consensus.
fn coarse_motion(
    mkps: &Mkps,
    prev: &FrameFeatures,
    next: &FrameFeatures,
    config: &FrontEndConfig,
    g: &GuidedMatching,
    stats: &mut GuidedStats,
) -> Option<Isometry3<f64>> {
    let first = ransac(&mkps.rows, None, &g.ransac).ok()?;
    stats.coarse = true;
    let score_every = |t: Isometry3<f64>, stride: usize| {
        let fits = fits(prev, next, &config.range, &t, stride);
        Scored { agreement: fits.iter().filter(|&&f| f).count(), fits, next_from_prev: t }
    };
    let score = |t: Isometry3<f64>| score_every(t, 1);
    // Sequential RANSAC: each rival from the MKPs that none of the motions before it explains, with at most
    // RIVAL_ITERATIONS hypotheses (a rival that needs more is too weak to win on the range images anyway).
    let rival_ransac =
        RansacConfig { max_iterations: RIVAL_ITERATIONS.min(g.ransac.max_iterations), ..g.ransac };
    let mut left: Vec<bool> = first.inlier_mask.iter().map(|inlier| !inlier).collect();
    let mut chosen = score(first.registration.next_from_prev);
    for _ in 0..g.rivals {
        let rest: Vec<Mkp> = mkps.rows.iter().zip(&left).filter(|(_, l)| **l).map(|(r, _)| *r).collect();
        if rest.len() < g.ransac.min_inliers.max(3) {
            break;
        }
        let Ok(e) = ransac(&rest, None, &rival_ransac) else { break };
        for (l, &inlier) in left.iter_mut().filter(|l| **l).zip(&e.inlier_mask) {
            if inlier {
                *l = false;
            }
        }
        let rival = score(e.registration.next_from_prev);
        if rival.beats(&chosen, g.rival_margin) {
            stats.rival_won = true;
            chosen = rival;
        }
    }
    let checked = prev.check_xyz.len().max(1) as f64;
    // The sweep where no motion fits well, or where the motion found is small: a consensus of matches that stay
    // in place (kerbs, rails, walls along the road) can hide a large motion whose few right matches no RANSAC
    // finds (a highway at 4 m per scan).
    // So too where a rival won: the scene was contested.
    let small = chosen.next_from_prev.translation.vector.norm() < g.min_translation_m;
    if small || stats.rival_won || (chosen.agreement as f64) < g.sweep_below_share * checked {
        let w = next.column_profile.len().max(1) as f64;
        let mut yaws = vec![0.0];
        // next(c) ≈ prev(c + s): a point's azimuth grows by 2π·s/W from frame i to i+1, next_from_prev's yaw.
        yaws.extend(
            lodo_range::circular_shifts(&prev.column_profile, &next.column_profile, 3)
                .into_iter()
                .map(|s| s * std::f64::consts::TAU / w),
        );
        // Hypotheses scored on at most SWEEP_POINTS check points; the best on all of them.
        let stride = prev.check_xyz.len().div_ceil(SWEEP_POINTS).max(1);
        // Ranked by what they explain that the chosen motion does not (the points both fit tell nothing): the
        // chosen motion's fits on the same every stride-th point.
        let fits_sub: Vec<bool> = chosen.fits.iter().step_by(stride).copied().collect();
        let chosen_sub = Scored {
            agreement: fits_sub.iter().filter(|&&f| f).count(),
            fits: fits_sub,
            next_from_prev: chosen.next_from_prev,
        };
        let mut sweep_best: Option<(i64, Scored)> = None;
        for &yaw in &yaws {
            for d in g.sweep_steps_m.values() {
                let h = Isometry3::from_parts(
                    Translation3::new(-d, 0.0, 0.0),
                    UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
                );
                // Near the chosen motion the sweep has nothing to add.
                let near_chosen = (h.translation.vector - chosen.next_from_prev.translation.vector).norm()
                    < SWEEP_REFINE_M / 2.0;
                if near_chosen {
                    continue;
                }
                let sc = score_every(h, stride);
                let gain = sc.gain_over(&chosen_sub);
                if sweep_best.as_ref().is_none_or(|b| gain > b.0) {
                    sweep_best = Some((gain, sc));
                }
            }
        }
        let sweep_best = sweep_best.map(|(_, b)| b);
        if let Some(sw) = sweep_best.map(|b| score(b.next_from_prev))
            && sw.beats(&chosen, g.rival_margin)
        {
            stats.sweep_won = true;
            chosen = sw;
        }
    }
    Some(chosen.next_from_prev)
}

/// Guided matching around where `t` puts each of `prev`'s keypoints (windows of ± `window_cols` × `window_rows`),
/// lifted to MKPs: (MKPs, matches, dropped ground matches).
fn guided_mkps(
    prev: &FrameFeatures,
    next: &FrameFeatures,
    config: &FrontEndConfig,
    t: &Isometry3<f64>,
    (window_cols, window_rows): (usize, usize),
) -> crate::Result<(Mkps, usize, usize)> {
    let t32 = t.cast::<f32>();
    let targets: Vec<Option<[f32; 2]>> = prev
        .keypoint_xyz
        .iter()
        .zip(&prev.keypoint_point)
        .map(|(x, &p)| {
            if p == lodo_range::VOID {
                return None;
            }
            let q = t32 * Point3::new(x[0], x[1], x[2]);
            // Keypoint coordinates put pixel centres on integers; image coordinates at half-integers.
            config.range.image_coords(q.x, q.y, q.z).map(|(u, v, _)| [u - 0.5, v - 0.5])
        })
        .collect();
    let matching = MatchConfig { col_offset: 0, window_cols, window_rows, ..config.matching };
    let matches = match_features_guided(&prev.features, &next.features, &targets, &matching)?;
    let (found, dropped) = crate::frontend::lift_matches(prev, next, &matches, config);
    Ok((found, matches.len(), dropped))
}

/// The guided stage of [`crate::match_frames`]: returns MKPs to use instead of `mkps` (with their match count)
/// where the guided pass found more that agree with the coarse motion.
pub(crate) fn guided_pass(
    mkps: &Mkps,
    prev: &FrameFeatures,
    next: &FrameFeatures,
    config: &FrontEndConfig,
    g: &GuidedMatching,
    stats: &mut GuidedStats,
) -> crate::Result<Option<(Mkps, usize, usize)>> {
    let Some(mut t) = coarse_motion(mkps, prev, next, config, g, stats) else { return Ok(None) };
    if stats.sweep_won {
        // The sweep's motion is a straight line on a grid: a wider guided pass and RANSAC on it come closer.
        // Only the MKPs within SWEEP_REFINE_M of the sweep's motion: the wider window finds the matches that
        // stay in place again, and RANSAC on all of them would settle there again.
        let (wide, _, _) = guided_mkps(prev, next, config, &t, (2 * g.window_cols, 2 * g.window_rows))?;
        let near: Vec<Mkp> =
            wide.rows.iter().filter(|r| f64::from(residual_m(r, &t)) < SWEEP_REFINE_M).copied().collect();
        if let Ok(e) = ransac(&near, None, &g.ransac) {
            t = e.registration.next_from_prev;
        }
    }
    stats.translation_m = t.translation.vector.norm();
    let large =
        stats.translation_m >= g.min_translation_m || t.rotation.angle().to_degrees() >= g.min_rotation_deg;
    if !(large || stats.rival_won || stats.sweep_won) {
        return Ok(None);
    }
    stats.ran = true;
    let (found, n_matches, dropped) = guided_mkps(prev, next, config, &t, (g.window_cols, g.window_rows))?;
    let agree =
        |m: &Mkps| m.rows.iter().filter(|r| f64::from(residual_m(r, &t)) < g.ransac.threshold_m).count();
    if agree(&found) > agree(mkps) {
        stats.replaced = true;
        Ok(Some((found, n_matches, dropped)))
    } else {
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweep_steps_are_inclusive_and_empty_when_malformed() {
        let v: Vec<f64> = SweepSteps { from_m: -2.0, to_m: 8.0, step_m: 0.25 }.values().collect();
        assert_eq!(v.len(), 41);
        assert_eq!((v[0], v[40]), (-2.0, 8.0));
        assert_eq!(SweepSteps { from_m: 0.0, to_m: 1.0, step_m: 0.0 }.values().count(), 0);
        assert_eq!(SweepSteps { from_m: 1.0, to_m: 0.0, step_m: 0.5 }.values().count(), 0);
        assert_eq!(SweepSteps { from_m: 0.0, to_m: 1.0, step_m: f64::NAN }.values().count(), 0);
    }
}
