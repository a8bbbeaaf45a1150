//! ICP between two prepared scans: point-to-point, point-to-plane and GICP, with a Geman–McClure robust kernel,
//! Gauss–Newton steps on SE(3), and degeneracy-aware updates (solution remapping: directions the Hessian does not
//! constrain keep the initial guess instead of drifting).

use nalgebra::{Isometry3, Matrix3, Matrix6, SymmetricEigen, Translation3, Vector3, Vector6};
use rayon::prelude::*;

use crate::geometry::{exp_increment, is_finite, skew};
use crate::grid::{PreparedScan, Target};
use crate::map::VoxelMap;
use crate::{Degeneracy, RegisterError, Registration, Result};

/// Which ICP cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IcpMethod {
    /// Point to point (Besl & McKay): ‖T·q − p‖².
    PointToPoint,
    /// Point to plane (Chen & Medioni): (n·(T·q − p))².
    PointToPlane,
    /// Generalized ICP (Segal et al.): dᵀ (C_p + R C_q Rᵀ)⁻¹ d with plane-like covariances.
    Gicp,
}

/// ICP settings (per registration).
#[derive(Debug, Clone, PartialEq)]
pub struct IcpConfig {
    /// The cost.
    pub method: IcpMethod,
    /// Gauss–Newton iterations at most.
    pub max_iterations: usize,
    /// Converged when the increment's rotation (rad) × mean range + translation (m) is below this, metres.
    pub tolerance_m: f64,
    /// Correspondences farther apart than this are ignored, metres.
    pub max_correspondence_m: f64,
    /// Geman–McClure kernel scale, metres: residual r gets weight (k² / (k² + r²))².
    pub kernel_m: f64,
    /// Fewer matches than this: no estimate.
    pub min_matches: usize,
    /// A direction of the (range-scaled) Hessian with eigenvalue below this fraction of the largest counts as
    /// unconstrained and keeps the initial guess.
    pub degeneracy_ratio: f64,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            method: IcpMethod::PointToPlane,
            max_iterations: 40,
            tolerance_m: 5e-4,
            max_correspondence_m: 1.0,
            kernel_m: 0.3,
            min_matches: 50,
            degeneracy_ratio: 2e-3,
        }
    }
}

#[derive(Clone, Copy)]
struct Acc {
    h: Matrix6<f64>,
    g: Vector6<f64>,
    sse: f64,
    wsum: f64,
    n: usize,
}

impl Acc {
    fn zero() -> Self {
        Self { h: Matrix6::zeros(), g: Vector6::zeros(), sse: 0.0, wsum: 0.0, n: 0 }
    }
    fn merge(mut self, o: Acc) -> Acc {
        self.h += o.h;
        self.g += o.g;
        self.sse += o.sse;
        self.wsum += o.wsum;
        self.n += o.n;
        self
    }
}

/// Geman–McClure weight `(k² / (k² + r²))²` of a squared residual `r2` for the squared scale `k2`.
#[inline]
pub(crate) fn gm_weight(r2: f64, k2: f64) -> f64 {
    let w = k2 / (k2 + r2);
    w * w
}

/// Normal equations at `pose` (target_from_source) for a left increment about `origin` (target frame).
fn accumulate(
    source: &PreparedScan,
    target: &impl Target,
    pose: &Isometry3<f64>,
    origin: &Vector3<f64>,
    config: &IcpConfig,
) -> Acc {
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let rf = r.cast::<f32>();
    let tf = pose.translation.vector.cast::<f32>();
    let max_d = (config.max_correspondence_m as f32).min(target.max_search_radius_m());
    let k2 = config.kernel_m * config.kernel_m;
    source
        .source
        .par_chunks(512)
        .enumerate()
        .map(|(chunk_i, chunk)| {
            let mut acc = Acc::zero();
            for (j, q) in chunk.iter().enumerate() {
                let y = rf * q + tf;
                let Some((_, idx)) = target.nearest(&y, max_d) else { continue };
                let idx = idx as usize;
                let yd = y.cast::<f64>();
                let p = target.point(idx).cast::<f64>();
                let d = yd - p;
                // Jacobian of T·q under a left increment [ω; t] about the origin o: [−[y − o]×, I].
                let yo = yd - origin;
                let jr = -skew(&yo);
                match config.method {
                    IcpMethod::PointToPoint => {
                        let w = gm_weight(d.norm_squared(), k2);
                        let mut j = nalgebra::Matrix3x6::zeros();
                        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&jr);
                        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
                        acc.h += j.transpose() * j * w;
                        acc.g += j.transpose() * d * w;
                        acc.sse += d.norm_squared();
                    }
                    IcpMethod::PointToPlane => {
                        let Some((n, _)) = target.surface(idx) else { continue };
                        let n = n.cast::<f64>();
                        let e = n.dot(&d);
                        let w = gm_weight(e * e, k2);
                        let mut j = Vector6::zeros();
                        j.fixed_rows_mut::<3>(0).copy_from(&yo.cross(&n));
                        j.fixed_rows_mut::<3>(3).copy_from(&n);
                        acc.h += j * j.transpose() * w;
                        acc.g += j * (e * w);
                        acc.sse += e * e;
                    }
                    IcpMethod::Gicp => {
                        let Some((_, cp)) = target.surface(idx) else { continue };
                        let si = source.source_cell[chunk_i * 512 + j] as usize;
                        let cq =
                            source.geometry(si).surface.map_or(Matrix3::identity(), |(_, c)| c.cast::<f64>());
                        let cp = cp.cast::<f64>();
                        let Some(m) = (cp + r * cq * r.transpose()).try_inverse() else { continue };
                        let w = gm_weight(d.norm_squared(), k2);
                        let mut j = nalgebra::Matrix3x6::zeros();
                        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&jr);
                        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
                        let jtm = j.transpose() * m;
                        acc.h += jtm * j * w;
                        acc.g += jtm * d * w;
                        acc.sse += d.norm_squared();
                    }
                }
                acc.wsum += 1.0;
                acc.n += 1;
            }
            acc
        })
        .reduce(Acc::zero, Acc::merge)
}

/// Solve H δ = −g on the range-scaled problem, zeroing directions with eigenvalue below `ratio`·λ_max.
fn remapped_step(h: &Matrix6<f64>, g: &Vector6<f64>, scale_m: f64, ratio: f64) -> (Vector6<f64>, usize, f64) {
    let l = scale_m.max(1.0);
    let d = Vector6::new(l, l, l, 1.0, 1.0, 1.0);
    let di = d.map(|v| 1.0 / v);
    let hs = Matrix6::from_fn(|i, j| h[(i, j)] * di[i] * di[j]);
    let gs = g.component_mul(&di);
    let eig = SymmetricEigen::new(hs);
    let lmax = eig.eigenvalues.iter().cloned().fold(0.0f64, f64::max);
    let lmin = eig.eigenvalues.iter().cloned().fold(f64::INFINITY, f64::min);
    let mut step = Vector6::zeros();
    let mut degenerate = 0;
    for k in 0..6 {
        let lambda = eig.eigenvalues[k];
        let v = eig.eigenvectors.column(k);
        if lmax > 0.0 && lambda > ratio * lmax {
            step -= v * (v.dot(&gs) / lambda);
        } else {
            degenerate += 1;
        }
    }
    let ratio_out = if lmax > 0.0 { (lmin / lmax).max(0.0) } else { 0.0 };
    (step.component_mul(&di), degenerate, ratio_out)
}

/// Register scan `next` against scan `prev`: find `next_from_prev` (maps points of `prev`'s frame into `next`'s),
/// starting from `guess_next_from_prev` (e.g. constant velocity). Internally `next`'s source points are aligned
/// to `prev`'s target grid.
pub fn register(
    prev: &PreparedScan,
    next: &PreparedScan,
    guess_next_from_prev: &Isometry3<f64>,
    config: &IcpConfig,
) -> Result<Registration> {
    register_to(prev, next, guess_next_from_prev, config, false)
}

/// Register scan `next` against a persistent [`VoxelMap`] (in its own frame, "map"): the result's
/// `next_from_prev` is `next_from_map`, starting from `guess_next_from_map`. The steps are linearized about the
/// sensor's guessed position in the map, not the map's origin, which may be kilometres away.
pub fn register_to_map(
    map: &VoxelMap,
    next: &PreparedScan,
    guess_next_from_map: &Isometry3<f64>,
    config: &IcpConfig,
) -> Result<Registration> {
    register_to(map, next, guess_next_from_map, config, true)
}

/// How many of `next`'s source points (every `stride`-th) land within `max_d` (capped at the target's exact
/// search radius) of a target point at the guess `guess_next_from_target`: a cheap score of an initial guess,
/// without any ICP step.
pub(crate) fn support(
    target: &impl Target,
    next: &PreparedScan,
    guess_next_from_target: &Isometry3<f64>,
    max_d: f32,
    stride: usize,
) -> usize {
    let pose = guess_next_from_target.inverse().cast::<f32>();
    let max_d = max_d.min(target.max_search_radius_m());
    next.source
        .par_chunks(512 * stride.max(1))
        .map(|chunk| {
            chunk
                .iter()
                .step_by(stride.max(1))
                .filter(|q| target.nearest(&(pose * nalgebra::Point3::from(**q)).coords, max_d).is_some())
                .count()
        })
        .sum()
}

/// The Gauss–Newton loop of [`register`] and [`register_to_map`]; `about_sensor`: linearize about the guessed
/// sensor position instead of the target frame's origin.
fn register_to(
    prev: &impl Target,
    next: &PreparedScan,
    guess_next_from_prev: &Isometry3<f64>,
    config: &IcpConfig,
    about_sensor: bool,
) -> Result<Registration> {
    if !(config.max_correspondence_m > 0.0
        && config.kernel_m > 0.0
        && config.max_correspondence_m.is_finite())
    {
        return Err(RegisterError::InvalidInput(format!(
            "ICP needs positive finite distances (max correspondence {} m, kernel {} m)",
            config.max_correspondence_m, config.kernel_m
        )));
    }
    let needed = config.min_matches.max(6);
    if prev.len() < needed {
        return Err(RegisterError::EmptyScan { which: "previous", points: prev.len(), needed });
    }
    if next.source_len() < needed {
        return Err(RegisterError::EmptyScan { which: "next", points: next.source_len(), needed });
    }
    if !is_finite(guess_next_from_prev) {
        return Err(RegisterError::InvalidInput("non-finite initial guess".into()));
    }
    let mut pose = guess_next_from_prev.inverse(); // prev_from_next
    pose.rotation.renormalize();
    let origin = if about_sensor { pose.translation.vector } else { Vector3::zeros() };
    let to_origin = Translation3::from(origin);
    let scale = next.mean_range_m;
    let mut converged = false;
    let mut iterations = 0;
    let mut degeneracy = None;
    let mut eigen_ratio = 0.0;
    for _ in 0..config.max_iterations.max(1) {
        iterations += 1;
        let acc = accumulate(next, prev, &pose, &origin, config);
        if acc.n < needed {
            return Err(RegisterError::TooFewMatches {
                found: acc.n,
                max_distance_m: config.max_correspondence_m,
                needed,
            });
        }
        let (delta, bad, ratio) = remapped_step(&acc.h, &acc.g, scale, config.degeneracy_ratio);
        if !delta.iter().all(|v| v.is_finite()) {
            return Err(RegisterError::NonFinite { solver: "ICP" });
        }
        eigen_ratio = ratio;
        degeneracy = (bad > 0).then_some(Degeneracy { directions: bad, eigenvalue_ratio: ratio });
        pose = if about_sensor {
            to_origin * exp_increment(&delta) * to_origin.inverse() * pose
        } else {
            exp_increment(&delta) * pose
        };
        // Products of unit quaternions drift off the unit sphere; a guess composed from a long chain of poses
        // (the voxel map's frame) brings its own drift, which a non-unit rotation then scales into the map.
        pose.rotation.renormalize_fast();
        let step = delta.fixed_rows::<3>(0).norm() * scale.max(1.0) + delta.fixed_rows::<3>(3).norm();
        if step < config.tolerance_m {
            converged = true;
            break;
        }
    }
    if !is_finite(&pose) {
        return Err(RegisterError::NonFinite { solver: "ICP" });
    }
    let fin = accumulate(next, prev, &pose, &origin, config);
    if fin.n < needed {
        return Err(RegisterError::TooFewMatches {
            found: fin.n,
            max_distance_m: config.max_correspondence_m,
            needed,
        });
    }
    Ok(Registration {
        next_from_prev: pose.inverse(),
        inliers: fin.n,
        candidates: next.source_len(),
        rmse_m: (fin.sse / fin.n as f64).sqrt(),
        iterations,
        converged,
        degeneracy,
        eigenvalue_ratio: Some(eigen_ratio),
    })
}
