//! A recording of a lodo odometry run for the [Rerun](https://rerun.io) viewer (`rerun run.rrd`): what `lodo
//! odometry --rerun run.rrd` writes (docs/viewer.md).
//!
//! What it holds, every entity in the LiDAR frame of the first scan (x forward, y left, z up):
//! - `world/lidar`: the sensor's pose per scan (with axes) and, under it, `world/lidar/scan`: the scan, thinned
//!   to at most the asked number of points, coloured by height;
//! - `world/mkps`: the pair's matched keypoint pairs (MKPs) as segments ([`MkpSegment`]: from the keypoint in the
//!   earlier scan to its match in the later one, both drawn at the earlier scan's pose, so a segment shows how
//!   far the match moved in the sensor's view), green where the pair's motion fits them, red where not;
//! - `world/trajectory/estimate` and, with ground truth, `world/trajectory/ground_truth`;
//! - `world/map`: the map, written once at the end;
//! - `world/events/fell_back` and `world/events/recovered`: where a pair had no estimate (constant velocity
//!   stood in) or was recovered from a doubtful first estimate, labelled with the pair; the same as lines of
//!   `log` (a text log);
//! - `plots/error/*` (per-pair error against ground truth, cm and degrees), `plots/motion/translation_m` and
//!   `plots/mkps` (MKPs per pair).
//!
//! Timelines: `frame` (the kept scan's index) and `time` (seconds since the first scan). The recording is
//! written to `PATH.partial` and renamed to `PATH` by [`Recording::finish`], so a run that stops on an error
//! leaves `PATH.partial`: the recording up to the error.
//!
//! The Rerun SDK (`re_sdk` and `re_sdk_types`, without the `rerun` crate's catalog client and TLS stack) is
//! behind the `sdk` feature, off by default: without it [`Recording::create`] is [`RerunError::NotBuilt`]. This
//! crate must not depend on OpenCV, libtorch or any lodo crate: CI checks the feature on the SDK's tree alone.

// Without the SDK only the types and the error are used; the helpers stay compiled and tested.
#![cfg_attr(not(feature = "sdk"), allow(dead_code))]

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3};

/// What can go wrong while recording.
#[derive(Debug, thiserror::Error)]
pub enum RerunError {
    /// This build has no SDK.
    #[error(
        "{path}: this lodo was built without the viewer; build it with the `rerun` feature (`cargo install --path \
         crates/lodo-cli --features rerun`, or `cargo run --release -p lodo-cli --features rerun -- odometry …`; \
         docs/viewer.md)"
    )]
    NotBuilt {
        /// The recording asked for.
        path: PathBuf,
    },
    /// A file or folder could not be made, written or renamed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The SDK could not start or finish the recording.
    #[error("{path}: the Rerun SDK: {message}")]
    Sdk {
        /// The recording's file.
        path: PathBuf,
        /// The SDK's message.
        message: String,
    },
    /// The SDK refused something logged.
    #[error("logging to the recording: {0}")]
    Log(String),
}

/// An MKP of a pair, drawn: its two ends in the world frame, and whether the pair's motion fits it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MkpSegment {
    /// The keypoint in the earlier scan, then its match in the later one, both at the earlier scan's pose.
    pub ends: [[f32; 3]; 2],
    /// The pair's motion carries the one onto the other (within the caller's threshold).
    pub fits: bool,
}

/// The segments of a pair's MKP rows (`[x, y, z]` in the earlier scan's frame, then in the later's, metres),
/// both ends at the earlier scan's pose `world_from_prev`; `fits` says whether the pair's motion fits a row.
pub fn mkp_segments(
    rows: &[[f32; 6]],
    world_from_prev: &Isometry3<f64>,
    fits: impl Fn(&[f32; 6]) -> bool,
) -> Vec<MkpSegment> {
    let world = |x: f32, y: f32, z: f32| {
        let p = world_from_prev * Point3::new(f64::from(x), f64::from(y), f64::from(z));
        [p.x as f32, p.y as f32, p.z as f32]
    };
    rows.iter()
        .map(|r| MkpSegment { ends: [world(r[0], r[1], r[2]), world(r[3], r[4], r[5])], fits: fits(r) })
        .collect()
}

/// What happened to a pair, for the recording.
pub struct PairEvent<'a> {
    /// The kept scans' indices `(earlier, later)`.
    pub frames: (usize, usize),
    /// The pair's motion (`next_from_prev`).
    pub next_from_prev: &'a Isometry3<f64>,
    /// The earlier scan's pose.
    pub world_from_prev: &'a Isometry3<f64>,
    /// The pair's MKPs, drawn ([`mkp_segments`]), where the method made them.
    pub mkps: Option<&'a [MkpSegment]>,
    /// `Some(why)` when the pair had no estimate and constant velocity stood in.
    pub fell_back: Option<&'a str>,
    /// A doubtful first estimate was replaced by a guess-free alternative.
    pub recovered: bool,
    /// The error against ground truth (metres, radians), where there is ground truth.
    pub error: Option<(f64, f64)>,
}

/// Where the recording is written while the run goes on: `PATH.partial`.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    path.with_file_name(name)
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

#[cfg(feature = "sdk")]
pub use imp::Recording;

/// Without the `sdk` feature there is no recording: [`Recording::create`] says how to get one.
#[cfg(not(feature = "sdk"))]
pub enum Recording {}

#[cfg(not(feature = "sdk"))]
impl Recording {
    /// Always [`RerunError::NotBuilt`]: this build has no SDK.
    pub fn create(path: &Path, _scan_points: usize) -> Result<Self, RerunError> {
        Err(RerunError::NotBuilt { path: path.to_path_buf() })
    }
    /// Never called: there is no recording without the SDK.
    pub fn scan(&mut self, _: usize, _: f64, _: &[[f32; 4]], _: &Isometry3<f64>) -> Result<(), RerunError> {
        match *self {}
    }
    /// Never called: there is no recording without the SDK.
    pub fn pair(&mut self, _: &PairEvent<'_>) -> Result<(), RerunError> {
        match *self {}
    }
    /// Never called: there is no recording without the SDK.
    pub fn finish(
        self,
        _: &[[f32; 4]],
        _: &[Isometry3<f64>],
        _: Option<&[Isometry3<f64>]>,
    ) -> Result<PathBuf, RerunError> {
        match self {}
    }
}

#[cfg(feature = "sdk")]
mod imp {
    use std::path::{Path, PathBuf};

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

    use super::{PairEvent, RerunError, height_rgb, partial_path, thinned};

    type Result<T> = std::result::Result<T, RerunError>;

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

    impl From<re_sdk::RecordingStreamError> for RerunError {
        fn from(e: re_sdk::RecordingStreamError) -> Self {
            Self::Log(e.to_string())
        }
    }

    impl Recording {
        /// Start recording to `path` (written as `path.partial` until [`Self::finish`]).
        pub fn create(path: &Path, scan_points: usize) -> Result<Self> {
            if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent)
                    .map_err(|source| RerunError::Io { path: parent.to_path_buf(), source })?;
            }
            let partial = partial_path(path);
            // `enabled(true)`: the recording was asked for, whatever the RERUN environment variable says.
            let stream = RecordingStreamBuilder::new("lodo")
                .enabled(true)
                .with_blueprint(blueprint())
                .save(&partial)
                .map_err(|e| RerunError::Sdk { path: partial.clone(), message: e.to_string() })?;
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
                Some(segments) => {
                    let colours = segments.iter().map(|m| {
                        if m.fits { Color::from_rgb(60, 200, 90) } else { Color::from_rgb(230, 60, 50) }
                    });
                    s.log(
                        "world/mkps",
                        &LineStrips3D::new(segments.iter().map(|m| m.ends.to_vec()))
                            .with_colors(colours.collect::<Vec<_>>())
                            .with_radii([0.03]),
                    )?;
                    s.log("plots/mkps", &Scalars::single(segments.len() as f64))?;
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
                .map_err(|e| RerunError::Sdk { path: self.partial.clone(), message: e.to_string() })?;
            let Self { stream, partial, path, .. } = self;
            // Dropping the last handle closes the file sink, which writes the file's footer.
            drop(stream);
            std::fs::rename(&partial, &path)
                .map_err(|source| RerunError::Io { path: path.clone(), source })?;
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
    fn mkp_segments_are_drawn_at_the_earlier_scans_pose() {
        // lodo-cli's viewer tests the fit with a real motion; here only the ends and that `fits` is the caller's.
        let world_from_prev =
            Isometry3::from_parts(Translation3::new(5.0, 0.0, 0.0), UnitQuaternion::identity());
        let segments = mkp_segments(&[[10.0, 0.0, 0.0, 9.0, 1.0, 0.0]], &world_from_prev, |r| r[4] > 0.5);
        assert_eq!(segments, [MkpSegment { ends: [[15.0, 0.0, 0.0], [14.0, 1.0, 0.0]], fits: true }]);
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
    }

    #[cfg(not(feature = "sdk"))]
    #[test]
    fn without_the_sdk_there_is_no_recording() {
        let err =
            Recording::create(Path::new("run.rrd"), 100).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains("--features rerun"), "{err}");
    }
}
