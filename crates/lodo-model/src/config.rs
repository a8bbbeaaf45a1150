//! Every hyper-parameter of a LodoNet run, serialisable to the `config.json` saved beside the weights.
//!
//! Two presets: [`LodoConfig::fast`] (the default of `lodo train`: small widths, a subsampled selection input, a
//! wall-clock budget, so a useful model trains in minutes on 2 CPU cores, and lodo's network-side choices,
//! [`ModelConfig::lodo_choices`]) and [`LodoConfig::paper`] (the paper's PointNet widths, 1000 selection inputs,
//! batch 128, the paper's regressors and losses). Any field can be changed with [`LodoConfig::set`]
//! (`--set rotation.aug_ratio=0.04` on the command line).

use serde::{Deserialize, Serialize};

use crate::{ModelError, Result};

/// Widths of a PointNet without T-Net: shared per-MKP MLPs (`encoder`), a max-pooled global feature, then a head.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointNetWidths {
    /// Output widths of the shared per-MKP layers (1×1 convolutions = linear layers on the last axis); the last
    /// one is max-pooled into the global feature. Paper (PointNet): 64, 64, 64, 128, 1024.
    pub encoder: Vec<i64>,
    /// Output widths of the head's hidden layers. Paper: segmentation 512, 256, 128; classification 512, 256.
    pub head: Vec<i64>,
    /// Dropout before the head's last layer (PointNet classification: 0.3). Only active while training.
    pub dropout: f64,
    /// Symmetric pooling of the last encoder layer into the global feature.
    #[serde(default)]
    pub pooling: Pooling,
}

/// How per-MKP features become the global feature.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pooling {
    /// Max over real rows (PointNet, the paper).
    #[default]
    Max,
    /// Max and mean over real rows, concatenated (global feature twice as wide). Averages — which a motion
    /// estimate from many noisy correspondences is — are much easier to regress from a mean than from a max.
    MaxMean,
}

/// The MKP selection module (PointNet segmentation without T-Net).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SelectionConfig {
    /// Layer widths. `encoder[local_layer]` is the per-MKP feature concatenated with the global feature.
    pub widths: PointNetWidths,
    /// Which encoder layer's output is the per-MKP ("local") feature (PointNet segmentation: the 2nd, index 1).
    pub local_layer: usize,
    /// MKPs passed on to the rotation and translation modules: the top k by score (paper: 100).
    pub top_k: usize,
    /// Label threshold: an MKP is an inlier (label 1) when its ground-truth residual
    /// `|next_from_prev · p_i − p_{i+1}|` is below this (metres). Same default as lodo-mkp's inlier statistics.
    pub label_threshold_m: f64,
}

/// A regression module (PointNet classification structure turned regressor, no T-Net, 3 outputs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegressorConfig {
    /// Layer widths.
    pub widths: PointNetWidths,
    /// The network's raw outputs are multiplied by this to give physical units, and the L2 loss is computed on
    /// targets divided by it, so both heads see targets of order 1 (rotation: quaternion vector part, ~0.01 per
    /// KITTI frame; translation: metres, ~1 per frame).
    pub output_scale: f64,
    /// Rotation only: yaw augmentation (Algorithm 2). `None` = no augmentation. Read as the bound of the random
    /// yaw in radians: β ~ U(−r, r) (r = 0.05 rad ≈ 2.9°, about the largest yaw change between two KITTI scans).
    pub aug_ratio: Option<f64>,
    /// Rotation only: augmented copies appended per training sample (the batch grows by this factor + 1).
    pub aug_copies: usize,
}

/// How the 6 numbers of an MKP row are fed to the networks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputConfig {
    /// `true`: each row becomes `(p_i / point_scale_m, (p_{i+1} − p_i) / diff_scale_m)`, a fixed invertible linear
    /// map that makes the small frame-to-frame displacement visible at order 1. `false`: `(p_i, p_{i+1}) /
    /// point_scale_m` (the paper's raw rows, scaled).
    pub use_difference: bool,
    /// Scale of point coordinates (metres).
    pub point_scale_m: f64,
    /// Scale of the displacement `p_{i+1} − p_i` (metres).
    pub diff_scale_m: f64,
    /// The training MKPs were made with the front end's vertical slide (`lodo_mkp::FrontEndConfig::vertical_slide`;
    /// set by `lodo train` from the datasets, which must agree): inference must use the same front end, and
    /// `lodo odometry --method lodonet` does unless told otherwise. Missing in older `config.json` files (=
    /// `false`).
    #[serde(default)]
    pub vertical_slide: bool,
    /// What the training MKPs' slide levelled against (`lodo_mkp::FrontEndConfig::slide_reference`, set by `lodo
    /// train` like [`Self::vertical_slide`]); inference slides the same way. Missing in `config.json` files
    /// written before the setting existed (commit 3b9861e), whose slide was the sensor's (= `sensor`).
    #[serde(default = "legacy_slide_reference")]
    pub slide_reference: lodo_mkp::SlideReference,
    /// How steep a surface the training MKPs' slide moved points on (`lodo_mkp::FrontEndConfig::slide_steepness`,
    /// set by `lodo train` like [`Self::vertical_slide`]); inference slides the same way. Missing in `config.json`
    /// files written before the setting existed (commit d5fc2c1), whose slide had
    /// `lodo_mkp::LEGACY_SLIDE_STEEPNESS` built in.
    #[serde(default = "legacy_slide_steepness")]
    pub slide_steepness: f32,
}

/// [`InputConfig::slide_steepness`] of a `config.json` without the field.
fn legacy_slide_steepness() -> f32 {
    lodo_mkp::LEGACY_SLIDE_STEEPNESS
}

/// [`InputConfig::slide_reference`] of a `config.json` without the field.
fn legacy_slide_reference() -> lodo_mkp::SlideReference {
    lodo_mkp::SlideReference::Sensor
}

/// The three networks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Input encoding.
    pub input: InputConfig,
    /// Selection module.
    pub selection: SelectionConfig,
    /// Rotation module.
    pub rotation: RegressorConfig,
    /// Translation module.
    pub translation: RegressorConfig,
    /// Pairs with fewer real MKP rows than this are not given to the networks (the caller falls back).
    pub min_mkps: usize,
    /// The translation module sees the frame-i points turned by the rotation module's prediction,
    /// `(R̂·p, q)`, so that `q − R̂·p ≈ t` for every inlier (the rotation's lever arm is taken out before the
    /// translation is regressed). `false` (the paper): both modules see the same rows. Missing in older
    /// `config.json` files (= `false`).
    #[serde(default)]
    pub translation_after_rotation: bool,
    /// Regress a correction of a geometric solve instead of the whole motion. `None` (the paper): the regressors
    /// predict `next_from_prev` from the selected rows. `Some`: the selected rows are first solved by a weighted
    /// Kabsch with the selection scores as prior weights and an IRLS kernel (`lodo_register::irls_kabsch`, the
    /// solve of `lodonet-kabsch`), giving `T₀`; the regressors see `(T₀·p, q)` and predict the residual motion
    /// `ΔT` with `q ≈ ΔT·T₀·p`; the estimate is `ΔT·T₀`. Missing in older `config.json` files (= `None`).
    #[serde(default)]
    pub geometry_prior: Option<GeometryPriorConfig>,
}

/// The geometric solve under [`ModelConfig::geometry_prior`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometryPriorConfig {
    /// Geman–McClure kernel scale of the IRLS reweighting (metres; `lodonet-kabsch`'s default 0.05 m).
    pub kernel_m: f64,
    /// IRLS iterations after the first weighted solve.
    pub iterations: usize,
}

impl Default for GeometryPriorConfig {
    fn default() -> Self {
        Self { kernel_m: 0.05, iterations: 10 }
    }
}

/// The training loss of the rotation module.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RotationLoss {
    /// Squared Euclidean distance of the quaternion vector parts (normalised by `rotation.output_scale`).
    #[default]
    L2,
    /// The geodesic angle between the predicted and the true rotation, `θ = 2·atan2(|v_rel|, |w_rel|)` of the
    /// relative quaternion, divided by `2·rotation.output_scale` (so it is ≈ the L1 distance of the vector parts
    /// near identity, in the same units as `L2`'s root).
    Geodesic,
}

/// A loss on the transformed MKPs (training only): the mean squared residual `|R̂·p + t̂ − q|²` over the
/// selected rows labelled inliers, divided by `scale_m²`, times `weight`, added to the two regressors' losses and
/// back-propagated into both (the rotation's error is weighted by each MKP's lever arm, as in the geometry).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointLossConfig {
    /// Weight against the rotation and translation losses.
    pub weight: f64,
    /// Residual scale (metres): a residual of this size costs `weight`.
    pub scale_m: f64,
}

impl Default for PointLossConfig {
    fn default() -> Self {
        Self { weight: 1.0, scale_m: 0.1 }
    }
}

/// Optimisation settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Adam learning rate (paper 1e-4).
    pub learning_rate: f64,
    /// Pairs per batch (paper 128).
    pub batch_size: usize,
    /// Maximum number of epochs.
    pub epochs: usize,
    /// Wall-clock budget in minutes: no new epoch starts when it would likely end past this. `None`: no limit.
    pub max_minutes: Option<f64>,
    /// Rows per pair fed to the selection module's *training* step (random real rows first). `None`: all rows
    /// (paper). Top-k for the regressors is always taken from the scores of all rows, as at inference.
    pub selection_subsample: Option<usize>,
    /// Intra-op threads for libtorch (results are reproducible for a fixed thread count).
    pub threads: i32,
    /// Exact motion augmentation of whole training pairs (all three modules). `None`: off (the paper preset).
    /// Missing in `config.json` files written before it existed, which then mean "off".
    #[serde(default)]
    pub motion_aug: Option<MotionAugConfig>,
    /// Per-network stopping rule: a network (selection, rotation, translation) whose own validation loss has not
    /// improved for this many epochs is frozen at its best epoch's weights, and training ends when all three
    /// are frozen; `best.safetensors` then holds each network at its own best epoch. `None`: one joint best
    /// epoch (lowest rotation + translation loss), no freezing. Missing in older `config.json` files (= `None`).
    #[serde(default)]
    pub patience: Option<usize>,
    /// The rotation module's training loss (validation always reports the L2 loss, so runs stay comparable).
    /// Missing in older `config.json` files (= `L2`).
    #[serde(default)]
    pub rotation_loss: RotationLoss,
    /// A loss on the transformed MKPs, added to the regressors' losses. `None` (the paper): off. Missing in older
    /// `config.json` files (= `None`).
    #[serde(default)]
    pub point_loss: Option<PointLossConfig>,
    /// Left–right mirror augmentation (training only): the probability that a training pair is reflected
    /// through the sensor's x–z plane (LiDAR `y → −y` for both scans' points, label `S·T·S`, `S = diag(1, −1, 1)`)
    /// at a step, a fresh draw every step. A mirrored pair is an exact sample of the mirrored world (left-hand
    /// traffic, the other way round every turn), so the regressors cannot learn a yaw, roll or lateral offset
    /// that belongs to the training worlds rather than to their MKPs. `None` (the paper): off. Missing in older
    /// `config.json` files (= `None`).
    #[serde(default)]
    pub mirror: Option<f64>,
}

/// Exact motion augmentation (training only). A training pair is a set of rows `(p, q)` with `q ≈ T·p`,
/// `T = next_from_prev`. For any rigid `ΔT`, the rows `(p, ΔT·q)` with the label `ΔT·T` are an exact new sample,
/// and every selection label is unchanged (`|ΔT·T·p − ΔT·q| = |T·p − q|`). We draw a new sensor motion
/// `M = prev_from_next'` uniformly from the ranges below (forward travel, lateral and vertical offset, yaw, pitch,
/// roll, independently), set `next_from_prev' = M⁻¹` and `ΔT = M⁻¹·T⁻¹`. This extends the paper's yaw
/// augmentation (Algorithm 2, which moves only the rotation) to the whole motion, so the regressors see
/// translations and rotations outside those of the training sequences.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionAugConfig {
    /// Probability that a training pair is replaced by an augmented copy at a step (fresh draw every step).
    pub fraction: f64,
    /// Range `[min, max]` of the sensor's forward travel per frame (LiDAR +x), metres.
    pub forward_m: [f64; 2],
    /// Bound of the lateral (LiDAR y) offset per frame, metres: uniform in `[−b, b]`.
    pub lateral_m: f64,
    /// Bound of the vertical (LiDAR z) offset per frame, metres.
    pub vertical_m: f64,
    /// Bound of the yaw change per frame (about LiDAR z), degrees.
    pub yaw_deg: f64,
    /// Bound of the pitch change per frame (about LiDAR y), degrees.
    pub pitch_deg: f64,
    /// Bound of the roll change per frame (about LiDAR x), degrees.
    pub roll_deg: f64,
    /// `false`: the new rotation is drawn within the yaw / pitch / roll bounds, independently of the pair's own.
    /// `true`: the pair keeps its own rotation, turned further by a random yaw / pitch / roll within the bounds
    /// (a perturbation: the rotations stay realistic and the bounds can be small); only the translation is drawn
    /// anew.
    #[serde(default)]
    pub keep_rotation: bool,
}

impl Default for MotionAugConfig {
    /// The fast preset's: half the pairs, 0–1.6 m forward (KITTI's fastest sequences move ~1.3 m per scan), ±0.1 m
    /// lateral, ±0.05 m vertical; the pair's own rotation turned by up to ±1° yaw, ±0.2° pitch and roll (this beat
    /// drawing the rotation anew within ±4° / ±1°, see docs/model.md).
    fn default() -> Self {
        Self {
            fraction: 0.5,
            forward_m: [0.0, 1.6],
            lateral_m: 0.1,
            vertical_m: 0.05,
            yaw_deg: 1.0,
            pitch_deg: 0.2,
            roll_deg: 0.2,
            keep_rotation: true,
        }
    }
}

/// A complete run configuration: what `config.json` in a run folder holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LodoConfig {
    /// Seed of weight initialisation, shuffling, subsampling, dropout and augmentation.
    pub seed: u64,
    /// Network settings.
    pub model: ModelConfig,
    /// Optimisation settings.
    pub train: TrainConfig,
}

impl Default for LodoConfig {
    fn default() -> Self {
        Self::fast()
    }
}

impl PointNetWidths {
    /// PointNet segmentation (Qi et al.), without T-Net.
    pub fn paper_segmentation() -> Self {
        Self {
            encoder: vec![64, 64, 64, 128, 1024],
            head: vec![512, 256, 128],
            dropout: 0.0,
            pooling: Pooling::Max,
        }
    }
    /// PointNet classification (Qi et al.), without T-Net.
    pub fn paper_classification() -> Self {
        Self {
            encoder: vec![64, 64, 64, 128, 1024],
            head: vec![512, 256],
            dropout: 0.3,
            pooling: Pooling::Max,
        }
    }
}

impl Default for SelectionConfig {
    /// The paper's selection module.
    fn default() -> Self {
        Self {
            widths: PointNetWidths::paper_segmentation(),
            local_layer: 1,
            top_k: 100,
            label_threshold_m: 0.3,
        }
    }
}

impl RegressorConfig {
    /// The paper's rotation module (augmentation r = 0.05).
    pub fn paper_rotation() -> Self {
        Self {
            widths: PointNetWidths::paper_classification(),
            output_scale: 0.01,
            aug_ratio: Some(0.05),
            aug_copies: 1,
        }
    }
    /// The paper's translation module.
    pub fn paper_translation() -> Self {
        Self {
            widths: PointNetWidths::paper_classification(),
            output_scale: 1.0,
            aug_ratio: None,
            aug_copies: 0,
        }
    }
}

impl Default for InputConfig {
    fn default() -> Self {
        Self {
            use_difference: true,
            point_scale_m: 10.0,
            diff_scale_m: 1.0,
            vertical_slide: false,
            slide_reference: lodo_mkp::SlideReference::default(),
            slide_steepness: lodo_mkp::FrontEndConfig::default().slide_steepness,
        }
    }
}

impl Default for ModelConfig {
    /// The paper's widths.
    fn default() -> Self {
        Self {
            input: InputConfig::default(),
            selection: SelectionConfig::default(),
            rotation: RegressorConfig::paper_rotation(),
            translation: RegressorConfig::paper_translation(),
            min_mkps: 3,
            translation_after_rotation: false,
            geometry_prior: None,
        }
    }
}

impl ModelConfig {
    /// Small widths that keep inference well under 5 ms per pair on one core and train in minutes.
    pub fn fast() -> Self {
        let seg = PointNetWidths {
            encoder: vec![64, 64, 128, 256],
            head: vec![128, 64],
            dropout: 0.0,
            pooling: Pooling::Max,
        };
        let reg = PointNetWidths {
            encoder: vec![64, 64, 128, 256],
            head: vec![128, 64],
            dropout: 0.0,
            pooling: Pooling::MaxMean,
        };
        let mut m = Self::default();
        m.selection.widths = seg;
        m.rotation.widths = reg.clone();
        m.translation.widths = reg;
        m.lodo_choices();
        m
    }
    /// lodo's choices beyond the paper (docs/notes/model.md, "Network-side choices"): the regressors correct the
    /// scores-weighted IRLS Kabsch solve of the top k (`geometry_prior`) with output scales sized for a
    /// correction (1 mrad, 10 cm), the translation is regressed after the predicted rotation, and the paper's yaw
    /// copies are off (the prior already sees the pair's rotation). The paper preset has none of them.
    pub fn lodo_choices(&mut self) {
        self.geometry_prior = Some(GeometryPriorConfig::default());
        self.translation_after_rotation = true;
        self.rotation.output_scale = 0.001;
        self.rotation.aug_ratio = None;
        self.translation.output_scale = 0.1;
    }
    /// Tiny widths for unit tests.
    pub fn tiny() -> Self {
        let w = PointNetWidths {
            encoder: vec![16, 16, 32],
            head: vec![16],
            dropout: 0.0,
            pooling: Pooling::MaxMean,
        };
        let mut m = Self::default();
        m.selection.widths = w.clone();
        m.selection.top_k = 16;
        m.rotation.widths = w.clone();
        m.translation.widths = w;
        m
    }
}

impl LodoConfig {
    /// Default of `lodo train`: fast widths, batch 32, selection trained on 256 of the 1000 rows, 12 minutes,
    /// motion augmentation on, lodo's network-side choices ([`ModelConfig::lodo_choices`]), the loss on the
    /// transformed MKPs, and half the pairs mirrored left–right ([`TrainConfig::mirror`]).
    pub fn fast() -> Self {
        Self {
            seed: 1,
            model: ModelConfig::fast(),
            train: TrainConfig {
                learning_rate: 1e-3,
                batch_size: 32,
                epochs: 40,
                max_minutes: Some(12.0),
                selection_subsample: Some(256),
                threads: 2,
                motion_aug: Some(MotionAugConfig::default()),
                patience: None,
                rotation_loss: RotationLoss::L2,
                point_loss: Some(PointLossConfig::default()),
                mirror: Some(0.5),
            },
        }
    }
    /// The paper's settings: PointNet widths, Adam 1e-4, batch 128, all 1000 rows, no time limit, no motion
    /// augmentation (only the paper's yaw augmentation).
    pub fn paper() -> Self {
        Self {
            seed: 1,
            model: ModelConfig::default(),
            train: TrainConfig {
                learning_rate: 1e-4,
                batch_size: 128,
                epochs: 100,
                max_minutes: None,
                selection_subsample: None,
                threads: 2,
                motion_aug: None,
                patience: None,
                rotation_loss: RotationLoss::L2,
                point_loss: None,
                mirror: None,
            },
        }
    }
    /// A preset by name: `fast`, `paper`, `tiny` (unit tests).
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "fast" => Ok(Self::fast()),
            "paper" => Ok(Self::paper()),
            "tiny" => {
                let mut c = Self::fast();
                c.model = ModelConfig::tiny();
                c.model.lodo_choices();
                c.train.batch_size = 8;
                c.train.selection_subsample = Some(64);
                c.train.max_minutes = None;
                Ok(c)
            }
            other => Err(ModelError::Config(format!("unknown preset {other:?} (fast, paper, tiny)"))),
        }
    }

    /// Read a JSON config file (every field must be present: write one with `lodo train --print-config`).
    pub fn from_file(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| ModelError::Config(format!("{}: {e}", path.display())))
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        // Serialising plain structs of numbers, strings and vectors cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Set one field by dotted path, e.g. `rotation.aug_ratio=0.04`, `model.selection.top_k=50`,
    /// `train.epochs=3`, `rotation.aug_ratio=null` (no augmentation). A path that does not start with `seed`,
    /// `model` or `train` is looked up under `model.` and then `train.`. The value is JSON (numbers, `null`,
    /// `true`, lists) or else a string.
    pub fn set(&mut self, assignment: &str) -> Result<()> {
        let (key, value) = assignment
            .split_once('=')
            .ok_or_else(|| ModelError::Config(format!("--set {assignment:?}: expected KEY=VALUE")))?;
        let value: serde_json::Value = serde_json::from_str(value.trim())
            .unwrap_or_else(|_| serde_json::Value::String(value.trim().into()));
        let mut root = serde_json::to_value(&*self).map_err(|e| ModelError::Config(e.to_string()))?;
        let key = key.trim();
        let candidates = [key.to_string(), format!("model.{key}"), format!("train.{key}")];
        let path = candidates
            .iter()
            .find(|c| lookup(&root, c).is_some())
            .ok_or_else(|| ModelError::Config(format!("--set: no config field {key:?}")))?;
        if let Some(slot) = lookup_mut(&mut root, path) {
            *slot = value;
        }
        *self = serde_json::from_value(root)
            .map_err(|e| ModelError::Config(format!("--set {assignment}: {e}")))?;
        self.validate()
    }

    /// Check the values make sense.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(ModelError::Config(m));
        let m = &self.model;
        for (name, w) in [
            ("selection", &m.selection.widths),
            ("rotation", &m.rotation.widths),
            ("translation", &m.translation.widths),
        ] {
            if w.encoder.is_empty() || w.encoder.iter().chain(&w.head).any(|&x| x <= 0) {
                return bad(format!("{name}: encoder must be non-empty and all widths positive"));
            }
            if !(0.0..1.0).contains(&w.dropout) {
                return bad(format!("{name}: dropout must be in [0, 1)"));
            }
        }
        if m.selection.local_layer >= m.selection.widths.encoder.len() {
            return bad("selection.local_layer must index an encoder layer".into());
        }
        if m.selection.top_k == 0 {
            return bad("selection.top_k must be positive".into());
        }
        if let Some(r) = m.rotation.aug_ratio
            && !(r > 0.0 && r < std::f64::consts::PI)
        {
            return bad(format!("rotation.aug_ratio {r}: must be in (0, π) radians, or null for none"));
        }
        if self.train.batch_size == 0 || self.train.learning_rate <= 0.0 || self.train.threads <= 0 {
            return bad("train: batch_size, learning_rate and threads must be positive".into());
        }
        if let Some(a) = &self.train.motion_aug {
            let finite = [a.fraction, a.forward_m[0], a.forward_m[1], a.lateral_m, a.vertical_m]
                .into_iter()
                .chain([a.yaw_deg, a.pitch_deg, a.roll_deg])
                .all(f64::is_finite);
            if !finite || !(0.0..=1.0).contains(&a.fraction) {
                return bad("train.motion_aug: values must be finite, fraction in [0, 1]".into());
            }
            if a.forward_m[0] > a.forward_m[1] {
                return bad("train.motion_aug.forward_m: [min, max] with min <= max".into());
            }
            if [a.lateral_m, a.vertical_m, a.yaw_deg, a.pitch_deg, a.roll_deg].iter().any(|&x| x < 0.0)
                || [a.yaw_deg, a.pitch_deg, a.roll_deg].iter().any(|&x| x >= 90.0)
            {
                return bad("train.motion_aug: bounds must be >= 0 (angles below 90°)".into());
            }
        }
        if let Some(f) = self.train.mirror
            && !(0.0..=1.0).contains(&f)
        {
            return bad(format!("train.mirror {f}: a probability in [0, 1], or null for none"));
        }
        if self.train.patience == Some(0) {
            return bad("train.patience must be at least 1 epoch (or null for one joint best epoch)".into());
        }
        if m.input.point_scale_m <= 0.0 || m.input.diff_scale_m <= 0.0 {
            return bad("input scales must be positive".into());
        }
        if m.rotation.output_scale <= 0.0 || m.translation.output_scale <= 0.0 {
            return bad("output_scale must be positive".into());
        }
        if let Some(g) = &m.geometry_prior
            && !(g.kernel_m.is_finite() && g.kernel_m > 0.0)
        {
            return bad(format!("geometry_prior.kernel_m {}: must be a positive length", g.kernel_m));
        }
        if let Some(p) = &self.train.point_loss
            && !(p.weight.is_finite() && p.weight >= 0.0 && p.scale_m.is_finite() && p.scale_m > 0.0)
        {
            return bad("train.point_loss: weight must be >= 0 and scale_m positive".into());
        }
        Ok(())
    }
}

fn lookup<'a>(v: &'a serde_json::Value, path: &str) -> Option<&'a serde_json::Value> {
    path.split('.').try_fold(v, |v, k| v.as_object()?.get(k))
}

fn lookup_mut<'a>(v: &'a mut serde_json::Value, path: &str) -> Option<&'a mut serde_json::Value> {
    path.split('.').try_fold(v, |v, k| v.as_object_mut()?.get_mut(k))
}
