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
    /// Per-point time, one per point of [`Self::points`], in seconds after the cloud's earliest point, where the
    /// cloud has a time field ([`TIME_FIELDS`]); `None` otherwise. What `--deskew` undoes the motion with.
    pub point_times_s: Option<Vec<f32>>,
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

/// Names of per-point time fields, in order of preference, as LiDAR drivers write them: `time` (Velodyne's
/// `velodyne_pointcloud`, float32 seconds from the scan's stamp), `t` (Ouster, uint32 nanoseconds from the scan's
/// start), `timestamp` (Hesai, float64 seconds since the epoch), `offset_time` (Livox, uint32 nanoseconds from the
/// frame's start). Units follow the type: an integer field is nanoseconds, a floating-point one seconds. Only
/// differences between points matter: times are kept relative to the cloud's earliest point.
pub const TIME_FIELDS: [&str; 4] = ["time", "t", "timestamp", "offset_time"];

/// The per-point time field among `names` (usable ones only), by [`TIME_FIELDS`]'s preference.
pub(crate) fn find_time_field<'a>(names: impl Iterator<Item = (&'a str, bool)> + Clone) -> Option<usize> {
    TIME_FIELDS.iter().find_map(|want| names.clone().position(|(n, usable)| usable && n == *want))
}

/// Seconds per unit of a time field: nanoseconds for an integer type, seconds for a floating-point one.
pub(crate) fn time_unit_s(is_integer: bool) -> f64 {
    if is_integer { 1e-9 } else { 1.0 }
}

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
    /// Per-point times in seconds (absolute, before the earliest is subtracted), when the cloud has them.
    times_s: Vec<f64>,
}

impl Builder {
    pub(crate) fn with_capacity(n: usize) -> Self {
        Self { cloud: Cloud { points: Vec::with_capacity(n), ..Cloud::default() }, times_s: Vec::new() }
    }
    pub(crate) fn push(&mut self, p: [f64; 4]) {
        self.push_f32(p.map(|v| v as f32));
    }
    /// [`Self::push`] with the point's time in seconds: kept with the point (a point with a non-finite time is
    /// dropped as a non-finite coordinate is).
    pub(crate) fn push_timed(&mut self, p: [f64; 4], time_s: f64) {
        let q = p.map(|v| v as f32);
        if q.iter().all(|v| v.is_finite()) && time_s.is_finite() {
            self.cloud.points.push(q);
            self.times_s.push(time_s);
        } else {
            self.cloud.dropped_non_finite += 1;
        }
    }
    #[inline]
    pub(crate) fn push_f32(&mut self, p: [f32; 4]) {
        if p.iter().all(|v| v.is_finite()) {
            self.cloud.points.push(p);
        } else {
            self.cloud.dropped_non_finite += 1;
        }
    }
    /// The cloud, or [`PointCloudError::EmptyCloud`] when no finite point is left.
    pub(crate) fn finish(mut self, path: &Path, at: &str) -> Result<Cloud> {
        if !self.times_s.is_empty() && self.times_s.len() == self.cloud.points.len() {
            let first = self.times_s.iter().copied().fold(f64::INFINITY, f64::min);
            self.cloud.point_times_s = Some(self.times_s.iter().map(|t| (t - first) as f32).collect());
        }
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
