//! The streaming front end: scan → range image → completion → equalization → SIFT; pairs → matches → MKPs.

use std::collections::HashSet;
use std::str::FromStr;
use std::time::Instant;

use lodo_depth::{Completed, DepthCompleter, DepthConfig, Equalizer};
use lodo_keypoints::{Features, MatchConfig, SiftConfig, detect, match_features};
use lodo_range::{GroundConfig, ProjectStats, RangeImage, Sensor, VOID, segment_ground};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use crate::guided::{GuidedMatching, GuidedStats};
use crate::mkps::{MkpInfo, Mkps, ROWS_PER_PAIR};
use crate::{MkpError, Result};

/// Named parameter sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Preset {
    /// Quality first (≥ 20 frames/s on 2 cores).
    #[default]
    Default,
    /// Speed first (≥ 40 frames/s on 2 cores), fewer keypoints.
    Light,
}

impl FromStr for Preset {
    type Err = MkpError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "default" => Ok(Self::Default),
            "light" => Ok(Self::Light),
            other => Err(MkpError::InvalidConfig(format!("unknown preset {other:?} (default|light)"))),
        }
    }
}

impl std::fmt::Display for Preset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Default => "default",
            Self::Light => "light",
        })
    }
}

/// What to do with keypoints on the ground (see `docs/notes/frontend.md`, "Ground keypoints").
///
/// Each laser ring meets flat ground at a fixed range, so the road looks the same in every frame: its keypoints
/// match *in place* and their MKPs say "zero motion" whatever the real motion was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GroundExclusion {
    /// Keep ground keypoints (the behaviour before ground segmentation).
    Off,
    /// Segment the ground ([`segment_ground`]) and detect no keypoints on ground pixels (the SIFT mask is 0 there).
    Detection(GroundConfig),
    /// Detect everywhere, but drop MKPs whose both ends are ground and whose pixels moved by less than
    /// `min_col_shift_px` columns (circular): the in-place ground matches only.
    StaticMatches {
        /// Ground segmentation.
        segmentation: GroundConfig,
        /// Ground MKPs moving fewer columns than this are dropped.
        min_col_shift_px: f32,
    },
}

impl GroundExclusion {
    /// The segmentation parameters, `None` when off.
    pub fn segmentation(&self) -> Option<&GroundConfig> {
        match self {
            Self::Off => None,
            Self::Detection(g) | Self::StaticMatches { segmentation: g, .. } => Some(g),
        }
    }
}

/// Every parameter of the front end. See `docs/notes/frontend.md` for how the defaults were chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontEndConfig {
    /// Spherical projection: the sensor's range image ([`Sensor::range_config`]; default the HDL-64E's 64 × 1024,
    /// with its fit check) at [`Self::column_divisor`]. Set it with [`FrontEndConfig::with_sensor`].
    pub range: lodo_range::RangeConfig,
    /// The range image has the sensor's columns divided by this ([`Sensor::range_config_at_width`], set by
    /// [`Self::with_sensor`]): 1, the paper's 64 × 1024 for the HDL-64E; the light preset 2 (64 × 512: the hybrid's
    /// front end on half the pixels, docs/methods.md). At least 1.
    pub column_divisor: usize,
    /// Depth completion.
    pub depth: DepthConfig,
    /// Bins of the range histogram behind the 8-bit equalization.
    pub hist_bins: usize,
    /// SIFT parameters.
    pub sift: SiftConfig,
    /// Detect keypoints only on pixels with a real measurement (keypoints on filled pixels could never become MKPs).
    pub sift_on_real_pixels_only: bool,
    /// Ground keypoints: default [`GroundExclusion::Detection`] with [`GroundConfig::default`] (10° slope).
    pub exclude_ground: GroundExclusion,
    /// Matching parameters.
    pub matching: MatchConfig,
    /// A second look at a pair with few MKPs, or whose yaw lies beyond the ordinary window: the window guided
    /// by the yaw between the frames ([`MatchSearch`]); `None`: never.
    pub search: Option<MatchSearch>,
    /// A second, motion-guided matching pass where the pair's own coarse motion is large ([`GuidedMatching`]);
    /// `None`: never. Default on; off in the light preset (the hybrid's ICP takes large motion itself).
    pub guided: Option<GuidedMatching>,
    /// Fewer MKPs than this in a pair → [`NoEstimate::TooFewMkps`]. Default 3 (a rigid motion needs 3 points).
    pub min_mkps: usize,
    /// Rows of the fixed-size tensor ([`ROWS_PER_PAIR`]).
    pub rows_per_pair: usize,
    /// Slide the frame-(i+1) point of an MKP on steep surfaces (its column tangent steeper than
    /// [`Self::slide_steepness`]: walls, poles, trunks) along that tangent to the height of its frame-i point.
    /// Keypoints stay on their laser ring while the car moves, so such a point sits higher (lower) on the surface
    /// than the physical point of frame i when the car approaches (leaves) it: a vertical bias that becomes a pitch
    /// bias of every MKP method (docs/notes/frontend.md, "The MKPs' pitch bias"). "The same height" is measured against
    /// [`Self::slide_reference`]. Default: off (the network methods follow their model; `lodonet-kabsch` slides).
    pub vertical_slide: bool,
    /// The plane the vertical slide levels against. Default [`SlideReference::Ground`].
    pub slide_reference: SlideReference,
    /// The least steepness of a surface the vertical slide moves points on: |cos| of the angle between a point's
    /// column tangent and the normal of [`Self::slide_reference`]'s plane, in (0, 1]. Default 0.8 (tangents within
    /// ≈ 37° of vertical). 0.15 (within ≈ 81°) takes the MKPs' pitch bias on kitti-mini 00 against `gicp` from
    /// −0.0155° to −0.0017° per pair and on the simulated drives to ≤ 0.0014°, but adds noise: the shipped
    /// model's recipe trained on it drifts more (docs/notes/frontend.md, "The slide's steepness bound").
    pub slide_steepness: f32,
}

/// [`FrontEndConfig::search`]: where a pair has fewer than [`Self::below_mkps`] MKPs from the window at the
/// same column (a fast turn or a large motion moved its features farther than the window reaches), or where the
/// best column shift between the frames' column profiles is larger than the ordinary window's half-width (a dense
/// sensor turning fast keeps hundreds of wrong MKPs in that window: a 128-beam handheld sensor turning 30°
/// between keyframes had 350 and no RANSAC consensus), match again
/// with a wider window centred on each of the [`Self::shifts`] best column shifts between the frames' column
/// profiles ([`lodo_range::circular_shifts`]: the yaw, found without a guess), and keep the pass with the most
/// MKPs ([`PairStats::col_offset`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchSearch {
    /// Pairs with fewer MKPs than this are searched (default 120; ordinary KITTI pairs have 190–330).
    pub below_mkps: usize,
    /// Column shifts tried, best first (default 3).
    pub shifts: usize,
    /// Half-width of the searching window in columns (default 48, twice the ordinary window: near structure
    /// moves farther in azimuth than the yaw alone when the sensor moves a few metres).
    pub window_cols: usize,
    /// Half-height of the searching window in rows (default 2: a handheld sensor pitches and rolls).
    pub window_rows: usize,
}

impl Default for MatchSearch {
    fn default() -> Self {
        Self { below_mkps: 120, shifts: 3, window_cols: 48, window_rows: 2 }
    }
}

/// Azimuth sectors of the row profiles the tilt between two frames is found from ([`FrameFeatures::sector_rows`]).
pub const TILT_SECTORS: usize = 32;
/// The tilt is searched within this many rows either way.
pub const TILT_MAX_ROWS: usize = 12;
/// A tilt moving features by at least this many rows gets a matching pass with windows moved by it: well beyond
/// the ±2 rows of the ordinary window, and beyond what a car's pitch and roll between scans moves them.
pub const TILT_MIN_ROWS: f64 = 3.0;

/// [`FrontEndConfig::slide_steepness`] from 08eb426 to d5fc2c1, when it was a constant: what a dataset header or a
/// model config without the setting was slid at (also the default).
pub const LEGACY_SLIDE_STEEPNESS: f32 = 0.8;

/// What "level" means for [`FrontEndConfig::vertical_slide`]: the slide moves the frame-(i+1) point along its
/// column tangent until its height above this plane (of scan i+1) equals the height of the frame-i point above the
/// same plane of scan i.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SlideReference {
    /// The sensor's own xy plane: assumes the sensor moves level in its own frame. A sensor mounted with a pitch
    /// against the car (KITTI's HDL-64E: +0.47°, docs/simulation.md) moves up or down in its frame as the car drives
    /// (0.66 cm per 0.8 m scan there), which this turns into a vertical translation bias. The only slide before
    /// 3b9861e.
    Sensor,
    /// Each scan's ground plane ([`GroundPlane::fit`]): assumes the sensor keeps its height and attitude above the
    /// road, which is how a car moves; the mount's pitch and roll, and the car's own pitch on its suspension, are in
    /// the planes. Falls back to [`Self::Sensor`] for a pair where either scan has no ground plane.
    #[default]
    Ground,
}

impl FromStr for SlideReference {
    type Err = MkpError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "sensor" => Ok(Self::Sensor),
            "ground" => Ok(Self::Ground),
            other => {
                Err(MkpError::InvalidConfig(format!("unknown slide reference {other:?} (ground|sensor)")))
            }
        }
    }
}

impl std::fmt::Display for SlideReference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Sensor => "sensor",
            Self::Ground => "ground",
        })
    }
}

/// A plane fitted to a scan's ground points, in the LiDAR frame: height above it `normal · x + offset_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundPlane {
    /// Unit normal, pointing up (z > 0).
    pub normal: [f32; 3],
    /// Height of the LiDAR origin above the plane, metres.
    pub offset_m: f32,
    /// Ground points the final fit used.
    pub n_points: usize,
    /// RMS distance of those points from the plane, metres.
    pub rms_m: f32,
}

impl GroundPlane {
    /// The sensor's xy plane (heights are LiDAR-frame z).
    pub const SENSOR_LEVEL: Self = Self { normal: [0.0, 0.0, 1.0], offset_m: 0.0, n_points: 0, rms_m: 0.0 };
    /// Ground points used lie this far from the sensor horizontally, metres: near the car, where rings are dense and
    /// the road is the car's own.
    pub const RANGE_M: (f32, f32) = (4.0, 20.0);
    /// Fewest points for a plane.
    pub const MIN_POINTS: usize = 100;
    /// Points farther than this from the first fit are left out of the second, metres (curbs, verges, noise).
    pub const INLIER_M: f64 = 0.08;
    /// A normal farther than this from the sensor's z axis is no ground plane, degrees.
    pub const MAX_TILT_DEG: f64 = 15.0;

    /// Total least squares plane through the labelled ground pixels (`ground`, 1 = ground, of `image`) within
    /// [`Self::RANGE_M`], refitted once without the points farther than [`Self::INLIER_M`] from the first fit.
    /// `None` with fewer than [`Self::MIN_POINTS`] points or a normal tilted more than [`Self::MAX_TILT_DEG`].
    pub fn fit(image: &RangeImage, points: &[[f32; 4]], ground: &[u8]) -> Option<Self> {
        let (r0, r1) = (Self::RANGE_M.0 * Self::RANGE_M.0, Self::RANGE_M.1 * Self::RANGE_M.1);
        let near: Vec<[f64; 3]> = ground
            .iter()
            .zip(&image.index)
            .filter(|&(&g, &i)| g != 0 && i != VOID)
            .map(|(_, &i)| points[i as usize])
            .filter(|p| (r0..=r1).contains(&(p[0] * p[0] + p[1] * p[1])))
            .map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])
            .collect();
        let first = plane_tls(near.iter())?;
        let inliers =
            near.iter().filter(|p| (first.0.dot(&Vector3::from(**p)) + first.1).abs() < Self::INLIER_M);
        let (n, d, count, rms) = plane_tls(inliers)?;
        Some(Self {
            normal: [n.x as f32, n.y as f32, n.z as f32],
            offset_m: d as f32,
            n_points: count,
            rms_m: rms as f32,
        })
    }

    /// Height of `x` above the plane, metres.
    pub fn height_m(&self, x: [f32; 3]) -> f32 {
        self.normal[0] * x[0] + self.normal[1] * x[1] + self.normal[2] * x[2] + self.offset_m
    }
}

/// Total least squares plane (normal up, offset, points, RMS distance) through `points`; `None` as in
/// [`GroundPlane::fit`].
fn plane_tls<'a>(points: impl Iterator<Item = &'a [f64; 3]>) -> Option<(Vector3<f64>, f64, usize, f64)> {
    let (mut n, mut sum, mut outer) = (0usize, Vector3::zeros(), Matrix3::zeros());
    for p in points {
        let v = Vector3::from(*p);
        n += 1;
        sum += v;
        outer += v * v.transpose();
    }
    if n < GroundPlane::MIN_POINTS {
        return None;
    }
    let mean = sum / n as f64;
    let cov = outer / n as f64 - mean * mean.transpose();
    let eig = SymmetricEigen::new(cov);
    let k = eig.eigenvalues.imin();
    let mut normal = eig.eigenvectors.column(k).into_owned();
    if normal.z < 0.0 {
        normal = -normal;
    }
    if normal.z < GroundPlane::MAX_TILT_DEG.to_radians().cos() {
        return None;
    }
    Some((normal, -normal.dot(&mean), n, eig.eigenvalues[k].max(0.0).sqrt()))
}

/// The vertical slide of one MKP: `xb` (scan i+1) moves along its column tangent `t` until its height above the
/// plane of scan i+1 equals that of `xa` above the plane of scan i (`heights`); unchanged unless `t` is steep
/// against the plane of scan i+1 (|cos| > `steepness`, [`FrontEndConfig::slide_steepness`]).
fn slide(
    xa: [f32; 3],
    xb: [f32; 3],
    t: [f32; 3],
    heights: (GroundPlane, GroundPlane),
    steepness: f32,
) -> [f32; 3] {
    let (pa, pb) = heights;
    let along = pb.normal[0] * t[0] + pb.normal[1] * t[1] + pb.normal[2] * t[2];
    if along.abs() <= steepness {
        return xb;
    }
    let k = (pa.height_m(xa) - pb.height_m(xb)) / along;
    [xb[0] + k * t[0], xb[1] + k * t[1], xb[2] + k * t[2]]
}

impl Default for FrontEndConfig {
    fn default() -> Self {
        Self::preset(Preset::Default)
    }
}

impl FrontEndConfig {
    /// The parameters of a preset.
    pub fn preset(preset: Preset) -> Self {
        let base = Self {
            range: Sensor::default().range_config(),
            column_divisor: 1,
            depth: DepthConfig::default(),
            hist_bins: 4096,
            sift: SiftConfig::default(),
            sift_on_real_pixels_only: true,
            exclude_ground: GroundExclusion::Detection(GroundConfig::default()),
            // Lowe ratio 0.85 rather than 0.8: Lowe's 0.8 was chosen against a database of tens of thousands of
            // descriptors; the window leaves ~30 candidates per keypoint, so a wrong second-best rarely comes close
            // and a looser ratio keeps more correct matches. Window ±1 row rather than ±2: matches that moved by
            // 2 rows were 26 % (seq 00) / 14 % (04) good, and without those candidates more of the others pass the
            // ratio test; matching also gets ~30 % cheaper (docs/notes/frontend.md, "2026-12-14: seq 04").
            matching: MatchConfig { ratio: 0.85, window_rows: 1, ..MatchConfig::default() },
            search: Some(MatchSearch::default()),
            guided: Some(GuidedMatching::default()),
            min_mkps: 3,
            rows_per_pair: ROWS_PER_PAIR,
            vertical_slide: false,
            slide_reference: SlideReference::Ground,
            // 0.8 rather than 0.15, which meets the pitch target: the model trained on MKPs slid at 0.15
            // drifted more than the one trained at 0.8 (docs/notes/frontend.md, "The slide's steepness bound").
            slide_steepness: 0.8,
        };
        match preset {
            // Sigma 0.7 rather than lodo-keypoints' 0.8: with the ground masked out (about half the valid pixels)
            // the finer scale brings the keypoint count back to ~3600 per frame (docs/notes/frontend.md).
            Preset::Default => Self { sift: SiftConfig { sigma: 0.7, ..SiftConfig::default() }, ..base },
            Preset::Light => Self {
                sift: SiftConfig {
                    // 0.004 rather than 0.002 (since cae0d2e): the guess only has to land ICP in its basin. On
                    // the kitti-mini pairs 970 instead of 1326 keypoints per frame, 247 (min 188) instead of 327
                    // real MKPs, 95 (min 55) instead of 124 good ones, the same 38 % share, SIFT 9.8 instead of
                    // 13.9 ms (`examples/measure light ct=…`); the hybrid's errors on the KITTI-like drive, on it
                    // with every third frame (up to 4.2 m per scan, where `icp-po2pl` alone fails) and on
                    // kitti-mini unchanged (docs/notes/methods.md, "The hybrid's lighter SIFT").
                    contrast_threshold: 0.004,
                    n_octave_layers: 2,
                    sigma: 0.7,
                    // The hybrid streams one frame at a time: tiles put SIFT on both cores, and four balance the
                    // two cores better than two beside the ICP's half of the hybrid's `rayon::join` (the first 800
                    // frames of the KITTI-like drive at contrast threshold 0.002: 18.9–19.3 s wall with 2,
                    // 16.8–17.1 s with 4, 17.2–17.3 s with 8; the same errors).
                    tiles: 4,
                    ..SiftConfig::default()
                },
                // Half the columns (since ad5675e): projection, depth completion and SIFT on 64 × 512 take the
                // hybrid's CPU per frame down by 14–17 % with the same errors on the KITTI-like drive, on it with
                // every third frame and on kitti-mini (docs/notes/methods.md, "The hybrid's front end at 64 × 512"). The
                // matching window stays 24 columns (now ±17° of azimuth).
                column_divisor: 2,
                guided: None,
                ..base
            }
            .with_sensor(&Sensor::default()),
        }
    }

    /// This config for another sensor: its range image (rows, field of view, range limits and fit check,
    /// [`Sensor::range_config`]; its width divided by [`Self::column_divisor`]); the other parameters unchanged
    /// (tuned on the HDL-64E's 64 × 1024 images).
    pub fn with_sensor(self, sensor: &Sensor) -> Self {
        Self { range: sensor.range_config_at_width(sensor.image_width / self.column_divisor.max(1)), ..self }
    }
}

/// Which frame of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairFrame {
    /// Frame i.
    Prev,
    /// Frame i+1.
    Next,
}

/// Whether a frame produced a usable range image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameStatus {
    /// Keypoints were computed.
    Ok,
    /// The scan had no points.
    EmptyScan,
    /// Every point was out of range or outside the vertical field of view.
    AllOutOfRange,
    /// The scan did not fit the configured sensor's range image ([`RangeImage::check_fit`]), after earlier scans
    /// of the stream did: only [`FrontEnd::push`] gives this status (a first scan that does not fit is an error).
    DoesNotFit,
}

/// Why a pair has no MKPs (and so no motion estimate).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoEstimate {
    /// One of the scans had no points.
    EmptyScan {
        /// Which one.
        frame: PairFrame,
    },
    /// One of the scans had points, none of them within range / field of view.
    AllOutOfRange {
        /// Which one.
        frame: PairFrame,
        /// Points it had.
        n_points: usize,
    },
    /// One of the scans did not fit the range image (after earlier scans of the stream did).
    DoesNotFit {
        /// Which one.
        frame: PairFrame,
    },
    /// Fewer MKPs on real pixels than [`FrontEndConfig::min_mkps`].
    TooFewMkps {
        /// MKPs found.
        found: usize,
        /// The minimum.
        min: usize,
    },
}

impl NoEstimate {
    /// A short machine-readable tag (`empty_scan`, `all_out_of_range`, `does_not_fit`, `too_few_mkps`).
    pub fn tag(&self) -> &'static str {
        match self {
            Self::EmptyScan { .. } => "empty_scan",
            Self::AllOutOfRange { .. } => "all_out_of_range",
            Self::DoesNotFit { .. } => "does_not_fit",
            Self::TooFewMkps { .. } => "too_few_mkps",
        }
    }
}

impl std::fmt::Display for NoEstimate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::EmptyScan { frame } => write!(f, "{frame:?} scan is empty"),
            Self::AllOutOfRange { frame, n_points } => {
                write!(f, "all {n_points} points of the {frame:?} scan are out of range / field of view")
            }
            Self::DoesNotFit { frame } => write!(f, "the {frame:?} scan does not fit the range image"),
            Self::TooFewMkps { found, min } => write!(f, "{found} MKPs on real pixels, fewer than {min}"),
        }
    }
}

/// Wall-clock seconds spent per stage on one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameTiming {
    /// Spherical projection.
    pub project_s: f64,
    /// Depth completion.
    pub complete_s: f64,
    /// Histogram equalization (and mask).
    pub equalize_s: f64,
    /// Ground segmentation (0 when off).
    pub ground_s: f64,
    /// SIFT detection + descriptors.
    pub sift_s: f64,
}

/// Everything kept of one frame: its keypoints, descriptors, and the exact 3D point behind each keypoint pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameFeatures {
    /// Usable or why not.
    pub status: FrameStatus,
    /// Projection counters.
    pub project: ProjectStats,
    /// Share of pixels filled by depth completion.
    pub fill_ratio: f64,
    /// SIFT keypoints and descriptors.
    pub features: Features,
    /// Per keypoint, the source point index of its pixel ([`VOID`] where the pixel was filled).
    pub keypoint_point: Vec<u32>,
    /// Per keypoint, the xyz of that source point (zeros where filled).
    pub keypoint_xyz: Vec<[f32; 3]>,
    /// Per keypoint, whether its pixel is ground (all false when ground segmentation is off).
    pub keypoint_ground: Vec<bool>,
    /// Per keypoint, the unit direction in which the surface point moves along its image column (through the
    /// measured points of the rows above and below on the same surface; zeros where there are none). Computed
    /// only with [`FrontEndConfig::vertical_slide`], else empty.
    pub keypoint_tangent: Vec<[f32; 3]>,
    /// Ground pixels of the frame (0 when ground segmentation is off).
    pub n_ground_pixels: usize,
    /// The plane fitted to the frame's ground points (only with [`FrontEndConfig::vertical_slide`] and
    /// [`SlideReference::Ground`]; `None` when there are too few).
    pub ground_plane: Option<GroundPlane>,
    /// Stage timings.
    pub timing: FrameTiming,
    /// The raw range image's mean range per column ([`RangeImage::column_profile`]; empty for an unusable
    /// frame): what [`FrontEndConfig::search`] finds the yaw between two frames with.
    pub column_profile: Vec<f32>,
    /// The raw range image's mean range per row in each of [`TILT_SECTORS`] azimuth sectors
    /// ([`RangeImage::sector_row_profiles`]; empty for an unusable frame or without [`FrontEndConfig::search`]):
    /// what the search finds the tilt between two frames with ([`lodo_range::tilt_wave`]).
    pub sector_rows: Vec<Vec<f32>>,
    /// The raw range image, metres, row-major (0 where no point landed); only with [`FrontEndConfig::guided`],
    /// else empty: what the guided stage scores the pair's coarse motions against.
    pub check_range_m: Vec<f32>,
    /// Non-ground points of the scan spread over its image ([`GuidedMatching::check_points`]); only with
    /// [`FrontEndConfig::guided`], else empty.
    pub check_xyz: Vec<[f32; 3]>,
}

impl FrameFeatures {
    /// A frame without keypoints, and why (`status`), for an image of `(height, width)`.
    fn unusable(
        status: FrameStatus,
        project: ProjectStats,
        (height, width): (usize, usize),
        timing: FrameTiming,
    ) -> Self {
        Self {
            status,
            project,
            fill_ratio: 1.0,
            features: Features { height, width, ..Default::default() },
            keypoint_point: Vec::new(),
            keypoint_xyz: Vec::new(),
            keypoint_ground: Vec::new(),
            keypoint_tangent: Vec::new(),
            n_ground_pixels: 0,
            ground_plane: None,
            timing,
            column_profile: Vec::new(),
            sector_rows: Vec::new(),
            check_range_m: Vec::new(),
            check_xyz: Vec::new(),
        }
    }

    /// Keypoints whose pixel holds a real measurement.
    pub fn n_real_keypoints(&self) -> usize {
        self.keypoint_point.iter().filter(|&&p| p != VOID).count()
    }
}

/// Per-frame stages with reusable buffers (one per thread).
#[derive(Debug, Clone)]
pub struct FrameProcessor {
    config: FrontEndConfig,
    image: RangeImage,
    completer: DepthCompleter,
    completed: Completed,
    equalizer: Equalizer,
    equalized: Vec<u8>,
    mask: Vec<u8>,
    ground: Vec<u8>,
}

impl FrameProcessor {
    /// Check `config` and allocate the buffers.
    pub fn new(config: FrontEndConfig) -> Result<Self> {
        if config.rows_per_pair == 0 {
            return Err(MkpError::InvalidConfig("rows_per_pair = 0".into()));
        }
        if config.column_divisor == 0 {
            return Err(MkpError::InvalidConfig(
                "column_divisor = 0: at least 1 (the sensor's own columns)".into(),
            ));
        }
        if !(config.slide_steepness > 0.0 && config.slide_steepness <= 1.0) {
            return Err(MkpError::InvalidConfig(format!(
                "slide_steepness = {}: must be in (0, 1] (|cos| between a column tangent and the plane's normal)",
                config.slide_steepness
            )));
        }
        if let Some(g) = config.exclude_ground.segmentation() {
            g.validate()?;
        }
        Ok(Self {
            config,
            image: RangeImage::new(config.range)?,
            completer: DepthCompleter::new(config.depth)?,
            completed: Completed::default(),
            equalizer: Equalizer::new(config.hist_bins)?,
            equalized: Vec::new(),
            mask: Vec::new(),
            ground: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &FrontEndConfig {
        &self.config
    }

    /// The raw range image of the last processed frame.
    pub fn range_image(&self) -> &RangeImage {
        &self.image
    }

    /// The completed image of the last processed frame (stale if that frame was empty).
    pub fn completed(&self) -> &Completed {
        &self.completed
    }

    /// The ground labels (1 = ground) of the last processed frame (empty if off or that frame was empty).
    pub fn ground(&self) -> &[u8] {
        &self.ground
    }

    /// The equalized 8-bit image of the last processed frame (empty if that frame was empty).
    pub fn equalized(&self) -> &[u8] {
        &self.equalized
    }

    /// Run projection, completion, equalization and SIFT on one scan (x, y, z, reflectance per point).
    pub fn process(&mut self, points: &[[f32; 4]]) -> Result<FrameFeatures> {
        let mut timing = FrameTiming::default();
        let t = Instant::now();
        let project = self.image.project(points)?;
        timing.project_s = t.elapsed().as_secs_f64();
        let (h, w) = (self.image.height(), self.image.width());
        let empty = |status| FrameFeatures::unusable(status, project, (h, w), timing);
        self.equalized.clear();
        self.ground.clear();
        if points.is_empty() {
            return Ok(empty(FrameStatus::EmptyScan));
        }
        if project.is_empty() {
            return Ok(empty(FrameStatus::AllOutOfRange));
        }
        // A scan from another sensor than the configured one is an error, not a silently bad image.
        self.image.check_fit(&project)?;
        let t = Instant::now();
        self.completer.complete(&self.image, &mut self.completed)?;
        timing.complete_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        self.equalizer.equalize(&self.completed.range_m, &mut self.equalized);
        self.mask.clear();
        self.mask.extend(self.completed.filled.iter().map(|&f| if f == 0 { 255 } else { 0 }));
        timing.equalize_s = t.elapsed().as_secs_f64();
        let mut n_ground_pixels = 0;
        if let Some(g) = self.config.exclude_ground.segmentation() {
            let t = Instant::now();
            n_ground_pixels = segment_ground(&self.image, points, g, &mut self.ground)?;
            if matches!(self.config.exclude_ground, GroundExclusion::Detection(_)) {
                for (m, &gr) in self.mask.iter_mut().zip(&self.ground) {
                    if gr != 0 {
                        *m = 0;
                    }
                }
            }
            timing.ground_s = t.elapsed().as_secs_f64();
        }
        let t = Instant::now();
        let use_mask = self.config.sift_on_real_pixels_only
            || matches!(self.config.exclude_ground, GroundExclusion::Detection(_));
        if !self.config.sift_on_real_pixels_only {
            // Ground exclusion alone: filled pixels stay detectable, only ground pixels are masked.
            for (m, &gr) in self.mask.iter_mut().zip(&self.ground) {
                *m = if gr != 0 { 0 } else { 255 };
            }
        }
        let mask = use_mask.then_some(self.mask.as_slice());
        let features = detect(&self.equalized, h, w, mask, &self.config.sift)?;
        timing.sift_s = t.elapsed().as_secs_f64();
        let mut keypoint_point = Vec::with_capacity(features.len());
        let mut keypoint_xyz = Vec::with_capacity(features.len());
        let mut keypoint_ground = Vec::with_capacity(features.len());
        for kp in &features.keypoints {
            let px = kp.pixel(h, w);
            keypoint_ground
                .push(px.is_some_and(|(r, c)| self.ground.get(r * w + c).is_some_and(|&g| g != 0)));
            let idx = px.and_then(|(r, c)| self.image.index_at(r, c));
            match idx {
                Some(i) => {
                    let p = points[i as usize];
                    keypoint_point.push(i);
                    keypoint_xyz.push([p[0], p[1], p[2]]);
                }
                None => {
                    keypoint_point.push(VOID);
                    keypoint_xyz.push([0.0; 3]);
                }
            }
        }
        let keypoint_tangent = if self.config.vertical_slide {
            features
                .keypoints
                .iter()
                .map(|kp| kp.pixel(h, w).map_or([0.0; 3], |(r, c)| column_tangent(&self.image, points, r, c)))
                .collect()
        } else {
            Vec::new()
        };
        let ground_plane = (self.config.vertical_slide
            && self.config.slide_reference == SlideReference::Ground
            && n_ground_pixels > 0)
            .then(|| GroundPlane::fit(&self.image, points, &self.ground))
            .flatten();
        let (check_range_m, check_xyz) = match self.config.guided {
            Some(g) => crate::guided::check_sample(&self.image, points, &self.ground, g.check_points),
            None => (Vec::new(), Vec::new()),
        };
        Ok(FrameFeatures {
            status: FrameStatus::Ok,
            project,
            fill_ratio: self.completed.fill_ratio(),
            features,
            keypoint_point,
            keypoint_xyz,
            keypoint_ground,
            keypoint_tangent,
            n_ground_pixels,
            ground_plane,
            timing,
            column_profile: self.image.column_profile(),
            sector_rows: if self.config.search.is_some() {
                self.image.sector_row_profiles(TILT_SECTORS)
            } else {
                Vec::new()
            },
            check_range_m,
            check_xyz,
        })
    }
}

/// The unit column tangent at pixel (row, col): the direction from the measured point of the row above to that of
/// the row below (or to / from the pixel's own point when only one is there), both on the pixel's surface (range
/// within 5 % + 0.1 m); zeros without such a neighbour or a measured point.
fn column_tangent(image: &RangeImage, points: &[[f32; 4]], row: usize, col: usize) -> [f32; 3] {
    let at = |r: usize| image.index_at(r, col).map(|i| points[i as usize]);
    let Some(p) = at(row) else { return [0.0; 3] };
    let norm = |a: [f32; 4]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let rp = norm(p);
    let same = |q: &[f32; 4]| (norm(*q) - rp).abs() < 0.05 * rp + 0.1;
    let up = row.checked_sub(1).and_then(at).filter(same);
    let down = (row + 1 < image.height()).then(|| at(row + 1)).flatten().filter(same);
    let (a, b) = match (up, down) {
        (Some(a), Some(b)) => (a, b),
        (Some(a), None) => (a, p),
        (None, Some(b)) => (p, b),
        (None, None) => return [0.0; 3],
    };
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if n > 1e-6 { [d[0] / n, d[1] / n, d[2] / n] } else { [0.0; 3] }
}

/// Counters of one pair.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairStats {
    /// Keypoints in frame i.
    pub keypoints_prev: usize,
    /// Keypoints in frame i+1.
    pub keypoints_next: usize,
    /// Matches after window, ratio and mutual checks.
    pub matches: usize,
    /// Matches whose both pixels hold real points (duplicates of the same point pair removed): the MKPs.
    pub real_mkps: usize,
    /// MKPs dropped as in-place ground matches ([`GroundExclusion::StaticMatches`]; 0 otherwise).
    pub dropped_ground: usize,
    /// The column offset of the matching window the MKPs come from: 0 for the ordinary window, else the guided
    /// search's or the tilted pass's ([`FrontEndConfig::search`]).
    pub col_offset: i32,
    /// The guided search ran for this pair (its MKPs replaced the ordinary window's only where it found more).
    pub searched: bool,
    /// The tilt between the frames found from their sector row profiles, rows at most (0 when the search found
    /// none); at [`TILT_MIN_ROWS`] or more a pass with windows moved by it ran.
    pub tilt_rows: f32,
    /// That tilted pass found more MKPs, and they replaced the ones before.
    pub tilted: bool,
    /// What the motion-guided stage did ([`FrontEndConfig::guided`]).
    pub guided: GuidedStats,
    /// Seconds spent matching.
    pub match_s: f64,
}

/// A pair's MKPs, or why there are none.
#[derive(Debug, Clone, PartialEq)]
pub enum PairOutcome {
    /// At least [`FrontEndConfig::min_mkps`] MKPs.
    Mkps(Mkps),
    /// No estimate is possible for this pair.
    NoEstimate(NoEstimate),
}

/// The result of matching one frame pair.
#[derive(Debug, Clone, PartialEq)]
pub struct PairResult {
    /// MKPs or the reason there are none.
    pub outcome: PairOutcome,
    /// Counters.
    pub stats: PairStats,
}

impl PairResult {
    /// The MKPs, `None` when there is no estimate.
    pub fn mkps(&self) -> Option<&Mkps> {
        match &self.outcome {
            PairOutcome::Mkps(m) => Some(m),
            PairOutcome::NoEstimate(_) => None,
        }
    }

    /// The reason for no estimate, `None` when there are MKPs.
    pub fn no_estimate(&self) -> Option<NoEstimate> {
        match &self.outcome {
            PairOutcome::Mkps(_) => None,
            PairOutcome::NoEstimate(r) => Some(*r),
        }
    }
}

fn frame_problem(f: &FrameFeatures, which: PairFrame) -> Option<NoEstimate> {
    match f.status {
        FrameStatus::Ok => None,
        FrameStatus::EmptyScan => Some(NoEstimate::EmptyScan { frame: which }),
        FrameStatus::AllOutOfRange => {
            Some(NoEstimate::AllOutOfRange { frame: which, n_points: f.project.n_points })
        }
        FrameStatus::DoesNotFit => Some(NoEstimate::DoesNotFit { frame: which }),
    }
}

/// Match two processed frames and turn the matches into MKPs.
pub fn match_frames(
    prev: &FrameFeatures,
    next: &FrameFeatures,
    config: &FrontEndConfig,
) -> Result<PairResult> {
    let mut stats = PairStats {
        keypoints_prev: prev.features.len(),
        keypoints_next: next.features.len(),
        ..Default::default()
    };
    if let Some(r) = frame_problem(prev, PairFrame::Prev).or_else(|| frame_problem(next, PairFrame::Next)) {
        return Ok(PairResult { outcome: PairOutcome::NoEstimate(r), stats });
    }
    let t = Instant::now();
    let matches = match_features(&prev.features, &next.features, &config.matching)?;
    stats.matches = matches.len();
    let (mut mkps, mut dropped_ground) = lift_matches(prev, next, &matches, config);
    // The search runs where the ordinary window found few MKPs, or where the column profiles' best shift (the
    // yaw) lies beyond that window: a fast turn leaves a few right matches and many wrong ones in it (a
    // handheld sensor turning 30° between keyframes: 350 MKPs of which RANSAC finds no consensus).
    let shifts = config
        .search
        .map(|search| lodo_range::circular_shifts(&prev.column_profile, &next.column_profile, search.shifts));
    let best_shift = shifts.as_ref().and_then(|s| s.first()).copied();
    let turned_beyond_window = best_shift.is_some_and(|best| best.abs() > config.matching.window_cols as f64);
    if let Some(search) = config.search.filter(|s| mkps.len() < s.below_mkps || turned_beyond_window) {
        stats.searched = true;
        for shift in shifts.unwrap_or_default() {
            // next(c) ≈ prev(c + shift): a keypoint of column c in frame i is near column c − shift in frame i+1.
            let col_offset = (-shift).round() as i32;
            let matching = MatchConfig {
                col_offset,
                window_cols: search.window_cols,
                window_rows: search.window_rows,
                ..config.matching
            };
            let matches = match_features(&prev.features, &next.features, &matching)?;
            let (found, dropped) = lift_matches(prev, next, &matches, config);
            if found.len() > mkps.len() {
                (mkps, dropped_ground) = (found, dropped);
                stats.matches = matches.len();
                stats.col_offset = col_offset;
            }
        }
    }
    // Pitch and roll between the scans move features up in front and down behind (or left and right) by more
    // rows than the window's ±2 (a handheld sensor tilting 4° between keyframes: 6 rows of 0.7°): where the
    // sector row profiles find such a tilt, match again with every window moved by it.
    if let Some(search) = config.search {
        let yaw_cols = best_shift.unwrap_or(0.0);
        let w = prev.features.width;
        if let Some(wave) =
            lodo_range::tilt_wave(&prev.sector_rows, &next.sector_rows, yaw_cols, w, TILT_MAX_ROWS)
        {
            stats.tilt_rows = wave.amplitude_rows() as f32;
            if wave.amplitude_rows() >= TILT_MIN_ROWS {
                // The column moves by the yaw where it lies beyond the ordinary window (as the search's).
                let col_offset =
                    if yaw_cols.abs() > config.matching.window_cols as f64 { -yaw_cols } else { 0.0 };
                let targets: Vec<Option<[f32; 2]>> = prev
                    .features
                    .keypoints
                    .iter()
                    .map(|k| Some([k.x + col_offset as f32, k.y + wave.rows_at(k.x, w)]))
                    .collect();
                let window_cols =
                    if col_offset == 0.0 { config.matching.window_cols } else { search.window_cols };
                let matching =
                    MatchConfig { window_cols, window_rows: search.window_rows, ..config.matching };
                let matches = lodo_keypoints::match_features_guided(
                    &prev.features,
                    &next.features,
                    &targets,
                    &matching,
                )?;
                let (found, dropped) = lift_matches(prev, next, &matches, config);
                if found.len() > mkps.len() {
                    (mkps, dropped_ground) = (found, dropped);
                    stats.matches = matches.len();
                    stats.col_offset = col_offset.round() as i32;
                    stats.tilted = true;
                }
            }
        }
    }
    if let Some(g) = &config.guided
        && mkps.len() >= 3
        && let Some((found, n_matches, dropped)) =
            crate::guided::guided_pass(&mkps, prev, next, config, g, &mut stats.guided)?
    {
        (mkps, dropped_ground) = (found, dropped);
        stats.matches = n_matches;
    }
    stats.match_s = t.elapsed().as_secs_f64();
    stats.dropped_ground = dropped_ground;
    stats.real_mkps = mkps.len();
    let outcome = if mkps.len() < config.min_mkps {
        PairOutcome::NoEstimate(NoEstimate::TooFewMkps { found: mkps.len(), min: config.min_mkps })
    } else {
        PairOutcome::Mkps(mkps)
    };
    Ok(PairResult { outcome, stats })
}

/// The matches whose both pixels hold real points (duplicates of the same point pair removed) as MKPs, and how
/// many were dropped as in-place ground matches.
pub(crate) fn lift_matches(
    prev: &FrameFeatures,
    next: &FrameFeatures,
    matches: &[lodo_keypoints::Match],
    config: &FrontEndConfig,
) -> (Mkps, usize) {
    let mut dropped_ground = 0;
    let mut mkps = Mkps::default();
    let mut seen = HashSet::with_capacity(matches.len());
    // Heights above which the slide levels the two points: both scans' ground planes, or the sensor's xy plane
    // when either has none.
    let heights = match (prev.ground_plane, next.ground_plane) {
        (Some(a), Some(b)) => (a, b),
        _ => (GroundPlane::SENSOR_LEVEL, GroundPlane::SENSOR_LEVEL),
    };
    for m in matches {
        let (a, b) = (m.a as usize, m.b as usize);
        let (pa, pb) = (prev.keypoint_point[a], next.keypoint_point[b]);
        if pa == VOID || pb == VOID || !seen.insert((pa, pb)) {
            continue;
        }
        let (xa, xb) = (prev.keypoint_xyz[a], next.keypoint_xyz[b]);
        let (ka, kb) = (prev.features.keypoints[a], next.features.keypoints[b]);
        if let GroundExclusion::StaticMatches { min_col_shift_px, .. } = config.exclude_ground {
            let both_ground = prev.keypoint_ground.get(a).copied().unwrap_or(false)
                && next.keypoint_ground.get(b).copied().unwrap_or(false);
            let w = prev.features.width as f32;
            let dc = (ka.x - kb.x).abs() % w;
            if both_ground && dc.min(w - dc) < min_col_shift_px {
                dropped_ground += 1;
                continue;
            }
        }
        let mut xb = xb;
        if config.vertical_slide
            && let Some(t) = next.keypoint_tangent.get(b)
        {
            xb = slide(xa, xb, *t, heights, config.slide_steepness);
        }
        mkps.rows.push([xa[0], xa[1], xa[2], xb[0], xb[1], xb[2]]);
        mkps.info.push(MkpInfo {
            pixel_prev: [ka.x, ka.y],
            pixel_next: [kb.x, kb.y],
            point_prev: pa,
            point_next: pb,
            descriptor_distance: m.distance,
            ratio: m.ratio,
        });
    }
    (mkps, dropped_ground)
}

/// The streaming front end: push scans in order, get the MKPs of each consecutive pair.
#[derive(Debug, Clone)]
pub struct FrontEnd {
    processor: FrameProcessor,
    prev: Option<FrameFeatures>,
    /// A scan of this stream has fitted the range image: a later misfit is one bad scan, not the wrong sensor.
    has_fitted: bool,
}

impl FrontEnd {
    /// A front end with `config` (e.g. [`FrontEndConfig::default`] or [`FrontEndConfig::preset`]).
    pub fn new(config: FrontEndConfig) -> Result<Self> {
        Ok(Self { processor: FrameProcessor::new(config)?, prev: None, has_fitted: false })
    }

    /// The configuration.
    pub fn config(&self) -> &FrontEndConfig {
        self.processor.config()
    }

    /// Process the next scan. `Ok(None)` for the first frame; afterwards the result of the pair (previous, this).
    /// Each frame's features are computed once and kept for the next pair.
    ///
    /// A scan that does not fit the range image ([`RangeImage::check_fit`]) is an error until one scan has fitted
    /// (the configured sensor is not the scans' sensor); after that it is one bad scan (a sensor tilted to the
    /// sky, a half-occluded sweep): its frame gets [`FrameStatus::DoesNotFit`] and both pairs it is part of
    /// [`NoEstimate::DoesNotFit`], and the stream goes on.
    pub fn push(&mut self, points: &[[f32; 4]]) -> Result<Option<PairResult>> {
        let next = match self.processor.process(points) {
            Ok(next) => next,
            Err(MkpError::Range(lodo_range::RangeError::ScanDoesNotFit { .. })) if self.has_fitted => {
                let image = &self.processor.image;
                let project = ProjectStats { n_points: points.len(), ..Default::default() };
                let shape = (image.height(), image.width());
                FrameFeatures::unusable(FrameStatus::DoesNotFit, project, shape, FrameTiming::default())
            }
            Err(e) => return Err(e),
        };
        self.has_fitted |= next.status == FrameStatus::Ok;
        let result = match &self.prev {
            Some(prev) => Some(match_frames(prev, &next, self.processor.config())?),
            None => None,
        };
        self.prev = Some(next);
        Ok(result)
    }

    /// The features of the last pushed frame.
    pub fn last_frame(&self) -> Option<&FrameFeatures> {
        self.prev.as_ref()
    }

    /// Forget the previous frame (the next push starts a new sequence; a scan that fitted before still counts).
    pub fn reset(&mut self) {
        self.prev = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of a wall at x = 12 m (y from −3 to 3 m, z from −1.7 to 2 m) and of a ground plane at z = −1.7 m
    /// behind the sensor (x from −30 to −6 m), dense enough to fill every pixel they cover.
    fn wall_and_ground() -> Vec<[f32; 4]> {
        let mut pts = Vec::new();
        for i in 0..600 {
            for j in 0..150 {
                pts.push([12.0, -3.0 + i as f32 * 0.01, -1.7 + j as f32 * 0.025, 0.5]);
            }
        }
        for i in 0..1200 {
            for j in 0..200 {
                pts.push([-30.0 + i as f32 * 0.02, -2.0 + j as f32 * 0.02, -1.7, 0.5]);
            }
        }
        pts
    }

    #[test]
    fn column_tangents_are_vertical_on_walls_and_level_on_the_ground() {
        let pts = wall_and_ground();
        let cfg = lodo_range::RangeConfig::default();
        let mut image = RangeImage::new(cfg).unwrap();
        image.project(&pts).unwrap();
        let (mut wall, mut ground) = (0, 0);
        for row in 1..cfg.height - 1 {
            for col in 0..cfg.width {
                let Some(i) = image.index_at(row, col) else { continue };
                let t = column_tangent(&image, &pts, row, col);
                if t == [0.0; 3] {
                    continue;
                }
                let p = pts[i as usize];
                if p[0] == 12.0 && p[2] > -1.6 {
                    assert!(t[2].abs() > 0.9, "wall tangent {t:?} at {p:?}");
                    wall += 1;
                } else if p[0] < -7.0 && p[2] == -1.7 {
                    assert!(t[2].abs() < 1e-3, "ground tangent {t:?} at {p:?}");
                    ground += 1;
                }
            }
        }
        assert!(wall > 100 && ground > 100, "wall {wall} ground {ground} pixels checked");
        // No measured point, or no neighbour on the same surface: no tangent.
        assert_eq!(column_tangent(&image, &pts, 0, cfg.width / 4), [0.0; 3]);
    }

    /// Ground 1.75 m below a sensor pitched by `pitch_deg` and rolled by `roll_deg` (points in the LiDAR frame),
    /// a ring of radii 3–30 m, with a 0.15 m curb strip at 6 m to the left that the refit must leave out.
    fn tilted_ground(pitch_deg: f32, roll_deg: f32) -> Vec<[f32; 4]> {
        let (sp, cp) = pitch_deg.to_radians().sin_cos();
        let (sr, cr) = roll_deg.to_radians().sin_cos();
        let mut pts = Vec::new();
        for i in 0..4000 {
            let az = i as f32 / 4000.0 * std::f32::consts::TAU;
            for j in 0..60 {
                let r = 3.0 + j as f32 * 0.45;
                let (x, y) = (r * az.cos(), r * az.sin());
                let z = if (5.8..6.2).contains(&y) { -1.6 } else { -1.75 };
                // world → LiDAR: rotate by the mount's roll (about x) then pitch (about y), inverse order.
                let (y1, z1) = (cr * y + sr * z, -sr * y + cr * z);
                let (x2, z2) = (cp * x - sp * z1, sp * x + cp * z1);
                pts.push([x2, y1, z2, 0.5]);
            }
        }
        pts
    }

    #[test]
    fn ground_plane_fit_recovers_the_mount_tilt_and_height() {
        let pts = tilted_ground(0.47, 1.04);
        let mut image = RangeImage::new(lodo_range::RangeConfig::default()).unwrap();
        image.project(&pts).unwrap();
        let ground: Vec<u8> = image.index.iter().map(|&i| u8::from(i != VOID)).collect();
        let plane = GroundPlane::fit(&image, &pts, &ground).expect("a plane");
        // The world's up axis in the LiDAR frame, from the same rotation.
        let up = {
            let (sp, cp) = 0.47f32.to_radians().sin_cos();
            let (sr, cr) = 1.04f32.to_radians().sin_cos();
            let (y1, z1) = (sr, cr);
            [-sp * z1, y1, cp * z1]
        };
        for k in 0..3 {
            assert!((plane.normal[k] - up[k]).abs() < 2e-4, "normal {:?} vs {up:?}", plane.normal);
        }
        assert!((plane.offset_m - 1.75).abs() < 2e-3, "offset {}", plane.offset_m);
        assert!(plane.rms_m < 0.01 && plane.n_points > 1000, "{plane:?}");
        // Too few ground points: no plane.
        assert_eq!(GroundPlane::fit(&image, &pts, &vec![0; ground.len()]), None);
    }

    #[test]
    fn the_light_preset_halves_every_sensors_columns() {
        for sensor in Sensor::ALL {
            let (default, light) = (
                FrontEndConfig::preset(Preset::Default).with_sensor(&sensor),
                FrontEndConfig::preset(Preset::Light).with_sensor(&sensor),
            );
            assert_eq!(default.range, sensor.range_config(), "{sensor}");
            assert_eq!(light.range, sensor.range_config_at_width(sensor.image_width / 2), "{sensor}");
        }
        assert_eq!(FrontEndConfig::preset(Preset::Light).range.width, 512);
        assert_eq!(FrontEndConfig::default().range.width, 1024);
        let none = FrontEndConfig { column_divisor: 0, ..FrontEndConfig::default() };
        assert!(
            matches!(FrameProcessor::new(none), Err(MkpError::InvalidConfig(m)) if m.contains("column_divisor"))
        );
    }

    #[test]
    fn a_steepness_bound_outside_0_1_is_refused() {
        for bad in [0.0, -0.5, 1.5, f32::NAN] {
            let config = FrontEndConfig { slide_steepness: bad, ..FrontEndConfig::default() };
            assert!(
                matches!(FrameProcessor::new(config), Err(MkpError::InvalidConfig(m)) if m.contains("slide_steepness"))
            );
        }
        assert!(
            FrameProcessor::new(FrontEndConfig { slide_steepness: 1.0, ..FrontEndConfig::default() }).is_ok()
        );
    }

    #[test]
    fn the_slide_levels_against_the_planes_and_reduces_to_the_sensor_slide_without_them() {
        let (xa, xb, t) = ([20.0, 1.0, -0.50], [19.2, 1.0, -0.62], [0.0, 0.0, 1.0]);
        let level = (GroundPlane::SENSOR_LEVEL, GroundPlane::SENSOR_LEVEL);
        assert_eq!(slide(xa, xb, t, level, 0.15), [19.2, 1.0, -0.50]);
        // A tangent that is not steep enough: the point stays. 0.6 is steep enough for a bound of 0.15, not for the
        // default 0.8.
        let shallow = [0.8, 0.0, 0.6];
        assert_eq!(slide(xa, xb, shallow, level, FrontEndConfig::default().slide_steepness), xb);
        let slid = slide(xa, xb, shallow, level, 0.15);
        assert!((slid[2] - xa[2]).abs() < 1e-6 && (slid[0] - (xb[0] + 0.16)).abs() < 1e-5, "{slid:?}");
        assert_eq!(slide(xa, xb, [0.99, 0.0, 0.141], level, 0.15), xb);
        // The sensor climbs 6 mm in its own frame between the scans (pitched mount): the planes say so.
        let plane_a =
            GroundPlane { normal: [-0.0082, 0.0, 0.99997], offset_m: 1.75, n_points: 500, rms_m: 0.01 };
        let plane_b = GroundPlane { offset_m: 1.75 + 0.0082 * 0.8, ..plane_a };
        let slid = slide(xa, xb, t, (plane_a, plane_b), 0.15);
        assert!((plane_b.height_m(slid) - plane_a.height_m(xa)).abs() < 1e-5);
        assert!(
            (slid[0] - xb[0]).abs() < 1e-6 && (slid[1] - xb[1]).abs() < 1e-6,
            "moved along t only: {slid:?}"
        );
    }
}
