//! Matched keypoint pairs (MKPs) and the streaming LodoNet front end.
//!
//! - [`FrontEnd`]: push scans one by one; each frame is projected ([`lodo_range`]), completed and equalized
//!   ([`lodo_depth`]), and gets SIFT keypoints + descriptors ([`lodo_keypoints`]) **once**; the previous frame's
//!   features are kept and matched against the new frame's, so each frame's descriptors serve both pairs it belongs
//!   to. [`FrontEnd::push`] returns `None` for the first frame and a [`PairResult`] afterwards: either the pair's
//!   [`Mkps`] or an explicit [`NoEstimate`] reason (empty scan, every point out of range, fewer than
//!   [`FrontEndConfig::min_mkps`] MKPs) — never a panic and never a silently zero-filled tensor.
//! - [`FrameProcessor`] + [`match_frames`]: the same two stages separately, for parallel batch processing (rayon
//!   across frames in `lodo preprocess`).
//! - [`Mkps`]: rows `[x, y, z in LiDAR frame i, x, y, z in LiDAR frame i+1]`, the exact source points of the two
//!   keypoint pixels (matches on filled, "fake", pixels are dropped), sorted most distinctive first (Lowe ratio),
//!   with per-row [`MkpInfo`]; [`Mkps::to_tensor`] gives the fixed-size tensor + mask; [`Mkps::residuals_m`] the
//!   ground-truth residuals `‖next_from_prev · p_i − p_{i+1}‖` behind the selection labels ([`Mkps::labels`]).
//! - [`SequenceDataset`]: one safetensors file per sequence (`mkps`, `mask`, `residual_m`, `next_from_prev`), see
//!   [`dataset`].
//!
//! - [`guided`]: where a pair's own coarse motion (RANSAC on its MKPs, checked against the range images) is
//!   large, a second matching pass searches each keypoint where that motion puts it ([`GuidedMatching`]).
//!
//! Two scans of a textured room, the second turned by 3°, through the streaming front end:
//!
//! ```
//! # fn main() -> Result<(), lodo_mkp::MkpError> {
//! use lodo_mkp::{DEFAULT_RESIDUAL_THRESHOLD_M, FrontEnd, FrontEndConfig};
//! use nalgebra::{Isometry3, Vector3};
//!
//! // An HDL-64E-like sensor (64 rings over +2°…−24.8°, 1024 steps) in a room whose walls are at a range
//! // that varies with azimuth and height; `turn` rad is the sensor's yaw in the room.
//! let scan = |turn: f32| -> Vec<[f32; 4]> {
//!     let mut points = Vec::new();
//!     for ring in 0..64 {
//!         let pitch = (2.0 - 26.8 * ring as f32 / 63.0).to_radians();
//!         for step in 0..1024 {
//!             let yaw = step as f32 / 1024.0 * std::f32::consts::TAU - std::f32::consts::PI;
//!             let a = yaw + turn;
//!             let r = 12.0 + 3.0 * (5.0 * a).sin() * (9.0 * pitch).cos() + 1.5 * (13.0 * a + 4.0 * pitch).sin();
//!             points.push([r * pitch.cos() * yaw.cos(), r * pitch.cos() * yaw.sin(), r * pitch.sin(), 0.5]);
//!         }
//!     }
//!     points
//! };
//! let turn = 3f32.to_radians();
//! let mut front_end = FrontEnd::new(FrontEndConfig::default())?;
//! assert!(front_end.push(&scan(0.0))?.is_none()); // the first scan: no pair yet
//! let pair = front_end.push(&scan(turn))?.expect("a pair from the second scan on");
//! let mkps = pair.mkps().expect("enough MKPs");
//! // The sensor turned left by 3°, so a point's azimuth falls by 3° from scan i to scan i+1.
//! let next_from_prev = Isometry3::rotation(Vector3::z() * -f64::from(turn));
//! let good = mkps.count_good(&next_from_prev, DEFAULT_RESIDUAL_THRESHOLD_M);
//! assert!(good * 10 >= mkps.len() * 3, "{good} of {} MKPs agree with the turn", mkps.len());
//! // RANSAC on the rows (lodo-register) gives the turn back.
//! let estimate = lodo_register::ransac(&mkps.rows, None, &lodo_register::RansacConfig::default())
//!     .expect("a consensus");
//! let error = estimate.registration.next_from_prev.inverse() * next_from_prev;
//! assert!(error.rotation.angle().to_degrees() < 0.2 && error.translation.vector.norm() < 0.05);
//! # Ok(())
//! # }
//! ```
//!
//! Architecture invariant: no OpenCV here (it stays behind `lodo-keypoints`), no libtorch, no `lodo-kitti`;
//! `lodo-register` only for RANSAC in the guided stage.
// `!(x > y)` is deliberate throughout: it is also true for NaN, which must be rejected.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod dataset;
mod error;
mod frontend;
pub mod guided;
mod mkps;

pub use dataset::{
    PairStatus, SequenceDataset, made_with_vertical_slide, slide_reference_of, slide_steepness_of,
};
pub use error::MkpError;
pub use frontend::{
    FrameFeatures, FrameProcessor, FrameStatus, FrameTiming, FrontEnd, FrontEndConfig, GroundExclusion,
    GroundPlane, LEGACY_SLIDE_STEEPNESS, MatchSearch, NoEstimate, PairFrame, PairOutcome, PairResult,
    PairStats, Preset, SlideReference, TILT_MAX_ROWS, TILT_MIN_ROWS, TILT_SECTORS, match_frames,
};
pub use guided::{GuidedMatching, GuidedStats, SweepSteps};
pub use lodo_keypoints::opencv_single_threaded;
pub use lodo_range::{GroundConfig, RangeError, Sensor};
pub use mkps::{DEFAULT_RESIDUAL_THRESHOLD_M, MkpInfo, Mkps, ROWS_PER_PAIR, residual_m};

/// Result alias for this crate.
pub type Result<T, E = MkpError> = std::result::Result<T, E>;
