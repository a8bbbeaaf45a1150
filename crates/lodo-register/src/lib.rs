//! Registration for lodo: the closed-form and ICP solvers that LodoNet is compared with, and a hybrid that uses
//! the same matched keypoint pairs (MKPs) as the network.
//!
//! * On MKP rows (`[f32; 6]`: xyz in frame i, xyz in frame i+1): weighted Kabsch/Umeyama ([`kabsch()`]),
//!   RANSAC around it ([`ransac()`]), and the paper's linearized small-motion system iterated to convergence
//!   ([`linearized()`]). Weights are an input, so the network's selection scores can drive them.
//! * On whole scans: [`PreparedScan`] (range filter, voxel hash grid with normals and covariances, source
//!   downsampling) and [`register`] (point-to-point, point-to-plane, GICP; Geman–McClure kernel;
//!   degeneracy-aware steps). [`IcpOdometry`] streams scans with a constant-velocity guess and KISS-ICP's adaptive
//!   threshold against a window of the last scans (or a persistent [`VoxelMap`], [`register_to_map`]); the
//!   hybrid passes an MKP estimate as its initial guess.
//!
//! Every estimate is `next_from_prev: Isometry3<f64>` (maps points of frame i into frame i+1). When the data do
//! not determine a motion (fewer than 3 MKPs, collinear points, empty scans) the result is an explicit
//! [`RegisterError`], never NaN or a panic; directions a scan pair cannot constrain (a featureless corridor) are
//! flagged in [`Registration::degeneracy`] and kept at the initial guess.
//!
//! Architecture invariant: depends on no other lodo crate but `lodo-range` (its profile correlation,
//! [`lodo_range::circular_shifts`], for the yaw hypotheses of [`recovery`]; it works on plain arrays) and on
//! neither OpenCV nor libtorch.
//!
//! The motion between two frames from matched point pairs (MKPs: x, y, z in frame i, then in frame i+1):
//!
//! ```
//! # fn main() -> Result<(), lodo_register::RegisterError> {
//! use lodo_register::{Mkp, kabsch};
//! use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
//!
//! let truth = Isometry3::from_parts(
//!     Translation3::new(0.8, 0.05, 0.01),
//!     UnitQuaternion::from_euler_angles(0.0, 0.002, 0.01),
//! );
//! let mkps: Vec<Mkp> = (0..50)
//!     .map(|i| {
//!         let p = Point3::new((i % 10) as f64 * 2.0 - 9.0, (i / 10) as f64 * 3.0 - 6.0, (i % 3) as f64 - 1.0);
//!         let q = truth * p;
//!         [p.x as f32, p.y as f32, p.z as f32, q.x as f32, q.y as f32, q.z as f32]
//!     })
//!     .collect();
//! let fit = kabsch(&mkps, None)?;
//! assert!((fit.next_from_prev.translation.vector - truth.translation.vector).norm() < 1e-4);
//! assert!(fit.next_from_prev.rotation.angle_to(&truth.rotation) < 1e-5);
//! # Ok(()) }
//! ```

mod error;
pub mod geometry;
mod grid;
mod icp;
mod kabsch;
mod linearized;
mod map;
mod odometry;
mod ransac;
pub mod recovery;
mod types;

pub use error::RegisterError;
pub use grid::{GICP_EPSILON, PrepareConfig, PreparedScan};
pub use icp::{IcpConfig, IcpMethod, register, register_to_map};
pub use kabsch::{COINCIDENT_SPREAD_M, COLLINEAR_RATIO, irls_kabsch, kabsch};
pub use linearized::{LinearizedConfig, linearized};
pub use map::{VoxelMap, VoxelMapConfig};
pub use odometry::{
    AdaptiveThreshold, FIT_SHARE_DROP, IcpOdometry, IcpOdometryConfig, OdometryStep, PreparedInput,
};
pub use ransac::{RansacConfig, RansacEstimate, ransac};
pub use recovery::RecoveryConfig;
pub use types::{Degeneracy, Mkp, Registration};

/// Result alias for this crate.
pub type Result<T, E = RegisterError> = std::result::Result<T, E>;
