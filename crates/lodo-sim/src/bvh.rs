//! A bounding volume hierarchy over [`Primitive`]s: binned-SAH build, flat node array, nearest-hit traversal.

use crate::geom::{Aabb, Hit, Primitive, Ray};

const LEAF_MAX: usize = 4;
const BINS: usize = 12;

#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Aabb,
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
        if !prims.is_empty() {
            build_rec(&boxes, &centers, &mut idx, 0, &mut nodes);
        }
        let ordered: Vec<Primitive> = idx.iter().map(|&i| prims[i as usize]).collect();
        Self { nodes, prims: ordered }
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
        self.nodes.first().map_or(Aabb::EMPTY, |n| n.bounds)
    }

    /// The nearest hit closer than `t_max`.
    pub fn nearest(&self, ray: &Ray, t_max: f64) -> Option<NearestHit<'_>> {
        let root = self.nodes.first()?;
        let inv = [1.0 / ray.dir[0], 1.0 / ray.dir[1], 1.0 / ray.dir[2]];
        let mut best_t = t_max;
        let mut best: Option<(Hit, u32)> = None;
        root.bounds.hit(ray.origin, inv, best_t)?;
        let mut stack = [(0u32, 0.0f64); 64];
        let mut sp = 0usize;
        let mut node_i = 0u32;
        'walk: loop {
            let node = &self.nodes[node_i as usize];
            if node.count > 0 {
                let first = node.offset as usize;
                for k in first..first + node.count as usize {
                    if let Some(h) = self.prims[k].intersect(ray, best_t, k as u32) {
                        best_t = h.t;
                        best = Some((h, k as u32));
                    }
                }
            } else {
                let (l, r) = (node_i + 1, node.offset);
                let tl = self.nodes[l as usize].bounds.hit(ray.origin, inv, best_t);
                let tr = self.nodes[r as usize].bounds.hit(ray.origin, inv, best_t);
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
                if t < best_t {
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
    nodes.push(Node { bounds, offset: first as u32, count: idx.len() as u16, axis: 0 });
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

    #[test]
    fn bvh_matches_brute_force() {
        let mut rng = Rng::new(3);
        let mut prims = Vec::new();
        for i in 0..500 {
            let c = [rng.range(-50.0, 50.0), rng.range(-50.0, 50.0), rng.range(-3.0, 5.0)];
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
        for k in 0..2000u64 {
            let dir = normalize([rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-0.4, 0.2)]);
            let ray = Ray { origin: [0.0, 0.0, 1.7], dir, key: k };
            let brute = prims
                .iter()
                .filter_map(|p| p.intersect(&ray, 200.0, 0).map(|h| (h.t, p.label)))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let fast = bvh.nearest(&ray, 200.0).map(|h| (h.hit.t, h.prim.label));
            match (brute, fast) {
                (None, None) => {}
                (Some(a), Some(b)) => assert!((a.0 - b.0).abs() < 1e-9, "{a:?} {b:?}"),
                other => panic!("mismatch {other:?}"),
            }
        }
    }
}
