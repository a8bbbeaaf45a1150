use std::path::{Path, PathBuf};

use nalgebra::Isometry3;

use crate::calib::{Calibration, read_calibration};
use crate::poses::{lidar_poses_from_cam, read_poses};
use crate::scan::{Scan, read_labels, read_scan, read_scan_into};
use crate::{KittiError, Result};

/// One sequence of a KITTI-layout dataset, opened and checked but not loaded: scans are read on demand, so a
/// 4541-frame sequence costs only its file list and poses in memory.
#[derive(Debug, Clone)]
pub struct Sequence {
    id: String,
    dir: PathBuf,
    scan_paths: Vec<PathBuf>,
    calibration: Calibration,
    times_s: Option<Vec<f64>>,
    poses_path: Option<PathBuf>,
    cam_poses: Option<Vec<Isometry3<f64>>>,
    /// Elevation correction applied to every scan read, radians (0: none).
    vertical_correction_rad: f64,
}

/// The sequence ids (folder names under `ROOT/sequences`) of a dataset, sorted.
pub fn list_sequences(root: &Path) -> Result<Vec<String>> {
    let dir = root.join("sequences");
    let entries = std::fs::read_dir(&dir).map_err(|e| KittiError::io(&dir, e))?;
    let mut ids = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| KittiError::io(&dir, e))?;
        if entry.path().join("velodyne").is_dir()
            && let Some(name) = entry.file_name().to_str()
        {
            ids.push(name.to_string());
        }
    }
    ids.sort();
    Ok(ids)
}

fn parse_frame_number(name: &str) -> Option<usize> {
    let stem = name.strip_suffix(".bin")?;
    if stem.is_empty() || !stem.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    stem.parse().ok()
}

fn read_times(path: &Path) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path).map_err(|e| KittiError::io(path, e))?;
    let mut times = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        let v: f64 = t
            .parse()
            .map_err(|_| KittiError::parse(path, i + 1, format!("`{t}` is not a time in seconds")))?;
        if !v.is_finite() {
            return Err(KittiError::parse(path, i + 1, "non-finite time"));
        }
        times.push(v);
    }
    Ok(times)
}

impl Sequence {
    /// Open sequence `id` of the dataset at `root` and check it: contiguous frame numbers from 000000, a
    /// calibration with `Tr`, and (when present) as many timestamps and poses as scans.
    pub fn open(root: &Path, id: &str) -> Result<Self> {
        let dir = root.join("sequences").join(id);
        let velodyne = dir.join("velodyne");
        let entries = std::fs::read_dir(&velodyne).map_err(|e| KittiError::io(&velodyne, e))?;
        let mut frames: Vec<(usize, String)> = Vec::new();
        for entry in entries {
            let entry = entry.map_err(|e| KittiError::io(&velodyne, e))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if !name.ends_with(".bin") {
                continue;
            }
            match parse_frame_number(&name) {
                Some(n) => frames.push((n, name)),
                None => {
                    return Err(KittiError::FrameGap { dir: velodyne, expected: frames.len(), found: name });
                }
            }
        }
        if frames.is_empty() {
            return Err(KittiError::EmptySequence { dir: velodyne });
        }
        frames.sort();
        for (expected, (n, name)) in frames.iter().enumerate() {
            if *n != expected {
                return Err(KittiError::FrameGap { dir: velodyne, expected, found: name.clone() });
            }
        }
        let scan_paths: Vec<PathBuf> = frames.iter().map(|(_, name)| velodyne.join(name)).collect();
        let calibration = read_calibration(&dir.join("calib.txt"))?;

        let times_path = dir.join("times.txt");
        let times_s = if times_path.is_file() {
            let t = read_times(&times_path)?;
            if t.len() != scan_paths.len() {
                return Err(KittiError::CountMismatch {
                    path: times_path,
                    what: "timestamps",
                    found: t.len(),
                    expected: scan_paths.len(),
                });
            }
            Some(t)
        } else {
            None
        };

        let poses_path = root.join("poses").join(format!("{id}.txt"));
        let (poses_path, cam_poses) = if poses_path.is_file() {
            let p = read_poses(&poses_path)?;
            if p.len() != scan_paths.len() {
                return Err(KittiError::CountMismatch {
                    path: poses_path,
                    what: "poses",
                    found: p.len(),
                    expected: scan_paths.len(),
                });
            }
            (Some(poses_path), Some(p))
        } else {
            (None, None)
        };

        Ok(Self {
            id: id.to_string(),
            dir,
            scan_paths,
            calibration,
            times_s,
            poses_path,
            cam_poses,
            vertical_correction_rad: 0.0,
        })
    }

    /// Apply [`Scan::correct_vertical_angle`] with this offset (radians) to every scan read from now on (for
    /// real KITTI scans: [`crate::KITTI_VERTICAL_OFFSET_DEG`]); 0 turns it off.
    pub fn set_vertical_correction_rad(&mut self, offset_rad: f64) {
        self.vertical_correction_rad = offset_rad;
    }

    /// The elevation correction applied to the scans read, radians.
    pub fn vertical_correction_rad(&self) -> f64 {
        self.vertical_correction_rad
    }

    fn correct(&self, scan: &mut Scan) {
        if self.vertical_correction_rad != 0.0 {
            scan.correct_vertical_angle(self.vertical_correction_rad);
        }
    }

    fn corrected(&self, mut scan: Scan) -> Scan {
        self.correct(&mut scan);
        scan
    }

    /// The sequence id ("00", "07", …).
    pub fn id(&self) -> &str {
        &self.id
    }
    /// The sequence folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
    /// Number of scans.
    pub fn len(&self) -> usize {
        self.scan_paths.len()
    }
    /// Always false: an opened sequence has at least one scan.
    pub fn is_empty(&self) -> bool {
        self.scan_paths.is_empty()
    }
    /// The calibration (`Tr`, projections).
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }
    /// Timestamps in seconds, when `times.txt` exists.
    pub fn times_s(&self) -> Option<&[f64]> {
        self.times_s.as_deref()
    }
    /// The ground-truth pose file, when it exists.
    pub fn poses_path(&self) -> Option<&Path> {
        self.poses_path.as_deref()
    }
    /// Ground truth as in the file: `cam0_from_cam_i`.
    pub fn cam_poses(&self) -> Option<&[Isometry3<f64>]> {
        self.cam_poses.as_deref()
    }
    /// Ground truth in the LiDAR frame: `lidar0_from_lidar_i = Tr⁻¹ · T_cam · Tr`.
    pub fn lidar_poses(&self) -> Option<Vec<Isometry3<f64>>> {
        self.cam_poses.as_ref().map(|p| lidar_poses_from_cam(p, &self.calibration.cam_from_lidar))
    }
    /// Path of scan `index`.
    pub fn scan_path(&self, index: usize) -> Result<&Path> {
        self.scan_paths.get(index).map(PathBuf::as_path).ok_or_else(|| KittiError::FrameOutOfRange {
            sequence: self.id.clone(),
            index,
            len: self.len(),
        })
    }
    /// Read scan `index`.
    pub fn scan(&self, index: usize) -> Result<Scan> {
        read_scan(self.scan_path(index)?).map(|s| self.corrected(s))
    }
    /// Read scan `index` into `scan`, reusing its allocation.
    pub fn scan_into(&self, index: usize, scan: &mut Scan) -> Result<()> {
        read_scan_into(self.scan_path(index)?, scan)?;
        self.correct(scan);
        Ok(())
    }
    /// Iterate over the scans lazily, one file read per step.
    pub fn scans(&self) -> impl ExactSizeIterator<Item = Result<Scan>> + '_ {
        self.scan_paths.iter().map(|p| read_scan(p).map(|s| self.corrected(s)))
    }
    /// The SemanticKITTI label file of scan `index`, when it exists.
    pub fn labels_path(&self, index: usize) -> Option<PathBuf> {
        let p = self.dir.join("labels").join(format!("{index:06}.label"));
        p.is_file().then_some(p)
    }
    /// Read the labels of scan `index` (checked against the scan's point count), or `None` without a label file.
    pub fn labels(&self, index: usize, scan_points: usize) -> Result<Option<Vec<u32>>> {
        match self.labels_path(index) {
            Some(p) => read_labels(&p, Some(scan_points)).map(Some),
            None => Ok(None),
        }
    }
}
