/// Why a registration produced no estimate, or why its input was refused.
///
/// Everything except [`RegisterError::InvalidInput`] is a property of the *data* (too few matches, a degenerate
/// point set, an empty scan): an odometry loop should fall back (e.g. to constant velocity) and carry on.
/// [`RegisterError::is_no_estimate`] tells the two kinds apart.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegisterError {
    /// Fewer usable correspondences (finite, positive weight) than the solver needs.
    #[error("no estimate: {found} usable correspondences, at least {needed} needed")]
    TooFewCorrespondences {
        /// Usable correspondences found.
        found: usize,
        /// Minimum the solver needs.
        needed: usize,
    },
    /// The correspondences do not fix a rigid motion: all points (nearly) coincident or on one line.
    #[error(
        "no estimate: correspondences are degenerate ({what}; spread ratio {ratio:.2e} below {limit:.1e})"
    )]
    DegenerateCorrespondences {
        /// What is degenerate ("collinear", "coincident", "ill-conditioned linear system").
        what: &'static str,
        /// The measured ratio (second / largest singular value of the point spread, or an inverse condition).
        ratio: f64,
        /// The limit under which the set counts as degenerate.
        limit: f64,
    },
    /// RANSAC found no motion that at least `needed` correspondences agree with.
    #[error(
        "no estimate: RANSAC consensus of {inliers} of {total} correspondences, at least {needed} needed"
    )]
    NoConsensus {
        /// Inliers of the best hypothesis.
        inliers: usize,
        /// Correspondences tried.
        total: usize,
        /// Minimum consensus.
        needed: usize,
    },
    /// A scan with (almost) no points left after range filtering and downsampling.
    #[error("no estimate: {which} scan has {points} points after filtering, at least {needed} needed")]
    EmptyScan {
        /// "source" or "target".
        which: &'static str,
        /// Points left.
        points: usize,
        /// Minimum needed.
        needed: usize,
    },
    /// ICP found too few correspondences within the search distance (scans do not overlap, or the initial guess
    /// is far off).
    #[error(
        "no estimate: {found} ICP correspondences within {max_distance_m:.2} m, at least {needed} needed"
    )]
    TooFewMatches {
        /// Correspondences found.
        found: usize,
        /// The search distance.
        max_distance_m: f64,
        /// Minimum needed.
        needed: usize,
    },
    /// The solver produced a non-finite value (never returned as a pose).
    #[error("no estimate: the {solver} solver produced a non-finite value")]
    NonFinite {
        /// Which solver.
        solver: &'static str,
    },
    /// The caller passed inconsistent input (not a property of the data): a weight per correspondence is missing,
    /// a configuration value is out of range.
    #[error("invalid input: {0}")]
    InvalidInput(String),
}

impl RegisterError {
    /// True when the data did not allow an estimate (fall back and continue); false for caller errors.
    pub fn is_no_estimate(&self) -> bool {
        !matches!(self, Self::InvalidInput(_))
    }
}
