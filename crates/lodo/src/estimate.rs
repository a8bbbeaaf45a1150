//! One estimator per method: each gets every scan in order and returns, from the second scan on, the motion of
//! the pair (previous, this) or why there is none. [`crate::Odometry`] owns the rest (input checks, fallback to
//! constant velocity, composing poses).
//!
//! **Adding a method**: a variant of [`crate::Method`], a struct implementing [`Estimator`] (see
//! [`MkpEstimator`] for one that uses the MKP front end), and one arm in [`crate::Odometry::new`].

use lodo_mkp::FrontEnd;
use lodo_register::{IcpOdometry, LinearizedConfig, RansacConfig, Registration, linearized, ransac};
use nalgebra::Isometry3;

use crate::{IrlsConfig, LodoError, NoEstimate, Result};

/// What an estimator says about one pair.
pub(crate) enum PairEstimate {
    /// A motion.
    Motion {
        /// Maps points of the earlier scan's frame into the later scan's.
        next_from_prev: Isometry3<f64>,
        /// The solver found directions the data do not constrain (and kept its initial guess there).
        degenerate: bool,
        /// The estimate from the prediction was doubtful and a guess-free recovery replaced it.
        recovered: bool,
    },
    /// No motion, and why.
    NoEstimate(NoEstimate),
}

impl PairEstimate {
    fn no_estimate(label: &'static str, message: impl ToString) -> Self {
        Self::NoEstimate(NoEstimate { label, message: message.to_string() })
    }
    fn motion(next_from_prev: Isometry3<f64>) -> Self {
        Self::Motion { next_from_prev, degenerate: false, recovered: false }
    }
    fn registered(reg: &Registration) -> Self {
        Self::Motion {
            next_from_prev: reg.next_from_prev,
            degenerate: reg.degeneracy.is_some(),
            recovered: false,
        }
    }
    /// The same estimate, marked as the recovery of a doubtful first estimate where `on` (a motion only).
    fn recovered(mut self, on: bool) -> Self {
        if let Self::Motion { recovered, .. } = &mut self {
            *recovered = on;
        }
        self
    }
    fn from_register(r: lodo_register::Result<Registration>) -> Result<Self> {
        match r {
            Ok(reg) => Ok(Self::registered(&reg)),
            Err(e) if e.is_no_estimate() => Ok(Self::no_estimate(e.short_label(), &e)),
            Err(e) => Err(e.into()),
        }
    }
}

/// One odometry method: gets every scan (`[x, y, z, intensity]`, checked finite and non-empty) in order, with
/// its time (seconds, strictly increasing).
pub(crate) trait Estimator {
    /// Process the next scan; `None` for the first scan, then the estimate of the pair (previous, this).
    fn push(&mut self, points: &[[f32; 4]], stamp_s: f64) -> Result<Option<PairEstimate>>;
    /// Per-point times of the next scan pushed (the ICP methods deskew with them); the others ignore them.
    fn point_times_next(&mut self, _times_s: Option<&[f32]>) {}
    /// The hybrid: the pairs so far for which it computed its MKP guess; `None` for the other methods.
    fn mkp_guesses(&self) -> Option<usize> {
        None
    }
    /// The hybrid: the guesses its front end could not make because a scan did not fit the range image (ICP
    /// alone decided those pairs); `None` for the other methods.
    fn front_end_misfits(&self) -> Option<usize> {
        None
    }
    /// The MKP rows of the last pair, for the methods that made them for it; `None` otherwise.
    fn last_mkps(&self) -> Option<&[[f32; 6]]> {
        None
    }
}

/// The MKP rows an estimator keeps of its last pair ([`Estimator::last_mkps`]): empty when that pair had none.
#[derive(Default)]
pub(crate) struct LastMkps(Vec<[f32; 6]>);

impl LastMkps {
    fn set(&mut self, rows: &[[f32; 6]]) {
        self.0.clear();
        self.0.extend_from_slice(rows);
    }
    fn clear(&mut self) {
        self.0.clear();
    }
    fn get(&self) -> Option<&[[f32; 6]]> {
        (!self.0.is_empty()).then_some(&self.0[..])
    }
}

/// "No estimate" for a front-end pair without MKPs, with the front end's reason.
fn no_mkps(pair: &lodo_mkp::PairResult) -> PairEstimate {
    let reason = pair.no_estimate();
    let label = match reason {
        Some(lodo_mkp::NoEstimate::DoesNotFit { .. }) => "front end: scan does not fit the range image",
        _ => "front end: no MKPs",
    };
    PairEstimate::no_estimate(label, reason.map(|r| r.to_string()).unwrap_or_default())
}

fn xyz(points: &[[f32; 4]]) -> impl ExactSizeIterator<Item = [f32; 3]> + '_ {
    points.iter().map(|p| [p[0], p[1], p[2]])
}

/// The MKP methods: the streaming SIFT front end, then RANSAC (+ Kabsch or the linearized system).
pub(crate) struct MkpEstimator {
    pub front_end: FrontEnd,
    pub ransac: RansacConfig,
    /// `Some`: refit the consensus set with the paper's linearized system.
    pub linearized: Option<LinearizedConfig>,
    pub last: LastMkps,
}

impl Estimator for MkpEstimator {
    fn push(&mut self, points: &[[f32; 4]], _stamp_s: f64) -> Result<Option<PairEstimate>> {
        self.last.clear();
        let Some(pair) = self.front_end.push(points)? else { return Ok(None) };
        let Some(mkps) = pair.mkps() else { return Ok(Some(no_mkps(&pair))) };
        self.last.set(&mkps.rows);
        let est = match ransac(&mkps.rows, None, &self.ransac) {
            Ok(est) => est,
            Err(e) => return Ok(Some(PairEstimate::from_register(Err(e))?)),
        };
        let Some(linearized_config) = &self.linearized else {
            return Ok(Some(PairEstimate::registered(&est.registration)));
        };
        // The paper's system on the consensus set (weights 1 for inliers, 0 for the rest).
        let weights: Vec<f32> = est.inlier_mask.iter().map(|&m| if m { 1.0 } else { 0.0 }).collect();
        Ok(Some(PairEstimate::from_register(linearized(&mkps.rows, Some(&weights), linearized_config))?))
    }
    fn last_mkps(&self) -> Option<&[[f32; 6]]> {
        self.last.get()
    }
}

/// How a network method turns MKP rows into a motion.
#[derive(Debug, Clone, Copy)]
pub(crate) enum NetSolver {
    /// The paper's regressors on the selection's top k.
    Regress,
    /// The selection's top k, solved by [`lodo_register::irls_kabsch`] with the scores as prior weights.
    Kabsch(IrlsConfig),
}

/// LodoNet: the MKP front end, then the trained networks (lodo-model). A pair without MKPs (or with fewer than
/// the model's `min_mkps`) has no estimate: [`crate::Odometry`] falls back to constant velocity.
pub(crate) struct LodonetEstimator {
    pub front_end: FrontEnd,
    pub model: lodo_model::LodoNet,
    pub solver: NetSolver,
    /// The geometric check of the network's motion ([`lodonet_estimate`]), when on.
    pub check: Option<RansacConfig>,
    pub last: LastMkps,
}

impl Estimator for LodonetEstimator {
    fn push(&mut self, points: &[[f32; 4]], _stamp_s: f64) -> Result<Option<PairEstimate>> {
        self.last.clear();
        let Some(pair) = self.front_end.push(points)? else { return Ok(None) };
        let Some(mkps) = pair.mkps() else { return Ok(Some(no_mkps(&pair))) };
        let rows = &mkps.rows[..mkps.rows.len().min(self.front_end.config().rows_per_pair)];
        self.last.set(rows);
        lodonet_estimate(&self.model, rows, self.solver, self.check.as_ref()).map(Some)
    }
    fn last_mkps(&self) -> Option<&[[f32; 6]]> {
        self.last.get()
    }
}

/// A network motion is doubtful when it fits fewer than this share of the rows RANSAC's motion fits (both
/// within [`NETWORK_CHECK_TIGHTNESS`] × RANSAC's threshold).
pub(crate) const NETWORK_CHECK_SHARE: f64 = 0.7;

/// The check counts a row as fitting a motion within this share of RANSAC's threshold: half (0.15 m by
/// default). At the whole threshold a network that underestimates a 2.7 m motion by 20 cm (beyond the motions
/// it was trained on) still fits most rows.
pub(crate) const NETWORK_CHECK_TIGHTNESS: f64 = 0.5;

/// The network method's motion for one pair's MKP rows, or "no estimate" when there are too few. With `check`,
/// the motion is checked against RANSAC on the same rows: where the network's motion fits fewer than
/// [`NETWORK_CHECK_SHARE`] of the rows RANSAC's motion fits (residuals below [`NETWORK_CHECK_TIGHTNESS`] ×
/// RANSAC's threshold) the pair lies outside what the network learned (a motion larger than its training's, a
/// scene unlike it), and RANSAC's motion stands instead (`recovered`).
fn lodonet_estimate(
    model: &lodo_model::LodoNet,
    rows: &[[f32; 6]],
    solver: NetSolver,
    check: Option<&RansacConfig>,
) -> Result<PairEstimate> {
    let estimate = lodonet_solve(model, rows, solver)?;
    let (Some(config), PairEstimate::Motion { next_from_prev, .. }) = (check, &estimate) else {
        return Ok(estimate);
    };
    let Ok(geometric) = ransac(rows, None, config) else { return Ok(estimate) };
    let threshold_m = (config.threshold_m * NETWORK_CHECK_TIGHTNESS) as f32;
    let agree = |t: &nalgebra::Isometry3<f64>| {
        rows.iter().filter(|r| lodo_mkp::residual_m(r, t) < threshold_m).count() as f64
    };
    if agree(next_from_prev) < NETWORK_CHECK_SHARE * agree(&geometric.registration.next_from_prev) {
        return Ok(PairEstimate::registered(&geometric.registration).recovered(true));
    }
    Ok(estimate)
}

/// The network's own motion for one pair's rows.
fn lodonet_solve(model: &lodo_model::LodoNet, rows: &[[f32; 6]], solver: NetSolver) -> Result<PairEstimate> {
    let too_few = |e| Ok(PairEstimate::no_estimate("lodonet: too few MKPs", e));
    match solver {
        NetSolver::Regress => match model.predict(rows, None) {
            Ok(next_from_prev) => Ok(PairEstimate::motion(next_from_prev)),
            Err(e @ lodo_model::ModelError::TooFewMkps { .. }) => too_few(e),
            Err(e) => Err(e.into()),
        },
        NetSolver::Kabsch(irls) => {
            let scores = match model.scores(rows, None) {
                Ok(s) => s,
                Err(e @ lodo_model::ModelError::TooFewMkps { .. }) => return too_few(e),
                Err(e) => return Err(e.into()),
            };
            let mut order: Vec<usize> = (0..rows.len()).filter(|&i| scores[i] > 0.0).collect();
            order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
            order.truncate(model.config().model.selection.top_k);
            let top: Vec<[f32; 6]> = order.iter().map(|&i| rows[i]).collect();
            let weights: Vec<f32> = order.iter().map(|&i| scores[i]).collect();
            PairEstimate::from_register(lodo_register::irls_kabsch(
                &top,
                Some(&weights),
                irls.kernel_m,
                irls.iterations,
            ))
        }
    }
}

/// LodoNet on MKPs replayed from a `lodo preprocess` cache: the scans are not looked at.
pub(crate) struct CachedLodonetEstimator {
    pub data: lodo_mkp::SequenceDataset,
    pub model: lodo_model::LodoNet,
    pub solver: NetSolver,
    /// See [`LodonetEstimator::check`].
    pub check: Option<RansacConfig>,
    pub pairs_done: usize,
    pub seen_first: bool,
    pub last: LastMkps,
}

impl Estimator for CachedLodonetEstimator {
    fn push(&mut self, _points: &[[f32; 4]], _stamp_s: f64) -> Result<Option<PairEstimate>> {
        if !std::mem::replace(&mut self.seen_first, true) {
            return Ok(None);
        }
        let p = self.pairs_done;
        self.pairs_done += 1;
        match self.data.status.get(p) {
            Some(lodo_mkp::PairStatus::Ok) => {}
            Some(lodo_mkp::PairStatus::NoEstimate(tag)) => {
                return Ok(Some(PairEstimate::no_estimate("front end: no MKPs", format!("cached: {tag}"))));
            }
            None => return Err(LodoError::CacheExhausted { pairs: self.data.n_pairs(), asked: p }),
        }
        self.last = LastMkps(self.data.pair_rows(p));
        let rows = self.last.get().unwrap_or_default();
        lodonet_estimate(&self.model, rows, self.solver, self.check.as_ref()).map(Some)
    }
    fn last_mkps(&self) -> Option<&[[f32; 6]]> {
        self.last.get()
    }
}

fn icp_step(step: Option<lodo_register::OdometryStep>) -> Result<Option<PairEstimate>> {
    let Some(step) = step else { return Ok(None) };
    Ok(Some(PairEstimate::from_register(step.estimate)?.recovered(step.recovered)))
}

/// ICP (against a local map, or scan to scan) with a constant-velocity guess.
pub(crate) struct IcpEstimator {
    pub odometry: IcpOdometry,
}

impl Estimator for IcpEstimator {
    fn point_times_next(&mut self, times_s: Option<&[f32]>) {
        self.odometry.point_times_next(times_s);
    }
    fn push(&mut self, points: &[[f32; 4]], stamp_s: f64) -> Result<Option<PairEstimate>> {
        self.odometry.stamp_next(stamp_s);
        icp_step(self.odometry.push(xyz(points))?)
    }
}

/// The hybrid: point-to-plane ICP against the local map from constant velocity; where that result is doubtful
/// (no estimate, not converged, degenerate, or far from the prediction: [`IcpOdometry::push_or_guess`]), the MKP
/// estimate (RANSAC on the SIFT front end's pair) as a second initial guess, and the lower RMS wins. The front
/// end runs only for those pairs, on the previous scan (kept) and this one.
pub(crate) struct HybridEstimator {
    pub front_end: FrontEnd,
    pub ransac: RansacConfig,
    pub odometry: IcpOdometry,
    /// σ assumed for the MKP guess (search 3σ, kernel σ/3), metres.
    pub guess_sigma_m: f64,
    /// The previous scan, for the front end when a pair needs its guess.
    pub prev_points: Vec<[f32; 4]>,
    /// The front end holds the previous scan's features (it ran on the pair before).
    pub front_end_has_prev: bool,
    /// Pairs for which the MKP guess was computed.
    pub guesses: usize,
    /// Guesses not made because a scan did not fit the front end's range image.
    pub misfits: usize,
    /// The MKPs of the last pair where the guess was computed for it.
    pub last: LastMkps,
}

impl HybridEstimator {
    pub(crate) fn new(
        front_end: FrontEnd,
        ransac: RansacConfig,
        odometry: IcpOdometry,
        guess_sigma_m: f64,
    ) -> Self {
        Self {
            front_end,
            ransac,
            odometry,
            guess_sigma_m,
            prev_points: Vec::new(),
            front_end_has_prev: false,
            guesses: 0,
            misfits: 0,
            last: LastMkps::default(),
        }
    }
}

impl Estimator for HybridEstimator {
    fn point_times_next(&mut self, times_s: Option<&[f32]>) {
        self.odometry.point_times_next(times_s);
    }
    fn push(&mut self, points: &[[f32; 4]], stamp_s: f64) -> Result<Option<PairEstimate>> {
        self.odometry.stamp_next(stamp_s);
        let Self {
            front_end,
            ransac: ransac_config,
            odometry,
            guess_sigma_m,
            prev_points,
            front_end_has_prev,
            guesses,
            misfits,
            last,
        } = self;
        last.clear();
        let mut front_end_error = None;
        let mut ran = false;
        // The front end holds this scan's features afterwards (so the next pair needs no reset).
        let mut holds_this = false;
        let mut guess = || {
            ran = true;
            let pair = (|| {
                if !*front_end_has_prev {
                    front_end.reset();
                    front_end.push(prev_points)?;
                }
                let pair = front_end.push(points)?;
                holds_this = true;
                Ok(pair)
            })();
            match pair {
                Ok(pair) => pair.and_then(|pair| {
                    pair.mkps()
                        .inspect(|m| last.set(&m.rows))
                        .and_then(|m| ransac(&m.rows, None, ransac_config).ok())
                        .map(|est| (est.registration.next_from_prev, *guess_sigma_m))
                }),
                // A scan from a sensor the range image does not fit: no guess, ICP alone decides the pair.
                Err(lodo_mkp::MkpError::Range(lodo_mkp::RangeError::ScanDoesNotFit { .. })) => {
                    *misfits += 1;
                    None
                }
                Err(e) => {
                    front_end_error = Some(e);
                    None
                }
            }
        };
        let step = odometry.push_or_guess(xyz(points), &mut guess);
        if let Some(e) = front_end_error {
            return Err(e.into());
        }
        *front_end_has_prev = holds_this;
        *guesses += usize::from(ran);
        prev_points.clear();
        prev_points.extend_from_slice(points);
        icp_step(step?)
    }
    fn mkp_guesses(&self) -> Option<usize> {
        Some(self.guesses)
    }
    fn front_end_misfits(&self) -> Option<usize> {
        Some(self.misfits)
    }
    fn last_mkps(&self) -> Option<&[[f32; 6]]> {
        self.last.get()
    }
}

/// `cv-prior`: the same motion for every pair, whatever the scans say.
pub(crate) struct ConstantMotion {
    pub next_from_prev: Isometry3<f64>,
    pub seen_first: bool,
}

impl Estimator for ConstantMotion {
    fn push(&mut self, _points: &[[f32; 4]], _stamp_s: f64) -> Result<Option<PairEstimate>> {
        if !std::mem::replace(&mut self.seen_first, true) {
            return Ok(None);
        }
        Ok(Some(PairEstimate::motion(self.next_from_prev)))
    }
}
