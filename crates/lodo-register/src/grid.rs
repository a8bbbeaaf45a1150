//! Scans prepared for ICP: range filtering, a voxel hash grid of per-voxel moments (centroid, local covariance,
//! normal) used as the *target*, and a coarser voxel downsampling used as the *source*.
//!
//! The grid is the nearest-neighbour structure: a voxel hash map suits LiDAR (sparse, large extent, near-uniform
//! density after downsampling), builds in one pass, and answers fixed-radius queries by visiting the query's own
//! bucket, then only the neighbouring buckets nearer than the best match so far. Each target voxel stores the
//! centroid of the raw points in it; its normal and covariance come from the moments of the voxel and its 26
//! neighbours (a 3-voxel box, using every point given, not just the downsampled ones: a raw scan's points, or for
//! `IcpOdometry`'s local map its scans thinned to one point per 0.3 m voxel), computed the first time ICP matches
//! the voxel (most target voxels never are: 20 % fewer instructions per registration on kitti-mini 04, same
//! results).

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::{Matrix3, Vector3};

use crate::{RegisterError, Result};

/// How a scan is filtered and downsampled.
#[derive(Debug, Clone, PartialEq)]
pub struct PrepareConfig {
    /// Points nearer than this to the sensor are dropped (the vehicle itself, ground next to it), metres.
    pub min_range_m: f32,
    /// Points farther than this are dropped (sparse, noisy), metres.
    pub max_range_m: f32,
    /// Voxel edge of the target grid (centroids, normals), metres.
    pub target_voxel_m: f32,
    /// Voxel edge of the source downsampling (first point per voxel), metres.
    pub source_voxel_m: f32,
    /// Minimum raw points in a voxel's 3×3×3 neighbourhood for a normal/covariance.
    pub min_points_for_normal: u32,
}

impl Default for PrepareConfig {
    fn default() -> Self {
        Self {
            min_range_m: 2.0,
            max_range_m: 100.0,
            target_voxel_m: 0.5,
            source_voxel_m: 1.0,
            min_points_for_normal: 6,
        }
    }
}

/// Multiplicative hash of a packed voxel key (the std SipHash is several times slower here).
#[derive(Default, Clone, Copy)]
pub(crate) struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0.rotate_left(5) ^ u64::from(*b)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u64(&mut self, v: u64) {
        let h = (self.0 ^ v).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.0 = h ^ (h >> 29);
    }
}

pub(crate) type KeyMap<V> = HashMap<u64, V, BuildHasherDefault<KeyHasher>>;

/// Pack integer voxel coordinates (21 bits each, ±1 048 576 voxels) into one key.
#[inline]
pub(crate) fn pack(x: i32, y: i32, z: i32) -> u64 {
    const M: u64 = (1 << 21) - 1;
    ((x as u64 & M) << 42) | ((y as u64 & M) << 21) | (z as u64 & M)
}

#[inline]
pub(crate) fn cell_of(p: &Vector3<f32>, inv: f32) -> [i32; 3] {
    [floor_i32(p.x * inv), floor_i32(p.y * inv), floor_i32(p.z * inv)]
}

/// `x.floor() as i32` without the `floorf` library call that baseline x86-64 makes of it (a tenth of an ICP
/// run's time): truncate, then step down where truncation rounded a negative value up. Equal to the original
/// for every finite `x`, saturating the same way outside the `i32` range.
#[inline]
fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    if (i as f32) > x { i.saturating_sub(1) } else { i }
}

#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Moments {
    pub(crate) n: u32,
    s: [f64; 3],
    ss: [f64; 6], // xx xy xz yy yz zz
}

impl Moments {
    pub(crate) fn add_point(&mut self, p: &Vector3<f64>) {
        self.n += 1;
        for i in 0..3 {
            self.s[i] += p[i];
        }
        self.ss[0] += p.x * p.x;
        self.ss[1] += p.x * p.y;
        self.ss[2] += p.x * p.z;
        self.ss[3] += p.y * p.y;
        self.ss[4] += p.y * p.z;
        self.ss[5] += p.z * p.z;
    }
    pub(crate) fn add(&mut self, o: &Moments) {
        self.n += o.n;
        for i in 0..3 {
            self.s[i] += o.s[i];
        }
        for i in 0..6 {
            self.ss[i] += o.ss[i];
        }
    }
    pub(crate) fn mean(&self) -> Vector3<f64> {
        Vector3::new(self.s[0], self.s[1], self.s[2]) / f64::from(self.n)
    }
    fn covariance(&self) -> Matrix3<f64> {
        let n = f64::from(self.n);
        let m = self.mean();
        let e = Matrix3::new(
            self.ss[0], self.ss[1], self.ss[2], self.ss[1], self.ss[3], self.ss[4], self.ss[2], self.ss[4],
            self.ss[5],
        ) / n;
        e - m * m.transpose()
    }
}

/// Smallest eigenvalue's unit eigenvector of a symmetric 3×3 matrix, with the smallest and middle eigenvalues
/// (closed form, Smith 1961: an order of magnitude faster than an iterative solver; this runs per voxel).
fn smallest_eigen(a: &Matrix3<f64>) -> Option<(Vector3<f64>, f64, f64)> {
    let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let q = a.trace() / 3.0;
    let p2 = (a[(0, 0)] - q).powi(2) + (a[(1, 1)] - q).powi(2) + (a[(2, 2)] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if !(p.is_finite() && p > 1e-12) {
        return None; // isotropic (or zero): no preferred direction
    }
    let b = (a - Matrix3::identity() * q) / p;
    let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let l_max = q + 2.0 * p * phi.cos();
    let l_min = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
    let l_mid = 3.0 * q - l_max - l_min;
    let m = a - Matrix3::identity() * l_min;
    let (r0, r1, r2) = (m.row(0).transpose(), m.row(1).transpose(), m.row(2).transpose());
    let c = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
    let best = c.iter().max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()))?;
    let norm = best.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return None;
    }
    Some((best / norm, l_min, l_mid))
}

/// A scan ready for ICP, both as target (voxel grid with normals) and as source (downsampled points).
#[derive(Debug, Clone)]
pub struct PreparedScan {
    /// Per target voxel: centroid of its raw points.
    pub(crate) centroids: Vec<Vector3<f32>>,
    /// Per target voxel: normal and GICP covariance of its 3×3×3 neighbourhood, computed the first time ICP
    /// asks for them ([`Self::geometry`]): most voxels of a target are never matched.
    geometry: Vec<std::sync::OnceLock<VoxelGeometry>>,
    /// Per target voxel: moments of its raw points.
    moments: Vec<Moments>,
    /// Per target voxel: integer voxel coordinates.
    keys: Vec<[i32; 3]>,
    /// Voxel coordinates → voxel index.
    cells: KeyMap<u32>,
    /// Minimum raw points of a neighbourhood for a normal.
    min_points_for_normal: u32,
    /// Source points (one raw point per source voxel).
    pub(crate) source: Vec<Vector3<f32>>,
    /// For each source point, the target voxel it lies in (for its own covariance in GICP).
    pub(crate) source_cell: Vec<u32>,
    /// Search buckets: voxels of twice the target voxel edge, each a range of `bucket_items`.
    pub(crate) inv_bucket: f32,
    pub(crate) buckets: KeyMap<(u32, u32)>,
    /// Target voxels grouped by bucket: centroid (copied, so a query reads one contiguous run) and voxel index.
    pub(crate) bucket_items: Vec<(Vector3<f32>, u32)>,
    /// Mean range of the source points, metres (scales rotation against translation).
    pub(crate) mean_range_m: f64,
    /// Raw points kept after range filtering.
    pub(crate) kept_points: usize,
}

/// A voxel's local surface: unit normal of its 3×3×3 neighbourhood and the GICP covariance, eigenvalues
/// regularised to (ε, 1, 1); `None` when the neighbourhood has too few points or no preferred direction.
#[derive(Debug, Clone, Copy)]
pub(crate) struct VoxelGeometry {
    pub(crate) surface: Option<(Vector3<f32>, Matrix3<f32>)>,
}

/// GICP regularisation: covariance eigenvalues become (ε, 1, 1) (Segal et al.).
pub const GICP_EPSILON: f64 = 1e-3;

impl VoxelGeometry {
    /// The surface of a neighbourhood with these moments (`None` below `min_points` points or without a
    /// preferred direction).
    pub(crate) fn from_moments(acc: &Moments, min_points: u32) -> Self {
        if acc.n < min_points {
            return Self { surface: None };
        }
        let Some((n, l_min, l_mid)) = smallest_eigen(&acc.covariance()) else {
            return Self { surface: None };
        };
        if !(l_mid > 1e-8 && l_min.is_finite()) {
            return Self { surface: None };
        }
        // V diag(ε, 1, 1) Vᵀ = I − (1 − ε) n nᵀ.
        let reg = Matrix3::identity() - n * n.transpose() * (1.0 - GICP_EPSILON);
        Self { surface: Some((n.cast::<f32>(), reg.cast::<f32>())) }
    }
}

/// The moments of voxel `key` and its 26 neighbours (a 3-voxel box); `moments_of` looks a packed key up.
pub(crate) fn neighbourhood<'a>(key: [i32; 3], moments_of: impl Fn(u64) -> Option<&'a Moments>) -> Moments {
    let [x, y, z] = key;
    let mut acc = Moments::default();
    for dx in -1..=1 {
        for dy in -1..=1 {
            for dz in -1..=1 {
                if let Some(m) = moments_of(pack(x + dx, y + dy, z + dz)) {
                    acc.add(m);
                }
            }
        }
    }
    acc
}

/// What ICP registers against: target points (voxel centroids) with a nearest-neighbour query and their local
/// surfaces. [`PreparedScan`] (one scan, or the window of the last scans) and [`crate::VoxelMap`] (the persistent
/// local map) are both targets.
pub(crate) trait Target: Sync {
    /// Number of target points.
    fn len(&self) -> usize;
    /// The largest search radius [`Self::nearest`] answers exactly, metres.
    fn max_search_radius_m(&self) -> f32;
    /// Nearest target point within `max_dist` of `q`: (squared distance, index).
    fn nearest(&self, q: &Vector3<f32>, max_dist: f32) -> Option<(f32, u32)>;
    /// Target point `i`.
    fn point(&self, i: usize) -> Vector3<f32>;
    /// The local surface at target point `i`.
    fn surface(&self, i: usize) -> Option<(Vector3<f32>, Matrix3<f32>)>;
}

impl Target for PreparedScan {
    fn len(&self) -> usize {
        self.target_len()
    }
    fn max_search_radius_m(&self) -> f32 {
        PreparedScan::max_search_radius_m(self)
    }
    #[inline]
    fn nearest(&self, q: &Vector3<f32>, max_dist: f32) -> Option<(f32, u32)> {
        PreparedScan::nearest(self, q, max_dist)
    }
    #[inline]
    fn point(&self, i: usize) -> Vector3<f32> {
        self.centroids[i]
    }
    #[inline]
    fn surface(&self, i: usize) -> Option<(Vector3<f32>, Matrix3<f32>)> {
        self.geometry(i).surface
    }
}

/// Nearest item within `max_dist` of `q` over search buckets of edge `1 / inv_bucket` (`items(key)`: the
/// (point, index) items of the bucket with that packed key): (squared distance, index). Visits the query's own
/// bucket first, then only those neighbouring buckets whose box is nearer than the best match so far; equal
/// distances go to the lower index, so the answer does not depend on visit order.
#[inline]
pub(crate) fn nearest_in_buckets<'a>(
    q: &Vector3<f32>,
    max_dist: f32,
    inv_bucket: f32,
    items: impl Fn(u64) -> Option<&'a [(Vector3<f32>, u32)]>,
) -> Option<(f32, u32)> {
    let lo = cell_of(&(q - Vector3::repeat(max_dist)), inv_bucket);
    let hi = cell_of(&(q + Vector3::repeat(max_dist)), inv_bucket);
    let own = cell_of(q, inv_bucket);
    let mut best = max_dist * max_dist;
    let mut best_idx = None;
    let mut visit = |x: i32, y: i32, z: i32, best: &mut f32| {
        if let Some(bucket) = items(pack(x, y, z)) {
            for (c, j) in bucket {
                let d = (c - q).norm_squared();
                if d < *best || (d == *best && best_idx.is_some_and(|b| *j < b)) {
                    *best = d;
                    best_idx = Some(*j);
                }
            }
        }
    };
    visit(own[0], own[1], own[2], &mut best);
    let edge = 1.0 / inv_bucket;
    // Squared distance from q to the slab of bucket index `i` along one axis (0 inside it).
    let gap2 = |i: i32, own_i: i32, qi: f32| -> f32 {
        let g = if i < own_i {
            qi - (i + 1) as f32 * edge
        } else if i > own_i {
            i as f32 * edge - qi
        } else {
            0.0
        };
        let g = g.max(0.0);
        g * g
    };
    for x in lo[0]..=hi[0] {
        let gx = gap2(x, own[0], q.x);
        if gx >= best {
            continue;
        }
        for y in lo[1]..=hi[1] {
            let gxy = gx + gap2(y, own[1], q.y);
            if gxy >= best {
                continue;
            }
            for z in lo[2]..=hi[2] {
                if [x, y, z] == own {
                    continue;
                }
                if gxy + gap2(z, own[2], q.z) >= best {
                    continue;
                }
                visit(x, y, z, &mut best);
            }
        }
    }
    best_idx.map(|j| (best, j))
}

impl PreparedScan {
    /// Filter and voxelise one scan (`[x, y, z]` in its LiDAR frame, metres) as target and source; voxel normals
    /// are computed when ICP first matches a voxel. Non-finite points are skipped. An empty result is allowed
    /// here; registering against it gives [`RegisterError::EmptyScan`].
    pub fn new(points: impl IntoIterator<Item = [f32; 3]>, config: &PrepareConfig) -> Result<Self> {
        Self::build(points, config, true)
    }

    /// As [`Self::new`], for a scan that is only ever registered against (a target, such as `IcpOdometry`'s
    /// local map): the same grid, no source points (it saves a hash insert per voxel). Registering it as the
    /// source gives [`RegisterError::EmptyScan`].
    pub fn target_only(points: impl IntoIterator<Item = [f32; 3]>, config: &PrepareConfig) -> Result<Self> {
        Self::build(points, config, false)
    }

    fn build(
        points: impl IntoIterator<Item = [f32; 3]>,
        config: &PrepareConfig,
        with_source: bool,
    ) -> Result<Self> {
        let ok = |v: f32| v.is_finite() && v > 0.0;
        if !(ok(config.target_voxel_m)
            && ok(config.source_voxel_m)
            && config.max_range_m > config.min_range_m)
        {
            return Err(RegisterError::InvalidInput(format!("bad scan preparation settings: {config:?}")));
        }
        let inv_cell = 1.0 / config.target_voxel_m;
        let inv_src = 1.0 / config.source_voxel_m;
        let (min2, max2) = (config.min_range_m.powi(2), config.max_range_m.powi(2));
        let mut cells: KeyMap<u32> = KeyMap::default();
        let mut moments: Vec<Moments> = Vec::new();
        let mut keys: Vec<[i32; 3]> = Vec::new();
        let mut src_seen: KeyMap<()> = KeyMap::default();
        let mut source = Vec::new();
        let mut source_cell = Vec::new();
        let mut kept = 0usize;
        let mut first_points: Vec<Vector3<f32>> = Vec::new();
        let mut last = (u64::MAX, 0u32);
        let points = points.into_iter();
        cells.reserve(points.size_hint().0 / 6);
        for p in points {
            let v = Vector3::new(p[0], p[1], p[2]);
            let r2 = v.norm_squared();
            if !r2.is_finite() || r2 < min2 || r2 > max2 {
                continue;
            }
            kept += 1;
            let c = cell_of(&v, inv_cell);
            let next = moments.len() as u32;
            let key = pack(c[0], c[1], c[2]);
            // Scans come ordered along the rings: consecutive points usually share a voxel, skip the hash then.
            let idx = if key == last.0 && next > 0 { last.1 } else { *cells.entry(key).or_insert(next) };
            last = (key, idx);
            if idx == next {
                moments.push(Moments::default());
                keys.push(c);
            }
            moments[idx as usize].add_point(&v.cast::<f64>());
            if idx == next && with_source {
                first_points.push(v);
            }
        }
        // Source: the first raw point of each source voxel, visiting target voxels in creation order (one hash
        // insert per target voxel instead of per raw point).
        for (idx, v) in first_points.iter().enumerate() {
            let s = cell_of(v, inv_src);
            if src_seen.insert(pack(s[0], s[1], s[2]), ()).is_none() {
                source.push(*v);
                source_cell.push(idx as u32);
            }
        }
        let centroids: Vec<Vector3<f32>> = moments.iter().map(|m| m.mean().cast::<f32>()).collect();
        let geometry = (0..centroids.len()).map(|_| std::sync::OnceLock::new()).collect();
        let mean_range_m = if source.is_empty() {
            0.0
        } else {
            source.iter().map(|p| f64::from(p.norm())).sum::<f64>() / source.len() as f64
        };
        // Search buckets of 2× the voxel edge: a query of radius ≤ 2 voxels visits at most 27 buckets (8 when the
        // radius is ≤ 1 voxel) instead of up to 125 voxels.
        let inv_bucket = inv_cell * 0.5;
        let mut keyed: Vec<(u64, u32)> = centroids
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let b = cell_of(c, inv_bucket);
                (pack(b[0], b[1], b[2]), i as u32)
            })
            .collect();
        keyed.sort_unstable();
        let mut buckets: KeyMap<(u32, u32)> = KeyMap::default();
        let mut bucket_items = Vec::with_capacity(keyed.len());
        let mut start = 0usize;
        while start < keyed.len() {
            let key = keyed[start].0;
            let mut end = start;
            while end < keyed.len() && keyed[end].0 == key {
                let j = keyed[end].1;
                bucket_items.push((centroids[j as usize], j));
                end += 1;
            }
            buckets.insert(key, (start as u32, (end - start) as u32));
            start = end;
        }
        Ok(Self {
            inv_bucket,
            buckets,
            bucket_items,
            centroids,
            geometry,
            moments,
            keys,
            cells,
            min_points_for_normal: config.min_points_for_normal.max(3),
            source,
            source_cell,
            mean_range_m,
            kept_points: kept,
        })
    }

    /// The local surface of target voxel `i` (computed once, on first use; thread-safe).
    #[inline]
    pub(crate) fn geometry(&self, i: usize) -> &VoxelGeometry {
        self.geometry[i].get_or_init(|| self.compute_geometry(i))
    }

    fn compute_geometry(&self, i: usize) -> VoxelGeometry {
        let acc = neighbourhood(self.keys[i], |key| self.cells.get(&key).map(|&j| &self.moments[j as usize]));
        VoxelGeometry::from_moments(&acc, self.min_points_for_normal)
    }

    /// Number of target voxels.
    pub fn target_len(&self) -> usize {
        self.centroids.len()
    }
    /// Number of source points.
    pub fn source_len(&self) -> usize {
        self.source.len()
    }
    /// Raw points kept after range filtering.
    pub fn kept_points(&self) -> usize {
        self.kept_points
    }

    /// The largest search radius `Self::nearest` answers exactly (two voxel edges), metres.
    pub fn max_search_radius_m(&self) -> f32 {
        1.0 / self.inv_bucket
    }

    /// Nearest target centroid within `max_dist` (≤ [`Self::max_search_radius_m`]) of `q`: (squared distance,
    /// voxel index). Visits the query's own bucket first, then only those neighbouring buckets whose box is
    /// nearer than the best match so far (4.9 hash look-ups per query on kitti-mini instead of 8–27).
    #[inline]
    pub(crate) fn nearest(&self, q: &Vector3<f32>, max_dist: f32) -> Option<(f32, u32)> {
        nearest_in_buckets(q, max_dist, self.inv_bucket, |key| {
            self.buckets
                .get(&key)
                .map(|&(start, len)| &self.bucket_items[start as usize..(start + len) as usize])
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn floor_i32_equals_floor() {
        let specials = [0.0f32, -0.0, 0.5, -0.5, 1.0, -1.0, 1e-30, -1e-30, 2.5e9, -2.5e9, f32::MAX, f32::MIN];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let randoms = (0..10_000).map(|_| rng.random_range(-5000.0f32..5000.0));
        for x in specials.into_iter().chain(randoms) {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
        }
        for k in -300..300 {
            let x = k as f32 * 0.25; // exact multiples of the voxel edges
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
            assert_eq!(floor_i32(x.next_down()), x.next_down().floor() as i32, "{x}");
        }
    }

    /// The pruned bucket search returns exactly what a brute-force scan of all centroids returns, for query
    /// radii from a tenth of a voxel up to the largest radius it answers, including queries on bucket faces.
    #[test]
    fn nearest_matches_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let points: Vec<[f32; 3]> = (0..12000)
            .map(|_| {
                [rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0), rng.random_range(-2.0..2.0)]
            })
            .collect();
        let scan = PreparedScan::new(points, &PrepareConfig { min_range_m: 0.0, ..PrepareConfig::default() })
            .expect("valid settings");
        let max_r = scan.max_search_radius_m();
        let mut checked = 0;
        for i in 0..3000 {
            let mut q = Vector3::new(
                rng.random_range(-21.0f32..21.0),
                rng.random_range(-21.0f32..21.0),
                rng.random_range(-3.0f32..3.0),
            );
            if i % 3 == 0 {
                q.x = q.x.round(); // on a bucket face
            }
            let r = rng.random_range(0.1 * max_r..=max_r);
            let brute = scan
                .centroids
                .iter()
                .enumerate()
                .map(|(j, c)| ((c - q).norm_squared(), j as u32))
                .filter(|(d, _)| *d < r * r)
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let got = scan.nearest(&q, r);
            // The same distance and, on ties, the same (lowest) voxel index.
            assert_eq!(got, brute, "query {q:?} radius {r}");
            checked += usize::from(got.is_some());
        }
        assert!(checked > 1000, "too few queries found a neighbour ({checked}): the test would prove little");
    }
}
