//! A bounding volume hierarchy over [`Primitive`]s: binned-SAH build, flat node array, nearest-hit traversal.
//!
//! Nodes hold their bounds in f32, rounded outwards and padded (`PAD_M`, plus a relative margin) so that the
//! f32 slab test never culls a box the exact (f64) ray enters; primitives are intersected in f64 from a
//! precomputed form (`Prepared`). The culling is conservative, so the nearest hit is the same as a brute-force
//! search (tested).

use crate::geom::{Aabb, Hit, Prepared, Primitive, Ray};

const LEAF_MAX: usize = 4;
const BINS: usize = 12;

/// Absolute padding of the f32 node bounds, metres: far above the f32 rounding of coordinates within ±10 km
/// (~0.5 mm) and far below any primitive size.
const PAD_M: f32 = 2e-3;

/// f32 box (node bounds).
#[derive(Debug, Clone, Copy)]
struct Box32 {
    min: [f32; 3],
    max: [f32; 3],
}

impl Box32 {
    /// Outward-rounded, padded copy of `b`.
    fn of(b: &Aabb) -> Self {
        let lo = |x: f64| {
            let x = x - (PAD_M as f64 + 1e-6 * x.abs());
            (x as f32).next_down()
        };
        let hi = |x: f64| {
            let x = x + (PAD_M as f64 + 1e-6 * x.abs());
            (x as f32).next_up()
        };
        Self {
            min: [lo(b.min[0]), lo(b.min[1]), lo(b.min[2])],
            max: [hi(b.max[0]), hi(b.max[1]), hi(b.max[2])],
        }
    }

    /// f32 slab test: entry distance when the ray meets the box within `[0, t_max]`.
    #[inline(always)]
    fn hit(&self, o: &[f32; 3], inv: &[f32; 3], t_max: f32) -> Option<f32> {
        // `inv` is finite (see `finite_inv`), so no NaN can arise and plain compares (minss/maxss) suffice.
        let tx0 = (self.min[0] - o[0]) * inv[0];
        let tx1 = (self.max[0] - o[0]) * inv[0];
        let ty0 = (self.min[1] - o[1]) * inv[1];
        let ty1 = (self.max[1] - o[1]) * inv[1];
        let tz0 = (self.min[2] - o[2]) * inv[2];
        let tz1 = (self.max[2] - o[2]) * inv[2];
        let t0 = fmax(fmax(fmin(tx0, tx1), fmin(ty0, ty1)), fmax(fmin(tz0, tz1), 0.0));
        let t1 = fmin(fmin(fmax(tx0, tx1), fmax(ty0, ty1)), fmin(fmax(tz0, tz1), t_max));
        (t0 <= t1).then_some(t0)
    }
}

#[inline(always)]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

#[inline(always)]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// 1/d in f32, with ±1e30 instead of ±inf for a zero component (so `0 · inv` is 0, never NaN; 1e30 · 1e4 m is
/// still finite in f32).
#[inline(always)]
fn finite_inv(d: f64) -> f32 {
    let inv = 1.0 / d as f32;
    if inv.is_finite() { inv } else { 1e30f32.copysign(inv) }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Box32,
    /// Leaf: first primitive index; inner: index of the right child (the left child follows the node).
    offset: u32,
    /// Leaf: primitive count (> 0); inner: 0.
    count: u16,
    /// Inner: split axis.
    axis: u8,
}

/// The acceleration structure plus the primitives it owns (reordered for locality).
#[derive(Debug, Clone)]
pub struct Bvh {
    nodes: Vec<Node>,
    prims: Vec<Primitive>,
    prepared: Vec<Prepared>,
    bounds: Aabb,
}

/// The nearest hit of a ray: the hit and the primitive it hit.
#[derive(Debug, Clone, Copy)]
pub struct NearestHit<'a> {
    /// Distance and normal.
    pub hit: Hit,
    /// The primitive.
    pub prim: &'a Primitive,
    /// Its index (stable for a given world).
    pub index: u32,
}

impl Bvh {
    /// Build over `prims`.
    pub fn build(prims: Vec<Primitive>) -> Self {
        let boxes: Vec<Aabb> = prims.iter().map(Primitive::aabb).collect();
        let centers: Vec<[f64; 3]> = boxes.iter().map(Aabb::center).collect();
        let mut idx: Vec<u32> = (0..prims.len() as u32).collect();
        let mut nodes = Vec::with_capacity(prims.len() / 2 + 1);
        let bounds = boxes.iter().fold(Aabb::EMPTY, |b, x| b.union(x));
        if !prims.is_empty() {
            build_rec(&boxes, &centers, &mut idx, 0, &mut nodes);
        }
        let ordered: Vec<Primitive> = idx.iter().map(|&i| prims[i as usize]).collect();
        let prepared = ordered.iter().map(Prepared::of).collect();
        Self { nodes, prims: ordered, prepared, bounds }
    }

    /// Number of primitives.
    pub fn len(&self) -> usize {
        self.prims.len()
    }

    /// True without primitives.
    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    /// The bounds of everything (empty box when empty).
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// The nearest hit closer than `t_max`.
    pub fn nearest(&self, ray: &Ray, t_max: f64) -> Option<NearestHit<'_>> {
        let root = self.nodes.first()?;
        let o = [ray.origin[0] as f32, ray.origin[1] as f32, ray.origin[2] as f32];
        let inv = [finite_inv(ray.dir[0]), finite_inv(ray.dir[1]), finite_inv(ray.dir[2])];
        // f32 culling bound for an f64 distance: a little beyond it, never below.
        let cull = |t: f64| (t as f32) * (1.0 + 1e-5) + PAD_M;
        let mut best_t = t_max;
        let mut best_cull = cull(t_max);
        let mut best: Option<(Hit, u32)> = None;
        root.bounds.hit(&o, &inv, best_cull)?;
        let mut stack = [(0u32, 0.0f32); 64];
        let mut sp = 0usize;
        let mut node_i = 0u32;
        'walk: loop {
            let node = &self.nodes[node_i as usize];
            if node.count > 0 {
                let first = node.offset as usize;
                for k in first..first + node.count as usize {
                    if let Some(h) = self.prepared[k].intersect(ray, best_t, k as u32) {
                        best_t = h.t;
                        best_cull = cull(best_t);
                        best = Some((h, k as u32));
                    }
                }
            } else {
                let (l, r) = (node_i + 1, node.offset);
                let tl = self.nodes[l as usize].bounds.hit(&o, &inv, best_cull);
                let tr = self.nodes[r as usize].bounds.hit(&o, &inv, best_cull);
                match (tl, tr) {
                    (Some(a), Some(b)) => {
                        let (near, far, t_far) = if a <= b { (l, r, b) } else { (r, l, a) };
                        if sp < stack.len() {
                            stack[sp] = (far, t_far);
                            sp += 1;
                        }
                        node_i = near;
                        continue 'walk;
                    }
                    (Some(_), None) => {
                        node_i = l;
                        continue 'walk;
                    }
                    (None, Some(_)) => {
                        node_i = r;
                        continue 'walk;
                    }
                    (None, None) => {}
                }
            }
            while sp > 0 {
                sp -= 1;
                let (n, t) = stack[sp];
                if t <= best_cull {
                    node_i = n;
                    continue 'walk;
                }
            }
            break;
        }
        best.map(|(hit, k)| NearestHit { hit, prim: &self.prims[k as usize], index: k })
    }
}

#[allow(clippy::needless_range_loop)]
fn build_rec(
    boxes: &[Aabb],
    centers: &[[f64; 3]],
    idx: &mut [u32],
    first: usize,
    nodes: &mut Vec<Node>,
) -> u32 {
    let node_i = nodes.len() as u32;
    let bounds = idx.iter().fold(Aabb::EMPTY, |b, &i| b.union(&boxes[i as usize]));
    nodes.push(Node { bounds: Box32::of(&bounds), offset: first as u32, count: idx.len() as u16, axis: 0 });
    if idx.len() <= LEAF_MAX {
        return node_i;
    }
    let cb = idx.iter().fold(Aabb::EMPTY, |b, &i| b.grow(centers[i as usize]));
    // Binned SAH over the three axes.
    let mut best: Option<(f64, usize, usize)> = None; // (cost, axis, split bin)
    for axis in 0..3 {
        let lo = cb.min[axis];
        let ext = cb.max[axis] - lo;
        if ext <= 1e-12 {
            continue;
        }
        let mut bin_box = [Aabb::EMPTY; BINS];
        let mut bin_n = [0usize; BINS];
        for &i in idx.iter() {
            let b = (((centers[i as usize][axis] - lo) / ext * BINS as f64) as usize).min(BINS - 1);
            bin_box[b] = bin_box[b].union(&boxes[i as usize]);
            bin_n[b] += 1;
        }
        let mut right_area = [0.0; BINS];
        let mut right_n = [0usize; BINS];
        let mut acc = Aabb::EMPTY;
        let mut n = 0;
        for b in (1..BINS).rev() {
            acc = acc.union(&bin_box[b]);
            n += bin_n[b];
            right_area[b] = acc.area();
            right_n[b] = n;
        }
        let mut acc = Aabb::EMPTY;
        let mut n = 0;
        for b in 0..BINS - 1 {
            acc = acc.union(&bin_box[b]);
            n += bin_n[b];
            if n == 0 || right_n[b + 1] == 0 {
                continue;
            }
            let cost = acc.area() * n as f64 + right_area[b + 1] * right_n[b + 1] as f64;
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, b));
            }
        }
    }
    let (axis, mid) = match best {
        Some((cost, axis, b)) => {
            let leaf_cost = bounds.area() * idx.len() as f64;
            if cost >= leaf_cost && idx.len() <= 16 {
                return node_i;
            }
            let lo = cb.min[axis];
            let ext = cb.max[axis] - lo;
            let mut m = partition(idx, |i| {
                (((centers[i as usize][axis] - lo) / ext * BINS as f64) as usize).min(BINS - 1) <= b
            });
            if m == 0 || m == idx.len() {
                m = idx.len() / 2;
            }
            (axis, m)
        }
        None => {
            if idx.len() <= u16::MAX as usize && idx.len() <= 16 {
                return node_i;
            }
            (0, idx.len() / 2)
        }
    };
    let (left, right) = idx.split_at_mut(mid);
    build_rec(boxes, centers, left, first, nodes);
    let right_i = build_rec(boxes, centers, right, first + mid, nodes);
    let node = &mut nodes[node_i as usize];
    node.offset = right_i;
    node.count = 0;
    node.axis = axis as u8;
    node_i
}

fn partition(idx: &mut [u32], pred: impl Fn(u32) -> bool) -> usize {
    let mut m = 0;
    for k in 0..idx.len() {
        if pred(idx[k]) {
            idx.swap(k, m);
            m += 1;
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Shape, normalize};
    use crate::rng::Rng;

    /// Random primitives around `offset` and rays from `offset + (0, 0, 1.7)`: the BVH's nearest hit equals a
    /// brute-force search over every primitive.
    fn bvh_matches_brute_force_at(offset: [f64; 3]) {
        let mut rng = Rng::new(3);
        let mut prims = Vec::new();
        for i in 0..500 {
            let c = [
                offset[0] + rng.range(-50.0, 50.0),
                offset[1] + rng.range(-50.0, 50.0),
                offset[2] + rng.range(-3.0, 5.0),
            ];
            let shape = match i % 4 {
                0 => Shape::Box {
                    center: c,
                    half: [rng.range(0.2, 3.0), rng.range(0.2, 3.0), rng.range(0.2, 3.0)],
                    yaw_rad: rng.range(0.0, 3.0),
                },
                1 => {
                    Shape::Cylinder { base: c, radius_m: rng.range(0.05, 1.0), height_m: rng.range(1.0, 6.0) }
                }
                2 => Shape::Ellipsoid {
                    center: c,
                    radii: [rng.range(0.3, 3.0), rng.range(0.3, 3.0), rng.range(0.3, 3.0)],
                },
                _ => Shape::Triangle { a: c, b: [c[0] + 2.0, c[1], c[2]], c: [c[0], c[1] + 2.0, c[2] + 1.0] },
            };
            prims.push(Primitive { shape, material: 0, label: i, free_path_m: 0.0 });
        }
        let bvh = Bvh::build(prims.clone());
        assert_eq!(bvh.len(), 500);
        let mut hits = 0;
        for k in 0..2000u64 {
            let dir = normalize([rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-0.4, 0.2)]);
            let ray = Ray { origin: [offset[0], offset[1], offset[2] + 1.7], dir, key: k };
            let brute = prims
                .iter()
                .filter_map(|p| p.intersect(&ray, 200.0, 0).map(|h| (h.t, p.label)))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let fast = bvh.nearest(&ray, 200.0).map(|h| (h.hit.t, h.prim.label));
            match (brute, fast) {
                (None, None) => {}
                (Some(a), Some(b)) => {
                    assert!((a.0 - b.0).abs() < 1e-9, "{a:?} {b:?}");
                    hits += 1;
                }
                other => panic!("mismatch {other:?} at offset {offset:?}"),
            }
        }
        assert!(hits > 200, "only {hits} of 2000 rays hit");
    }

    #[test]
    fn bvh_matches_brute_force() {
        bvh_matches_brute_force_at([0.0; 3]);
    }

    /// The f32 node bounds are padded for worlds up to ±10 km: far from the origin (where f32 rounding is ~0.5 mm)
    /// no hit may be culled.
    #[test]
    fn bvh_matches_brute_force_far_from_the_origin() {
        bvh_matches_brute_force_at([5000.0, -4000.0, 30.0]);
    }
}
