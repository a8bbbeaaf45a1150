//! `lodo odometry --rerun run.rrd`: a recording of the run for the [Rerun](https://rerun.io) viewer
//! (`rerun run.rrd`), built with the `rerun` cargo feature (off by default: the SDK is a large dependency).
//!
//! What it holds, every entity in the LiDAR frame of the first scan (x forward, y left, z up; docs/viewer.md):
//! - `world/lidar`: the sensor's pose per scan (with axes) and, under it, `world/lidar/scan`: the scan, thinned
//!   to at most `--rerun-scan-points` points, coloured by height;
//! - `world/mkps`: the pair's matched keypoint pairs (MKPs) as segments from the keypoint in the earlier scan to
//!   its match in the later one, both drawn at the earlier scan's pose (so a segment shows how far the match
//!   moved in the sensor's view), green where the pair's estimated motion carries the one onto the other
//!   (within 0.3 m), red where not; only for methods that make MKPs (for the hybrid, the pairs it computed them
//!   for);
//! - `world/trajectory/estimate` and, with ground truth, `world/trajectory/ground_truth`;
//! - `world/map`: the map of `--map-voxel-m` voxels, as `--map-out` writes it;
//! - `world/events/fell_back` and `world/events/recovered`: where a pair had no estimate (constant velocity
//!   stood in) or was recovered from a doubtful first estimate, labelled with the pair; the same as lines of
//!   `log` (a text log);
//! - `plots/error/*` (per-pair error against ground truth, cm and degrees), `plots/motion/translation_m`
//!   (the estimated motion) and `plots/mkps` (MKPs per pair).
//!
//! Timelines: `frame` (the kept scan's index) and `time` (seconds since the first scan). The recording is
//! written to `PATH.partial` and renamed to `PATH` when the run is complete, so a run that stops on an error
//! leaves `PATH.partial`: the recording up to the error.

// Without the feature only the checks and the error are used; the helpers stay compiled and tested.
#![cfg_attr(not(feature = "rerun"), allow(dead_code))]

use std::path::{Path, PathBuf};

use anyhow::Result;
use nalgebra::{Isometry3, Point3};

/// Default of `--rerun-scan-points`: enough to see the scene, small enough for a long drive (about 130 KB per
/// scan in the recording).
pub const DEFAULT_SCAN_POINTS: usize = 8_192;

/// An MKP counts as carried onto its match by the pair's motion within this distance (RANSAC's default inlier
/// threshold), metres.
pub const MKP_FIT_M: f32 = 0.3;

/// What happened to a pair, for the recording.
pub struct PairEvent<'a> {
    /// The kept scans' indices `(earlier, later)`.
    pub frames: (usize, usize),
    /// The pair's motion (`next_from_prev`).
    pub next_from_prev: &'a Isometry3<f64>,
    /// The earlier scan's pose.
    pub world_from_prev: &'a Isometry3<f64>,
    /// The pair's MKP rows, where the method made them.
    pub mkps: Option<&'a [[f32; 6]]>,
    /// `Some(why)` when the pair had no estimate and constant velocity stood in.
    pub fell_back: Option<&'a str>,
    /// A doubtful first estimate was replaced by a guess-free alternative.
    pub recovered: bool,
    /// The error against ground truth (metres, radians), where there is ground truth.
    pub error: Option<(f64, f64)>,
}

/// The recording's file names: where it is written while the run goes on, and where it ends up.
fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    path.with_file_name(name)
}

/// Check `--rerun PATH` before the run starts: an `.rrd` file in a folder that exists or can be made.
pub fn check_path(path: &Path) -> Result<()> {
    if path.extension().and_then(|e| e.to_str()) != Some("rrd") {
        anyhow::bail!("--rerun {}: name the recording with the .rrd extension", path.display());
    }
    Ok(())
}

#[cfg(feature = "rerun")]
pub use imp::Recording;

/// Without the `rerun` feature there is no recording: [`Recording::create`] says how to get one.
#[cfg(not(feature = "rerun"))]
pub enum Recording {}

#[cfg(not(feature = "rerun"))]
impl Recording {
    /// Always an error: this build has no Rerun SDK.
    pub fn create(path: &Path, _scan_points: usize) -> Result<Self> {
        anyhow::bail!(
            "--rerun {}: this lodo was built without the viewer; build it with the `rerun` feature (`cargo install \
             --path crates/lodo-cli --features rerun`, or `cargo run --release -p lodo-cli --features rerun -- \
             odometry …`; docs/viewer.md)",
            path.display()
        )
    }
    /// Never called: there is no recording without the feature.
    pub fn scan(&mut self, _: usize, _: f64, _: &[[f32; 4]], _: &Isometry3<f64>) -> Result<()> {
        match *self {}
    }
    /// Never called: there is no recording without the feature.
    pub fn pair(&mut self, _: &PairEvent<'_>) -> Result<()> {
        match *self {}
    }
    /// Never called: there is no recording without the feature.
    pub fn finish(
        self,
        _: &[[f32; 4]],
        _: &[Isometry3<f64>],
        _: Option<&[Isometry3<f64>]>,
    ) -> Result<PathBuf> {
        match self {}
    }
}

/// Every `stride`-th point, with a stride that keeps at most `max` points.
fn thinned(points: &[[f32; 4]], max: usize) -> impl Iterator<Item = &[f32; 4]> {
    let stride = points.len().div_ceil(max.max(1)).max(1);
    points.iter().step_by(stride)
}

/// A colour ramp over height (blue low, through green, to red high) for `z_m` between `lo_m` and `hi_m`.
fn height_rgb(z_m: f32, lo_m: f32, hi_m: f32) -> [u8; 3] {
    let t = ((z_m - lo_m) / (hi_m - lo_m)).clamp(0.0, 1.0);
    let (r, g, b) = if t < 0.5 { (0.0, 2.0 * t, 1.0 - 2.0 * t) } else { (2.0 * t - 1.0, 2.0 - 2.0 * t, 0.0) };
    [r, g, b].map(|c| (40.0 + 215.0 * c) as u8)
}

/// The MKP segments of a pair in the world frame (both ends at the earlier scan's pose) and whether the pair's
/// motion carries each keypoint onto its match within [`MKP_FIT_M`].
fn mkp_segments(
    rows: &[[f32; 6]],
    world_from_prev: &Isometry3<f64>,
    next_from_prev: &Isometry3<f64>,
) -> Vec<([[f32; 3]; 2], bool)> {
    let world = |x: f32, y: f32, z: f32| {
        let p = world_from_prev * Point3::new(f64::from(x), f64::from(y), f64::from(z));
        [p.x as f32, p.y as f32, p.z as f32]
    };
    rows.iter()
        .map(|r| {
            let fits = lodo_mkp::residual_m(r, next_from_prev) < MKP_FIT_M;
            ([world(r[0], r[1], r[2]), world(r[3], r[4], r[5])], fits)
        })
        .collect()
}

#[cfg(feature = "rerun")]
mod imp {
    use std::path::{Path, PathBuf};

    use anyhow::{Context, Result};
    use nalgebra::Isometry3;
    use re_sdk::blueprint::components::{PanelState, PlayState};
    use re_sdk::blueprint::{
        Blueprint, BlueprintPanel, Horizontal, SelectionPanel, Spatial3DView, TextLogView, TimePanel,
        TimeSeriesView, Vertical,
    };
    use re_sdk::{RecordingStream, RecordingStreamBuilder};
    use re_sdk_types::archetypes::{
        Clear, LineStrips3D, Points3D, Scalars, TextLog, Transform3D, TransformAxes3D, ViewCoordinates,
    };
    use re_sdk_types::components::{Color, TextLogLevel};
    use re_sdk_types::datatypes::Quaternion;

    use super::{PairEvent, height_rgb, mkp_segments, partial_path, thinned};

    /// Heights the colour ramp spans, metres in the LiDAR frame (the ground about 1.7 m below a car's sensor).
    const HEIGHT_RANGE_M: (f32, f32) = (-2.5, 3.0);

    /// A run being recorded.
    pub struct Recording {
        stream: RecordingStream,
        partial: PathBuf,
        path: PathBuf,
        scan_points: usize,
        first_stamp_s: Option<f64>,
        fell_back: Vec<([f32; 3], String)>,
        recovered: Vec<([f32; 3], String)>,
    }

    fn xyz(p: &Isometry3<f64>) -> [f32; 3] {
        let t = p.translation.vector;
        [t.x as f32, t.y as f32, t.z as f32]
    }

    fn transform(p: &Isometry3<f64>) -> Transform3D {
        let q = p.rotation.quaternion();
        Transform3D::from_translation_rotation(
            xyz(p),
            Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
        )
    }

    fn height_colours<'a>(points: impl Iterator<Item = &'a [f32; 4]>) -> Vec<Color> {
        points
            .map(|p| {
                let [r, g, b] = height_rgb(p[2], HEIGHT_RANGE_M.0, HEIGHT_RANGE_M.1);
                Color::from_rgb(r, g, b)
            })
            .collect()
    }

    /// The layout the viewer opens with: the 3D scene on the left; the plots and the events on the right; the
    /// side panels and the timeline collapsed (one click opens them), at the last scan of the `frame` timeline.
    fn blueprint() -> Blueprint {
        Blueprint::new(
            Horizontal::new([
                Spatial3DView::new("run").with_origin("world").into(),
                Vertical::new([
                    TimeSeriesView::new("error against ground truth")
                        .with_contents(["/plots/error/**"])
                        .into(),
                    TimeSeriesView::new("motion per pair").with_contents(["/plots/motion/**"]).into(),
                    TimeSeriesView::new("MKPs per pair").with_contents(["/plots/mkps"]).into(),
                    TextLogView::new("events").with_origin("log").into(),
                ])
                .into(),
            ])
            .with_column_shares([3.0, 1.0]),
        )
        .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
        .with_time_panel(
            TimePanel::new()
                .with_state(PanelState::Collapsed)
                .with_timeline("frame")
                .with_play_state(PlayState::Following),
        )
    }

    impl Recording {
        /// Start recording to `path` (written as `path.partial` until [`Self::finish`]).
        pub fn create(path: &Path, scan_points: usize) -> Result<Self> {
            if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
            }
            let partial = partial_path(path);
            // `enabled(true)`: the recording was asked for, whatever the RERUN environment variable says.
            let stream = RecordingStreamBuilder::new("lodo")
                .enabled(true)
                .with_blueprint(blueprint())
                .save(&partial)
                .with_context(|| format!("starting the recording {}", partial.display()))?;
            stream.set_log_time_enabled(false);
            stream.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())?;
            stream.log_static("world/lidar", &TransformAxes3D::new(1.0))?;
            Ok(Self {
                stream,
                partial,
                path: path.to_path_buf(),
                scan_points,
                first_stamp_s: None,
                fell_back: Vec::new(),
                recovered: Vec::new(),
            })
        }

        /// Scan `frame` (kept index), taken at `stamp_s`, at its estimated pose.
        pub fn scan(
            &mut self,
            frame: usize,
            stamp_s: f64,
            points: &[[f32; 4]],
            world_from_lidar: &Isometry3<f64>,
        ) -> Result<()> {
            let s = &self.stream;
            s.set_time_sequence("frame", i64::try_from(frame).unwrap_or(i64::MAX));
            let t0 = *self.first_stamp_s.get_or_insert(stamp_s);
            s.set_duration_secs("time", stamp_s - t0);
            s.log("world/lidar", &transform(world_from_lidar))?;
            let positions = thinned(points, self.scan_points).map(|p| [p[0], p[1], p[2]]);
            s.log(
                "world/lidar/scan",
                &Points3D::new(positions)
                    .with_colors(height_colours(thinned(points, self.scan_points)))
                    .with_radii([0.04]),
            )?;
            Ok(())
        }

        /// What the method made of the pair ending at the scan logged last.
        pub fn pair(&mut self, pair: &PairEvent<'_>) -> Result<()> {
            let s = &self.stream;
            let label = format!("{}-{}", pair.frames.0, pair.frames.1);
            let at = xyz(pair.world_from_prev);
            match pair.mkps {
                Some(rows) => {
                    let segments = mkp_segments(rows, pair.world_from_prev, pair.next_from_prev);
                    let colours = segments.iter().map(|(_, fits)| {
                        if *fits { Color::from_rgb(60, 200, 90) } else { Color::from_rgb(230, 60, 50) }
                    });
                    s.log(
                        "world/mkps",
                        &LineStrips3D::new(segments.iter().map(|(ends, _)| ends.to_vec()))
                            .with_colors(colours.collect::<Vec<_>>())
                            .with_radii([0.03]),
                    )?;
                    s.log("plots/mkps", &Scalars::single(rows.len() as f64))?;
                }
                None => s.log("world/mkps", &Clear::flat())?,
            }
            s.log(
                "plots/motion/translation_m",
                &Scalars::single(pair.next_from_prev.translation.vector.norm()),
            )?;
            if let Some((t_m, r_rad)) = pair.error {
                s.log("plots/error/translation_cm", &Scalars::single(t_m * 100.0))?;
                s.log("plots/error/rotation_deg", &Scalars::single(r_rad.to_degrees()))?;
            }
            if let Some(why) = pair.fell_back {
                s.log(
                    "log",
                    &TextLog::new(format!("pair {label}: no estimate ({why}); constant velocity"))
                        .with_level(TextLogLevel::WARN),
                )?;
                self.fell_back.push((at, label));
            } else if pair.recovered {
                s.log(
                    "log",
                    &TextLog::new(format!(
                        "pair {label}: doubtful first estimate; a guess-free alternative fitted clearly better"
                    ))
                    .with_level(TextLogLevel::INFO),
                )?;
                self.recovered.push((at, label));
            }
            Ok(())
        }

        /// Log the map, the trajectories and the events, close the file and give it its name.
        pub fn finish(
            self,
            map: &[[f32; 4]],
            world_from_lidar: &[Isometry3<f64>],
            ground_truth: Option<&[Isometry3<f64>]>,
        ) -> Result<PathBuf> {
            let s = &self.stream;
            s.log_static(
                "world/map",
                &Points3D::new(map.iter().map(|p| [p[0], p[1], p[2]]))
                    .with_colors(height_colours(map.iter()))
                    .with_radii([0.05]),
            )?;
            let strip = |poses: &[Isometry3<f64>]| vec![poses.iter().map(xyz).collect::<Vec<_>>()];
            s.log_static(
                "world/trajectory/estimate",
                &LineStrips3D::new(strip(world_from_lidar))
                    .with_colors([Color::from_rgb(70, 140, 255)])
                    .with_radii([0.12]),
            )?;
            if let Some(gt) = ground_truth {
                s.log_static(
                    "world/trajectory/ground_truth",
                    &LineStrips3D::new(strip(gt))
                        .with_colors([Color::from_rgb(230, 230, 230)])
                        .with_radii([0.08]),
                )?;
            }
            for (entity, events, rgb) in [
                ("world/events/fell_back", &self.fell_back, (230, 60, 50)),
                ("world/events/recovered", &self.recovered, (255, 170, 0)),
            ] {
                if events.is_empty() {
                    continue;
                }
                s.log_static(
                    entity,
                    &Points3D::new(events.iter().map(|(at, _)| *at))
                        .with_labels(events.iter().map(|(_, label)| label.as_str()))
                        .with_colors([Color::from_rgb(rgb.0, rgb.1, rgb.2)])
                        .with_radii([0.6]),
                )?;
            }
            s.flush_blocking()
                .with_context(|| format!("writing the recording {}", self.partial.display()))?;
            let Self { stream, partial, path, .. } = self;
            // Dropping the last handle closes the file sink, which writes the file's footer.
            drop(stream);
            std::fs::rename(&partial, &path)
                .with_context(|| format!("renaming {} to {}", partial.display(), path.display()))?;
            Ok(path)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn thinning_keeps_at_most_the_asked_number_of_points() {
        let points: Vec<[f32; 4]> = (0..10_001).map(|i| [i as f32, 0.0, 0.0, 0.0]).collect();
        assert_eq!(thinned(&points, 1000).count(), 910, "stride 11");
        assert_eq!(thinned(&points, 20_000).count(), 10_001);
        assert_eq!(thinned(&[], 10).count(), 0);
    }

    #[test]
    fn an_mkp_fits_when_the_motion_carries_it_onto_its_match() {
        // The sensor moves 1 m forward: a wall point 10 m ahead is 9 m ahead in the next scan.
        let next_from_prev =
            Isometry3::from_parts(Translation3::new(-1.0, 0.0, 0.0), UnitQuaternion::identity());
        let world_from_prev =
            Isometry3::from_parts(Translation3::new(5.0, 0.0, 0.0), UnitQuaternion::identity());
        let rows = [[10.0, 0.0, 0.0, 9.0, 0.0, 0.0], [10.0, 0.0, 0.0, 10.0, 2.0, 0.0]];
        let segments = mkp_segments(&rows, &world_from_prev, &next_from_prev);
        assert_eq!(segments[0], ([[15.0, 0.0, 0.0], [14.0, 0.0, 0.0]], true));
        assert!(!segments[1].1, "a match 2.2 m off the motion does not fit");
    }

    #[test]
    fn the_height_ramp_runs_from_blue_to_red() {
        assert_eq!(height_rgb(-10.0, -2.0, 2.0), [40, 40, 255]);
        assert_eq!(height_rgb(10.0, -2.0, 2.0), [255, 40, 40]);
        assert_eq!(height_rgb(0.0, -2.0, 2.0), [40, 255, 40]);
    }

    #[test]
    fn the_recording_is_written_beside_its_name_until_complete() {
        assert_eq!(partial_path(Path::new("out/run.rrd")), Path::new("out/run.rrd.partial"));
        assert!(check_path(Path::new("run.rrd")).is_ok());
        assert!(check_path(Path::new("run.ply")).is_err());
    }
}
