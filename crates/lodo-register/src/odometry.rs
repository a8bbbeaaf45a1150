//! Streaming odometry around [`register`]: each scan is prepared once as the source of its pair; the target is
//! the persistent voxel map [`IcpOdometryConfig::voxel_map`] (the default; [`VoxelMap`], kept across scans in
//! the first scan's frame), or without it a window, the last [`IcpOdometryConfig::local_map_scans`] scans
//! (thinned, carried into the previous scan's frame with the estimated motions), or just the previous scan when
//! that is 1 (scan-to-scan); the
//! initial guess is constant velocity (or a caller's estimate, for the hybrid); the search distance and kernel
//! adapt to how well the motion model has predicted so far (as in KISS-ICP, Vizzo et al.). On the first pair,
//! whose guess is no motion at all, a GICP start stage ([`IcpOdometryConfig::start_method`]) lets a sequence
//! begin at speed.

use nalgebra::Isometry3;

use crate::grid::{PrepareConfig, PreparedScan};
use crate::icp::support;
use crate::icp::{IcpConfig, IcpMethod, register, register_to_map};
use crate::map::{VoxelMap, VoxelMapConfig, thin};
use crate::recovery::{
    RecoveryConfig, azimuth_profile, best_fit, hypotheses, scale_motion, yaw_candidates_rad,
};
use crate::{RegisterError, Registration, Result};

/// KISS-ICP's adaptive threshold: σ = RMS of past motion-model deviations larger than `min_motion_m`
/// (rotation turned into metres at `range_m`); `initial_m` until there is one. ICP then searches within 3σ with
/// a kernel of σ/3.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveThreshold {
    /// σ before any deviation is recorded, metres.
    pub initial_m: f64,
    /// Deviations at or below this are not recorded (they would shrink σ to noise), metres.
    pub min_motion_m: f64,
    /// Range at which a rotation deviation is expressed as a displacement, metres.
    pub range_m: f64,
    sse: f64,
    samples: usize,
}

impl AdaptiveThreshold {
    /// A threshold with nothing recorded.
    pub fn new(initial_m: f64, min_motion_m: f64, range_m: f64) -> Self {
        Self { initial_m, min_motion_m, range_m, sse: 0.0, samples: 0 }
    }
    /// The current σ, metres.
    pub fn sigma_m(&self) -> f64 {
        if self.samples == 0 { self.initial_m } else { (self.sse / self.samples as f64).sqrt() }
    }
    /// Record how far the final estimate was from the prediction.
    pub fn update(&mut self, predicted: &Isometry3<f64>, estimated: &Isometry3<f64>) {
        let dev = predicted.inverse() * estimated;
        let e = 2.0 * self.range_m * (dev.rotation.angle() / 2.0).sin() + dev.translation.vector.norm();
        if e.is_finite() && e > self.min_motion_m {
            self.sse += e * e;
            self.samples += 1;
        }
    }
}

/// Settings of [`IcpOdometry`].
#[derive(Debug, Clone, PartialEq)]
pub struct IcpOdometryConfig {
    /// Scan filtering and voxel sizes.
    pub prepare: PrepareConfig,
    /// The ICP (its `max_correspondence_m` / `kernel_m` are overridden by the adaptive threshold).
    pub icp: IcpConfig,
    /// σ before the motion model has a record, metres (KISS-ICP: 2 m).
    pub initial_sigma_m: f64,
    /// Deviations at or below this do not enter σ, metres.
    pub min_motion_m: f64,
    /// Range for turning rotation deviations into metres.
    pub model_range_m: f64,
    /// Search distance = `sigma_factor`·σ, kernel = σ / `sigma_factor`.
    pub sigma_factor: f64,
    /// σ never goes below this, metres (default 0.3: a kernel of at least 0.1 m and a search of at least 0.9
    /// m). KISS-ICP has no such floor. Without it, σ of the first few recorded deviations can be as small as 0.11
    /// m, the kernel then 4 cm, and on the fresh simulated seed 11 `icp-po2pl` drifted 0.82 % / 0.47 °/100 m
    /// where it drifts 0.03 % / 0.03 with the floor; on the demo's KITTI-like drive 0.10 % / 0.046 became 0.06 %
    /// / 0.030. A floor of 0.2 or 0.25 m is not enough (seq 11: 0.18 % at 0.25), 0.35 and 0.45 m do as well as
    /// 0.3 (docs/methods.md, "The σ floor").
    pub min_sigma_m: f64,
    /// Lower bound of the search distance, metres (keeps enough matches when σ gets tiny).
    pub min_correspondence_m: f64,
    /// Upper bound of the search distance, metres (bounds the cost of a query).
    pub max_correspondence_m: f64,
    /// Undo the motion during a sweep of a spinning LiDAR with constant velocity, taking each point's time from
    /// its azimuth (the sweep starting and ending behind the sensor, as on KITTI's HDL-64E); off by default.
    pub deskew: bool,
    /// Undo the motion during a sweep with each point's own time where the scan has one
    /// ([`IcpOdometry::point_times_next`]): every point moves to the mid-sweep frame along the last pair's motion
    /// per second, and [`IcpOdometry::push`] deskews a scan again along its own pair's motion where that differs
    /// (the onset of a turn) and registers it once more. It takes precedence over [`Self::deskew`]'s azimuth
    /// guess. Off by default: it needs the scans' true interval. On a simulated rolling-sweep drive it brings the
    /// mean pair error from 0.82 to 0.66 cm (0.30 cm on the same drive's compensated scans; docs/data.md).
    pub deskew_point_times: bool,
    /// Register each scan against a persistent voxel map of everything seen within its pruning distance, updated
    /// with every registered scan (the default); `None`: against the window of the last
    /// [`Self::local_map_scans`] scans (and then only those two settings below apply). On the demo's simulated
    /// test drive `icp-po2pl` drifts 0.10 % / 0.04 °/100 m with the map, 0.26 % / 0.11 with the 20-scan window
    /// (docs/methods.md).
    pub voxel_map: Option<VoxelMapConfig>,
    /// Without [`Self::voxel_map`]: register each scan against the union of this many previous scans, carried into the latest scan's frame
    /// with the estimated motion (a local map; KISS-ICP keeps a persistent one); 1 = plain scan-to-scan.
    /// Default 20, chosen on the demo's simulated test drive (1600 frames, `icp-po2pl`, devkit drift): 5 scans
    /// 0.79 % / 0.33 °/100 m, 10 0.43 / 0.18, 20 0.26 / 0.11, 30 0.19 / 0.08, 40 0.16 / 0.07, at 1, 0.92,
    /// 0.71, 0.56 and 0.35 × the frames/s of 5 scans (the target grid is rebuilt from the whole window every
    /// scan); 20 keeps 71 % of the 5-scan window's speed (docs/methods.md).
    pub local_map_scans: usize,
    /// Each scan enters the local map thinned to one point per voxel of this edge, metres (bounds the cost of
    /// rebuilding the map's target grid every scan).
    pub local_map_voxel_m: f32,
    /// On the first pair of a sequence, whose constant-velocity guess is no motion at all, align with this cost
    /// first and start the configured one from its result; `None`, or the configured cost itself: no such stage.
    /// Started from rest, point-to-plane and point-to-point ICP cannot pull a scan taken at speed out of the
    /// zero-motion minimum of the ground rings that move with the sensor (kitti-mini 04 taken every third frame,
    /// 3.9 m a pair: lost by 3.4 m); GICP's full covariances can (3.4 cm, like KISS-ICP's 3.8 cm there), and on
    /// ordinary starts the result is the same. Later pairs start from the motion of the one before.
    pub start_method: Option<IcpMethod>,
    /// Recover doubtful pairs from guess-free hypotheses (no motion, the azimuth profiles' yaw, the prediction
    /// scaled, forward steps; [`crate::recovery`]) where the registration from the prediction gives no
    /// estimate, does not converge, is degenerate, lands more than half the search distance from the prediction,
    /// fits a share of its points below [`FIT_SHARE_DROP`] × the recent pairs' running average (ICP settled in a
    /// wrong basin near a wrong prediction, as after a fast turn that stops), or is the first pair;
    /// a recovered registration replaces it only when it fits clearly better (RMS residual
    /// below 0.9 × its own with at least 0.6 × its matches). `None`: never (the constant-velocity result stands).
    pub recovery: Option<RecoveryConfig>,
}

impl Default for IcpOdometryConfig {
    fn default() -> Self {
        Self {
            prepare: PrepareConfig::default(),
            icp: IcpConfig::default(),
            initial_sigma_m: 2.0,
            min_motion_m: 0.1,
            model_range_m: 100.0,
            sigma_factor: 3.0,
            min_sigma_m: 0.3,
            min_correspondence_m: 0.5,
            max_correspondence_m: 1.0,
            deskew: false,
            deskew_point_times: false,
            voxel_map: Some(VoxelMapConfig::default()),
            local_map_scans: 20,
            local_map_voxel_m: 0.3,
            start_method: Some(IcpMethod::Gicp),
            recovery: Some(RecoveryConfig::default()),
        }
    }
}

/// One step of [`IcpOdometry`].
#[derive(Debug, Clone, PartialEq)]
pub struct OdometryStep {
    /// The estimate, or why there is none.
    pub estimate: Result<Registration>,
    /// The motion the tracker will use for this pair: the estimate, or the constant-velocity prediction when
    /// there is none.
    pub next_from_prev: Isometry3<f64>,
    /// The constant-velocity prediction for this pair.
    pub predicted: Isometry3<f64>,
    /// [`IcpOdometry::push_prepared_or_guess`] found the result from the prediction doubtful and asked for
    /// another guess (false on every other path).
    pub consulted_guess: bool,
    /// The result from the prediction was doubtful and a guess-free hypothesis of the recovery
    /// ([`IcpOdometryConfig::recovery`]) registered clearly better: the estimate is that one.
    pub recovered: bool,
}

/// Where a registration starts.
enum Guess<'a> {
    /// The constant-velocity prediction (with the first pair's start stage).
    ConstantVelocity,
    /// The caller's guess and its σ.
    Given(Isometry3<f64>, f64),
    /// The prediction, then the caller's guess too when the result is doubtful.
    WhenDoubtful(&'a mut dyn FnMut() -> Option<(Isometry3<f64>, f64)>),
}

/// A scan made ready for [`IcpOdometry::push_prepared`] by [`IcpOdometry::prepare`].
#[derive(Debug, Clone)]
pub struct PreparedInput {
    scan: PreparedScan,
    /// Range-filtered points for the local map (thinned for the window; the voxel map thins them itself), when a
    /// map is on.
    kept: Option<Vec<[f32; 3]>>,
    /// The local map as the pair's target (built from the scans before this one), when the map is on.
    map_target: Option<PreparedScan>,
    /// How many scans the tracker had taken when this was prepared: the map and the deskew motion are only valid
    /// for the very next [`IcpOdometry::push_prepared`] of the same tracker.
    scans_seen: u64,
}

/// ICP odometry (scan-to-local-map, or scan-to-scan) over a stream of scans.
#[derive(Debug, Clone)]
pub struct IcpOdometry {
    config: IcpOdometryConfig,
    prev: Option<PreparedScan>,
    last_motion: Isometry3<f64>,
    threshold: AdaptiveThreshold,
    /// Range-filtered points of the last `local_map_scans` scans, each in the latest scan's frame (newest last).
    map: std::collections::VecDeque<Vec<[f32; 3]>>,
    /// The persistent voxel map, when [`IcpOdometryConfig::voxel_map`] is set.
    voxel_map: Option<VoxelMap>,
    /// Pose of the latest scan in the voxel map's frame (the first scan's).
    map_from_prev: Isometry3<f64>,
    /// The latest scan's range-filtered points and pose in the voxel map, not inserted yet: the next push inserts
    /// them beside the next scan's preparation (on the other core), or [`Self::flush_map`] does now.
    pending_insert: Option<(Vec<[f32; 3]>, Isometry3<f64>)>,
    /// Scans taken so far (ties a [`PreparedInput`] to the state it was prepared from).
    scans_seen: u64,
    /// The time of the next scan, when the caller gave one ([`Self::stamp_next`]).
    next_stamp_s: Option<f64>,
    /// The time of the latest scan, when it had one.
    prev_stamp_s: Option<f64>,
    /// The length of the interval [`Self::last_motion`] took, seconds, when both its scans had times.
    last_dt_s: Option<f64>,
    /// Per-point times of the next scan, seconds ([`Self::point_times_next`]).
    next_point_times_s: Option<Vec<f32>>,
    /// The pair's own motion (`next_from_prev`) to deskew the next scan along, instead of the last pair's, while
    /// [`Self::push`] registers a scan a second time.
    deskew_motion: Option<Isometry3<f64>>,
    /// The share of a scan's points that the accepted registrations matched, averaged over the recent pairs
    /// (exponentially, weight [`FIT_SHARE_WEIGHT`] on the newest); `None` before the first.
    fit_share: Option<f64>,
}

impl IcpOdometry {
    /// A tracker that has seen no scan; an error for invalid voxel map settings.
    pub fn new(config: IcpOdometryConfig) -> Result<Self> {
        let threshold =
            AdaptiveThreshold::new(config.initial_sigma_m, config.min_motion_m, config.model_range_m);
        let voxel_map = config.voxel_map.clone().map(VoxelMap::new).transpose()?;
        Ok(Self {
            config,
            prev: None,
            last_motion: Isometry3::identity(),
            threshold,
            map: std::collections::VecDeque::new(),
            voxel_map,
            map_from_prev: Isometry3::identity(),
            pending_insert: None,
            scans_seen: 0,
            next_stamp_s: None,
            prev_stamp_s: None,
            last_dt_s: None,
            next_point_times_s: None,
            deskew_motion: None,
            fit_share: None,
        })
    }

    /// The persistent voxel map, when the tracker keeps one, as of the last [`Self::flush_map`]: the latest
    /// scan's points go in at the start of the next push (beside that scan's preparation), so call
    /// [`Self::flush_map`] first to see them.
    pub fn voxel_map(&self) -> Option<&VoxelMap> {
        self.voxel_map.as_ref()
    }

    /// Insert the latest scan into the voxel map now (and prune it around that scan's position) instead of at the
    /// start of the next push. Nothing to do without a voxel map or when it is up to date. The result of the
    /// next registration is the same either way.
    pub fn flush_map(&mut self) {
        update_map(self.voxel_map.as_mut(), self.pending_insert.take());
    }

    /// The settings.
    pub fn config(&self) -> &IcpOdometryConfig {
        &self.config
    }

    /// The constant-velocity prediction for the next pair (identity before any motion): the last motion, scaled
    /// to the next interval when the scans have times ([`Self::stamp_next`]).
    pub fn predicted(&self) -> Isometry3<f64> {
        let dt_s = self.next_stamp_s.zip(self.prev_stamp_s).map(|(next, prev)| next - prev);
        match dt_s.zip(self.last_dt_s) {
            Some((dt_s, last_dt_s)) => scale_motion(&self.last_motion, dt_s / last_dt_s),
            None => self.last_motion,
        }
    }

    /// The time of the next scan pushed, seconds: with times, constant velocity is per second, not per scan (a
    /// dropped frame predicts twice the motion). Call it before each push, or never (per scan, as without
    /// times); the times must increase.
    pub fn stamp_next(&mut self, stamp_s: f64) {
        self.next_stamp_s = Some(stamp_s).filter(|t| t.is_finite());
    }

    /// Per-point times of the next scan pushed, seconds (any origin: the sweep's middle is taken as the scan's
    /// instant), one per point in the order they are pushed: with [`IcpOdometryConfig::deskew_point_times`] the
    /// scan is deskewed with them. Give one per point (`lodo::Odometry` refuses another count); a point past the
    /// end of the times is left where it is. Call it before the push.
    pub fn point_times_next(&mut self, times_s: Option<&[f32]>) {
        self.next_point_times_s = times_s.map(<[f32]>::to_vec);
    }

    /// Current σ of the adaptive threshold, metres.
    pub fn sigma_m(&self) -> f64 {
        self.threshold.sigma_m()
    }

    /// Add a scan (`[x, y, z]`, metres, its LiDAR frame). Returns `None` for the first scan; afterwards the step
    /// for the pair (previous scan, this scan). `guess` replaces the constant-velocity initial guess (the hybrid
    /// passes its MKP estimate here) and `sigma_m` the adaptive σ for this pair. Errors are only for invalid
    /// settings; a pair without an estimate is reported inside the step and falls back to constant velocity.
    pub fn push_with_guess(
        &mut self,
        points: impl IntoIterator<Item = [f32; 3]> + Send,
        guess: Option<(Isometry3<f64>, f64)>,
    ) -> Result<Option<OdometryStep>> {
        let input = self.update_map_and_prepare(points)?;
        self.push_prepared(input, guess)
    }

    /// The previous scan's voxel-map update and this scan's preparation, which do not depend on each other: side
    /// by side.
    fn update_map_and_prepare(
        &mut self,
        points: impl IntoIterator<Item = [f32; 3]> + Send,
    ) -> Result<PreparedInput> {
        let (mut voxel_map, pending) = (self.voxel_map.take(), self.pending_insert.take());
        let ((), input) = rayon::join(|| update_map(voxel_map.as_mut(), pending), || self.prepare(points));
        self.voxel_map = voxel_map;
        input
    }

    /// The part of [`Self::push_with_guess`] that does not need the guess: filtering, deskewing and the voxel grid
    /// of the new scan, and the local map's target grid (voxel normals are computed later, when ICP first matches
    /// a voxel). It borrows the tracker immutably, so a caller can run it while it computes a guess, then hand it
    /// to [`Self::push_prepared`].
    pub fn prepare(&self, points: impl IntoIterator<Item = [f32; 3]>) -> Result<PreparedInput> {
        let times = self.next_point_times_s.as_deref().filter(|_| self.config.deskew_point_times);
        let deskew = if (self.config.deskew || times.is_some()) && self.prev.is_some() {
            // The point moves to the mid-sweep frame: exp(f·log(prev_from_next)), f its time from the sweep's
            // middle in units of the last pair's interval: (t − t_mid) / Δt with per-point times, else s − ½ with
            // s ∈ [0, 1] from the azimuth.
            let prev_from_next = self.deskew_motion.unwrap_or(self.last_motion).inverse();
            Some((prev_from_next.rotation.scaled_axis(), prev_from_next.translation.vector))
        } else {
            None
        };
        // Per-point times: the sweep's middle and the interval of the motion deskewed along (this pair's with
        // `deskew_motion`, else the last pair's; KITTI's 0.1 s when the scans have no times).
        let dt_s = match self.deskew_motion {
            Some(_) => self.next_stamp_s.zip(self.prev_stamp_s).map(|(next, prev)| next - prev),
            None => self.last_dt_s,
        }
        .filter(|dt| *dt > 0.0)
        .unwrap_or(0.1);
        let timing = times.map(|t| {
            let (lo, hi) =
                t.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            (t, 0.5 * (f64::from(lo) + f64::from(hi)), dt_s)
        });
        let points = points.into_iter().enumerate().map(move |(i, p)| {
            let Some((omega, t)) = deskew else { return p };
            let f = match timing {
                Some((times, mid_s, dt_s)) => times.get(i).map_or(0.0, |&ti| (f64::from(ti) - mid_s) / dt_s),
                None => 0.5 * (-(f64::from(p[1])).atan2(f64::from(p[0])) / std::f64::consts::PI + 1.0) - 0.5,
            };
            let pose = Isometry3::from_parts(
                nalgebra::Translation3::from(t * f),
                nalgebra::UnitQuaternion::from_scaled_axis(omega * f),
            );
            let q = pose * nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            [q.x as f32, q.y as f32, q.z as f32]
        });
        let use_voxel_map = self.config.voxel_map.is_some();
        let use_map = use_voxel_map || self.config.local_map_scans > 1;
        let (scan, kept) = if use_map {
            let prep = &self.config.prepare;
            let (min2, max2) = (prep.min_range_m.powi(2), prep.max_range_m.powi(2));
            let kept: Vec<[f32; 3]> = points
                .filter(|p| {
                    let r2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
                    r2.is_finite() && r2 >= min2 && r2 <= max2
                })
                .collect();
            let scan = PreparedScan::new(kept.iter().copied(), prep)?;
            if use_voxel_map {
                (scan, Some(kept))
            } else {
                let voxel_m = self.config.local_map_voxel_m;
                if !(voxel_m.is_finite() && voxel_m > 0.0) {
                    return Err(RegisterError::InvalidInput(format!(
                        "local map voxel must be > 0 m, got {voxel_m}"
                    )));
                }
                (scan, Some(thin(&kept, voxel_m)))
            }
        } else {
            (PreparedScan::new(points, &self.config.prepare)?, None)
        };
        let map_target = if !use_voxel_map && use_map && self.map.len() > 1 {
            Some(PreparedScan::target_only(self.map.iter().flatten().copied(), &self.config.prepare)?)
        } else {
            None
        };
        Ok(PreparedInput { scan, kept, map_target, scans_seen: self.scans_seen })
    }

    /// Register a scan made ready by [`Self::prepare`] (see [`Self::push_with_guess`]). The previous scan goes
    /// into the voxel map first, unless [`Self::flush_map`] has put it there; this scan is inserted at the start
    /// of the next push.
    pub fn push_prepared(
        &mut self,
        input: PreparedInput,
        guess: Option<(Isometry3<f64>, f64)>,
    ) -> Result<Option<OdometryStep>> {
        match guess {
            Some((g, sigma)) => self.step(input, Guess::Given(g, sigma)),
            None => self.step(input, Guess::ConstantVelocity),
        }
    }

    /// [`Self::push_prepared`] from constant velocity, asking `guess` for another initial guess (with its σ)
    /// only when the result is doubtful: no estimate, not converged, degenerate, or (after the first pair, whose
    /// prediction is no motion) a translation more than half the search distance away from the prediction, where
    /// ICP may have been pulled into the wrong basin.
    /// Then ICP also starts from that guess and the lower RMS residual wins, as with a given guess. The hybrid
    /// computes its SIFT guess this way, only for the pairs that need it ([`OdometryStep::consulted_guess`]).
    pub fn push_prepared_or_guess(
        &mut self,
        input: PreparedInput,
        guess: &mut dyn FnMut() -> Option<(Isometry3<f64>, f64)>,
    ) -> Result<Option<OdometryStep>> {
        self.step(input, Guess::WhenDoubtful(guess))
    }

    fn step(&mut self, input: PreparedInput, guess: Guess<'_>) -> Result<Option<OdometryStep>> {
        let PreparedInput { scan, kept, map_target, scans_seen } = input;
        if scans_seen != self.scans_seen {
            return Err(RegisterError::InvalidInput(format!(
                "a scan prepared after {scans_seen} scans was pushed after {}: prepare and push_prepared must \
                 alternate on the same tracker",
                self.scans_seen
            )));
        }
        self.scans_seen += 1;
        self.flush_map();
        let predicted = self.predicted();
        let stamp_s = self.next_stamp_s.take();
        self.next_point_times_s = None;
        let dt_s = stamp_s.zip(self.prev_stamp_s).map(|(next, prev)| next - prev).filter(|dt| *dt > 0.0);
        self.prev_stamp_s = stamp_s;
        let Some(prev_scan) = self.prev.replace(scan) else {
            if let Some(kept) = kept {
                match self.voxel_map {
                    Some(_) => self.pending_insert = Some((kept, self.map_from_prev)),
                    None => self.map.push_back(kept),
                }
            }
            return Ok(None);
        };
        let Some(next) = self.prev.as_ref() else { return Ok(None) };
        // The first pair: two scans taken, no motion estimated yet.
        let first_pair = self.scans_seen == 2;
        // The target: the previous scan, or the local map of the last scans in the previous scan's frame.
        let prev: &PreparedScan = map_target.as_ref().unwrap_or(&prev_scan);
        let (voxel_map, map_from_prev) = (self.voxel_map.as_ref(), self.map_from_prev);
        // One registration from a guess of `next_from_prev`: against the previous scan / window, or against the
        // voxel map (whose frame is the first scan's), the result brought back to `next_from_prev`.
        let register = |guess: &Isometry3<f64>, icp: &IcpConfig| match voxel_map {
            None => register(prev, next, guess, icp),
            Some(map) => {
                register_to_map(map, next, &(guess * map_from_prev.inverse()), icp).map(|mut reg| {
                    reg.next_from_prev *= map_from_prev;
                    reg
                })
            }
        };
        let cv_sigma = self.threshold.sigma_m().max(self.config.min_sigma_m);
        let config = &self.config;
        let icp_for = |sigma: f64| {
            let mut icp = config.icp.clone();
            icp.max_correspondence_m =
                (config.sigma_factor * sigma).clamp(config.min_correspondence_m, config.max_correspondence_m);
            icp.kernel_m = (sigma / config.sigma_factor).max(1e-3);
            icp
        };
        let from_prediction = |icp: &IcpConfig| {
            let start = match config.start_method {
                Some(method) if method != icp.method && first_pair => {
                    // No estimate from the start stage is not fatal: the configured cost starts from the
                    // prediction as usual.
                    let start = IcpConfig { method, ..icp.clone() };
                    register(&predicted, &start).map_or(predicted, |reg| reg.next_from_prev)
                }
                _ => predicted,
            };
            register(&start, icp)
        };
        // Of two registrations, the one with the lower RMS residual (match counts favour zero motion: a LiDAR's
        // ground rings move with it).
        let better = |a: Result<Registration>, b: Result<Registration>| match (a, b) {
            (Ok(a), Ok(b)) => Ok(if b.rmse_m < a.rmse_m { b } else { a }),
            (Ok(a), Err(_)) => Ok(a),
            (Err(_), b) => b,
        };
        // A result from the prediction is doubtful when it is missing, not converged or degenerate, on the first
        // pair (whose prediction, no motion, is no prediction at all), more than half the search distance from
        // the prediction, where ICP may have been pulled into the wrong basin, or when it matches far fewer of
        // the scan's points than the pairs before: ICP stayed in a wrong basin near a wrong prediction (a
        // handheld sensor's fast turn that stops: the turn predicted, and matched by a third of the points).
        let fit_share_floor = self.fit_share.map_or(0.0, |share| FIT_SHARE_DROP * share);
        let doubtful = |r: &Result<Registration>, icp: &IcpConfig| match r {
            Err(_) => true,
            Ok(reg) => {
                first_pair
                    || !reg.converged
                    || reg.degeneracy.is_some()
                    || (reg.next_from_prev.inverse() * predicted).translation.vector.norm()
                        > icp.max_correspondence_m * 0.5
                    || fit_share(reg) < fit_share_floor
            }
        };
        let mut consulted_guess = false;
        let mut from_cv_doubtful = false;
        let mut estimate = match guess {
            Guess::ConstantVelocity => {
                let icp = icp_for(cv_sigma);
                let from_cv = from_prediction(&icp);
                from_cv_doubtful = doubtful(&from_cv, &icp);
                from_cv
            }
            Guess::Given(g, sigma) => {
                // Never search tighter than the motion model's own uncertainty: until σ has settled (first
                // pairs) a wrong guess must still be recoverable.
                let icp = icp_for(sigma.max(cv_sigma));
                let from_guess = register(&g, &icp);
                // A caller's guess can be wrong (bad matches): when it disagrees with constant velocity by more
                // than half the search distance, also start from constant velocity and keep the better result.
                let apart =
                    (g.inverse() * predicted).translation.vector.norm() > icp.max_correspondence_m * 0.5;
                if apart { better(from_guess, register(&predicted, &icp)) } else { from_guess }
            }
            Guess::WhenDoubtful(ask) => {
                let icp = icp_for(cv_sigma);
                let from_cv = from_prediction(&icp);
                from_cv_doubtful = doubtful(&from_cv, &icp);
                match from_cv_doubtful.then(ask).flatten() {
                    Some((g, sigma)) => {
                        consulted_guess = true;
                        let from_guess = register(&g, &icp_for(sigma.max(cv_sigma)));
                        better(from_cv, from_guess)
                    }
                    None => {
                        consulted_guess = from_cv_doubtful;
                        from_cv
                    }
                }
            }
        };
        let mut recovered = false;
        if from_cv_doubtful && let Some(recovery) = &config.recovery {
            let icp = icp_for(cv_sigma);
            // Hypotheses scored by the share of the new scan's points near the target, the best few refined:
            // first with a wide kernel, then with the pair's own settings (so their residuals compare).
            let yaws = yaw_candidates_rad(
                &azimuth_profile(prev_scan.source.iter().copied()),
                &azimuth_profile(next.source.iter().copied()),
                recovery.yaw_peaks,
            );
            let support_m = recovery.support_m as f32;
            let score = |h: &Isometry3<f64>| match voxel_map {
                None => support(prev, next, h, support_m, 2),
                Some(map) => support(map, next, &(h * map_from_prev.inverse()), support_m, 2),
            };
            let mut scored: Vec<(usize, Isometry3<f64>)> =
                hypotheses(&predicted, &yaws, recovery).into_iter().map(|h| (score(&h), h)).collect();
            scored.sort_by_key(|(support, _)| std::cmp::Reverse(*support));
            let wide = IcpConfig {
                max_correspondence_m: config.max_correspondence_m,
                kernel_m: config.max_correspondence_m / 3.0,
                ..icp.clone()
            };
            let refined: Vec<Registration> = scored
                .iter()
                .take(recovery.refine)
                .filter_map(|(_, h)| {
                    let coarse = register(h, &wide).map_or(*h, |reg| reg.next_from_prev);
                    register(&coarse, &icp).ok()
                })
                .collect();
            if let Some(best) = best_fit(refined, recovery.min_support_share) {
                let clearly_better = match &estimate {
                    Err(_) => true,
                    Ok(reg) => {
                        best.rmse_m < 0.9 * reg.rmse_m
                            && best.inliers as f64 >= recovery.min_support_share * reg.inliers as f64
                    }
                };
                if clearly_better {
                    estimate = Ok(best);
                    recovered = true;
                }
            }
        }
        let motion = match &estimate {
            Ok(reg) => {
                let share = fit_share(reg);
                self.fit_share =
                    Some(self.fit_share.map_or(share, |recent| {
                        FIT_SHARE_WEIGHT * share + (1.0 - FIT_SHARE_WEIGHT) * recent
                    }));
                self.threshold.update(&predicted, &reg.next_from_prev);
                reg.next_from_prev
            }
            Err(e) if !e.is_no_estimate() => return Err(e.clone()),
            Err(_) => predicted,
        };
        self.last_motion = motion;
        match kept {
            Some(kept) if self.voxel_map.is_some() => {
                let mut map_from_next = self.map_from_prev * motion.inverse();
                // A pose composed scan after scan: keep its quaternion unit (unrenormalized, the error of each
                // product feeds back through the next guess and grows threefold per scan: a 0.2 % scale of the
                // map's rotations after 27 scans, which lost the track).
                map_from_next.rotation.renormalize();
                self.pending_insert = Some((kept, map_from_next));
                self.map_from_prev = map_from_next;
            }
            Some(kept) => {
                let m = motion.cast::<f32>();
                for pts in &mut self.map {
                    for p in pts.iter_mut() {
                        let q = m * nalgebra::Point3::new(p[0], p[1], p[2]);
                        *p = [q.x, q.y, q.z];
                    }
                }
                self.map.push_back(kept);
                while self.map.len() > self.config.local_map_scans {
                    self.map.pop_front();
                }
            }
            None => {}
        }
        if dt_s.is_some() || stamp_s.is_none() {
            self.last_dt_s = dt_s;
        }
        Ok(Some(OdometryStep { estimate, next_from_prev: motion, predicted, consulted_guess, recovered }))
    }

    /// Add a scan like [`Self::push`], asking `guess` for another initial guess only when the result from
    /// constant velocity is doubtful ([`Self::push_prepared_or_guess`]).
    pub fn push_or_guess(
        &mut self,
        points: impl IntoIterator<Item = [f32; 3]> + Send,
        guess: &mut dyn FnMut() -> Option<(Isometry3<f64>, f64)>,
    ) -> Result<Option<OdometryStep>> {
        let input = self.update_map_and_prepare(points)?;
        self.push_prepared_or_guess(input, guess)
    }

    /// [`Self::push_with_guess`] with the constant-velocity guess.
    pub fn push(
        &mut self,
        points: impl IntoIterator<Item = [f32; 3]> + Send,
    ) -> Result<Option<OdometryStep>> {
        // Not on the first pair: its target, the first scan, could not be deskewed (no motion yet), and this scan
        // deskewed along the pair's motion would no longer match it.
        let redeskew =
            self.config.deskew_point_times && self.next_point_times_s.is_some() && self.scans_seen >= 2;
        if !redeskew {
            return self.push_with_guess(points, None);
        }
        // Deskewed along the last pair's motion, a sweep is still skewed where the motion changes (the onset of
        // a turn). Register once, and where the pair's motion differs from the one the sweep was deskewed with,
        // deskew the scan along the pair's own motion and register it again, from the state before the first.
        let points: Vec<[f32; 3]> = points.into_iter().collect();
        let before = self.clone();
        let mut deskewed_along = before.last_motion;
        let mut step = self.push_with_guess(points.iter().copied(), None)?;
        for _ in 0..REDESKEW_PASSES {
            let Some(found) = step.as_ref().filter(|s| s.estimate.is_ok()).map(|s| s.next_from_prev) else {
                break;
            };
            let change = found.inverse() * deskewed_along;
            if change.translation.vector.norm() < REDESKEW_MIN_M && change.rotation.angle() < REDESKEW_MIN_RAD
            {
                break;
            }
            *self = before.clone();
            self.deskew_motion = Some(found);
            deskewed_along = found;
            step = self.push_with_guess(points.iter().copied(), None)?;
            self.deskew_motion = None;
        }
        Ok(step)
    }
}

/// With per-point times, a pair whose motion differs from the one its sweep was deskewed with by this much is
/// deskewed again along its own motion and registered once more ([`IcpOdometry::push`]), up to
/// [`REDESKEW_PASSES`] times.
const REDESKEW_MIN_M: f64 = 0.01;
/// Passes of deskewing again at most (more did not help on the simulated rolling-sweep drive: 0.72 cm per pair
/// with three, 0.66 with one; docs/notes/data.md).
const REDESKEW_PASSES: usize = 1;
/// The rotation counterpart of [`REDESKEW_MIN_M`] (0.05°).
const REDESKEW_MIN_RAD: f64 = 0.05 * std::f64::consts::PI / 180.0;

/// A registration from the prediction that matches a share of the scan's points below this factor × the recent
/// pairs' share is doubtful ([`IcpOdometryConfig::recovery`]). On the simulated handheld drive with a wide-field
/// sensor taken every fifth scan (2 Hz, up to 37° a pair) the right registrations match 93–98 % of the points,
/// the wrong ones that stayed near a wrong prediction 33 %; an ordinary pair's share moves by a few percent.
pub const FIT_SHARE_DROP: f64 = 0.8;
/// Weight of the newest pair in [`IcpOdometry`]'s running fit share.
const FIT_SHARE_WEIGHT: f64 = 0.3;

/// The share of a registration's source points that it matched.
fn fit_share(reg: &Registration) -> f64 {
    if reg.candidates == 0 { 0.0 } else { reg.inliers as f64 / reg.candidates as f64 }
}

/// Insert a registered scan's points into the voxel map at its pose and prune the map around that position.
fn update_map(map: Option<&mut VoxelMap>, pending: Option<(Vec<[f32; 3]>, Isometry3<f64>)>) {
    if let (Some(map), Some((kept, map_from_scan))) = (map, pending) {
        map.insert(&kept, &map_from_scan);
        map.prune(&map_from_scan.translation.vector);
    }
}

impl RegisterError {
    /// A short label for summaries ("too few correspondences", "degenerate", …).
    pub fn short_label(&self) -> &'static str {
        match self {
            Self::TooFewCorrespondences { .. } => "too few correspondences",
            Self::DegenerateCorrespondences { .. } => "degenerate correspondences",
            Self::NoConsensus { .. } => "no RANSAC consensus",
            Self::EmptyScan { .. } => "empty scan",
            Self::TooFewMatches { .. } => "too few ICP matches",
            Self::NonFinite { .. } => "non-finite result",
            Self::InvalidInput(_) => "invalid input",
        }
    }
}
