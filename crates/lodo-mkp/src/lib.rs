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
    PairStats, Preset, SlideReference, match_frames,
};
pub use guided::{GuidedMatching, GuidedStats, SweepSteps};
pub use lodo_keypoints::opencv_single_threaded;
pub use lodo_range::{GroundConfig, RangeError, Sensor};
pub use mkps::{DEFAULT_RESIDUAL_THRESHOLD_M, MkpInfo, Mkps, ROWS_PER_PAIR, residual_m};

/// Result alias for this crate.
pub type Result<T, E = MkpError> = std::result::Result<T, E>;
