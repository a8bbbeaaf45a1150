//! Inference: a trained LodoNet loaded from a run folder, turning the MKP rows of one scan pair into a motion.

use std::path::{Path, PathBuf};

use nalgebra::Isometry3;
use tch::Tensor;

use crate::config::LodoConfig;
use crate::model::{BatchPrediction, Networks};
use crate::train::{best_weights_path, read_run_config};
use crate::{ModelError, Result};

/// libtorch's thread use for this process, once set ([`set_inference_threads`]).
static INFERENCE_THREADS: std::sync::OnceLock<i32> = std::sync::OnceLock::new();

/// Set libtorch's intra-op and inter-op thread counts for this process, once, before the first tensor op:
/// inference on one pair's 100–1,000 rows gains little from more threads, and libtorch's OpenMP threads spin
/// while they wait, so two processes with a thread per core each keep preempting each other (two `lodonet` runs
/// at once on 2 cores: 2–10× slower; docs/model.md, "Several runs at once"). The first call decides (libtorch
/// cannot change its inter-op pool once work has run); it returns the count in force, which differs from `n`
/// when an earlier call set another. `n` is at least 1. `lodo train` sets its own (`train.threads`).
pub fn set_inference_threads(n: usize) -> usize {
    let n = i32::try_from(n.max(1)).unwrap_or(i32::MAX);
    let applied = *INFERENCE_THREADS.get_or_init(|| {
        tch::set_num_threads(n);
        tch::set_num_interop_threads(n);
        n
    });
    applied as usize
}

/// A trained LodoNet (selection, rotation, translation) ready for inference on the CPU.
pub struct LodoNet {
    nets: Networks,
    config: LodoConfig,
    weights: PathBuf,
    mirror_average: bool,
    mirror_selection: bool,
}

impl LodoNet {
    /// Load `run_dir/config.json` and the best weights `run_dir/best.safetensors` (as written by `lodo train`).
    pub fn load(run_dir: &Path) -> Result<Self> {
        let run = read_run_config(run_dir)?;
        Self::from_parts(run.config, &best_weights_path(run_dir))
    }

    /// Average over each pair and its mirror image (both scans reflected through the LiDAR's x–z plane,
    /// `y → −y`; a reflected pair is an exact pair of the mirrored world). [`Self::predict`]: the selection
    /// picks the top k on the pair, the geometry prior and the regressors run on those rows and on their mirror
    /// image, and the mirror image's estimate, reflected back ([`crate::train::mirrored`]), is averaged in. The
    /// regressors' answer is then exactly mirror-equivariant: a yaw, roll or lateral offset they learned from
    /// their few training worlds rather than from the MKPs cancels, while pitch, forward and vertical motion
    /// are untouched. The selection runs once (unless [`Self::set_mirror_selection`]), so it costs little. [`Self::scores`]: the mean of a row's
    /// score in the pair and in its mirror image (two selection passes). Off by default (the paper has no such
    /// step; docs/notes/model.md has what it changes).
    pub fn set_mirror_average(&mut self, on: bool) {
        self.mirror_average = on;
    }

    /// See [`Self::set_mirror_average`].
    pub fn mirror_average(&self) -> bool {
        self.mirror_average
    }

    /// With [`Self::set_mirror_average`] on, [`Self::predict`] also averages the selection: each row's score is
    /// the mean of its scores in the pair and in its mirror image (two selection passes) before the top k are
    /// picked, so the whole estimate, selection included, is mirror-equivariant. A selection network can learn a
    /// yaw offset of its own, which the regressors' average does not cancel (docs/notes/model.md, "A rerun of the
    /// shipped recipe"). Off by default here, as the paper has no such step; `lodo`'s `lodonet` method turns it
    /// on wherever it turns on the mirror average (`Method::default_mirror_selection`). The
    /// second selection pass adds about 45–60 % to the inference time (criterion, one core, 1000 rows: 2.83 →
    /// 4.13 ms at 9c62af7, 2.96 → 4.70 ms at e68bfad). [`Self::scores`] averages with the mirror average
    /// alone.
    pub fn set_mirror_selection(&mut self, on: bool) {
        self.mirror_selection = on;
    }

    /// See [`Self::set_mirror_selection`].
    pub fn mirror_selection(&self) -> bool {
        self.mirror_selection
    }

    /// Networks built from `config` with the weights of a safetensors file.
    pub fn from_parts(config: LodoConfig, weights: &Path) -> Result<Self> {
        config.validate()?;
        let mut nets = Networks::new(&config.model);
        nets.load_weights(weights)?;
        Ok(Self { weights: weights.to_path_buf(), ..Self::from_networks(nets, config) })
    }

    /// A model from the bytes of a run folder's `config.json` and `best.safetensors` (e.g. embedded in a
    /// binary with `include_bytes!`); `origin` names them in errors.
    pub fn from_bytes(config_json: &str, weights: &[u8], origin: &Path) -> Result<Self> {
        let run = Self::run_config_from_json(config_json, origin)?;
        run.config.validate()?;
        let mut nets = Networks::new(&run.config.model);
        nets.load_named(&crate::model::tensors_from_bytes(weights, origin)?, origin)?;
        Ok(Self { weights: origin.to_path_buf(), ..Self::from_networks(nets, run.config) })
    }

    /// The run configuration in the text of a run folder's `config.json` (what [`Self::from_bytes`] builds the
    /// networks from), without building them; `origin` names it in errors.
    pub fn run_config_from_json(config_json: &str, origin: &Path) -> Result<crate::train::RunConfig> {
        serde_json::from_str(config_json)
            .map_err(|e| ModelError::checkpoint(origin, format!("config.json: {e}")))
    }

    /// Wrap freshly trained (or random) networks.
    pub fn from_networks(nets: Networks, config: LodoConfig) -> Self {
        Self { nets, config, weights: PathBuf::new(), mirror_average: false, mirror_selection: false }
    }

    /// The configuration it was trained with.
    pub fn config(&self) -> &LodoConfig {
        &self.config
    }

    /// The weight file it was loaded from (empty for in-memory networks).
    pub fn weights_path(&self) -> &Path {
        &self.weights
    }

    /// The networks.
    pub fn networks(&self) -> &Networks {
        &self.nets
    }

    /// `next_from_prev` of one pair from its MKP rows (`[x_i, y_i, z_i, x_{i+1}, y_{i+1}, z_{i+1}]`, metres, any
    /// number of rows) and a mask (`true` = real row; `None` = all real). Fails with
    /// [`ModelError::TooFewMkps`] when fewer than `model.min_mkps` rows are real.
    /// With [`Self::mirror_average`], averaged with the estimate of the selected rows' mirror image.
    pub fn predict(&self, rows: &[[f32; 6]], mask: Option<&[bool]>) -> Result<Isometry3<f64>> {
        let (t, mt) = self.input_tensors(rows, mask)?;
        self.predict_tensor(&t, &mt)?
            .into_iter()
            .next()
            .ok_or_else(|| ModelError::Input("empty prediction".into()))
    }

    /// The selection network's score in [0, 1] of every row (the probability that the row is an inlier), with
    /// the same input rules as [`LodoNet::predict`]: rows masked out or with a non-finite value get −1 (with
    /// [`Self::mirror_average`], the mean of a row's score in the pair and in its mirror image). Fails with
    /// [`ModelError::TooFewMkps`] when fewer than `model.min_mkps` rows are real.
    pub fn scores(&self, rows: &[[f32; 6]], mask: Option<&[bool]>) -> Result<Vec<f32>> {
        let (t, mt) = self.input_tensors(rows, mask)?;
        let s = if self.mirror_average {
            self.nets.mirror_mean_scores(&t, &mt)
        } else {
            tch::no_grad(|| self.nets.scores(&t, &mt, false))
        };
        Ok(Vec::<f32>::try_from(&s.flatten(0, -1))?)
    }

    /// `[1, N, 6]` rows (filler and non-finite rows zeroed) and `[1, N]` mask of one pair, checked.
    fn input_tensors(&self, rows: &[[f32; 6]], mask: Option<&[bool]>) -> Result<(Tensor, Tensor)> {
        if let Some(m) = mask
            && m.len() != rows.len()
        {
            return Err(ModelError::Input(format!("{} rows but {} mask entries", rows.len(), m.len())));
        }
        let maskf: Vec<f32> = (0..rows.len())
            .map(|i| {
                let real = mask.is_none_or(|m| m[i]) && rows[i].iter().all(|v| v.is_finite());
                if real { 1.0 } else { 0.0 }
            })
            .collect();
        let real = maskf.iter().filter(|&&m| m > 0.0).count();
        if real < self.config.model.min_mkps {
            return Err(ModelError::TooFewMkps { got: real, need: self.config.model.min_mkps });
        }
        let flat: Vec<f32> =
            rows.iter().zip(&maskf).flat_map(|(r, &m)| if m > 0.0 { *r } else { [0.0; 6] }).collect();
        let n = rows.len() as i64;
        Ok((Tensor::from_slice(&flat).view([1, n, 6]), Tensor::from_slice(&maskf).view([1, n])))
    }

    /// Batch inference: rows `[B, N, 6]` f32 and mask `[B, N]` (1 = real) → one `next_from_prev` per pair.
    /// The caller is responsible for pairs with no real rows (their estimate is meaningless). With
    /// [`Self::mirror_average`] as [`Self::predict`].
    pub fn predict_tensor(&self, rows: &Tensor, mask: &Tensor) -> Result<Vec<Isometry3<f64>>> {
        let (rs, ms) = (rows.size(), mask.size());
        if rs.len() != 3 || rs[2] != 6 || ms.len() != 2 || ms[..] != rs[..2] {
            return Err(ModelError::Input(format!(
                "rows {rs:?} / mask {ms:?}: expected [B, N, 6] and [B, N]"
            )));
        }
        let rows = rows.to_kind(tch::Kind::Float);
        if !self.mirror_average {
            let pred: BatchPrediction = self.nets.predict_batch(&rows, mask)?;
            return Networks::motions(&pred);
        }
        let out =
            Networks::motions(&self.nets.predict_batch_and_mirror(&rows, mask, self.mirror_selection)?)?;
        let (plain, mirror) = out.split_at(rs[0] as usize);
        Ok(plain.iter().zip(mirror).map(|(m, r)| mean_of_two(m, &crate::train::mirrored(r))).collect())
    }
}

/// The mean of two motions: translations averaged, rotations half way along the geodesic (`a`'s rotation for two
/// half a turn apart, where the geodesic is not unique).
fn mean_of_two(a: &Isometry3<f64>, b: &Isometry3<f64>) -> Isometry3<f64> {
    a.try_lerp_slerp(b, 0.5, 1e-9).unwrap_or_else(|| {
        Isometry3::from_parts(a.translation.vector.lerp(&b.translation.vector, 0.5).into(), a.rotation)
    })
}
