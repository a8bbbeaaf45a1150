//! Geometric primitives and their ray intersections.
//!
//! The world is made of four primitive kinds: triangles (ground, roofs), boxes rotated about the vertical axis
//! (buildings, facade parts, curbs, cars, fences), vertical cylinders (poles, trunks) and axis-aligned ellipsoids
//! (canopies, bodies). Boxes and ellipsoids can be *porous* (foliage, hedges, railings): a ray entering one travels
//! an exponentially distributed free path before it hits a leaf, and may pass through unhit.

use crate::rng::{hash, unit_f64};

/// Cell size of the porous media's fixed structure, metres (a leaf clump).
const POROUS_CELL_M: f64 = 0.15;

/// Cell size of the fixed see-through pattern of window panes, metres.
const PANE_CELL_M: f64 = 0.3;

/// The cell of edge `cell_m` holding the point at distance `t` along `ray`, as hash inputs (the fixed random
/// structure of porous media and window panes).
#[inline]
fn cell_at(ray: &Ray, t: f64, cell_m: f64) -> [u64; 3] {
    std::array::from_fn(|a| ((ray.origin[a] + t * ray.dir[a]) / cell_m).floor() as i64 as u64)
}

/// A 3-vector of f64 (kept as plain arrays: the hot loop wants no abstraction cost).
pub type V3 = [f64; 3];

#[inline]
pub(crate) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub(crate) fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub(crate) fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
#[inline]
pub(crate) fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
#[inline]
pub(crate) fn normalize(a: V3) -> V3 {
    let n = norm(a);
    if n > 0.0 { [a[0] / n, a[1] / n, a[2] / n] } else { [0.0, 0.0, 1.0] }
}

/// A ray: origin, unit direction and a per-ray random key (for porous media).
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    /// Origin (world frame, metres).
    pub origin: V3,
    /// Unit direction.
    pub dir: V3,
    /// Per-ray random key.
    pub key: u64,
}

/// An axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: V3,
    /// Maximum corner.
    pub max: V3,
}

impl Aabb {
    /// The empty box (union identity).
    pub const EMPTY: Aabb = Aabb { min: [f64::INFINITY; 3], max: [f64::NEG_INFINITY; 3] };

    /// The union of two boxes.
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: [self.min[0].min(o.min[0]), self.min[1].min(o.min[1]), self.min[2].min(o.min[2])],
            max: [self.max[0].max(o.max[0]), self.max[1].max(o.max[1]), self.max[2].max(o.max[2])],
        }
    }

    /// Grow to contain a point.
    pub fn grow(&self, p: V3) -> Aabb {
        self.union(&Aabb { min: p, max: p })
    }

    /// Centre.
    pub fn center(&self) -> V3 {
        [
            (self.min[0] + self.max[0]) * 0.5,
            (self.min[1] + self.max[1]) * 0.5,
            (self.min[2] + self.max[2]) * 0.5,
        ]
    }

    /// Surface area (0 for an empty box).
    pub fn area(&self) -> f64 {
        let d = sub(self.max, self.min);
        if d[0] < 0.0 || d[1] < 0.0 || d[2] < 0.0 {
            return 0.0;
        }
        2.0 * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0])
    }

    /// Slab test with a precomputed inverse direction; returns the entry distance when the ray hits within
    /// `[0, t_max]`.
    #[inline]
    pub fn hit(&self, origin: V3, inv_dir: V3, t_max: f64) -> Option<f64> {
        let tx0 = (self.min[0] - origin[0]) * inv_dir[0];
        let tx1 = (self.max[0] - origin[0]) * inv_dir[0];
        let ty0 = (self.min[1] - origin[1]) * inv_dir[1];
        let ty1 = (self.max[1] - origin[1]) * inv_dir[1];
        let tz0 = (self.min[2] - origin[2]) * inv_dir[2];
        let tz1 = (self.max[2] - origin[2]) * inv_dir[2];
        let t0 = tx0.min(tx1).max(ty0.min(ty1)).max(tz0.min(tz1)).max(0.0);
        let t1 = tx0.max(tx1).min(ty0.max(ty1)).min(tz0.max(tz1)).min(t_max);
        (t0 <= t1).then_some(t0)
    }
}

/// The shape of a primitive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A triangle with vertices `a`, `b`, `c`.
    Triangle {
        /// First vertex.
        a: V3,
        /// Second vertex.
        b: V3,
        /// Third vertex.
        c: V3,
    },
    /// A box rotated by `yaw_rad` about the vertical axis through `center`.
    Box {
        /// Centre.
        center: V3,
        /// Half extents along the box's own x, y, z.
        half: V3,
        /// Rotation about +z.
        yaw_rad: f64,
    },
    /// A vertical cylinder from `base` up by `height_m`.
    Cylinder {
        /// Centre of the bottom disc.
        base: V3,
        /// Radius.
        radius_m: f64,
        /// Height.
        height_m: f64,
    },
    /// An axis-aligned ellipsoid.
    Ellipsoid {
        /// Centre.
        center: V3,
        /// Semi-axes.
        radii: V3,
    },
}

/// A primitive of the world: shape, material index, SemanticKITTI label (class | instance << 16) and, for porous
/// media, the mean free path of a ray inside it (negative: a see-through surface that lets that share of the rays
/// pass).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitive {
    /// Geometry.
    pub shape: Shape,
    /// Index into [`crate::material::MATERIALS`].
    pub material: u16,
    /// SemanticKITTI label: class id in the lower 16 bits, instance id in the upper 16.
    pub label: u32,
    /// Mean free path inside the volume in metres; 0 for a solid surface; negative for a see-through surface
    /// (window pane) that lets the share `-free_path_m` of the rays through.
    pub free_path_m: f32,
}

/// A ray hit: distance and the unit surface normal (facing the ray).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray.
    pub t: f64,
    /// Unit normal, oriented against the ray.
    pub normal: V3,
}

impl Primitive {
    /// The bounding box.
    pub fn aabb(&self) -> Aabb {
        match self.shape {
            Shape::Triangle { a, b, c } => Aabb { min: a, max: a }.grow(b).grow(c),
            Shape::Box { center, half, yaw_rad } => {
                let (s, co) = yaw_rad.sin_cos();
                let ex = (half[0] * co).abs() + (half[1] * s).abs();
                let ey = (half[0] * s).abs() + (half[1] * co).abs();
                Aabb {
                    min: [center[0] - ex, center[1] - ey, center[2] - half[2]],
                    max: [center[0] + ex, center[1] + ey, center[2] + half[2]],
                }
            }
            Shape::Cylinder { base, radius_m, height_m } => Aabb {
                min: [base[0] - radius_m, base[1] - radius_m, base[2]],
                max: [base[0] + radius_m, base[1] + radius_m, base[2] + height_m],
            },
            Shape::Ellipsoid { center, radii } => Aabb { min: sub(center, radii), max: add(center, radii) },
        }
    }

    /// Intersect with a ray within `(t_min, t_max)`. `prim_id` seeds the porous free path.
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_max: f64, prim_id: u32) -> Option<Hit> {
        Prepared::of(self).intersect(ray, t_max, prim_id)
    }
}

/// A primitive in the form the hot loop wants: triangle edges and normal, box yaw sine/cosine precomputed
/// (bit-identical results to computing them per ray).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prepared {
    shape: PreparedShape,
    free_path_m: f32,
}

#[derive(Debug, Clone, Copy)]
enum PreparedShape {
    Tri { a: V3, e1: V3, e2: V3, n: V3 },
    Box { center: V3, half: V3, s: f64, c: f64 },
    Cyl { base: V3, r: f64, h: f64 },
    Ell { center: V3, radii: V3 },
}

impl Prepared {
    /// Precompute what every ray would otherwise recompute.
    #[inline]
    pub(crate) fn of(p: &Primitive) -> Self {
        let shape = match p.shape {
            Shape::Triangle { a, b, c } => {
                let e1 = sub(b, a);
                let e2 = sub(c, a);
                PreparedShape::Tri { a, e1, e2, n: normalize(cross(e1, e2)) }
            }
            Shape::Box { center, half, yaw_rad } => {
                let (s, c) = yaw_rad.sin_cos();
                PreparedShape::Box { center, half, s, c }
            }
            Shape::Cylinder { base, radius_m, height_m } => {
                PreparedShape::Cyl { base, r: radius_m, h: height_m }
            }
            Shape::Ellipsoid { center, radii } => PreparedShape::Ell { center, radii },
        };
        Self { shape, free_path_m: p.free_path_m }
    }

    /// As [`Primitive::intersect`].
    #[inline]
    pub(crate) fn intersect(&self, ray: &Ray, t_max: f64, prim_id: u32) -> Option<Hit> {
        let hit = match self.shape {
            PreparedShape::Tri { a, e1, e2, n } => tri_hit(ray, a, e1, e2, n),
            PreparedShape::Box { center, half, s, c } => box_hit(ray, center, half, s, c),
            PreparedShape::Cyl { base, r, h } => cyl_hit(ray, base, r, h),
            PreparedShape::Ell { center, radii } => ell_hit(ray, center, radii),
        }?;
        let (t_in, t_out, normal) = hit;
        let t = if self.free_path_m > 0.0 {
            // Porous: exponential free path from the entry point; pass through when it exceeds the exit. The
            // random number belongs to the entry point's cell (POROUS_CELL_M), not to the ray, so foliage has a
            // fixed clumpy structure that the next scan sees again, as real leaves are.
            let t_entry = t_in.max(0.0);
            let [cx, cy, cz] = cell_at(ray, t_entry, POROUS_CELL_M);
            let u = unit_f64(hash(&[u64::from(prim_id), cx, cy, cz])).max(1e-12);
            let t = t_entry + (-u.ln()) * f64::from(self.free_path_m);
            if t > t_out {
                return None;
            }
            t
        } else {
            if t_in < 0.0 {
                return None;
            }
            // See-through surface (window panes): the share `-free_path_m` of the pane lets rays through (what is
            // behind it decides: curtains, blinds, reflections), fixed per PANE_CELL_M cell of the hit point so
            // the next scan sees the same pattern.
            if self.free_path_m < 0.0 {
                let [cx, cy, cz] = cell_at(ray, t_in, PANE_CELL_M);
                let u = unit_f64(hash(&[u64::from(prim_id), cx, cy, cz, 0x5EE_7123]));
                if u < f64::from(-self.free_path_m) {
                    return None;
                }
            }
            t_in
        };
        if t >= t_max || t < 1e-6 {
            return None;
        }
        let normal = if dot(normal, ray.dir) > 0.0 { [-normal[0], -normal[1], -normal[2]] } else { normal };
        Some(Hit { t, normal })
    }
}

#[inline]
fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Möller–Trumbore; returns (t, t, normal).
#[inline]
fn tri_hit(ray: &Ray, a: V3, e1: V3, e2: V3, n: V3) -> Option<(f64, f64, V3)> {
    let p = cross(ray.dir, e2);
    let det = dot(e1, p);
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let s = sub(ray.origin, a);
    let u = dot(s, p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = cross(s, e1);
    let v = dot(ray.dir, q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = dot(e2, q) * inv;
    if t <= 0.0 {
        return None;
    }
    Some((t, t, n))
}

/// Slab test in the box frame; returns (t_in, t_out, normal at entry, or at exit when the origin is inside).
#[inline]
fn box_hit(ray: &Ray, center: V3, half: V3, s: f64, c: f64) -> Option<(f64, f64, V3)> {
    let d = sub(ray.origin, center);
    // world -> box: rotate by -yaw
    let o = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
    let dir = [c * ray.dir[0] + s * ray.dir[1], -s * ray.dir[0] + c * ray.dir[1], ray.dir[2]];
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    let mut axis_in = 0usize;
    let mut axis_out = 0usize;
    for a in 0..3 {
        if dir[a].abs() < 1e-12 {
            if o[a].abs() > half[a] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / dir[a];
        let mut ta = (-half[a] - o[a]) * inv;
        let mut tb = (half[a] - o[a]) * inv;
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        if ta > t0 {
            t0 = ta;
            axis_in = a;
        }
        if tb < t1 {
            t1 = tb;
            axis_out = a;
        }
        if t0 > t1 {
            return None;
        }
    }
    if t1 < 0.0 {
        return None;
    }
    let axis = if t0 >= 0.0 { axis_in } else { axis_out };
    let mut nl = [0.0; 3];
    nl[axis] = 1.0;
    let n = [c * nl[0] - s * nl[1], s * nl[0] + c * nl[1], nl[2]];
    Some((t0, t1, n))
}

#[inline]
fn cyl_hit(ray: &Ray, base: V3, r: f64, h: f64) -> Option<(f64, f64, V3)> {
    let ox = ray.origin[0] - base[0];
    let oy = ray.origin[1] - base[1];
    let (dx, dy) = (ray.dir[0], ray.dir[1]);
    let a = dx * dx + dy * dy;
    // Side wall.
    let mut best: Option<(f64, f64, V3)> = None;
    if a > 1e-12 {
        let b = ox * dx + oy * dy;
        let cc = ox * ox + oy * oy - r * r;
        let disc = b * b - a * cc;
        if disc < 0.0 {
            return None;
        }
        let sq = disc.sqrt();
        let t_in = (-b - sq) / a;
        let t_out = (-b + sq) / a;
        let z = ray.origin[2] + t_in * ray.dir[2] - base[2];
        if (0.0..=h).contains(&z) {
            let n = [(ox + t_in * dx) / r, (oy + t_in * dy) / r, 0.0];
            best = Some((t_in, t_out, n));
        }
    }
    // Top cap (bottom caps stand on the ground and are never seen).
    if ray.dir[2].abs() > 1e-12 {
        let t = (base[2] + h - ray.origin[2]) / ray.dir[2];
        let x = ox + t * dx;
        let y = oy + t * dy;
        if x * x + y * y <= r * r && best.is_none_or(|b| t < b.0) {
            best = Some((t, t + 2.0 * r, [0.0, 0.0, 1.0]));
        }
    }
    best
}

#[inline]
fn ell_hit(ray: &Ray, center: V3, radii: V3) -> Option<(f64, f64, V3)> {
    let o = [
        (ray.origin[0] - center[0]) / radii[0],
        (ray.origin[1] - center[1]) / radii[1],
        (ray.origin[2] - center[2]) / radii[2],
    ];
    let d = [ray.dir[0] / radii[0], ray.dir[1] / radii[1], ray.dir[2] / radii[2]];
    let a = dot(d, d);
    let b = dot(o, d);
    let c = dot(o, o) - 1.0;
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let t_in = (-b - sq) / a;
    let t_out = (-b + sq) / a;
    if t_out < 0.0 {
        return None;
    }
    let t = if t_in >= 0.0 { t_in } else { t_out };
    let p = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
    let n = normalize([p[0] / radii[0], p[1] / radii[1], p[2] / radii[2]]);
    Some((t_in, t_out, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: V3, d: V3) -> Ray {
        Ray { origin: o, dir: normalize(d), key: 1 }
    }

    fn solid(shape: Shape) -> Primitive {
        Primitive { shape, material: 0, label: 0, free_path_m: 0.0 }
    }

    #[test]
    fn box_rotated_hit_distance() {
        let p = solid(Shape::Box {
            center: [10.0, 0.0, 0.0],
            half: [1.0, 2.0, 1.0],
            yaw_rad: std::f64::consts::FRAC_PI_2,
        });
        // rotated 90°: extent along x is now 2 (half[1])
        let h = p.intersect(&ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), 100.0, 0).expect("hit");
        assert!((h.t - 8.0).abs() < 1e-9, "{}", h.t);
        assert!((h.normal[0] + 1.0).abs() < 1e-9);
        assert!(p.intersect(&ray([0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]), 100.0, 0).is_none());
    }

    #[test]
    fn triangle_cylinder_ellipsoid() {
        let t = solid(Shape::Triangle { a: [-5.0, -5.0, -1.0], b: [5.0, -5.0, -1.0], c: [0.0, 5.0, -1.0] });
        let h = t.intersect(&ray([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]), 100.0, 0).expect("tri");
        assert!((h.t - 2.0).abs() < 1e-9);
        let c = solid(Shape::Cylinder { base: [5.0, 0.0, -2.0], radius_m: 0.5, height_m: 4.0 });
        let h = c.intersect(&ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), 100.0, 0).expect("cyl");
        assert!((h.t - 4.5).abs() < 1e-9);
        assert!(c.intersect(&ray([0.0, 0.0, 3.0], [1.0, 0.0, 0.0]), 100.0, 0).is_none());
        let e = solid(Shape::Ellipsoid { center: [0.0, 10.0, 0.0], radii: [1.0, 2.0, 1.0] });
        let h = e.intersect(&ray([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]), 100.0, 0).expect("ell");
        assert!((h.t - 8.0).abs() < 1e-9);
        assert!(e.intersect(&ray([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]), 7.0, 0).is_none());
    }

    #[test]
    fn see_through_pane_passes_its_share() {
        let mut p = solid(Shape::Box { center: [5.0, 0.0, 0.0], half: [0.02, 200.0, 200.0], yaw_rad: 0.0 });
        p.free_path_m = -0.5;
        // Rays 0.4 m apart (more than the pattern's 0.3 m cells) hit independent cells.
        let through = (0..2000u64)
            .filter(|&k| {
                let (y, z) = ((k % 50) as f64 * 0.4 - 10.0, (k / 50) as f64 * 0.4 - 8.0);
                let r = Ray { origin: [0.0, y, z], dir: [1.0, 0.0, 0.0], key: k };
                p.intersect(&r, 100.0, 7).is_none()
            })
            .count();
        assert!((880..1120).contains(&through), "{through}");
        // Fixed pattern: another ray (another key) at the same spot gets the same answer.
        let at =
            |key: u64| p.intersect(&Ray { origin: [0.0, 0.05, 0.05], dir: [1.0, 0.0, 0.0], key }, 100.0, 7);
        assert_eq!(at(1).is_some(), at(2).is_some());
        p.free_path_m = 0.0;
        assert!(p.intersect(&Ray { origin: [0.0; 3], dir: [1.0, 0.0, 0.0], key: 1 }, 100.0, 7).is_some());
    }

    #[test]
    fn porous_ellipsoid_lets_some_rays_through() {
        // A large sphere (r 20 m, free path 20 m) and parallel rays 0.2 m apart (more than the 0.15 m cells of
        // the fixed foliage structure, so every ray draws its own free path).
        let mut p = solid(Shape::Ellipsoid { center: [100.0, 0.0, 0.0], radii: [20.0, 20.0, 20.0] });
        p.free_path_m = 20.0;
        let mut through = 0;
        let mut depth = 0.0;
        for k in 0..2025u64 {
            let (y, z) = ((k % 45) as f64 * 0.2 - 4.5, (k / 45) as f64 * 0.2 - 4.5);
            let r = Ray { origin: [0.0, y, z], dir: [1.0, 0.0, 0.0], key: k };
            match p.intersect(&r, 1000.0, 3) {
                Some(h) => {
                    assert!(h.t >= 80.0 && h.t <= 120.0);
                    depth += h.t - 80.0;
                }
                None => through += 1,
            }
        }
        // P(free path > chord 38-40 m) = exp(-1.9..-2) ≈ 13.5-15 % of 2025 ≈ 270-300
        assert!((200..380).contains(&through), "{through}");
        assert!(depth > 0.0);
        // The structure is fixed: the same entry cell gives the same depth for another ray (another key). Twenty
        // cells (3 cells apart in y), so that most comparisons are between two hits, not two misses.
        let mut compared_hits = 0;
        for k in 0..20 {
            let y = 0.45 * k as f64 + 0.03;
            let a = p.intersect(&Ray { origin: [0.0, y, 0.03], dir: [1.0, 0.0, 0.0], key: 1 }, 1000.0, 3);
            let b =
                p.intersect(&Ray { origin: [0.0, y + 0.01, 0.04], dir: [1.0, 0.0, 0.0], key: 2 }, 1000.0, 3);
            assert_eq!(a.map(|h| (h.t * 10.0).round()), b.map(|h| (h.t * 10.0).round()), "cell {k}");
            compared_hits += usize::from(a.is_some());
        }
        assert!(compared_hits >= 10, "{compared_hits} of 20 cells hit");
    }
}
