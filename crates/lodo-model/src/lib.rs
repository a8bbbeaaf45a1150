//! LodoNet's learned half (Zheng et al., §3.4): the MKP selection, rotation and translation networks, trained and
//! run on the CPU with tch (libtorch).
//!
//! - [`data`]: the MKP dataset files (`lodo preprocess` output), loading, checking, and synthetic datasets.
//! - [`nets`]: the three networks as `nn::ModuleT` structs (PointNet without T-Net).
//! - [`train`]: alternating training, validation, CSV, best checkpoint, exact resume.
//! - [`LodoNet`]: a trained model from a run folder; `predict(rows, mask) -> next_from_prev`.
//! - [`Odometry`]: streaming `push(scan) -> motion` over any [`MkpFrontEnd`].
//!
//! See `docs/model.md` for the design decisions (quaternion convention, augmentation ratio, training schedule).
//!
//! Architecture invariant: this is the only lodo crate that links libtorch. It depends on lodo-kitti (atomic
//! writes), lodo-mkp (the streaming front end behind [`Odometry::with_front_end`]; OpenCV comes in only through
//! it) and lodo-register (the IRLS Kabsch solve of [`config::ModelConfig::geometry_prior`]), and on no other lodo
//! crate.

mod adam;
pub mod config;
pub mod data;
mod error;
mod infer;
pub mod model;
pub mod nets;
pub mod quat;
mod stream;
pub mod train;

pub use config::LodoConfig;
pub use error::ModelError;
pub use infer::{LodoNet, set_inference_threads};
pub use stream::{MkpFrontEnd, MotionEstimate, MotionSource, Odometry};

/// Result alias for this crate.
pub type Result<T, E = ModelError> = std::result::Result<T, E>;
