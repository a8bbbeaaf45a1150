//! `lodo odometry --kitti DIR --sequence XX --method M --out poses.txt` (or `--scans FOLDER_OR_BAG [--topic NAME]`
//! instead of `--kitti`/`--sequence`; `--format kitti|tum`): estimate a trajectory frame by frame.
//!
//! Each method is an [`Estimator`]: it gets every scan in order and returns, from the second scan on, the motion
//! of the pair (previous, this) or why there is none. The driver here owns everything else: lazy reading,
//! fallback to constant velocity when there is no estimate, composing and writing the trajectory (KITTI or TUM
//! format; KITTI camera frame for a KITTI sequence, the LiDAR frame for `--scans`, see [`super::scans`]), the
//! progress bar, the summary and the comparison with ground truth.
//!
//! **Adding a method** (e.g. `lodonet`): add a variant to [`Method`], write a struct implementing [`Estimator`]
//! (see [`MkpEstimator`] for one that uses the MKP front end), and add one arm to [`make_estimator`].

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use lodo_kitti::{Scan, Sequence};

use super::scans::{Scans, TrajectoryFormat, needs_kitti, write_trajectory};
use lodo_mkp::{FrontEnd, FrontEndConfig};
use lodo_register::geometry::relative_error;
use lodo_register::{
    IcpMethod, IcpOdometry, IcpOdometryConfig, LinearizedConfig, RansacConfig, Registration, linearized,
    ransac,
};
use nalgebra::Isometry3;

/// The odometry methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// SIFT MKPs (lodo-mkp front end) + RANSAC + Kabsch.
    MkpRansac,
    /// SIFT MKPs + RANSAC consensus + the paper's linearized system (§3.2), iterated.
    Linearized,
    /// Scan-to-scan ICP, point to point.
    IcpPo2po,
    /// ICP against a local map (the last scans, or a persistent voxel map: `--map`), point to plane.
    IcpPo2pl,
    /// Generalized ICP against a local map (`--map`).
    Gicp,
    /// MKP RANSAC estimate as the initial guess of a short point-to-plane ICP.
    Hybrid,
    /// LodoNet: SIFT MKPs + the trained selection / rotation / translation networks (--model RUN_DIR, default:
    /// the shipped model).
    Lodonet,
    /// LodoNet's selection network, then a weighted Kabsch on its top-k MKPs with the scores as weights,
    /// iteratively reweighted by a Geman–McClure kernel (`--irls-kernel-m`); no regressors (--model as lodonet).
    LodonetKabsch,
    /// Baseline without any sensor: constant velocity at the mean ground-truth motion of `--prior-sequences`
    /// (the training sequences), the same motion for every pair.
    CvPrior,
}

/// The target of the ICP methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MapKind {
    /// A persistent voxel map, kept across scans (lodo-register `VoxelMap`).
    Voxel,
    /// The last `--local-map-scans` scans, rebuilt every scan.
    Window,
}

/// Arguments of `lodo odometry`.
#[derive(clap::Args)]
pub struct Args {
    /// Dataset root (holds `sequences/` and optionally `poses/`).
    #[arg(long, requires = "sequence", required_unless_present = "scans")]
    kitti: Option<PathBuf>,
    /// Sequence id, e.g. 07.
    #[arg(long, requires = "kitti")]
    sequence: Option<String>,
    /// Scans from anywhere instead of a KITTI sequence: a folder of `.bin`, `.pcd` or `.ply` files (name order)
    /// or an `.mcap` ROS 2 bag with sensor_msgs/msg/PointCloud2 messages. No calibration: the trajectory is
    /// written in the LiDAR frame.
    #[arg(long, conflicts_with_all = ["kitti", "sequence"])]
    scans: Option<PathBuf>,
    /// The PointCloud2 topic of a `--scans` bag (default: its only point-cloud topic).
    #[arg(long, requires = "scans")]
    topic: Option<String>,
    /// Trajectory file format: `kitti` (3×4 row-major per line) or `tum` (`t x y z qx qy qz qw`).
    #[arg(long, value_enum, default_value_t = TrajectoryFormat::Kitti)]
    format: TrajectoryFormat,
    /// The method.
    #[arg(long, value_enum)]
    method: Method,
    /// Output trajectory (`--format`; camera frame of frame 0 for a KITTI sequence, else LiDAR frame of frame 0).
    #[arg(long)]
    out: PathBuf,
    /// A trained model run folder (network methods only; a `lodo train` output). Default: the model shipped in
    /// `models/lodonet-sim`, trained on simulated data only (its MODEL_CARD.md has its figures).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Network methods only: take each pair's MKPs from this `lodo preprocess` cache (`DIR/XX.safetensors`, made with
    /// the same front-end preset) instead of running the front end again — the same rows, so the same
    /// trajectory, in a fraction of the time (for ablations over many models).
    #[arg(long)]
    mkp_cache: Option<PathBuf>,
    /// Sequences of the same dataset whose mean ground-truth motion `cv-prior` repeats (comma-separated, e.g.
    /// the training sequences 00,01,02).
    #[arg(long, value_delimiter = ',')]
    prior_sequences: Vec<String>,
    /// Process at most this many frames.
    #[arg(long)]
    max_frames: Option<usize>,
    /// RANSAC inlier threshold for the MKP methods, metres.
    #[arg(long, default_value_t = RansacConfig::default().threshold_m)]
    ransac_threshold_m: f64,
    /// Target voxel edge of the ICP methods, metres.
    #[arg(long)]
    voxel_m: Option<f32>,
    /// The ICP methods' target: `window`, the last `--local-map-scans` scans (the default; for icp-po2po a
    /// window of 1 scan, scan to scan), or `voxel`, a persistent voxel map of everything seen within 100 m,
    /// updated with every scan (not the default: it loses the demo's simulated test drive, docs/methods.md).
    #[arg(long, value_enum)]
    map: Option<MapKind>,
    /// Scans in the window map (not with `--map voxel`; 1 = scan-to-scan). Default: 5, but 1 for icp-po2po
    /// (point-to-point against the centroids of a multi-scan map is biased by the map's sampling: 6.7 → 19.7 cm
    /// on a simulated sequence).
    #[arg(long)]
    local_map_scans: Option<usize>,
    /// MKP front-end preset (default or light) of the MKP methods and lodonet (use the preset its training data
    /// was made with). Default: `default`, but `light` for the hybrid, whose MKP estimate only has to land ICP in
    /// the right basin (the ICP refines it).
    #[arg(long)]
    preset: Option<String>,
    /// MKP methods and lodonet: the LiDAR that recorded the scans, for the range image (`lodo_range::Sensor`:
    /// hdl64e, the default, vlp16, vlp32c, hdl32e, os1-64, os1-128). The ICP methods need none.
    #[arg(long)]
    sensor: Option<String>,
    /// lodonet-kabsch only: Geman–McClure kernel scale of the reweighted Kabsch, metres.
    #[arg(long)]
    irls_kernel_m: Option<f64>,
    /// MKP methods: slide MKPs on steep surfaces to their frame-i height (`FrontEndConfig::vertical_slide`, against
    /// the MKPs' pitch bias; docs/frontend.md). Default: true for lodonet-kabsch, false for the others (the
    /// shipped LodoNet was trained on MKPs without it).
    #[arg(long)]
    vertical_slide: Option<bool>,
    /// Print one line per pair.
    #[arg(long)]
    verbose: bool,
}

/// Default kernel scale of `lodonet-kabsch`'s reweighted Kabsch, metres.
pub const IRLS_KERNEL_M: f64 = 0.05;
/// Reweighting rounds of `lodonet-kabsch`.
pub const IRLS_ITERATIONS: usize = 10;

/// How a network method turns MKP rows into a motion.
#[derive(Debug, Clone, Copy)]
pub enum NetSolver {
    /// The paper's regressors on the selection's top k.
    Regress,
    /// The selection's top k, solved by [`lodo_register::irls_kabsch`] with the scores as prior weights.
    Kabsch {
        /// Kernel scale, metres.
        kernel_m: f64,
    },
}

/// What an estimator says about one pair.
pub enum PairEstimate {
    /// A motion.
    Motion {
        /// Maps points of the earlier scan's frame into the later scan's.
        next_from_prev: Isometry3<f64>,
        /// The solver found directions the data do not constrain (and kept its initial guess there).
        degenerate: bool,
    },
    /// No motion; the reason (short label for the summary, full message).
    NoEstimate {
        /// Short label, grouped in the summary.
        label: String,
        /// Full message.
        message: String,
    },
}

impl PairEstimate {
    fn no_estimate(label: &str, message: impl ToString) -> Self {
        Self::NoEstimate { label: label.to_string(), message: message.to_string() }
    }
    fn motion(next_from_prev: Isometry3<f64>) -> Self {
        Self::Motion { next_from_prev, degenerate: false }
    }
    fn registered(reg: &Registration) -> Self {
        Self::Motion { next_from_prev: reg.next_from_prev, degenerate: reg.degeneracy.is_some() }
    }
    fn from_register(r: lodo_register::Result<Registration>) -> Result<Self> {
        match r {
            Ok(reg) => Ok(Self::registered(&reg)),
            Err(e) if e.is_no_estimate() => Ok(Self::no_estimate(e.short_label(), &e)),
            Err(e) => Err(e.into()),
        }
    }
}

/// One odometry method: gets every scan in order.
pub trait Estimator {
    /// Process the next scan; `None` for the first scan, then the estimate of the pair (previous, this).
    fn push(&mut self, scan: &Scan) -> Result<Option<PairEstimate>>;
}

/// "No estimate" for a front-end pair without MKPs, with the front end's reason.
fn no_mkps(pair: &lodo_mkp::PairResult) -> PairEstimate {
    let reason = pair.no_estimate().map(|r| r.to_string()).unwrap_or_default();
    PairEstimate::no_estimate("front end: no MKPs", reason)
}

/// The MKP methods: the streaming SIFT front end, then RANSAC (+ Kabsch or the linearized system).
pub struct MkpEstimator {
    front_end: FrontEnd,
    ransac: RansacConfig,
    refit_linearized: bool,
}

impl Estimator for MkpEstimator {
    fn push(&mut self, scan: &Scan) -> Result<Option<PairEstimate>> {
        let Some(pair) = self.front_end.push(&scan.points)? else { return Ok(None) };
        let Some(mkps) = pair.mkps() else { return Ok(Some(no_mkps(&pair))) };
        let est = match ransac(&mkps.rows, None, &self.ransac) {
            Ok(est) => est,
            Err(e) => return Ok(Some(PairEstimate::from_register(Err(e))?)),
        };
        if !self.refit_linearized {
            return Ok(Some(PairEstimate::registered(&est.registration)));
        }
        // The paper's system on the consensus set (weights 1 for inliers, 0 for the rest).
        let weights: Vec<f32> = est.inlier_mask.iter().map(|&m| if m { 1.0 } else { 0.0 }).collect();
        Ok(Some(PairEstimate::from_register(linearized(
            &mkps.rows,
            Some(&weights),
            &LinearizedConfig::default(),
        ))?))
    }
}

/// LodoNet: the MKP front end, then the trained networks (lodo-model). A pair without MKPs (or with fewer than
/// the model's `min_mkps`) has no estimate: the driver falls back to constant velocity and counts it.
pub struct LodonetEstimator {
    front_end: FrontEnd,
    model: lodo_model::LodoNet,
    solver: NetSolver,
}

impl Estimator for LodonetEstimator {
    fn push(&mut self, scan: &Scan) -> Result<Option<PairEstimate>> {
        let Some(pair) = self.front_end.push(&scan.points)? else { return Ok(None) };
        let Some(mkps) = pair.mkps() else { return Ok(Some(no_mkps(&pair))) };
        let rows = &mkps.rows[..mkps.rows.len().min(self.front_end.config().rows_per_pair)];
        lodonet_estimate(&self.model, rows, self.solver).map(Some)
    }
}

/// The network method's motion for one pair's MKP rows, or "no estimate" when there are too few.
fn lodonet_estimate(
    model: &lodo_model::LodoNet,
    rows: &[[f32; 6]],
    solver: NetSolver,
) -> Result<PairEstimate> {
    let too_few = |e| Ok(PairEstimate::no_estimate("lodonet: too few MKPs", e));
    match solver {
        NetSolver::Regress => match model.predict(rows, None) {
            Ok(next_from_prev) => Ok(PairEstimate::motion(next_from_prev)),
            Err(e @ lodo_model::ModelError::TooFewMkps { .. }) => too_few(e),
            Err(e) => Err(e.into()),
        },
        NetSolver::Kabsch { kernel_m } => {
            let scores = match model.scores(rows, None) {
                Ok(s) => s,
                Err(e @ lodo_model::ModelError::TooFewMkps { .. }) => return too_few(e),
                Err(e) => return Err(e.into()),
            };
            let mut order: Vec<usize> = (0..rows.len()).filter(|&i| scores[i] > 0.0).collect();
            order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
            order.truncate(model.config().model.selection.top_k);
            let top: Vec<[f32; 6]> = order.iter().map(|&i| rows[i]).collect();
            let weights: Vec<f32> = order.iter().map(|&i| scores[i]).collect();
            PairEstimate::from_register(lodo_register::irls_kabsch(
                &top,
                Some(&weights),
                kernel_m,
                IRLS_ITERATIONS,
            ))
        }
    }
}

/// LodoNet on MKPs read from a `lodo preprocess` cache: the scans are not looked at.
pub struct CachedLodonetEstimator {
    data: lodo_mkp::SequenceDataset,
    model: lodo_model::LodoNet,
    solver: NetSolver,
    pairs_done: usize,
    seen_first: bool,
}

impl Estimator for CachedLodonetEstimator {
    fn push(&mut self, _scan: &Scan) -> Result<Option<PairEstimate>> {
        if !std::mem::replace(&mut self.seen_first, true) {
            return Ok(None);
        }
        let p = self.pairs_done;
        self.pairs_done += 1;
        match self.data.status.get(p) {
            Some(lodo_mkp::PairStatus::Ok) => {}
            Some(lodo_mkp::PairStatus::NoEstimate(tag)) => {
                return Ok(Some(PairEstimate::no_estimate("front end: no MKPs", format!("cached: {tag}"))));
            }
            None => anyhow::bail!("the MKP cache has {} pairs; pair {p} asked for", self.data.n_pairs()),
        }
        lodonet_estimate(&self.model, &self.data.pair_rows(p), self.solver).map(Some)
    }
}

/// ICP (against a local map, or scan to scan) with a constant-velocity guess.
pub struct IcpEstimator {
    odometry: IcpOdometry,
}

fn icp_step(step: Option<lodo_register::OdometryStep>) -> Result<Option<PairEstimate>> {
    match step {
        None => Ok(None),
        Some(s) => PairEstimate::from_register(s.estimate).map(Some),
    }
}

impl Estimator for IcpEstimator {
    fn push(&mut self, scan: &Scan) -> Result<Option<PairEstimate>> {
        icp_step(self.odometry.push(scan.xyz())?)
    }
}

/// The hybrid: MKP estimate (RANSAC inliers as weights) as the initial guess of a short point-to-plane ICP;
/// constant velocity when the MKPs give no estimate.
pub struct HybridEstimator {
    front_end: FrontEnd,
    ransac: RansacConfig,
    odometry: IcpOdometry,
    /// σ assumed for the MKP guess (search 3σ, kernel σ/3), metres.
    guess_sigma_m: f64,
}

impl Estimator for HybridEstimator {
    fn push(&mut self, scan: &Scan) -> Result<Option<PairEstimate>> {
        // The SIFT front end with its RANSAC and the ICP's scan preparation (voxel grid, local map) do not depend
        // on each other: run them side by side on the two cores, then register from the MKP guess.
        let (front_end, ransac_config, sigma) = (&mut self.front_end, &self.ransac, self.guess_sigma_m);
        let (guess, prepared) = rayon::join(
            || -> Result<Option<(Isometry3<f64>, f64)>> {
                Ok(front_end.push(&scan.points)?.and_then(|pair| {
                    pair.mkps()
                        .and_then(|m| ransac(&m.rows, None, ransac_config).ok())
                        .map(|est| (est.registration.next_from_prev, sigma))
                }))
            },
            || self.odometry.prepare(scan.xyz()),
        );
        let guess = guess?;
        icp_step(self.odometry.push_prepared(prepared?, guess)?)
    }
}

/// `cv-prior`: the same motion for every pair, whatever the scans say.
pub struct ConstantMotion {
    next_from_prev: Isometry3<f64>,
    seen_first: bool,
}

impl Estimator for ConstantMotion {
    fn push(&mut self, _scan: &Scan) -> Result<Option<PairEstimate>> {
        if !std::mem::replace(&mut self.seen_first, true) {
            return Ok(None);
        }
        Ok(Some(PairEstimate::motion(self.next_from_prev)))
    }
}

/// Mean LiDAR-frame motion `next_from_prev` over every pair of the given sequences' ground truth: the mean
/// translation and the rotation whose axis-angle vector is the mean of theirs (motions are small, so this is
/// the Karcher mean to first order).
fn mean_motion(root: &std::path::Path, sequences: &[String]) -> Result<Isometry3<f64>> {
    if sequences.is_empty() {
        anyhow::bail!("--method cv-prior needs --prior-sequences (e.g. the training sequences 00,01,02)");
    }
    let (mut t, mut w, mut n) = (nalgebra::Vector3::zeros(), nalgebra::Vector3::zeros(), 0usize);
    for id in sequences {
        let seq = Sequence::open(root, id)
            .with_context(|| format!("opening prior sequence {id} of {}", root.display()))?;
        let poses = seq.lidar_poses().with_context(|| {
            format!("prior sequence {id} of {} has no ground truth (poses/{id}.txt)", root.display())
        })?;
        for m in lodo_kitti::next_from_prev(&poses) {
            t += m.translation.vector;
            w += m.rotation.scaled_axis();
            n += 1;
        }
    }
    if n == 0 {
        anyhow::bail!("the prior sequences {} have no frame pairs", sequences.join(","));
    }
    let k = 1.0 / n as f64;
    Ok(Isometry3::from_parts(
        nalgebra::Translation3::from(t * k),
        nalgebra::UnitQuaternion::from_scaled_axis(w * k),
    ))
}

fn icp_config(method: IcpMethod, args: &Args) -> IcpOdometryConfig {
    let mut cfg = IcpOdometryConfig::default();
    cfg.icp.method = method;
    if method == IcpMethod::PointToPoint {
        cfg.local_map_scans = 1;
    }
    let map =
        args.map.unwrap_or(if method == IcpMethod::PointToPoint { MapKind::Window } else { MapKind::Voxel });
    if map == MapKind::Window {
        cfg.voxel_map = None;
    }
    if let Some(n) = args.local_map_scans {
        cfg.local_map_scans = n.max(1);
    }
    if let Some(v) = args.voxel_m {
        cfg.prepare.target_voxel_m = v;
        cfg.prepare.source_voxel_m = 2.0 * v;
        if let Some(vm) = cfg.voxel_map.as_mut() {
            vm.voxel_m = v;
        }
    }
    cfg
}

/// Refuse options the chosen method would silently ignore.
fn check_options(args: &Args) -> Result<()> {
    let uses_icp = matches!(args.method, Method::IcpPo2po | Method::IcpPo2pl | Method::Gicp | Method::Hybrid);
    let uses_front_end = matches!(
        args.method,
        Method::MkpRansac | Method::Linearized | Method::Hybrid | Method::Lodonet | Method::LodonetKabsch
    );
    let uses_ransac = matches!(args.method, Method::MkpRansac | Method::Linearized | Method::Hybrid);
    let given = |flag: &str, is_set: bool, used: bool| -> Result<()> {
        if is_set && !used {
            anyhow::bail!("{flag} is not used by {:?}", args.method);
        }
        Ok(())
    };
    given("--voxel-m", args.voxel_m.is_some(), uses_icp)?;
    given("--map", args.map.is_some(), uses_icp)?;
    given(
        "--local-map-scans (not with --map voxel)",
        args.local_map_scans.is_some(),
        uses_icp && args.map != Some(MapKind::Voxel),
    )?;
    given("--preset", args.preset.is_some(), uses_front_end)?;
    given("--sensor", args.sensor.is_some(), uses_front_end)?;
    given("--vertical-slide", args.vertical_slide.is_some(), uses_front_end)?;
    given("--irls-kernel-m", args.irls_kernel_m.is_some(), args.method == Method::LodonetKabsch)?;
    given(
        "--ransac-threshold-m",
        (args.ransac_threshold_m - RansacConfig::default().threshold_m).abs() > 0.0,
        uses_ransac,
    )?;
    Ok(())
}

/// Build the estimator of a method. Adding a method = one arm here.
pub fn make_estimator(args: &Args) -> Result<Box<dyn Estimator>> {
    check_options(args)?;
    // The MKP front end's preset: as told (for lodonet, the one its training data was made with, `lodo preprocess
    // --preset`), else the default one, but the light one for the hybrid.
    let preset: lodo_mkp::Preset = match &args.preset {
        Some(p) => p.parse()?,
        None if args.method == Method::Hybrid => lodo_mkp::Preset::Light,
        None => lodo_mkp::Preset::Default,
    };
    let vertical_slide = args.vertical_slide.unwrap_or(args.method == Method::LodonetKabsch);
    let sensor = lodo_mkp::Sensor::by_name(args.sensor.as_deref().unwrap_or("hdl64e"))?;
    let front_end_config =
        FrontEndConfig { vertical_slide, ..FrontEndConfig::preset(preset).with_sensor(&sensor) };
    let front_end = || FrontEnd::new(front_end_config).context("setting up the MKP front end");
    let net_solver = match args.method {
        Method::Lodonet => Some(NetSolver::Regress),
        Method::LodonetKabsch => {
            let kernel_m = args.irls_kernel_m.unwrap_or(IRLS_KERNEL_M);
            if !(kernel_m.is_finite() && kernel_m > 0.0) {
                anyhow::bail!("--irls-kernel-m {kernel_m}: must be a positive number of metres");
            }
            Some(NetSolver::Kabsch { kernel_m })
        }
        _ => None,
    };
    if let Some(solver) = net_solver {
        let model = match &args.model {
            Some(dir) => lodo_model::LodoNet::load(dir)
                .with_context(|| format!("loading the model in {}", dir.display()))?,
            None => {
                eprintln!(
                    "lodo: no --model given: using the shipped model ({}, trained on simulated data only)",
                    crate::shipped::DIR
                );
                crate::shipped::load().context("loading the shipped model")?
            }
        };
        if let Some(cache) = &args.mkp_cache {
            let (kitti, sequence) = needs_kitti("--mkp-cache", args.kitti.as_ref(), args.sequence.as_ref())?;
            let path = cache.join(format!("{sequence}.safetensors"));
            let data = lodo_mkp::SequenceDataset::read(&path)
                .with_context(|| format!("reading the MKP cache {}", path.display()))?;
            let seq = Sequence::open(&kitti, &sequence)
                .with_context(|| format!("opening sequence {sequence} of {}", kitti.display()))?;
            if data.n_pairs() + 1 != seq.len() {
                anyhow::bail!(
                    "{}: {} pairs, but sequence {sequence} has {} scans (made from another dataset?)",
                    path.display(),
                    data.n_pairs(),
                    seq.len()
                );
            }
            if let (Some(want), Some(have)) = (&args.preset, data.metadata.get("preset"))
                && want != have
            {
                anyhow::bail!("{}: made with the {have} preset, not {want}", path.display());
            }
            if let Some(have) = data.metadata.get("sensor")
                && have != sensor.name
            {
                anyhow::bail!("{}: made for the {have} sensor, not {sensor}", path.display());
            }
            let cached_slide =
                data.metadata.get("config").is_some_and(|c| c.contains("vertical_slide: true"));
            if cached_slide != vertical_slide {
                anyhow::bail!(
                    "{}: made with vertical_slide {cached_slide}, but {:?} uses {vertical_slide} here (make the cache \
                     with `lodo preprocess{}` or pass --vertical-slide {cached_slide})",
                    path.display(),
                    args.method,
                    if vertical_slide { " --vertical-slide" } else { "" }
                );
            }
            return Ok(Box::new(CachedLodonetEstimator {
                data,
                model,
                solver,
                pairs_done: 0,
                seen_first: false,
            }));
        }
        return Ok(Box::new(LodonetEstimator { front_end: front_end()?, model, solver }));
    }
    if args.model.is_some() {
        anyhow::bail!("--model is only used by network methods; {:?} does not take one", args.method);
    }
    if args.mkp_cache.is_some() {
        anyhow::bail!("--mkp-cache is only used by the network methods (lodonet, lodonet-kabsch)");
    }
    if args.method == Method::CvPrior {
        let (kitti, _) = needs_kitti("--method cv-prior", args.kitti.as_ref(), args.sequence.as_ref())?;
        let next_from_prev = mean_motion(&kitti, &args.prior_sequences)?;
        return Ok(Box::new(ConstantMotion { next_from_prev, seen_first: false }));
    }
    if !args.prior_sequences.is_empty() {
        anyhow::bail!("--prior-sequences is only used by cv-prior");
    }
    let ransac = RansacConfig { threshold_m: args.ransac_threshold_m, ..RansacConfig::default() };
    Ok(match args.method {
        Method::MkpRansac => {
            Box::new(MkpEstimator { front_end: front_end()?, ransac, refit_linearized: false })
        }
        Method::Linearized => {
            Box::new(MkpEstimator { front_end: front_end()?, ransac, refit_linearized: true })
        }
        Method::IcpPo2po => {
            Box::new(IcpEstimator { odometry: IcpOdometry::new(icp_config(IcpMethod::PointToPoint, args))? })
        }
        Method::IcpPo2pl => {
            Box::new(IcpEstimator { odometry: IcpOdometry::new(icp_config(IcpMethod::PointToPlane, args))? })
        }
        Method::Gicp => {
            Box::new(IcpEstimator { odometry: IcpOdometry::new(icp_config(IcpMethod::Gicp, args))? })
        }
        Method::Lodonet | Method::LodonetKabsch | Method::CvPrior => {
            anyhow::bail!("{:?} is built above", args.method)
        }
        Method::Hybrid => {
            let mut cfg = icp_config(IcpMethod::PointToPlane, args);
            cfg.icp.max_iterations = 15;
            Box::new(HybridEstimator {
                front_end: front_end()?,
                ransac,
                odometry: IcpOdometry::new(cfg)?,
                guess_sigma_m: 0.3,
            })
        }
    })
}

/// Run `lodo odometry`.
pub fn run(args: Args) -> Result<()> {
    let seq = Scans::open(
        args.kitti.as_deref(),
        args.sequence.as_deref(),
        args.scans.as_deref(),
        args.topic.as_deref(),
    )?;
    let frames = args.max_frames.map_or(seq.len(), |m| m.min(seq.len()));
    let mut estimator = make_estimator(&args)?;
    let gt = seq.lidar_poses().map(|p| lodo_kitti::next_from_prev(&p[..frames]));

    let bar = ProgressBar::new(frames as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} frames, {per_sec}, eta {eta}")
            .context("progress bar template")?
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("{:?} {}", args.method, seq.label()));

    let mut world_from_lidar = vec![Isometry3::identity()];
    let mut last_motion = Isometry3::identity();
    let mut no_estimate: Vec<(String, usize)> = Vec::new();
    let mut degenerate = 0usize;
    let mut errors: Vec<(f64, f64)> = Vec::new();
    let mut scan = Scan::default();
    let (mut read_s, mut estimate_s) = (0.0, 0.0);
    let started = Instant::now();
    for i in 0..frames {
        let t0 = Instant::now();
        seq.read_into(i, &mut scan)?;
        let t1 = Instant::now();
        let estimate = estimator.push(&scan).with_context(|| format!("frame {i}"))?;
        estimate_s += t1.elapsed().as_secs_f64();
        read_s += (t1 - t0).as_secs_f64();
        bar.inc(1);
        let Some(estimate) = estimate else { continue };
        let motion = match estimate {
            PairEstimate::Motion { next_from_prev, degenerate: flagged } => {
                degenerate += usize::from(flagged);
                next_from_prev
            }
            PairEstimate::NoEstimate { label, message } => {
                if args.verbose {
                    bar.println(format!("pair {}-{i}: no estimate ({message}); constant velocity", i - 1));
                }
                match no_estimate.iter_mut().find(|(l, _)| *l == label) {
                    Some(entry) => entry.1 += 1,
                    None => no_estimate.push((label, 1)),
                }
                last_motion
            }
        };
        last_motion = motion;
        let prev = world_from_lidar[world_from_lidar.len() - 1];
        world_from_lidar.push(prev * motion.inverse());
        if let Some(gt) = &gt {
            let (t, r) = relative_error(&motion, &gt[i - 1]);
            errors.push((t, r));
            if args.verbose {
                bar.println(format!(
                    "pair {}-{i}: t_err {:.1} cm, r_err {:.3}°",
                    i - 1,
                    t * 100.0,
                    r.to_degrees()
                ));
            }
        }
    }
    bar.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();
    let (out_poses, frame) = seq.output_poses(&world_from_lidar);
    let note = write_trajectory(&args.out, args.format, &out_poses, seq.stamps_s())?;

    let pairs = frames.saturating_sub(1);
    println!("method {:?}, {}: {frames} frames, {pairs} pairs", args.method, seq.label());
    println!(
        "  speed: {:.1} frames/s end to end ({:.1} frames/s excluding scan reading; {:.1} ms/frame reading)",
        frames as f64 / wall_s,
        frames as f64 / estimate_s.max(1e-9),
        read_s / frames.max(1) as f64 * 1e3
    );
    let failed: usize = no_estimate.iter().map(|(_, n)| n).sum();
    println!("  no estimate: {failed} of {pairs} pairs (fell back to constant velocity)");
    for (label, n) in &no_estimate {
        println!("    {n} × {label}");
    }
    if degenerate > 0 {
        println!(
            "  degenerate geometry flagged in {degenerate} pairs (unconstrained directions kept at the guess)"
        );
    }
    if !errors.is_empty() {
        let n = errors.len() as f64;
        let mut t: Vec<f64> = errors.iter().map(|e| e.0).collect();
        t.sort_by(f64::total_cmp);
        println!(
            "  frame-to-frame error vs ground truth (LiDAR frame): mean {:.2} cm, median {:.2} cm, mean {:.3}°",
            t.iter().sum::<f64>() / n * 100.0,
            t[t.len() / 2] * 100.0,
            errors.iter().map(|e| e.1.to_degrees()).sum::<f64>() / n
        );
    }
    println!("  trajectory: {} ({:?} format, {frame})", args.out.display(), args.format);
    if let Some(note) = note {
        println!("  note: {note}");
    }
    Ok(())
}
