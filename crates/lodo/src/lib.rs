//! # lodo: LiDAR odometry, one streaming API for every method
//!
//! Push the scans of one LiDAR in order; get, for each, its pose in the frame of the first scan. The same
//! [`Odometry`] drives every [`Method`]: LodoNet (range image → SIFT keypoints → matched keypoint pairs (MKPs)
//! → PointNet networks; the model trained on simulated data is embedded, [`shipped`]), the MKP methods (RANSAC +
//! Kabsch, the paper's linearized system), ICP point-to-point / point-to-plane / GICP against a local map, the
//! hybrid (point-to-plane ICP, with an MKP guess where ICP from constant velocity is doubtful), and the sensorless `cv-prior` baseline. When a method has no estimate for a
//! pair (too few MKPs, no RANSAC consensus, too few ICP matches) the previous motion is repeated (constant
//! velocity) and the [`Step`] says so ([`Step::fell_back`]).
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! # let Some(root) = lodo_kitti::testdata::kitti_mini_dir() else { return Ok(()) };
//! let sequence = lodo_kitti::Sequence::open(&root, "04")?; // any reader: points are [x, y, z, intensity]
//! let mut odometry = lodo::Odometry::new(lodo::Method::Hybrid, &lodo::OdometryConfig::default())?;
//! for i in 0..3 {
//!     let scan = sequence.scan(i)?;
//!     let step = odometry.push(&scan.points, i as f64 * 0.1)?;
//!     let t = step.world_from_lidar.translation.vector;
//!     println!("scan {i}: at ({:.2}, {:.2}, {:.2}) m, fell back: {:?}", t.x, t.y, t.z, step.fell_back);
//! }
//! // sequence 04 drives forward along the LiDAR's x axis, about 1.3 m per scan
//! assert!(odometry.world_from_lidar().translation.x > 2.0);
//! # Ok(()) }
//! ```
//!
//! ## Frames and units
//!
//! Points are `[x, y, z, intensity]` in the LiDAR frame, metres, `f32` as sensors store them. Poses are
//! `nalgebra::Isometry3<f64>`, named `a_from_b` (maps coordinates in frame b to frame a): the motion of a pair is
//! `next_from_prev` (points of the previous scan into this scan's frame), the pose `world_from_lidar` (world =
//! the LiDAR frame of the first scan; `world_from_lidar(i) = world_from_lidar(i−1) · next_from_prev⁻¹`).
//! Timestamps are seconds, finite and strictly increasing. Constant velocity is per second: the motion a method
//! predicts (the ICP methods' initial guess) or repeats (a pair without estimate) is the last motion scaled to
//! the time since the previous scan, so a dropped frame predicts twice the motion
//! ([`lodo_register::recovery::scale_motion`]; at a steady rate it is exactly the last motion).
//!
//! ## Doubtful pairs
//!
//! The ICP methods and the hybrid check every registration from the prediction; where it is doubtful (no
//! estimate, not converged, degenerate, far from the prediction, a far smaller share of the scan matched than
//! on the pairs before, or the first pair) they try guess-free
//! hypotheses — the hybrid its MKP estimate first — and keep what registers best ([`Step::recovered`];
//! [`lodo_register::IcpOdometryConfig::recovery`]); the network methods check each motion against RANSAC on the
//! same MKPs ([`OdometryConfig::network_check`]). A scan the MKP front end cannot use (it does not fit the
//! range image, after earlier scans did) is no reason to stop: its pairs have no estimate of their own (the MKP
//! and network methods repeat the motion, [`Step::fell_back`]) or ICP alone decides them (the hybrid,
//! [`Odometry::front_end_misfits`]).
//!
//! ## Configuration
//!
//! [`OdometryConfig`] holds the stage crates' own configs as fields ([`lodo_mkp::FrontEndConfig`],
//! [`lodo_register::RansacConfig`], [`lodo_register::IcpOdometryConfig`], …), so every knob they have is
//! reachable; a field left `None` takes the method's default ([`Method::default_front_end`],
//! [`Method::default_icp`]). The stage crates are re-exported ([`lodo_mkp`], [`lodo_register`], [`lodo_model`]).
//!
//! ## Method families
//!
//! Geometric (ICP against a persistent voxel map, or a window of the last scans; any LiDAR):
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! # let Some(root) = lodo_kitti::testdata::kitti_mini_dir() else { return Ok(()) };
//! # let sequence = lodo_kitti::Sequence::open(&root, "04")?;
//! let mut config = lodo::OdometryConfig::default();
//! let mut icp = lodo::Method::IcpPo2pl.default_icp().expect("an ICP method");
//! icp.voxel_map = None; // not the persistent voxel map (the default) but
//! icp.local_map_scans = 3; // the window of the last 3 scans as the target
//! config.icp = Some(icp);
//! let mut odometry = lodo::Odometry::new(lodo::Method::IcpPo2pl, &config)?;
//! for i in 0..3 {
//!     let step = odometry.push(&sequence.scan(i)?.points, i as f64 * 0.1)?;
//!     assert!(step.fell_back.is_none());
//! }
//! # Ok(()) }
//! ```
//! MKPs (the SIFT front end; RANSAC + Kabsch here, or `Linearized`):
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! # let Some(root) = lodo_kitti::testdata::kitti_mini_dir() else { return Ok(()) };
//! # let sequence = lodo_kitti::Sequence::open(&root, "04")?;
//! let mut odometry = lodo::Odometry::new(lodo::Method::MkpRansac, &lodo::OdometryConfig::default())?;
//! odometry.push(&sequence.scan(0)?.points, 0.0)?;
//! let step = odometry.push(&sequence.scan(1)?.points, 0.1)?;
//! let forward_m = -step.next_from_prev.expect("a pair").translation.x; // the scene moves backwards
//! assert!((0.8..2.0).contains(&forward_m), "{forward_m} m");
//! # Ok(()) }
//! ```
//! Networks (LodoNet; the shipped model unless [`OdometryConfig::model`] names a run folder):
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! # let Some(root) = lodo_kitti::testdata::kitti_mini_dir() else { return Ok(()) };
//! # let sequence = lodo_kitti::Sequence::open(&root, "04")?;
//! let mut odometry = lodo::Odometry::new(lodo::Method::LodonetKabsch, &lodo::OdometryConfig::default())?;
//! odometry.push(&sequence.scan(0)?.points, 0.0)?;
//! let step = odometry.push(&sequence.scan(1)?.points, 0.1)?;
//! assert!(step.next_from_prev.is_some() && step.fell_back.is_none());
//! # Ok(()) }
//! ```
//! No sensor at all (`cv-prior`: a given motion, repeated) and bad input (a typed error, the state unchanged):
//! ```
//! use nalgebra::{Isometry3, Vector3};
//! let config = lodo::OdometryConfig {
//!     cv_prior_next_from_prev: Some(Isometry3::translation(-1.0, 0.0, 0.0)),
//!     ..Default::default()
//! };
//! let mut odometry = lodo::Odometry::new(lodo::Method::CvPrior, &config).unwrap();
//! let scan = [[1.0, 2.0, 0.5, 0.3]; 10];
//! odometry.push(&scan, 0.0).unwrap();
//! assert!(matches!(odometry.push(&[], 0.1), Err(lodo::LodoError::EmptyScan { frame: 1 })));
//! let nan = [[f32::NAN, 0.0, 0.0, 0.0]];
//! assert!(matches!(odometry.push(&nan, 0.1), Err(lodo::LodoError::NonFinitePoint { index: 0, .. })));
//! assert!(matches!(odometry.push(&scan, 0.0), Err(lodo::LodoError::BadTimestamp { .. })));
//! let step = odometry.push(&scan, 0.1).unwrap();
//! assert_eq!(step.world_from_lidar.translation.vector, Vector3::new(1.0, 0.0, 0.0));
//! ```
//!
//! ## What this crate must not depend on
//!
//! **Architecture invariant:** the facade composes the stage crates (`lodo-mkp`, `lodo-model`,
//! `lodo-register`) and nothing else of lodo: no dataset or point-cloud reader (`lodo-kitti` is only a
//! dev-dependency of its examples and tests; `lodo-pointcloud` not at all), no evaluation, no simulator, no
//! command-line crates (`clap` only behind the `clap` feature, for the `lodo` binary), no `anyhow`. It does no
//! file I/O except reading a model folder when [`ModelSource::Dir`] asks for one. It links OpenCV (through
//! `lodo-keypoints`) and libtorch (through `lodo-model`), so `xtask` must never depend on it.

use std::path::PathBuf;

use lodo_mkp::{FrontEnd, FrontEndConfig};
use lodo_register::{IcpOdometry, IcpOdometryConfig, LinearizedConfig, RansacConfig};
use nalgebra::Isometry3;

mod error;
mod estimate;
mod method;
pub mod shipped;

pub use error::{LodoError, Result};
pub use lodo_mkp;
pub use lodo_model;
pub use lodo_register;
pub use method::{Method, Slide};

use estimate::{
    CachedLodonetEstimator, ConstantMotion, Estimator, HybridEstimator, IcpEstimator, LastMkps,
    LodonetEstimator, MkpEstimator, NetSolver, PairEstimate,
};

/// Where the network methods get their model.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum ModelSource {
    /// The model embedded in this crate ([`shipped`]; trained on simulated HDL-64E data only).
    #[default]
    Shipped,
    /// A `lodo train` run folder (`config.json` and `best.safetensors`).
    Dir(PathBuf),
}

impl ModelSource {
    /// Load the model.
    pub fn load(&self) -> Result<lodo_model::LodoNet> {
        match self {
            Self::Shipped => shipped::load().map_err(LodoError::LoadShippedModel),
            Self::Dir(dir) => lodo_model::LodoNet::load(dir)
                .map_err(|source| LodoError::LoadModel { dir: dir.clone(), source }),
        }
    }

    /// The model's configuration (its `config.json`), without building the networks: what a caller needs to
    /// choose the front end before [`crate::Odometry::new`] loads the model.
    pub fn config(&self) -> Result<lodo_model::LodoConfig> {
        match self {
            Self::Shipped => shipped::config().map_err(LodoError::LoadShippedModel),
            Self::Dir(dir) => lodo_model::train::read_run_config(dir)
                .map(|run| run.config)
                .map_err(|source| LodoError::LoadModel { dir: dir.clone(), source }),
        }
    }
}

/// `lodonet-kabsch`'s iteratively reweighted Kabsch on the selection network's top k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IrlsConfig {
    /// Geman–McClure kernel scale, metres (default 0.05).
    pub kernel_m: f64,
    /// Reweighting rounds (default 10).
    pub iterations: usize,
}

impl Default for IrlsConfig {
    fn default() -> Self {
        Self { kernel_m: 0.05, iterations: 10 }
    }
}

/// The hybrid's own settings (its front end and ICP are [`OdometryConfig::front_end`] and
/// [`OdometryConfig::icp`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridConfig {
    /// σ assumed for the MKP guess: the ICP searches within 3σ with a kernel of σ/3, metres (default 0.3).
    pub guess_sigma_m: f64,
}

impl Default for HybridConfig {
    fn default() -> Self {
        Self { guess_sigma_m: 0.3 }
    }
}

/// What [`Odometry::push`] does with a scan without points.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum EmptyScans {
    /// Refuse it: [`LodoError::EmptyScan`], the odometry unchanged (skip the scan or stop).
    #[default]
    Refuse,
    /// Hand it to the method like any scan: the pairs it is part of have no estimate of their own (the previous
    /// motion is repeated, [`Step::fell_back`]) and the stream goes on (what `lodo odometry` does with an empty
    /// `.bin` file in a KITTI sequence).
    FallBack,
}

/// Settings of every method; each method reads the fields it uses ([`Method::uses_front_end`], …) and ignores
/// the others. `Default` gives each method its documented defaults.
#[derive(Debug, Clone, Default)]
pub struct OdometryConfig {
    /// The SIFT MKP front end (mkp-ransac, linearized, hybrid, lodonet, lodonet-kabsch); `None`:
    /// [`Method::default_front_end`], for `lodonet` with the vertical slide its model was trained with
    /// ([`Method::model_vertical_slide`]). For the network methods use the preset the model's training data was
    /// made with.
    pub front_end: Option<FrontEndConfig>,
    /// RANSAC on the MKPs (mkp-ransac, linearized, and the hybrid's guess).
    pub ransac: RansacConfig,
    /// The paper's linearized system, refitted on the RANSAC consensus set (linearized).
    pub linearized: LinearizedConfig,
    /// ICP odometry (icp-po2po, icp-po2pl, gicp, hybrid); `None`: [`Method::default_icp`].
    pub icp: Option<IcpOdometryConfig>,
    /// The hybrid's guess.
    pub hybrid: HybridConfig,
    /// The network methods' model (lodonet, lodonet-kabsch).
    pub model: ModelSource,
    /// lodonet-kabsch's reweighted Kabsch.
    pub lodonet_kabsch: IrlsConfig,
    /// The network methods: average over the pair and its mirror image (lodonet: its regressors on the selected
    /// MKPs; lodonet-kabsch: its selection's scores; [`lodo_model::LodoNet::set_mirror_average`]); `None`:
    /// [`Method::default_mirror_average`]
    /// (on for `lodonet` with a model trained with mirror augmentation, as the shipped one).
    pub mirror_average: Option<bool>,
    /// lodonet with the mirror average: average its selection's scores over the pair and its mirror image too
    /// ([`lodo_model::LodoNet::set_mirror_selection`]), which makes the whole estimate mirror-equivariant; `None`:
    /// [`Method::default_mirror_selection`] (on wherever the mirror average is).
    pub mirror_selection: Option<bool>,
    /// The network methods: check each network motion against RANSAC on the same MKPs ([`OdometryConfig::ransac`])
    /// and take RANSAC's where clearly more MKPs agree with it (the network's motion fits fewer than 70 % as many
    /// MKPs as RANSAC's within half RANSAC's threshold: a pair outside what the network learned, such as a motion
    /// larger than its training's; [`Step::recovered`]); `None`: on.
    pub network_check: Option<bool>,
    /// cv-prior's motion, repeated for every pair (required by cv-prior; see [`mean_motion`]).
    pub cv_prior_next_from_prev: Option<Isometry3<f64>>,
    /// Scans without points: refused (the default) or passed on as pairs without estimate.
    pub empty_scans: EmptyScans,
    /// Threads of libtorch's intra- and inter-op pools for the network methods, set once per process by the first
    /// [`Odometry::new`] that loads a model ([`lodo_model::set_inference_threads`]); at 1 (and `None`, the
    /// default) OpenCV's SIFT runs single-threaded too. More threads buy little on one pair's work, and idle OpenMP threads spin: several runs at once, or a
    /// run beside other OpenMP programs, slow each other down 2–10× with a thread per core each. Parallelism of
    /// lodo's own (rayon) is unaffected.
    pub threads: Option<usize>,
}

/// Why a pair has no estimate of its own (the step repeats the previous motion instead).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NoEstimate {
    /// A short label to group by ("front end: no MKPs", "no RANSAC consensus", "too few ICP matches", …).
    pub label: &'static str,
    /// The full reason.
    pub message: String,
}

impl std::fmt::Display for NoEstimate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// The result of one [`Odometry::push`].
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Index of the scan in the stream (0 = the first pushed).
    pub frame: usize,
    /// The scan's timestamp, seconds (as pushed).
    pub stamp_s: f64,
    /// The motion of the pair (previous scan, this one): maps points of the previous scan's frame into this
    /// scan's. `None` for the first scan. When [`Self::fell_back`] is set it is the previous pair's motion
    /// (identity before the first estimate).
    pub next_from_prev: Option<Isometry3<f64>>,
    /// Pose of this scan: maps its points into the world frame (the LiDAR frame of the first scan).
    pub world_from_lidar: Isometry3<f64>,
    /// `Some(why)` when the method had no estimate for the pair and the previous motion was repeated.
    pub fell_back: Option<NoEstimate>,
    /// The solver found directions the data do not constrain and kept its initial guess along them.
    pub degenerate: bool,
    /// The method's first estimate was doubtful and a guess-free alternative fitted clearly better: the motion is
    /// that one (the ICP methods and the hybrid: a recovery hypothesis, [`lodo_register::IcpOdometryConfig::recovery`];
    /// the network methods: RANSAC on the same MKPs, [`OdometryConfig::network_check`]).
    pub recovered: bool,
}

/// Streaming odometry with one [`Method`]: push scans in order, get their poses.
///
/// An input error ([`LodoError::EmptyScan`] unless [`OdometryConfig::empty_scans`] says otherwise, [`LodoError::NonFinitePoint`], [`LodoError::BadTimestamp`])
/// leaves the odometry as it was: the scan may be skipped and the next one pushed. After any other error the
/// method's state is undefined; start a new `Odometry`.
pub struct Odometry {
    method: Method,
    estimator: Box<dyn Estimator>,
    empty_scans: EmptyScans,
    frames: usize,
    last_stamp_s: Option<f64>,
    world_from_lidar: Isometry3<f64>,
    last_motion: Isometry3<f64>,
    /// The interval [`Self::last_motion`] took, seconds (`None` before the first pair).
    last_dt_s: Option<f64>,
}

impl std::fmt::Debug for Odometry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Odometry")
            .field("method", &self.method)
            .field("frames", &self.frames)
            .field("world_from_lidar", &self.world_from_lidar)
            .finish_non_exhaustive()
    }
}

/// The method's front end: [`OdometryConfig::front_end`], else its default; a network method's default slides
/// MKPs as its `model` was trained ([`Method::slide`]).
fn front_end(
    method: Method,
    config: &OdometryConfig,
    model: Option<&lodo_model::LodoNet>,
) -> Result<FrontEnd> {
    let front_end_config = match &config.front_end {
        // `FrontEndConfig` is `Copy` today; cloned so that a field that is not (a sensor model) needs no change.
        #[allow(clippy::clone_on_copy)]
        Some(c) => c.clone(),
        None => {
            let mut c = method.default_front_end().unwrap_or_default();
            method.slide(model.map(|m| &m.config().model.input)).apply(&mut c);
            c
        }
    };
    if config.threads.unwrap_or(1) == 1 {
        lodo_mkp::opencv_single_threaded();
    }
    FrontEnd::new(front_end_config).map_err(LodoError::FrontEndSetup)
}

fn icp_odometry(method: Method, config: &OdometryConfig) -> Result<IcpOdometry> {
    let icp_config = match &config.icp {
        Some(c) => c.clone(),
        None => method.default_icp().unwrap_or_default(),
    };
    Ok(IcpOdometry::new(icp_config)?)
}

/// The network methods' geometric check ([`OdometryConfig::network_check`]): RANSAC's settings, when on.
fn network_check(config: &OdometryConfig) -> Option<RansacConfig> {
    config.network_check.unwrap_or(true).then_some(config.ransac)
}

fn invalid(method: Method, message: impl Into<String>) -> LodoError {
    LodoError::InvalidConfig { method, message: message.into() }
}

/// The network methods' model and solver.
fn network(method: Method, config: &OdometryConfig) -> Result<(lodo_model::LodoNet, NetSolver)> {
    let solver = match method {
        Method::Lodonet => NetSolver::Regress,
        Method::LodonetKabsch => {
            let irls = config.lodonet_kabsch;
            if !(irls.kernel_m.is_finite() && irls.kernel_m > 0.0) {
                return Err(invalid(
                    method,
                    format!("kernel {} m: must be a positive number", irls.kernel_m),
                ));
            }
            NetSolver::Kabsch(irls)
        }
        _ => return Err(invalid(method, "not a network method")),
    };
    lodo_model::set_inference_threads(config.threads.unwrap_or(1));
    let mut model = config.model.load()?;
    let mirror_average =
        config.mirror_average.unwrap_or_else(|| method.default_mirror_average(model.config()));
    // The mirror selection is on by default exactly where it can do anything.
    let selectable = method.default_mirror_selection(mirror_average);
    if config.mirror_selection == Some(true) && !selectable {
        return Err(invalid(method, "the mirror selection needs lodonet with the mirror average on"));
    }
    model.set_mirror_average(mirror_average);
    model.set_mirror_selection(config.mirror_selection.unwrap_or(selectable));
    Ok((model, solver))
}

impl Odometry {
    /// Set up `method` with `config` (loads the model for the network methods).
    pub fn new(method: Method, config: &OdometryConfig) -> Result<Self> {
        let ransac = config.ransac;
        let estimator: Box<dyn Estimator> = match method {
            Method::MkpRansac | Method::Linearized => Box::new(MkpEstimator {
                front_end: front_end(method, config, None)?,
                ransac,
                linearized: (method == Method::Linearized).then(|| config.linearized.clone()),
                last: LastMkps::default(),
            }),
            Method::IcpPo2po | Method::IcpPo2pl | Method::Gicp => {
                Box::new(IcpEstimator { odometry: icp_odometry(method, config)? })
            }
            Method::Hybrid => Box::new(HybridEstimator::new(
                front_end(method, config, None)?,
                ransac,
                icp_odometry(method, config)?,
                config.hybrid.guess_sigma_m,
            )),
            Method::Lodonet | Method::LodonetKabsch => {
                let (model, solver) = network(method, config)?;
                Box::new(LodonetEstimator {
                    front_end: front_end(method, config, Some(&model))?,
                    model,
                    solver,
                    check: network_check(config),
                    last: LastMkps::default(),
                })
            }
            Method::CvPrior => {
                let next_from_prev = config.cv_prior_next_from_prev.ok_or_else(|| {
                    invalid(method, "needs the motion to repeat (OdometryConfig::cv_prior_next_from_prev)")
                })?;
                Box::new(ConstantMotion { next_from_prev, seen_first: false })
            }
        };
        Ok(Self::with_estimator(method, config, estimator))
    }

    /// A network method on MKPs replayed from a `lodo preprocess` cache (one sequence's
    /// [`lodo_mkp::SequenceDataset`], made with the same front-end settings) instead of running the front end:
    /// the same rows, so the same trajectory, in a fraction of the time. The scans pushed are checked and
    /// counted but not looked at; pushing more scans than the cache has pairs + 1 is
    /// [`LodoError::CacheExhausted`].
    pub fn with_mkp_cache(
        method: Method,
        config: &OdometryConfig,
        cache: lodo_mkp::SequenceDataset,
    ) -> Result<Self> {
        let (model, solver) = network(method, config)?;
        let estimator = CachedLodonetEstimator {
            data: cache,
            model,
            solver,
            check: network_check(config),
            pairs_done: 0,
            seen_first: false,
            last: LastMkps::default(),
        };
        Ok(Self::with_estimator(method, config, Box::new(estimator)))
    }

    fn with_estimator(method: Method, config: &OdometryConfig, estimator: Box<dyn Estimator>) -> Self {
        Self {
            method,
            estimator,
            empty_scans: config.empty_scans,
            frames: 0,
            last_stamp_s: None,
            world_from_lidar: Isometry3::identity(),
            last_motion: Isometry3::identity(),
            last_dt_s: None,
        }
    }

    /// The method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// Scans pushed so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The hybrid: for how many pairs so far ICP from constant velocity was doubtful and the SIFT front end
    /// computed its MKP guess; `None` for the other methods.
    pub fn mkp_guesses(&self) -> Option<usize> {
        self.estimator.mkp_guesses()
    }

    /// The hybrid: for how many scans so far its front end could not make the MKP guess because the scan did
    /// not fit the range image (ICP alone decided those pairs); `None` for the other methods.
    pub fn front_end_misfits(&self) -> Option<usize> {
        self.estimator.front_end_misfits()
    }

    /// The MKP rows the last pair's estimate came from (`[x, y, z]` of a keypoint in the earlier scan's frame,
    /// then of its match in the later scan's, metres: the rows of [`lodo_mkp::Mkps`]), for a viewer or a
    /// diagnosis. `None` for the first scan, for methods without MKPs (the ICP methods, `cv-prior`), for a pair
    /// without MKPs, and for the hybrid's pairs where ICP from constant velocity was not doubtful (it makes no
    /// MKPs for those). Valid until the next push.
    pub fn last_mkps(&self) -> Option<&[[f32; 6]]> {
        self.estimator.last_mkps()
    }

    /// Pose of the last scan pushed (identity before and after the first).
    pub fn world_from_lidar(&self) -> Isometry3<f64> {
        self.world_from_lidar
    }

    /// Process the next scan (`[x, y, z, intensity]` in the LiDAR frame, metres) taken at `stamp_s` seconds.
    pub fn push(&mut self, points: &[[f32; 4]], stamp_s: f64) -> Result<Step> {
        self.push_with_point_times(points, None, stamp_s)
    }

    /// [`Self::push`] with each point's time (seconds, any origin; `lodo_pointcloud::Cloud::point_times_s`), one
    /// per point: the ICP methods and the hybrid undo the motion during the sweep with them
    /// (`IcpOdometryConfig::deskew_point_times`, off by default; `lodo odometry --deskew auto`); the MKP and
    /// network methods do not use them.
    pub fn push_with_point_times(
        &mut self,
        points: &[[f32; 4]],
        point_times_s: Option<&[f32]>,
        stamp_s: f64,
    ) -> Result<Step> {
        let frame = self.frames;
        if points.is_empty() && self.empty_scans == EmptyScans::Refuse {
            return Err(LodoError::EmptyScan { frame });
        }
        check_input(frame, points, stamp_s, self.last_stamp_s)?;
        if let Some(times) = point_times_s
            && (times.len() != points.len() || !times.iter().all(|t| t.is_finite()))
        {
            return Err(LodoError::BadPointTimes { frame, points: points.len(), times: times.len() });
        }
        self.estimator.point_times_next(point_times_s);
        let estimate = self.estimator.push(points, stamp_s)?;
        self.frames += 1;
        let dt_s = self.last_stamp_s.map(|prev| stamp_s - prev);
        self.last_stamp_s = Some(stamp_s);
        let mut step = Step {
            frame,
            stamp_s,
            next_from_prev: None,
            world_from_lidar: self.world_from_lidar,
            fell_back: None,
            degenerate: false,
            recovered: false,
        };
        let estimate = match estimate {
            Some(estimate) => estimate,
            None if frame == 0 => return Ok(step),
            None => PairEstimate::NoEstimate(NoEstimate {
                label: "no pair",
                message: "the method gave no pair for this scan".to_string(),
            }),
        };
        let motion = match estimate {
            PairEstimate::Motion { next_from_prev, degenerate, recovered } => {
                step.degenerate = degenerate;
                step.recovered = recovered;
                next_from_prev
            }
            PairEstimate::NoEstimate(why) => {
                step.fell_back = Some(why);
                match dt_s.zip(self.last_dt_s) {
                    Some((dt_s, last_dt_s)) => {
                        lodo_register::recovery::scale_motion(&self.last_motion, dt_s / last_dt_s)
                    }
                    None => self.last_motion,
                }
            }
        };
        self.last_motion = motion;
        self.last_dt_s = dt_s;
        self.world_from_lidar *= motion.inverse();
        step.next_from_prev = Some(motion);
        step.world_from_lidar = self.world_from_lidar;
        Ok(step)
    }
}

fn check_input(frame: usize, points: &[[f32; 4]], stamp_s: f64, prev_stamp_s: Option<f64>) -> Result<()> {
    if let Some((index, point)) = points.iter().enumerate().find(|(_, p)| !p.iter().all(|v| v.is_finite())) {
        return Err(LodoError::NonFinitePoint { frame, index, point: *point });
    }
    if !stamp_s.is_finite() {
        return Err(LodoError::BadTimestamp { frame, stamp_s, prev_stamp_s: None });
    }
    if let Some(prev) = prev_stamp_s.filter(|&prev| stamp_s <= prev) {
        return Err(LodoError::BadTimestamp { frame, stamp_s, prev_stamp_s: Some(prev) });
    }
    Ok(())
}

/// The mean of small motions (e.g. the ground-truth `next_from_prev` of training sequences, for
/// [`OdometryConfig::cv_prior_next_from_prev`]): the mean translation and the rotation whose axis-angle vector
/// is the mean of theirs (the Karcher mean to first order). `None` for no motions.
pub fn mean_motion<'a>(motions: impl IntoIterator<Item = &'a Isometry3<f64>>) -> Option<Isometry3<f64>> {
    let (mut t, mut w, mut n) = (nalgebra::Vector3::zeros(), nalgebra::Vector3::zeros(), 0usize);
    for m in motions {
        t += m.translation.vector;
        w += m.rotation.scaled_axis();
        n += 1;
    }
    if n == 0 {
        return None;
    }
    let k = 1.0 / n as f64;
    Some(Isometry3::from_parts(
        nalgebra::Translation3::from(t * k),
        nalgebra::UnitQuaternion::from_scaled_axis(w * k),
    ))
}
