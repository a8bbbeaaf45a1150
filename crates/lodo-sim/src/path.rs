//! Planar paths (straight lines and circular arcs, arc-length parameterised) and vehicle-like speed profiles.

use crate::rng::Rng;

/// One piece of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Seg {
    /// Straight from `a` to `b`.
    Line {
        /// Start.
        a: [f64; 2],
        /// End.
        b: [f64; 2],
    },
    /// Circular arc around `center`, starting at angle `start_rad`, turning by `sweep_rad` (positive: left).
    Arc {
        /// Centre.
        center: [f64; 2],
        /// Radius.
        radius_m: f64,
        /// Angle of the start point seen from the centre.
        start_rad: f64,
        /// Signed turn angle.
        sweep_rad: f64,
    },
}

impl Seg {
    fn length(&self) -> f64 {
        match *self {
            Seg::Line { a, b } => ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt(),
            Seg::Arc { radius_m, sweep_rad, .. } => radius_m * sweep_rad.abs(),
        }
    }

    /// (x, y, heading, curvature) at distance `s` from the segment start.
    fn eval(&self, s: f64) -> [f64; 4] {
        match *self {
            Seg::Line { a, b } => {
                let len = self.length().max(1e-9);
                let (dx, dy) = ((b[0] - a[0]) / len, (b[1] - a[1]) / len);
                [a[0] + dx * s, a[1] + dy * s, dy.atan2(dx), 0.0]
            }
            Seg::Arc { center, radius_m, start_rad, sweep_rad } => {
                let sign = sweep_rad.signum();
                let ang = start_rad + sign * s / radius_m;
                let heading = ang + sign * std::f64::consts::FRAC_PI_2;
                [center[0] + radius_m * ang.cos(), center[1] + radius_m * ang.sin(), heading, sign / radius_m]
            }
        }
    }
}

/// A path: segments with cumulative lengths.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Path {
    segs: Vec<Seg>,
    cum: Vec<f64>,
}

impl Path {
    /// Append a segment (skipping degenerate ones).
    pub fn push(&mut self, seg: Seg) {
        let len = seg.length();
        if len < 1e-6 {
            return;
        }
        let start = self.length();
        self.segs.push(seg);
        self.cum.push(start + len);
    }

    /// Total length.
    pub fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// (x, y, heading, curvature) at arc length `s` (clamped to the path).
    pub fn eval(&self, s: f64) -> [f64; 4] {
        if self.segs.is_empty() {
            return [0.0; 4];
        }
        let s = s.clamp(0.0, self.length());
        let i = self.cum.partition_point(|&c| c < s).min(self.segs.len() - 1);
        let start = if i == 0 { 0.0 } else { self.cum[i - 1] };
        self.segs[i].eval(s - start)
    }

    /// Sample points every `step_m`.
    pub fn sample(&self, step_m: f64) -> Vec<[f64; 4]> {
        let n = (self.length() / step_m).ceil() as usize + 1;
        (0..n).map(|k| self.eval(k as f64 * step_m)).collect()
    }
}

/// Add a line from the current end `p` to `q`, then a fillet turning from direction `d_in` into `d_out` at corner
/// `corner` with radius `r`; returns the new current point (the end of the fillet).
pub fn line_and_fillet(
    path: &mut Path,
    p: [f64; 2],
    corner: [f64; 2],
    d_in: [f64; 2],
    d_out: [f64; 2],
    r: f64,
) -> [f64; 2] {
    let t1 = [corner[0] - d_in[0] * r, corner[1] - d_in[1] * r];
    let t2 = [corner[0] + d_out[0] * r, corner[1] + d_out[1] * r];
    path.push(Seg::Line { a: p, b: t1 });
    let cross = d_in[0] * d_out[1] - d_in[1] * d_out[0];
    if cross.abs() < 1e-9 {
        path.push(Seg::Line { a: t1, b: t2 });
        return t2;
    }
    let left = cross > 0.0;
    // Centre: from t1 along the normal toward the turn.
    let n = if left { [-d_in[1], d_in[0]] } else { [d_in[1], -d_in[0]] };
    let center = [t1[0] + n[0] * r, t1[1] + n[1] * r];
    let start = (t1[1] - center[1]).atan2(t1[0] - center[0]);
    let turn = d_out[1].atan2(d_out[0]) - d_in[1].atan2(d_in[0]);
    let turn = (turn + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    path.push(Seg::Arc { center, radius_m: r, start_rad: start, sweep_rad: turn });
    t2
}

/// A stop on a path: where and for how long.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    /// Arc length of the stop line.
    pub s_m: f64,
    /// Standing time.
    pub dwell_s: f64,
}

/// Driving behaviour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Driver {
    /// Cruise speeds are drawn from this range, m/s.
    pub cruise_mps: (f64, f64),
    /// Distance between changes of the cruise speed, metres.
    pub cruise_change_m: f64,
    /// Maximum acceleration, m/s².
    pub accel_mps2: f64,
    /// Comfortable braking, m/s².
    pub brake_mps2: f64,
    /// Maximum lateral acceleration in curves, m/s².
    pub lateral_mps2: f64,
    /// Hard speed cap, m/s.
    pub max_mps: f64,
    /// Cap on the yaw rate in curves (speed × curvature), rad/s; infinite for the car, whose curve speeds only
    /// the lateral acceleration limits.
    pub max_yaw_rate_rps: f64,
    /// Lead time of the braking look-ahead, seconds: curve and stop limits are planned from where the driver will
    /// be this much later, so that the speed controller's lag does not carry it into a curve too fast. 0 for the
    /// car (whose drives enter curves up to ~1.5 m/s above the limit, as recorded since the first sequences).
    pub lead_s: f64,
}

/// A time-sampled motion along a path: arc length, speed and longitudinal acceleration every `dt_s`.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// Sample period.
    pub dt_s: f64,
    /// Arc length per sample.
    pub s_m: Vec<f64>,
    /// Speed per sample.
    pub v_mps: Vec<f64>,
    /// Acceleration per sample.
    pub a_mps2: Vec<f64>,
}

impl Motion {
    /// Drive `path` for `duration_s` seconds from rest (or from `v0`), obeying curvature limits, stops and a
    /// randomly varying cruise speed. Stops at the path end.
    pub fn drive(
        path: &Path,
        stops: &[Stop],
        driver: &Driver,
        v0: f64,
        duration_s: f64,
        dt_s: f64,
        rng: &mut Rng,
    ) -> Self {
        Self::drive_with_curvature(path, &|s| path.eval(s)[3], stops, driver, v0, duration_s, dt_s, rng)
    }

    /// [`Motion::drive`] with the curve speed limits taken from `curvature(s)` (1/m) instead of the path's own
    /// (a path with a lateral weave on top curves more than the path).
    #[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
    pub fn drive_with_curvature(
        path: &Path,
        curvature: &dyn Fn(f64) -> f64,
        stops: &[Stop],
        driver: &Driver,
        v0: f64,
        duration_s: f64,
        dt_s: f64,
        rng: &mut Rng,
    ) -> Self {
        // Speed limit from curvature, sampled every metre, with a backward braking pass.
        let step = 1.0;
        let n = (path.length() / step).ceil() as usize + 2;
        let mut vlim: Vec<f64> = (0..n)
            .map(|k| {
                let kappa = curvature(k as f64 * step).abs();
                if kappa > 1e-9 {
                    (driver.lateral_mps2 / kappa)
                        .sqrt()
                        .min(driver.max_mps)
                        .min(driver.max_yaw_rate_rps / kappa)
                } else {
                    driver.max_mps
                }
            })
            .collect();
        if let Some(last) = vlim.last_mut() {
            *last = 0.0;
        }
        for k in (0..n - 1).rev() {
            vlim[k] = vlim[k].min((vlim[k + 1].powi(2) + 2.0 * driver.brake_mps2 * step).sqrt());
        }
        let steps = (duration_s / dt_s).ceil() as usize + 1;
        let mut s_m = Vec::with_capacity(steps);
        let mut v_mps = Vec::with_capacity(steps);
        let mut a_mps2 = Vec::with_capacity(steps);
        let (mut s, mut v) = (0.0f64, v0);
        let mut cruise = rng.range(driver.cruise_mps.0, driver.cruise_mps.1);
        let mut next_change = rng.range(0.5, 1.5) * driver.cruise_change_m;
        let mut stop_i = 0usize;
        let mut dwell_left = 0.0f64;
        for _ in 0..steps {
            s_m.push(s);
            v_mps.push(v);
            if s > next_change {
                cruise = rng.range(driver.cruise_mps.0, driver.cruise_mps.1);
                next_change = s + rng.range(0.5, 1.5) * driver.cruise_change_m;
            }
            while stop_i < stops.len() && stops[stop_i].s_m < s - 0.5 {
                stop_i += 1;
            }
            let mut target = cruise.min(vlim[((s / step) as usize).min(n - 1)]);
            // Look ahead along the braking distance (curvature limits ahead).
            let horizon = (v * v / (2.0 * driver.brake_mps2) + 2.0) / step;
            let k0 = (s / step) as usize;
            for k in k0..(k0 + horizon as usize + 1).min(n) {
                let d = (k as f64 * step - s - v * driver.lead_s).max(0.0);
                target = target.min((vlim[k].powi(2) + 2.0 * driver.brake_mps2 * d).sqrt());
            }
            let mut a;
            if dwell_left > 0.0 {
                dwell_left -= dt_s;
                a = -v / dt_s;
                if dwell_left <= 0.0 {
                    stop_i += 1;
                }
            } else {
                if let Some(stop) = stops.get(stop_i) {
                    let d = stop.s_m - s;
                    if d <= 0.6 && v < 1.0 {
                        dwell_left = stop.dwell_s;
                    }
                    target =
                        target.min((2.0 * driver.brake_mps2 * (d - 0.3 - v * driver.lead_s).max(0.0)).sqrt());
                }
                let lag = if target < v { 0.3 } else { 0.8 };
                a = ((target - v) / lag).clamp(-1.6 * driver.brake_mps2, driver.accel_mps2);
            }
            if v + a * dt_s < 0.0 {
                a = -v / dt_s;
            }
            // What the body feels (pitch) is bounded; the last cm/s of a stop are a tiny jerk, not a crash.
            let a = a.clamp(-2.0 * driver.brake_mps2, driver.accel_mps2);
            a_mps2.push(a);
            v = (v + a * dt_s).max(0.0);
            s = (s + v * dt_s).min(path.length());
        }
        Self { dt_s, s_m, v_mps, a_mps2 }
    }

    /// Interpolated (s, v, a) at time `t_s` (clamped).
    pub fn at(&self, t_s: f64) -> (f64, f64, f64) {
        if self.s_m.is_empty() {
            return (0.0, 0.0, 0.0);
        }
        let x = (t_s / self.dt_s).clamp(0.0, (self.s_m.len() - 1) as f64);
        let i = (x.floor() as usize).min(self.s_m.len().saturating_sub(2));
        let f = x - i as f64;
        let j = (i + 1).min(self.s_m.len() - 1);
        let lerp = |v: &[f64]| v[i] + (v[j] - v[i]) * f;
        (lerp(&self.s_m), lerp(&self.v_mps), lerp(&self.a_mps2))
    }

    /// Duration covered.
    pub fn duration_s(&self) -> f64 {
        self.s_m.len().saturating_sub(1) as f64 * self.dt_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fillet_turns_left_and_keeps_length() {
        let mut p = Path::default();
        let end = line_and_fillet(&mut p, [0.0, 0.0], [50.0, 0.0], [1.0, 0.0], [0.0, 1.0], 10.0);
        p.push(Seg::Line { a: end, b: [50.0, 50.0] });
        let expected = 40.0 + 10.0 * std::f64::consts::FRAC_PI_2 + 40.0;
        assert!((p.length() - expected).abs() < 1e-9);
        let q = p.eval(p.length());
        assert!((q[0] - 50.0).abs() < 1e-9 && (q[1] - 50.0).abs() < 1e-9);
        assert!((q[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        let mid = p.eval(40.0 + 5.0 * std::f64::consts::FRAC_PI_2);
        assert!((mid[3] - 0.1).abs() < 1e-9, "left turn has positive curvature");
        // continuity at the fillet start
        let a = p.eval(39.999);
        let b = p.eval(40.001);
        assert!((a[0] - b[0]).abs() < 0.01 && (a[1] - b[1]).abs() < 0.01);
    }

    #[test]
    fn motion_respects_limits_and_stops() {
        let mut p = Path::default();
        let end = line_and_fillet(&mut p, [0.0, 0.0], [200.0, 0.0], [1.0, 0.0], [0.0, -1.0], 8.0);
        p.push(Seg::Line { a: end, b: [200.0, -300.0] });
        let driver = Driver {
            cruise_mps: (12.0, 14.0),
            cruise_change_m: 100.0,
            accel_mps2: 2.0,
            brake_mps2: 2.5,
            lateral_mps2: 2.5,
            max_mps: 15.0,
            max_yaw_rate_rps: f64::INFINITY,
            lead_s: 0.0,
        };
        let stops = [Stop { s_m: 100.0, dwell_s: 3.0 }];
        let m = Motion::drive(&p, &stops, &driver, 0.0, 60.0, 0.01, &mut Rng::new(1));
        assert!(m.v_mps.iter().all(|v| *v <= 15.0 + 1e-9));
        // It stands still near s = 100 for about 3 s.
        let standing =
            m.s_m.iter().zip(&m.v_mps).filter(|(s, v)| (**s - 100.0).abs() < 1.0 && **v < 0.05).count();
        assert!((250..400).contains(&standing), "{standing}");
        // In the 8 m curve the speed is at most sqrt(2.5 * 8) ≈ 4.5 m/s.
        for (s, v) in m.s_m.iter().zip(&m.v_mps) {
            if (*s - 197.0).abs() < 2.0 {
                assert!(*v < 5.0, "{v} at {s}");
            }
        }
        assert!(m.s_m.windows(2).all(|w| w[1] >= w[0]));
    }
}
