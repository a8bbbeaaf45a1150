//! `lodo odometry --kitti DIR --sequence XX --method M --out poses.txt` (or `--scans FOLDER_OR_BAG [--topic NAME]`
//! instead of `--kitti`/`--sequence`; `--format kitti|tum`): estimate a trajectory frame by frame.
//!
//! The methods, the fallback to constant velocity and the composition of poses are the `lodo` library's
//! [`lodo::Odometry`]; this command turns its flags into a [`lodo::OdometryConfig`] (refusing options a method
//! would ignore), reads the scans lazily, pushes them, and writes the trajectory (KITTI or TUM format; KITTI
//! camera frame for a KITTI sequence, the LiDAR frame for `--scans`, see [`super::scans`]), with a progress bar,
//! the summary and the comparison with ground truth.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use lodo::{Method, ModelSource, OdometryConfig};
use lodo_kitti::Sequence;

use super::scans::{DEFAULT_PERIOD_S, Scans, TrajectoryFormat, needs_kitti, write_trajectory};
use lodo_mkp::FrontEndConfig;
use lodo_register::geometry::relative_error;
use lodo_register::{IcpOdometryConfig, RansacConfig};
use nalgebra::Isometry3;

/// How the ICP methods undo the motion during a sweep (`--deskew`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Deskew {
    /// With per-point times where the scans have them, else not.
    Auto,
    /// With times from each point's azimuth (per-point times, where there are, still take precedence).
    Azimuth,
    /// Not at all.
    Off,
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
    /// Scans from anywhere instead of a KITTI sequence: a folder of `.bin`, `.pcd` or `.ply` files (natural name
    /// order), or a bag with sensor_msgs/PointCloud2 messages, streamed: a ROS 1 `.bag`, a ROS 2 `.db3` or
    /// `.mcap`, or a ROS 2 bag folder (metadata.yaml and its split files). A bag cut short is read up to its last
    /// complete message, with a warning. No calibration: the trajectory is written in the LiDAR frame.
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
    /// Also write the map: every scan at its estimated pose, in the LiDAR frame of the first scan,
    /// voxel-downsampled (`--map-voxel-m`), as binary `.ply` or `.pcd` (x y z intensity, float32; Open3D,
    /// CloudCompare, PCL and plyfile read both). Points beyond 80 m are left out.
    #[arg(long)]
    map_out: Option<PathBuf>,
    /// Voxel edge of the map of `--map-out` and `--rerun`, metres (one point per voxel: the centroid of the
    /// points in it).
    #[arg(long, default_value_t = 0.2)]
    map_voxel_m: f64,
    /// Also record the run for the Rerun viewer (an `.rrd` file; view it with `rerun PATH`): each scan at its
    /// pose, the map, the trajectory (and the ground truth where there is one), each pair's MKPs as segments,
    /// the pairs that fell back or were recovered, and plots of the error and the motion per pair
    /// (docs/viewer.md). Needs a lodo built with the `rerun` cargo feature.
    #[arg(long)]
    rerun: Option<PathBuf>,
    /// At most this many points of each scan in the `--rerun` recording (every n-th point).
    #[arg(long, default_value_t = super::viewer::DEFAULT_SCAN_POINTS, requires = "rerun")]
    rerun_scan_points: usize,
    /// A trained model run folder (network methods only; a `lodo train` output). Default: the model shipped in
    /// `crates/lodo/models/lodonet-sim`, trained on simulated data only (its MODEL_CARD.md has its figures).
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
    /// Process at most this many frames (counted after `--every`).
    #[arg(long)]
    max_frames: Option<usize>,
    /// Keep every K-th scan only (scan 0, K, 2K, …), as if the others had been dropped: a test of large motion
    /// and frame drops on any recording. Times, ground truth and the trajectory follow the kept scans.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    every: u64,
    /// Threads of libtorch's pools for the network methods (`OdometryConfig::threads`; 1 for OpenCV's SIFT
    /// too). Default 1: one pair's work gains little from more, and several runs at once, or a run beside
    /// other OpenMP programs, slow each other down many times over with a thread per core each.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    threads: u64,
    /// ICP methods and the hybrid: recover doubtful pairs (no estimate, not converged, degenerate, far from the
    /// prediction, the first pair) from guess-free hypotheses (`IcpOdometryConfig::recovery`). Default: on.
    #[arg(long)]
    recovery: Option<bool>,
    /// ICP methods and the hybrid: undo the motion during each sweep along the last pair's motion (and, for icp-*
    /// and gicp, again along the pair's own where it changed). `off` (the default: it needs the scans' true
    /// interval, docs/data.md); `auto`: with each point's time where the scans have one (a `time`, `t`,
    /// `timestamp` or `offset_time` field of PointCloud2, PCD or PLY), else not; `azimuth`: with times guessed
    /// from each point's azimuth (a sweep that starts and ends behind the sensor), per-point times taking
    /// precedence.
    #[arg(long, value_enum)]
    deskew: Option<Deskew>,
    /// Methods with the MKP front end: match a pair with few MKPs again with a wider window centred on the yaw
    /// between the scans (`FrontEndConfig::search`). Default: on.
    #[arg(long)]
    match_search: Option<bool>,
    /// Methods with the MKP front end: where the pair's own coarse motion (RANSAC on its MKPs, checked against
    /// the range images) is large, match again around where that motion puts each keypoint
    /// (`FrontEndConfig::guided`). Default: on, off in the light preset (the hybrid's).
    #[arg(long)]
    guided_matching: Option<bool>,
    /// Network methods: check each network motion against RANSAC on the same MKPs and take RANSAC's where
    /// clearly more MKPs agree with it (`OdometryConfig::network_check`). Default: on.
    #[arg(long)]
    network_check: Option<bool>,
    /// RANSAC inlier threshold for the MKP methods, metres.
    #[arg(long, default_value_t = RansacConfig::default().threshold_m)]
    ransac_threshold_m: f64,
    /// Target voxel edge of the ICP methods, metres.
    #[arg(long)]
    voxel_m: Option<f32>,
    /// The ICP methods' target: `voxel`, a persistent voxel map of everything seen within 100 m, updated with
    /// every scan (the default of icp-po2pl, gicp and hybrid: on the demo's test drive it halves the drift of
    /// the 20-scan window, docs/methods.md), or `window`, the last `--local-map-scans` scans rebuilt every scan
    /// (icp-po2po's only target, with 1 scan: scan to scan).
    #[arg(long, value_enum)]
    map: Option<MapKind>,
    /// Scans in the window map (with `--map window`, and icp-po2po; 1 = scan-to-scan). Default: 20
    /// (docs/methods.md), but 1 for icp-po2po
    /// (point-to-point against the centroids of a multi-scan map is biased by the map's sampling: 6.7 → 19.7 cm
    /// on a simulated sequence).
    #[arg(long)]
    local_map_scans: Option<usize>,
    /// MKP front-end preset (default or light) of the MKP methods and lodonet (use the preset its training data
    /// was made with). Default: `default`, but `light` for the hybrid, whose MKP estimate only has to land ICP in
    /// the right basin (the ICP refines it).
    #[arg(long)]
    preset: Option<lodo_mkp::Preset>,
    /// MKP methods and lodonet: the LiDAR that recorded the scans, for the range image (`lodo_range::Sensor`:
    /// hdl64e, vlp16, vlp32c, hdl32e, os1-64, os1-128), or `auto`: a model fitted to the first scans (their rings,
    /// or uniform rows over their field of view; printed; docs/sensors.md). Default: hdl64e with --kitti, auto
    /// with --scans. The ICP methods need none.
    #[arg(long)]
    sensor: Option<String>,
    /// Network methods: average over the pair and its mirror image (`OdometryConfig::mirror_average`;
    /// docs/model.md) — lodonet its regressors on the selected MKPs, lodonet-kabsch its selection's scores.
    /// Default: on for lodonet with a model trained with mirror augmentation (the shipped one, the demo's), else
    /// off.
    #[arg(long)]
    mirror_average: Option<bool>,
    /// lodonet with the mirror average: average its selection's scores over the pair and its mirror image too
    /// (two selection passes; `OdometryConfig::mirror_selection`, docs/model.md), which makes the estimate
    /// mirror-equivariant. Default: on wherever the mirror average is.
    #[arg(long)]
    mirror_selection: Option<bool>,
    /// lodonet-kabsch only: Geman–McClure kernel scale of the reweighted Kabsch, metres.
    #[arg(long)]
    irls_kernel_m: Option<f64>,
    /// MKP methods: slide MKPs on steep surfaces to their frame-i height (`FrontEndConfig::vertical_slide`, against
    /// the MKPs' pitch bias; docs/frontend.md). Default: true for lodonet-kabsch; for lodonet as its model's
    /// training MKPs were made (its config.json's `input.vertical_slide`); false for the others.
    #[arg(long)]
    vertical_slide: Option<bool>,
    /// MKP methods with the slide: what it levels against, `ground` (each scan's ground plane) or `sensor` (the
    /// LiDAR's xy plane; `FrontEndConfig::slide_reference`). Default: for lodonet as its model was trained (its
    /// config.json's `input.slide_reference`), else ground.
    #[arg(long)]
    slide_reference: Option<lodo_mkp::SlideReference>,
    /// MKP methods with the slide: the least steepness of a surface it moves points on, |cos| between a point's
    /// column tangent and the plane's normal (`FrontEndConfig::slide_steepness`). Default: for lodonet as its
    /// model was trained (its config.json's `input.slide_steepness`), else the front end's.
    #[arg(long)]
    slide_steepness: Option<f32>,
    #[command(flatten)]
    correction: super::KittiCorrection,
    /// Print one line per pair.
    #[arg(long)]
    verbose: bool,
}

/// Mean LiDAR-frame motion `next_from_prev` over every pair of the given sequences' ground truth
/// ([`lodo::mean_motion`]).
fn prior_motion(root: &std::path::Path, sequences: &[String]) -> Result<Isometry3<f64>> {
    if sequences.is_empty() {
        anyhow::bail!("--method cv-prior needs --prior-sequences (e.g. the training sequences 00,01,02)");
    }
    let mut motions = Vec::new();
    for id in sequences {
        let seq = Sequence::open(root, id)
            .with_context(|| format!("opening prior sequence {id} of {}", root.display()))?;
        let poses = seq.lidar_poses().with_context(|| {
            format!("prior sequence {id} of {} has no ground truth (poses/{id}.txt)", root.display())
        })?;
        motions.extend(lodo_kitti::next_from_prev(&poses));
    }
    lodo::mean_motion(&motions)
        .with_context(|| format!("the prior sequences {} have no frame pairs", sequences.join(",")))
}

/// The ICP target a method uses: `--map`, else the library's default for it ([`Method::default_icp`]: the
/// persistent voxel map, but scan-to-scan, a window of 1, for icp-po2po).
fn map_kind(method: Method, map: Option<MapKind>) -> MapKind {
    map.unwrap_or_else(|| match method.default_icp() {
        Some(icp) if icp.voxel_map.is_some() => MapKind::Voxel,
        _ => MapKind::Window,
    })
}

/// The method's ICP odometry with `--map`, `--local-map-scans` and `--voxel-m` applied.
fn icp_config(args: &Args) -> Option<IcpOdometryConfig> {
    let mut cfg = args.method.default_icp()?;
    cfg.voxel_map = match map_kind(args.method, args.map) {
        MapKind::Voxel => Some(cfg.voxel_map.unwrap_or_default()),
        MapKind::Window => None,
    };
    if let Some(n) = args.local_map_scans {
        cfg.local_map_scans = n.max(1);
    }
    if args.recovery == Some(false) {
        cfg.recovery = None;
    }
    (cfg.deskew, cfg.deskew_point_times) = match args.deskew.unwrap_or(Deskew::Off) {
        Deskew::Auto => (false, true),
        Deskew::Azimuth => (true, true),
        Deskew::Off => (false, false),
    };
    if let Some(v) = args.voxel_m {
        cfg.prepare.target_voxel_m = v;
        cfg.prepare.source_voxel_m = 2.0 * v;
        if let Some(vm) = cfg.voxel_map.as_mut() {
            vm.voxel_m = v;
        }
    }
    Some(cfg)
}

/// Refuse options the chosen method would silently ignore.
fn check_options(args: &Args) -> Result<()> {
    let m = args.method;
    let given = |flag: &str, is_set: bool, used: bool| -> Result<()> {
        if is_set && !used {
            anyhow::bail!("{flag} is not used by {m:?}");
        }
        Ok(())
    };
    given("--voxel-m", args.voxel_m.is_some(), m.uses_icp())?;
    given("--map", args.map.is_some(), m.uses_icp())?;
    given("--recovery", args.recovery.is_some(), m.uses_icp())?;
    given("--deskew", args.deskew.is_some(), m.uses_icp())?;
    given("--network-check", args.network_check.is_some(), m.uses_model())?;
    given("--match-search", args.match_search.is_some(), m.uses_front_end())?;
    given("--guided-matching", args.guided_matching.is_some(), m.uses_front_end())?;
    given(
        "--local-map-scans (only with the window map, --map window)",
        args.local_map_scans.is_some(),
        m.uses_icp() && map_kind(m, args.map) == MapKind::Window,
    )?;
    given("--preset", args.preset.is_some(), m.uses_front_end())?;
    given("--sensor", args.sensor.is_some(), m.uses_front_end())?;
    given("--vertical-slide", args.vertical_slide.is_some(), m.uses_front_end())?;
    given("--slide-reference", args.slide_reference.is_some(), m.uses_front_end())?;
    given("--slide-steepness", args.slide_steepness.is_some(), m.uses_front_end())?;
    given("--irls-kernel-m", args.irls_kernel_m.is_some(), m == Method::LodonetKabsch)?;
    given("--mirror-average", args.mirror_average.is_some(), m.uses_model())?;
    given("--mirror-selection", args.mirror_selection.is_some(), m == Method::Lodonet)?;
    given(
        "--ransac-threshold-m",
        (args.ransac_threshold_m - RansacConfig::default().threshold_m).abs() > 0.0,
        m.uses_ransac(),
    )?;
    Ok(())
}

/// The odometry the flags ask for, its front end's range image `sensor`'s ([`super::sensor::choose`]).
fn make_odometry(args: &Args, sensor: &lodo_mkp::Sensor) -> Result<lodo::Odometry> {
    check_options(args)?;
    let method = args.method;
    // The MKP front end's preset: as told (for lodonet, the one its training data was made with, `lodo preprocess
    // --preset`), else the method's default.
    let preset = args.preset.unwrap_or(method.default_preset());
    let model = method.uses_model().then(|| match &args.model {
        Some(dir) => ModelSource::Dir(dir.clone()),
        None => ModelSource::Shipped,
    });
    // The vertical slide, its plane and its steepness bound: as told, else the method's default; lodonet's follow
    // its model's training MKPs (its config.json, read once).
    let model_input = model.as_ref().map(ModelSource::config).transpose()?.map(|c| c.model.input);
    let default = method.slide(model_input.as_ref());
    let slide = lodo::Slide {
        on: args.vertical_slide.unwrap_or(default.on),
        reference: args.slide_reference.unwrap_or(default.reference),
        steepness: args.slide_steepness.unwrap_or(default.steepness),
    };
    for (flag, given) in [
        ("--slide-reference", args.slide_reference.is_some()),
        ("--slide-steepness", args.slide_steepness.is_some()),
    ] {
        if given && !slide.on {
            anyhow::bail!("{flag} is only used with the vertical slide, which {method:?} does not use here");
        }
    }
    let mut config = OdometryConfig {
        front_end: method.uses_front_end().then(|| {
            let mut c = FrontEndConfig::preset(preset).with_sensor(sensor);
            slide.apply(&mut c);
            if args.match_search == Some(false) {
                c.search = None;
            }
            match args.guided_matching {
                Some(false) => c.guided = None,
                Some(true) if c.guided.is_none() => c.guided = Some(lodo_mkp::GuidedMatching::default()),
                _ => {}
            }
            c
        }),
        ransac: RansacConfig { threshold_m: args.ransac_threshold_m, ..RansacConfig::default() },
        icp: icp_config(args),
        // An empty `.bin` in a KITTI sequence: pairs without estimate, as before the library facade existed.
        empty_scans: lodo::EmptyScans::FallBack,
        mirror_average: args.mirror_average,
        mirror_selection: args.mirror_selection,
        threads: Some(usize::try_from(args.threads).unwrap_or(usize::MAX)),
        network_check: args.network_check,
        ..OdometryConfig::default()
    };
    if method.uses_model() {
        if let Some(kernel_m) = args.irls_kernel_m {
            if !(kernel_m.is_finite() && kernel_m > 0.0) {
                anyhow::bail!("--irls-kernel-m {kernel_m}: must be a positive number of metres");
            }
            config.lodonet_kabsch.kernel_m = kernel_m;
        }
        if args.model.is_none() {
            eprintln!(
                "lodo: no --model given: using the shipped model ({}, trained on simulated data only)",
                lodo::shipped::DIR
            );
        }
        config.model = model.unwrap_or_default();
        let Some(cache) = &args.mkp_cache else { return Ok(lodo::Odometry::new(method, &config)?) };
        let (kitti, sequence) = needs_kitti("--mkp-cache", args.kitti.as_ref(), args.sequence.as_ref())?;
        let path = cache.join(format!("{sequence}.safetensors"));
        let data = lodo_mkp::SequenceDataset::read(&path)
            .with_context(|| format!("reading the MKP cache {}", path.display()))?;
        let seq = args.correction.open(&kitti, &sequence)?;
        let cached_deg: f64 =
            data.metadata.get("kitti_vertical_correction_deg").map_or(Ok(0.0), |v| v.parse())?;
        let deg = args.correction.kitti_vertical_correction_deg;
        if cached_deg != deg {
            anyhow::bail!(
                "{}: made with --kitti-vertical-correction-deg {cached_deg}, but {deg} is asked for here",
                path.display()
            );
        }
        if data.n_pairs() + 1 != seq.len() {
            anyhow::bail!(
                "{}: {} pairs, but sequence {sequence} has {} scans (made from another dataset?)",
                path.display(),
                data.n_pairs(),
                seq.len()
            );
        }
        if let (Some(want), Some(have)) = (args.preset, data.metadata.get("preset"))
            && want.to_string() != *have
        {
            anyhow::bail!("{}: made with the {have} preset, not {want}", path.display());
        }
        if let Some(have) = data.metadata.get("sensor")
            && have != sensor.name
        {
            anyhow::bail!("{}: made for the {have} sensor, not {sensor}", path.display());
        }
        let cached_slide = lodo_mkp::made_with_vertical_slide(&data.metadata);
        if cached_slide != slide.on {
            anyhow::bail!(
                "{}: made with vertical_slide {cached_slide}, but {method:?} uses {} here (make the cache with `lodo \
                 preprocess{}` or pass --vertical-slide {cached_slide})",
                path.display(),
                slide.on,
                if slide.on { " --vertical-slide" } else { "" }
            );
        }
        let cached_reference = lodo_mkp::slide_reference_of(&data.metadata);
        if slide.on && cached_reference != slide.reference {
            anyhow::bail!(
                "{}: slid against the {cached_reference} plane, but {method:?} slides against the {reference} plane \
                 here (make the cache with `lodo preprocess --vertical-slide --slide-reference {reference}` or pass \
                 --slide-reference {cached_reference})",
                path.display(),
                reference = slide.reference,
            );
        }
        let (cached_steepness, steepness) = (lodo_mkp::slide_steepness_of(&data.metadata), slide.steepness);
        if slide.on && cached_steepness != steepness {
            anyhow::bail!(
                "{}: slid at steepness {cached_steepness}, but {method:?} slides at {steepness} here (make the cache \
                 with `lodo preprocess --vertical-slide --slide-steepness {steepness}` or pass --slide-steepness \
                 {cached_steepness})",
                path.display()
            );
        }
        return Ok(lodo::Odometry::with_mkp_cache(method, &config, data)?);
    }
    if args.model.is_some() {
        anyhow::bail!("--model is only used by network methods; {method:?} does not take one");
    }
    if args.mkp_cache.is_some() {
        anyhow::bail!("--mkp-cache is only used by the network methods (lodonet, lodonet-kabsch)");
    }
    if method == Method::CvPrior {
        let (kitti, _) = needs_kitti("--method cv-prior", args.kitti.as_ref(), args.sequence.as_ref())?;
        config.cv_prior_next_from_prev = Some(prior_motion(&kitti, &args.prior_sequences)?);
    }
    if method != Method::CvPrior && !args.prior_sequences.is_empty() {
        anyhow::bail!("--prior-sequences is only used by cv-prior");
    }
    Ok(lodo::Odometry::new(method, &config)?)
}

/// The points of scan `i`.
fn read_points(seq: &Scans, i: usize) -> Result<Vec<[f32; 4]>> {
    let mut scan = super::scans::ReadScan::default();
    seq.read_into(i, &mut scan)?;
    Ok(scan.points)
}

/// Run `lodo odometry`.
pub fn run(args: Args) -> Result<()> {
    let seq = Scans::open(
        args.kitti.as_deref(),
        args.sequence.as_deref(),
        args.scans.as_deref(),
        args.topic.as_deref(),
        &args.correction,
    )?;
    for warning in seq.warnings() {
        eprintln!("warning: {warning}");
    }
    let every = usize::try_from(args.every).unwrap_or(usize::MAX);
    let kept: Vec<usize> =
        (0..seq.len()).step_by(every).take(args.max_frames.unwrap_or(usize::MAX)).collect();
    let frames = kept.len();
    // The front end's sensor: as told, else hdl64e for a KITTI sequence and fitted to the scans for `--scans`.
    let sensor = if args.method.uses_front_end() {
        let default = if args.scans.is_some() { super::sensor::AUTO } else { "hdl64e" };
        let name = args.sensor.as_deref().unwrap_or(default);
        super::sensor::choose(name, frames, |i| read_points(&seq, kept[i]), &seq.label())?
    } else {
        lodo_mkp::Sensor::default()
    };
    let mut odometry = make_odometry(&args, &sensor)?;
    let gt = seq.lidar_poses().map(|p| {
        let kept_poses: Vec<Isometry3<f64>> = kept.iter().map(|&i| p[i]).collect();
        lodo_kitti::next_from_prev(&kept_poses)
    });

    let bar = ProgressBar::new(frames as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} frames, {per_sec}, eta {eta}")
            .context("progress bar template")?
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("{:?} {}", args.method, seq.label()));
    // Per-pair lines and warnings on stderr, above the bar; also when there is no terminal (a hidden bar's
    // `println` drops them).
    let say = |line: String| bar.suspend(|| eprintln!("{line}"));

    let mut world_from_lidar = vec![Isometry3::identity()];
    let mut no_estimate: Vec<(&str, usize)> = Vec::new();
    let mut degenerate = 0usize;
    let mut errors: Vec<(f64, f64)> = Vec::new();
    // The kept scans' own times where there is one per scan and they increase (the library refuses times out of
    // order; `times.txt` is not checked when read), else KITTI's 10 Hz: constant velocity is per second.
    let kept_stamps_s: Option<Vec<f64>> =
        seq.stamps_s().filter(|s| s.len() >= seq.len()).map(|s| kept.iter().map(|&i| s[i]).collect());
    let stamps_s = kept_stamps_s
        .as_ref()
        .filter(|s| s.iter().all(|t| t.is_finite()) && s.windows(2).all(|w| w[0] < w[1]));
    let mut estimate_s = 0.0;
    let started = Instant::now();
    // Each scan is read on a thread of its own while the one before is estimated.
    let mut recovered = 0usize;
    let mut warned: Vec<&str> = Vec::new();
    if !(args.map_voxel_m.is_finite() && args.map_voxel_m > 0.0) {
        anyhow::bail!("--map-voxel-m must be a positive number of metres, not {}", args.map_voxel_m);
    }
    if let Some(path) = &args.map_out
        && !matches!(
            lodo_pointcloud::FileFormat::from_path(path),
            Some(lodo_pointcloud::FileFormat::Ply | lodo_pointcloud::FileFormat::Pcd)
        )
    {
        anyhow::bail!("--map-out {}: write the map as .ply or .pcd", path.display());
    }
    let map = (args.map_out.is_some() || args.rerun.is_some())
        .then(|| super::map::MapWorker::spawn(args.map_voxel_m));
    if let Some(path) = &args.rerun {
        super::viewer::check_path(path)?;
    }
    let mut recording = args
        .rerun
        .as_deref()
        .map(|p| super::viewer::Recording::create(p, args.rerun_scan_points))
        .transpose()?;
    let mut timed_scans = 0usize;
    let read_s = seq.for_each_read_ahead(&kept, |i, scan| {
        let t1 = Instant::now();
        let stamp_s = stamps_s.map_or(kept[i] as f64 * DEFAULT_PERIOD_S, |s| s[i]);
        let step = odometry
            .push_with_point_times(&scan.points, scan.point_times_s.as_deref(), stamp_s)
            .with_context(|| format!("frame {i}"))?;
        timed_scans += usize::from(scan.point_times_s.is_some());
        estimate_s += t1.elapsed().as_secs_f64();
        bar.inc(1);
        if let Some(map) = &map {
            map.add(&scan.points, &step.world_from_lidar)?;
        }
        if let Some(rec) = &mut recording {
            rec.scan(i, stamp_s, &scan.points, &step.world_from_lidar)?;
        }
        let Some(motion) = step.next_from_prev else { return Ok(()) };
        degenerate += usize::from(step.degenerate);
        recovered += usize::from(step.recovered);
        if args.verbose && step.recovered {
            say(format!("pair {}-{i}: doubtful first estimate; recovered", i - 1));
        }
        if let Some(why) = &step.fell_back {
            // Each kind of fallback is reported the first time it happens (every time with --verbose).
            if args.verbose || !warned.contains(&why.label) {
                say(format!(
                    "warning: pair {}-{i} ({}): no estimate ({why}); constant velocity{}",
                    i - 1,
                    seq.frame_name(kept[i]),
                    if args.verbose { "" } else { " (further such pairs are counted in the summary)" }
                ));
                warned.push(why.label);
            }
            match no_estimate.iter_mut().find(|(l, _)| *l == why.label) {
                Some(entry) => entry.1 += 1,
                None => no_estimate.push((why.label, 1)),
            }
        }
        world_from_lidar.push(step.world_from_lidar);
        let error = gt.as_ref().map(|gt| relative_error(&motion, &gt[i - 1]));
        if let Some(rec) = &mut recording {
            let fell_back = step.fell_back.as_ref().map(ToString::to_string);
            let world_from_prev = &world_from_lidar[world_from_lidar.len() - 2];
            let mkps =
                odometry.last_mkps().map(|rows| super::viewer::mkp_segments(rows, world_from_prev, &motion));
            rec.pair(&super::viewer::PairEvent {
                frames: (i - 1, i),
                next_from_prev: &motion,
                world_from_prev,
                mkps: mkps.as_deref(),
                fell_back: fell_back.as_deref(),
                recovered: step.recovered,
                error,
            })?;
        }
        if let Some((t, r)) = error {
            errors.push((t, r));
            if args.verbose {
                say(format!("pair {}-{i}: t_err {:.1} cm, r_err {:.3}°", i - 1, t * 100.0, r.to_degrees()));
            }
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();
    let (out_poses, frame) = seq.output_poses(&world_from_lidar);
    let note = write_trajectory(&args.out, args.format, &out_poses, kept_stamps_s.as_deref())?;
    // The map's points once, for the file and the recording.
    let map_points = match map {
        Some(map) => map.finish()?.points(),
        None => Vec::new(),
    };
    let map_summary = match &args.map_out {
        Some(path) => {
            let n = super::map::write(path, &map_points)
                .with_context(|| format!("writing the map {}", path.display()))?;
            Some(format!(
                "  map: {} ({n} points, one per {} m voxel, LiDAR frame of scan 0)",
                path.display(),
                args.map_voxel_m
            ))
        }
        _ => None,
    };
    let recording_summary = match recording {
        Some(rec) => {
            // The ground truth in the LiDAR frame of the first kept scan, like the estimate.
            let gt_world = seq.lidar_poses().zip(kept.first()).map(|(p, &first)| {
                let first_inv = p[first].inverse();
                kept.iter().map(|&i| first_inv * p[i]).collect::<Vec<_>>()
            });
            let path = rec.finish(&map_points, &world_from_lidar, gt_world.as_deref())?;
            Some(format!("  recording: {} (view it with `rerun {}`)", path.display(), path.display()))
        }
        None => None,
    };

    let pairs = frames.saturating_sub(1);
    println!(
        "method {:?}, {}: {frames} frames, {pairs} pairs{}",
        args.method,
        seq.label(),
        if every > 1 { format!(" (every {every}th scan of {})", seq.len()) } else { String::new() }
    );
    println!(
        "  speed: {:.1} frames/s end to end ({:.1} frames/s in the estimation alone; {:.1} ms/frame reading, on a \
         reader thread one scan ahead)",
        frames as f64 / wall_s,
        frames as f64 / estimate_s.max(1e-9),
        read_s / frames.max(1) as f64 * 1e3
    );
    let failed: usize = no_estimate.iter().map(|(_, n)| n).sum();
    println!("  no estimate: {failed} of {pairs} pairs (fell back to constant velocity)");
    for (label, n) in &no_estimate {
        println!("    {n} × {label}");
    }
    if recovered > 0 {
        println!(
            "  recovered: {recovered} of {pairs} pairs had a doubtful first estimate and a guess-free alternative \
             fitted clearly better"
        );
    }
    if let Some(misfits) = odometry.front_end_misfits().filter(|&n| n > 0) {
        println!("  front end: {misfits} scans did not fit the range image (no MKP guess there; ICP alone)");
    }
    if let Some(guesses) = odometry.mkp_guesses() {
        println!(
            "  MKP guess (SIFT front end) computed for {guesses} of {pairs} pairs (where ICP from constant velocity \
             was doubtful)"
        );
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
    if args.method.uses_icp() {
        let deskew = match (args.deskew.unwrap_or(Deskew::Off), timed_scans) {
            (Deskew::Off, 0) => "off".to_string(),
            (Deskew::Off, n) => {
                format!("off ({n} of {frames} scans had per-point time: --deskew auto uses it)")
            }
            (_, n) if n > 0 => format!("with per-point time ({n} of {frames} scans had it)"),
            (Deskew::Azimuth, _) => "with times from the azimuth (no scan had per-point time)".to_string(),
            (Deskew::Auto, _) => "none (no scan had per-point time)".to_string(),
        };
        println!("  deskew: {deskew}");
    }
    for warning in seq.warnings() {
        println!("  warning: {warning}");
    }
    println!("  trajectory: {} ({:?} format, {frame})", args.out.display(), args.format);
    for line in [map_summary, recording_summary].into_iter().flatten() {
        println!("{line}");
    }
    if let Some(note) = note {
        println!("  note: {note}");
    }
    Ok(())
}
