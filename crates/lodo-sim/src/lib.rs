//! A simulated LiDAR world for lodo: long, realistic Velodyne HDL-64E sequences with exact poses and per-point
//! SemanticKITTI labels, written in the KITTI odometry layout so every later stage runs unchanged on simulated
//! and real data.
//!
//! - [`world`]: procedural streets from a seed in three [`Style`]s (dense urban grid, suburban houses and yards,
//!   open road), with curbs, slopes, crossings, facades with windows, balconies and gaps, poles, signs, trees,
//!   hedges, fences, parked cars, and moving cars, cyclists and pedestrians; the ego drives a vehicle-like
//!   trajectory (0–15 m/s, turns at crossings, stops, pitch and roll) on a random walk or on a KITTI-like test
//!   drive ([`Route`]: 2+ km with many turns, a stop and a loop back past its start).
//! - [`motion`]: what carries the sensor ([`Platform`]: the car, a fast road drive up to 49 m/s, an aggressive
//!   driver with yaw rates up to 60°/s, a handheld walker with look-around sweeps up to 88°/s and six-degree shake)
//!   and its pose at any time; [`route`]: the walks on the street grid (random, KITTI-like) it follows.
//! - [`drops`]: frame drops (random and in bursts) that keep the kept scans' true times and poses.
//! - [`sensor`]: the LiDAR as data (beam table, firings per turn, range limits, noise, return model).
//! - [`lidar`]: one sweep cast through a BVH ([`bvh`]) in parallel (rayon), motion-compensated as KITTI's
//!   odometry scans are, or optionally with the rolling sweep of a real spinning sensor (each column fired from
//!   the pose of its own instant), deterministic per-ray noise, and KITTI's point order.
//! - [`simulate_sequence`]: writes one sequence (`velodyne/*.bin`, `labels/*.label`, `calib.txt`, `times.txt`,
//!   `poses/XX.txt`) through `lodo-kitti`, streaming: one scan in memory at a time.
//! - [`corpus`]: recipes for training corpora, many varied worlds (relief, speeds, stops, turns, sensor mount)
//!   from one master seed.
//! - [`stats`]: the realism figures (points, range histogram, ground share, fill ratio, reflectance) computed the
//!   same way on simulated and real scans.
//!
//! Same seed and settings give byte-identical files: all randomness comes from this crate's own hash-based
//! generator ([`rng`]), keyed by seed, sequence, frame, beam and column, never by thread scheduling.
//!
//! Architecture invariant: depends on `lodo-kitti`, `lodo-range` (sensor tables) and `lodo-pointcloud` (the PCD
//! scans with per-point time) only among lodo crates, and on neither OpenCV nor libtorch.
//!
//! One scan of a suburban world, as the HDL-64E sees it:
//!
//! ```
//! # fn main() -> Result<(), lodo_sim::SimError> {
//! use lodo_sim::{RenderBuffers, RenderedScan, SensorModel, Style, SweepOptions, build_world, render_scan};
//! let sensor = SensorModel::hdl64e();
//! let world = build_world(Style::Suburban, 7, 2, 0.1, &sensor)?; // seed 7, 2 frames at 10 Hz
//! let opts = SweepOptions { t_ref_s: 0.0, motion_skew: false, noise_seed: 1, frame: 0 };
//! let mut scan = RenderedScan::default();
//! render_scan(&world, &sensor, &opts, &mut RenderBuffers::default(), &mut scan);
//! assert!(scan.points.len() > 50_000, "{} points", scan.points.len());
//! assert_eq!(scan.points.len(), scan.labels.len());
//! # Ok(()) }
//! ```

mod builder;
pub mod bvh;
pub mod corpus;
pub mod drops;
mod error;
pub mod geom;
pub mod lidar;
pub mod material;
pub mod motion;
pub mod path;
pub mod rng;
pub mod route;
pub mod sensor;
pub mod stats;
pub mod world;

use std::path::{Path, PathBuf};
use std::time::Instant;

use lodo_kitti::{Calibration, cam_poses_from_lidar, write_atomic, write_labels, write_poses, write_scan};
use nalgebra::{Isometry3, Matrix3x4, Translation3, UnitQuaternion};

pub use drops::FrameDrops;
pub use error::SimError;
pub use lidar::{RenderBuffers, RenderedScan, SweepOptions, render_scan};
pub use motion::{Ego, Platform};
pub use route::Route;
pub use sensor::{BlockedSector, SensorModel, ZeroReflectance};
pub use world::{World, WorldVariation, build_world, build_world_varied};

/// Result alias for this crate.
pub type Result<T, E = SimError> = std::result::Result<T, E>;

/// A world style.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Style {
    /// Dense city grid: continuous facades, parked cars, many pedestrians.
    Urban,
    /// Detached houses with yards, hedges, fences, trees; few agents.
    Suburban,
    /// Open road: a curvy two-by-two-lane road through fields with guard rails, sparse trees and buildings.
    Highway,
}

impl Style {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Style::Urban => "urban",
            Style::Suburban => "suburban",
            Style::Highway => "highway",
        }
    }
}

/// Which style each sequence gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StyleChoice {
    /// The same style for every sequence.
    Fixed(Style),
    /// Sequence `k` gets urban, suburban, highway for `k mod 3` = 0, 1, 2.
    Mixed,
}

impl StyleChoice {
    /// The style of sequence number `seq`.
    pub fn for_sequence(self, seq: u32) -> Style {
        match self {
            StyleChoice::Fixed(s) => s,
            StyleChoice::Mixed => [Style::Urban, Style::Suburban, Style::Highway][(seq % 3) as usize],
        }
    }

    /// Parse `urban`, `suburban`, `highway` (or `open-road`), `mixed`.
    pub fn parse(text: &str) -> Result<Self> {
        Ok(match text {
            "urban" => StyleChoice::Fixed(Style::Urban),
            "suburban" => StyleChoice::Fixed(Style::Suburban),
            "highway" | "open-road" => StyleChoice::Fixed(Style::Highway),
            "mixed" => StyleChoice::Mixed,
            other => {
                return Err(SimError::BadConfig(format!(
                    "unknown style `{other}` (expected urban, suburban, highway or mixed)"
                )));
            }
        })
    }
}

/// Settings of a simulation run. [`SimConfig::new`] gives the KITTI-like defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// The LiDAR.
    pub sensor: SensorModel,
    /// Scans per sequence (≥ 1).
    pub frames: usize,
    /// Master seed.
    pub seed: u64,
    /// World style per sequence.
    pub style: StyleChoice,
    /// How the ego's route is planned (city styles; [`Route::KittiLike`] needs urban or suburban). Default: the
    /// random walk.
    pub route: Route,
    /// Rolling sweep: each column fired from its own pose, as a spinning LiDAR's raw scans are. Default: off, as
    /// in the KITTI odometry benchmark, whose scans were motion-compensated with the GPS/IMU ("this effect has
    /// been eliminated from this postprocessed data by compensating for the egomotion", KITTI devkit); KISS-ICP
    /// does not deskew them either, and deskewing them makes lodo's ICP worse.
    pub motion_skew: bool,
    /// Also write each scan as `pcd/NNNNNN.pcd` beside `velodyne/` with a per-point `time` field (float32 seconds
    /// from the scan's reference time, Velodyne's convention; with [`Self::motion_skew`] each point's firing
    /// time), which `lodo odometry --scans DIR/pcd` deskews with. Default: off.
    pub point_time_pcd: bool,
    /// What carries the sensor. Default: the car.
    pub platform: Platform,
    /// Time between scans, seconds (KITTI: 0.1): 1 / the scan rate, 5–20 Hz ([`SimConfig::set_scan_rate_hz`]).
    /// The sensor spins at the scan rate (its sweep lasts one period) with its own firings per turn.
    pub frame_period_s: f64,
    /// Scans not written (random and in bursts); the kept ones keep their true times and poses. Default: none.
    pub drops: FrameDrops,
    /// Write SemanticKITTI labels. Default: on.
    pub write_labels: bool,
    /// Calibration written to `calib.txt`; `Tr` converts the LiDAR poses to the camera-frame pose file.
    pub calibration: Calibration,
    /// Replace an existing, non-empty sequence folder.
    pub overwrite: bool,
}

/// KITTI odometry sequence 00's `Tr` (LiDAR to left camera), row-major 3x4.
pub const KITTI_00_TR: [f64; 12] = [
    4.276802385584e-04,
    -9.999672484946e-01,
    -8.084491683471e-03,
    -1.198459927713e-02,
    -7.210626507497e-03,
    8.081198471645e-03,
    -9.999413164504e-01,
    -5.403984729748e-02,
    9.999738645903e-01,
    4.859485810390e-04,
    -7.206933692422e-03,
    -2.921968648686e-01,
];

/// KITTI odometry sequence 00's projection matrices P0..P3, row-major 3x4.
pub const KITTI_00_P: [[f64; 12]; 4] = [
    [7.18856e2, 0.0, 6.071928e2, 0.0, 0.0, 7.18856e2, 1.852157e2, 0.0, 0.0, 0.0, 1.0, 0.0],
    [7.18856e2, 0.0, 6.071928e2, -3.861448e2, 0.0, 7.18856e2, 1.852157e2, 0.0, 0.0, 0.0, 1.0, 0.0],
    [
        7.18856e2,
        0.0,
        6.071928e2,
        4.538225e1,
        0.0,
        7.18856e2,
        1.852157e2,
        -1.130887e-1,
        0.0,
        0.0,
        1.0,
        3.779761e-3,
    ],
    [
        7.18856e2,
        0.0,
        6.071928e2,
        -3.372877e2,
        0.0,
        7.18856e2,
        1.852157e2,
        2.369057,
        0.0,
        0.0,
        1.0,
        4.915215e-3,
    ],
];

/// The KITTI sequence 00 calibration (the default of [`SimConfig`]).
pub fn kitti_00_calibration() -> Calibration {
    let tr = Matrix3x4::from_row_slice(&KITTI_00_TR);
    let rot = nalgebra::Rotation3::from_matrix(&tr.fixed_view::<3, 3>(0, 0).into_owned());
    let cam_from_lidar = Isometry3::from_parts(
        Translation3::new(tr[(0, 3)], tr[(1, 3)], tr[(2, 3)]),
        UnitQuaternion::from_rotation_matrix(&rot),
    );
    let projections = KITTI_00_P.map(|p| Some(Matrix3x4::from_row_slice(&p)));
    Calibration { cam_from_lidar, projections }
}

impl SimConfig {
    /// KITTI-like defaults: HDL-64E, mixed styles, motion-compensated scans, 10 Hz, labels, KITTI 00 calibration.
    pub fn new(frames: usize, seed: u64) -> Self {
        Self {
            sensor: SensorModel::hdl64e(),
            frames,
            seed,
            style: StyleChoice::Mixed,
            route: Route::RandomWalk,
            motion_skew: false,
            point_time_pcd: false,
            platform: Platform::Car,
            frame_period_s: 0.1,
            drops: FrameDrops::default(),
            write_labels: true,
            calibration: kitti_00_calibration(),
            overwrite: false,
        }
    }

    /// Set the scan rate (5–20 Hz; [`SimError::BadScanRate`] otherwise): the frame period is its inverse.
    pub fn set_scan_rate_hz(&mut self, hz: f64) -> Result<()> {
        check_scan_rate(hz)?;
        self.frame_period_s = 1.0 / hz;
        Ok(())
    }

    /// The scan rate, Hz.
    pub fn scan_rate_hz(&self) -> f64 {
        1.0 / self.frame_period_s
    }

    /// The sensor as this run uses it: carried by the platform ([`Platform::carried_sensor`]) and spinning at the
    /// scan rate (the same firings per turn; a real sensor trades them for rate, this one keeps the range image's
    /// layout so that rates compare on motion alone). At 10 Hz with the car: the configured sensor unchanged.
    pub fn run_sensor(&self) -> SensorModel {
        let mut s = self.platform.carried_sensor(&self.sensor);
        let hz = self.scan_rate_hz();
        if (s.rotation_hz - hz).abs() > 1e-9 {
            s.rotation_hz = hz;
        }
        s
    }

    /// Check the settings.
    pub fn validate(&self) -> Result<()> {
        if self.frames == 0 {
            return Err(SimError::BadConfig("frames must be at least 1".into()));
        }
        if self.frames > 1_000_000 {
            return Err(SimError::BadConfig(format!("{} frames is more than 1 000 000", self.frames)));
        }
        check_scan_rate(self.scan_rate_hz())?;
        self.drops.validate()?;
        self.sensor
            .validate()
            .map_err(|message| SimError::BadSensor { origin: self.sensor.name.clone(), message })
    }
}

/// Scan rates the simulator makes, Hz.
pub const SCAN_RATES_HZ: std::ops::RangeInclusive<f64> = 5.0..=20.0;

fn check_scan_rate(hz: f64) -> Result<()> {
    // 1 / (1 / hz) may differ from hz in the last bit.
    if hz.is_finite()
        && hz >= SCAN_RATES_HZ.start() * (1.0 - 1e-12)
        && hz <= SCAN_RATES_HZ.end() * (1.0 + 1e-12)
    {
        Ok(())
    } else {
        Err(SimError::BadScanRate { hz })
    }
}

/// What [`simulate_sequence`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceSummary {
    /// Sequence id ("00").
    pub id: String,
    /// Style of its world.
    pub style: Style,
    /// Scans written.
    pub frames: usize,
    /// Scans dropped between them (their slots are gaps in `times.txt`).
    pub dropped: usize,
    /// Time of the last scan written, seconds.
    pub duration_s: f64,
    /// Mean points per scan.
    pub mean_points: f64,
    /// Path length of the ego, metres.
    pub distance_m: f64,
    /// Static primitives in the world.
    pub static_primitives: usize,
    /// Agents (moving cars, cyclists, pedestrians) in the world.
    pub agents: usize,
    /// Seconds spent building the world.
    pub build_s: f64,
    /// Seconds spent casting rays.
    pub render_s: f64,
    /// Seconds in total (incl. writing files).
    pub total_s: f64,
}

impl SequenceSummary {
    /// Scans per second of ray casting alone.
    pub fn render_scans_per_s(&self) -> f64 {
        self.frames as f64 / self.render_s.max(1e-9)
    }

    /// Scans per second end to end (world building, casting, writing).
    pub fn scans_per_s(&self) -> f64 {
        self.frames as f64 / self.total_s.max(1e-9)
    }
}

/// The two-digit folder name of sequence number `seq` (`0..=99`).
pub fn sequence_id(seq: u32) -> Result<String> {
    if seq > 99 {
        return Err(SimError::BadConfig(format!("sequence number {seq} does not fit two digits (0..=99)")));
    }
    Ok(format!("{seq:02}"))
}

/// The world seed of sequence `seq` under master seed `seed`.
pub fn world_seed(seed: u64, seq: u32) -> u64 {
    rng::hash(&[seed, u64::from(seq), 0x5EED])
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SimError + '_ {
    move |source| SimError::Io { path: path.to_path_buf(), source }
}

/// Poses of the sequence (`lidar0_from_lidar_i`) and the frame times.
pub fn sequence_poses(world: &World, frames: usize, frame_period_s: f64) -> (Vec<f64>, Vec<Isometry3<f64>>) {
    let times: Vec<f64> = (0..frames).map(|i| i as f64 * frame_period_s).collect();
    let poses = poses_at(world, &times);
    (times, poses)
}

/// Poses `lidar0_from_lidar(t)` at the times `times_s` (lidar0: the pose at time 0).
pub fn poses_at(world: &World, times_s: &[f64]) -> Vec<Isometry3<f64>> {
    let world_from_lidar0 = world.world_from_lidar(0.0);
    let inv0 = world_from_lidar0.inverse();
    times_s.iter().map(|&t| inv0 * world.world_from_lidar(t)).collect()
}

/// The slots (frame numbers at the scan rate) of the scans sequence `seq` writes: `0..frames` without drops.
pub fn kept_slots(config: &SimConfig, seq: u32) -> Result<Vec<u64>> {
    config.drops.kept_slots(config.frames, rng::hash(&[config.seed, u64::from(seq), 0xD809]))
}

/// Simulate sequence number `seq` into `out_root` (KITTI layout). `progress(done, total)` is called after each
/// written scan. Scans are streamed to disk; memory does not grow with the sequence length.
pub fn simulate_sequence(
    config: &SimConfig,
    out_root: &Path,
    seq: u32,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<SequenceSummary> {
    config.validate()?;
    let id = sequence_id(seq)?;
    let t_start = Instant::now();
    let seq_dir = out_root.join("sequences").join(&id);
    if seq_dir.exists() {
        let non_empty = std::fs::read_dir(&seq_dir).map_err(io_err(&seq_dir))?.next().is_some();
        if non_empty && !config.overwrite {
            return Err(SimError::OutputExists { path: seq_dir });
        }
        std::fs::remove_dir_all(&seq_dir).map_err(io_err(&seq_dir))?;
    }
    let velodyne = seq_dir.join("velodyne");
    let pcd_dir = seq_dir.join("pcd");
    let labels_dir = seq_dir.join("labels");
    let poses_dir = out_root.join("poses");
    for d in [&velodyne, &poses_dir] {
        std::fs::create_dir_all(d).map_err(io_err(d))?;
    }
    if config.write_labels {
        std::fs::create_dir_all(&labels_dir).map_err(io_err(&labels_dir))?;
    }
    if config.point_time_pcd {
        std::fs::create_dir_all(&pcd_dir).map_err(io_err(&pcd_dir))?;
    }
    let style = config.style.for_sequence(seq);
    let variation =
        WorldVariation { route: config.route, platform: config.platform, ..WorldVariation::default() };
    let slots = kept_slots(config, seq)?;
    let sensor = config.run_sensor();
    let world = build_world_varied(
        style,
        world_seed(config.seed, seq),
        slots.last().map_or(0, |s| *s as usize + 1),
        config.frame_period_s,
        &sensor,
        &variation,
    )?;
    let build_s = t_start.elapsed().as_secs_f64();
    // Ground truth first: an interrupted run leaves fewer scans than poses, which the KITTI reader reports.
    let times: Vec<f64> = slots.iter().map(|&k| k as f64 * config.frame_period_s).collect();
    let lidar_poses = poses_at(&world, &times);
    write_atomic(&seq_dir.join("calib.txt"), config.calibration.to_kitti_string().as_bytes())?;
    let times_text: String = times.iter().map(|t| format!("{t:.6e}\n")).collect();
    write_atomic(&seq_dir.join("times.txt"), times_text.as_bytes())?;
    let cam_poses = cam_poses_from_lidar(&lidar_poses, &config.calibration.cam_from_lidar);
    write_poses(&poses_dir.join(format!("{id}.txt")), &cam_poses)?;
    let mut buffers = RenderBuffers::default();
    let mut scan = RenderedScan::default();
    let mut render_s = 0.0;
    let mut total_points = 0usize;
    let noise_seed = rng::hash(&[config.seed, u64::from(seq), 0x0015E]);
    for (frame, (&t, &slot)) in times.iter().zip(&slots).enumerate() {
        let t0 = Instant::now();
        // The noise is keyed by the slot: a kept scan is the scan of its slot in a run without drops.
        let opts = SweepOptions { t_ref_s: t, motion_skew: config.motion_skew, noise_seed, frame: slot };
        render_scan(&world, &sensor, &opts, &mut buffers, &mut scan);
        render_s += t0.elapsed().as_secs_f64();
        total_points += scan.points.len();
        write_scan(&velodyne.join(format!("{frame:06}.bin")), &scan.points)?;
        if config.point_time_pcd {
            let pcd = pcd_dir.join(format!("{frame:06}.pcd"));
            lodo_pointcloud::write_cloud_with_times(&pcd, &scan.points, Some(&scan.times_s))?;
        }
        if config.write_labels {
            write_labels(&labels_dir.join(format!("{frame:06}.label")), &scan.labels)?;
        }
        progress(frame + 1, config.frames);
    }
    Ok(SequenceSummary {
        id,
        style,
        frames: config.frames,
        dropped: slots.last().map_or(0, |s| *s as usize + 1) - config.frames,
        duration_s: times.last().copied().unwrap_or(0.0),
        mean_points: total_points as f64 / config.frames as f64,
        distance_m: world.ego_distance_m(times.last().copied().unwrap_or(0.0)),
        static_primitives: world.static_primitives(),
        agents: world.agents.len(),
        build_s,
        render_s,
        total_s: t_start.elapsed().as_secs_f64(),
    })
}

/// The folder a sequence is written to.
pub fn sequence_dir(out_root: &Path, seq: u32) -> Result<PathBuf> {
    Ok(out_root.join("sequences").join(sequence_id(seq)?))
}
