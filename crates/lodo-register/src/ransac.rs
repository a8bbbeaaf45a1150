//! RANSAC over MKPs with the Kabsch solver: minimal samples of 3, a rigidity pre-check, a weighted MSAC score,
//! adaptive iteration count, and a local refit on the consensus set. Deterministic for a given seed.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::kabsch::{Pair, kabsch_pairs, pairs_from_mkps};
use crate::{Mkp, RegisterError, Registration, Result};

/// RANSAC settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacConfig {
    /// A correspondence is an inlier when `‖R·prev + t − next‖` is below this, metres.
    pub threshold_m: f64,
    /// Stop once a consensus this likely to be all-inlier has been sampled (adaptive iteration count).
    pub confidence: f64,
    /// Hard cap on hypotheses.
    pub max_iterations: usize,
    /// Minimum hypotheses, even when the consensus looks complete early.
    pub min_iterations: usize,
    /// Minimum consensus for an estimate (at least 3).
    pub min_inliers: usize,
    /// Rounds of refit-on-inliers / recount after the search.
    pub refine_rounds: usize,
    /// Seed of the sampler (same seed and input → same result).
    pub seed: u64,
}

impl Default for RansacConfig {
    fn default() -> Self {
        Self {
            threshold_m: 0.3,
            confidence: 0.999,
            max_iterations: 5000,
            min_iterations: 50,
            min_inliers: 6,
            refine_rounds: 5,
            seed: 0x10d0,
        }
    }
}

/// A RANSAC result: the refit motion and which MKP rows support it.
#[derive(Debug, Clone, PartialEq)]
pub struct RansacEstimate {
    /// The motion refit on the consensus set (`inliers`, `candidates`, `iterations` = hypotheses drawn).
    pub registration: Registration,
    /// One flag per input row: true for an inlier of the final motion.
    pub inlier_mask: Vec<bool>,
}

fn score(pairs: &[Pair], reg: &Registration, threshold_sq: f64) -> (f64, usize) {
    let r = reg.next_from_prev.rotation.to_rotation_matrix();
    let t = reg.next_from_prev.translation.vector;
    let mut s = 0.0;
    let mut n = 0;
    for p in pairs {
        let e = (r * p.prev + t - p.next).norm_squared();
        if e < threshold_sq {
            s += p.weight * (1.0 - e / threshold_sq);
            n += 1;
        }
    }
    (s, n)
}

/// Sample is plausible for a rigid motion: pairwise distances agree within 2·threshold and the triangle is not
/// thin (the minimal solver would be ill-conditioned).
fn plausible(s: &[Pair; 3], threshold: f64) -> bool {
    for (a, b) in [(0, 1), (0, 2), (1, 2)] {
        let dp = (s[a].prev - s[b].prev).norm();
        let dn = (s[a].next - s[b].next).norm();
        if (dp - dn).abs() > 2.0 * threshold || dp < threshold {
            return false;
        }
    }
    let area = (s[1].prev - s[0].prev).cross(&(s[2].prev - s[0].prev)).norm();
    area > threshold * threshold
}

/// RANSAC + Kabsch on MKP rows. `weights` (optional, one per row) weight the score and the final refit; rows with
/// non-finite values or weight ≤ 0 never count. Gives [`RegisterError::NoConsensus`] when no motion has
/// `min_inliers` supporters, and the Kabsch errors for too few or degenerate rows.
pub fn ransac(mkps: &[Mkp], weights: Option<&[f32]>, config: &RansacConfig) -> Result<RansacEstimate> {
    if !(config.threshold_m.is_finite() && config.threshold_m > 0.0) {
        return Err(RegisterError::InvalidInput(format!(
            "RANSAC threshold {} m must be > 0",
            config.threshold_m
        )));
    }
    if !(config.confidence > 0.0 && config.confidence < 1.0) {
        return Err(RegisterError::InvalidInput(format!(
            "RANSAC confidence {} must be in (0, 1)",
            config.confidence
        )));
    }
    let usable: Vec<usize> = {
        let w_ok = |i: usize| weights.is_none_or(|w| w.get(i).is_some_and(|v| v.is_finite() && *v > 0.0));
        (0..mkps.len()).filter(|&i| w_ok(i) && mkps[i].iter().all(|v| v.is_finite())).collect()
    };
    let pairs = pairs_from_mkps(mkps, weights)?;
    let needed = config.min_inliers.max(3);
    if pairs.len() < 3 {
        return Err(RegisterError::TooFewCorrespondences { found: pairs.len(), needed: 3 });
    }
    let threshold_sq = config.threshold_m * config.threshold_m;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut best: Option<(f64, usize, Registration)> = None;
    let mut limit = config.max_iterations;
    let mut drawn = 0usize;
    let n = pairs.len();
    while drawn < limit.max(config.min_iterations).min(config.max_iterations) {
        drawn += 1;
        let i = rng.random_range(0..n);
        let mut j = rng.random_range(0..n - 1);
        if j >= i {
            j += 1;
        }
        let mut k = rng.random_range(0..n - 2);
        for taken in [i.min(j), i.max(j)] {
            if k >= taken {
                k += 1;
            }
        }
        let sample = [pairs[i], pairs[j], pairs[k]];
        if !plausible(&sample, config.threshold_m) {
            continue;
        }
        let Ok(hyp) = kabsch_pairs(&sample) else { continue };
        let (s, count) = score(&pairs, &hyp, threshold_sq);
        if best.as_ref().is_none_or(|b| s > b.0) {
            best = Some((s, count, hyp));
            let ratio = count as f64 / n as f64;
            let miss = 1.0 - ratio.powi(3);
            limit = if miss <= f64::EPSILON {
                config.min_iterations
            } else {
                ((1.0 - config.confidence).ln() / miss.ln()).ceil().max(1.0) as usize
            };
        }
    }
    let Some((_, count, mut reg)) = best else {
        return Err(RegisterError::NoConsensus { inliers: 0, total: n, needed });
    };
    if count < needed {
        return Err(RegisterError::NoConsensus { inliers: count, total: n, needed });
    }
    // Local optimisation: refit on the consensus, recount, until the set stops changing.
    let mut members: Vec<bool> = Vec::new();
    for _ in 0..config.refine_rounds.max(1) {
        let r = reg.next_from_prev.rotation.to_rotation_matrix();
        let t = reg.next_from_prev.translation.vector;
        let now: Vec<bool> =
            pairs.iter().map(|p| (r * p.prev + t - p.next).norm_squared() < threshold_sq).collect();
        if now == members {
            break;
        }
        let inl: Vec<Pair> = pairs.iter().zip(&now).filter(|(_, m)| **m).map(|(p, _)| *p).collect();
        members = now;
        if inl.len() < needed {
            break;
        }
        match kabsch_pairs(&inl) {
            Ok(refit) => reg = refit,
            Err(_) => break,
        }
    }
    let r = reg.next_from_prev.rotation.to_rotation_matrix();
    let t = reg.next_from_prev.translation.vector;
    let mut mask = vec![false; mkps.len()];
    let mut inliers = 0;
    let mut sse = 0.0;
    for (p, &row) in pairs.iter().zip(&usable) {
        let e = (r * p.prev + t - p.next).norm_squared();
        if e < threshold_sq {
            mask[row] = true;
            inliers += 1;
            sse += e;
        }
    }
    if inliers < needed {
        return Err(RegisterError::NoConsensus { inliers, total: n, needed });
    }
    reg.inliers = inliers;
    reg.candidates = mkps.len();
    reg.rmse_m = (sse / inliers as f64).sqrt();
    reg.iterations = drawn;
    Ok(RansacEstimate { registration: reg, inlier_mask: mask })
}
