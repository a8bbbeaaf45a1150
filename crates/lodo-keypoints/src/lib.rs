//! SIFT keypoints on 8-bit range images and descriptor matching between consecutive frames.
//!
//! - [`detect`] runs OpenCV's SIFT ([`SiftConfig`]) on an equalized `H × W` image. The image is padded circularly
//!   by [`SiftConfig::wrap_pad_cols`] columns on both sides before detection (the azimuth wraps: column 0 and column
//!   W−1 are neighbours on the sensor) and keypoints found in the padding are dropped, so the seam behind the car
//!   is treated like any other column. An optional mask restricts detection to pixels with a real measurement.
//!   [`SiftConfig::tiles`] > 1 splits the image into column tiles, each padded the same way by its neighbours,
//!   and detects them side by side on rayon's threads (one frame's latency on several cores).
//!   Descriptors are kept as `u8` (OpenCV's SIFT descriptors are integers 0–255 stored as `f32`; the conversion is
//!   lossless) — compute them once per frame and reuse them for both pairs a frame belongs to.
//! - [`match_features`] matches two frames: for each keypoint only candidates inside an image window
//!   ([`MatchConfig::window_cols`] × [`MatchConfig::window_rows`], columns measured circularly) are considered,
//!   Lowe's ratio test is applied among them, and a match is kept only if it is mutual (each is the other's best
//!   candidate). Consecutive scans at 10 Hz move little in image space, so the window both removes most wrong
//!   candidates and turns a 7000 × 7000 brute-force search (seconds) into milliseconds.
//! - [`match_features_guided`] centres each keypoint's window on a target pixel instead (where a motion
//!   estimated from a first pass puts it): the matches of a large motion, beyond any window at the same pixel.
//!
//! Keypoints of an image and of the same image turned by 12 columns, matched with the window moved along:
//!
//! ```
//! # fn main() -> Result<(), lodo_keypoints::KeypointError> {
//! use lodo_keypoints::{MatchConfig, SiftConfig, detect, match_features};
//!
//! let (h, w) = (64, 256);
//! let image = |shift: f32| -> Vec<u8> {
//!     (0..h * w)
//!         .map(|i| {
//!             let (r, c) = ((i / w) as f32, (i % w) as f32 - shift);
//!             let v = 128.0 + 60.0 * (c * 0.21).sin() * (r * 0.33).cos() + 40.0 * (c * 0.057 + r * 0.11).sin();
//!             v.clamp(0.0, 255.0) as u8
//!         })
//!         .collect()
//! };
//! let a = detect(&image(0.0), h, w, None, &SiftConfig::default())?;
//! let b = detect(&image(12.0), h, w, None, &SiftConfig::default())?;
//! let matches = match_features(&a, &b, &MatchConfig { col_offset: 12, ..MatchConfig::default() })?;
//! let shifted_by_12 = matches
//!     .iter()
//!     .filter(|m| {
//!         let (ka, kb) = (a.keypoints[m.a as usize], b.keypoints[m.b as usize]);
//!         (kb.x - ka.x - 12.0).abs() < 1.5 && (kb.y - ka.y).abs() < 1.5
//!     })
//!     .count();
//! assert!(shifted_by_12 * 10 >= matches.len() * 8, "{shifted_by_12} of {}", matches.len());
//! # Ok(())
//! # }
//! ```
//!
//! OpenCV must run single-threaded inside rayon workers: call [`opencv_single_threaded`] once per process (done by
//! [`detect`] itself on first use).
//!
//! Architecture invariant: this is the only lodo crate that links OpenCV; it depends on no other lodo crate
//! (its only other dependencies are thiserror and rayon).
// `!(x > y)` is deliberate throughout: it is also true for NaN, which must be rejected.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::sync::Once;

use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use rayon::prelude::*;

/// Length of a SIFT descriptor.
pub const DESCRIPTOR_LEN: usize = 128;

/// Errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum KeypointError {
    /// OpenCV reported an error.
    #[error("OpenCV {what}: {source}")]
    OpenCv {
        /// The call that failed.
        what: &'static str,
        /// OpenCV's error.
        source: opencv::Error,
    },
    /// Image or mask buffers that do not match the stated size.
    #[error("image buffer has {got} bytes, expected {height}x{width} = {}", height * width)]
    ImageSize {
        /// Buffer length.
        got: usize,
        /// Rows.
        height: usize,
        /// Columns.
        width: usize,
    },
    /// A configuration value out of its domain.
    #[error("invalid keypoint config: {0}")]
    InvalidConfig(String),
    /// Descriptors that are not 128-dimensional.
    #[error("OpenCV returned descriptors of shape {rows}x{cols} for {n_keypoints} keypoints")]
    DescriptorShape {
        /// Rows of the descriptor matrix.
        rows: i32,
        /// Columns.
        cols: i32,
        /// Keypoints.
        n_keypoints: usize,
    },
}

fn cv(what: &'static str) -> impl FnOnce(opencv::Error) -> KeypointError {
    move |source| KeypointError::OpenCv { what, source }
}

/// OpenCV SIFT parameters (names as in `cv::SIFT::create`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SiftConfig {
    /// Keep at most this many keypoints, strongest first (0 = all).
    pub n_features: i32,
    /// Scale levels per octave.
    pub n_octave_layers: i32,
    /// Contrast threshold (OpenCV divides it by `n_octave_layers`). OpenCV's default 0.04 finds only ~50 keypoints
    /// on an equalized 64 × 1024 range image.
    pub contrast_threshold: f64,
    /// Edge-response threshold (larger keeps more edge-like keypoints).
    pub edge_threshold: f64,
    /// Gaussian sigma of the base image.
    pub sigma: f64,
    /// Columns copied from the other side of the image on each side before detection (azimuth wrap-around), and
    /// the context each tile gets from its neighbours when [`Self::tiles`] > 1.
    pub wrap_pad_cols: usize,
    /// Detect in this many column tiles side by side on rayon's threads (1: the whole image in one call).
    /// Each tile is padded by [`Self::wrap_pad_cols`] columns of its neighbours and keeps only the keypoints
    /// whose centre lies in its own columns, so a tile seam is treated like the azimuth seam; keypoints near a
    /// seam can still differ slightly from one whole-image call (the coarse octaves see less context), and
    /// [`Self::n_features`] applies per tile (rounded up). A latency knob for streaming use (one frame at a
    /// time on several cores); when frames are processed in parallel, 1 is cheaper.
    pub tiles: usize,
}

impl Default for SiftConfig {
    fn default() -> Self {
        Self {
            n_features: 0,
            n_octave_layers: 3,
            contrast_threshold: 0.001,
            edge_threshold: 20.0,
            sigma: 0.8,
            wrap_pad_cols: 16,
            tiles: 1,
        }
    }
}

/// One keypoint: OpenCV image coordinates (pixel centres at integers; `x` is the column, `y` the row).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    /// Column coordinate, in `[-0.5, W − 0.5)`.
    pub x: f32,
    /// Row coordinate.
    pub y: f32,
    /// Diameter of the keypoint neighbourhood, pixels.
    pub size: f32,
    /// Orientation, degrees.
    pub angle: f32,
    /// Detector response.
    pub response: f32,
}

impl Keypoint {
    /// The pixel `(row, col)` the keypoint lies in (rounded; `col` wrapped into `[0, W)`), `None` if the row falls
    /// outside the image.
    pub fn pixel(&self, height: usize, width: usize) -> Option<(usize, usize)> {
        let row = self.y.round();
        if !(row >= 0.0 && row < height as f32) {
            return None;
        }
        let col = (self.x.round() as i64).rem_euclid(width as i64) as usize;
        Some((row as usize, col))
    }
}

/// Keypoints and their descriptors of one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Features {
    /// Image rows.
    pub height: usize,
    /// Image columns.
    pub width: usize,
    /// Keypoints.
    pub keypoints: Vec<Keypoint>,
    /// Descriptors, [`DESCRIPTOR_LEN`] bytes per keypoint, in keypoint order.
    pub descriptors: Vec<u8>,
}

impl Features {
    /// Number of keypoints.
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }

    /// True without keypoints.
    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }

    /// Descriptor of keypoint `i`.
    pub fn descriptor(&self, i: usize) -> &[u8] {
        &self.descriptors[i * DESCRIPTOR_LEN..(i + 1) * DESCRIPTOR_LEN]
    }
}

static SINGLE_THREAD: Once = Once::new();

/// Make OpenCV run single-threaded (`cv::setNumThreads(1)`): parallelism comes from rayon across frames, and
/// OpenCV's own thread pool inside rayon workers would oversubscribe the cores. Idempotent.
pub fn opencv_single_threaded() {
    SINGLE_THREAD.call_once(|| {
        // An error here only means OpenCV keeps its default threading; detection still works.
        let _ = opencv::core::set_num_threads(1);
    });
}

/// Detect SIFT keypoints and compute descriptors on an 8-bit `height × width` image (row-major). `mask`, when
/// given, has the same size and non-zero where keypoints may be detected.
pub fn detect(
    image: &[u8],
    height: usize,
    width: usize,
    mask: Option<&[u8]>,
    config: &SiftConfig,
) -> Result<Features, KeypointError> {
    opencv_single_threaded();
    if image.len() != height * width || height == 0 || width == 0 {
        return Err(KeypointError::ImageSize { got: image.len(), height, width });
    }
    if let Some(m) = mask
        && m.len() != image.len()
    {
        return Err(KeypointError::ImageSize { got: m.len(), height, width });
    }
    let pad = config.wrap_pad_cols.min(width);
    if config.contrast_threshold < 0.0
        || config.n_octave_layers < 1
        || config.sigma <= 0.0
        || config.tiles == 0
    {
        return Err(KeypointError::InvalidConfig(format!("{config:?}")));
    }
    let tiles = config.tiles.min(width);
    // n_features applies per tile (rounded up).
    let n_features = if config.n_features > 0 {
        (config.n_features as usize).div_ceil(tiles) as i32
    } else {
        config.n_features
    };
    let tile_config = SiftConfig { n_features, ..*config };
    let tile = |t: usize| {
        let cols = (t * width / tiles, (t + 1) * width / tiles);
        detect_tile(image, height, width, mask, cols, pad, &tile_config)
    };
    let mut parts: Vec<Features> = if tiles == 1 {
        vec![tile(0)?]
    } else {
        (0..tiles).into_par_iter().map(tile).collect::<Result<_, _>>()?
    };
    // Tile order, the first tile's features extended by the others'.
    let mut out = parts.remove(0);
    for part in parts {
        out.keypoints.extend(part.keypoints);
        out.descriptors.extend(part.descriptors);
    }
    Ok(out)
}

/// SIFT on the columns `cols.0..cols.1` of the image with `pad` columns of context on both sides (taken
/// circularly), keeping the keypoints whose centre rounds into the tile's own columns; `x` in image columns.
/// `config.n_features` is the tile's own cap.
fn detect_tile(
    image: &[u8],
    height: usize,
    width: usize,
    mask: Option<&[u8]>,
    cols: (usize, usize),
    pad: usize,
    config: &SiftConfig,
) -> Result<Features, KeypointError> {
    let (c0, c1) = cols;
    let pw = c1 - c0 + 2 * pad;
    // Column `c0 - pad + j` of the image (circularly), j in 0..pw.
    let start = (c0 + width - pad) % width;
    let padded = |src: &[u8]| -> Vec<u8> {
        let mut out = Vec::with_capacity(height * pw);
        for r in 0..height {
            let row = &src[r * width..(r + 1) * width];
            let mut j = 0;
            while j < pw {
                let c = (start + j) % width;
                let n = (width - c).min(pw - j);
                out.extend_from_slice(&row[c..c + n]);
                j += n;
            }
        }
        out
    };
    let img_data = padded(image);
    let mask_data = mask.map(padded);
    let (h_i32, pw_i32) = (height as i32, pw as i32);
    let img = Mat::new_rows_cols_with_data(h_i32, pw_i32, &img_data).map_err(cv("Mat from image"))?;
    let mut sift = opencv::features2d::SIFT::create(
        config.n_features,
        config.n_octave_layers,
        config.contrast_threshold,
        config.edge_threshold,
        config.sigma,
    )
    .map_err(cv("SIFT::create"))?;
    let mut kps: Vector<opencv::core::KeyPoint> = Vector::new();
    let mut desc = Mat::default();
    match &mask_data {
        Some(m) => {
            let mask_mat = Mat::new_rows_cols_with_data(h_i32, pw_i32, m).map_err(cv("Mat from mask"))?;
            sift.detect_and_compute(&img, &mask_mat, &mut kps, &mut desc, false)
        }
        None => sift.detect_and_compute(&img, &Mat::default(), &mut kps, &mut desc, false),
    }
    .map_err(cv("SIFT::detect_and_compute"))?;
    let n = kps.len();
    if n == 0 {
        return Ok(Features { height, width, ..Default::default() });
    }
    if desc.rows() as usize != n || desc.cols() as usize != DESCRIPTOR_LEN {
        return Err(KeypointError::DescriptorShape { rows: desc.rows(), cols: desc.cols(), n_keypoints: n });
    }
    let desc_f32: &[f32] = desc.data_typed::<f32>().map_err(cv("descriptor data"))?;
    let mut out = Features {
        height,
        width,
        keypoints: Vec::with_capacity(n),
        descriptors: Vec::with_capacity(n * 128),
    };
    for (i, kp) in kps.iter().enumerate() {
        let pt = kp.pt();
        let x = pt.x - pad as f32;
        // Keep keypoints whose centre rounds into the tile's own columns; the padding only gives them context.
        if x.round() < 0.0 || x.round() >= (c1 - c0) as f32 {
            continue;
        }
        out.keypoints.push(Keypoint {
            x: x + c0 as f32,
            y: pt.y,
            size: kp.size(),
            angle: kp.angle(),
            response: kp.response(),
        });
        push_descriptor_u8(&desc_f32[i * DESCRIPTOR_LEN..(i + 1) * DESCRIPTOR_LEN], &mut out.descriptors);
    }
    Ok(out)
}

/// Append `v.clamp(0.0, 255.0) as u8` of every value (NaN → 0), computed branch-free so that it vectorizes:
/// the truncation by the add-and-subtract-2^23 rounding, the byte from the float's bits.
fn push_descriptor_u8(src: &[f32], dst: &mut Vec<u8>) {
    const TWO_POW_23: f32 = 8_388_608.0;
    dst.extend(src.iter().map(|&v| {
        let c = if v >= 0.0 { v.min(255.0) } else { 0.0 };
        let r = (c + TWO_POW_23) - TWO_POW_23;
        let t = if r > c { r - 1.0 } else { r };
        (t + TWO_POW_23).to_bits() as u8
    }));
}

/// Parameters of [`match_features`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchConfig {
    /// Lowe's ratio: keep a match when best distance < `ratio` · second-best distance (among window candidates).
    pub ratio: f32,
    /// Require each keypoint to be the other's best candidate.
    pub mutual: bool,
    /// Half-width of the search window in columns (circular).
    pub window_cols: usize,
    /// Where the window is centred in the second frame: this many columns right of the first frame's keypoint
    /// (circular; 0 = the same column). A yaw of ψ between the frames shifts the whole image by ψ · width / 360°,
    /// so a search guided by an estimate of that shift finds matches a window at 0 would miss.
    pub col_offset: i32,
    /// Half-height of the search window in rows.
    pub window_rows: usize,
    /// Candidates whose SIFT sizes differ by more than this factor are skipped (0 = no check): consecutive scans
    /// see a structure at nearly the same range, hence at nearly the same scale.
    pub max_scale_ratio: f32,
}

impl Default for MatchConfig {
    fn default() -> Self {
        Self {
            ratio: 0.8,
            mutual: true,
            window_cols: 24,
            col_offset: 0,
            window_rows: 2,
            max_scale_ratio: 2.0,
        }
    }
}

/// One match between keypoint `a` of the first frame and keypoint `b` of the second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// Keypoint index in the first frame.
    pub a: u32,
    /// Keypoint index in the second frame.
    pub b: u32,
    /// Euclidean descriptor distance.
    pub distance: f32,
    /// Best / second-best distance for `a` (1.0 when `a` had a single candidate... never below 0).
    pub ratio: f32,
}

/// Squared Euclidean distance of two descriptors (exact, integer). Written as 8 independent i16 lanes over 16
/// chunks so that the compiler emits 8-wide i16 subtract + multiply-add (`pmaddwd`) on plain SSE2: ~3× fewer
/// instructions than a per-byte i32 loop. The largest sum, 128 · 255², fits in an i32.
#[inline(never)]
fn dist2(a: &[u8], b: &[u8]) -> u32 {
    let (Ok(a), Ok(b)) = (<&[u8; DESCRIPTOR_LEN]>::try_from(a), <&[u8; DESCRIPTOR_LEN]>::try_from(b)) else {
        return u32::MAX;
    };
    let mut acc = [0i32; 8];
    for c in 0..DESCRIPTOR_LEN / 16 {
        for (l, acc_l) in acc.iter_mut().enumerate() {
            let d0 = i16::from(a[c * 16 + l]) - i16::from(b[c * 16 + l]);
            let d1 = i16::from(a[c * 16 + 8 + l]) - i16::from(b[c * 16 + 8 + l]);
            *acc_l += i32::from(d0) * i32::from(d0) + i32::from(d1) * i32::from(d1);
        }
    }
    acc.iter().sum::<i32>() as u32
}

#[derive(Clone, Copy)]
struct Best {
    d1: u32,
    d2: u32,
    idx: u32,
}

impl Best {
    const NONE: Best = Best { d1: u32::MAX, d2: u32::MAX, idx: u32::MAX };
    #[inline]
    fn offer(&mut self, d: u32, idx: u32) {
        if d < self.d1 {
            self.d2 = self.d1;
            self.d1 = d;
            self.idx = idx;
        } else if d < self.d2 {
            self.d2 = d;
        }
    }
}

/// Per-thread buffers of [`match_features`], reused from call to call (no per-frame allocation once warm).
#[derive(Default)]
struct MatchScratch {
    /// Per pixel of the image (+1), the first position of its keypoints of `b` in `cells`.
    cell_start: Vec<u32>,
    /// Fill cursor per pixel while bucketing.
    fill: Vec<u32>,
    /// `b`'s keypoint indices in pixel order (row-major), ascending within a pixel.
    cells: Vec<u32>,
    /// `b`'s SIFT sizes in the order of `cells`.
    cell_size: Vec<f32>,
    /// `b`'s descriptors in the order of `cells` (the window scan then reads memory nearly sequentially).
    cell_desc: Vec<u8>,
    best_a: Vec<Best>,
    best_b: Vec<Best>,
}

thread_local! {
    static MATCH_SCRATCH: std::cell::RefCell<MatchScratch> = std::cell::RefCell::new(MatchScratch::default());
}

/// Match `a` to `b` (same image size) within the image window, with the ratio test and the mutual check. Matches
/// come out sorted by ratio, most distinctive first. A keypoint with a single candidate in its window passes the
/// ratio test only if `ratio` ≥ 1 (no second candidate to compare against means no evidence of distinctiveness).
pub fn match_features(a: &Features, b: &Features, config: &MatchConfig) -> Result<Vec<Match>, KeypointError> {
    check_sizes(a, b)?;
    if a.is_empty() || b.is_empty() {
        return Ok(Vec::new());
    }
    let (h, w) = (a.height.max(1), a.width.max(1));
    let centre = |_: usize, ka: &Keypoint| {
        ka.pixel(h, w).map(|(r, c)| (r as i64, c as i64 + i64::from(config.col_offset)))
    };
    Ok(with_scratch(|s| match_window(a, b, config, centre, s)))
}

/// Guided matching: like [`match_features`], but the window of keypoint `i` of `a` is centred on `targets[i]`,
/// where that keypoint is expected in `b` (image coordinates `[x, y]` as [`Keypoint`]'s; `None`: the keypoint is
/// not matched). A motion estimated from a first, unguided pass predicts where each keypoint's 3D point lands in
/// the second frame; a narrow window around that finds the matches a window at the keypoint's own pixel misses
/// when the motion is large. `config.col_offset` is ignored. An error when `targets` is not one per keypoint.
pub fn match_features_guided(
    a: &Features,
    b: &Features,
    targets: &[Option<[f32; 2]>],
    config: &MatchConfig,
) -> Result<Vec<Match>, KeypointError> {
    check_sizes(a, b)?;
    if targets.len() != a.len() {
        return Err(KeypointError::InvalidConfig(format!(
            "{} guided targets for {} keypoints",
            targets.len(),
            a.len()
        )));
    }
    if a.is_empty() || b.is_empty() {
        return Ok(Vec::new());
    }
    let h = a.height.max(1) as f32;
    let centre = |i: usize, _: &Keypoint| {
        let [x, y] = targets[i]?;
        let row = y.round();
        (x.is_finite() && row >= 0.0 && row < h).then(|| (row as i64, x.round() as i64))
    };
    Ok(with_scratch(|s| match_window(a, b, config, centre, s)))
}

fn with_scratch<T>(f: impl FnOnce(&mut MatchScratch) -> T) -> T {
    MATCH_SCRATCH.with(|s| match s.try_borrow_mut() {
        Ok(mut scratch) => f(&mut scratch),
        // Only reachable by re-entrance, which nothing here does; fresh buffers keep it correct anyway.
        Err(_) => f(&mut MatchScratch::default()),
    })
}

fn check_sizes(a: &Features, b: &Features) -> Result<(), KeypointError> {
    if a.width != b.width || a.height != b.height {
        return Err(KeypointError::InvalidConfig(format!(
            "frames of different size: {}x{} vs {}x{}",
            a.height, a.width, b.height, b.width
        )));
    }
    Ok(())
}

/// The windowed matcher: `centre(i, keypoint)` gives the (row, column; any integer, taken circularly) the window
/// of `a`'s keypoint `i` is centred on in `b`, or `None` to skip it.
fn match_window(
    a: &Features,
    b: &Features,
    config: &MatchConfig,
    centre: impl Fn(usize, &Keypoint) -> Option<(i64, i64)>,
    s: &mut MatchScratch,
) -> Vec<Match> {
    let (h, w) = (a.height.max(1), a.width.max(1));
    // Bucket b's keypoints by pixel (row-major cells of one pixel: exact windows without sorting).
    s.cell_start.clear();
    s.cell_start.resize(h * w + 1, 0);
    let pix = |k: &Keypoint| k.pixel(h, w).map(|(r, c)| r * w + c);
    for k in &b.keypoints {
        if let Some(p) = pix(k) {
            s.cell_start[p + 1] += 1;
        }
    }
    for i in 0..h * w {
        s.cell_start[i + 1] += s.cell_start[i];
    }
    s.fill.clear();
    s.fill.extend_from_slice(&s.cell_start);
    let n_cells = s.cell_start[h * w] as usize;
    s.cells.clear();
    s.cells.resize(n_cells, 0);
    s.cell_size.clear();
    s.cell_size.resize(n_cells, 0.0);
    s.cell_desc.clear();
    s.cell_desc.resize(n_cells * DESCRIPTOR_LEN, 0);
    for (j, k) in b.keypoints.iter().enumerate() {
        if let Some(p) = pix(k) {
            let pos = s.fill[p] as usize;
            s.cells[pos] = j as u32;
            s.cell_size[pos] = k.size;
            s.cell_desc[pos * DESCRIPTOR_LEN..(pos + 1) * DESCRIPTOR_LEN].copy_from_slice(b.descriptor(j));
            s.fill[p] += 1;
        }
    }
    s.best_a.clear();
    s.best_a.resize(a.len(), Best::NONE);
    s.best_b.clear();
    s.best_b.resize(b.len(), Best::NONE);
    let wc = config.window_cols.min(w / 2) as i64;
    let wr = config.window_rows as i64;
    let max_sr = config.max_scale_ratio;
    let check_scale = max_sr > 0.0;
    for (i, ka) in a.keypoints.iter().enumerate() {
        let Some((ra, ca)) = centre(i, ka) else { continue };
        let da = a.descriptor(i);
        let r0 = (ra - wr).max(0) as usize;
        let r1 = (ra + wr).min(h as i64 - 1);
        if r1 < r0 as i64 {
            continue;
        }
        let r1 = r1 as usize;
        // The window's columns as at most two contiguous ranges (it may straddle the seam).
        let centre = ca.rem_euclid(w as i64);
        let (c0, c1) = (centre - wc, centre + wc);
        let mut ranges = [(0usize, 0usize); 2];
        let n_ranges = if 2 * wc + 1 >= w as i64 {
            // The window spans the whole row: visit every column exactly once.
            ranges[0] = (0, w - 1);
            1
        } else if c0 < 0 {
            ranges[0] = (0, c1 as usize);
            ranges[1] = ((c0 + w as i64) as usize, w - 1);
            2
        } else if c1 >= w as i64 {
            ranges[0] = (c0 as usize, w - 1);
            ranges[1] = (0, (c1 - w as i64) as usize);
            2
        } else {
            ranges[0] = (c0 as usize, c1 as usize);
            1
        };
        let mut best = s.best_a[i];
        for r in r0..=r1 {
            for &(lo, hi) in &ranges[..n_ranges] {
                // Cells are row-major, so a column range of one row is one contiguous run of b's keypoints.
                let (s0, s1) = (s.cell_start[r * w + lo] as usize, s.cell_start[r * w + hi + 1] as usize);
                for pos in s0..s1 {
                    if check_scale {
                        let sb = s.cell_size[pos];
                        if sb > ka.size * max_sr || ka.size > sb * max_sr {
                            continue;
                        }
                    }
                    let j = s.cells[pos];
                    let d = dist2(da, &s.cell_desc[pos * DESCRIPTOR_LEN..(pos + 1) * DESCRIPTOR_LEN]);
                    best.offer(d, j);
                    s.best_b[j as usize].offer(d, i as u32);
                }
            }
        }
        s.best_a[i] = best;
    }
    collect_matches(&s.best_a, &s.best_b, config)
}

/// Brute-force matching (every pair of descriptors) with the same ratio and mutual rules: the reference for tests
/// and benchmarks. O(|a|·|b|).
#[allow(clippy::needless_range_loop)] // i and j index both frames' keypoints and best-lists
pub fn match_brute_force(a: &Features, b: &Features, config: &MatchConfig) -> Vec<Match> {
    let mut best_a = vec![Best::NONE; a.len()];
    let mut best_b = vec![Best::NONE; b.len()];
    for i in 0..a.len() {
        for j in 0..b.len() {
            let (sa, sb) = (a.keypoints[i].size, b.keypoints[j].size);
            let sr = config.max_scale_ratio;
            if sr > 0.0 && (sb > sa * sr || sa > sb * sr) {
                continue;
            }
            let d = dist2(a.descriptor(i), b.descriptor(j));
            best_a[i].offer(d, j as u32);
            best_b[j].offer(d, i as u32);
        }
    }
    collect_matches(&best_a, &best_b, config)
}

/// The matches kept from both frames' best-two lists: Lowe's ratio test, the mutual check when configured,
/// sorted best ratio first (ties by keypoint index). Shared by the windowed and the brute-force matcher.
fn collect_matches(best_a: &[Best], best_b: &[Best], config: &MatchConfig) -> Vec<Match> {
    let ratio2 = f64::from(config.ratio) * f64::from(config.ratio);
    let mut out = Vec::new();
    for (i, ba) in best_a.iter().enumerate() {
        if ba.idx == u32::MAX {
            continue;
        }
        let passes =
            if ba.d2 == u32::MAX { config.ratio >= 1.0 } else { (ba.d1 as f64) < ratio2 * ba.d2 as f64 };
        if passes && (!config.mutual || best_b[ba.idx as usize].idx == i as u32) {
            let distance = (ba.d1 as f32).sqrt();
            let ratio = if ba.d2 == u32::MAX || ba.d2 == 0 { 1.0 } else { distance / (ba.d2 as f32).sqrt() };
            out.push(Match { a: i as u32, b: ba.idx, distance, ratio });
        }
    }
    out.sort_by(|x, y| x.ratio.total_cmp(&y.ratio).then(x.a.cmp(&y.a)));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A textured synthetic image: smooth blobs, so SIFT finds structure.
    fn blobs(h: usize, w: usize, shift_cols: f32) -> Vec<u8> {
        let mut img = vec![0u8; h * w];
        for r in 0..h {
            for c in 0..w {
                let x = c as f32 - shift_cols;
                let v = 128.0
                    + 60.0 * (x * 0.11).sin() * (r as f32 * 0.37).cos()
                    + 40.0 * (x * 0.043 + r as f32 * 0.21).sin()
                    + 25.0 * (x * 0.27).cos() * (r as f32 * 0.9).sin();
                img[r * w + c] = v.clamp(0.0, 255.0) as u8;
            }
        }
        img
    }

    #[test]
    fn detects_and_matches_a_shifted_image() {
        let (h, w) = (64, 256);
        let cfg = SiftConfig::default();
        let a = detect(&blobs(h, w, 0.0), h, w, None, &cfg).expect("detect a");
        let b = detect(&blobs(h, w, 3.0), h, w, None, &cfg).expect("detect b");
        assert!(a.len() > 50, "only {} keypoints", a.len());
        assert_eq!(a.descriptors.len(), a.len() * DESCRIPTOR_LEN);
        let m = match_features(&a, &b, &MatchConfig::default()).expect("match");
        assert!(m.len() > 20, "only {} matches", m.len());
        // Most matches move by the shift (3 columns, circularly), not elsewhere.
        let good = m
            .iter()
            .filter(|mm| {
                let (ka, kb) = (a.keypoints[mm.a as usize], b.keypoints[mm.b as usize]);
                let mut dx = (kb.x - ka.x - 3.0).rem_euclid(w as f32);
                if dx > w as f32 / 2.0 {
                    dx -= w as f32;
                }
                dx.abs() < 1.5 && (kb.y - ka.y).abs() < 1.5
            })
            .count();
        assert!(good * 10 >= m.len() * 8, "{good} of {} matches consistent", m.len());
    }

    #[test]
    fn a_column_offset_finds_the_matches_of_a_large_shift() {
        let (h, w) = (64, 256);
        let cfg = SiftConfig::default();
        let a = detect(&blobs(h, w, 0.0), h, w, None, &cfg).expect("detect a");
        // A turn of about 70°: 50 columns of 256, twice the window's half-width.
        let b = detect(&blobs(h, w, 50.0), h, w, None, &cfg).expect("detect b");
        let consistent = |m: &[Match]| {
            m.iter()
                .filter(|mm| {
                    let (ka, kb) = (a.keypoints[mm.a as usize], b.keypoints[mm.b as usize]);
                    let dx = (kb.x - ka.x - 50.0).rem_euclid(w as f32);
                    dx.min(w as f32 - dx) < 1.5 && (kb.y - ka.y).abs() < 1.5
                })
                .count()
        };
        let at_zero = match_features(&a, &b, &MatchConfig::default()).expect("match");
        let guided =
            match_features(&a, &b, &MatchConfig { col_offset: 50, ..Default::default() }).expect("match");
        assert_eq!(consistent(&at_zero), 0, "the window at 0 cannot reach a 50-column shift");
        assert!(consistent(&guided) > 20, "only {} consistent matches", consistent(&guided));
        // Offsets are circular: −206 is the same centre as +50.
        let wrapped =
            match_features(&a, &b, &MatchConfig { col_offset: -206, ..Default::default() }).unwrap();
        assert_eq!(wrapped, guided);
    }

    #[test]
    fn guided_targets_find_the_matches_of_a_large_shift_and_equal_the_offset_window() {
        let (h, w) = (64, 256);
        let cfg = SiftConfig::default();
        let a = detect(&blobs(h, w, 0.0), h, w, None, &cfg).expect("detect a");
        let b = detect(&blobs(h, w, 50.0), h, w, None, &cfg).expect("detect b");
        let config = MatchConfig { window_cols: 6, ..Default::default() };
        // Targets at each keypoint's pixel shifted by 50 columns (past the seam where they wrap): the same windows
        // as a column offset of 50.
        let targets: Vec<Option<[f32; 2]>> =
            a.keypoints.iter().map(|k| Some([(k.x.round() + 50.0) % w as f32, k.y])).collect();
        let guided = match_features_guided(&a, &b, &targets, &config).expect("guided");
        let offset = match_features(&a, &b, &MatchConfig { col_offset: 50, ..config }).expect("offset");
        assert!(guided.len() > 20, "only {} guided matches", guided.len());
        assert_eq!(guided, offset);
        // No target, no match; a target count that is not one per keypoint is an error.
        let none = vec![None; a.len()];
        assert!(match_features_guided(&a, &b, &none, &config).expect("none").is_empty());
        assert!(match_features_guided(&a, &b, &targets[1..], &config).is_err());
    }

    #[test]
    fn window_matching_agrees_with_brute_force_when_window_is_everything() {
        let (h, w) = (32, 128);
        let cfg = SiftConfig::default();
        let a = detect(&blobs(h, w, 0.0), h, w, None, &cfg).expect("detect a");
        let b = detect(&blobs(h, w, 2.0), h, w, None, &cfg).expect("detect b");
        let mc = MatchConfig { window_cols: w, window_rows: h, ..Default::default() };
        let win = match_features(&a, &b, &mc).expect("match");
        let bf = match_brute_force(&a, &b, &mc);
        assert_eq!(win, bf);
        assert!(!win.is_empty());
    }

    #[test]
    fn tiles_find_the_whole_image_keypoints() {
        let (h, w) = (64, 1024);
        let img = blobs(h, w, 0.0);
        let one = detect(&img, h, w, None, &SiftConfig::default()).expect("one tile");
        let two =
            detect(&img, h, w, None, &SiftConfig { tiles: 2, ..SiftConfig::default() }).expect("two tiles");
        let far_from_seams = |k: &Keypoint| {
            let c = k.x.round() as usize;
            [0, w / 2, w].iter().all(|&s| c.abs_diff(s) > 48)
        };
        // Away from the seams the same keypoints with the same descriptors, in tile order.
        let key = |f: &Features| -> Vec<(i32, i32, Vec<u8>)> {
            let mut v: Vec<_> = (0..f.len())
                .filter(|&i| far_from_seams(&f.keypoints[i]))
                .map(|i| {
                    let k = f.keypoints[i];
                    ((k.x * 100.0).round() as i32, (k.y * 100.0).round() as i32, f.descriptor(i).to_vec())
                })
                .collect();
            v.sort();
            v
        };
        let (a, b) = (key(&one), key(&two));
        assert!(a.len() > 100, "only {} keypoints", a.len());
        assert_eq!(a, b);
        // Near the seam at w/2 tiles may differ a little, not much; every keypoint is inside the image.
        let diff = one.len().abs_diff(two.len());
        assert!(diff * 20 <= one.len(), "{} vs {} keypoints", one.len(), two.len());
        assert!(two.keypoints.iter().all(|k| k.x.round() >= 0.0 && k.x.round() < w as f32));
        assert_eq!(two.descriptors.len(), two.len() * DESCRIPTOR_LEN);
        assert!(detect(&img, h, w, None, &SiftConfig { tiles: 0, ..SiftConfig::default() }).is_err());
    }

    #[test]
    fn wrap_padding_finds_keypoints_across_the_seam() {
        let (h, w) = (64, 256);
        let img = blobs(h, w, 0.0);
        // rotate the image by half its width: features that straddled the seam are now in the middle.
        let f = detect(&img, h, w, None, &SiftConfig::default()).expect("detect");
        assert!(f.keypoints.iter().all(|k| k.x.round() >= 0.0 && k.x.round() < w as f32));
        assert!(f.keypoints.iter().any(|k| k.x < 4.0 || k.x > w as f32 - 5.0), "no keypoint near the seam");
    }

    #[test]
    fn descriptor_conversion_is_the_saturating_cast() {
        let src: Vec<f32> = (0..2000)
            .map(|k| k as f32 * 0.173 - 40.0)
            .chain([f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0, 255.0, 255.5, 254.999, 1e9])
            .collect();
        let mut got = Vec::new();
        push_descriptor_u8(&src, &mut got);
        let want: Vec<u8> = src.iter().map(|&v| v.clamp(0.0, 255.0) as u8).collect();
        assert_eq!(got, want);
    }

    #[test]
    fn bad_sizes_are_errors_and_empty_matches_are_empty() {
        assert!(detect(&[0u8; 10], 4, 4, None, &SiftConfig::default()).is_err());
        assert!(detect(&[0u8; 16], 4, 4, Some(&[1u8; 3]), &SiftConfig::default()).is_err());
        let flat = detect(&[7u8; 64 * 64], 64, 64, None, &SiftConfig::default()).expect("flat");
        assert!(flat.is_empty());
        let m = match_features(&flat, &flat, &MatchConfig::default()).expect("match");
        assert!(m.is_empty());
    }
}
