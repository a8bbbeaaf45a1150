//! LodoNet's learned half (Zheng et al., §3.4): the MKP selection, rotation and translation networks, trained and
//! run on the CPU with tch (libtorch).
//!
//! - [`data`]: the MKP dataset files (`lodo preprocess` output), loading, checking, and synthetic datasets.
//! - [`nets`]: the three networks as `nn::ModuleT` structs (PointNet without T-Net).
//! - [`train`]: alternating training, validation, CSV, best checkpoint, exact resume.
//! - [`LodoNet`]: a trained model from a run folder; `predict(rows, mask) -> next_from_prev`.
//! - [`Odometry`]: streaming `push(scan) -> motion` over any [`MkpFrontEnd`].
//!
//! A model's interface, on fresh (untrained) networks: MKP rows in, one motion `next_from_prev` out. A trained
//! one comes from [`LodoNet::load`] (a `lodo train` run folder) or `lodo::shipped`.
//!
//! ```
//! # fn main() -> Result<(), lodo_model::ModelError> {
//! use lodo_model::model::Networks;
//! use lodo_model::{LodoConfig, LodoNet};
//!
//! tch::manual_seed(7);
//! let config = LodoConfig::default();
//! let model = LodoNet::from_networks(Networks::new(&config.model), config);
//! // 300 MKPs: a point of scan i and the same point in scan i+1 (here a motion of 0.8 m forward).
//! let rows: Vec<[f32; 6]> = (0..300)
//!     .map(|k| {
//!         let a = k as f32 * 0.37;
//!         let p = [12.0 * a.cos(), 12.0 * a.sin(), (k % 7) as f32 * 0.4 - 1.5];
//!         [p[0], p[1], p[2], p[0] - 0.8, p[1], p[2]]
//!     })
//!     .collect();
//! let next_from_prev = model.predict(&rows, None)?;
//! let scores = model.scores(&rows, None)?; // the selection network's score of every row
//! assert_eq!(scores.len(), rows.len());
//! assert!(next_from_prev.translation.vector.iter().all(|v| v.is_finite()));
//! # Ok(())
//! # }
//! ```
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
