//! Casting one sweep of the sensor into the world: per-column sensor poses (rolling sweep), static geometry via
//! the BVH, moving agents at the firing time, the return model (detection, noise, reflectance) and KITTI's point
//! order.

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use crate::geom::{Hit, Ray, dot};
use crate::material::MATERIALS;
use crate::rng::{fast_normal, hash, mix64, normal_from, unit_f64};
use crate::sensor::SensorModel;
use crate::world::World;

/// Signal level above which detection is decided by a bound (see `shade`).
const SURE_SIGNAL: f64 = 8.0;

/// One return before output: point in the LiDAR frame, reflectance and label.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Return {
    p: [f32; 4],
    label: u32,
}

/// A rendered scan: KITTI points and SemanticKITTI labels, one per point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RenderedScan {
    /// `[x, y, z, reflectance]` in the LiDAR frame at the scan's reference time (the forward-looking instant).
    pub points: Vec<[f32; 4]>,
    /// `class | instance << 16` per point.
    pub labels: Vec<u32>,
    /// Each point's time relative to the scan's reference time, seconds: its column's firing time with
    /// [`SweepOptions::motion_skew`] (from −½ to +½ sweep), 0 without.
    pub times_s: Vec<f32>,
}

/// Reusable buffers for [`render_scan`].
#[derive(Debug, Default)]
pub struct RenderBuffers {
    slots: Vec<Option<Return>>,
    candidates: Vec<Vec<u32>>,
}

/// Options of one sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepOptions {
    /// Reference time of the scan (the pose written to the pose file), seconds.
    pub t_ref_s: f64,
    /// Rolling sweep: each column is fired from the pose at its own time (KITTI's raw scans are like this).
    pub motion_skew: bool,
    /// Seed of the per-ray noise.
    pub noise_seed: u64,
    /// Frame number (part of the per-ray noise key).
    pub frame: u64,
}

/// Time offset of column `k` from the reference time, and its azimuth. Columns run clockwise seen from above,
/// starting behind the car, so the forward-looking column fires at the reference time.
pub fn column_time_azimuth(k: usize, n: usize, sweep_s: f64) -> (f64, f64) {
    let f = (k as f64 + 0.5) / n as f64;
    (-0.5 * sweep_s + f * sweep_s, std::f64::consts::PI - std::f64::consts::TAU * f)
}

/// Render one sweep into `out` (cleared first).
pub fn render_scan(
    world: &World,
    sensor: &SensorModel,
    opts: &SweepOptions,
    buf: &mut RenderBuffers,
    out: &mut RenderedScan,
) {
    let n = sensor.azimuth_steps as usize;
    let beams = sensor.beams();
    let sweep = sensor.sweep_s();
    // Per-column poses.
    let col_time = |k: usize| {
        if opts.motion_skew { opts.t_ref_s + column_time_azimuth(k, n, sweep).0 } else { opts.t_ref_s }
    };
    let poses: Vec<Isometry3<f64>> = (0..n).map(|k| world.world_from_lidar(col_time(k))).collect();
    let ref_pose = world.world_from_lidar(opts.t_ref_s);
    // Agent culling: which columns can see which agent.
    buf.candidates.resize_with(n, Vec::new);
    buf.candidates.iter_mut().for_each(Vec::clear);
    let ego_v = world.ego_speed_mps(opts.t_ref_s);
    // A rolling sweep of a fast-turning platform sees an agent at columns its yaw has moved it to.
    let yaw_margin = if opts.motion_skew { world.ego.sweep_yaw_margin_rad(sweep) } else { 0.0 };
    for (ai, agent) in world.agents.iter().enumerate() {
        let ap = agent.pose(opts.t_ref_s, &world.terrain);
        let rel = ref_pose.inverse_transform_point(&Point3::new(ap.pos[0], ap.pos[1], ap.pos[2]));
        let dist = rel.x.hypot(rel.y);
        let reach = agent.radius_m + (ap.speed_mps + ego_v) * sweep * 0.6 + 0.5;
        if dist - reach > sensor.max_range_m {
            continue;
        }
        if dist <= reach + 1.0 {
            buf.candidates.iter_mut().for_each(|c| c.push(ai as u32));
            continue;
        }
        let az = rel.y.atan2(rel.x);
        let half = (reach / dist).min(1.0).asin() + 2.0 * std::f64::consts::PI / n as f64 + yaw_margin;
        let k_of = |phi: f64| (std::f64::consts::PI - phi) / std::f64::consts::TAU * n as f64 - 0.5;
        // azimuth decreases with k: the interval [az - half, az + half] maps to [k_of(az + half), k_of(az - half)]
        let k0 = k_of(az + half).floor() as i64;
        let k1 = k_of(az - half).ceil() as i64;
        for k in k0..=k1 {
            buf.candidates[k.rem_euclid(n as i64) as usize].push(ai as u32);
        }
    }
    let elev: Vec<(f64, f64)> = sensor.elevations_deg.iter().map(|e| e.to_radians().sin_cos()).collect();
    let bias: Vec<f64> = (0..beams)
        .map(|b| {
            sensor.beam_bias_m
                * normal_from(
                    hash(&[opts.noise_seed, 0xB1A5, b as u64]),
                    hash(&[opts.noise_seed, 0xB1A6, b as u64]),
                )
        })
        .collect();
    // Detection probability at SURE_SIGNAL (see `shade`); the bound behind the shortcut needs γ ≤ 1.
    let sure_p = if sensor.incidence_exponent <= 1.0 {
        1.0 / (1.0 + SURE_SIGNAL.powf(-1.0 / sensor.detection_softness))
    } else {
        -1.0
    };
    // Beams low enough for some body-shadow sector (the azimuth test is only needed for those).
    let low_beam: Vec<bool> =
        sensor.elevations_deg.iter().map(|&el| sensor.ego_blocked.iter().any(|s| el < s.below_deg)).collect();
    let low_beam = &low_beam;
    buf.slots.clear();
    buf.slots.resize(n * beams, None);
    let candidates = &buf.candidates;
    buf.slots.par_chunks_mut(beams).enumerate().for_each(|(k, slots)| {
        let (_, phi) = column_time_azimuth(k, n, sweep);
        let (sp, cp) = phi.sin_cos();
        let pose = &poses[k];
        let t_col = col_time(k);
        let agent_poses: Vec<(usize, crate::world::AgentPose)> = candidates[k]
            .iter()
            .map(|&a| (a as usize, world.agents[a as usize].pose(t_col, &world.terrain)))
            .collect();
        let origin = pose.translation.vector;
        for (b, slot) in slots.iter_mut().enumerate() {
            let (se, ce) = elev[b];
            let dl = Vector3::new(ce * cp, ce * sp, se);
            if let Some(h) = &sensor.ego_hood
                && dl.z < 0.0
            {
                let t = h.z_m / dl.z;
                let (x, y) = (t * dl.x, t * dl.y);
                if x > 0.0 && (x / h.x_m).powi(2) + (y / h.half_width_m).powi(2) < 1.0 {
                    continue;
                }
            }
            if low_beam[b] {
                let az = dl.y.atan2(dl.x).to_degrees().rem_euclid(360.0);
                let el = sensor.elevations_deg[b];
                if sensor.ego_blocked.iter().any(|s| s.blocks(az, el)) {
                    continue;
                }
            }
            let dw = pose.rotation * dl;
            let key = hash(&[opts.noise_seed, opts.frame, b as u64, k as u64]);
            // Per-laser origin: offset perpendicular to the beam in its vertical plane.
            let vo = sensor.vertical_offset_m(b);
            let ol = Vector3::new(-vo * se * cp, -vo * se * sp, vo * ce);
            let ow = if vo == 0.0 { origin } else { origin + pose.rotation * ol };
            let ray = Ray { origin: [ow.x, ow.y, ow.z], dir: [dw.x, dw.y, dw.z], key };
            let mut best: Option<(Hit, u16, u32, u64)> = world
                .bvh
                .nearest(&ray, sensor.max_range_m)
                .map(|h| (h.hit, h.prim.material, h.prim.label, u64::from(h.index)));
            for (ai, ap) in &agent_poses {
                let (prims, bounds) = world.agents[*ai].local();
                let (s, c) = ap.yaw.sin_cos();
                let d = [ray.origin[0] - ap.pos[0], ray.origin[1] - ap.pos[1], ray.origin[2] - ap.pos[2]];
                let lo = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
                let ld = [c * ray.dir[0] + s * ray.dir[1], -s * ray.dir[0] + c * ray.dir[1], ray.dir[2]];
                let t_max = best.map_or(sensor.max_range_m, |b| b.0.t);
                let inv = [1.0 / ld[0], 1.0 / ld[1], 1.0 / ld[2]];
                if bounds.hit(lo, inv, t_max).is_none() {
                    continue;
                }
                let lray = Ray { origin: lo, dir: ld, key };
                for (pi, prim) in prims.iter().enumerate() {
                    let t_max = best.map_or(sensor.max_range_m, |b| b.0.t);
                    if let Some(h) = prim.intersect(&lray, t_max, pi as u32) {
                        best = Some((h, prim.material, prim.label, 0xA6E7_0000_0000 | *ai as u64));
                    }
                }
            }
            let Some((hit, material, label, object)) = best else { continue };
            let rate = sensor.beam_return_rate.get(b).copied().unwrap_or(1.0);
            *slot = shade(sensor, &ray, &hit, material, label, object, bias[b], rate, &dl, &ol, sure_p);
        }
    });
    out.points.clear();
    out.labels.clear();
    out.times_s.clear();
    let order = (0..n / 2).rev().chain((n / 2..n).rev());
    let order: Vec<usize> = order.collect();
    for b in 0..beams {
        for &k in &order {
            if let Some(r) = buf.slots[k * beams + b] {
                out.points.push(r.p);
                out.labels.push(r.label);
                out.times_s.push((col_time(k) - opts.t_ref_s) as f32);
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
#[inline]
fn shade(
    sensor: &SensorModel,
    ray: &Ray,
    hit: &Hit,
    material: u16,
    label: u32,
    object: u64,
    bias: f64,
    beam_rate: f64,
    dl: &Vector3<f64>,
    origin_l: &Vector3<f64>,
    sure_p: f64,
) -> Option<Return> {
    let m = MATERIALS.get(material as usize)?;
    let r = hit.t;
    let cos_i = dot(hit.normal, ray.dir).abs().clamp(1e-3, 1.0);
    let u = |tag: u64| unit_f64(mix64(ray.key ^ tag.wrapping_mul(0x9E37_79B9_7F4A_7C15)));
    // Reflectivity: per-object variation and per-point speckle.
    let obj = fast_normal(mix64(object ^ 0x000B_1EC7));
    let rho = (m.reflectivity * (m.spread * obj).exp()).clamp(0.005, 1.0);
    // Detection.
    if u(1) < m.dropout || u(2) < sensor.random_dropout || u(8) >= beam_rate {
        return None;
    }
    // signal = rho · cos^γ · (R/r)²; P(detect) = logistic(ln(signal) / softness) = 1 / (1 + signal^(-1/softness)).
    // Shortcut without the two powers: for γ ≤ 1, cos^γ ≥ cos, so rho · cos · (R/r)² ≥ SURE_SIGNAL implies
    // P(detect) ≥ `sure_p` (the logistic at SURE_SIGNAL); most near returns are decided by that bound alone.
    let range_factor = (sensor.detection_range_m / r).powi(2);
    let u3 = u(3);
    if !(rho * cos_i * range_factor >= SURE_SIGNAL && u3 < sure_p) {
        let signal = rho * cos_i.powf(sensor.incidence_exponent) * range_factor;
        let p_detect = 1.0 / (1.0 + signal.powf(-1.0 / sensor.detection_softness));
        if u3 >= p_detect {
            return None;
        }
    }
    let sigma = sensor.range_noise_m + sensor.range_noise_per_m * r;
    let range = r + bias + sigma * fast_normal(mix64(ray.key ^ 0x4A4A));
    if range < sensor.min_range_m || range > sensor.max_range_m {
        return None;
    }
    let speckle = (0.25 * fast_normal(mix64(ray.key ^ 0x6B6B))).exp();
    let refl = sensor.reflectance_gain
        * rho
        * (0.3 + 0.7 * cos_i.sqrt())
        * (1.0 - 0.35 * (r / 60.0).min(1.0))
        * speckle;
    let refl = (refl.clamp(0.0, 1.0) * 100.0).round() / 100.0;
    let refl = if refl < 0.03 { 0.0 } else { refl };
    let refl = match &sensor.zero_reflectance {
        Some(z) if u(9) < z.probability(r) => 0.0,
        _ => refl,
    };
    let p = origin_l + dl * range;
    Some(Return { p: [p.x as f32, p.y as f32, p.z as f32, refl as f32], label })
}
