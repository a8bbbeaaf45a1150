//! `lodo odometry --map-out map.ply`: the registered scans as one cloud in the LiDAR frame of the first scan,
//! voxel-downsampled (one point per voxel: the centroid of the points that fell in it, their mean intensity),
//! written as binary PLY or PCD (`lodo_pointcloud::write_cloud`).

use std::collections::HashMap;
use std::path::Path;
use std::sync::mpsc;
use std::thread;

use anyhow::{Context, Result};
use foldhash::fast::FixedState;
use nalgebra::{Isometry3, Point3};

/// Scan points farther than this from the sensor are left out of the map (sparse and noisy far returns).
pub const MAP_MAX_RANGE_M: f64 = 80.0;

/// The voxel-downsampled map, built a scan at a time.
pub struct MapBuilder {
    voxel_m: f64,
    /// Per voxel: the sums of x, y, z, intensity and the count.
    voxels: VoxelSums,
}

/// Voxel → sums of x, y, z, intensity and the count; a fixed hasher, so the same run writes the same file.
type VoxelSums = HashMap<[i32; 3], [f64; 5], FixedState>;

impl MapBuilder {
    /// An empty map of `voxel_m` voxels (> 0).
    pub fn new(voxel_m: f64) -> Self {
        Self { voxel_m, voxels: VoxelSums::default() }
    }

    /// Add a scan (`[x, y, z, intensity]` in its sensor frame) at its pose `map_from_lidar`.
    pub fn add(&mut self, points: &[[f32; 4]], map_from_lidar: &Isometry3<f64>) {
        let inv = 1.0 / self.voxel_m;
        for p in points {
            let local = Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            if local.coords.norm() > MAP_MAX_RANGE_M {
                continue;
            }
            let q = map_from_lidar * local;
            let key =
                [q.x, q.y, q.z].map(|v| (v * inv).floor().clamp(i32::MIN as f64, i32::MAX as f64) as i32);
            let sum = self.voxels.entry(key).or_insert([0.0; 5]);
            sum[0] += q.x;
            sum[1] += q.y;
            sum[2] += q.z;
            sum[3] += f64::from(p[3]);
            sum[4] += 1.0;
        }
    }

    /// The map's points, one per voxel (in no particular order).
    pub fn points(&self) -> Vec<[f32; 4]> {
        self.voxels.values().map(|s| [0, 1, 2, 3].map(|k| (s[k] / s[4]) as f32)).collect()
    }
}

/// A [`MapBuilder`] on a thread of its own, so that the map is built while the next scan is registered: a scan
/// is handed over as a copy of its points ([`Self::add`]), and [`Self::finish`] waits for the last one.
pub struct MapWorker {
    scans: mpsc::SyncSender<(Vec<[f32; 4]>, Isometry3<f64>)>,
    builder: thread::JoinHandle<MapBuilder>,
}

impl MapWorker {
    /// Start the thread with an empty map of `voxel_m` voxels.
    pub fn spawn(voxel_m: f64) -> Self {
        // Two scans in flight at most: the map never holds the run up by more than that, nor its memory.
        let (scans, queue) = mpsc::sync_channel::<(Vec<[f32; 4]>, Isometry3<f64>)>(2);
        let builder = thread::spawn(move || {
            let mut map = MapBuilder::new(voxel_m);
            for (points, map_from_lidar) in queue {
                map.add(&points, &map_from_lidar);
            }
            map
        });
        Self { scans, builder }
    }

    /// Add a scan at its pose (see [`MapBuilder::add`]).
    pub fn add(&self, points: &[[f32; 4]], map_from_lidar: &Isometry3<f64>) -> Result<()> {
        self.scans.send((points.to_vec(), *map_from_lidar)).ok().context("the map's thread stopped")
    }

    /// Wait for every scan handed over and return the map.
    pub fn finish(self) -> Result<MapBuilder> {
        drop(self.scans);
        self.builder.join().map_err(|_| anyhow::anyhow!("the map's thread panicked"))
    }
}

/// Write the map's `points` ([`MapBuilder::points`]) to `path` (`.ply` or `.pcd`), atomically.
pub fn write(path: &Path, points: &[[f32; 4]]) -> Result<usize> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    lodo_pointcloud::write_cloud(path, points)?;
    Ok(points.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    #[test]
    fn points_of_two_scans_meet_in_the_first_scans_frame() {
        let mut map = MapBuilder::new(0.5);
        // A wall point seen from the origin at x = 10 m, then from 2 m further on at x = 8 m: the same voxel.
        map.add(&[[10.1, 0.1, 0.1, 1.0]], &Isometry3::identity());
        map.add(
            &[[8.1, 0.1, 0.1, 3.0]],
            &Isometry3::from_parts(Translation3::new(2.0, 0.0, 0.0), Default::default()),
        );
        map.add(&[[100.0, 0.0, 0.0, 1.0]], &Isometry3::identity());
        let points = map.points();
        assert_eq!(points.len(), 1, "the far point is left out");
        let p = points[0];
        assert!((p[0] - 10.1).abs() < 1e-5 && (p[3] - 2.0).abs() < 1e-6, "{p:?}");
    }
}
