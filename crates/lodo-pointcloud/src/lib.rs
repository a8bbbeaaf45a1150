//! Point clouds from anywhere, for lodo: one [`ScanSource`] over
//!
//! - a folder of scan files of one format, read in natural order of their names ([`sort_scan_files`]): KITTI `.bin`
//!   (float32 x, y, z, reflectance), PCD (`.pcd`: `DATA ascii`, `binary` and `binary_compressed`, with the `pcd-rs`
//!   crate), or PLY (`.ply`: ASCII and binary, with `ply-rs-bw`);
//! - a bag with `sensor_msgs/PointCloud2` messages, one topic (the one asked for, or the bag's only point-cloud
//!   topic), streamed ([`bag`]): a ROS 1 `.bag`, a ROS 2 `.db3` (SQLite) or `.mcap` file, or a ROS 2 bag folder
//!   (`metadata.yaml` and its split files). A bag cut short is read up to its last complete message.
//!
//! Every cloud comes out as [`Cloud`]: points `[x, y, z, intensity]` as `f32` in the sensor frame (intensity 0
//! when the file has none; fields named `intensity`, `reflectance` or `i` are taken, unscaled), and the
//! acquisition time in seconds where the format has one (bag messages: `header.stamp`; files: none), and each
//! point's time where the cloud has a time field ([`TIME_FIELDS`]: Velodyne `time`, Ouster `t`, Hesai
//! `timestamp`, Livox `offset_time`; PointCloud2, PCD and PLY).
//!
//! Bad input is a [`PointCloudError`] naming the file (and, in a bag, the topic and message; in a text file the
//! line where the parser names it), never a panic: truncated or corrupt PCD / PLY, a corrupt bag, a bag without
//! point clouds, a cloud without `x` / `y` / `z`, unsorted or duplicate message timestamps, an empty cloud.
//! **Non-finite points** (NaN or infinite in a coordinate or the intensity, as organized clouds and drivers
//! emit for missing returns) are dropped and counted ([`Cloud::dropped_non_finite`]), as `lodo-kitti` does for
//! `.bin` scans; a cloud with no finite point left is [`PointCloudError::EmptyCloud`].
//!
//! A folder of two ASCII PCD scans, read as a source (a bag or a folder of `.bin` / `.ply` reads the same way):
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let folder = tempfile::tempdir()?;
//! for (name, x) in [("scan10.pcd", 2.0), ("scan9.pcd", 1.0)] {
//!     let pcd = format!(
//!         "VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 2\n\
//!          HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n{x} 0 0 0.5\n{x} 1 0 nan\n"
//!     );
//!     std::fs::write(folder.path().join(name), pcd)?;
//! }
//! let source = lodo_pointcloud::ScanSource::open(folder.path(), None)?;
//! assert_eq!(source.len(), 2);
//! // Natural order: scan9 before scan10. The point with a NaN intensity is dropped and counted.
//! let first = source.read(0)?;
//! assert!(source.frame_name(0).ends_with("scan9.pcd"));
//! assert_eq!((first.len(), first.dropped_non_finite), (1, 1));
//! assert_eq!(first.points[0], [1.0, 0.0, 0.0, 0.5]);
//! # Ok(()) }
//! ```
//!
//! [`write_cloud`] writes a cloud (a map) as binary PLY or PCD, atomically.
//!
//! Architecture invariant: depends on `lodo-kitti` only among lodo crates (its `.bin` reader), on neither OpenCV
//! nor libtorch; it reads and writes point clouds and nothing else (no poses, no calibration, no trajectories).

pub mod bag;
mod cloud;
mod error;
mod pcd;
mod ply;
mod write;

use std::path::{Path, PathBuf};

pub use bag::{Bag, BagFormat, Truncation, decode_point_cloud2};
pub use cloud::{Cloud, INTENSITY_NAMES, TIME_FIELDS};
pub use error::PointCloudError;
pub use pcd::{parse_pcd, read_pcd};
pub use ply::{parse_ply, read_ply};
pub use write::{write_cloud, write_cloud_with_times};

/// Result alias for this crate.
pub type Result<T, E = PointCloudError> = std::result::Result<T, E>;

/// The file formats of a scan folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileFormat {
    /// KITTI `.bin`: float32 x, y, z, reflectance per point, little-endian.
    KittiBin,
    /// PCL's `.pcd`.
    Pcd,
    /// `.ply`.
    Ply,
}

impl FileFormat {
    /// The format of a file name's extension (case-insensitive), if it is one of these.
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "bin" => Some(Self::KittiBin),
            "pcd" => Some(Self::Pcd),
            "ply" => Some(Self::Ply),
            _ => None,
        }
    }
    /// The extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Self::KittiBin => "bin",
            Self::Pcd => "pcd",
            Self::Ply => "ply",
        }
    }
}

/// Read one scan file of any [`FileFormat`] (by its extension).
pub fn read_file(path: &Path) -> Result<Cloud> {
    match FileFormat::from_path(path) {
        Some(FileFormat::KittiBin) => {
            let scan = lodo_kitti::read_scan(path)?;
            if scan.points.is_empty() {
                return Err(PointCloudError::EmptyCloud {
                    path: path.to_path_buf(),
                    at: String::new(),
                    dropped_non_finite: scan.dropped_non_finite,
                });
            }
            Ok(Cloud { points: scan.points, dropped_non_finite: scan.dropped_non_finite, ..Cloud::default() })
        }
        Some(FileFormat::Pcd) => read_pcd(path),
        Some(FileFormat::Ply) => read_ply(path),
        None => Err(PointCloudError::NotASource { path: path.to_path_buf() }),
    }
}

/// The order in which a folder's scan files are read ([`sort_scan_files`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FolderOrder {
    /// Every file name (without its extension) is a number — a frame index (`000042.bin`) or a time
    /// (`1617212345.123456.pcd`): by that number.
    Numeric,
    /// Natural order: runs of digits compare as numbers (`full2` before `full10`), the rest as text.
    Natural,
}

impl FolderOrder {
    /// For messages: how the files were ordered.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Numeric => "by the number each name is (a frame index or a time)",
            Self::Natural => "in natural order of their names (full2 before full10)",
        }
    }
}

/// Sort scan files as a recording wrote them: by the number each name is, when every name (less its extension)
/// is one (a frame index, `000042`, or a time, `1617212345.123456`), else in natural order (digit runs as numbers: `full2` before
/// `full10`, `scan_9` before `scan_10`; ties by the plain name). Returns the order used.
pub fn sort_scan_files(files: &mut [PathBuf]) -> FolderOrder {
    let stem = |p: &PathBuf| p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let numbers: Option<Vec<f64>> =
        files.iter().map(|f| stem(f).parse::<f64>().ok().filter(|v| v.is_finite())).collect();
    if let Some(numbers) = numbers.filter(|n| !n.is_empty()) {
        let mut keyed: Vec<(f64, PathBuf)> = numbers.into_iter().zip(files.iter().cloned()).collect();
        keyed.sort_by(|a, b| a.0.total_cmp(&b.0).then_with(|| a.1.cmp(&b.1)));
        for (slot, (_, f)) in files.iter_mut().zip(keyed) {
            *slot = f;
        }
        return FolderOrder::Numeric;
    }
    files.sort_by(|a, b| natural_cmp(&stem(a), &stem(b)).then_with(|| a.cmp(b)));
    FolderOrder::Natural
}

/// A run of digits without its leading zeros.
fn strip_zeros(digits: &[u8]) -> &[u8] {
    let first = digits.iter().position(|&c| c != b'0').unwrap_or(digits.len());
    &digits[first..]
}

/// Natural comparison: runs of ASCII digits compare by their value (leading zeros ignored, then fewer zeros
/// first), everything else by character.
fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    use std::cmp::Ordering;
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return Ordering::Equal,
            (None, Some(_)) => return Ordering::Less,
            (Some(_), None) => return Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let run = |s: &[u8]| s.iter().take_while(|c| c.is_ascii_digit()).count();
                let (na, nb) = (run(a), run(b));
                let (da, db) = (&a[..na], &b[..nb]);
                let (sa, sb) = (strip_zeros(da), strip_zeros(db));
                let by_value = sa.len().cmp(&sb.len()).then_with(|| sa.cmp(sb)).then_with(|| na.cmp(&nb));
                if by_value != Ordering::Equal {
                    return by_value;
                }
                a = &a[na..];
                b = &b[nb..];
            }
            (Some(x), Some(y)) => {
                if x != y {
                    return x.cmp(y);
                }
                a = &a[1..];
                b = &b[1..];
            }
        }
    }
}

/// Where the clouds come from.
#[derive(Debug)]
enum Kind {
    Folder { format: FileFormat, files: Vec<PathBuf>, order: FolderOrder },
    Bag(Box<Bag>),
}

/// A sequence of point clouds: a folder of scan files or one topic of a bag (a file, or a ROS 2 bag folder).
#[derive(Debug)]
pub struct ScanSource {
    path: PathBuf,
    kind: Kind,
}

impl ScanSource {
    /// Open a folder of scan files (every `.bin`, `.pcd` or `.ply` file in it, one format, in the order of
    /// [`sort_scan_files`]; other files are ignored), or a bag: a `.bag`, `.db3` or `.mcap` file, or a ROS 2 bag
    /// folder (one with a `metadata.yaml`, or with `.db3` / `.mcap` files and no scan files). `topic`: the
    /// PointCloud2 topic to read, else the bag's only one. A `topic` given for a folder of scans is refused
    /// ([`PointCloudError::NotASource`] names the path).
    pub fn open(path: &Path, topic: Option<&str>) -> Result<Self> {
        let bag =
            || Ok(Self { path: path.to_path_buf(), kind: Kind::Bag(Box::new(Bag::open(path, topic)?)) });
        if path.is_dir() {
            if path.join("metadata.yaml").is_file() {
                return bag();
            }
            return match Self::open_folder(path) {
                Ok(_) if topic.is_some() => Err(PointCloudError::NotASource { path: path.to_path_buf() }),
                // A ROS 2 recording that never wrote its metadata.yaml: its .db3 / .mcap files.
                Err(PointCloudError::NoScans { .. }) if has_bag_files(path) => bag(),
                other => other,
            };
        }
        if BagFormat::from_path(path).is_none() {
            return Err(PointCloudError::NotASource { path: path.to_path_buf() });
        }
        bag()
    }

    fn open_folder(dir: &Path) -> Result<Self> {
        let mut files = Vec::new();
        let mut format: Option<FileFormat> = None;
        for entry in std::fs::read_dir(dir).map_err(|e| PointCloudError::io(dir, e))? {
            let path = entry.map_err(|e| PointCloudError::io(dir, e))?.path();
            let Some(f) = FileFormat::from_path(&path).filter(|_| path.is_file()) else { continue };
            match format {
                Some(g) if g != f => {
                    return Err(PointCloudError::MixedFormats {
                        dir: dir.to_path_buf(),
                        first: g.extension().into(),
                        second: f.extension().into(),
                    });
                }
                _ => format = Some(f),
            }
            files.push(path);
        }
        let Some(format) = format else { return Err(PointCloudError::NoScans { dir: dir.to_path_buf() }) };
        let order = sort_scan_files(&mut files);
        Ok(Self { path: dir.to_path_buf(), kind: Kind::Folder { format, files, order } })
    }

    /// The folder or bag.
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// Number of clouds.
    pub fn len(&self) -> usize {
        match &self.kind {
            Kind::Folder { files, .. } => files.len(),
            Kind::Bag(b) => b.len(),
        }
    }
    /// True when there are no clouds (never for an opened source).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// What the source is, for messages: "folder of .pcd files, …", "ROS 1 bag, topic /points".
    pub fn describe(&self) -> String {
        match &self.kind {
            Kind::Folder { format, order, .. } => {
                format!("folder of .{} files, {}", format.extension(), order.describe())
            }
            Kind::Bag(b) => match b.files().len() {
                1 => format!("{}, topic {}", b.format().describe(), b.topic()),
                n => format!("{} of {n} files, topic {}", b.format().describe(), b.topic()),
            },
        }
    }
    /// The bag read (`None` for a folder of scans): its format, truncation and notes.
    pub fn bag(&self) -> Option<&Bag> {
        match &self.kind {
            Kind::Folder { .. } => None,
            Kind::Bag(b) => Some(b),
        }
    }
    /// Warnings for the user: a bag cut short ([`Bag::truncation`]), a bag folder without `metadata.yaml`.
    pub fn warnings(&self) -> Vec<String> {
        match &self.kind {
            Kind::Folder { .. } => Vec::new(),
            Kind::Bag(b) => b.notes().iter().cloned().chain(b.truncation().map(|t| t.to_string())).collect(),
        }
    }
    /// The bag topic read (`None` for a folder).
    pub fn topic(&self) -> Option<&str> {
        match &self.kind {
            Kind::Folder { .. } => None,
            Kind::Bag(b) => Some(b.topic()),
        }
    }
    /// Timestamps of every cloud in seconds, strictly increasing, where the source has them (bags).
    pub fn stamps_s(&self) -> Option<&[f64]> {
        match &self.kind {
            Kind::Folder { .. } => None,
            Kind::Bag(b) => Some(b.stamps_s()),
        }
    }
    /// A name for cloud `index` in messages: its file, or the bag, topic and message number.
    pub fn frame_name(&self, index: usize) -> String {
        match &self.kind {
            Kind::Folder { files, .. } => {
                files.get(index).map_or_else(|| format!("frame {index}"), |f| f.display().to_string())
            }
            Kind::Bag(b) => format!("{} {} message {index}", self.path.display(), b.topic()),
        }
    }
    /// Read cloud `index`.
    pub fn read(&self, index: usize) -> Result<Cloud> {
        match &self.kind {
            Kind::Folder { files, .. } => {
                let file = files.get(index).ok_or(PointCloudError::OutOfRange {
                    path: self.path.clone(),
                    index,
                    len: files.len(),
                })?;
                read_file(file)
            }
            Kind::Bag(b) => b.read(index),
        }
    }
}

/// True when `dir` holds a `.db3` or `.mcap` file.
fn has_bag_files(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries
            .filter_map(|e| e.ok())
            .any(|e| matches!(BagFormat::from_path(&e.path()), Some(BagFormat::Mcap | BagFormat::Ros2Sqlite)))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted(names: &[&str]) -> (Vec<String>, FolderOrder) {
        let mut files: Vec<PathBuf> = names.iter().map(PathBuf::from).collect();
        let order = sort_scan_files(&mut files);
        (files.iter().map(|f| f.display().to_string()).collect(), order)
    }

    #[test]
    fn folders_are_read_in_natural_or_numeric_order() {
        let (files, order) = sorted(&["full10.pcd", "full2.pcd", "full0.pcd", "full1.pcd", "full100.pcd"]);
        assert_eq!(files, ["full0.pcd", "full1.pcd", "full2.pcd", "full10.pcd", "full100.pcd"]);
        assert_eq!(order, FolderOrder::Natural);
        let (files, order) = sorted(&["1617212345.5.pcd", "1617212345.25.pcd", "1617212344.9.pcd"]);
        assert_eq!(files, ["1617212344.9.pcd", "1617212345.25.pcd", "1617212345.5.pcd"]);
        assert_eq!(order, FolderOrder::Numeric);
        let (files, _) = sorted(&["000010.bin", "000002.bin", "000000.bin"]);
        assert_eq!(files, ["000000.bin", "000002.bin", "000010.bin"]);
        let (files, _) = sorted(&["scan_b10.ply", "scan_a2.ply", "scan_a10.ply", "scan_a02.ply"]);
        assert_eq!(files, ["scan_a2.ply", "scan_a02.ply", "scan_a10.ply", "scan_b10.ply"]);
    }
}
