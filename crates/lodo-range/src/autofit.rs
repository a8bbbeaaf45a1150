//! A sensor model fitted to the scans themselves (`--sensor auto`): [`Sensor::fit_from_scans`].
//!
//! A spinning LiDAR puts its points on a few discrete elevations, one per beam (its *rings*). The fit measures
//! the elevation `atan2(z, hypot(x, y))` of every point in range and finds them two ways:
//! 1. **Rings** (global): a histogram of the elevations (0.02° bins, lightly smoothed), band by band of range
//!    (beyond [`AutoFitConfig::ring_range_m`], then half, a quarter of it, and nearer: a laser's offset from the
//!    sensor centre shifts its ring by offset / range, so a ring is sharp among points at similar ranges). A ring
//!    is a peak whose valleys on both sides fall to at most half its height and that holds a few points: clutter
//!    near the sensor, noise between the rings and beams with few returns (a beam seeing mostly sky) do not make
//!    or hide one, and the spacing may be anything (the VLP-32C's 1/3° round the horizon and 4° at the edges).
//!    Each ring's elevation is the median of the points round its peak. The farthest band gives the rings it
//!    has; each nearer band adds those above or below them (the low beams that hit the ground near by).
//! 2. **Columns** (local): in each 1° azimuth window, the elevations sorted and split at gaps over
//!    [`AutoFitConfig::gap_deg`] give one cluster per beam that returned there; the 90th percentile of clusters
//!    per window is the beam count, and the median azimuth step between neighbouring points of a cluster is the
//!    sensor's azimuth step (missing returns only make some steps multiples of it), so the firings per
//!    revolution. Neither needs the beams to line up across the scan. Scan by scan (the medians over the scans
//!    are taken): the firings of two scans interleave.
//!
//! The rings are the table (one range-image row per ring, [`Sensor::range_config`]) when they are *separable*:
//! at least 2, most points near a ring peak, as many as the columns count (to 80 %), and the scans fit the image
//! they make ([`crate::RangeImage::check_fit`]). Otherwise — rings that smear into each other (a dense 128-beam
//! sensor, lasers with large vertical offsets, KITTI's HDL-64E, whose 64 rings drift by ±0.2° with range), or no
//! rings at all (a non-repetitive scan pattern) — the image falls back to uniform rows over the measured vertical
//! field of view, as many rows as the columns count beams (at most [`AutoFitConfig::max_rows`]), and
//! [`FittedSensor::layout`] says why. Columns: 1024, as every built-in model, unless the sensor fires fewer
//! times per revolution (then the largest power of two below its firings).
//!
//! Fitted tables are `&'static` like the built-in ones (the [`crate::RangeConfig`] every stage copies holds its row
//! table by reference): each distinct table is stored once for the life of the process.

use std::sync::Mutex;

use crate::{RangeError, RangeImage, Sensor};

/// Parameters of [`Sensor::fit_from_scans`], with their defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoFitConfig {
    /// Points nearer than this are not used (nor kept by the fitted model). Default 1.0 m, lodo's cut.
    pub min_range_m: f32,
    /// Range that starts the farthest band of the ring histograms (the next bands: half, a quarter of it, and
    /// nearer). Default 8 m.
    pub ring_range_m: f32,
    /// Elevation histogram bin, degrees. Default 0.02.
    pub bin_deg: f32,
    /// Fewer points in range than this is an error ([`FitFailure::TooFewPoints`]). Default 2000.
    pub min_points: usize,
    /// Width of the azimuth windows of the column count, degrees. Default 1.
    pub window_deg: f32,
    /// Two elevations of a window further apart than this belong to different beams, degrees. Default 0.15 (the
    /// closest beams of the built-in models are 1/3° apart).
    pub gap_deg: f32,
    /// Most rows of a uniform fallback image. Default 256.
    pub max_rows: usize,
    /// Least vertical field of view, degrees: less is [`FitFailure::NoVerticalSpread`]. Default 0.5.
    pub min_fov_deg: f32,
}

impl Default for AutoFitConfig {
    fn default() -> Self {
        Self {
            min_range_m: 1.0,
            ring_range_m: 8.0,
            bin_deg: 0.02,
            min_points: 2000,
            window_deg: 1.0,
            gap_deg: 0.15,
            max_rows: 256,
            min_fov_deg: 0.5,
        }
    }
}

/// Why no sensor model could be fitted ([`RangeError::CannotFitSensor`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FitFailure {
    /// Too few points in range to tell rings from noise.
    TooFewPoints {
        /// Finite points in range.
        have: usize,
        /// Points needed ([`AutoFitConfig::min_points`]).
        need: usize,
    },
    /// All points at one elevation (a 2D scanner, or a single beam): no vertical field of view to image.
    NoVerticalSpread {
        /// The elevation span of the points, degrees.
        spread_deg: f32,
        /// The least span needed ([`AutoFitConfig::min_fov_deg`]).
        need_deg: f32,
    },
}

impl std::fmt::Display for FitFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Self::TooFewPoints { have, need } => {
                write!(f, "{have} points in range, at least {need} needed to find the sensor's rings")
            }
            Self::NoVerticalSpread { spread_deg, need_deg } => write!(
                f,
                "the points span only {spread_deg:.2}° of elevation (at least {need_deg}° needed): a single beam or \
                 a 2D scanner has no range image"
            ),
        }
    }
}

/// How the rows of a fitted sensor's range image are laid out.
#[derive(Debug, Clone, PartialEq)]
pub enum RowLayout {
    /// One row per ring found, at the ring's elevation.
    Rings,
    /// Uniform rows over the measured field of view: the rings were not separable, for this reason.
    Uniform {
        /// Why the rings were not used.
        why: String,
    },
}

/// A sensor model fitted to scans ([`Sensor::fit_from_scans`]): the model, and what the fit found.
#[derive(Debug, Clone, PartialEq)]
pub struct FittedSensor {
    /// The model: named `auto`, its elevations the rings (top to bottom) or the uniform rows' centres, its firings
    /// per revolution measured; [`Sensor::range_config`] gives its range image.
    pub sensor: Sensor,
    /// Rings or uniform rows.
    pub layout: RowLayout,
    /// Separable ring peaks of the elevation histogram.
    pub rings_found: usize,
    /// Beams counted in the azimuth windows (90th percentile; the median over the scans).
    pub beams_by_columns: usize,
    /// Azimuth step measured between a beam's neighbouring points, degrees (the median over the scans; 0 when
    /// none was measured).
    pub azimuth_step_deg: f32,
    /// Share of the histogrammed points within a quarter spacing of a ring peak.
    pub ring_share: f32,
    /// Points in range that the fit used.
    pub points: usize,
    /// Scans the fit used.
    pub scans: usize,
}

impl FittedSensor {
    /// The built-in model with as many beams whose table is closest to the fitted one, with the largest
    /// elevation difference (degrees), when that is under 1°.
    pub fn nearest_built_in(&self) -> Option<(Sensor, f32)> {
        let e = self.sensor.elevations_deg;
        Sensor::ALL
            .iter()
            .filter(|s| s.beams() == e.len())
            .map(|s| (*s, s.elevations_deg.iter().zip(e).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .filter(|(_, d)| *d < 1.0)
    }
}

impl std::fmt::Display for FittedSensor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = &self.sensor;
        let cfg = s.range_config();
        match &self.layout {
            RowLayout::Rings => write!(f, "{} rings", s.beams())?,
            RowLayout::Uniform { .. } => write!(f, "{} uniform rows", s.beams())?,
        }
        write!(
            f,
            " over {:+.2}…{:+.2}° (image fov {:+.2}…{:+.2}°), range image {} × {}",
            s.elevations_deg[0],
            s.elevations_deg[s.beams() - 1],
            cfg.fov_up_deg,
            cfg.fov_down_deg,
            cfg.height,
            cfg.width
        )?;
        if self.azimuth_step_deg > 0.0 {
            write!(
                f,
                ", azimuth step {:.3}° ({:.0} firings per revolution)",
                self.azimuth_step_deg,
                360.0 / self.azimuth_step_deg
            )?;
        }
        if matches!(self.layout, RowLayout::Uniform { .. }) {
            write!(f, ", fit check at {} points per row and revolution", s.firings_per_rev)?;
        }
        write!(
            f,
            " (from {} points of {} scan{}; {} ring peaks, {} beams by columns, {:.0} % of points on a ring",
            self.points,
            self.scans,
            if self.scans == 1 { "" } else { "s" },
            self.rings_found,
            self.beams_by_columns,
            100.0 * self.ring_share
        )?;
        if let Some((b, d)) = self.nearest_built_in() {
            write!(f, "; nearest built-in {} within {d:.2}°", b.name)?;
        }
        f.write_str(")")?;
        if let RowLayout::Uniform { why } = &self.layout {
            write!(f, "; rings not used: {why}")?;
        }
        Ok(())
    }
}

/// One point as the fit sees it.
#[derive(Clone, Copy)]
struct Polar {
    elev_deg: f32,
    az_deg: f32,
}

/// The fitted tables, each stored once (see the module docs).
fn intern(table: Vec<f32>) -> &'static [f32] {
    static TABLES: Mutex<Vec<&'static [f32]>> = Mutex::new(Vec::new());
    let mut tables = TABLES.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(&t) = tables.iter().find(|t| ***t == table[..]) {
        return t;
    }
    let t: &'static [f32] = Box::leak(table.into_boxed_slice());
    tables.push(t);
    t
}

/// The `q`-quantile (0..=1) of sorted values.
fn quantile(sorted: &[f32], q: f32) -> f32 {
    sorted[((sorted.len() - 1) as f32 * q).round() as usize]
}

/// Ring peaks of the sorted elevations, top to bottom, and the number of points within a quarter spacing of one.
fn ring_peaks(sorted: &[f32], cfg: &AutoFitConfig) -> (Vec<f32>, usize) {
    let bin = cfg.bin_deg;
    let (lo, hi) = (sorted[0] - 10.0 * bin, sorted[sorted.len() - 1] + 10.0 * bin);
    let n = ((hi - lo) / bin).ceil() as usize + 1;
    let mut raw = vec![0.0f32; n];
    for &e in sorted {
        raw[(((e - lo) / bin) as usize).min(n - 1)] += 1.0;
    }
    // [1, 2, 1] / 4 twice: a bin's peak survives, single-bin noise is spread.
    let mut h = raw;
    for _ in 0..2 {
        h = (0..n)
            .map(|k| {
                let at = |j: isize| h.get(j as usize).copied().unwrap_or(0.0);
                let k = k as isize;
                0.25 * at(k - 1) + 0.5 * at(k) + 0.25 * at(k + 1)
            })
            .collect();
    }
    // Candidates: maxima over ±0.1°.
    let reach = ((0.1 / bin).round() as usize).max(1);
    let cands: Vec<usize> = (0..n)
        .filter(|&k| {
            let (a, b) = (k.saturating_sub(reach), (k + reach).min(n - 1));
            h[k] > 0.0 && (a..k).all(|j| h[j] < h[k]) && (k + 1..=b).all(|j| h[j] <= h[k])
        })
        .collect();
    // A ring: the valley to the next candidate on each side (or the histogram's end) at most half its height.
    let min_points = (sorted.len() / 20_000).max(8) as f32;
    let mut peaks: Vec<usize> = Vec::new();
    for (c, &k) in cands.iter().enumerate() {
        let left = if c == 0 { 0 } else { cands[c - 1] };
        let right = cands.get(c + 1).copied().unwrap_or(n - 1);
        let valley_left = h[left..=k].iter().copied().fold(f32::INFINITY, f32::min);
        let valley_right = h[k..=right].iter().copied().fold(f32::INFINITY, f32::min);
        let mass: f32 = h[k.saturating_sub(reach)..=(k + reach).min(n - 1)].iter().sum();
        if valley_left.max(valley_right) <= 0.5 * h[k] && mass >= min_points {
            peaks.push(k);
        }
    }
    // Each ring's elevation: the median of the points within 0.35 spacings of its peak.
    let centre = |k: usize| lo + (k as f32 + 0.5) * bin;
    let mut rings = Vec::with_capacity(peaks.len());
    let mut on_ring = 0usize;
    for (p, &k) in peaks.iter().enumerate() {
        let e = centre(k);
        let below = if p > 0 { e - centre(peaks[p - 1]) } else { f32::INFINITY };
        let above = peaks.get(p + 1).map_or(f32::INFINITY, |&j| centre(j) - e);
        let spacing = below.min(above).min(2.0);
        let slice = |half: f32| {
            let a = sorted.partition_point(|&x| x < e - half);
            let b = sorted.partition_point(|&x| x <= e + half);
            &sorted[a..b]
        };
        let core = slice(0.35 * spacing);
        on_ring += slice(0.25 * spacing).len();
        rings.push(if core.is_empty() { e } else { core[core.len() / 2] });
    }
    rings.reverse();
    rings.dedup_by(|a, b| (*a - *b).abs() < 1e-4);
    (rings, on_ring)
}

/// The column count: beams (90th percentile of clusters per azimuth window) and the azimuth step (degrees, 0
/// when none was measured).
fn columns(points: &[Polar], cfg: &AutoFitConfig) -> (usize, f32) {
    let windows = ((360.0 / cfg.window_deg).round() as usize).max(1);
    let mut by_window: Vec<Vec<Polar>> = vec![Vec::new(); windows];
    for p in points {
        by_window[((p.az_deg / 360.0 * windows as f32) as usize).min(windows - 1)].push(*p);
    }
    let mut counts = Vec::new();
    let mut steps = Vec::new();
    let mut az = Vec::new();
    for w in &mut by_window {
        w.sort_by(|a, b| a.elev_deg.total_cmp(&b.elev_deg));
        let mut clusters = 0usize;
        let mut start = 0;
        for k in 1..=w.len() {
            if k == w.len() || w[k].elev_deg - w[k - 1].elev_deg > cfg.gap_deg {
                if k - start >= 2 {
                    clusters += 1;
                    az.clear();
                    az.extend(w[start..k].iter().map(|p| p.az_deg));
                    az.sort_by(f32::total_cmp);
                    steps.extend(az.windows(2).map(|d| d[1] - d[0]).filter(|&d| d > 1e-3));
                }
                start = k;
            }
        }
        if clusters > 0 {
            counts.push(clusters);
        }
    }
    if counts.is_empty() {
        return (0, 0.0);
    }
    counts.sort_unstable();
    let beams = counts[((counts.len() - 1) as f32 * 0.9).round() as usize];
    if steps.is_empty() {
        return (beams, 0.0);
    }
    steps.sort_by(f32::total_cmp);
    (beams, steps[steps.len() / 2])
}

impl Sensor {
    /// [`Self::fit_from_scans`] on one scan with the default [`AutoFitConfig`].
    pub fn fit_from_points(points: &[[f32; 4]]) -> Result<FittedSensor, RangeError> {
        Self::fit_from_scans(&[points], &AutoFitConfig::default())
    }

    /// Fit a sensor model (beam table, firings per revolution, range image) to scans of one sensor (x, y, z in
    /// its frame, any fourth value); how, and when it falls back to uniform rows, is in the module docs of
    /// `autofit`. Errors: [`RangeError::CannotFitSensor`] for too few points in range or no vertical spread.
    pub fn fit_from_scans(scans: &[&[[f32; 4]]], cfg: &AutoFitConfig) -> Result<FittedSensor, RangeError> {
        let mut all: Vec<(Polar, f32)> = Vec::new();
        // Where each scan's points start in `all` (the column count works scan by scan: the firings of several
        // scans interleave).
        let mut starts = Vec::with_capacity(scans.len() + 1);
        for scan in scans {
            starts.push(all.len());
            for p in *scan {
                let rxy = p[0].hypot(p[1]);
                let range = rxy.hypot(p[2]);
                if !(range.is_finite() && range >= cfg.min_range_m) {
                    continue;
                }
                let az = p[1].atan2(p[0]).to_degrees();
                let az_deg = if az < 0.0 { az + 360.0 } else { az };
                all.push((Polar { elev_deg: p[2].atan2(rxy).to_degrees(), az_deg }, range));
            }
        }
        let fail = |f| Err(RangeError::CannotFitSensor(f));
        if all.len() < cfg.min_points {
            return fail(FitFailure::TooFewPoints { have: all.len(), need: cfg.min_points });
        }
        let mut elev_all: Vec<f32> = all.iter().map(|(p, _)| p.elev_deg).collect();
        elev_all.sort_by(f32::total_cmp);
        let (top, bottom) = (quantile(&elev_all, 0.999), quantile(&elev_all, 0.001));
        if !(top - bottom >= cfg.min_fov_deg) {
            return fail(FitFailure::NoVerticalSpread {
                spread_deg: top - bottom,
                need_deg: cfg.min_fov_deg,
            });
        }
        // Rings band by band of range: a laser's offset from the sensor centre shifts its ring by offset / range,
        // so a ring is sharp among points at similar ranges. The farthest band gives the rings it has; each nearer
        // one adds those beyond the elevations covered so far (the lower beams that hit the ground near by).
        let mut rings: Vec<f32> = Vec::new();
        let (mut on_ring, mut histogrammed) = (0usize, 0usize);
        let far_m = cfg.ring_range_m.max(cfg.min_range_m);
        let bands =
            [(far_m, f32::INFINITY), (far_m / 2.0, far_m), (far_m / 4.0, far_m / 2.0), (0.0, far_m / 4.0)];
        for (near, far) in bands {
            let mut elev: Vec<f32> =
                all.iter().filter(|&&(_, r)| r >= near && r < far).map(|(p, _)| p.elev_deg).collect();
            if elev.len() < cfg.min_points / 4 {
                continue;
            }
            elev.sort_by(f32::total_cmp);
            let (band_rings, band_on) = ring_peaks(&elev, cfg);
            histogrammed += elev.len();
            on_ring += band_on;
            let (Some(&hi), Some(&lo)) = (rings.first(), rings.last()) else {
                rings = band_rings;
                continue;
            };
            let edge = |k: usize| if rings.len() > 1 { (rings[k] - rings[k + 1]).abs() } else { 1.0 };
            let (above, below) = (hi + 0.5 * edge(0), lo - 0.5 * edge(rings.len().saturating_sub(2)));
            let mut merged: Vec<f32> = band_rings.iter().copied().filter(|&e| e > above).collect();
            merged.extend_from_slice(&rings);
            merged.extend(band_rings.iter().copied().filter(|&e| e < below));
            rings = merged;
        }
        let mut ranges: Vec<f32> = all.iter().map(|&(_, r)| r).collect();
        ranges.sort_by(f32::total_cmp);
        let ring_share = on_ring as f32 / histogrammed.max(1) as f32;
        starts.push(all.len());
        let (mut beams, mut steps): (Vec<usize>, Vec<f32>) = starts
            .windows(2)
            .filter(|w| w[1] > w[0])
            .map(|w| columns(&all[w[0]..w[1]].iter().map(|&(p, _)| p).collect::<Vec<_>>(), cfg))
            .unzip();
        beams.sort_unstable();
        steps.retain(|&s| s > 0.0);
        steps.sort_by(f32::total_cmp);
        let beams_by_columns = beams.get(beams.len() / 2).copied().unwrap_or(0);
        let azimuth_step_deg = steps.get(steps.len() / 2).copied().unwrap_or(0.0);
        let per_scan = all.len() / scans.len().max(1);
        let firings_measured =
            if azimuth_step_deg > 0.0 { (360.0 / azimuth_step_deg).round() as u32 } else { 0 };

        let model = |elevations: Vec<f32>, firings: u32| {
            let firings = firings.max(1);
            let image_width = if firings as f32 * 1.05 >= 1024.0 {
                1024
            } else {
                1usize << (firings as f32 * 1.05).log2() as u32
            };
            Sensor {
                name: "auto",
                model: "fitted to the scans",
                elevations_deg: intern(elevations),
                firings_per_rev: firings,
                rotation_hz: 10.0,
                min_range_m: cfg.min_range_m,
                // The data sheets' 120 m, or farther where the scans reach farther.
                max_range_m: 120.0f32.max(1.25 * quantile(&ranges, 0.999)),
                image_width: image_width.max(64),
                source: "fitted to the scans by lodo_range::Sensor::fit_from_scans",
            }
        };
        // Does every scan fit the model's image?
        let fits = |s: &Sensor| -> Result<(), String> {
            let mut img = RangeImage::new(s.range_config()).map_err(|e| e.to_string())?;
            for scan in scans {
                let stats = img.project(scan).map_err(|e| e.to_string())?;
                img.check_fit(&stats).map_err(|e| e.to_string())?;
            }
            Ok(())
        };
        let fitted = |sensor, layout| FittedSensor {
            sensor,
            layout,
            rings_found: rings.len(),
            beams_by_columns,
            azimuth_step_deg,
            ring_share,
            points: all.len(),
            scans: scans.len(),
        };

        let why = if rings.len() < 2 {
            format!(
                "{} ring peak{} in the elevation histogram",
                rings.len(),
                if rings.len() == 1 { "" } else { "s" }
            )
        } else if ring_share < 0.6 {
            format!("only {:.0} % of the points lie near a ring peak (rings smeared)", 100.0 * ring_share)
        } else if (rings.len() as f32) < 0.8 * beams_by_columns as f32 {
            format!("{} ring peaks, but the azimuth windows count {beams_by_columns} beams", rings.len())
        } else {
            let firings = firings_measured.max((per_scan / rings.len()) as u32);
            let sensor = model(rings.clone(), firings);
            match fits(&sensor) {
                Ok(()) => return Ok(fitted(sensor, RowLayout::Rings)),
                Err(e) => format!("the scans do not fit the ring table ({e})"),
            }
        };
        // Uniform rows: as many as the columns count beams, at least 2, at most one row per ~firing of a column.
        let rows = beams_by_columns.max(rings.len()).clamp(2, cfg.max_rows);
        let virtual_beams: Vec<f32> =
            (0..rows).map(|k| top - (top - bottom) * k as f32 / (rows - 1) as f32).collect();
        let firings = firings_measured.max((per_scan / rows) as u32);
        let mut sensor = model(virtual_beams, firings);
        // Several rings may share a row: the density test expects the scans' own points per pixel.
        let cfg_img = sensor.range_config();
        let mut img = RangeImage::new(cfg_img)?;
        for scan in scans {
            let st = img.project(scan)?;
            if st.n_valid_pixels > 0 {
                let ppp =
                    (st.n_points - st.n_out_of_range - st.n_out_of_fov) as f32 / st.n_valid_pixels as f32;
                let need = (ppp / 1.2 * sensor.image_width as f32).ceil() as u32;
                sensor.firings_per_rev = sensor.firings_per_rev.max(need);
            }
        }
        Ok(fitted(sensor, RowLayout::Uniform { why }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic spinning LiDAR in a street: a wall 10–40 m away that varies smoothly with azimuth, 15 m high
    /// (sky above), the ground 1.8 m below, and clutter near the sensor.
    struct Synth {
        elevations_deg: Vec<f32>,
        firings: usize,
        /// Standard deviation of each point's elevation, degrees.
        noise_deg: f32,
        /// Per-beam vertical offset of the laser's origin, metres (near points appear higher).
        offsets_m: Vec<f32>,
        /// Share of returns lost at random.
        dropout: f32,
        /// A beam that returns 5 % of the time, and one that never does.
        weak: Option<usize>,
        dead: Option<usize>,
        /// Share of extra points at random directions 1–3 m away (the car, the operator).
        clutter: f32,
    }

    struct Rng(u64);
    impl Rng {
        fn uniform(&mut self) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }
        fn normal(&mut self) -> f32 {
            let (a, b) = (self.uniform().max(1e-7), self.uniform());
            (-2.0 * a.ln()).sqrt() * (std::f32::consts::TAU * b).cos()
        }
    }

    impl Synth {
        fn new(elevations_deg: &[f32], firings: usize) -> Self {
            let n = elevations_deg.len();
            Self {
                elevations_deg: elevations_deg.to_vec(),
                firings,
                noise_deg: 0.01,
                offsets_m: vec![0.0; n],
                dropout: 0.1,
                weak: Some(n / 3),
                dead: Some(n / 2 + 1),
                clutter: 0.01,
            }
        }

        fn scan(&self, seed: u64) -> Vec<[f32; 4]> {
            let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
            let mut pts = Vec::new();
            // Each scan fires at other azimuths (a real sensor's revolutions do not start at the same angle).
            let phase = (seed as f32 * 0.37).fract();
            for (b, &elev) in self.elevations_deg.iter().enumerate() {
                if self.dead == Some(b) {
                    continue;
                }
                let rate = if self.weak == Some(b) { 0.05 } else { 1.0 - self.dropout };
                for k in 0..self.firings {
                    if rng.uniform() >= rate {
                        continue;
                    }
                    let az = std::f32::consts::TAU * (k as f32 + phase) / self.firings as f32;
                    let e = (elev + self.noise_deg * rng.normal()).to_radians();
                    let wall_m = 25.0 + 10.0 * (3.0 * az).sin() + 5.0 * (7.0 * az).cos();
                    let vo = self.offsets_m[b];
                    let (rho, z) = if e < 0.0 && (vo + 1.8) / (-e).tan() < wall_m {
                        ((vo + 1.8) / (-e).tan(), -1.8)
                    } else {
                        (wall_m, vo + wall_m * e.tan())
                    };
                    if z > 15.0 {
                        continue;
                    }
                    pts.push([rho * az.cos(), rho * az.sin(), z, 0.5]);
                }
            }
            let n_clutter = (self.clutter * pts.len() as f32) as usize;
            for _ in 0..n_clutter {
                let (az, e, r) =
                    (rng.uniform() * std::f32::consts::TAU, rng.uniform() - 0.5, 1.0 + 2.0 * rng.uniform());
                pts.push([r * e.cos() * az.cos(), r * e.cos() * az.sin(), r * e.sin(), 0.1]);
            }
            pts
        }
    }

    fn fits_its_own_image(fitted: &FittedSensor, scan: &[[f32; 4]]) {
        let cfg = fitted.sensor.range_config();
        cfg.validate().expect("valid config");
        let mut img = RangeImage::new(cfg).expect("config");
        let stats = img.project(scan).expect("project");
        assert_eq!(img.check_fit(&stats), Ok(()), "{fitted}");
    }

    #[test]
    fn every_built_in_sensor_is_recovered_from_a_scan() {
        for s in Sensor::ALL {
            let synth = Synth::new(s.elevations_deg, s.firings_per_rev as usize);
            let scan = synth.scan(7);
            let fitted = Sensor::fit_from_points(&scan).expect("fit");
            assert_eq!(fitted.layout, RowLayout::Rings, "{s}: {fitted}");
            let want: Vec<f32> = s
                .elevations_deg
                .iter()
                .enumerate()
                .filter(|&(b, _)| synth.dead != Some(b))
                .map(|(_, &e)| e)
                .collect();
            let got = fitted.sensor.elevations_deg;
            assert_eq!(got.len(), want.len(), "{s}: {fitted}");
            let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(worst < 0.03, "{s}: worst elevation error {worst}°");
            let firings = fitted.sensor.firings_per_rev as f32;
            assert!((firings / s.firings_per_rev as f32 - 1.0).abs() < 0.02, "{s}: {firings} firings");
            assert_eq!(fitted.sensor.image_width, 1024, "{s}");
            assert_eq!(fitted.sensor.range_config().height, want.len());
            fits_its_own_image(&fitted, &scan);
            // Same beams as the data sheet's but for the dead one: the built-in is not "nearest" (fewer beams).
            assert!(fitted.nearest_built_in().is_none(), "{s}");
        }
    }

    #[test]
    fn a_full_table_names_its_built_in_and_is_stored_once() {
        let mut synth = Synth::new(Sensor::VLP32C.elevations_deg, 1800);
        synth.dead = None;
        let scan = synth.scan(3);
        let (a, b) =
            (Sensor::fit_from_points(&scan).expect("fit"), Sensor::fit_from_points(&scan).expect("fit"));
        assert_eq!(a.nearest_built_in().map(|(s, _)| s.name), Some("vlp32c"), "{a}");
        assert!(a.sensor.range_config().row_elevations_deg.is_some(), "non-uniform rings keep their table");
        assert!(std::ptr::eq(a.sensor.elevations_deg, b.sensor.elevations_deg));
        // Several scans fit together.
        let more = [scan.as_slice(), &synth.scan(4), &synth.scan(5)];
        let c = Sensor::fit_from_scans(&more, &AutoFitConfig::default()).expect("fit");
        assert_eq!((c.scans, c.sensor.beams(), &c.layout), (3, 32, &RowLayout::Rings));
        // Their firings interleave, but each scan's are counted apart.
        assert!(c.sensor.firings_per_rev.abs_diff(1800) < 36, "{c}");
    }

    #[test]
    fn a_wide_128_beam_sensor_gets_128_rows_over_90_degrees() {
        let table: Vec<f32> = (0..128).map(|k| 45.0 - 90.0 * k as f32 / 127.0).collect();
        let mut synth = Synth::new(&table, 1024);
        synth.dead = None;
        let scan = synth.scan(11);
        let fitted = Sensor::fit_from_points(&scan).expect("fit");
        assert_eq!(fitted.layout, RowLayout::Rings, "{fitted}");
        let cfg = fitted.sensor.range_config();
        assert_eq!((cfg.height, cfg.width), (128, 1024), "{fitted}");
        assert!(cfg.fov_up_deg > 45.0 && cfg.fov_down_deg < -45.0 && cfg.fov_up_deg < 45.5, "{fitted}");
        assert!(fitted.sensor.firings_per_rev.abs_diff(1024) <= 10, "{fitted}");
        fits_its_own_image(&fitted, &scan);
        // The built-in OS1-128 refuses that scan: most of it lies outside its ±21.2°.
        let mut img = RangeImage::new(Sensor::OS1_128.range_config()).expect("config");
        let stats = img.project(&scan).expect("project");
        assert!(matches!(img.check_fit(&stats), Err(RangeError::ScanDoesNotFit { .. })));
    }

    #[test]
    fn smeared_rings_fall_back_to_uniform_rows_over_the_field_of_view() {
        // 128 beams 0.35° apart, smeared into each other by lasers up to ±0.3 m off the centre (near points
        // appear higher), or by 0.12° of noise on every point.
        let table: Vec<f32> = (0..128).map(|k| 22.0 - 0.35 * k as f32).collect();
        for (offset_m, noise_deg) in [(0.3, 0.01), (0.0, 0.12)] {
            let mut synth = Synth::new(&table, 1024);
            synth.dead = None;
            synth.noise_deg = noise_deg;
            synth.offsets_m = (0..128).map(|b| offset_m * ((b * 37 % 17) as f32 / 8.0 - 1.0)).collect();
            let scan = synth.scan(5);
            let fitted = Sensor::fit_from_points(&scan).expect("fit");
            assert!(matches!(fitted.layout, RowLayout::Uniform { .. }), "{fitted}");
            let cfg = fitted.sensor.range_config();
            // The azimuth windows undercount beams that overlap there (~100 of the 128).
            assert!((90..=140).contains(&cfg.height), "{fitted}");
            assert!(cfg.row_elevations_deg.is_none());
            assert!(cfg.fov_up_deg > 22.0 && cfg.fov_down_deg < -22.45, "{fitted}");
            assert!(fitted.azimuth_step_deg > 0.0, "{fitted}");
            fits_its_own_image(&fitted, &scan);
            assert!(fitted.to_string().contains("rings not used"), "{fitted}");
        }
    }

    #[test]
    fn too_few_points_or_one_elevation_is_a_typed_error() {
        let synth = Synth::new(Sensor::VLP16.elevations_deg, 1800);
        let scan = synth.scan(1);
        match Sensor::fit_from_points(&scan[..1500]) {
            Err(RangeError::CannotFitSensor(FitFailure::TooFewPoints { have, need: 2000 })) => {
                assert!(have <= 1500)
            }
            other => panic!("expected too few points, got {other:?}"),
        }
        assert!(matches!(
            Sensor::fit_from_points(&[]),
            Err(RangeError::CannotFitSensor(FitFailure::TooFewPoints { have: 0, .. }))
        ));
        // A 2D scanner: every point at the sensor's height.
        let flat: Vec<[f32; 4]> = (0..5000)
            .map(|k| {
                let az = k as f32 * 0.01;
                [10.0 * az.cos(), 10.0 * az.sin(), 0.0, 0.0]
            })
            .collect();
        let err = Sensor::fit_from_points(&flat).expect_err("flat");
        assert!(matches!(err, RangeError::CannotFitSensor(FitFailure::NoVerticalSpread { .. })), "{err}");
        assert!(err.to_string().contains("2D scanner"), "{err}");
        // NaN and points inside the minimum range do not count.
        let mut junk = vec![[f32::NAN, 0.0, 0.0, 0.0]; 3000];
        junk.extend(vec![[0.1, 0.2, 0.3, 0.0]; 3000]);
        assert!(matches!(
            Sensor::fit_from_points(&junk),
            Err(RangeError::CannotFitSensor(FitFailure::TooFewPoints { have: 0, .. }))
        ));
    }
}
