//! The sensor's motion: what carries it ([`Platform`]: today's car, a fast road car, an aggressive driver, a
//! handheld walker), how it moves along its route (speed profile, slaloms, look-around sweeps, shake) and its pose
//! `world_from_lidar` at any time ([`Ego`]).
//!
//! Every platform follows a route of the street grid or the open road ([`crate::route`], the highway's lane):
//! the path is known to be free of static geometry, so no platform passes through a building. What differs is
//! on top of the path: the speed profile (a [`Driver`] per platform, with a yaw-rate cap in the curve speed
//! limit), a lateral weave (the aggressive driver's slaloms, inside the road) and the attitude (the walker's
//! look-around yaw sweeps, gait and hand shake). The car ([`Platform::Car`], the default) is the simulator's ego
//! from before platforms existed, byte for byte.

use std::f64::consts::{PI, TAU};

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use crate::SimError;
use crate::Style;
use crate::path::{Driver, Motion, Path, Stop};
use crate::rng::Rng;
use crate::route::{
    CITY_FILLETS, Fillets, KITTI_FILLETS, KittiLikePlanner, Route, grid_walk, kitti_loop, random_turn,
};
use crate::sensor::SensorModel;
use crate::world::{
    Grid, HIGHWAY_SHOULDER_M, StyleParams, Terrain, WorldVariation, grid_size, highway_centerline,
    offset_path,
};

/// Sample period of the ego and agent motion, seconds.
pub const MOTION_DT_S: f64 = 0.01;

/// What carries the sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Platform {
    /// A car in town or on the open road: 0–16 m/s (≤ 1.6 m per scan at 10 Hz), yaw rates below 45°/s, the
    /// simulator's ego before platforms existed (the default, byte for byte).
    #[default]
    Car,
    /// A fast road drive: cruise speeds of 25–49 m/s changing every ~400 m (≤ 4.9 m per scan at 10 Hz), braking
    /// for curves (4 m/s² lateral), few stops; in town it turns at 20 % of the crossings on wide corners.
    FastRoad,
    /// An aggressive driver: 9–19.5 m/s, sharp fast corners (7 m/s² lateral, yaw rate capped at 55°/s), slaloms
    /// inside the road on straights, hard accelerations (4.5 m/s²) and braking (7 m/s², emergency stops every
    /// 150–400 m), cruise speed changes every ~70 m.
    Aggressive,
    /// A handheld (or legged) sensor at 1.4–1.6 m: walking at 1–1.9 m/s down the driving lane (the one path known
    /// to be free of lamps, trees and bins; on the open road the shoulder), stopping at crossings, with gait
    /// (bob, sway, stride roll), hand shake in all six degrees of freedom, a slowly drifting pitch and roll of a
    /// few degrees, and look-around yaw sweeps of 35–90° at peak rates up to 80°/s (total yaw rate ≤ 88°/s).
    Handheld,
}

impl Platform {
    /// Every platform, in the order of [`Platform::name`]'s list.
    pub const ALL: [Platform; 4] =
        [Platform::Car, Platform::FastRoad, Platform::Aggressive, Platform::Handheld];

    /// Lower-case name, as `lodo simulate --platform` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Platform::Car => "car",
            Platform::FastRoad => "fast-road",
            Platform::Aggressive => "aggressive",
            Platform::Handheld => "handheld",
        }
    }

    /// Parse `car`, `fast-road`, `aggressive` or `handheld`.
    pub fn parse(text: &str) -> Result<Self, SimError> {
        Self::ALL.into_iter().find(|p| p.name() == text).ok_or_else(|| {
            SimError::BadConfig(format!(
                "unknown platform `{text}` (expected car, fast-road, aggressive or handheld)"
            ))
        })
    }

    /// Parse a comma-separated list (`car,fast-road`), at least one.
    pub fn parse_list(text: &str) -> Result<Vec<Self>, SimError> {
        let list: Vec<Self> = text.split(',').map(|t| Self::parse(t.trim())).collect::<Result<_, _>>()?;
        if list.is_empty() {
            return Err(SimError::BadConfig("empty platform list".into()));
        }
        Ok(list)
    }

    /// The stated bound on the sensor's speed, m/s (translation per scan ≤ this × the frame period; the car's
    /// and drivers' bounds include the body's bounce, the walker's its gait and shake).
    pub fn max_speed_mps(self) -> f64 {
        match self {
            Platform::Car => 16.0,
            Platform::FastRoad => 50.0,
            Platform::Aggressive => 20.0,
            Platform::Handheld => 2.2,
        }
    }

    /// The stated bound on the sensor's yaw rate, degrees per second.
    pub fn max_yaw_rate_deg_s(self) -> f64 {
        match self {
            Platform::Car => 45.0,
            Platform::FastRoad => 40.0,
            Platform::Aggressive => 60.0,
            Platform::Handheld => 90.0,
        }
    }

    /// The sensor as this platform carries it: the handheld sensor has no car hood hiding its low beams.
    pub fn carried_sensor(self, sensor: &SensorModel) -> SensorModel {
        let mut s = sensor.clone();
        if self == Platform::Handheld {
            s.ego_hood = None;
        }
        s
    }

    /// The driver of this platform; the car's is the style's. `speed_scale` scales the cruise and top speeds
    /// (a corpus variation), capped at the platform's top speed.
    pub(crate) fn driver(self, style: &Driver, speed_scale: f64) -> Driver {
        let d = match self {
            Platform::Car => return *style,
            Platform::FastRoad => Driver {
                cruise_mps: (25.0, 49.0),
                cruise_change_m: 400.0,
                accel_mps2: 4.0,
                brake_mps2: 5.0,
                lateral_mps2: 4.0,
                max_mps: 49.0,
                max_yaw_rate_rps: 35f64.to_radians(),
                lead_s: 0.4,
            },
            Platform::Aggressive => Driver {
                cruise_mps: (9.0, 19.5),
                cruise_change_m: 70.0,
                accel_mps2: 4.5,
                brake_mps2: 7.0,
                lateral_mps2: 7.0,
                max_mps: 19.5,
                max_yaw_rate_rps: 55f64.to_radians(),
                lead_s: 0.4,
            },
            Platform::Handheld => Driver {
                cruise_mps: (1.0, 1.9),
                cruise_change_m: 20.0,
                accel_mps2: 0.8,
                brake_mps2: 1.2,
                lateral_mps2: 1.0,
                max_mps: 1.9,
                max_yaw_rate_rps: 30f64.to_radians(),
                lead_s: 0.4,
            },
        };
        let top = (d.max_mps * speed_scale).min(d.max_mps);
        let k = top / d.max_mps;
        Driver { cruise_mps: (d.cruise_mps.0 * k, d.cruise_mps.1 * k), max_mps: top, ..d }
    }

    /// Probability of turning at a crossing when the variation does not set one.
    pub(crate) fn turn_prob(self) -> f64 {
        match self {
            Platform::Car | Platform::Handheld => 0.45,
            Platform::FastRoad => 0.2,
            Platform::Aggressive => 0.6,
        }
    }

    /// Probability of a stop at a crossing, from the style's.
    pub(crate) fn stop_prob(self, style_prob: f64) -> f64 {
        match self {
            Platform::Car | Platform::Aggressive => style_prob,
            Platform::FastRoad => 0.3 * style_prob,
            Platform::Handheld => 0.3,
        }
    }

    /// Stops at crossings: how far before the crossing road, and the range of standing times of the random walk.
    fn stop_rule(self) -> (f64, (f64, f64)) {
        match self {
            Platform::Car => (3.0, (1.0, 8.0)),
            Platform::FastRoad => (3.0, (1.0, 4.0)),
            Platform::Aggressive => (3.0, (0.5, 3.0)),
            Platform::Handheld => (1.0, (1.0, 5.0)),
        }
    }

    fn fillets(self, route: Route) -> &'static Fillets {
        match (self, route) {
            (Platform::Car, Route::KittiLike) | (Platform::FastRoad, _) => &KITTI_FILLETS,
            _ => &CITY_FILLETS,
        }
    }
}

/// One sinusoid: amplitude, frequency (Hz), phase (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Wave {
    amp: f64,
    freq_hz: f64,
    phase: f64,
}

impl Wave {
    fn draw(rng: &mut Rng, amp: (f64, f64), freq_hz: (f64, f64)) -> Self {
        Self {
            amp: rng.range(amp.0, amp.1),
            freq_hz: rng.range(freq_hz.0, freq_hz.1),
            phase: rng.range(0.0, TAU),
        }
    }

    fn sum(waves: &[Wave], t_s: f64) -> f64 {
        waves.iter().map(|w| w.amp * (TAU * w.freq_hz * t_s + w.phase).sin()).sum()
    }

    /// Bound on the rate of a sum of waves.
    fn max_rate(waves: &[Wave]) -> f64 {
        waves.iter().map(|w| w.amp * TAU * w.freq_hz).sum()
    }
}

/// A lateral weave along the path (the aggressive driver's slaloms): windows of a few wavelengths on straights,
/// each moving the car `amp` to the left and weaving ±`amp` around that, faded in and out over a wavelength, so
/// the car stays between its lane's right edge and the centre of the lane to its left.
#[derive(Debug, Clone, Default, PartialEq)]
struct Weave {
    windows: Vec<WeaveWindow>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct WeaveWindow {
    s0_m: f64,
    len_m: f64,
    wavelength_m: f64,
    amp_m: f64,
}

impl Weave {
    /// Plan windows on the straights of `path` (no curvature within 15 m): gaps of 40–150 m.
    fn plan(path: &Path, rng: &mut Rng, amp_m: (f64, f64)) -> Self {
        let straight = |a: f64, b: f64| {
            let mut s = a;
            while s <= b {
                if path.eval(s)[3].abs() > 1e-9 {
                    return false;
                }
                s += 1.0;
            }
            true
        };
        let mut windows = Vec::new();
        let mut s = 30.0 + rng.range(0.0, 60.0);
        while s < path.length() - 200.0 {
            let wavelength_m = rng.range(24.0, 40.0);
            let len_m = wavelength_m * rng.int(2, 4) as f64;
            let amp = rng.range(amp_m.0, amp_m.1);
            if straight(s - 15.0, s + len_m + 15.0) {
                windows.push(WeaveWindow { s0_m: s, len_m, wavelength_m, amp_m: amp });
                s += len_m + rng.range(40.0, 150.0);
            } else {
                s += 10.0;
            }
        }
        Self { windows }
    }

    fn is_empty(&self) -> bool {
        self.windows.is_empty()
    }

    /// Lateral offset to the left at arc length `s`.
    fn offset(&self, s: f64) -> f64 {
        let k = self.windows.partition_point(|w| w.s0_m + w.len_m < s);
        let Some(w) = self.windows.get(k) else { return 0.0 };
        if s < w.s0_m {
            return 0.0;
        }
        let u = s - w.s0_m;
        let ramp = |x: f64| {
            let x = (x / w.wavelength_m).clamp(0.0, 1.0);
            x * x * x * (x * (6.0 * x - 15.0) + 10.0)
        };
        let env = ramp(u).min(ramp(w.len_m - u));
        env * w.amp_m * (1.0 - (TAU * u / w.wavelength_m).cos())
    }

    /// (offset, its first and second derivative along the path) at `s`.
    fn at(&self, s: f64) -> (f64, f64, f64) {
        let h = 0.25;
        let (a, b, c) = (self.offset(s - h), self.offset(s), self.offset(s + h));
        (b, (c - a) / (2.0 * h), (c - 2.0 * b + a) / (h * h))
    }
}

/// A look-around turn of the walker's sensor: from one yaw offset to the next with a raised-cosine profile.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LookTurn {
    t0_s: f64,
    dur_s: f64,
    from_rad: f64,
    to_rad: f64,
}

/// How a handheld sensor is carried: height, gait, drift, shake and look-around.
#[derive(Debug, Clone, PartialEq)]
struct Carry {
    height_m: f64,
    step_m: f64,
    bob_m: f64,
    sway_m: f64,
    surge_m: f64,
    gait_yaw_rad: f64,
    gait_pitch_rad: f64,
    gait_roll_rad: f64,
    pitch0_rad: f64,
    roll0_rad: f64,
    drift_pitch: [Wave; 2],
    drift_roll: [Wave; 2],
    /// Hand shake: x (forward), y (left), z (m); yaw, pitch, roll (rad).
    shake: [[Wave; 2]; 6],
    look: Vec<LookTurn>,
}

/// Total yaw rate the walker's sensor may reach, rad/s (the platform's bound, 90°/s, with a margin).
const HANDHELD_YAW_BUDGET_RPS: f64 = 88.0 * PI / 180.0;

impl Carry {
    fn draw(rng: &mut Rng) -> Self {
        let deg = |a: f64, b: f64| (a.to_radians(), b.to_radians());
        let shake_m = (0.002, 0.006);
        let shake_rad = deg(0.05, 0.15);
        let f_shake = (1.5, 4.0);
        let mut two = |amp: (f64, f64), f: (f64, f64)| [Wave::draw(rng, amp, f), Wave::draw(rng, amp, f)];
        let shake = [
            two(shake_m, f_shake),
            two(shake_m, f_shake),
            two(shake_m, f_shake),
            two(shake_rad, f_shake),
            two(deg(0.1, 0.3), f_shake),
            two(deg(0.1, 0.3), f_shake),
        ];
        let drift_pitch = two(deg(1.0, 3.0), (0.05, 0.3));
        let drift_roll = two(deg(1.0, 2.5), (0.05, 0.3));
        Self {
            height_m: rng.range(1.4, 1.6),
            step_m: rng.range(0.65, 0.8),
            bob_m: rng.range(0.015, 0.035),
            sway_m: rng.range(0.015, 0.03),
            surge_m: rng.range(0.005, 0.015),
            gait_yaw_rad: 0.6f64.to_radians(),
            gait_pitch_rad: rng.range(0.5, 1.5).to_radians(),
            gait_roll_rad: rng.range(0.8, 2.0).to_radians(),
            pitch0_rad: rng.range(-3.0, 3.0).to_radians(),
            roll0_rad: rng.range(-2.0, 2.0).to_radians(),
            drift_pitch,
            drift_roll,
            shake,
            look: Vec::new(),
        }
    }

    /// Gait amplitude factor at speed `v` (1 at 1.4 m/s, none standing).
    fn gait(v_mps: f64) -> f64 {
        (v_mps / 1.4).min(1.4)
    }

    /// Bound on the yaw rate of gait and shake at speeds up to `v_max`.
    fn wobble_yaw_rate(&self, v_max: f64) -> f64 {
        Self::gait(v_max) * self.gait_yaw_rad * PI * v_max / self.step_m + Wave::max_rate(&self.shake[3])
    }

    /// Plan the look-around turns over `duration_s`: the first within a second, then one after every 0.4–2.5 s
    /// of looking, each 35–90° to a new offset within ±100° of the walking direction (or back to it), at a peak
    /// rate of 50–80°/s lowered so that path turn + look + gait + shake stay within the budget.
    fn plan_look(&mut self, rng: &mut Rng, duration_s: f64, path_rate: &[f64], v_max: f64) {
        let budget = HANDHELD_YAW_BUDGET_RPS - self.wobble_yaw_rate(v_max);
        let window = (3.0 / MOTION_DT_S) as usize;
        let max_lim = 100f64.to_radians();
        let mut t = rng.range(0.2, 1.0);
        let mut psi = 0.0f64;
        while t < duration_s {
            let target = if psi.abs() > 0.6 && rng.chance(0.3) {
                0.0
            } else {
                let step = rng.range(35.0, 90.0).to_radians();
                let up = if psi + step > max_lim {
                    false
                } else if psi - step < -max_lim {
                    true
                } else {
                    rng.chance(0.5)
                };
                if up { psi + step } else { psi - step }
            };
            let delta = target - psi;
            let i0 = ((t / MOTION_DT_S) as usize).min(path_rate.len());
            let path_max =
                path_rate[i0..(i0 + window).min(path_rate.len())].iter().fold(0.0f64, |m, r| m.max(*r));
            let peak = rng.range(50.0, 80.0).to_radians().min(budget - path_max).max(0.2);
            let dur_s = delta.abs() * PI / (2.0 * peak);
            self.look.push(LookTurn { t0_s: t, dur_s, from_rad: psi, to_rad: target });
            psi = target;
            t += dur_s + rng.range(0.4, 2.5);
        }
    }

    fn look_at(&self, t_s: f64) -> f64 {
        let k = self.look.partition_point(|l| l.t0_s <= t_s);
        let Some(l) = k.checked_sub(1).map(|k| self.look[k]) else { return 0.0 };
        if t_s >= l.t0_s + l.dur_s {
            return l.to_rad;
        }
        let u = (t_s - l.t0_s) / l.dur_s;
        l.from_rad + (l.to_rad - l.from_rad) * 0.5 * (1.0 - (PI * u).cos())
    }
}

/// Heading of the chord of `path` from `s − 1` to `s + 1` m: the tangent on lines and arcs, and a smooth turn
/// instead of a kink at the vertices of a polyline (the open road's lanes).
fn chord_heading(path: &Path, s: f64) -> f64 {
    let a = path.eval((s - 1.0).max(0.0));
    let b = path.eval((s + 1.0).min(path.length()));
    if (b[0] - a[0]).hypot(b[1] - a[1]) < 1e-6 { path.eval(s)[2] } else { (b[1] - a[1]).atan2(b[0] - a[0]) }
}

/// The sensor's carrier: its path, its motion along it and how it moves on top.
#[derive(Debug, Clone)]
pub struct Ego {
    path: Path,
    motion: Motion,
    wobble: [[f64; 3]; 4], // amplitude rad, frequency Hz, phase
    mount_height_m: f64,
    mount: UnitQuaternion<f64>,
    platform: Platform,
    weave: Weave,
    carry: Option<Box<Carry>>,
}

impl Ego {
    /// What carries the sensor.
    pub fn platform(&self) -> Platform {
        self.platform
    }

    /// Speed along the path at time `t_s`.
    pub fn speed_mps(&self, t_s: f64) -> f64 {
        self.motion.at(t_s).1
    }

    /// Distance along the path up to time `t_s`.
    pub fn distance_m(&self, t_s: f64) -> f64 {
        self.motion.at(t_s).0
    }

    /// The path the carrier follows.
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// Distance along the path at the end of the planned motion.
    pub fn planned_distance_m(&self) -> f64 {
        self.motion.s_m.last().copied().unwrap_or(0.0)
    }

    /// Ground position (x, y) at time `t_s` (the path point, with the weave's lateral offset).
    pub fn position_xy(&self, t_s: f64) -> [f64; 2] {
        let (s, _, _) = self.motion.at(t_s);
        let q = self.path.eval(s);
        if self.weave.is_empty() {
            return [q[0], q[1]];
        }
        let d = self.weave.offset(s);
        [q[0] - q[2].sin() * d, q[1] + q[2].cos() * d]
    }

    /// The yaw the sensor may turn through during a sweep of `sweep_s` beyond what the car would (0 for the
    /// car, whose agent culling was tuned without it), for the agent culling of rolling sweeps.
    pub fn sweep_yaw_margin_rad(&self, sweep_s: f64) -> f64 {
        match self.platform {
            Platform::Car => 0.0,
            p => p.max_yaw_rate_deg_s().to_radians() * sweep_s,
        }
    }

    /// `world_from_lidar` at time `t_s` (0 = first frame).
    pub fn world_from_lidar(&self, t_s: f64, terrain: &Terrain) -> Isometry3<f64> {
        match &self.carry {
            Some(c) => self.carried(t_s, terrain, c),
            None => self.driven(t_s, terrain),
        }
    }

    fn driven(&self, t_s: f64, terrain: &Terrain) -> Isometry3<f64> {
        let (s, v, a) = self.motion.at(t_s);
        let q = self.path.eval(s);
        let (mut x, mut y, mut yaw, mut kappa) = (q[0], q[1], q[2], q[3]);
        if !self.weave.is_empty() {
            let (d, d1, d2) = self.weave.at(s);
            x -= yaw.sin() * d;
            y += yaw.cos() * d;
            yaw += d1.atan();
            kappa += d2;
        }
        let g = terrain.grad(x, y);
        let (sy, cy) = yaw.sin_cos();
        let slope_fwd = g[0] * cy + g[1] * sy;
        let slope_left = -g[0] * sy + g[1] * cy;
        let mut pitch = -slope_fwd.atan() - 0.006 * a;
        let mut roll = slope_left.atan() + 0.004 * v * v * kappa;
        let mut bounce = 0.0;
        for (k, w) in self.wobble.iter().enumerate() {
            let s = w[0] * (std::f64::consts::TAU * w[1] * t_s + w[2]).sin();
            match k {
                0 | 1 => pitch += s * (0.3 + v / 15.0),
                2 => roll += s * (0.3 + v / 15.0),
                _ => bounce += 5.0 * s,
            }
        }
        let z = terrain.h(x, y) + self.mount_height_m + bounce;
        let rot = UnitQuaternion::from_euler_angles(roll, pitch, yaw) * self.mount;
        Isometry3::from_parts(Translation3::new(x, y, z), rot)
    }

    fn carried(&self, t_s: f64, terrain: &Terrain, c: &Carry) -> Isometry3<f64> {
        let (s, v, _) = self.motion.at(t_s);
        let q = self.path.eval(s);
        let heading = chord_heading(&self.path, s);
        let g = Carry::gait(v);
        // One stride (two steps) per 2·step_m: bob and pitch once per step, sway, roll and yaw once per stride.
        let th = PI * s / c.step_m;
        let sh = &c.shake;
        let surge = g * c.surge_m * (2.0 * th).sin() + Wave::sum(&sh[0], t_s);
        let sway = g * c.sway_m * th.sin() + Wave::sum(&sh[1], t_s);
        let (sn, cs) = heading.sin_cos();
        let x = q[0] + cs * surge - sn * sway;
        let y = q[1] + sn * surge + cs * sway;
        let gr = terrain.grad(x, y);
        let slope_fwd = gr[0] * cs + gr[1] * sn;
        let slope_left = -gr[0] * sn + gr[1] * cs;
        let z = terrain.h(x, y) + c.height_m + g * c.bob_m * (2.0 * th).cos() + Wave::sum(&sh[2], t_s);
        let yaw = heading + c.look_at(t_s) + g * c.gait_yaw_rad * th.sin() + Wave::sum(&sh[3], t_s);
        let pitch = -slope_fwd.atan()
            + c.pitch0_rad
            + Wave::sum(&c.drift_pitch, t_s)
            + g * c.gait_pitch_rad * (2.0 * th).cos()
            + Wave::sum(&sh[4], t_s);
        let roll = slope_left.atan()
            + c.roll0_rad
            + Wave::sum(&c.drift_roll, t_s)
            + g * c.gait_roll_rad * th.sin()
            + Wave::sum(&sh[5], t_s);
        let rot = UnitQuaternion::from_euler_angles(roll, pitch, yaw) * self.mount;
        Isometry3::from_parts(Translation3::new(x, y, z), rot)
    }
}

/// What [`plan_ego`] needs from the world builder.
pub(crate) struct EgoSetup<'a> {
    pub style: Style,
    pub params: &'a StyleParams,
    pub variation: &'a WorldVariation,
    pub turn_prob: f64,
    pub duration_s: f64,
    pub max_len: f64,
    pub sensor: &'a SensorModel,
}

/// Plan the ego of a world: its route (random walk or KITTI-like loop on the grid, or the open road's lane),
/// stops, speed profile and the platform's motion on top. Draws from the world generator's streams 2–6 and 9–13
/// (the car's from 2–6, 9 and 10 only, as before platforms).
pub(crate) fn plan_ego(setup: &EgoSetup<'_>, rng: &Rng) -> Ego {
    let EgoSetup { style, params: p, variation, turn_prob, duration_s, max_len, sensor } = *setup;
    let platform = variation.platform;
    let (stop_back_m, dwell_s) = platform.stop_rule();
    let fillets = platform.fillets(variation.route);
    let (path, mut stops) = match style {
        Style::Highway => {
            let (path, _) = highway_centerline(&mut rng.fork(2), max_len + 400.0);
            let lane = if platform == Platform::Handheld {
                p.lanes.1 as f64 * p.lane_w + 0.5 * HIGHWAY_SHOULDER_M
            } else {
                p.lane_w * 1.5
            };
            (offset_path(&path, -lane, 4.0), Vec::new())
        }
        _ => {
            let grid_n = grid_size(platform, max_len);
            let grid = Grid::new(&mut rng.fork(3), p, grid_n);
            let lane_w = p.lane_w;
            let ego_off = move |lanes: i64, _hw: f64| -> f64 { (lanes as f64 - 0.5) * lane_w };
            let start = (grid_n / 2, grid_n / 2);
            match variation.route {
                Route::RandomWalk => {
                    let (path, crossings) = grid_walk(
                        &grid,
                        start,
                        0,
                        max_len,
                        &mut rng.fork(4),
                        &ego_off,
                        &|_, _| true,
                        &mut |rng, c| random_turn(rng, c, turn_prob),
                        fillets,
                    );
                    let mut srng = rng.fork(5);
                    let mut stops: Vec<Stop> = Vec::new();
                    for &s in crossings.iter().filter(|s| **s > 30.0) {
                        if srng.chance(p.stop_prob) {
                            stops.push(Stop {
                                s_m: s - stop_back_m,
                                dwell_s: srng.range(dwell_s.0, dwell_s.1),
                            });
                        }
                    }
                    (path, stops)
                }
                Route::KittiLike => {
                    // A loop of about 35 % of the distance the top speed would cover: at a mean speed the drive is
                    // back through its start after about two thirds of what it drives.
                    let loop_m = 0.35 * duration_s * p.driver.max_mps;
                    let mean_block_m = 0.5 * (p.block.0 + p.block.1);
                    let half_blocks = (loop_m / (2.0 * mean_block_m)).round() as i64;
                    let mut planner =
                        KittiLikePlanner { moves: kitti_loop(&mut rng.fork(10), half_blocks), done: 0 };
                    let out_m = loop_m * 0.5;
                    let (path, crossings) = grid_walk(
                        &grid,
                        start,
                        0,
                        max_len,
                        &mut rng.fork(4),
                        &ego_off,
                        &|_, _| true,
                        &mut |rng, c| planner.choose(rng, c),
                        fillets,
                    );
                    let mut srng = rng.fork(5);
                    let mut stops: Vec<Stop> = Vec::new();
                    for &s in crossings.iter().filter(|s| **s > 30.0) {
                        if srng.chance(p.stop_prob) {
                            stops.push(Stop { s_m: s - stop_back_m, dwell_s: srng.range(2.0, 8.0) });
                        }
                    }
                    // At least one long stop (a red light) on the way out, at the first crossing after 200 m.
                    if !stops.iter().any(|st| st.s_m < out_m && st.dwell_s >= 4.0)
                        && let Some(&s) = crossings.iter().find(|s| **s > 200.0)
                    {
                        stops.retain(|st| (st.s_m - (s - stop_back_m)).abs() > 1.0);
                        stops.push(Stop { s_m: s - stop_back_m, dwell_s: srng.range(4.0, 8.0) });
                        stops.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
                    }
                    (path, stops)
                }
            }
        }
    };
    let weave = if platform == Platform::Aggressive {
        let amp = if style == Style::Highway { (1.2, 1.6) } else { (0.8, 1.1) };
        // Emergency stops between the crossings' stops.
        let mut hrng = rng.fork(11);
        let mut s = hrng.range(150.0, 400.0);
        while s < path.length() {
            if stops.iter().all(|st| (st.s_m - s).abs() > 30.0) {
                stops.push(Stop { s_m: s, dwell_s: hrng.range(0.3, 1.5) });
            }
            s += hrng.range(150.0, 400.0);
        }
        stops.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
        Weave::plan(&path, &mut rng.fork(12), amp)
    } else {
        Weave::default()
    };
    let mut drng = rng.fork(6);
    let v0 = drng.range(0.0, p.driver.cruise_mps.0);
    let v0 = if variation.route == Route::KittiLike { 0.0 } else { v0 };
    let motion = if weave.is_empty() {
        Motion::drive(&path, &stops, &p.driver, v0, duration_s, MOTION_DT_S, &mut drng)
    } else {
        let curvature = |s: f64| path.eval(s)[3].abs() + weave.at(s).2.abs();
        Motion::drive_with_curvature(
            &path,
            &curvature,
            &stops,
            &p.driver,
            v0,
            duration_s,
            MOTION_DT_S,
            &mut drng,
        )
    };
    let wobble = {
        let mut w = rng.fork(9);
        [0; 4].map(|_| [w.range(0.0005, 0.0015), w.range(0.3, 2.5), w.range(0.0, 6.3)])
    };
    let mount = UnitQuaternion::from_euler_angles(
        sensor.mount_roll_deg.to_radians(),
        sensor.mount_pitch_deg.to_radians(),
        0.0,
    );
    let mut mount_height_m = sensor.mount_height_m;
    let carry = (platform == Platform::Handheld).then(|| {
        let mut c = Carry::draw(&mut rng.fork(13));
        mount_height_m = c.height_m;
        // The path's own turn rate per motion sample (chord heading), for the look-around budget.
        let heading: Vec<f64> = motion.s_m.iter().map(|&s| chord_heading(&path, s)).collect();
        let path_rate: Vec<f64> = heading
            .windows(2)
            .map(|w| ((w[1] - w[0] + PI).rem_euclid(TAU) - PI).abs() / MOTION_DT_S)
            .collect();
        c.plan_look(&mut rng.fork(14), duration_s, &path_rate, p.driver.max_mps);
        Box::new(c)
    });
    Ego { path, motion, wobble, mount_height_m, mount, platform, weave, carry }
}
