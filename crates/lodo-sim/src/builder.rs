//! Helpers that turn object descriptions (a car, a tree, a facade) into primitives.

use crate::geom::{Primitive, Shape, V3};
use crate::material::{class, label, mat};
use crate::rng::Rng;

/// A growing list of primitives.
#[derive(Debug, Default, Clone)]
pub struct Prims {
    /// The primitives.
    pub list: Vec<Primitive>,
}

impl Prims {
    /// A solid box rotated by `yaw` about z.
    pub fn boxed(&mut self, center: V3, half: V3, yaw: f64, material: u16, lab: u32) {
        self.list.push(Primitive {
            shape: Shape::Box { center, half, yaw_rad: yaw },
            material,
            label: lab,
            free_path_m: 0.0,
        });
    }

    /// An axis-aligned box given by its min and max corners.
    pub fn aabox(&mut self, min: V3, max: V3, material: u16, lab: u32) {
        let c = [(min[0] + max[0]) * 0.5, (min[1] + max[1]) * 0.5, (min[2] + max[2]) * 0.5];
        let h = [(max[0] - min[0]).abs() * 0.5, (max[1] - min[1]).abs() * 0.5, (max[2] - min[2]).abs() * 0.5];
        self.boxed(c, h, 0.0, material, lab);
    }

    /// A porous box (foliage, hedge, railing) with mean free path `free_path_m`, or a see-through surface when
    /// `free_path_m` is negative (pass probability `-free_path_m`).
    pub fn porous_box(&mut self, center: V3, half: V3, yaw: f64, material: u16, lab: u32, free_path_m: f32) {
        self.list.push(Primitive {
            shape: Shape::Box { center, half, yaw_rad: yaw },
            material,
            label: lab,
            free_path_m,
        });
    }

    /// A vertical cylinder.
    pub fn cylinder(&mut self, base: V3, radius_m: f64, height_m: f64, material: u16, lab: u32) {
        self.list.push(Primitive {
            shape: Shape::Cylinder { base, radius_m, height_m },
            material,
            label: lab,
            free_path_m: 0.0,
        });
    }

    /// An ellipsoid (porous when `free_path_m > 0`).
    pub fn ellipsoid(&mut self, center: V3, radii: V3, material: u16, lab: u32, free_path_m: f32) {
        self.list.push(Primitive {
            shape: Shape::Ellipsoid { center, radii },
            material,
            label: lab,
            free_path_m,
        });
    }

    /// A triangle.
    pub fn tri(&mut self, a: V3, b: V3, c: V3, material: u16, lab: u32) {
        self.list.push(Primitive {
            shape: Shape::Triangle { a, b, c },
            material,
            label: lab,
            free_path_m: 0.0,
        });
    }

    /// A quad (two triangles) a-b-c-d.
    pub fn quad(&mut self, a: V3, b: V3, c: V3, d: V3, material: u16, lab: u32) {
        self.tri(a, b, c, material, lab);
        self.tri(a, c, d, material, lab);
    }
}

/// A car in its own frame (x forward, y left, z up from the ground), `len`/`wid` in metres.
pub fn car_local(rng: &mut Rng, lab: u32) -> Prims {
    let mut p = Prims::default();
    let len = rng.range(3.9, 4.9);
    let wid = rng.range(1.65, 1.9);
    let van = rng.chance(0.15);
    let body_top = if van { rng.range(1.2, 1.5) } else { rng.range(0.95, 1.1) };
    let roof = if van { rng.range(1.8, 2.1) } else { rng.range(1.4, 1.55) };
    let clear = 0.28;
    p.aabox([-len / 2.0, -wid / 2.0, clear], [len / 2.0, wid / 2.0, body_top], mat::PAINT, lab);
    let cab_len = if van { len * 0.8 } else { len * rng.range(0.45, 0.6) };
    let cab_x = -len * 0.08;
    // Cabin: glass with a solid roof slab.
    p.aabox(
        [cab_x - cab_len / 2.0, -wid * 0.44, body_top],
        [cab_x + cab_len / 2.0, wid * 0.44, roof - 0.06],
        mat::CAR_GLASS,
        lab,
    );
    p.aabox(
        [cab_x - cab_len / 2.0, -wid * 0.45, roof - 0.06],
        [cab_x + cab_len / 2.0, wid * 0.45, roof],
        mat::PAINT,
        lab,
    );
    for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        let cx = sx * (len / 2.0 - 0.75);
        let cy = sy * (wid / 2.0 - 0.12);
        p.aabox([cx - 0.33, cy - 0.11, 0.0], [cx + 0.33, cy + 0.11, 0.62], mat::RUBBER, lab);
    }
    p
}

/// A cyclist (rider on a bike) in its own frame.
pub fn cyclist_local(rng: &mut Rng, lab: u32) -> Prims {
    let mut p = Prims::default();
    p.aabox([-0.85, -0.04, 0.25], [0.85, 0.04, 0.95], mat::METAL, lab);
    for x in [-0.55, 0.55] {
        p.aabox([x - 0.34, -0.02, 0.0], [x + 0.34, 0.02, 0.68], mat::RUBBER, lab);
    }
    let h = rng.range(0.95, 1.1);
    p.aabox([-0.2, -0.17, 0.75], [0.15, 0.17, 1.0], mat::CLOTH, lab);
    p.ellipsoid([-0.05, 0.0, 0.95 + 0.3 * h], [0.18, 0.2, 0.33 * h], mat::CLOTH, lab, 0.0);
    p.ellipsoid([0.08, 0.0, 1.55 + 0.12 * h], [0.12, 0.11, 0.13], mat::CLOTH, lab, 0.0);
    p
}

/// A pedestrian in its own frame, `height_m` tall.
pub fn person_local(height_m: f64, lab: u32) -> Prims {
    let mut p = Prims::default();
    let k = height_m / 1.75;
    p.aabox([-0.12, -0.18 * k, 0.0], [0.12, 0.18 * k, 0.85 * k], mat::CLOTH, lab);
    p.ellipsoid([0.0, 0.0, 1.17 * k], [0.15 * k, 0.24 * k, 0.33 * k], mat::CLOTH, lab, 0.0);
    p.ellipsoid([0.0, 0.0, 1.62 * k], [0.1 * k, 0.09 * k, 0.12 * k], mat::CLOTH, lab, 0.0);
    p
}

/// Transform local primitives (yaw-only) into the world at `pos` (ground point) with heading `yaw`.
pub fn place(local: &Prims, pos: V3, yaw: f64, out: &mut Prims) {
    let (s, c) = yaw.sin_cos();
    let tf = |v: V3| [pos[0] + c * v[0] - s * v[1], pos[1] + s * v[0] + c * v[1], pos[2] + v[2]];
    for prim in &local.list {
        let shape = match prim.shape {
            Shape::Box { center, half, yaw_rad } => {
                Shape::Box { center: tf(center), half, yaw_rad: yaw_rad + yaw }
            }
            Shape::Cylinder { base, radius_m, height_m } => {
                Shape::Cylinder { base: tf(base), radius_m, height_m }
            }
            Shape::Ellipsoid { center, radii } => {
                // Ellipsoids are axis-aligned: use the larger horizontal radius for both when rotated.
                let r = radii[0].max(radii[1]);
                let (rx, ry) = if s.abs() < 1e-6 { (radii[0], radii[1]) } else { (r, r) };
                Shape::Ellipsoid { center: tf(center), radii: [rx, ry, radii[2]] }
            }
            Shape::Triangle { a, b, c: cc } => Shape::Triangle { a: tf(a), b: tf(b), c: tf(cc) },
        };
        out.list.push(Primitive { shape, ..*prim });
    }
}

/// A tree: trunk and a porous canopy, standing at `base`.
pub fn tree(rng: &mut Rng, base: V3, scale: [f64; 2], instance: u16, out: &mut Prims) {
    let scale = rng.range(scale[0], scale[1]);
    let h_trunk = rng.range(1.8, 3.2) * scale;
    let r_trunk = rng.range(0.1, 0.22) * scale.sqrt();
    out.cylinder(base, r_trunk, h_trunk + 0.8, mat::BARK, label(class::TRUNK, instance));
    let rc = rng.range(1.6, 3.2) * scale;
    let rz = rc * rng.range(0.8, 1.3);
    out.ellipsoid(
        [base[0], base[1], base[2] + h_trunk + rz * 0.85],
        [rc, rc, rz],
        mat::LEAVES,
        label(class::VEGETATION, 0),
        rng.range(0.25, 0.6) as f32,
    );
}

/// A street lamp at `base` with its arm pointing toward `arm_dir` (unit xy).
pub fn lamp(rng: &mut Rng, base: V3, arm_dir: [f64; 2], instance: u16, out: &mut Prims) {
    let h = rng.range(6.0, 9.0);
    let lab = label(class::POLE, instance);
    out.cylinder(base, rng.range(0.08, 0.13), h, mat::METAL, lab);
    let reach = rng.range(1.0, 2.2);
    let c = [base[0] + arm_dir[0] * reach / 2.0, base[1] + arm_dir[1] * reach / 2.0, base[2] + h - 0.1];
    let yaw = arm_dir[1].atan2(arm_dir[0]);
    out.boxed(c, [reach / 2.0, 0.06, 0.06], yaw, mat::METAL, lab);
    let lc = [base[0] + arm_dir[0] * reach, base[1] + arm_dir[1] * reach, base[2] + h - 0.25];
    out.boxed(lc, [0.3, 0.15, 0.1], yaw, mat::METAL, lab);
}

/// A traffic sign on its pole at `base`, facing `face_dir` (unit xy).
pub fn sign(rng: &mut Rng, base: V3, face_dir: [f64; 2], instance: u16, out: &mut Prims) {
    let h = rng.range(2.2, 2.8);
    out.cylinder(base, 0.04, h, mat::METAL, label(class::POLE, instance));
    let w = rng.range(0.3, 0.45);
    let yaw = face_dir[1].atan2(face_dir[0]);
    out.boxed(
        [base[0] + face_dir[0] * 0.06, base[1] + face_dir[1] * 0.06, base[2] + h - w],
        [0.02, w, w],
        yaw,
        mat::SIGN,
        label(class::TRAFFIC_SIGN, instance),
    );
}
