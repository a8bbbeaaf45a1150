//! A ROS 2 bag folder's files: the order `metadata.yaml` lists them in (rosbag2's
//! `rosbag2_bagfile_information.relative_file_paths`), or, for a recording that never closed and so never wrote
//! its `metadata.yaml`, every `.db3` / `.mcap` file of the folder in natural order of their names.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::BagFormat;
use crate::{PointCloudError, Result};

/// The parts of `metadata.yaml` lodo reads.
#[derive(Deserialize)]
struct Metadata {
    rosbag2_bagfile_information: Information,
}

#[derive(Deserialize)]
struct Information {
    #[serde(default)]
    storage_identifier: String,
    relative_file_paths: Vec<String>,
    #[serde(default)]
    compression_format: String,
    #[serde(default)]
    compression_mode: String,
}

/// A bag folder's files in order, each with its format, and notes for the user.
pub(super) struct FolderParts {
    pub files: Vec<(PathBuf, BagFormat)>,
    pub notes: Vec<String>,
}

/// The files of the bag folder `dir` in the order they were recorded.
pub(super) fn folder_parts(dir: &Path) -> Result<FolderParts> {
    let yaml = dir.join("metadata.yaml");
    let bad = |message: String| PointCloudError::BagMetadata { path: yaml.clone(), message };
    if !yaml.is_file() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| PointCloudError::io(dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.is_file()
                    && matches!(BagFormat::from_path(p), Some(BagFormat::Mcap | BagFormat::Ros2Sqlite))
            })
            .collect();
        if files.is_empty() {
            return Err(PointCloudError::NoScans { dir: dir.to_path_buf() });
        }
        crate::sort_scan_files(&mut files);
        let note = format!(
            "{}: no metadata.yaml (a recording that did not close?): reading its {} bag files in natural order of their names",
            dir.display(),
            files.len()
        );
        let files = files.into_iter().filter_map(|f| BagFormat::from_path(&f).map(|b| (f, b))).collect();
        return Ok(FolderParts { files, notes: vec![note] });
    }
    let text = std::fs::read_to_string(&yaml).map_err(|e| PointCloudError::io(&yaml, e))?;
    let meta: Metadata = serde_yaml_ng::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let info = meta.rosbag2_bagfile_information;
    if !info.compression_format.is_empty() {
        return Err(bad(format!(
            "compressed bag ({} per {}): lodo reads uncompressed rosbag2 storage; run `ros2 bag decompress` first",
            info.compression_format,
            if info.compression_mode.is_empty() { "file" } else { &info.compression_mode }
        )));
    }
    let by_storage = match info.storage_identifier.as_str() {
        "sqlite3" => Some(BagFormat::Ros2Sqlite),
        "mcap" => Some(BagFormat::Mcap),
        "" => None,
        other => return Err(bad(format!("storage `{other}` (lodo reads sqlite3 and mcap)"))),
    };
    if info.relative_file_paths.is_empty() {
        return Err(bad("relative_file_paths lists no file".into()));
    }
    let mut parts = Vec::new();
    for rel in &info.relative_file_paths {
        // Older rosbag2 versions list the files with the folder's name in front (`bag/bag_0.db3`).
        let direct = dir.join(rel);
        let file = if direct.is_file() {
            direct
        } else {
            Path::new(rel)
                .file_name()
                .map(|n| dir.join(n))
                .filter(|p| p.is_file())
                .ok_or_else(|| bad(format!("lists {rel}, which is not in the folder")))?
        };
        let format = BagFormat::from_path(&file)
            .filter(|f| matches!(f, BagFormat::Mcap | BagFormat::Ros2Sqlite))
            .or(by_storage)
            .ok_or_else(|| bad(format!("{rel}: neither .db3 nor .mcap, and no storage_identifier")))?;
        parts.push((file, format));
    }
    Ok(FolderParts { files: parts, notes: Vec::new() })
}
