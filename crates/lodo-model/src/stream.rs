//! Streaming odometry: one scan in, one motion out, for users who embed lodo in a robot.

use nalgebra::Isometry3;

use crate::infer::LodoNet;
use crate::{ModelError, Result};

/// A front end that turns consecutive scans into MKP rows (implemented for `lodo_mkp::FrontEnd` by the caller
/// crate, or by anything that can match keypoints).
pub trait MkpFrontEnd {
    /// Feed the next scan (`[x, y, z, reflectance]`, LiDAR frame). Returns `None` for the first scan, else the MKP
    /// rows `[x_i, y_i, z_i, x_{i+1}, y_{i+1}, z_{i+1}]` matched between the previous scan and this one (real rows
    /// only; may be empty).
    fn push_scan(&mut self, points: &[[f32; 4]]) -> std::result::Result<Option<Vec<[f32; 6]>>, String>;
}

/// The lodo front end (range image, depth completion, SIFT matching). Rows beyond
/// [`lodo_mkp::ROWS_PER_PAIR`] (best Lowe ratio first) are dropped, as in the training datasets; a pair without
/// estimate (empty scan, too few MKPs) gives an empty row list, so [`Odometry`] falls back.
impl MkpFrontEnd for lodo_mkp::FrontEnd {
    fn push_scan(&mut self, points: &[[f32; 4]]) -> std::result::Result<Option<Vec<[f32; 6]>>, String> {
        let rows_per_pair = self.config().rows_per_pair;
        match self.push(points).map_err(|e| e.to_string())? {
            None => Ok(None),
            Some(pair) => Ok(Some(
                pair.mkps().map(|m| m.rows.iter().take(rows_per_pair).copied().collect()).unwrap_or_default(),
            )),
        }
    }
}

/// Where a motion estimate came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MotionSource {
    /// The networks.
    Network,
    /// Too few usable MKPs: the previous motion repeated (constant velocity; identity before the first estimate).
    ConstantVelocityFallback,
}

/// One motion estimate.
#[derive(Clone, Debug)]
pub struct MotionEstimate {
    /// Motion mapping points of the previous scan into the frame of this scan.
    pub next_from_prev: Isometry3<f64>,
    /// Pose of this scan in the frame of the first scan (`world_from_lidar`).
    pub world_from_lidar: Isometry3<f64>,
    /// How it was obtained.
    pub source: MotionSource,
    /// Real MKP rows the front end produced for the pair.
    pub mkps: usize,
}

/// Streaming LodoNet odometry.
pub struct Odometry<F: MkpFrontEnd> {
    front_end: F,
    model: LodoNet,
    world_from_lidar: Isometry3<f64>,
    last_motion: Isometry3<f64>,
    pairs: usize,
    fallbacks: usize,
}

impl Odometry<lodo_mkp::FrontEnd> {
    /// The lodo front end with `config` and a trained model.
    pub fn with_front_end(config: lodo_mkp::FrontEndConfig, model: LodoNet) -> Result<Self> {
        let fe = lodo_mkp::FrontEnd::new(config).map_err(|e| ModelError::FrontEnd(e.to_string()))?;
        Ok(Self::new(fe, model))
    }
}

impl<F: MkpFrontEnd> Odometry<F> {
    /// Combine a front end and a trained model.
    pub fn new(front_end: F, model: LodoNet) -> Self {
        Self {
            front_end,
            model,
            world_from_lidar: Isometry3::identity(),
            last_motion: Isometry3::identity(),
            pairs: 0,
            fallbacks: 0,
        }
    }

    /// Feed the next scan. `None` for the first scan (it defines the world frame); then the motion from the
    /// previous scan and the pose of this one. Pairs with fewer than `model.min_mkps` MKPs fall back to constant
    /// velocity and are counted ([`Odometry::fallbacks`]).
    pub fn push(&mut self, points: &[[f32; 4]]) -> Result<Option<MotionEstimate>> {
        let Some(rows) = self.front_end.push_scan(points).map_err(ModelError::FrontEnd)? else {
            return Ok(None);
        };
        self.pairs += 1;
        let (motion, source) = match self.model.predict(&rows, None) {
            Ok(m) => (m, MotionSource::Network),
            Err(ModelError::TooFewMkps { .. }) => {
                self.fallbacks += 1;
                (self.last_motion, MotionSource::ConstantVelocityFallback)
            }
            Err(e) => return Err(e),
        };
        self.last_motion = motion;
        self.world_from_lidar *= motion.inverse();
        Ok(Some(MotionEstimate {
            next_from_prev: motion,
            world_from_lidar: self.world_from_lidar,
            source,
            mkps: rows.len(),
        }))
    }

    /// Pairs processed.
    pub fn pairs(&self) -> usize {
        self.pairs
    }
    /// Pairs that fell back to constant velocity.
    pub fn fallbacks(&self) -> usize {
        self.fallbacks
    }
    /// Current pose.
    pub fn world_from_lidar(&self) -> Isometry3<f64> {
        self.world_from_lidar
    }
    /// The model.
    pub fn model(&self) -> &LodoNet {
        &self.model
    }
}
