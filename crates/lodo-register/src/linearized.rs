//! The paper's linearized small-motion system (LodoNet §3.2), iterated to convergence.
//!
//! For a small motion, `next ≈ prev + ω × prev + b`. Stacking `[−[prev]×, I] · [ω; b] = next − prev` over all
//! MKPs gives the overdetermined linear system whose normal equations are the paper's
//! `[α, β, γ, b]ᵀ = −(Σ Qᵢ)⁻¹ Σ qᵢ` (the paper orders the angles z, y, x and uses the opposite angle sign).
//! We solve the stacked system by column-pivoted QR (faer) rather than forming `Σ Qᵢ`, which squares the
//! condition number, then apply the increment on the left, re-linearize about the new estimate and repeat until
//! the increment is below the tolerance. One step is exact only for infinitesimal motions; iterating makes it
//! Gauss–Newton on the point-to-point cost, so it converges to the same motion as Kabsch.

use faer::Mat;
use faer::prelude::SolveLstsq;
use nalgebra::{Isometry3, Vector6};

use crate::geometry::{exp_increment, is_finite};
use crate::kabsch::pairs_from_mkps;
use crate::{Mkp, RegisterError, Registration, Result};

/// Settings of the iterated linearized solver.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearizedConfig {
    /// Maximum re-linearizations.
    pub max_iterations: usize,
    /// Stop when the increment's rotation (rad) plus translation (m) is below this.
    pub tolerance: f64,
    /// Smallest accepted |R₆₆| / |R₁₁| of the pivoted QR (inverse condition estimate); below it the system does
    /// not fix all six degrees of freedom.
    pub min_inverse_condition: f64,
    /// When set, iteratively reweight with a Geman–McClure kernel of this scale (metres) on each MKP's residual,
    /// so gross outliers fade out; `None` is the paper's plain least squares.
    pub robust_kernel_m: Option<f64>,
}

impl Default for LinearizedConfig {
    fn default() -> Self {
        Self { max_iterations: 20, tolerance: 1e-9, min_inverse_condition: 1e-7, robust_kernel_m: None }
    }
}

/// Solve for `next_from_prev` from MKP rows with the iterated linearized system. `weights` as in
/// [`crate::kabsch()`]. With `max_iterations = 1` this is the paper's single closed-form step.
pub fn linearized(mkps: &[Mkp], weights: Option<&[f32]>, config: &LinearizedConfig) -> Result<Registration> {
    let pairs = pairs_from_mkps(mkps, weights)?;
    if pairs.len() < 3 {
        return Err(RegisterError::TooFewCorrespondences { found: pairs.len(), needed: 3 });
    }
    let mut pose = Isometry3::identity();
    let mut converged = false;
    let mut iterations = 0;
    for _ in 0..config.max_iterations.max(1) {
        iterations += 1;
        let m = pairs.len();
        let mut a = Mat::<f64>::zeros(3 * m, 6);
        let mut b = Mat::<f64>::zeros(3 * m, 1);
        for (i, p) in pairs.iter().enumerate() {
            let x = pose * nalgebra::Point3::from(p.prev);
            let robust = match config.robust_kernel_m {
                Some(k) => {
                    let e2 = (p.next - x.coords).norm_squared();
                    let k2 = k * k;
                    (k2 / (k2 + e2)).powi(2)
                }
                None => 1.0,
            };
            let sw = (p.weight * robust).sqrt();
            // Rows of [−[x]×, I]: −[x]× = [[0, x3, −x2], [−x3, 0, x1], [x2, −x1, 0]].
            let rows = [[0.0, x.z, -x.y], [-x.z, 0.0, x.x], [x.y, -x.x, 0.0]];
            for (r, row) in rows.iter().enumerate() {
                for (c, v) in row.iter().enumerate() {
                    a[(3 * i + r, c)] = v * sw;
                }
                a[(3 * i + r, 3 + r)] = sw;
                b[(3 * i + r, 0)] = (p.next[r] - x[r]) * sw;
            }
        }
        let qr = a.col_piv_qr();
        let r = qr.thin_R();
        let r_max = r[(0, 0)].abs();
        let r_min = r[(5, 5)].abs();
        let inv_cond = if r_max > 0.0 { r_min / r_max } else { 0.0 };
        if inv_cond.is_nan() || inv_cond < config.min_inverse_condition {
            return Err(RegisterError::DegenerateCorrespondences {
                what: "ill-conditioned linear system (collinear or coincident points)",
                ratio: inv_cond,
                limit: config.min_inverse_condition,
            });
        }
        let x = qr.solve_lstsq(&b);
        let delta = Vector6::from_fn(|i, _| x[(i, 0)]);
        if !delta.iter().all(|v| v.is_finite()) {
            return Err(RegisterError::NonFinite { solver: "linearized" });
        }
        pose = exp_increment(&delta) * pose;
        let step = delta.fixed_rows::<3>(0).norm() + delta.fixed_rows::<3>(3).norm();
        if step < config.tolerance && (config.robust_kernel_m.is_none() || iterations > 3) {
            converged = true;
            break;
        }
    }
    if !is_finite(&pose) {
        return Err(RegisterError::NonFinite { solver: "linearized" });
    }
    let total: f64 = pairs.iter().map(|p| p.weight).sum();
    let sse: f64 = pairs
        .iter()
        .map(|p| ((pose * nalgebra::Point3::from(p.prev)).coords - p.next).norm_squared() * p.weight)
        .sum();
    Ok(Registration {
        next_from_prev: pose,
        inliers: pairs.len(),
        candidates: mkps.len(),
        rmse_m: (sse / total).sqrt(),
        iterations,
        converged,
        degeneracy: None,
        eigenvalue_ratio: None,
    })
}
