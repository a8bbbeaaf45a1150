/// Why a trajectory (or a pair of them) cannot be evaluated. Each variant names the trajectory and, where there is
/// one, the pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// Two lists that must have the same length do not.
    #[error("{what}: {left} vs {right} entries")]
    LengthMismatch {
        /// What was being combined.
        what: &'static str,
        /// Length of the first list.
        left: usize,
        /// Length of the second list.
        right: usize,
    },
    /// A pose that cannot be evaluated: a non-finite number, or a rotation that is not a unit quaternion / proper
    /// rotation.
    #[error("{trajectory} pose {index}: {problem}")]
    BadPose {
        /// Which trajectory ("ground truth", "estimate").
        trajectory: &'static str,
        /// 0-based frame index.
        index: usize,
        /// What is wrong with it.
        problem: String,
    },
    /// An empty trajectory.
    #[error("{trajectory}: no poses to evaluate")]
    EmptyTrajectory {
        /// Which trajectory ("ground truth", "estimate").
        trajectory: &'static str,
    },
}
