//! The procedural world: terrain, streets and everything on them, built from a seed along the ego route, plus the
//! moving agents. The ego (route, motion, pose) is [`crate::motion`]'s, the grid walks [`crate::route`]'s.

use nalgebra::{Isometry3, Vector3};

use crate::builder::{self, Prims};
use crate::bvh::Bvh;
use crate::geom::{Aabb, Primitive, V3};
use crate::material::{class, label, mat};
use crate::motion::{Ego, EgoSetup, Platform, plan_ego};
use crate::path::{Driver, Path, Seg};
use crate::rng::Rng;
use crate::route::{CITY_FILLETS, Route, grid_walk, random_turn};
use crate::sensor::SensorModel;
use crate::{SimError, Style};

pub use crate::motion::MOTION_DT_S;

/// Width of the open road's paved shoulder beyond its outer lanes, metres.
pub(crate) const HIGHWAY_SHOULDER_M: f64 = 2.5;

/// A smooth terrain height field (sum of long-wavelength waves, slopes below about 4 %).
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    waves: Vec<[f64; 4]>, // amplitude, kx, ky, phase
}

impl Terrain {
    fn new(rng: &mut Rng, hilly: f64) -> Self {
        let mut waves = Vec::new();
        for (amp, wl) in [(2.5, 700.0), (1.5, 380.0), (0.6, 160.0)] {
            let dir = rng.range(0.0, std::f64::consts::TAU);
            let k = std::f64::consts::TAU / (wl * rng.range(0.8, 1.25));
            waves.push([
                amp * hilly * rng.range(0.6, 1.0),
                k * dir.cos(),
                k * dir.sin(),
                rng.range(0.0, 6.3),
            ]);
        }
        Self { waves }
    }

    /// Height at (x, y).
    pub fn h(&self, x: f64, y: f64) -> f64 {
        self.waves.iter().map(|w| w[0] * (w[1] * x + w[2] * y + w[3]).sin()).sum()
    }

    /// Gradient at (x, y).
    pub fn grad(&self, x: f64, y: f64) -> [f64; 2] {
        let mut g = [0.0; 2];
        for w in &self.waves {
            let c = w[0] * (w[1] * x + w[2] * y + w[3]).cos();
            g[0] += c * w[1];
            g[1] += c * w[2];
        }
        g
    }
}

/// How an agent moves along its path.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Gait {
    /// s = s0 + v·t, clamped to the path.
    Drive { s0: f64, v: f64 },
    /// Walk back and forth along the path.
    PingPong { s0: f64, v: f64 },
}

/// A moving (or standing) agent.
#[derive(Debug, Clone)]
pub struct Agent {
    path: Path,
    gait: Gait,
    /// Primitives in the agent frame (x forward, y left, z up from the ground under it).
    local: Vec<Primitive>,
    local_bounds: Aabb,
    /// Radius of a vertical cylinder around the agent origin that holds it.
    pub radius_m: f64,
}

/// An agent pose: ground position and heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentPose {
    /// Ground point under the agent origin.
    pub pos: V3,
    /// Heading.
    pub yaw: f64,
    /// Speed.
    pub speed_mps: f64,
}

impl Agent {
    fn new(path: Path, gait: Gait, local: Prims) -> Self {
        let local_bounds = local.list.iter().fold(Aabb::EMPTY, |b, p| b.union(&p.aabb()));
        let radius_m = [local_bounds.min[0], local_bounds.max[0], local_bounds.min[1], local_bounds.max[1]]
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            * std::f64::consts::SQRT_2;
        Self { path, gait, local: local.list, local_bounds, radius_m }
    }

    /// Pose at time `t_s`.
    pub fn pose(&self, t_s: f64, terrain: &Terrain) -> AgentPose {
        let (s, flip, v) = match self.gait {
            Gait::Drive { s0, v } => (s0 + v * t_s, false, v),
            Gait::PingPong { s0, v } => {
                let len = self.path.length().max(1e-6);
                let u = (s0 + v * t_s).rem_euclid(2.0 * len);
                if u <= len { (u, false, v) } else { (2.0 * len - u, true, v) }
            }
        };
        let q = self.path.eval(s);
        let yaw = if flip { q[2] + std::f64::consts::PI } else { q[2] };
        AgentPose { pos: [q[0], q[1], terrain.h(q[0], q[1])], yaw, speed_mps: v }
    }

    /// The agent's primitives (agent frame) and their bounds.
    pub fn local(&self) -> (&[Primitive], &Aabb) {
        (&self.local, &self.local_bounds)
    }
}

/// A finished world.
#[derive(Debug)]
pub struct World {
    /// The style it was built in.
    pub style: Style,
    /// Static geometry.
    pub bvh: Bvh,
    /// Moving and standing agents.
    pub agents: Vec<Agent>,
    /// Terrain height field.
    pub terrain: Terrain,
    /// The sensor's carrier and its trajectory.
    pub ego: Ego,
}

/// Per-style parameters.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StyleParams {
    pub(crate) block: (f64, f64),
    pub(crate) lanes: (i64, i64),
    pub(crate) lane_w: f64,
    parking_w: f64,
    sidewalk_w: (f64, f64),
    curb_h: f64,
    pub(crate) driver: Driver,
    pub(crate) stop_prob: f64,
    cars_per_km: f64,
    parked_occupancy: f64,
    peds_per_km: f64,
    cyclists_per_km: f64,
    hilly: f64,
}

fn params(style: Style) -> StyleParams {
    match style {
        Style::Urban => StyleParams {
            block: (55.0, 120.0),
            lanes: (1, 1),
            lane_w: 3.1,
            parking_w: 2.3,
            sidewalk_w: (2.0, 3.5),
            curb_h: 0.13,
            driver: Driver {
                cruise_mps: (9.0, 14.0),
                cruise_change_m: 150.0,
                accel_mps2: 1.8,
                brake_mps2: 2.5,
                lateral_mps2: 2.2,
                max_mps: 14.5,
                max_yaw_rate_rps: f64::INFINITY,
                lead_s: 0.0,
            },
            stop_prob: 0.35,
            cars_per_km: 45.0,
            parked_occupancy: 0.8,
            peds_per_km: 60.0,
            cyclists_per_km: 8.0,
            hilly: 0.6,
        },
        Style::Suburban => StyleParams {
            block: (80.0, 160.0),
            lanes: (1, 1),
            lane_w: 3.3,
            parking_w: 2.2,
            sidewalk_w: (1.8, 2.6),
            curb_h: 0.12,
            driver: Driver {
                cruise_mps: (7.0, 13.0),
                cruise_change_m: 200.0,
                accel_mps2: 2.0,
                brake_mps2: 2.5,
                lateral_mps2: 2.4,
                max_mps: 14.0,
                max_yaw_rate_rps: f64::INFINITY,
                lead_s: 0.0,
            },
            stop_prob: 0.25,
            cars_per_km: 18.0,
            parked_occupancy: 0.3,
            peds_per_km: 12.0,
            cyclists_per_km: 4.0,
            hilly: 1.0,
        },
        Style::Highway => StyleParams {
            block: (0.0, 0.0),
            lanes: (2, 2),
            lane_w: 3.6,
            parking_w: 0.0,
            sidewalk_w: (0.0, 0.0),
            curb_h: 0.0,
            driver: Driver {
                cruise_mps: (11.0, 15.0),
                cruise_change_m: 300.0,
                accel_mps2: 1.5,
                brake_mps2: 2.0,
                lateral_mps2: 2.0,
                max_mps: 15.0,
                max_yaw_rate_rps: f64::INFINITY,
                lead_s: 0.0,
            },
            stop_prob: 0.0,
            cars_per_km: 40.0,
            parked_occupancy: 0.0,
            peds_per_km: 0.0,
            cyclists_per_km: 1.0,
            hilly: 1.3,
        },
    }
}

/// A rectilinear street grid: road centre lines along x (constant y) and along y (constant x).
#[derive(Debug, Clone)]
pub(crate) struct Grid {
    /// x of the roads running along y, and their half widths (carriageway incl. parking).
    pub(crate) xs: Vec<f64>,
    pub(crate) hx: Vec<f64>,
    pub(crate) ys: Vec<f64>,
    pub(crate) hy: Vec<f64>,
    /// lanes per direction of each road
    pub(crate) lx: Vec<i64>,
    pub(crate) ly: Vec<i64>,
    sw: f64,
}

impl Grid {
    pub(crate) fn new(rng: &mut Rng, p: &StyleParams, n: usize) -> Self {
        let axis = |rng: &mut Rng| {
            let mut v = vec![0.0];
            for _ in 1..n {
                let last = v[v.len() - 1];
                v.push(last + rng.range(p.block.0, p.block.1));
            }
            let mid = v[n / 2];
            v.iter_mut().for_each(|x| *x -= mid);
            let lanes: Vec<i64> = (0..n).map(|_| rng.int(p.lanes.0, p.lanes.1)).collect();
            let half: Vec<f64> = lanes.iter().map(|&l| l as f64 * p.lane_w + p.parking_w).collect();
            (v, half, lanes)
        };
        let (xs, hx, lx) = axis(rng);
        let (ys, hy, ly) = axis(rng);
        let sw = rng.range(p.sidewalk_w.0, p.sidewalk_w.1);
        Self { xs, hx, ys, hy, lx, ly, sw }
    }

    pub(crate) fn node(&self, i: usize, j: usize) -> [f64; 2] {
        [self.xs[i], self.ys[j]]
    }

    /// Nearest road along y (by x) and along x (by y): (index, signed distance).
    fn nearest(lines: &[f64], v: f64) -> (usize, f64) {
        let k = lines.partition_point(|&x| x < v);
        let mut best = (0usize, f64::INFINITY);
        for c in [k.saturating_sub(1), k.min(lines.len() - 1)] {
            let d = v - lines[c];
            if d.abs() < best.1.abs() {
                best = (c, d);
            }
        }
        best
    }

    /// Ground class, material and height offset above the road surface at (x, y).
    fn ground_at(&self, x: f64, y: f64, curb: f64, interior: (u16, u16)) -> (u16, u16, f64) {
        let (ix, dx) = Self::nearest(&self.xs, x);
        let (iy, dy) = Self::nearest(&self.ys, y);
        let (ex, ey) = (dx.abs() - self.hx[ix], dy.abs() - self.hy[iy]);
        if ex < 0.0 || ey < 0.0 {
            (class::ROAD, mat::ASPHALT, 0.0)
        } else if ex < self.sw || ey < self.sw {
            (class::SIDEWALK, mat::CONCRETE, curb)
        } else {
            (interior.0, interior.1, curb)
        }
    }
}

/// A coarse occupancy mask: cells (10 m) within `reach` of a set of path samples.
struct Corridor {
    min: [f64; 2],
    cell: f64,
    nx: usize,
    ny: usize,
    mask: Vec<bool>,
}

impl Corridor {
    fn new(samples: &[[f64; 2]], reach: f64) -> Self {
        let cell = 10.0;
        let mut min = [f64::INFINITY; 2];
        let mut max = [f64::NEG_INFINITY; 2];
        for s in samples {
            for a in 0..2 {
                min[a] = min[a].min(s[a] - reach - cell);
                max[a] = max[a].max(s[a] + reach + cell);
            }
        }
        let nx = ((max[0] - min[0]) / cell).ceil().max(1.0) as usize;
        let ny = ((max[1] - min[1]) / cell).ceil().max(1.0) as usize;
        let mut mask = vec![false; nx * ny];
        let r = (reach / cell).ceil() as i64;
        for s in samples {
            let cx = ((s[0] - min[0]) / cell) as i64;
            let cy = ((s[1] - min[1]) / cell) as i64;
            for dy in -r..=r {
                for dx in -r..=r {
                    if (dx * dx + dy * dy) as f64 * cell * cell > reach * reach {
                        continue;
                    }
                    let (x, y) = (cx + dx, cy + dy);
                    if x >= 0 && y >= 0 && (x as usize) < nx && (y as usize) < ny {
                        mask[y as usize * nx + x as usize] = true;
                    }
                }
            }
        }
        Self { min, cell, nx, ny, mask }
    }

    fn near(&self, x: f64, y: f64) -> bool {
        let cx = ((x - self.min[0]) / self.cell).floor();
        let cy = ((y - self.min[1]) / self.cell).floor();
        cx >= 0.0
            && cy >= 0.0
            && (cx as usize) < self.nx
            && (cy as usize) < self.ny
            && self.mask[cy as usize * self.nx + cx as usize]
    }

    fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        (self.min, [self.min[0] + self.nx as f64 * self.cell, self.min[1] + self.ny as f64 * self.cell])
    }
}

/// Roads per axis of a street grid: the car's 41, or for another platform as many as keep a route of `max_len`
/// from the centre off the grid's edge (where a walk turns on the spot), with blocks of at least 55 m.
pub(crate) fn grid_size(platform: Platform, max_len: f64) -> usize {
    if platform == Platform::Car { 41 } else { (2 * (max_len / 55.0).ceil() as usize + 3).max(41) }
}

/// Build the world of one sequence.
pub fn build_world(
    style: Style,
    seed: u64,
    frames: usize,
    frame_period_s: f64,
    sensor: &SensorModel,
) -> Result<World, SimError> {
    build_world_varied(style, seed, frames, frame_period_s, sensor, &WorldVariation::default())
}

/// Changes to a style's parameters, for training corpora that should not all look like three worlds.
/// [`WorldVariation::default`] changes nothing: [`build_world`] is this with the default, byte for byte.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldVariation {
    /// Factor on the style's terrain relief (1 = the style's; 0 = flat; 2.5 = steep hills, slopes ≈ 10 %).
    pub hilly_scale: f64,
    /// Factor on the driver's cruise and top speeds (the top speed is kept ≤ 16 m/s, 1.6 m per scan at 10 Hz).
    pub speed_scale: f64,
    /// Probability of a stop at an intersection (city styles); `None` = the style's.
    pub stop_prob: Option<f64>,
    /// Probability of turning at an intersection (city styles; the style's is 0.45); `None` = the style's.
    /// [`Route::KittiLike`] plans its own turns and ignores it.
    pub turn_prob: Option<f64>,
    /// How the ego's route is planned (city styles).
    pub route: Route,
    /// What carries the sensor (its speeds replace the style's driver; `speed_scale` scales them within the
    /// platform's bounds).
    pub platform: Platform,
}

impl Default for WorldVariation {
    fn default() -> Self {
        Self {
            hilly_scale: 1.0,
            speed_scale: 1.0,
            stop_prob: None,
            turn_prob: None,
            route: Route::RandomWalk,
            platform: Platform::Car,
        }
    }
}

impl WorldVariation {
    /// Check the ranges (finite, non-negative, probabilities in [0, 1], speed factor in (0, 2]).
    pub fn validate(&self) -> Result<(), SimError> {
        let prob_ok = |p: Option<f64>| p.is_none_or(|p| (0.0..=1.0).contains(&p));
        let ok = (0.0..=5.0).contains(&self.hilly_scale)
            && self.speed_scale > 0.0
            && self.speed_scale <= 2.0
            && prob_ok(self.stop_prob)
            && prob_ok(self.turn_prob);
        if !ok {
            return Err(SimError::BadConfig(format!("world variation out of range: {self:?}")));
        }
        Ok(())
    }
}

/// [`build_world`] with a [`WorldVariation`] of the style's parameters.
pub fn build_world_varied(
    style: Style,
    seed: u64,
    frames: usize,
    frame_period_s: f64,
    sensor: &SensorModel,
    variation: &WorldVariation,
) -> Result<World, SimError> {
    variation.validate()?;
    if variation.route == Route::KittiLike && style == Style::Highway {
        return Err(SimError::BadConfig(
            "the kitti-like route needs a street grid: use the urban or suburban style".into(),
        ));
    }
    let rng = Rng::new(seed);
    let platform = variation.platform;
    let mut p = params(style);
    p.stop_prob = platform.stop_prob(p.stop_prob);
    // The car's variation of the style (the platforms' drivers replace the style's below).
    let car_variation = WorldVariation { platform: Platform::Car, ..*variation };
    if car_variation != WorldVariation::default() {
        p.hilly *= variation.hilly_scale;
        let top = (p.driver.max_mps * variation.speed_scale).min(16.0);
        let k = top / p.driver.max_mps;
        p.driver.max_mps = top;
        p.driver.cruise_mps = (p.driver.cruise_mps.0 * k, p.driver.cruise_mps.1 * k);
        if let Some(sp) = variation.stop_prob
            && style != Style::Highway
        {
            p.stop_prob = sp;
        }
        if variation.route == Route::KittiLike {
            p.driver.max_mps = p.driver.max_mps.min(14.0);
            p.driver.cruise_mps.1 = p.driver.cruise_mps.1.min(p.driver.max_mps);
            p.driver.cruise_mps.0 = p.driver.cruise_mps.0.min(p.driver.cruise_mps.1);
        }
    }
    p.driver = platform.driver(&p.driver, variation.speed_scale);
    let turn_prob = variation.turn_prob.unwrap_or(platform.turn_prob());
    let terrain = Terrain::new(&mut rng.fork(1), p.hilly);
    let duration_s = frames as f64 * frame_period_s + 1.0;
    let max_len = duration_s * p.driver.max_mps + 200.0;
    let mut instance = InstanceIds(1);
    let mut prims = Prims::default();
    let mut agents = Vec::new();
    let setup = EgoSetup { style, params: &p, variation, turn_prob, duration_s, max_len, sensor };
    let ego = plan_ego(&setup, &rng);
    let driven = ego.planned_distance_m();
    let ego_samples: Vec<[f64; 2]> = {
        let mut v = Vec::new();
        let mut s = 0.0;
        while s <= driven + 5.0 {
            let q = ego.path().eval(s);
            v.push([q[0], q[1]]);
            s += 5.0;
        }
        v
    };
    let corridor = Corridor::new(&ego_samples, 130.0);
    match style {
        Style::Highway => {
            let (center, _) = highway_centerline(&mut rng.fork(2), max_len + 400.0);
            build_highway(&center, driven, &p, &terrain, &mut rng.fork(7), &mut prims, &mut instance);
            highway_agents(
                &center,
                driven + 300.0,
                duration_s,
                &p,
                &mut rng.fork(8),
                &mut agents,
                &mut instance,
            );
        }
        _ => {
            let grid = Grid::new(&mut rng.fork(3), &p, grid_size(platform, max_len));
            build_grid_city(
                style,
                &grid,
                &p,
                &terrain,
                &corridor,
                &mut rng.fork(7),
                &mut prims,
                &mut instance,
            );
            grid_agents(
                style,
                &grid,
                &p,
                &corridor,
                driven,
                duration_s,
                &mut rng.fork(8),
                &mut agents,
                &mut instance,
            );
        }
    }
    // Drop agents that would drive through the ego (checked every 0.1 s, or every 1.6 m of a faster platform).
    let check_s = if platform == Platform::Car { 0.1 } else { (1.6 / platform.max_speed_mps()).min(0.1) };
    agents.retain(|a| {
        let mut t = 0.0;
        while t < duration_s {
            let ap = a.pose(t, &terrain);
            let q = ego.position_xy(t);
            if (ap.pos[0] - q[0]).hypot(ap.pos[1] - q[1]) < a.radius_m + 2.0 {
                return false;
            }
            t += check_s;
        }
        true
    });
    if prims.list.is_empty() {
        return Err(SimError::EmptyWorld);
    }
    let bvh = Bvh::build(prims.list);
    Ok(World { style, bvh, agents, terrain, ego })
}

struct InstanceIds(u32);
impl InstanceIds {
    fn next(&mut self) -> u16 {
        self.0 = if self.0 >= u32::from(u16::MAX) { 1 } else { self.0 + 1 };
        self.0 as u16
    }
}

impl World {
    /// `world_from_lidar` of the ego at time `t_s` (0 = first frame).
    pub fn world_from_lidar(&self, t_s: f64) -> Isometry3<f64> {
        self.ego.world_from_lidar(t_s, &self.terrain)
    }

    /// Ego speed along its path at time `t_s`.
    pub fn ego_speed_mps(&self, t_s: f64) -> f64 {
        self.ego.speed_mps(t_s)
    }

    /// Distance along the ego's path up to time `t_s`.
    pub fn ego_distance_m(&self, t_s: f64) -> f64 {
        self.ego.distance_m(t_s)
    }

    /// Number of static primitives.
    pub fn static_primitives(&self) -> usize {
        self.bvh.len()
    }
}

/// An offset copy of a path (sampled every `step` metres), `offset` to the left.
pub(crate) fn offset_path(path: &Path, offset: f64, step: f64) -> Path {
    let pts = path.sample(step);
    let mut out = Path::default();
    for w in pts.windows(2) {
        let o = |q: &[f64; 4]| [q[0] - q[2].sin() * offset, q[1] + q[2].cos() * offset];
        out.push(Seg::Line { a: o(&w[0]), b: o(&w[1]) });
    }
    out
}

pub(crate) fn highway_centerline(rng: &mut Rng, length: f64) -> (Path, ()) {
    let mut path = Path::default();
    let mut p = [0.0, 0.0];
    let mut heading: f64 = 0.0;
    while path.length() < length {
        let straight = rng.range(80.0, 400.0);
        let b = [p[0] + heading.cos() * straight, p[1] + heading.sin() * straight];
        path.push(Seg::Line { a: p, b });
        p = b;
        let r = rng.range(180.0, 600.0);
        let sweep = rng.range(0.15, 0.7) * if rng.chance(0.5) { 1.0 } else { -1.0 };
        let sign = sweep.signum();
        let n = [-heading.sin() * sign, heading.cos() * sign];
        let center = [p[0] + n[0] * r, p[1] + n[1] * r];
        let start = (p[1] - center[1]).atan2(p[0] - center[0]);
        path.push(Seg::Arc { center, radius_m: r, start_rad: start, sweep_rad: sweep });
        let e = path.eval(path.length());
        p = [e[0], e[1]];
        heading = e[2];
    }
    (path, ())
}

#[allow(clippy::too_many_arguments)]
fn build_highway(
    center: &Path,
    driven: f64,
    p: &StyleParams,
    terrain: &Terrain,
    rng: &mut Rng,
    prims: &mut Prims,
    ids: &mut InstanceIds,
) {
    let half = p.lanes.1 as f64 * p.lane_w;
    let shoulder = HIGHWAY_SHOULDER_M;
    // Cross-section: (lateral offset, height above the road, class, material) from left to right.
    let mut profile = vec![
        (-(half + shoulder + 45.0), rng.range(-1.0, 4.0)),
        (-(half + shoulder + 14.0), rng.range(0.0, 2.5)),
        (-(half + shoulder + 5.0), -0.6),
        (-(half + shoulder + 1.0), -0.05),
        (-(half + shoulder), 0.0),
        (-half, 0.0),
        (0.0, 0.0),
        (half, 0.0),
        (half + shoulder, 0.0),
        (half + shoulder + 1.0, -0.05),
        (half + shoulder + 5.0, -0.6),
        (half + shoulder + 14.0, rng.range(0.0, 2.5)),
        (half + shoulder + 45.0, rng.range(-1.0, 4.0)),
    ];
    profile.sort_by(|a, b| a.0.total_cmp(&b.0));
    let step = 4.0;
    let s_end = driven + 150.0;
    let s_start = -150.0f64.min(0.0);
    let mut s = s_start.max(0.0);
    let mut prev: Option<Vec<V3>> = None;
    let cross = |q: &[f64; 4], off: f64, dz: f64| -> V3 {
        let (x, y) = (q[0] - q[2].sin() * off, q[1] + q[2].cos() * off);
        [x, y, terrain.h(x, y) + dz]
    };
    // Extend before the start along the initial heading with a straight.
    let q0 = center.eval(0.0);
    let pre = |s: f64| -> [f64; 4] { [q0[0] + q0[2].cos() * s, q0[1] + q0[2].sin() * s, q0[2], 0.0] };
    let mut s_pre = -150.0;
    let sample = |s: f64| if s < 0.0 { pre(s) } else { center.eval(s) };
    s = s.min(s_pre);
    let road = label(class::ROAD, 0);
    let terrain_lab = label(class::TERRAIN, 0);
    let mut stretch_end = [f64::NEG_INFINITY; 2];
    let mut stretch_kind = [Roadside::Open; 2];
    let mut wall_h = [0.0f64; 2];
    let mut wall_off = [0.0f64; 2];
    let mut barrier_end = [f64::NEG_INFINITY; 2];
    let mut barrier = [Barrier::GuardRail; 2];
    let mut next_gantry = rng.range(100.0, 900.0);
    while s <= s_end {
        let q = sample(s);
        let row: Vec<V3> = profile.iter().map(|(o, dz)| cross(&q, *o, *dz)).collect();
        if let Some(prev) = &prev {
            for k in 0..row.len() - 1 {
                let (o0, o1) = (profile[k].0, profile[k + 1].0);
                let on_road = o0 >= -(half + shoulder) - 1e-9 && o1 <= half + shoulder + 1e-9;
                let (m, l) = if on_road { (mat::ASPHALT, road) } else { (mat::GRASS, terrain_lab) };
                prims.quad(prev[k], prev[k + 1], row[k + 1], row[k], m, l);
            }
            // Dashed lane markings and solid edge lines.
            let qp = sample(s - step);
            for (off, dashed) in
                [(-half, false), (-p.lane_w, true), (0.0, false), (p.lane_w, true), (half, false)]
            {
                if dashed && ((s / step) as i64) % 3 != 0 {
                    continue;
                }
                let w = 0.075;
                let a0 = cross(&qp, off - w, 0.004);
                let a1 = cross(&qp, off + w, 0.004);
                let b0 = cross(&q, off - w, 0.004);
                let b1 = cross(&q, off + w, 0.004);
                prims.quad(a0, a1, b1, b0, mat::MARKING, road);
            }
        }
        // Barriers on both sides, per stretch: a steel guard rail (posts every 2 m, placed to ±0.15 m, a W-beam
        // per segment), a concrete step barrier (0.8-1.1 m), or none (gaps at exits and maintenance bays).
        for (si, side) in [-1.0, 1.0].into_iter().enumerate() {
            if s >= barrier_end[si] {
                barrier_end[si] = s + rng.range(40.0, 400.0);
                let u = rng.f64();
                barrier[si] = if u < 0.7 {
                    Barrier::GuardRail
                } else if u < 0.88 {
                    Barrier::Concrete(rng.range(0.8, 1.1))
                } else {
                    Barrier::None
                };
            }
            let off = side * (half + shoulder + 0.6);
            let base = cross(&q, off, 0.0);
            let qp = sample(s - step);
            let b0 = cross(&qp, off, 0.0);
            let mid = [(base[0] + b0[0]) / 2.0, (base[1] + b0[1]) / 2.0, (base[2] + b0[2]) / 2.0];
            match barrier[si] {
                Barrier::GuardRail => {
                    for f in [0.0, 0.5] {
                        let j = rng.range(-0.15, 0.15);
                        let t = f + j / step;
                        let pb = [
                            base[0] + (b0[0] - base[0]) * t,
                            base[1] + (b0[1] - base[1]) * t,
                            base[2] + (b0[2] - base[2]) * t,
                        ];
                        prims.boxed(
                            [pb[0], pb[1], pb[2] + 0.375],
                            [0.05, 0.07, 0.375],
                            q[2],
                            mat::METAL,
                            label(class::FENCE, 0),
                        );
                    }
                    if prev.is_some() {
                        let c = [mid[0], mid[1], mid[2] + 0.6];
                        prims.boxed(
                            c,
                            [step / 2.0 + 0.05, 0.05, 0.17],
                            q[2],
                            mat::METAL,
                            label(class::FENCE, 0),
                        );
                    }
                }
                Barrier::Concrete(h) => {
                    if prev.is_some() {
                        let c = [mid[0], mid[1], mid[2] + h / 2.0 - 0.1];
                        let half_w = [step / 2.0 + 0.02, 0.25, h / 2.0 + 0.1];
                        prims.boxed(c, half_w, q[2], mat::CONCRETE, label(class::FENCE, 0));
                    }
                }
                Barrier::None => {}
            }
            // Delineator posts (white, 1 m) every 50 m, a little beyond the barrier.
            if ((s / step) as i64) % 12 == si as i64 * 6 {
                let b = cross(&q, side * (half + shoulder + 1.1 + rng.range(0.0, 0.3)), 0.0);
                prims.boxed(
                    [b[0], b[1], b[2] + 0.5],
                    [0.06, 0.05, 0.5],
                    q[2],
                    mat::PAINT,
                    label(class::POLE, 0),
                );
            }
        }
        // Sign gantries across the carriageway every ~0.5-1.5 km: two posts outside the barriers, a truss and
        // sign panels over the lanes.
        if s >= next_gantry {
            next_gantry = s + rng.range(500.0, 1500.0);
            let inst = ids.next();
            let lab_pole = label(class::POLE, inst);
            let lab_sign = label(class::TRAFFIC_SIGN, inst);
            let w = half + shoulder + 1.5;
            let z0 = cross(&q, 0.0, 0.0)[2];
            let h = rng.range(5.8, 6.8);
            for side in [-1.0, 1.0] {
                let b = cross(&q, side * w, 0.0);
                prims.cylinder(b, rng.range(0.2, 0.3), h + 0.6, mat::METAL, lab_pole);
            }
            let c = cross(&q, 0.0, 0.0);
            let yaw_across = q[2] + std::f64::consts::FRAC_PI_2;
            prims.boxed([c[0], c[1], z0 + h + 0.3], [w, 0.4, 0.3], yaw_across, mat::METAL, lab_pole);
            let panels = 1 + (rng.f64() * 3.0) as usize;
            for k in 0..panels {
                let off = -half + (k as f64 + 0.5) * 2.0 * half / panels as f64 + rng.range(-0.5, 0.5);
                let pc = cross(&q, off, 0.0);
                let (pw, ph) = (rng.range(2.0, 4.0), rng.range(1.5, 2.6));
                prims.boxed(
                    [pc[0], pc[1], z0 + h - ph / 2.0 + 0.3],
                    [pw / 2.0, 0.08, ph / 2.0],
                    yaw_across,
                    mat::SIGN,
                    lab_sign,
                );
            }
        }
        // Roadside stretches of 60-200 m per side: open, a wooded belt, a noise wall or an embankment wall.
        for (si, side) in [-1.0, 1.0].into_iter().enumerate() {
            if s >= stretch_end[si] {
                stretch_end[si] = s + rng.range(60.0, 200.0);
                let u = rng.f64();
                stretch_kind[si] = if u < 0.25 {
                    Roadside::Open
                } else if u < 0.7 {
                    Roadside::Wooded
                } else if u < 0.85 {
                    Roadside::NoiseWall
                } else {
                    Roadside::Buildings
                };
                wall_h[si] = rng.range(2.5, 5.0);
                wall_off[si] = rng.range(3.0, 9.0);
            }
            let q_prev = sample(s - step);
            match stretch_kind[si] {
                Roadside::Open => {}
                Roadside::Wooded => {
                    // A porous belt of shrubs and young trees 6-14 m from the rail, 2-7 m high.
                    let off = side * (half + shoulder + rng.range(6.0, 14.0));
                    let b = cross(&q, off, 0.0);
                    let z = terrain.h(b[0], b[1]) + profile_height(&profile, off);
                    let (hw, hh) = (rng.range(1.5, 4.0), rng.range(1.0, 3.5));
                    prims.porous_box(
                        [b[0], b[1], z + hh],
                        [step / 2.0 + 0.5, hw, hh],
                        q[2],
                        mat::LEAVES,
                        label(class::VEGETATION, 0),
                        rng.range(0.3, 0.8) as f32,
                    );
                    if rng.chance(0.35) {
                        let off = side * (half + shoulder + rng.range(4.0, 14.0));
                        let b = cross(&q, off, 0.0);
                        let b = [b[0], b[1], terrain.h(b[0], b[1]) + profile_height(&profile, off)];
                        builder::tree(rng, b, [1.0, 1.6], 0, prims);
                    }
                }
                Roadside::NoiseWall => {
                    // A concrete noise wall (or retaining wall of a cutting) 3-9 m behind the edge line.
                    let off = side * (half + shoulder + wall_off[si]);
                    let a = cross(&q_prev, off, 0.0);
                    let b = cross(&q, off, 0.0);
                    let h = wall_h[si];
                    let c = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0, (a[2] + b[2]) / 2.0 + h / 2.0 - 0.3];
                    prims.boxed(
                        c,
                        [step / 2.0 + 0.05, 0.15, h / 2.0 + 0.3],
                        q[2],
                        mat::CONCRETE,
                        label(class::BUILDING, 0),
                    );
                }
                Roadside::Buildings => {
                    // Sheds, halls and houses 6-20 m from the road, close enough to shadow the far field.
                    if ((s / step) as i64) % 5 == 0 && rng.chance(0.7) {
                        let off = side * (half + shoulder + rng.range(8.0, 20.0));
                        let b = cross(&q, off, 0.0);
                        let z = terrain.h(b[0], b[1]) + profile_height(&profile, off);
                        let (w, d, h) = (rng.range(6.0, 16.0), rng.range(5.0, 10.0), rng.range(3.0, 8.0));
                        prims.boxed(
                            [b[0], b[1], z + h / 2.0 - 0.5],
                            [w / 2.0, d / 2.0, h / 2.0 + 0.5],
                            q[2],
                            mat::FACADE,
                            label(class::BUILDING, 0),
                        );
                    }
                }
            }
        }
        // Roadside: vegetation belts, trees, bushes, poles, signs, the odd building or wall.
        if ((s / step) as i64) % 3 == 0 {
            for side in [-1.0, 1.0] {
                if rng.chance(0.8) {
                    let off = side * rng.range(half + shoulder + 3.0, half + shoulder + 22.0);
                    let b = cross(&q, off, 0.0);
                    let b = [b[0], b[1], terrain.h(b[0], b[1]) + profile_height(&profile, off)];
                    if rng.chance(0.5) {
                        builder::tree(rng, b, [0.9, 1.5], 0, prims);
                    } else {
                        let r = rng.range(1.0, 2.5);
                        prims.ellipsoid(
                            [b[0], b[1], b[2] + r * 0.5],
                            [r, r * rng.range(0.8, 1.6), r * 0.8],
                            mat::LEAVES,
                            label(class::VEGETATION, 0),
                            0.4,
                        );
                    }
                }
            }
        }
        if ((s / step) as i64) % 12 == 0 && rng.chance(0.5) {
            let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
            let b = cross(&q, side * (half + shoulder + 1.5), 0.0);
            let inst = ids.next();
            if rng.chance(0.3) {
                builder::sign(rng, b, [-q[2].cos(), -q[2].sin()], inst, prims);
            } else {
                builder::lamp(rng, b, [-(q[2].sin()) * -side, q[2].cos() * -side], inst, prims);
            }
        }
        if ((s / step) as i64) % 40 == 0 && rng.chance(0.4) {
            // A farm building, noise wall or hall set back from the road.
            let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
            let off = side * rng.range(half + shoulder + 15.0, half + shoulder + 45.0);
            let b = cross(&q, off, 0.0);
            let z = terrain.h(b[0], b[1]) + profile_height(&profile, off);
            let (w, d, h) = (rng.range(8.0, 30.0), rng.range(6.0, 15.0), rng.range(3.0, 9.0));
            prims.boxed(
                [b[0], b[1], z + h / 2.0 - 0.5],
                [w / 2.0, d / 2.0, h / 2.0 + 0.5],
                q[2],
                mat::FACADE,
                label(class::BUILDING, 0),
            );
        }
        prev = Some(row);
        s += step;
        s_pre = s;
    }
    let _ = s_pre;
}

/// The barrier along one side of the open road over a stretch.
#[derive(Debug, Clone, Copy)]
enum Barrier {
    GuardRail,
    /// Height in metres.
    Concrete(f64),
    None,
}

/// What lines one side of the open road over a stretch.
#[derive(Debug, Clone, Copy)]
enum Roadside {
    Open,
    Wooded,
    NoiseWall,
    Buildings,
}

fn profile_height(profile: &[(f64, f64)], off: f64) -> f64 {
    for w in profile.windows(2) {
        if off >= w[0].0 && off <= w[1].0 {
            let f = (off - w[0].0) / (w[1].0 - w[0].0).max(1e-9);
            return w[0].1 + f * (w[1].1 - w[0].1);
        }
    }
    0.0
}

fn highway_agents(
    center: &Path,
    reach_m: f64,
    duration_s: f64,
    p: &StyleParams,
    rng: &mut Rng,
    agents: &mut Vec<Agent>,
    ids: &mut InstanceIds,
) {
    let n = (reach_m / 1000.0 * p.cars_per_km).ceil() as usize;
    for _ in 0..n {
        let lane = rng.int(0, p.lanes.1 - 1) as f64;
        let same_dir = rng.chance(0.5);
        let off = (lane + 0.5) * p.lane_w;
        let v = rng.range(12.0, 20.0);
        let inst = ids.next();
        let local = builder::car_local(rng, label(class::MOVING_CAR, inst));
        if same_dir {
            let path = offset_path(center, -off, 4.0);
            let s0 = rng.range(0.0, reach_m);
            agents.push(Agent::new(path, Gait::Drive { s0, v }, local));
        } else {
            let fwd = offset_path(center, off, 4.0);
            let pts = fwd.sample(4.0);
            let mut rev = Path::default();
            for w in pts.windows(2).rev() {
                rev.push(Seg::Line { a: [w[1][0], w[1][1]], b: [w[0][0], w[0][1]] });
            }
            let s0 = rng.range(0.0, rev.length() + v * duration_s) - v * duration_s * 0.5;
            agents.push(Agent::new(rev, Gait::Drive { s0: s0.max(0.0), v }, local));
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn build_grid_city(
    style: Style,
    grid: &Grid,
    p: &StyleParams,
    terrain: &Terrain,
    corridor: &Corridor,
    rng: &mut Rng,
    prims: &mut Prims,
    ids: &mut InstanceIds,
) {
    let (bmin, bmax) = corridor.bounds();
    let interior = match style {
        Style::Suburban => (class::TERRAIN, mat::GRASS),
        _ => (class::OTHER_GROUND, mat::CONCRETE),
    };
    // Ground: a rectilinear cell grid with breaks at every road edge and sidewalk edge plus every 6 m.
    let breaks = |lines: &[f64], half: &[f64], lo: f64, hi: f64| -> Vec<f64> {
        let mut v: Vec<f64> = Vec::new();
        for (c, h) in lines.iter().zip(half) {
            for e in [c - h - grid.sw, c - h, *c, c + h, c + h + grid.sw] {
                if e > lo && e < hi {
                    v.push(e);
                }
            }
        }
        let mut x = lo;
        while x < hi {
            v.push(x);
            x += 6.0;
        }
        v.push(hi);
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() < 0.05);
        v
    };
    let xb = breaks(&grid.xs, &grid.hx, bmin[0], bmax[0]);
    let yb = breaks(&grid.ys, &grid.hy, bmin[1], bmax[1]);
    let lawn = |x: f64, y: f64| -> f64 {
        if style == Style::Suburban { 0.05 + 0.05 * ((x * 0.37).sin() * (y * 0.29).cos()) } else { 0.0 }
    };
    let z_of = |x: f64, y: f64, cls: u16, off: f64| -> f64 {
        terrain.h(x, y) + off + if cls == class::TERRAIN { lawn(x, y) } else { 0.0 }
    };
    let cell_info = |i: usize, j: usize| -> Option<(u16, u16, f64)> {
        let (cx, cy) = ((xb[i] + xb[i + 1]) / 2.0, (yb[j] + yb[j + 1]) / 2.0);
        corridor.near(cx, cy).then(|| grid.ground_at(cx, cy, p.curb_h, interior))
    };
    for j in 0..yb.len() - 1 {
        for i in 0..xb.len() - 1 {
            let Some((cls, m, off)) = cell_info(i, j) else { continue };
            let c = |x: f64, y: f64| [x, y, z_of(x, y, cls, off)];
            let lab = label(cls, 0);
            prims.quad(
                c(xb[i], yb[j]),
                c(xb[i + 1], yb[j]),
                c(xb[i + 1], yb[j + 1]),
                c(xb[i], yb[j + 1]),
                m,
                lab,
            );
            // Vertical faces (curbs) where the neighbour cell is at another height.
            for (ni, nj, e0, e1) in [
                (i + 1, j, [xb[i + 1], yb[j]], [xb[i + 1], yb[j + 1]]),
                (i, j + 1, [xb[i], yb[j + 1]], [xb[i + 1], yb[j + 1]]),
            ] {
                if ni + 1 >= xb.len() || nj + 1 >= yb.len() {
                    continue;
                }
                let Some((ncls, _, noff)) = cell_info(ni, nj) else { continue };
                let za = [z_of(e0[0], e0[1], cls, off), z_of(e1[0], e1[1], cls, off)];
                let zb = [z_of(e0[0], e0[1], ncls, noff), z_of(e1[0], e1[1], ncls, noff)];
                if (za[0] - zb[0]).abs() > 0.01 || (za[1] - zb[1]).abs() > 0.01 {
                    let higher = if off >= noff { cls } else { ncls };
                    let face_lab =
                        label(if higher == class::ROAD { class::ROAD } else { class::SIDEWALK }, 0);
                    prims.quad(
                        [e0[0], e0[1], za[0]],
                        [e1[0], e1[1], za[1]],
                        [e1[0], e1[1], zb[1]],
                        [e0[0], e0[1], zb[0]],
                        mat::CONCRETE,
                        face_lab,
                    );
                }
            }
        }
    }
    // Lane markings: dashed centre lines on two-lane roads, lane separators on wider ones.
    let road_lab = label(class::ROAD, 0);
    for (axis_is_x, lines, halfs, lanes, cross_lines, cross_half) in [
        (true, &grid.ys, &grid.hy, &grid.ly, &grid.xs, &grid.hx),
        (false, &grid.xs, &grid.hx, &grid.lx, &grid.ys, &grid.hy),
    ] {
        for (k, &c) in lines.iter().enumerate() {
            let mut offs = vec![0.0];
            if lanes[k] >= 2 {
                offs.push(p.lane_w);
                offs.push(-p.lane_w);
            }
            let _ = halfs;
            let (lo, hi) = if axis_is_x { (bmin[0], bmax[0]) } else { (bmin[1], bmax[1]) };
            let mut u = lo;
            while u < hi {
                let (u0, u1) = (u, u + 3.0);
                u += 9.0;
                // skip intersections
                let (ci, dc) = Grid::nearest(cross_lines, (u0 + u1) / 2.0);
                if dc.abs() < cross_half[ci] + 3.0 {
                    continue;
                }
                for &o in &offs {
                    let pt = |a: f64, b: f64| -> V3 {
                        let (x, y) = if axis_is_x { (a, c + b) } else { (c + b, a) };
                        [x, y, terrain.h(x, y) + 0.004]
                    };
                    let (mx, my) =
                        if axis_is_x { ((u0 + u1) / 2.0, c + o) } else { (c + o, (u0 + u1) / 2.0) };
                    if !corridor.near(mx, my) {
                        continue;
                    }
                    let w = if o == 0.0 { 0.08 } else { 0.06 };
                    prims.quad(
                        pt(u0, o - w),
                        pt(u1, o - w),
                        pt(u1, o + w),
                        pt(u0, o + w),
                        mat::MARKING,
                        road_lab,
                    );
                }
            }
        }
    }
    // Blocks: buildings, yards, street furniture, parked cars.
    for bi in 0..grid.xs.len() - 1 {
        for bj in 0..grid.ys.len() - 1 {
            let x0 = grid.xs[bi] + grid.hx[bi];
            let x1 = grid.xs[bi + 1] - grid.hx[bi + 1];
            let y0 = grid.ys[bj] + grid.hy[bj];
            let y1 = grid.ys[bj + 1] - grid.hy[bj + 1];
            let corners = [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [(x0 + x1) / 2.0, (y0 + y1) / 2.0]];
            if !corners.iter().any(|c| corridor.near(c[0], c[1])) {
                continue;
            }
            let mut brng = rng.fork(((bi as u64) << 20) ^ bj as u64);
            let block = BlockCtx { x0, x1, y0, y1, sw: grid.sw, curb: p.curb_h };
            // The four sides: (start, direction along the side, outward normal toward the street).
            let sides = [
                ([x0, y0], [1.0, 0.0], [0.0, -1.0], x1 - x0),
                ([x1, y0], [0.0, 1.0], [1.0, 0.0], y1 - y0),
                ([x1, y1], [-1.0, 0.0], [0.0, 1.0], x1 - x0),
                ([x0, y1], [0.0, -1.0], [-1.0, 0.0], y1 - y0),
            ];
            for (start, along, out, len) in sides {
                let mid = [start[0] + along[0] * len / 2.0, start[1] + along[1] * len / 2.0];
                if !corridor.near(mid[0], mid[1]) && !corridor.near(start[0], start[1]) {
                    continue;
                }
                let side = Side { start, along, out, len };
                match style {
                    Style::Suburban => suburban_side(&side, &block, terrain, &mut brng, prims, ids),
                    _ => urban_side(&side, &block, terrain, &mut brng, prims, ids),
                }
                furniture_side(style, &side, &block, p, terrain, &mut brng, prims, ids);
            }
        }
    }
}

struct BlockCtx {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    sw: f64,
    curb: f64,
}

struct Side {
    start: [f64; 2],
    along: [f64; 2],
    out: [f64; 2],
    len: f64,
}

impl Side {
    /// A point `u` along the side and `w` inward from the block edge (the curb line).
    fn at(&self, u: f64, w: f64) -> [f64; 2] {
        [
            self.start[0] + self.along[0] * u - self.out[0] * w,
            self.start[1] + self.along[1] * u - self.out[1] * w,
        ]
    }
    fn yaw(&self) -> f64 {
        self.along[1].atan2(self.along[0])
    }
}

/// A box on a side: `u` range along, `w` range inward, z range; axis-aligned in the world.
fn side_box(side: &Side, u: (f64, f64), w: (f64, f64), z: (f64, f64), m: u16, lab: u32, prims: &mut Prims) {
    let a = side.at(u.0, w.0);
    let b = side.at(u.1, w.1);
    prims.aabox([a[0].min(b[0]), a[1].min(b[1]), z.0], [a[0].max(b[0]), a[1].max(b[1]), z.1], m, lab);
}

fn urban_side(
    side: &Side,
    block: &BlockCtx,
    terrain: &Terrain,
    rng: &mut Rng,
    prims: &mut Prims,
    _ids: &mut InstanceIds,
) {
    let depth_max = ((block.x1 - block.x0).min(block.y1 - block.y0) / 2.0 - block.sw - 1.0).max(6.0);
    let mut u = block.sw + rng.range(0.0, 2.0);
    let end = side.len - block.sw;
    let bld = label(class::BUILDING, 0);
    while u < end - 4.0 {
        if rng.chance(0.18) {
            u += rng.range(2.0, 9.0); // gap between buildings
            continue;
        }
        let width = rng.range(8.0, 26.0).min(end - u);
        let depth = rng.range(9.0, 18.0).min(depth_max);
        let floors = rng.int(2, 7) as f64;
        let floor_h = rng.range(2.9, 3.5);
        let height = floors * floor_h + rng.range(0.3, 1.5);
        let w0 = block.sw + rng.range(0.0, 0.6) + if rng.chance(0.15) { rng.range(1.0, 4.0) } else { 0.0 };
        let mid = side.at(u + width / 2.0, w0);
        let z0 = terrain.h(mid[0], mid[1]) + block.curb - 0.3;
        let glass_setback = rng.range(0.15, 0.35);
        // Core (interior walls) 3 m behind the glass; glass layer; frame of pillars and floor slabs.
        side_box(
            side,
            (u, u + width),
            (w0 + glass_setback + 3.0, w0 + depth),
            (z0, z0 + height),
            mat::FACADE,
            bld,
            prims,
        );
        let glass = [side.at(u, w0 + glass_setback), side.at(u + width, w0 + glass_setback + 0.04)];
        prims.porous_box(
            [(glass[0][0] + glass[1][0]) / 2.0, (glass[0][1] + glass[1][1]) / 2.0, z0 + height / 2.0],
            [
                ((glass[1][0] - glass[0][0]) / 2.0).abs().max(0.02),
                ((glass[1][1] - glass[0][1]) / 2.0).abs().max(0.02),
                height / 2.0,
            ],
            0.0,
            mat::GLASS,
            bld,
            -0.5,
        );
        let bay = rng.range(2.4, 4.2);
        let bays = (width / bay).round().max(1.0) as usize;
        let bay = width / bays as f64;
        let pillar = rng.range(0.3, 0.9).min(bay * 0.4);
        for k in 0..=bays {
            let uc = u + k as f64 * bay;
            let (ua, ub) = ((uc - pillar / 2.0).max(u), (uc + pillar / 2.0).min(u + width));
            side_box(
                side,
                (ua, ub),
                (w0, w0 + glass_setback + 3.0),
                (z0, z0 + height),
                mat::FACADE,
                bld,
                prims,
            );
        }
        let slab = rng.range(0.25, 0.9);
        let shop = rng.chance(0.5);
        for f in 0..=floors as usize {
            let zf = z0 + f as f64 * floor_h;
            let top = if f == floors as usize { z0 + height } else { zf + slab };
            let bottom = if f == 0 { z0 } else { zf };
            let top = if f == 0 { (z0 + if shop { 0.6 } else { 1.0 }).max(top) } else { top };
            side_box(
                side,
                (u, u + width),
                (w0, w0 + glass_setback + 3.0),
                (bottom, top),
                mat::FACADE,
                bld,
                prims,
            );
        }
        // Balconies on some buildings.
        if floors >= 3.0 && rng.chance(0.35) {
            let every = rng.int(1, 2) as usize;
            for f in 1..floors as usize {
                for k in (0..bays).step_by(every + 1) {
                    let (ua, ub) = (u + k as f64 * bay + pillar, u + (k + 1) as f64 * bay - pillar * 0.2);
                    let zf = z0 + f as f64 * floor_h;
                    let deep = rng.range(0.9, 1.4).min(block.sw - 0.5).max(0.3);
                    side_box(side, (ua, ub), (w0 - deep, w0), (zf, zf + 0.15), mat::CONCRETE, bld, prims);
                    let a = side.at(ua, w0 - deep);
                    let b = side.at(ub, w0 - deep + 0.05);
                    let c = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0, zf + 0.6];
                    prims.porous_box(
                        c,
                        [
                            ((b[0] - a[0]) / 2.0).abs().max(0.025),
                            ((b[1] - a[1]) / 2.0).abs().max(0.025),
                            0.45,
                        ],
                        0.0,
                        mat::METAL,
                        bld,
                        -0.45,
                    );
                }
            }
        }
        // Roof parapet.
        side_box(
            side,
            (u, u + width),
            (w0, w0 + 0.3),
            (z0 + height, z0 + height + 0.6),
            mat::FACADE,
            bld,
            prims,
        );
        u += width;
        if rng.chance(0.3) {
            u += rng.range(0.0, 1.0);
        }
    }
    // Courtyard behind: a few trees.
    for _ in 0..rng.int(0, 2) {
        let p = side.at(rng.range(0.2, 0.8) * side.len, depth_max + rng.range(1.0, 4.0));
        if p[0] > block.x0 + 2.0 && p[0] < block.x1 - 2.0 && p[1] > block.y0 + 2.0 && p[1] < block.y1 - 2.0 {
            builder::tree(rng, [p[0], p[1], terrain.h(p[0], p[1]) + block.curb], [1.0, 1.6], 0, prims);
        }
    }
}

fn suburban_side(
    side: &Side,
    block: &BlockCtx,
    terrain: &Terrain,
    rng: &mut Rng,
    prims: &mut Prims,
    ids: &mut InstanceIds,
) {
    let depth_max = ((block.x1 - block.x0).min(block.y1 - block.y0) / 2.0 - block.sw - 1.0).max(8.0);
    let mut u = block.sw + rng.range(2.0, 6.0);
    let end = side.len - block.sw - 2.0;
    let bld = label(class::BUILDING, 0);
    while u < end - 10.0 {
        let lot = rng.range(14.0, 26.0).min(end - u);
        let setback = block.sw + rng.range(4.0, 9.0);
        let (hw, hd) =
            (rng.range(8.0, 14.0).min(lot - 3.0), rng.range(7.0, 11.0).min(depth_max - setback + block.sw));
        let hu = u + rng.range(1.0, (lot - hw).max(1.2));
        let mid = side.at(hu + hw / 2.0, setback + hd / 2.0);
        let z0 = terrain.h(mid[0], mid[1]) + block.curb - 0.2;
        let wall_h = if rng.chance(0.4) { rng.range(5.0, 6.5) } else { rng.range(2.8, 3.4) };
        side_box(side, (hu, hu + hw), (setback, setback + hd), (z0, z0 + wall_h), mat::FACADE, bld, prims);
        // Windows: thin glass panes just proud of the front wall.
        let n_win = (hw / 3.0) as usize;
        for k in 0..n_win {
            let wu = hu + 1.0 + k as f64 * (hw - 2.0) / n_win.max(1) as f64;
            for zf in [z0 + 0.9, z0 + 3.7] {
                if zf + 1.3 > z0 + wall_h {
                    continue;
                }
                side_box(
                    side,
                    (wu, wu + 1.2),
                    (setback - 0.04, setback),
                    (zf, zf + 1.3),
                    mat::GLASS,
                    bld,
                    prims,
                );
            }
        }
        // Gable roof along the side direction.
        let ridge = rng.range(1.5, 3.0);
        let a = side.at(hu - 0.3, setback - 0.4);
        let b = side.at(hu + hw + 0.3, setback - 0.4);
        let c = side.at(hu + hw + 0.3, setback + hd + 0.4);
        let d = side.at(hu - 0.3, setback + hd + 0.4);
        let m1 = side.at(hu - 0.3, setback + hd / 2.0);
        let m2 = side.at(hu + hw + 0.3, setback + hd / 2.0);
        let (ze, zr) = (z0 + wall_h, z0 + wall_h + ridge);
        prims.quad(
            [a[0], a[1], ze],
            [b[0], b[1], ze],
            [m2[0], m2[1], zr],
            [m1[0], m1[1], zr],
            mat::ROOF,
            bld,
        );
        prims.quad(
            [d[0], d[1], ze],
            [m1[0], m1[1], zr],
            [m2[0], m2[1], zr],
            [c[0], c[1], ze],
            mat::ROOF,
            bld,
        );
        let ga = side.at(hu, setback);
        let gd = side.at(hu, setback + hd);
        let gm = side.at(hu, setback + hd / 2.0);
        prims.tri([ga[0], ga[1], ze], [gm[0], gm[1], zr], [gd[0], gd[1], ze], mat::FACADE, bld);
        let gb = side.at(hu + hw, setback);
        let gc = side.at(hu + hw, setback + hd);
        let gn = side.at(hu + hw, setback + hd / 2.0);
        prims.tri([gb[0], gb[1], ze], [gn[0], gn[1], zr], [gc[0], gc[1], ze], mat::FACADE, bld);
        // Garage or shed beside the house.
        if rng.chance(0.4) && hu + hw + 4.0 < u + lot {
            side_box(
                side,
                (hu + hw + 0.5, hu + hw + 3.8),
                (setback + 1.0, setback + 7.0),
                (z0, z0 + 2.6),
                mat::FACADE,
                bld,
                prims,
            );
        }
        // Front boundary: hedge, fence or nothing.
        let r = rng.f64();
        let z_front = {
            let m = side.at(u + lot / 2.0, block.sw + 0.5);
            terrain.h(m[0], m[1]) + block.curb
        };
        if r < 0.4 {
            let h = rng.range(0.8, 1.8);
            let a = side.at(u + 0.5, block.sw + 0.2);
            let b = side.at(u + lot - 3.5, block.sw + 0.2 + rng.range(0.5, 1.0));
            prims.porous_box(
                [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0, z_front + h / 2.0],
                [((b[0] - a[0]) / 2.0).abs().max(0.25), ((b[1] - a[1]) / 2.0).abs().max(0.25), h / 2.0],
                0.0,
                mat::LEAVES,
                label(class::VEGETATION, 0),
                0.35,
            );
        } else if r < 0.7 {
            let h = rng.range(0.8, 1.6);
            let a = side.at(u + 0.5, block.sw + 0.2);
            let b = side.at(u + lot - 3.5, block.sw + 0.26);
            let pass = if rng.chance(0.5) { -0.5 } else { 0.0 };
            prims.porous_box(
                [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0, z_front + h / 2.0],
                [((b[0] - a[0]) / 2.0).abs().max(0.03), ((b[1] - a[1]) / 2.0).abs().max(0.03), h / 2.0],
                0.0,
                mat::WOOD,
                label(class::FENCE, 0),
                pass,
            );
        }
        // Front-yard trees and bushes.
        for _ in 0..rng.int(0, 2) {
            let pt = side.at(
                u + rng.range(1.0, lot - 1.0),
                block.sw + rng.range(1.5, setback - block.sw - 1.0).max(1.0),
            );
            let base = [pt[0], pt[1], terrain.h(pt[0], pt[1]) + block.curb];
            if rng.chance(0.6) {
                builder::tree(rng, base, [0.8, 1.5], 0, prims);
            } else {
                let rr = rng.range(0.5, 1.2);
                prims.ellipsoid(
                    [base[0], base[1], base[2] + rr * 0.6],
                    [rr, rr, rr * 0.8],
                    mat::LEAVES,
                    label(class::VEGETATION, 0),
                    0.3,
                );
            }
        }
        // A car in the driveway.
        if rng.chance(0.4) {
            let inst = ids.next();
            let car = builder::car_local(rng, label(class::CAR, inst));
            let pt = side.at(u + lot - 2.2, block.sw + 3.5);
            let yaw = side.out[1].atan2(side.out[0]);
            builder::place(&car, [pt[0], pt[1], terrain.h(pt[0], pt[1]) + block.curb], yaw, prims);
        }
        u += lot;
    }
}

#[allow(clippy::too_many_arguments)]
fn furniture_side(
    style: Style,
    side: &Side,
    block: &BlockCtx,
    p: &StyleParams,
    terrain: &Terrain,
    rng: &mut Rng,
    prims: &mut Prims,
    ids: &mut InstanceIds,
) {
    let z_at = |pt: [f64; 2], off: f64| terrain.h(pt[0], pt[1]) + off;
    let yaw = side.yaw();
    // Street lamps.
    let mut u = rng.range(3.0, 15.0);
    let spacing = rng.range(22.0, 35.0);
    while u < side.len - 3.0 {
        let pt = side.at(u, 0.45);
        builder::lamp(rng, [pt[0], pt[1], z_at(pt, block.curb)], side.out, ids.next(), prims);
        u += spacing;
    }
    // Street trees (on some streets).
    if rng.chance(if style == Style::Urban { 0.75 } else { 0.55 }) {
        let mut u = rng.range(4.0, 10.0);
        let spacing = rng.range(7.0, 13.0);
        while u < side.len - 4.0 {
            let pt = side.at(u, (block.sw * 0.5).max(0.8));
            if rng.chance(0.85) {
                builder::tree(rng, [pt[0], pt[1], z_at(pt, block.curb)], [0.8, 1.3], ids.next(), prims);
            }
            u += spacing;
        }
    }
    // Signs near the corners, bins and bollards.
    for u in [rng.range(1.0, 4.0), side.len - rng.range(1.0, 4.0)] {
        if rng.chance(0.5) {
            let pt = side.at(u, 0.4);
            builder::sign(
                rng,
                [pt[0], pt[1], z_at(pt, block.curb)],
                [-side.along[0], -side.along[1]],
                ids.next(),
                prims,
            );
        }
    }
    for _ in 0..rng.int(0, 3) {
        let pt = side.at(rng.range(2.0, side.len - 2.0), rng.range(0.3, block.sw - 0.3).max(0.3));
        let z = z_at(pt, block.curb);
        prims.boxed(
            [pt[0], pt[1], z + 0.5],
            [0.3, 0.3, 0.5],
            yaw,
            mat::METAL,
            label(class::OTHER_OBJECT, ids.next()),
        );
    }
    // Parked cars in the parking lane.
    if p.parking_w > 0.0 {
        let mut u = 7.0 + rng.range(0.0, 4.0);
        while u < side.len - 9.0 {
            let len = 4.6;
            if rng.chance(p.parked_occupancy) {
                let pt = side.at(u + len / 2.0, -p.parking_w / 2.0 - rng.range(-0.1, 0.15));
                let inst = ids.next();
                let car = builder::car_local(rng, label(class::CAR, inst));
                let flip = if rng.chance(0.85) { 0.0 } else { std::f64::consts::PI };
                // Cars park in the driving direction of the lane next to them (right-hand traffic).
                let dir_yaw = (-side.along[1]).atan2(-side.along[0]) + flip;
                builder::place(&car, [pt[0], pt[1], z_at(pt, 0.0)], dir_yaw + rng.range(-0.03, 0.03), prims);
            }
            u += len + rng.range(0.6, 2.5);
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn grid_agents(
    style: Style,
    grid: &Grid,
    p: &StyleParams,
    corridor: &Corridor,
    driven: f64,
    duration_s: f64,
    rng: &mut Rng,
    agents: &mut Vec<Agent>,
    ids: &mut InstanceIds,
) {
    let n = grid.xs.len();
    let near_nodes: Vec<(usize, usize)> = (1..n - 1)
        .flat_map(|i| (1..n - 1).map(move |j| (i, j)))
        .filter(|&(i, j)| corridor.near(grid.xs[i], grid.ys[j]))
        .collect();
    if near_nodes.is_empty() {
        return;
    }
    let km = (driven / 1000.0).max(0.2);
    let keep = |i: usize, j: usize| corridor.near(grid.xs[i], grid.ys[j]);
    // A road user's route: a random walk on the grid turning at 40 % of the intersections.
    let walk = |rng: &mut Rng, start, dir, length_m, off: &dyn Fn(i64, f64) -> f64| {
        grid_walk(
            grid,
            start,
            dir,
            length_m,
            rng,
            off,
            &keep,
            &mut |rng, c| random_turn(rng, c, 0.4),
            &CITY_FILLETS,
        )
    };
    let lane_w = p.lane_w;
    // Moving cars.
    for _ in 0..(p.cars_per_km * km).ceil() as usize {
        let Some(&start) = rng.pick(&near_nodes) else { break };
        let dir = rng.int(0, 3) as usize;
        let v = rng.range(5.0, 12.0);
        let lane_pick = rng.f64();
        let off = move |lanes: i64, _hw: f64| {
            ((lane_pick * lanes as f64).floor().min(lanes as f64 - 1.0) + 0.5) * lane_w
        };
        let (path, _) = walk(rng, start, dir, v * duration_s + 50.0, &off);
        let inst = ids.next();
        let local = builder::car_local(rng, label(class::MOVING_CAR, inst));
        let s0 = rng.range(0.0, 40.0);
        agents.push(Agent::new(path, Gait::Drive { s0, v }, local));
    }
    // Cyclists near the curb.
    for _ in 0..(p.cyclists_per_km * km).ceil() as usize {
        let Some(&start) = rng.pick(&near_nodes) else { break };
        let dir = rng.int(0, 3) as usize;
        let v = rng.range(3.0, 6.5);
        let parking = p.parking_w;
        let off = move |lanes: i64, _hw: f64| lanes as f64 * lane_w - 0.9 + parking * 0.0;
        let (path, _) = walk(rng, start, dir, v * duration_s + 50.0, &off);
        let inst = ids.next();
        let local = builder::cyclist_local(rng, label(class::MOVING_BICYCLIST, inst));
        agents.push(Agent::new(path, Gait::Drive { s0: rng.range(0.0, 20.0), v }, local));
    }
    // Pedestrians walking (or standing) on the sidewalks along a block side.
    for _ in 0..(p.peds_per_km * km).ceil() as usize {
        let Some(&(i, j)) = rng.pick(&near_nodes) else { break };
        let horizontal = rng.chance(0.5);
        let side_sign = if rng.chance(0.5) { 1.0 } else { -1.0 };
        let (a, b) = if horizontal {
            let y = grid.ys[j] + side_sign * (grid.hy[j] + grid.sw * rng.range(0.3, 0.8));
            ([grid.xs[i] + grid.hx[i] + 1.0, y], [grid.xs[i + 1] - grid.hx[i + 1] - 1.0, y])
        } else {
            let x = grid.xs[i] + side_sign * (grid.hx[i] + grid.sw * rng.range(0.3, 0.8));
            ([x, grid.ys[j] + grid.hy[j] + 1.0], [x, grid.ys[j + 1] - grid.hy[j + 1] - 1.0])
        };
        let mut path = Path::default();
        path.push(Seg::Line { a, b });
        let inst = ids.next();
        let standing = rng.chance(0.2);
        let (cls, v) =
            if standing { (class::PERSON, 0.0) } else { (class::MOVING_PERSON, rng.range(0.8, 1.7)) };
        let mut local = builder::person_local(rng.range(1.55, 1.95), label(cls, inst));
        // Persons stand on the sidewalk (curb height above the road).
        for prim in &mut local.list {
            lift(prim, p.curb_h);
        }
        let s0 = rng.range(0.0, 2.0 * path.length());
        agents.push(Agent::new(path, Gait::PingPong { s0, v }, local));
    }
    let _ = style;
}

fn lift(prim: &mut Primitive, dz: f64) {
    use crate::geom::Shape;
    match &mut prim.shape {
        Shape::Box { center, .. } | Shape::Ellipsoid { center, .. } => center[2] += dz,
        Shape::Cylinder { base, .. } => base[2] += dz,
        Shape::Triangle { a, b, c } => {
            a[2] += dz;
            b[2] += dz;
            c[2] += dz;
        }
    }
}

/// A vector helper for callers.
pub fn v3(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}
