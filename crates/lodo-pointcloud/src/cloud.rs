//! The point type every reader produces, and the rules shared by all of them.

use std::path::Path;

use crate::{PointCloudError, Result};

/// One point cloud: points `[x, y, z, intensity]` in the sensor frame (metres), as stored in the file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cloud {
    /// The finite points, in file order. Intensity is the file's value unscaled (KITTI reflectance is in
    /// [0, 1], many ROS drivers give 0–255), 0 when the file has no intensity field.
    pub points: Vec<[f32; 4]>,
    /// Points dropped because a coordinate or the intensity was NaN or infinite.
    pub dropped_non_finite: usize,
    /// Acquisition time in seconds, where the format has one (bag messages); `None` for files.
    pub stamp_s: Option<f64>,
}

impl Cloud {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }
    /// True when the cloud has no points (readers never return one: that is [`PointCloudError::EmptyCloud`]).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// Names accepted for the intensity channel, in order of preference (PCL and ROS drivers say `intensity`, KITTI
/// `reflectance`, some exporters `i`).
pub const INTENSITY_NAMES: [&str; 3] = ["intensity", "reflectance", "i"];

/// Position of `x`, `y`, `z` and (optionally) the intensity among field names; `usable` says whether a field
/// can be read as a number (scalar of a numeric type).
pub(crate) fn find_fields<'a>(
    names: impl Iterator<Item = (&'a str, bool)> + Clone,
    path: &Path,
    at: &str,
) -> Result<([usize; 3], Option<usize>)> {
    let find = |want: &str| names.clone().position(|(n, usable)| usable && n == want);
    let mut xyz = [0usize; 3];
    for (slot, field) in xyz.iter_mut().zip(["x", "y", "z"]) {
        *slot = find(field).ok_or_else(|| PointCloudError::MissingField {
            path: path.to_path_buf(),
            at: at.to_string(),
            field,
            fields: names.clone().map(|(n, _)| n).collect::<Vec<_>>().join(", "),
        })?;
    }
    let intensity = INTENSITY_NAMES.iter().find_map(|n| find(n));
    Ok((xyz, intensity))
}

/// Collects points, dropping and counting the non-finite ones.
#[derive(Default)]
pub(crate) struct Builder {
    cloud: Cloud,
}

impl Builder {
    pub(crate) fn with_capacity(n: usize) -> Self {
        Self { cloud: Cloud { points: Vec::with_capacity(n), ..Cloud::default() } }
    }
    pub(crate) fn push(&mut self, p: [f64; 4]) {
        self.push_f32(p.map(|v| v as f32));
    }
    pub(crate) fn push_f32(&mut self, p: [f32; 4]) {
        if p.iter().all(|v| v.is_finite()) {
            self.cloud.points.push(p);
        } else {
            self.cloud.dropped_non_finite += 1;
        }
    }
    /// The cloud, or [`PointCloudError::EmptyCloud`] when no finite point is left.
    pub(crate) fn finish(self, path: &Path, at: &str) -> Result<Cloud> {
        if self.cloud.points.is_empty() {
            return Err(PointCloudError::EmptyCloud {
                path: path.to_path_buf(),
                at: at.to_string(),
                dropped_non_finite: self.cloud.dropped_non_finite,
            });
        }
        Ok(self.cloud)
    }
}
