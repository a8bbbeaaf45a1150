//! Training: alternating updates of the selection module and of the two regressors, validation every epoch, a
//! losses CSV, the best checkpoint, and exact resume from the last finished epoch.
//!
//! Run folder layout:
//!
//! ```text
//! RUN_DIR/config.json            every hyper-parameter and the seed (LodoConfig), plus the data it was trained on
//! RUN_DIR/best.safetensors       weights of the epoch with the lowest validation loss (what LodoNet::load reads)
//! RUN_DIR/best.json              that epoch's record
//! RUN_DIR/losses.csv             one line per finished epoch
//! RUN_DIR/state.json             resume state: epochs done, history, name of the last checkpoint
//! RUN_DIR/last-epoch-NNN.safetensors  weights + Adam moments after epoch NNN (only the newest is kept)
//! ```

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::{RngExt, SeedableRng, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Kind, Reduction, Tensor, nn::ModuleT};

use crate::adam::Adam;
use crate::config::RotationLoss;
use crate::config::{LodoConfig, MotionAugConfig};
use crate::data::MkpSequence;
use crate::model::{MODULES, Networks, read_tensors, top_k_of_scores, write_tensors};
use crate::quat::{vector_from_rotation, yaw};
use crate::{ModelError, Result};

/// Losses and errors of one finished epoch (a line of `losses.csv`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 1-based epoch.
    pub epoch: usize,
    /// Mean masked BCE of the selection module over the epoch's training steps.
    pub train_selection: f64,
    /// Mean rotation L2 loss (normalised units, includes augmented copies).
    pub train_rotation: f64,
    /// Mean translation L2 loss (normalised units).
    pub train_translation: f64,
    /// Validation selection BCE (all rows).
    pub val_selection: f64,
    /// Validation rotation L2 loss (normalised, no augmentation).
    pub val_rotation: f64,
    /// Validation translation L2 loss (normalised).
    pub val_translation: f64,
    /// Validation mean translation error of the predicted motion, metres.
    pub val_t_err_m: f64,
    /// Validation mean rotation error of the predicted motion, degrees.
    pub val_r_err_deg: f64,
    /// Validation: fraction of the top-k selected real rows that are inliers.
    pub val_topk_inlier: f64,
    /// Training throughput, pairs per second (selection + regressor steps).
    pub pairs_per_s: f64,
    /// Wall-clock seconds of the epoch (training + validation).
    pub epoch_s: f64,
}

impl EpochRecord {
    /// The validation score the best checkpoint minimises: rotation + translation loss (both normalised).
    pub fn val_score(&self) -> f64 {
        self.val_rotation + self.val_translation
    }
    const CSV_HEADER: &str = "epoch,train_selection,train_rotation,train_translation,val_selection,val_rotation,\
val_translation,val_t_err_m,val_r_err_deg,val_topk_inlier,pairs_per_s,epoch_s";
    fn csv_line(&self) -> String {
        format!(
            "{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.5},{:.5},{:.4},{:.1},{:.1}",
            self.epoch,
            self.train_selection,
            self.train_rotation,
            self.train_translation,
            self.val_selection,
            self.val_rotation,
            self.val_translation,
            self.val_t_err_m,
            self.val_r_err_deg,
            self.val_topk_inlier,
            self.pairs_per_s,
            self.epoch_s
        )
    }
}

/// Resume state (`state.json`).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct RunState {
    epochs_done: usize,
    history: Vec<EpochRecord>,
    best_epoch: Option<usize>,
    last_checkpoint: Option<String>,
    adam_steps: [i64; 3],
    /// With `train.patience`: each network's best epoch (selection, rotation, translation).
    #[serde(default)]
    module_best: [Option<usize>; 3],
    /// With `train.patience`: the networks frozen at their best weights.
    #[serde(default)]
    frozen: [bool; 3],
}

impl EpochRecord {
    /// The validation loss network `m` (0 selection, 1 rotation, 2 translation) is judged on by the
    /// per-network stopping rule.
    pub fn module_loss(&self, m: usize) -> f64 {
        [self.val_selection, self.val_rotation, self.val_translation][m]
    }
}

/// What a run folder's `config.json` holds: the configuration and the data it was trained on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Every hyper-parameter and the seed.
    pub config: LodoConfig,
    /// Training sequences (names).
    pub train_sequences: Vec<String>,
    /// Validation sequences (names).
    pub val_sequences: Vec<String>,
}

/// Progress callbacks (the CLI draws a progress bar with them).
pub trait TrainObserver {
    /// An epoch starts with `steps` training steps.
    fn epoch_start(&mut self, _epoch: usize, _epochs: usize, _steps: usize) {}
    /// A step finished; running means of the three losses so far in this epoch.
    fn step(&mut self, _step: usize, _selection: f64, _rotation: f64, _translation: f64) {}
    /// An epoch finished (training and validation).
    fn epoch_end(&mut self, _record: &EpochRecord, _is_best: bool) {}
    /// A notice (resume, time budget).
    fn message(&mut self, _text: &str) {}
}

/// An observer that ignores everything.
pub struct Silent;
impl TrainObserver for Silent {}

/// Result of [`train`].
#[derive(Clone, Debug)]
pub struct TrainSummary {
    /// Every finished epoch, including those of earlier (resumed) runs.
    pub history: Vec<EpochRecord>,
    /// The best epoch (1-based; with `train.patience`, the last epoch in which any network improved).
    pub best_epoch: Option<usize>,
    /// Validation figures of the weights in `best.safetensors` (with `train.patience`, of the mix of each
    /// network's best epoch, evaluated after training).
    pub best: Option<EpochRecord>,
    /// With `train.patience`: each network's best epoch (selection, rotation, translation).
    pub module_best: [Option<usize>; 3],
    /// Epochs run by this call.
    pub epochs_run: usize,
    /// Epoch count resumed from.
    pub resumed_from: usize,
    /// Why training stopped.
    pub stop_reason: String,
}

/// One training or validation pair.
#[derive(Clone, Copy)]
struct PairRef {
    seq: usize,
    pair: usize,
}

fn usable_pairs(seqs: &[MkpSequence], min_mkps: usize) -> Vec<PairRef> {
    let mut out = Vec::new();
    for (s, seq) in seqs.iter().enumerate() {
        for p in 0..seq.len() {
            if seq.pair_mask(p).iter().filter(|&&m| m != 0).count() >= min_mkps {
                out.push(PairRef { seq: s, pair: p });
            }
        }
    }
    out
}

/// A batch on the CPU, as tensors.
struct Batch {
    rows: Tensor,
    mask: Tensor,
    labels: Tensor,
    motions: Vec<Isometry3<f64>>,
}

fn rows_per_pair(seqs: &[MkpSequence]) -> Result<usize> {
    let m = seqs.first().map(|s| s.rows).unwrap_or(0);
    if let Some(bad) = seqs.iter().find(|s| s.rows != m) {
        return Err(ModelError::Input(format!(
            "sequence {} has {} rows per pair, others {m}",
            bad.name, bad.rows
        )));
    }
    Ok(m)
}

/// Gather pairs into tensors. With `subsample = Some(s)`, each pair keeps `s` rows: its real rows in random order
/// first, then filler.
fn make_batch(
    seqs: &[MkpSequence],
    refs: &[PairRef],
    subsample: Option<usize>,
    threshold_m: f64,
    rng: &mut ChaCha8Rng,
) -> Batch {
    let m = seqs[refs[0].seq].rows;
    let s = subsample.map_or(m, |s| s.min(m));
    let b = refs.len();
    let mut rows = Vec::with_capacity(b * s * 6);
    let mut mask = Vec::with_capacity(b * s);
    let mut labels = Vec::with_capacity(b * s);
    let mut motions = Vec::with_capacity(b);
    let mut order: Vec<usize> = Vec::with_capacity(m);
    for r in refs {
        let seq = &seqs[r.seq];
        let (mk, ma, re) = (seq.pair_mkps(r.pair), seq.pair_mask(r.pair), seq.pair_residual_m(r.pair));
        order.clear();
        if s < m {
            let mut real: Vec<usize> = (0..m).filter(|&i| ma[i] != 0).collect();
            real.shuffle(rng);
            order.extend(real);
            order.extend((0..m).filter(|&i| ma[i] == 0));
            order.truncate(s);
        } else {
            order.extend(0..m);
        }
        for &i in &order {
            rows.extend_from_slice(&mk[i * 6..i * 6 + 6]);
            let real = ma[i] != 0;
            mask.push(if real { 1.0f32 } else { 0.0 });
            labels.push(if real && f64::from(re[i]) < threshold_m { 1.0f32 } else { 0.0 });
        }
        motions.push(seq.next_from_prev[r.pair]);
    }
    let (b, s) = (b as i64, s as i64);
    Batch {
        rows: Tensor::from_slice(&rows).view([b, s, 6]),
        mask: Tensor::from_slice(&mask).view([b, s]),
        labels: Tensor::from_slice(&labels).view([b, s]),
        motions,
    }
}

fn targets(motions: &[Isometry3<f64>], rot_scale: f64, trans_scale: f64) -> (Tensor, Tensor) {
    let b = motions.len() as i64;
    let mut r = Vec::with_capacity(motions.len() * 3);
    let mut t = Vec::with_capacity(motions.len() * 3);
    for m in motions {
        r.extend(vector_from_rotation(&m.rotation).map(|x| (x / rot_scale) as f32));
        t.extend([m.translation.x, m.translation.y, m.translation.z].map(|x| (x / trans_scale) as f32));
    }
    (Tensor::from_slice(&r).view([b, 3]), Tensor::from_slice(&t).view([b, 3]))
}

/// The regressors' targets: the motions themselves, or with geometry priors `T₀` the corrections `T·T₀⁻¹`.
fn residual_motions(motions: &[Isometry3<f64>], priors: Option<&[Isometry3<f64>]>) -> Vec<Isometry3<f64>> {
    match priors {
        Some(p) => motions.iter().zip(p).map(|(m, p)| m * p.inverse()).collect(),
        None => motions.to_vec(),
    }
}

/// `w ≥ 0` of unit quaternions from their vector parts `[B, 3]`.
fn quaternion_w(v: &Tensor) -> Tensor {
    let n2 = v.square().sum_dim_intlist([1i64].as_slice(), true, Kind::Float);
    (n2.neg() + 1.0).clamp_min(1e-12).sqrt()
}

/// Geodesic rotation loss: the mean angle (radians) between the rotations with quaternion vector parts `pred`
/// and `target` (`[B, 3]`, physical units, w ≥ 0), `θ = 2·atan2(|v_rel|, |w_rel|)` of `conj(q_pred) ⊗ q_target`.
pub fn geodesic_loss(pred: &Tensor, target: &Tensor) -> Tensor {
    let (wp, wt) = (quaternion_w(pred), quaternion_w(target));
    let w_rel = &wp * &wt + (pred * target).sum_dim_intlist([1i64].as_slice(), true, Kind::Float);
    let v_rel = &wp * target - &wt * pred - pred.linalg_cross(target, 1);
    let v_norm = (v_rel.square().sum_dim_intlist([1i64].as_slice(), true, Kind::Float) + 1e-14).sqrt();
    (v_norm.atan2(&w_rel.abs()) * 2.0).mean(Kind::Float)
}

/// Rotation matrices `[B, 3, 3]` from quaternion vector parts `[B, 3]` (w ≥ 0), differentiable.
pub fn rotation_matrices(v: &Tensor) -> Tensor {
    let w = quaternion_w(v).squeeze_dim(1);
    let (x, y, z) = (v.select(1, 0), v.select(1, 1), v.select(1, 2));
    let one = Tensor::ones_like(&w);
    let e = |a: Tensor| a * 2.0;
    let rows = [
        [&one - e(&y * &y + &z * &z), e(&x * &y - &z * &w), e(&x * &z + &y * &w)],
        [e(&x * &y + &z * &w), &one - e(&x * &x + &z * &z), e(&y * &z - &x * &w)],
        [e(&x * &z - &y * &w), e(&y * &z + &x * &w), &one - e(&x * &x + &y * &y)],
    ];
    let rows: Vec<Tensor> = rows.iter().map(|r| Tensor::stack(r, 1)).collect();
    Tensor::stack(&rows, 1)
}

/// Loss on the transformed MKPs: the mean of `|R̂·p + t̂ − q|² / scale_m²` over the rows with `weight` 1 (rows
/// `[B, N, 6]`, `weight` `[B, N]`; `rotation_vec` `[B, 3]` vector parts, `translation_m` `[B, 3]`).
pub fn point_loss(
    rows: &Tensor,
    weight: &Tensor,
    rotation_vec: &Tensor,
    translation_m: &Tensor,
    scale_m: f64,
) -> Tensor {
    let p = rows.narrow(2, 0, 3);
    let q = rows.narrow(2, 3, 3);
    let moved = p.bmm(&rotation_matrices(rotation_vec).transpose(1, 2)) + translation_m.unsqueeze(1);
    let r2 = (moved - q).square().sum_dim_intlist([2i64].as_slice(), false, Kind::Float);
    (r2 * weight).sum(Kind::Float) / weight.sum(Kind::Float).clamp_min(1.0) / (scale_m * scale_m)
}

/// Masked binary cross-entropy of selection logits against labels, mean over real rows.
pub fn selection_loss(logits: &Tensor, labels: &Tensor, mask: &Tensor) -> Tensor {
    let bce = logits.binary_cross_entropy_with_logits::<Tensor>(labels, None, None, Reduction::None);
    (bce * mask).sum(Kind::Float) / mask.sum(Kind::Float).clamp_min(1.0)
}

/// L2 loss: squared Euclidean distance per sample, mean over the batch.
pub fn l2_loss(pred: &Tensor, target: &Tensor) -> Tensor {
    (pred - target).square().sum_dim_intlist([1i64].as_slice(), false, Kind::Float).mean(Kind::Float)
}

/// Yaw augmentation (Algorithm 2, our reading): for each pair, draw β ~ U(−r, r), rotate the frame-(i+1) points
/// by Yaw(β) and compose the ground truth: `next_from_prev' = Yaw(β) · next_from_prev`. Returns the augmented
/// selected rows and their rotation targets (normalised).
fn augment(
    sel: &Tensor,
    motions: &[Isometry3<f64>],
    ratio: f64,
    rot_scale: f64,
    rng: &mut ChaCha8Rng,
) -> (Tensor, Tensor) {
    let b = motions.len() as i64;
    let mut yt = Vec::with_capacity(motions.len() * 9);
    let mut tgt = Vec::with_capacity(motions.len() * 3);
    for m in motions {
        let beta = rng.random_range(-ratio..ratio);
        let y = yaw(beta);
        // Row vectors: q' = q · Yᵀ.
        let ytm = y.matrix().transpose();
        for r in 0..3 {
            for c in 0..3 {
                yt.push(ytm[(r, c)] as f32);
            }
        }
        let rot = UnitQuaternion::from_rotation_matrix(&y) * m.rotation;
        tgt.extend(vector_from_rotation(&rot).map(|x| (x / rot_scale) as f32));
    }
    let yt = Tensor::from_slice(&yt).view([b, 3, 3]);
    let p = sel.narrow(2, 0, 3);
    let q = sel.narrow(2, 3, 3).bmm(&yt);
    (Tensor::cat(&[p, q], 2), Tensor::from_slice(&tgt).view([b, 3]))
}

/// A new training motion for the pair whose ground truth is `original` (`next_from_prev`): a sensor motion
/// `M = prev_from_next'` whose translation is drawn uniformly from the ranges of `cfg` and whose rotation is drawn
/// within its bounds (or, with `keep_rotation`, is the original one turned by such a draw); returns `M⁻¹`.
pub fn draw_motion<R: rand::Rng + ?Sized>(
    original: &Isometry3<f64>,
    cfg: &MotionAugConfig,
    rng: &mut R,
) -> Isometry3<f64> {
    let mut sym = |b: f64| if b > 0.0 { rng.random_range(-b..=b) } else { 0.0 };
    let (lat, vert) = (sym(cfg.lateral_m), sym(cfg.vertical_m));
    let (roll, pitch, yaw) =
        (sym(cfg.roll_deg.to_radians()), sym(cfg.pitch_deg.to_radians()), sym(cfg.yaw_deg.to_radians()));
    let [lo, hi] = cfg.forward_m;
    let fwd = if hi > lo { rng.random_range(lo..=hi) } else { lo };
    let drawn = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    let rotation = if cfg.keep_rotation { original.inverse().rotation * drawn } else { drawn };
    Isometry3::from_parts(Translation3::new(fwd, lat, vert), rotation).inverse()
}

/// The rigid maps of exact motion augmentation (training only; see [`MotionAugConfig`]), one per pair: with
/// probability `cfg.fraction` the pair gets a new motion `T'` ([`draw_motion`]) and its map is `ΔT = T'·T⁻¹`
/// (`T` = its ground-truth `next_from_prev`), otherwise the identity.
pub fn motion_deltas<R: rand::Rng + ?Sized>(
    motions: &[Isometry3<f64>],
    cfg: &MotionAugConfig,
    rng: &mut R,
) -> Vec<Isometry3<f64>> {
    motions
        .iter()
        .map(|m| {
            if cfg.fraction > 0.0 && rng.random_bool(cfg.fraction.min(1.0)) {
                draw_motion(m, cfg, rng) * m.inverse()
            } else {
                Isometry3::identity()
            }
        })
        .collect()
}

/// Apply per-pair maps `ΔT` to a batch: `rows` is `[B, N, 6]` (`p` in frame i, `q` in frame i+1); each pair's `q`
/// become `ΔT·q`, its label `ΔT·T`, and `p` is unchanged. The selection labels (residuals) stay exact, since
/// `|ΔT·T·p − ΔT·q| = |T·p − q|`. Filler rows are moved too; they are masked everywhere. Returns rows and labels.
pub fn apply_motion_deltas(
    rows: &Tensor,
    motions: &[Isometry3<f64>],
    deltas: &[Isometry3<f64>],
) -> (Tensor, Vec<Isometry3<f64>>) {
    // Row vectors: q' = q · Rᵀ + t.
    let (rt, tr) = crate::model::row_vector_maps(deltas);
    let p = rows.narrow(2, 0, 3);
    let q = rows.narrow(2, 3, 3).bmm(&rt) + tr;
    let labels = deltas.iter().zip(motions).map(|(d, m)| d * m).collect();
    (Tensor::cat(&[p, q], 2), labels)
}

/// Exact motion augmentation of a batch: [`motion_deltas`] then [`apply_motion_deltas`].
pub fn augment_motion<R: rand::Rng + ?Sized>(
    rows: &Tensor,
    motions: &[Isometry3<f64>],
    cfg: &MotionAugConfig,
    rng: &mut R,
) -> (Tensor, Vec<Isometry3<f64>>) {
    let deltas = motion_deltas(motions, cfg, rng);
    apply_motion_deltas(rows, motions, &deltas)
}

/// A motion seen in the mirrored world: `S·T·S` with `S = diag(1, −1, 1)` (reflection through the LiDAR x–z
/// plane). Yaw and roll change sign, pitch stays; the lateral translation changes sign.
pub fn mirrored(m: &Isometry3<f64>) -> Isometry3<f64> {
    let t = m.translation.vector;
    let q = m.rotation.quaternion();
    let rotation = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(q.w, -q.i, q.j, -q.k));
    Isometry3::from_parts(Translation3::new(t.x, -t.y, t.z), rotation)
}

/// Mirror augmentation of a batch (training only; see [`crate::config::TrainConfig::mirror`]): each pair is
/// reflected with probability `fraction` (both scans' points `y → −y`, label [`mirrored`]). The selection
/// labels stay exact, since a reflection keeps distances. Returns the rows `[B, N, 6]` and the labels.
pub fn augment_mirror<R: rand::Rng + ?Sized>(
    rows: &Tensor,
    motions: &[Isometry3<f64>],
    fraction: f64,
    rng: &mut R,
) -> (Tensor, Vec<Isometry3<f64>>) {
    let flags = mirror_flags(motions.len(), fraction, rng);
    apply_mirror(rows, motions, &flags)
}

/// Which of `n` pairs to mirror: each with probability `fraction`.
fn mirror_flags<R: rand::Rng + ?Sized>(n: usize, fraction: f64, rng: &mut R) -> Vec<bool> {
    (0..n).map(|_| fraction > 0.0 && rng.random_bool(fraction.min(1.0))).collect()
}

/// Reflect the pairs whose flag is set (see [`augment_mirror`]).
pub fn apply_mirror(
    rows: &Tensor,
    motions: &[Isometry3<f64>],
    flags: &[bool],
) -> (Tensor, Vec<Isometry3<f64>>) {
    let signs: Vec<f32> = flags
        .iter()
        .flat_map(|&f| {
            let s = if f { -1.0 } else { 1.0 };
            [1.0, s, 1.0, 1.0, s, 1.0]
        })
        .collect();
    let signs = Tensor::from_slice(&signs).view([flags.len() as i64, 1, 6]).to_kind(rows.kind());
    let labels = motions.iter().zip(flags).map(|(m, &f)| if f { mirrored(m) } else { *m }).collect();
    (rows * signs, labels)
}

fn epoch_rng(seed: u64, epoch: usize, stream: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ ((epoch as u64) << 8) ^ stream)
}

/// Validation figures of a set of sequences with the current networks.
pub fn evaluate(nets: &Networks, seqs: &[MkpSequence], config: &LodoConfig) -> Result<EpochRecord> {
    let refs = usable_pairs(seqs, config.model.min_mkps);
    let mut rec = EpochRecord::default();
    if refs.is_empty() {
        return Ok(rec);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (mut n, mut sel_in, mut sel_all) = (0usize, 0.0f64, 0.0f64);
    let thr = config.model.selection.label_threshold_m;
    for chunk in refs.chunks(64) {
        let batch = make_batch(seqs, chunk, None, thr, &mut rng);
        let (bce, top, sel_labels) = tch::no_grad(|| {
            let x = nets.encode(&batch.rows, &batch.mask);
            let logits = nets.selection.forward_t(&x, false);
            let bce = selection_loss(&logits, &batch.labels, &batch.mask).double_value(&[]);
            let scores = logits.sigmoid() * &batch.mask + (&batch.mask - 1.0);
            let top = top_k_of_scores(&batch.rows, &batch.mask, &scores, config.model.selection.top_k);
            let sel_labels = batch.labels.gather(1, &top.index, false);
            (bce, top, sel_labels)
        });
        let pred = nets.predict_top(&top)?;
        let (rt, tt) = targets(
            &residual_motions(&batch.motions, pred.prior.as_deref()),
            config.model.rotation.output_scale,
            config.model.translation.output_scale,
        );
        let sel_mask = top.mask;
        let c = chunk.len() as f64;
        rec.val_selection += bce * c;
        let rl = l2_loss(&(&pred.rotation_vec / config.model.rotation.output_scale), &rt).double_value(&[]);
        let tl =
            l2_loss(&(&pred.translation_m / config.model.translation.output_scale), &tt).double_value(&[]);
        rec.val_rotation += rl * c;
        rec.val_translation += tl * c;
        sel_in += sel_labels.sum(Kind::Float).double_value(&[]);
        sel_all += sel_mask.sum(Kind::Float).double_value(&[]);
        for (est, gt) in Networks::motions(&pred)?.iter().zip(&batch.motions) {
            let e = est.inverse() * gt;
            rec.val_t_err_m += e.translation.vector.norm();
            rec.val_r_err_deg += e.rotation.angle().to_degrees();
        }
        n += chunk.len();
    }
    let n = n as f64;
    rec.val_selection /= n;
    rec.val_rotation /= n;
    rec.val_translation /= n;
    rec.val_t_err_m /= n;
    rec.val_r_err_deg /= n;
    rec.val_topk_inlier = if sel_all > 0.0 { sel_in / sel_all } else { 0.0 };
    Ok(rec)
}

struct Optimisers {
    selection: Adam,
    rotation: Adam,
    translation: Adam,
}

impl Optimisers {
    fn new(nets: &Networks, lr: f64) -> Self {
        Self {
            selection: Adam::new(&nets.selection_vs, lr),
            rotation: Adam::new(&nets.rotation_vs, lr),
            translation: Adam::new(&nets.translation_vs, lr),
        }
    }
    fn all(&self) -> [&Adam; 3] {
        [&self.selection, &self.rotation, &self.translation]
    }
    fn all_mut(&mut self) -> [&mut Adam; 3] {
        [&mut self.selection, &mut self.rotation, &mut self.translation]
    }
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| ModelError::Config(e.to_string()))?;
    lodo_kitti::write_atomic(path, text.as_bytes())?;
    Ok(())
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| ModelError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| ModelError::checkpoint(path, format!("unreadable JSON: {e}")))
}

/// Read a run folder's `config.json`.
pub fn read_run_config(run_dir: &Path) -> Result<RunConfig> {
    read_json(&run_dir.join("config.json"))
}

/// The training data of a run.
pub struct TrainData<'a> {
    /// Training sequences.
    pub train: &'a [MkpSequence],
    /// Validation sequences (the best checkpoint is chosen on them).
    pub val: &'a [MkpSequence],
}

/// Train (or resume training) into `run_dir`.
///
/// If `run_dir/state.json` exists the run resumes after its last finished epoch; the stored configuration must
/// equal `config` except for `train.epochs` and `train.max_minutes`, which may be changed to extend a run.
///
/// Determinism holds for one training at a time per process: it seeds libtorch's process-wide random generator,
/// so anything else drawing from it meanwhile (another training, network initialisation on another thread)
/// changes the run.
pub fn train(
    run_dir: &Path,
    data: &TrainData<'_>,
    config: &LodoConfig,
    observer: &mut dyn TrainObserver,
) -> Result<TrainSummary> {
    config.validate()?;
    if data.train.is_empty() || data.val.is_empty() {
        return Err(ModelError::Input("need at least one training and one validation sequence".into()));
    }
    rows_per_pair(&[data.train, data.val].concat())?;
    std::fs::create_dir_all(run_dir).map_err(|e| ModelError::io(run_dir, e))?;
    tch::set_num_threads(config.train.threads);
    let run_config = RunConfig {
        config: config.clone(),
        train_sequences: data.train.iter().map(|s| s.name.clone()).collect(),
        val_sequences: data.val.iter().map(|s| s.name.clone()).collect(),
    };
    let state_path = run_dir.join("state.json");
    let config_path = run_dir.join("config.json");

    tch::manual_seed(config.seed as i64);
    let mut nets = Networks::new(&config.model);
    let mut opts = Optimisers::new(&nets, config.train.learning_rate);
    let mut state = RunState::default();

    if state_path.is_file() {
        let stored: RunConfig = read_json(&config_path)?;
        let mut a = stored.clone();
        let mut b = run_config.clone();
        for c in [&mut a.config, &mut b.config] {
            c.train.epochs = 0;
            c.train.max_minutes = None;
        }
        if a != b {
            let (sa, sb) =
                (serde_json::to_value(&a).unwrap_or_default(), serde_json::to_value(&b).unwrap_or_default());
            return Err(ModelError::ResumeMismatch {
                path: run_dir.into(),
                message: first_difference(&sa, &sb, ""),
            });
        }
        state = read_json(&state_path)?;
        if let Some(name) = &state.last_checkpoint {
            let path = run_dir.join(name);
            let tensors = read_tensors(&path)?;
            nets.load_named(&tensors, &path)?;
            for (i, (m, opt)) in MODULES.iter().zip(opts.all_mut()).enumerate() {
                opt.load_state(&tensors, &format!("adam.{m}"), state.adam_steps[i], &path)?;
            }
        }
        observer.message(&format!("resuming {} after epoch {}", run_dir.display(), state.epochs_done));
    }
    write_json(&config_path, &run_config)?;

    let train_refs = usable_pairs(data.train, config.model.min_mkps);
    if train_refs.is_empty() {
        return Err(ModelError::Input("no training pair has enough real MKP rows".into()));
    }
    let resumed_from = state.epochs_done;
    let started = Instant::now();
    let budget_s = config.train.max_minutes.map(|m| m * 60.0);
    let mut last_epoch_s = 0.0f64;
    let mut epochs_run = 0;
    let mut stop_reason = format!("reached {} epochs", config.train.epochs);
    let tc = &config.train;
    let bs = tc.batch_size;
    let steps = train_refs.len().div_ceil(bs);

    while state.epochs_done < tc.epochs {
        if state.frozen.iter().all(|&f| f) {
            stop_reason = format!(
                "every network had already stopped improving (best epochs {})",
                module_best_text(&state.module_best)
            );
            break;
        }
        if let Some(b) = budget_s
            && started.elapsed().as_secs_f64() + last_epoch_s > b
        {
            stop_reason = format!("time budget of {:.1} min", b / 60.0);
            break;
        }
        let epoch = state.epochs_done + 1;
        let t0 = Instant::now();
        tch::manual_seed((config.seed as i64).wrapping_mul(1000).wrapping_add(epoch as i64));
        let mut rng = epoch_rng(config.seed, epoch, 1);
        let mut order = train_refs.clone();
        order.shuffle(&mut rng);
        observer.epoch_start(epoch, tc.epochs, steps);
        let (mut ls, mut lr_, mut lt) = (0.0, 0.0, 0.0);
        for (step, chunk) in order.chunks(bs).enumerate() {
            let (s, r, t) = train_step(&nets, &mut opts, data.train, chunk, config, state.frozen, &mut rng);
            ls += s;
            lr_ += r;
            lt += t;
            let k = (step + 1) as f64;
            observer.step(step + 1, ls / k, lr_ / k, lt / k);
        }
        let train_s = t0.elapsed().as_secs_f64();
        let mut rec = evaluate(&nets, data.val, config)?;
        rec.epoch = epoch;
        rec.train_selection = ls / steps as f64;
        rec.train_rotation = lr_ / steps as f64;
        rec.train_translation = lt / steps as f64;
        rec.pairs_per_s = train_refs.len() as f64 / train_s.max(1e-9);
        rec.epoch_s = t0.elapsed().as_secs_f64();
        last_epoch_s = rec.epoch_s;

        let is_best = match config.train.patience {
            None => {
                let best_score =
                    state.best_epoch.and_then(|e| state.history.get(e - 1)).map(EpochRecord::val_score);
                let is_best = best_score.is_none_or(|b| rec.val_score() < b);
                if is_best {
                    nets.save_weights(&run_dir.join("best.safetensors"))?;
                    write_json(&run_dir.join("best.json"), &rec)?;
                    state.best_epoch = Some(epoch);
                }
                is_best
            }
            Some(patience) => {
                let improved = per_network_best(run_dir, &mut nets, &mut state, &rec, epoch, patience)?;
                for (m, name) in MODULES.iter().enumerate() {
                    if state.frozen[m] && state.module_best[m].is_some_and(|b| epoch - b == patience) {
                        observer.message(&format!(
                            "{name}: no better validation loss for {patience} epochs: frozen at epoch {}",
                            state.module_best[m].unwrap_or(0)
                        ));
                    }
                }
                improved
            }
        };
        // Checkpoint, then the state that names it, then remove the older checkpoint.
        let ckpt = format!("last-epoch-{epoch:03}.safetensors");
        let mut tensors = nets.named_weights();
        for (m, opt) in MODULES.iter().zip(opts.all()) {
            tensors.extend(opt.state_tensors(&format!("adam.{m}")));
        }
        write_tensors(&run_dir.join(&ckpt), &tensors)?;
        let previous = state.last_checkpoint.replace(ckpt);
        state.epochs_done = epoch;
        state.adam_steps = [opts.selection.step, opts.rotation.step, opts.translation.step];
        state.history.push(rec.clone());
        write_csv(&run_dir.join("losses.csv"), &state.history)?;
        write_json(&state_path, &state)?;
        if let Some(p) = previous
            && Some(&p) != state.last_checkpoint.as_ref()
        {
            let _ = std::fs::remove_file(run_dir.join(p));
        }
        observer.epoch_end(&rec, is_best);
        epochs_run += 1;
        if state.frozen.iter().all(|&f| f) {
            stop_reason = format!(
                "every network stopped improving (patience {} epochs; best epochs {})",
                config.train.patience.unwrap_or(0),
                module_best_text(&state.module_best)
            );
            break;
        }
    }

    let mut best = state.best_epoch.and_then(|e| state.history.get(e - 1)).cloned();
    let best_path = run_dir.join("best.safetensors");
    if config.train.patience.is_some() && best_path.is_file() {
        // The shipped weights mix the networks' own best epochs: judge that mix itself.
        let mut composite = Networks::new(&config.model);
        composite.load_weights(&best_path)?;
        let mut rec = evaluate(&composite, data.val, config)?;
        rec.epoch = state.best_epoch.unwrap_or(0);
        write_json(&run_dir.join("best.json"), &rec)?;
        best = Some(rec);
    }
    Ok(TrainSummary {
        best,
        module_best: state.module_best,
        history: state.history,
        best_epoch: state.best_epoch,
        epochs_run,
        resumed_from,
        stop_reason,
    })
}

fn write_csv(path: &Path, history: &[EpochRecord]) -> Result<()> {
    let mut text = String::from(EpochRecord::CSV_HEADER);
    text.push('\n');
    for r in history {
        text.push_str(&r.csv_line());
        text.push('\n');
    }
    lodo_kitti::write_atomic(path, text.as_bytes())?;
    Ok(())
}

fn first_difference(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> String {
    match (a.as_object(), b.as_object()) {
        (Some(x), Some(y)) => {
            for (k, va) in x {
                let vb = y.get(k).unwrap_or(&serde_json::Value::Null);
                if va != vb {
                    return first_difference(
                        va,
                        vb,
                        &format!("{at}{}{k}", if at.is_empty() { "" } else { "." }),
                    );
                }
            }
            format!("{at} differs")
        }
        _ => format!("{at}: stored {a}, asked {b}"),
    }
}

/// One alternating step: (1) update the selection module on its masked BCE; (2) with the updated selection
/// (eval mode, no gradient), take the top-k rows of every pair from *all* its rows and update the rotation
/// module (on the selected rows plus yaw-augmented copies) and the translation module (on the selected rows).
fn train_step(
    nets: &Networks,
    opts: &mut Optimisers,
    seqs: &[MkpSequence],
    chunk: &[PairRef],
    config: &LodoConfig,
    frozen: [bool; 3],
    rng: &mut ChaCha8Rng,
) -> (f64, f64, f64) {
    let mc = &config.model;
    let thr = mc.selection.label_threshold_m;
    // (0) motion augmentation: one map per pair, the same for both steps of this batch.
    let deltas = config.train.motion_aug.as_ref().filter(|a| a.fraction > 0.0).map(|a| {
        let motions: Vec<Isometry3<f64>> = chunk.iter().map(|r| seqs[r.seq].next_from_prev[r.pair]).collect();
        motion_deltas(&motions, a, rng)
    });
    // (0b) mirror augmentation: one flag per pair, the same for both steps of this batch (drawn only when on,
    // so runs without it keep their random streams).
    let mirror = config.train.mirror.filter(|&f| f > 0.0).map(|f| mirror_flags(chunk.len(), f, rng));
    let apply = |mut batch: Batch| -> Batch {
        if let Some(d) = &deltas {
            (batch.rows, batch.motions) = apply_motion_deltas(&batch.rows, &batch.motions, d);
        }
        if let Some(f) = &mirror {
            (batch.rows, batch.motions) = apply_mirror(&batch.rows, &batch.motions, f);
        }
        batch
    };
    // (1) selection
    let sub = apply(make_batch(seqs, chunk, config.train.selection_subsample, thr, rng));
    let sel_loss = if frozen[0] {
        0.0
    } else {
        opts.selection.zero_grad();
        let logits = nets.selection.forward_t(&nets.encode(&sub.rows, &sub.mask), true);
        let sel_loss = selection_loss(&logits, &sub.labels, &sub.mask);
        sel_loss.backward();
        opts.selection.step();
        sel_loss.double_value(&[])
    };

    // (2) regressors on the top-k of all rows
    let full = if config.train.selection_subsample.is_some() {
        apply(make_batch(seqs, chunk, None, thr, rng))
    } else {
        sub
    };
    let top = nets.top_k(&full.rows, &full.mask);
    // Reading CPU tensors of a batch we built ourselves does not fail; train without the prior if it did.
    let prior = nets.priors(&top).unwrap_or_default();
    let input = Networks::regressor_rows(&top.rows, prior.as_deref());
    let goal = residual_motions(&full.motions, prior.as_deref());
    let (rt, tt) = targets(&goal, mc.rotation.output_scale, mc.translation.output_scale);
    let mut rot_in = vec![input.shallow_clone()];
    let mut rot_tgt = vec![rt];
    if let Some(r) = mc.rotation.aug_ratio {
        for _ in 0..mc.rotation.aug_copies {
            let (rows, tgt) = augment(&input, &goal, r, mc.rotation.output_scale, rng);
            rot_in.push(rows);
            rot_tgt.push(tgt);
        }
    }
    let copies = rot_in.len() as i64;
    let rot_rows = Tensor::cat(&rot_in, 0);
    let rot_mask = top.mask.repeat([copies, 1]);
    let rot_tgt = Tensor::cat(&rot_tgt, 0);
    if frozen[1] && frozen[2] {
        return (sel_loss, 0.0, 0.0);
    }
    opts.rotation.zero_grad();
    opts.translation.zero_grad();
    let rs = mc.rotation.output_scale;
    let rot_out = nets.rotation.forward_t(&nets.encode(&rot_rows, &rot_mask), !frozen[1]);
    let rot_loss = match config.train.rotation_loss {
        RotationLoss::L2 => l2_loss(&rot_out, &rot_tgt),
        RotationLoss::Geodesic => geodesic_loss(&(&rot_out * rs), &(&rot_tgt * rs)) / (2.0 * rs),
    };
    let b = full.motions.len() as i64;
    let rotation_vec = rot_out.narrow(0, 0, b) * rs;
    let Ok(translation_m) = nets.regress_translation(&input, &top.mask, &rotation_vec, !frozen[2]) else {
        return (sel_loss, 0.0, 0.0);
    };
    let trans_loss = l2_loss(&(&translation_m / mc.translation.output_scale), &tt);
    let mut parts = Vec::with_capacity(3);
    if !frozen[1] {
        parts.push(rot_loss.shallow_clone());
    }
    if !frozen[2] {
        parts.push(trans_loss.shallow_clone());
    }
    if let Some(pl) = &config.train.point_loss {
        let inliers = full.labels.gather(1, &top.index, false) * &top.mask;
        parts.push(point_loss(&input, &inliers, &rotation_vec, &translation_m, pl.scale_m) * pl.weight);
    }
    Tensor::stack(&parts, 0).sum(Kind::Float).backward();
    if !frozen[1] {
        opts.rotation.step();
    }
    if !frozen[2] {
        opts.translation.step();
    }
    let value = |frozen: bool, loss: &Tensor| if frozen { 0.0 } else { loss.double_value(&[]) };
    let (rot_loss, trans_loss) = (value(frozen[1], &rot_loss), value(frozen[2], &trans_loss));
    (sel_loss, rot_loss, trans_loss)
}

/// "selection 12, rotation 7, translation 20".
fn module_best_text(best: &[Option<usize>; 3]) -> String {
    MODULES
        .iter()
        .zip(best)
        .map(|(m, b)| format!("{m} {}", b.map_or("–".to_string(), |e| e.to_string())))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The per-network stopping rule after epoch `epoch` (see `TrainConfig::patience`): every network whose own
/// validation loss improved has its weights copied into `best.safetensors` (the others keep theirs there); a
/// network without improvement for `patience` epochs is frozen and its live weights are reset to its best ones.
/// Returns whether any network improved.
fn per_network_best(
    run_dir: &Path,
    nets: &mut Networks,
    state: &mut RunState,
    rec: &EpochRecord,
    epoch: usize,
    patience: usize,
) -> Result<bool> {
    let mut improved = [false; 3];
    for (m, better) in improved.iter_mut().enumerate() {
        if state.frozen[m] {
            continue;
        }
        let best = state.module_best[m].and_then(|e| state.history.get(e - 1)).map(|r| r.module_loss(m));
        if best.is_none_or(|b| rec.module_loss(m) < b) {
            *better = true;
            state.module_best[m] = Some(epoch);
        }
    }
    let best_path = run_dir.join("best.safetensors");
    if improved.iter().any(|&i| i) {
        let stored = if best_path.is_file() { read_tensors(&best_path)? } else { HashMap::new() };
        let tensors: Vec<(String, Tensor)> = nets
            .named_weights()
            .into_iter()
            .map(|(name, t)| {
                let m = MODULES.iter().position(|m| name.starts_with(&format!("{m}."))).unwrap_or(0);
                match stored.get(&name) {
                    Some(old) if !improved[m] => (name, old.shallow_clone()),
                    _ => (name, t),
                }
            })
            .collect();
        write_tensors(&best_path, &tensors)?;
        write_json(&run_dir.join("best.json"), rec)?;
        state.best_epoch = Some(epoch);
    }
    let to_freeze: Vec<usize> = (0..3)
        .filter(|&m| !state.frozen[m] && state.module_best[m].is_some_and(|b| epoch - b >= patience))
        .collect();
    if !to_freeze.is_empty() {
        let stored = read_tensors(&best_path)?;
        tch::no_grad(|| -> Result<()> {
            for (name, mut dst) in nets.named_weights() {
                let m = MODULES.iter().position(|m| name.starts_with(&format!("{m}."))).unwrap_or(0);
                if to_freeze.contains(&m) {
                    let src = stored.get(&name).ok_or_else(|| {
                        ModelError::checkpoint(&best_path, format!("tensor {name} missing"))
                    })?;
                    dst.f_copy_(src)?;
                }
            }
            Ok(())
        })?;
        for m in to_freeze {
            state.frozen[m] = true;
        }
    }
    Ok(improved.iter().any(|&i| i))
}

/// Path of the best weights in a run folder.
pub fn best_weights_path(run_dir: &Path) -> PathBuf {
    run_dir.join("best.safetensors")
}
