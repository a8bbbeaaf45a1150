use nalgebra::Isometry3;

/// One matched keypoint pair (MKP): `[x, y, z]` in frame i, then `[x, y, z]` of the same point in frame i+1, metres.
/// This is the row layout of the paper's `[m, 6]` MKP matrix.
pub type Mkp = [f32; 6];

/// A motion estimate between two frames, with the figures needed to judge it.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// The motion mapping points of frame i (the earlier scan) into frame i+1.
    pub next_from_prev: Isometry3<f64>,
    /// Correspondences that support the estimate (RANSAC inliers, ICP matches within the final search distance).
    pub inliers: usize,
    /// Correspondences considered (MKPs given, or source points of an ICP).
    pub candidates: usize,
    /// Root-mean-square residual over the supporting correspondences, metres (point-to-plane distance for
    /// point-to-plane ICP).
    pub rmse_m: f64,
    /// Iterations used (RANSAC hypotheses, Gauss–Newton steps).
    pub iterations: usize,
    /// False when an iterative solver stopped at its iteration limit instead of converging.
    pub converged: bool,
    /// Directions the data could not constrain (e.g. along a featureless corridor): the estimate keeps the
    /// initial guess there. `None` when the problem was well conditioned.
    pub degeneracy: Option<Degeneracy>,
    /// ICP only: smallest / largest eigenvalue of the range-scaled Gauss–Newton Hessian at the last step (how
    /// well the geometry constrains all six directions; the degeneracy limit applies to it).
    pub eigenvalue_ratio: Option<f64>,
}

/// Weakly constrained directions found in an ICP problem (the Hessian's small eigenvalues, rotation scaled by the
/// scan's mean range so both parts are in metres).
#[derive(Debug, Clone, PartialEq)]
pub struct Degeneracy {
    /// How many of the 6 directions were below the limit (and kept at the initial guess).
    pub directions: usize,
    /// Smallest / largest eigenvalue of the scaled Hessian.
    pub eigenvalue_ratio: f64,
}
