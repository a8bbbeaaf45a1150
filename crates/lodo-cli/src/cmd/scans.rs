//! Where `lodo odometry` gets its scans (a KITTI sequence, or any folder / bag through `lodo-pointcloud`) and how
//! it writes the trajectory (KITTI or TUM format).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use lodo_kitti::{Scan, Sequence};
use lodo_pointcloud::ScanSource;
use nalgebra::Isometry3;

/// The frame period assumed when a source has no timestamps (KITTI's 10 Hz).
pub const DEFAULT_PERIOD_S: f64 = 0.1;

/// One scan as read: its finite points, how many were dropped, and each point's time where the source has one
/// (seconds after the scan's earliest point; `lodo_pointcloud::Cloud::point_times_s`).
#[derive(Debug, Default)]
pub struct ReadScan {
    /// `[x, y, z, intensity]`, the LiDAR frame.
    pub points: Vec<[f32; 4]>,
    /// Non-finite points dropped.
    pub dropped_non_finite: usize,
    /// Per-point times, one per point.
    pub point_times_s: Option<Vec<f32>>,
}

/// The scans of one run.
pub enum Scans {
    /// A KITTI-layout sequence (`--kitti DIR --sequence XX`): calibration, times and maybe ground truth.
    Kitti(Box<Sequence>),
    /// A folder of scan files or a bag (`--scans PATH [--topic NAME]`): no calibration, no ground truth.
    Source(ScanSource),
}

impl Scans {
    /// Open `--kitti DIR --sequence XX` or `--scans PATH [--topic NAME]` (clap makes sure one of them is given).
    pub fn open(
        kitti: Option<&Path>,
        sequence: Option<&str>,
        scans: Option<&Path>,
        topic: Option<&str>,
        correction: &super::KittiCorrection,
    ) -> Result<Self> {
        if topic.is_some() && scans.is_none() {
            anyhow::bail!("--topic is only used with --scans (a bag)");
        }
        if scans.is_some() && correction.kitti_vertical_correction_deg != 0.0 {
            anyhow::bail!("--kitti-vertical-correction-deg is only used with --kitti (KITTI sequences)");
        }
        match (kitti, sequence, scans) {
            (Some(root), Some(id), None) => Ok(Self::Kitti(Box::new(correction.open(root, id)?))),
            (None, None, Some(path)) => Ok(Self::Source(
                ScanSource::open(path, topic)
                    .with_context(|| format!("opening the scans {}", path.display()))?,
            )),
            _ => anyhow::bail!("give either --kitti DIR --sequence XX or --scans PATH"),
        }
    }

    /// A label for messages: the sequence id, or the folder / bag.
    pub fn label(&self) -> String {
        match self {
            Self::Kitti(seq) => seq.id().to_string(),
            Self::Source(src) => format!("{} ({})", src.path().display(), src.describe()),
        }
    }

    /// What the user should know about how the scans were read: a bag cut short, a bag folder without
    /// `metadata.yaml`.
    pub fn warnings(&self) -> Vec<String> {
        match self {
            Self::Kitti(_) => Vec::new(),
            Self::Source(src) => src.warnings(),
        }
    }

    /// A name for scan `index` in messages: its file, or the bag message.
    pub fn frame_name(&self, index: usize) -> String {
        match self {
            Self::Kitti(seq) => format!("sequence {} scan {index:06}", seq.id()),
            Self::Source(src) => src.frame_name(index),
        }
    }

    /// Number of scans.
    pub fn len(&self) -> usize {
        match self {
            Self::Kitti(seq) => seq.len(),
            Self::Source(src) => src.len(),
        }
    }

    /// Read scan `index` into `scan`.
    pub fn read_into(&self, index: usize, scan: &mut ReadScan) -> Result<()> {
        match self {
            Self::Kitti(seq) => {
                let mut kitti = Scan { points: std::mem::take(&mut scan.points), dropped_non_finite: 0 };
                seq.scan_into(index, &mut kitti)?;
                (scan.points, scan.dropped_non_finite, scan.point_times_s) =
                    (kitti.points, kitti.dropped_non_finite, None);
                Ok(())
            }
            Self::Source(src) => {
                let cloud = src.read(index)?;
                scan.points = cloud.points;
                scan.dropped_non_finite = cloud.dropped_non_finite;
                scan.point_times_s = cloud.point_times_s;
                Ok(())
            }
        }
    }

    /// Call `f(i, scan)` for the scans `indices[0]`, `indices[1]`, … in order (`i` counts the calls), each read on a
    /// reader thread while `f` works on the one before (one scan ahead; the buffers go back to the reader).
    /// Returns the seconds the reader spent reading. The first error, the reader's or `f`'s, stops both and is
    /// returned.
    pub fn for_each_read_ahead(
        &self,
        indices: &[usize],
        mut f: impl FnMut(usize, &ReadScan) -> Result<()>,
    ) -> Result<f64> {
        let frames = indices.len();
        use std::sync::mpsc;
        std::thread::scope(|s| {
            let (full_tx, full_rx) = mpsc::sync_channel::<Result<(ReadScan, f64)>>(1);
            let (empty_tx, empty_rx) = mpsc::channel::<ReadScan>();
            s.spawn(move || {
                for &index in indices {
                    let mut scan = empty_rx.try_recv().unwrap_or_default();
                    let started = std::time::Instant::now();
                    let read =
                        self.read_into(index, &mut scan).map(|()| (scan, started.elapsed().as_secs_f64()));
                    let failed = read.is_err();
                    // A closed channel means the caller stopped: nothing more to read.
                    if full_tx.send(read).is_err() || failed {
                        break;
                    }
                }
            });
            let mut read_s = 0.0;
            for i in 0..frames {
                let (scan, took_s) = full_rx.recv().context("the scan reader stopped")??;
                read_s += took_s;
                f(i, &scan)?;
                // The reader is gone only after an error of its own, which the next recv reports.
                let _ = empty_tx.send(scan);
            }
            Ok(read_s)
        })
    }

    /// Ground-truth LiDAR-frame poses (KITTI sequences with `poses/XX.txt` only).
    pub fn lidar_poses(&self) -> Option<Vec<Isometry3<f64>>> {
        match self {
            Self::Kitti(seq) => seq.lidar_poses(),
            Self::Source(_) => None,
        }
    }

    /// Timestamps of the scans in seconds, where the source has them (`times.txt`, bag messages).
    pub fn stamps_s(&self) -> Option<&[f64]> {
        match self {
            Self::Kitti(seq) => seq.times_s(),
            Self::Source(src) => src.stamps_s(),
        }
    }

    /// The trajectory in the frame it is written in: the KITTI camera frame when there is a calibration
    /// (`cam0_from_cam_i`, what the devkit and evo read beside KITTI ground truth), else the sensor (LiDAR) frame
    /// of the first scan as estimated (`lidar0_from_lidar_i`).
    pub fn output_poses(&self, world_from_lidar: &[Isometry3<f64>]) -> (Vec<Isometry3<f64>>, &'static str) {
        match self {
            Self::Kitti(seq) => (
                lodo_kitti::cam_poses_from_lidar(world_from_lidar, &seq.calibration().cam_from_lidar),
                "KITTI camera frame of scan 0",
            ),
            Self::Source(_) => (world_from_lidar.to_vec(), "LiDAR frame of scan 0 (no calibration)"),
        }
    }
}

/// Trajectory file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum TrajectoryFormat {
    /// KITTI pose file: 12 numbers per line, the 3×4 pose row-major.
    #[default]
    Kitti,
    /// TUM RGB-D format: `t x y z qx qy qz qw` per line (t in seconds).
    Tum,
}

/// One pose as a TUM line (no newline): `t x y z qx qy qz qw`.
pub fn format_tum_line(stamp_s: f64, pose: &Isometry3<f64>) -> String {
    let t = pose.translation.vector;
    let q = pose.rotation.as_ref().coords; // [x, y, z, w]
    format!(
        "{stamp_s:.9} {:.9e} {:.9e} {:.9e} {:.9e} {:.9e} {:.9e} {:.9e}",
        t.x, t.y, t.z, q.x, q.y, q.z, q.w
    )
}

/// Write `poses` as `format` to `out`, atomically (a temp name, then renamed), creating its folder. TUM needs a
/// time per pose: `stamps_s` when given, else `DEFAULT_PERIOD_S` × frame index (the returned note says so).
pub fn write_trajectory(
    out: &Path,
    format: TrajectoryFormat,
    poses: &[Isometry3<f64>],
    stamps_s: Option<&[f64]>,
) -> Result<Option<String>> {
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    let mut note = None;
    match format {
        TrajectoryFormat::Kitti => {
            lodo_kitti::write_poses(out, poses).with_context(|| format!("writing {}", out.display()))?
        }
        TrajectoryFormat::Tum => {
            let stamps: Vec<f64> = match stamps_s {
                Some(s) if s.len() >= poses.len() => s[..poses.len()].to_vec(),
                _ => {
                    note = Some(format!(
                        "the scans have no timestamps: TUM times are {DEFAULT_PERIOD_S} s × frame index"
                    ));
                    (0..poses.len()).map(|i| i as f64 * DEFAULT_PERIOD_S).collect()
                }
            };
            let mut text = String::new();
            for (t, p) in stamps.iter().zip(poses) {
                text.push_str(&format_tum_line(*t, p));
                text.push('\n');
            }
            lodo_kitti::write_atomic(out, text.as_bytes())
                .with_context(|| format!("writing {}", out.display()))?
        }
    }
    Ok(note)
}

/// `PathBuf` helper for error messages of options that need a KITTI dataset.
pub fn needs_kitti(
    flag: &str,
    kitti: Option<&PathBuf>,
    sequence: Option<&String>,
) -> Result<(PathBuf, String)> {
    match (kitti, sequence) {
        (Some(k), Some(s)) => Ok((k.clone(), s.clone())),
        _ => anyhow::bail!("{flag} needs a KITTI dataset (--kitti DIR --sequence XX), not --scans"),
    }
}
