//! The persistent local map of [`crate::IcpOdometry`]: a voxel hash map in the odometry's own frame ("map",
//! the first scan's LiDAR frame), kept across scans and updated incrementally with each registered scan.
//!
//! * Each voxel (edge [`VoxelMapConfig::voxel_m`]) keeps the moments (count, sum, sum of outer products) of the
//!   points it was given, at most [`VoxelMapConfig::max_points_per_voxel`] of them: a full voxel takes no more
//!   points, so what was seen first and well stays (as KISS-ICP's 20-point cap, Vizzo et al.).
//! * The target point of a voxel is its centroid; its normal and GICP covariance come from the moments of the
//!   voxel and its 26 neighbours, exactly as for a [`crate::PreparedScan`], computed the first time ICP matches
//!   it and cached until the voxel or a neighbour changes (a point added, a voxel pruned).
//! * After each scan, voxels whose centroid is farther than [`VoxelMapConfig::max_distance_m`] from the sensor
//!   are dropped, which bounds the memory of an arbitrarily long drive.
//!
//! Voxels are grouped in search buckets of 2×2×2 voxels (a voxel lies in exactly one bucket, so moving a
//! centroid never moves it between buckets), and nearest-neighbour queries use the same pruned bucket search as
//! a single scan's grid.

use std::sync::OnceLock;

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

use crate::grid::{KeyMap, Moments, Target, VoxelGeometry, cell_of, nearest_in_buckets, neighbourhood, pack};
use crate::{RegisterError, Result};

/// Settings of a [`VoxelMap`].
#[derive(Debug, Clone, PartialEq)]
pub struct VoxelMapConfig {
    /// Voxel edge, metres (the target points are voxel centroids; normals come from 3×3×3 voxels).
    pub voxel_m: f32,
    /// A voxel takes no more points than this.
    pub max_points_per_voxel: u32,
    /// Voxels whose centroid is farther than this from the latest sensor position are dropped, metres.
    pub max_distance_m: f32,
    /// Scans enter the map thinned to their first point per voxel of this edge, metres (bounds the cost of an
    /// update; a voxel then fills from several scans, i.e. several viewpoints).
    pub insert_voxel_m: f32,
    /// Minimum points of a voxel's 3×3×3 neighbourhood for a normal/covariance.
    pub min_points_for_normal: u32,
}

impl Default for VoxelMapConfig {
    fn default() -> Self {
        Self {
            voxel_m: 0.5,
            max_points_per_voxel: 20,
            max_distance_m: 100.0,
            insert_voxel_m: 0.3,
            min_points_for_normal: 6,
        }
    }
}

impl VoxelMapConfig {
    fn check(&self) -> Result<()> {
        let ok = |v: f32| v.is_finite() && v > 0.0;
        if ok(self.voxel_m)
            && ok(self.max_distance_m)
            && ok(self.insert_voxel_m)
            && self.max_points_per_voxel > 0
        {
            Ok(())
        } else {
            Err(RegisterError::InvalidInput(format!("bad voxel map settings: {self:?}")))
        }
    }
}

#[derive(Debug)]
struct Voxel {
    key: [i32; 3],
    moments: Moments,
    /// Normal and covariance of the 3×3×3 neighbourhood, computed on first use; reset when it changes.
    geometry: OnceLock<VoxelGeometry>,
    /// Already in the current update's list of changed voxels.
    changed: bool,
}

/// Up to 8 voxels (a 2×2×2 block): centroid and slot of each, contiguous for the query.
#[derive(Debug, Clone, Default)]
struct Bucket {
    len: u8,
    items: [(Vector3<f32>, u32); 8],
}

impl Bucket {
    fn items(&self) -> &[(Vector3<f32>, u32)] {
        &self.items[..usize::from(self.len)]
    }
}

/// A persistent voxel map (see the module docs); a [`crate::register_to_map`] target.
#[derive(Debug)]
pub struct VoxelMap {
    config: VoxelMapConfig,
    inv_voxel: f32,
    inv_bucket: f32,
    /// Voxel slots (a removed voxel's slot is reused); `None` = free.
    voxels: Vec<Option<Voxel>>,
    free: Vec<u32>,
    /// Voxel coordinates → slot.
    cells: KeyMap<u32>,
    /// Bucket coordinates → its voxels.
    buckets: KeyMap<Bucket>,
    /// Voxels held.
    len: usize,
}

impl Clone for VoxelMap {
    fn clone(&self) -> Self {
        let voxels = self
            .voxels
            .iter()
            .map(|v| {
                v.as_ref().map(|v| Voxel {
                    key: v.key,
                    moments: v.moments,
                    geometry: v.geometry.clone(),
                    changed: false,
                })
            })
            .collect();
        Self {
            config: self.config.clone(),
            inv_voxel: self.inv_voxel,
            inv_bucket: self.inv_bucket,
            voxels,
            free: self.free.clone(),
            cells: self.cells.clone(),
            buckets: self.buckets.clone(),
            len: self.len,
        }
    }
}

fn bucket_of(key: [i32; 3]) -> u64 {
    pack(key[0].div_euclid(2), key[1].div_euclid(2), key[2].div_euclid(2))
}

impl VoxelMap {
    /// An empty map.
    pub fn new(config: VoxelMapConfig) -> Result<Self> {
        config.check()?;
        let inv_voxel = 1.0 / config.voxel_m;
        Ok(Self {
            inv_voxel,
            inv_bucket: inv_voxel * 0.5,
            config,
            voxels: Vec::new(),
            free: Vec::new(),
            cells: KeyMap::default(),
            buckets: KeyMap::default(),
            len: 0,
        })
    }

    /// The settings.
    pub fn config(&self) -> &VoxelMapConfig {
        &self.config
    }

    /// Number of voxels held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the map holds no voxel.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Total points the voxels were given (each voxel counts at most `max_points_per_voxel`).
    pub fn points(&self) -> usize {
        self.voxels.iter().flatten().map(|v| v.moments.n as usize).sum()
    }

    /// Add points (`[x, y, z]` in the frame `map_from_scan` maps from, metres), thinned to one per
    /// [`VoxelMapConfig::insert_voxel_m`] voxel, to the voxels they fall in that are not full. Returns how many
    /// points were taken. Normals change only where points were taken (and in those voxels' neighbours).
    pub fn insert(&mut self, points: &[[f32; 3]], map_from_scan: &Isometry3<f64>) -> usize {
        let thinned = thin(points, self.config.insert_voxel_m);
        let mut changed: Vec<u32> = Vec::new();
        let mut taken = 0;
        for p in thinned {
            let w = map_from_scan * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let wf = Vector3::new(w.x as f32, w.y as f32, w.z as f32);
            if !wf.iter().all(|v| v.is_finite()) {
                continue;
            }
            let key = cell_of(&wf, self.inv_voxel);
            let slot = match self.cells.get(&pack(key[0], key[1], key[2])) {
                Some(&slot) => slot,
                None => self.add_voxel(key),
            };
            let Some(voxel) = self.voxels[slot as usize].as_mut() else { continue };
            if voxel.moments.n >= self.config.max_points_per_voxel {
                continue;
            }
            voxel.moments.add_point(&w.coords);
            taken += 1;
            if !std::mem::replace(&mut voxel.changed, true) {
                changed.push(slot);
            }
        }
        for &slot in &changed {
            let Some(voxel) = self.voxels[slot as usize].as_mut() else { continue };
            voxel.changed = false;
            let (key, centroid) = (voxel.key, voxel.moments.mean().cast::<f32>());
            if let Some(bucket) = self.buckets.get_mut(&bucket_of(key)) {
                for item in &mut bucket.items[..usize::from(bucket.len)] {
                    if item.1 == slot {
                        item.0 = centroid;
                    }
                }
            }
            self.invalidate_around(key);
        }
        taken
    }

    /// Drop the voxels whose centroid is farther than [`VoxelMapConfig::max_distance_m`] from `position`
    /// (map frame, metres). Returns how many were dropped.
    pub fn prune(&mut self, position: &Vector3<f64>) -> usize {
        let max2 = f64::from(self.config.max_distance_m).powi(2);
        let far: Vec<u32> = self
            .voxels
            .iter()
            .enumerate()
            .filter_map(|(slot, v)| {
                let v = v.as_ref()?;
                ((v.moments.mean() - position).norm_squared() > max2).then_some(slot as u32)
            })
            .collect();
        for &slot in &far {
            let Some(voxel) = self.voxels[slot as usize].take() else { continue };
            self.cells.remove(&pack(voxel.key[0], voxel.key[1], voxel.key[2]));
            let bkey = bucket_of(voxel.key);
            if let Some(bucket) = self.buckets.get_mut(&bkey) {
                let n = usize::from(bucket.len);
                if let Some(i) = bucket.items[..n].iter().position(|item| item.1 == slot) {
                    bucket.items.swap(i, n - 1);
                    bucket.len -= 1;
                }
                if bucket.len == 0 {
                    self.buckets.remove(&bkey);
                }
            }
            self.free.push(slot);
            self.len -= 1;
            self.invalidate_around(voxel.key);
        }
        far.len()
    }

    fn add_voxel(&mut self, key: [i32; 3]) -> u32 {
        let voxel = Voxel { key, moments: Moments::default(), geometry: OnceLock::new(), changed: false };
        let slot = match self.free.pop() {
            Some(slot) => {
                self.voxels[slot as usize] = Some(voxel);
                slot
            }
            None => {
                self.voxels.push(Some(voxel));
                (self.voxels.len() - 1) as u32
            }
        };
        self.cells.insert(pack(key[0], key[1], key[2]), slot);
        let bucket = self.buckets.entry(bucket_of(key)).or_default();
        // A bucket is 2×2×2 voxels: it never holds more than 8.
        bucket.items[usize::from(bucket.len)] = (Vector3::zeros(), slot);
        bucket.len += 1;
        self.len += 1;
        slot
    }

    /// Forget the cached surfaces of voxel `key` and its 26 neighbours (their neighbourhoods changed).
    fn invalidate_around(&mut self, key: [i32; 3]) {
        let [x, y, z] = key;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(&j) = self.cells.get(&pack(x + dx, y + dy, z + dz))
                        && let Some(v) = self.voxels[j as usize].as_mut()
                    {
                        v.geometry.take();
                    }
                }
            }
        }
    }

    fn voxel(&self, slot: usize) -> &Voxel {
        // Slots handed out by `nearest` are live: the map is not changed while ICP runs (`&self`).
        self.voxels[slot].as_ref().unwrap_or_else(|| unreachable!("voxel slot {slot} is free"))
    }

    fn compute_geometry(&self, voxel: &Voxel) -> VoxelGeometry {
        let acc = neighbourhood(voxel.key, |key| {
            self.cells.get(&key).and_then(|&j| self.voxels[j as usize].as_ref()).map(|v| &v.moments)
        });
        VoxelGeometry::from_moments(&acc, self.config.min_points_for_normal.max(3))
    }
}

impl Target for VoxelMap {
    fn len(&self) -> usize {
        self.len
    }
    fn max_search_radius_m(&self) -> f32 {
        1.0 / self.inv_bucket
    }
    #[inline]
    fn nearest(&self, q: &Vector3<f32>, max_dist: f32) -> Option<(f32, u32)> {
        nearest_in_buckets(q, max_dist, self.inv_bucket, |key| self.buckets.get(&key).map(Bucket::items))
    }
    #[inline]
    fn point(&self, i: usize) -> Vector3<f32> {
        self.voxel(i).moments.mean().cast::<f32>()
    }
    #[inline]
    fn surface(&self, i: usize) -> Option<(Vector3<f32>, Matrix3<f32>)> {
        let voxel = self.voxel(i);
        voxel.geometry.get_or_init(|| self.compute_geometry(voxel)).surface
    }
}

/// One point (the first) per voxel of edge `voxel_m` (> 0, finite).
pub(crate) fn thin(points: &[[f32; 3]], voxel_m: f32) -> Vec<[f32; 3]> {
    let inv = 1.0 / voxel_m;
    let mut seen: KeyMap<()> = KeyMap::default();
    seen.reserve(points.len() / 2);
    points
        .iter()
        .filter(|p| {
            let c = cell_of(&Vector3::new(p[0], p[1], p[2]), inv);
            seen.insert(pack(c[0], c[1], c[2]), ()).is_none()
        })
        .copied()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Points on three planes (ground, two walls) and some clutter, `[x, y, z]` in metres around `center`.
    fn scene(seed: u64, n: usize, center: [f32; 3], half_m: f32) -> Vec<[f32; 3]> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|i| {
                let (a, b) = (rng.random_range(-half_m..half_m), rng.random_range(-half_m..half_m));
                let noise = rng.random_range(-0.01f32..0.01);
                let p = match i % 4 {
                    0 | 1 => [a, b, -1.7 + noise],
                    2 => [a, 6.0 + noise, b.abs() * 0.2],
                    _ => [
                        rng.random_range(-3.0..3.0),
                        rng.random_range(-3.0..3.0),
                        rng.random_range(-1.0..2.0),
                    ],
                };
                [p[0] + center[0], p[1] + center[1], p[2] + center[2]]
            })
            .collect()
    }

    /// Keeps every point it is given (insertion thinning below the noise, no cap in reach).
    fn keep_all() -> VoxelMapConfig {
        VoxelMapConfig { insert_voxel_m: 1e-4, max_points_per_voxel: 1_000_000, ..VoxelMapConfig::default() }
    }

    /// A voxel as the tests compare it: key, point count, centroid, surface.
    type VoxelState = ([i32; 3], u32, Vector3<f32>, Option<(Vector3<f32>, Matrix3<f32>)>);

    /// Every live voxel, with the surfaces computed (and cached).
    fn snapshot(map: &VoxelMap) -> Vec<VoxelState> {
        let mut out: Vec<_> = map
            .voxels
            .iter()
            .enumerate()
            .filter_map(|(slot, v)| {
                let v = v.as_ref()?;
                Some((v.key, v.moments.n, map.point(slot), map.surface(slot)))
            })
            .collect();
        out.sort_by_key(|e| e.0);
        out
    }

    /// A map updated scan by scan, with its normals computed (cached) between the updates, holds exactly what a
    /// map built in one go from the same points holds: the cache is refreshed wherever points changed.
    #[test]
    fn incremental_update_equals_rebuild() {
        let a = scene(1, 20_000, [0.0; 3], 15.0);
        let b = scene(2, 20_000, [4.0, 1.0, 0.0], 15.0);
        let map_from_scan = Isometry3::translation(0.3, -0.2, 0.1);
        let mut incremental = VoxelMap::new(keep_all()).unwrap();
        assert_eq!(incremental.insert(&a, &map_from_scan), a.len());
        let before = snapshot(&incremental); // fills the cache
        assert!(before.iter().filter(|e| e.3.is_some()).count() > 1000, "too few normals to prove anything");
        incremental.insert(&b, &map_from_scan);
        let mut rebuilt = VoxelMap::new(keep_all()).unwrap();
        let both: Vec<[f32; 3]> = a.iter().chain(&b).copied().collect();
        rebuilt.insert(&both, &map_from_scan);
        let (after, want) = (snapshot(&incremental), snapshot(&rebuilt));
        assert_eq!(after.len(), want.len());
        for (got, want) in after.iter().zip(&want) {
            assert_eq!(got, want);
        }
        // The second scan did change surfaces that had been cached after the first one.
        let after_by_key: std::collections::HashMap<[i32; 3], _> = after.iter().map(|e| (e.0, e.3)).collect();
        let changed = before.iter().filter(|x| after_by_key.get(&x.0).is_some_and(|s| *s != x.3)).count();
        assert!(changed > 100, "only {changed} cached surfaces changed");
    }

    /// A voxel takes at most `max_points_per_voxel` points, the first ones; the rest are refused.
    #[test]
    fn voxels_are_capped() {
        let config =
            VoxelMapConfig { max_points_per_voxel: 20, insert_voxel_m: 1e-4, ..VoxelMapConfig::default() };
        let mut map = VoxelMap::new(config).unwrap();
        let pts: Vec<[f32; 3]> = (0..50).map(|i| [0.1 + 0.005 * i as f32, 0.2, 0.3]).collect();
        assert_eq!(map.insert(&pts, &Isometry3::identity()), 20);
        assert_eq!(map.insert(&pts, &Isometry3::identity()), 0, "a full voxel took more points");
        assert_eq!((map.len(), map.points()), (1, 20));
        let want_x = pts[..20].iter().map(|p| f64::from(p[0])).sum::<f64>() / 20.0;
        let got = map.point(0);
        assert!((f64::from(got.x) - want_x).abs() < 1e-6, "centroid {got:?}, want x {want_x}");
    }

    /// Pruning drops exactly the voxels beyond the distance, and leaves what a map built from the kept voxels'
    /// points alone holds (surfaces at the edge included); queries see only live voxels, freed slots are reused.
    #[test]
    fn pruning_drops_far_voxels_and_equals_a_rebuild() {
        let config = VoxelMapConfig { max_distance_m: 12.0, ..keep_all() };
        let pts = scene(3, 30_000, [0.0; 3], 20.0);
        let mut map = VoxelMap::new(config.clone()).unwrap();
        map.insert(&pts, &Isometry3::identity());
        snapshot(&map); // fill the cache
        let position = Vector3::new(2.0, 0.0, 0.0);
        let total = map.len();
        let dropped = map.prune(&position);
        assert!(dropped > total / 4 && dropped < total, "dropped {dropped} of {total}");
        assert_eq!(map.len(), total - dropped);
        let kept = snapshot(&map);
        for e in &kept {
            assert!((e.2.cast::<f64>() - position).norm() <= 12.0 + 1e-4, "voxel {:?} was kept", e.0);
        }
        let inv = 1.0 / config.voxel_m;
        let live: std::collections::HashSet<[i32; 3]> = kept.iter().map(|e| e.0).collect();
        let near: Vec<[f32; 3]> = pts
            .iter()
            .filter(|p| live.contains(&cell_of(&Vector3::new(p[0], p[1], p[2]), inv)))
            .copied()
            .collect();
        let mut rebuilt = VoxelMap::new(config).unwrap();
        rebuilt.insert(&near, &Isometry3::identity());
        assert_eq!(kept, snapshot(&rebuilt));
        // Queries: equal to brute force over the live voxels, after new voxels took the freed slots.
        let far = scene(4, 5_000, [40.0, 0.0, 0.0], 3.0);
        map.insert(&far, &Isometry3::identity());
        assert!(map.voxels.len() < total + 2000, "freed slots were not reused");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let centroids: Vec<(usize, Vector3<f32>)> =
            (0..map.voxels.len()).filter(|&s| map.voxels[s].is_some()).map(|s| (s, map.point(s))).collect();
        let mut found = 0;
        for _ in 0..2000 {
            let q = Vector3::new(
                rng.random_range(-15.0f32..45.0),
                rng.random_range(-15.0f32..15.0),
                rng.random_range(-3.0f32..3.0),
            );
            let brute = centroids
                .iter()
                .map(|(s, c)| ((c - q).norm_squared(), *s as u32))
                .filter(|(d, _)| *d < 1.0)
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let got = map.nearest(&q, 1.0);
            assert_eq!(got, brute, "query {q:?}");
            found += usize::from(got.is_some());
        }
        assert!(found > 200, "too few queries found a neighbour ({found})");
    }

    #[test]
    fn bad_settings_are_an_error() {
        for config in [
            VoxelMapConfig { voxel_m: 0.0, ..VoxelMapConfig::default() },
            VoxelMapConfig { max_distance_m: f32::NAN, ..VoxelMapConfig::default() },
            VoxelMapConfig { max_points_per_voxel: 0, ..VoxelMapConfig::default() },
        ] {
            assert!(matches!(VoxelMap::new(config), Err(RegisterError::InvalidInput(_))));
        }
    }
}
