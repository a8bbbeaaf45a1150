//! Weighted Kabsch / Umeyama (rigid, no scale) on point correspondences.

use nalgebra::{Matrix3, Vector3};

use crate::geometry::isometry_from_rt;
use crate::icp::gm_weight;
use crate::{Mkp, RegisterError, Registration, Result};

/// A point set counts as collinear when the second principal standard deviation of its spread is below this
/// fraction of the first (1 mm across 1 m): the rotation about the line is then not fixed by the data.
pub const COLLINEAR_RATIO: f64 = 1e-3;
/// A point set counts as coincident when its largest principal standard deviation is below this, metres.
pub const COINCIDENT_SPREAD_M: f64 = 1e-6;

/// One correspondence in f64: a point of frame i, the same point in frame i+1, and its weight.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pair {
    pub prev: Vector3<f64>,
    pub next: Vector3<f64>,
    pub weight: f64,
}

/// MKP rows (and optional weights) as pairs; rows with a non-finite entry or a weight that is not a positive
/// finite number are skipped.
pub(crate) fn pairs_from_mkps(mkps: &[Mkp], weights: Option<&[f32]>) -> Result<Vec<Pair>> {
    if let Some(w) = weights
        && w.len() != mkps.len()
    {
        return Err(RegisterError::InvalidInput(format!("{} weights for {} MKPs", w.len(), mkps.len())));
    }
    let mut out = Vec::with_capacity(mkps.len());
    for (i, m) in mkps.iter().enumerate() {
        let weight = weights.map_or(1.0, |w| f64::from(w[i]));
        if !(weight.is_finite() && weight > 0.0 && m.iter().all(|v| v.is_finite())) {
            continue;
        }
        out.push(Pair {
            prev: Vector3::new(m[0].into(), m[1].into(), m[2].into()),
            next: Vector3::new(m[3].into(), m[4].into(), m[5].into()),
            weight,
        });
    }
    Ok(out)
}

/// Principal standard deviations (descending) of a weighted point set about its weighted mean.
fn spread(
    points: impl Iterator<Item = (Vector3<f64>, f64)> + Clone,
    mean: &Vector3<f64>,
    total: f64,
) -> [f64; 3] {
    let mut c = Matrix3::zeros();
    for (p, w) in points {
        let d = p - mean;
        c += d * d.transpose() * w;
    }
    c /= total;
    let mut e: Vec<f64> = c.symmetric_eigenvalues().iter().map(|v| v.max(0.0).sqrt()).collect();
    e.sort_by(|a, b| b.total_cmp(a));
    [e[0], e[1], e[2]]
}

fn check_spread(s: [f64; 3]) -> Result<()> {
    if !s[0].is_finite() || s[0] < COINCIDENT_SPREAD_M {
        return Err(RegisterError::DegenerateCorrespondences {
            what: "coincident points",
            ratio: s[0],
            limit: COINCIDENT_SPREAD_M,
        });
    }
    let ratio = s[1] / s[0];
    if ratio < COLLINEAR_RATIO {
        return Err(RegisterError::DegenerateCorrespondences {
            what: "collinear points",
            ratio,
            limit: COLLINEAR_RATIO,
        });
    }
    Ok(())
}

/// The core solver on prepared pairs; `check` enables the degeneracy checks (always on for public entry points).
pub(crate) fn kabsch_pairs(pairs: &[Pair]) -> Result<Registration> {
    if pairs.len() < 3 {
        return Err(RegisterError::TooFewCorrespondences { found: pairs.len(), needed: 3 });
    }
    let total: f64 = pairs.iter().map(|p| p.weight).sum();
    if !(total.is_finite() && total > 0.0) {
        return Err(RegisterError::TooFewCorrespondences { found: 0, needed: 3 });
    }
    let mean_prev = pairs.iter().map(|p| p.prev * p.weight).sum::<Vector3<f64>>() / total;
    let mean_next = pairs.iter().map(|p| p.next * p.weight).sum::<Vector3<f64>>() / total;
    check_spread(spread(pairs.iter().map(|p| (p.prev, p.weight)), &mean_prev, total))?;
    check_spread(spread(pairs.iter().map(|p| (p.next, p.weight)), &mean_next, total))?;

    // Cross-covariance H = Σ w (p - p̄)(q - q̄)ᵀ; R = V diag(1, 1, d) Uᵀ with d = sign det(V Uᵀ) so that a
    // reflection (det = -1, possible for planar or very noisy sets) is replaced by the nearest proper rotation.
    let mut h = Matrix3::zeros();
    for p in pairs {
        h += (p.prev - mean_prev) * (p.next - mean_next).transpose() * p.weight;
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(RegisterError::NonFinite { solver: "Kabsch SVD" });
    };
    let v = v_t.transpose();
    let mut d = Matrix3::identity();
    if (v * u.transpose()).determinant() < 0.0 {
        // Flip the direction of the smallest singular value.
        let smallest =
            (0..3).min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b])).unwrap_or(2);
        d[(smallest, smallest)] = -1.0;
    }
    let r = v * d * u.transpose();
    let t = mean_next - r * mean_prev;
    if !(r.iter().all(|x| x.is_finite()) && t.iter().all(|x| x.is_finite())) {
        return Err(RegisterError::NonFinite { solver: "Kabsch" });
    }
    let sse: f64 = pairs.iter().map(|p| (r * p.prev + t - p.next).norm_squared() * p.weight).sum();
    Ok(Registration {
        next_from_prev: isometry_from_rt(&r, &t),
        inliers: pairs.len(),
        candidates: pairs.len(),
        rmse_m: (sse / total).sqrt(),
        iterations: 1,
        converged: true,
        degeneracy: None,
        eigenvalue_ratio: None,
    })
}

/// Weighted Kabsch/Umeyama on MKP rows: the rigid motion `next_from_prev` minimising
/// `Σ wᵢ ‖R·prevᵢ + t − nextᵢ‖²`.
///
/// `weights` (one per row, e.g. the network's selection scores) default to 1; rows with a non-finite entry or a
/// weight ≤ 0 are ignored. Reflections are corrected (the result is always a proper rotation). Fewer than 3 usable
/// rows, or points that are coincident or collinear ([`COLLINEAR_RATIO`]), give an explicit error instead of an
/// arbitrary rotation.
pub fn kabsch(mkps: &[Mkp], weights: Option<&[f32]>) -> Result<Registration> {
    let pairs = pairs_from_mkps(mkps, weights)?;
    let mut reg = kabsch_pairs(&pairs)?;
    reg.candidates = mkps.len();
    Ok(reg)
}

/// Iteratively reweighted Kabsch: start from the weighted fit with `prior_weights` (e.g. the selection network's
/// scores), then `iterations` times refit with each row's weight = its prior weight × the Geman–McClure weight
/// `(k² / (k² + r²))²` of its residual `r = ‖T·prev − next‖` under the current fit (`k = kernel_m`). Rows far off
/// the consensus fade out smoothly instead of being cut at a threshold, so the result is continuous in the data.
/// Stops early when the motion changes by less than 1e-6 m / 1e-7 rad. Errors as [`kabsch`].
pub fn irls_kabsch(
    mkps: &[Mkp],
    prior_weights: Option<&[f32]>,
    kernel_m: f64,
    iterations: usize,
) -> Result<Registration> {
    if !(kernel_m.is_finite() && kernel_m > 0.0) {
        return Err(RegisterError::InvalidInput(format!("IRLS kernel {kernel_m} m must be positive")));
    }
    let prior = pairs_from_mkps(mkps, prior_weights)?;
    let mut reg = kabsch_pairs(&prior)?;
    let k2 = kernel_m * kernel_m;
    let residual2 = |t: &nalgebra::Isometry3<f64>, p: &Pair| {
        (t * nalgebra::Point3::from(p.prev) - nalgebra::Point3::from(p.next)).norm_squared()
    };
    let mut pairs = prior.clone();
    for it in 0..iterations {
        let t = reg.next_from_prev;
        for (p, w0) in pairs.iter_mut().zip(&prior) {
            p.weight = w0.weight * gm_weight(residual2(&t, p), k2);
        }
        let next = kabsch_pairs(&pairs)?;
        let delta = next.next_from_prev.inverse() * t;
        reg = next;
        reg.iterations = it + 2;
        if delta.translation.vector.norm() < 1e-6 && delta.rotation.angle() < 1e-7 {
            break;
        }
    }
    reg.candidates = mkps.len();
    reg.inliers = prior.iter().filter(|p| residual2(&reg.next_from_prev, p) < k2).count();
    Ok(reg)
}
