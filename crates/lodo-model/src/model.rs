//! The three networks together: construction, top-k selection, prediction, checkpoints.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use tch::{Device, Kind, Tensor, nn, nn::ModuleT};

use crate::config::{GeometryPriorConfig, ModelConfig};
use crate::nets::{RegressorNet, SelectionNet, encode_rows};
use crate::quat::rotation_from_vector;
use crate::{ModelError, Result};

/// Names of the three modules, also the tensor-name prefixes in a checkpoint.
pub const MODULES: [&str; 3] = ["selection", "rotation", "translation"];

/// LodoNet's three networks, each in its own `VarStore` (they are optimised separately, see `docs/model.md`).
pub struct Networks {
    /// The widths and settings they were built with.
    pub config: ModelConfig,
    /// Selection weights.
    pub selection_vs: nn::VarStore,
    /// Rotation weights.
    pub rotation_vs: nn::VarStore,
    /// Translation weights.
    pub translation_vs: nn::VarStore,
    /// MKP selection module.
    pub selection: SelectionNet,
    /// Rotation module.
    pub rotation: RegressorNet,
    /// Translation module.
    pub translation: RegressorNet,
}

/// Output of a batch prediction (physical units).
#[derive(Debug)]
pub struct BatchPrediction {
    /// Quaternion vector parts `[B, 3]` (w ≥ 0 convention) of the regressed rotation (with a geometry prior:
    /// of the correction `ΔT`).
    pub rotation_vec: Tensor,
    /// Translations `[B, 3]` in metres (with a geometry prior: of the correction `ΔT`).
    pub translation_m: Tensor,
    /// With [`ModelConfig::geometry_prior`]: the geometric solve `T₀` of every pair; the estimate is `ΔT·T₀`.
    pub prior: Option<Vec<Isometry3<f64>>>,
}

/// The top-k rows of a batch: rows `[B, k, 6]`, mask `[B, k]` (1 = real) and selection scores `[B, k]`.
#[derive(Debug)]
pub struct TopK {
    /// Selected rows.
    pub rows: Tensor,
    /// 1 for real rows, 0 for filler.
    pub mask: Tensor,
    /// Selection scores in [0, 1] (−1 on filler).
    pub scores: Tensor,
    /// Row indices into the batch's rows `[B, k]`.
    pub index: Tensor,
}

impl Networks {
    /// Fresh networks with random weights (seeded by the caller via `tch::manual_seed`); with a geometry prior the
    /// regressors' output layers start at zero.
    pub fn new(config: &ModelConfig) -> Self {
        let (selection_vs, rotation_vs, translation_vs) =
            (nn::VarStore::new(Device::Cpu), nn::VarStore::new(Device::Cpu), nn::VarStore::new(Device::Cpu));
        let selection = SelectionNet::new(&selection_vs.root(), &config.selection);
        let mut rotation = RegressorNet::new(&rotation_vs.root(), &config.rotation);
        let mut translation = RegressorNet::new(&translation_vs.root(), &config.translation);
        if config.geometry_prior.is_some() {
            // A correction of the geometric solve starts as none: the untrained model is `lodonet-kabsch`.
            rotation.zero_output();
            translation.zero_output();
        }
        Self {
            config: config.clone(),
            selection_vs,
            rotation_vs,
            translation_vs,
            selection,
            rotation,
            translation,
        }
    }

    /// The var store of a module by name.
    pub fn var_store(&self, module: &str) -> Option<&nn::VarStore> {
        match module {
            "selection" => Some(&self.selection_vs),
            "rotation" => Some(&self.rotation_vs),
            "translation" => Some(&self.translation_vs),
            _ => None,
        }
    }

    /// Every weight as `module.name`, sorted by name.
    pub fn named_weights(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        for m in MODULES {
            if let Some(vs) = self.var_store(m) {
                for (n, t) in vs.variables() {
                    out.push((format!("{m}.{n}"), t));
                }
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    /// Number of weights.
    pub fn parameter_count(&self) -> i64 {
        self.named_weights().iter().map(|(_, t)| t.numel() as i64).sum()
    }

    /// Copy weights from named tensors (as read from a checkpoint). Every weight must be present with the exact
    /// shape; extra tensors whose names start with `module.` are an error too (a checkpoint of other widths).
    pub fn load_named(&mut self, tensors: &HashMap<String, Tensor>, path: &Path) -> Result<()> {
        let weights = self.named_weights();
        for (name, dst) in &weights {
            let src = tensors.get(name).ok_or_else(|| {
                ModelError::checkpoint(
                    path,
                    format!("tensor {name} missing: checkpoint of another model layout?"),
                )
            })?;
            if src.size() != dst.size() {
                return Err(ModelError::checkpoint(
                    path,
                    format!(
                        "{name}: shape {:?} in the file, {:?} in the config (widths differ)",
                        src.size(),
                        dst.size()
                    ),
                ));
            }
            if src.kind() != Kind::Float {
                return Err(ModelError::checkpoint(
                    path,
                    format!("{name}: dtype {:?}, expected f32", src.kind()),
                ));
            }
        }
        let known: std::collections::HashSet<&str> = weights.iter().map(|(n, _)| n.as_str()).collect();
        if let Some(extra) = tensors
            .keys()
            .filter(|k| MODULES.iter().any(|m| k.starts_with(&format!("{m}."))))
            .find(|k| !known.contains(k.as_str()))
        {
            return Err(ModelError::checkpoint(
                path,
                format!("unexpected tensor {extra}: widths differ from config"),
            ));
        }
        tch::no_grad(|| -> Result<()> {
            for (name, mut dst) in weights {
                if let Some(src) = tensors.get(&name) {
                    dst.f_copy_(src)?;
                }
            }
            Ok(())
        })
    }

    /// Save the weights as one safetensors file (tensor names `module.layer.weight`).
    pub fn save_weights(&self, path: &Path) -> Result<()> {
        write_tensors(path, &self.named_weights())
    }

    /// Load weights saved by [`Networks::save_weights`].
    pub fn load_weights(&mut self, path: &Path) -> Result<()> {
        let tensors = read_tensors(path)?;
        self.load_named(&tensors, path)
    }

    /// Network input `[B, N, 7]` from raw rows `[B, N, 6]` and mask `[B, N]`.
    pub fn encode(&self, rows: &Tensor, mask: &Tensor) -> Tensor {
        encode_rows(rows, mask, &self.config.input)
    }

    /// Selection scores in [0, 1], `[B, N]`; filler rows get −1 so they are never preferred.
    pub fn scores(&self, rows: &Tensor, mask: &Tensor, train: bool) -> Tensor {
        let mask_f = mask.to_kind(Kind::Float);
        let s = self.selection.forward_t(&self.encode(rows, mask), train).sigmoid();
        &s * &mask_f + (mask_f - 1.0)
    }

    /// Each row's selection score averaged over the pair and its mirror image (`y → −y` in both scans), `[B, N]`,
    /// without gradients: two selection passes, whose mean is mirror-invariant. Filler rows get −1 as in
    /// [`Self::scores`].
    pub fn mirror_mean_scores(&self, rows: &Tensor, mask: &Tensor) -> Tensor {
        tch::no_grad(|| {
            (self.scores(rows, mask, false) + self.scores(&mirror_image(rows), mask, false)) * 0.5
        })
    }

    /// Top-k rows by score (`k = min(top_k, N)`): `(rows [B, k, 6], mask [B, k])`, without gradients.
    pub fn select_top_k(&self, rows: &Tensor, mask: &Tensor) -> (Tensor, Tensor) {
        let top = self.top_k(rows, mask);
        (top.rows, top.mask)
    }

    /// Top-k rows by score with their scores and indices, without gradients.
    pub fn top_k(&self, rows: &Tensor, mask: &Tensor) -> TopK {
        tch::no_grad(|| {
            top_k_of_scores(rows, mask, &self.scores(rows, mask, false), self.config.selection.top_k)
        })
    }

    /// With [`ModelConfig::geometry_prior`]: the geometric solve `T₀` of every pair of a top-k (`None` without).
    pub fn priors(&self, top: &TopK) -> Result<Option<Vec<Isometry3<f64>>>> {
        match &self.config.geometry_prior {
            Some(g) => geometry_priors(top, g).map(Some),
            None => Ok(None),
        }
    }

    /// The regressors' input rows for a top-k and its priors: the rows themselves, or `(T₀·p, q)`.
    pub fn regressor_rows(rows: &Tensor, priors: Option<&[Isometry3<f64>]>) -> Tensor {
        match priors {
            Some(p) => transform_prev(rows, p),
            None => rows.shallow_clone(),
        }
    }

    /// Rotation vector part and translation of the regressors for their input rows (already moved by the
    /// priors, see [`Networks::regressor_rows`]), in physical units. With
    /// [`ModelConfig::translation_after_rotation`] the translation module sees the rows turned by the predicted
    /// rotation (no gradient flows through that turn).
    pub fn regress(&self, input: &Tensor, mask: &Tensor, train: bool) -> Result<(Tensor, Tensor)> {
        let rotation_vec =
            self.rotation.forward_t(&self.encode(input, mask), train) * self.config.rotation.output_scale;
        let translation_m = self.regress_translation(input, mask, &rotation_vec, train)?;
        Ok((rotation_vec, translation_m))
    }

    /// The translation module's output (metres) for input rows, given the rotation module's output for them.
    pub fn regress_translation(
        &self,
        input: &Tensor,
        mask: &Tensor,
        rotation_vec: &Tensor,
        train: bool,
    ) -> Result<Tensor> {
        let x = if self.config.translation_after_rotation {
            let turns: Vec<Isometry3<f64>> = rotations_of(&rotation_vec.detach())?
                .into_iter()
                .map(|r| Isometry3::from_parts(Translation3::identity(), r))
                .collect();
            let turned = transform_prev(input, &turns);
            self.encode(&turned, mask)
        } else {
            self.encode(input, mask)
        };
        Ok(self.translation.forward_t(&x, train) * self.config.translation.output_scale)
    }

    /// Full inference on a batch: selection, top-k, the geometry prior if configured, rotation, translation (no
    /// gradients).
    pub fn predict_batch(&self, rows: &Tensor, mask: &Tensor) -> Result<BatchPrediction> {
        self.predict_top(&self.top_k(rows, mask))
    }

    /// The geometry prior (if configured) and the regressors on a top-k (no gradients): the second half of
    /// [`Self::predict_batch`].
    pub fn predict_top(&self, top: &TopK) -> Result<BatchPrediction> {
        tch::no_grad(|| {
            let prior = self.priors(top)?;
            let input = Self::regressor_rows(&top.rows, prior.as_deref());
            let (rotation_vec, translation_m) = self.regress(&input, &top.mask, false)?;
            Ok(BatchPrediction { rotation_vec, translation_m, prior })
        })
    }

    /// [`Self::predict_batch`] of `B` pairs and of their mirror images (`y → −y` in both scans) with one
    /// selection: each pair's top k is chosen on the pair itself, and the geometry prior and the regressors see
    /// it and its mirror image (a batch of `2B` top-k sets, the mirror images last). The selection runs once,
    /// so this costs little more than [`Self::predict_batch`] (the selection is most of the work). With
    /// `mirror_selection` the top k are chosen by each row's mean score in the pair and in its mirror image
    /// instead (two selection passes), which makes the whole prediction mirror-equivariant.
    pub fn predict_batch_and_mirror(
        &self,
        rows: &Tensor,
        mask: &Tensor,
        mirror_selection: bool,
    ) -> Result<BatchPrediction> {
        let top = if mirror_selection {
            tch::no_grad(|| {
                top_k_of_scores(rows, mask, &self.mirror_mean_scores(rows, mask), self.config.selection.top_k)
            })
        } else {
            self.top_k(rows, mask)
        };
        let both = tch::no_grad(|| TopK {
            rows: Tensor::cat(&[&top.rows, &mirror_image(&top.rows)], 0),
            mask: Tensor::cat(&[&top.mask, &top.mask], 0),
            scores: Tensor::cat(&[&top.scores, &top.scores], 0),
            index: Tensor::cat(&[&top.index, &top.index], 0),
        });
        self.predict_top(&both)
    }

    /// Motions (`next_from_prev`) from a batch prediction (`ΔT·T₀` with a geometry prior).
    pub fn motions(pred: &BatchPrediction) -> Result<Vec<Isometry3<f64>>> {
        let r = rotations_of(&pred.rotation_vec)?;
        let t = Vec::<f32>::try_from(&pred.translation_m.to_kind(Kind::Float).flatten(0, -1))?;
        let mut out: Vec<Isometry3<f64>> = r
            .iter()
            .zip(t.chunks_exact(3))
            .map(|(r, t)| Isometry3::from_parts(Translation3::new(t[0].into(), t[1].into(), t[2].into()), *r))
            .collect();
        if let Some(prior) = &pred.prior {
            for (m, p) in out.iter_mut().zip(prior) {
                *m *= p;
            }
        }
        Ok(out)
    }
}

/// Top-k rows of a batch by given scores `[B, N]` (filler rows scored −1 come last).
pub fn top_k_of_scores(rows: &Tensor, mask: &Tensor, scores: &Tensor, top_k: usize) -> TopK {
    let n = rows.size()[1];
    let k = (top_k as i64).min(n);
    let (top_scores, index) = scores.topk(k, 1, true, true);
    TopK {
        rows: rows.gather(1, &index.unsqueeze(-1).expand([-1, -1, 6], false), false),
        mask: mask.to_kind(Kind::Float).gather(1, &index, false),
        scores: top_scores,
        index,
    }
}

/// Rotations from quaternion vector parts `[B, 3]` (w ≥ 0 convention).
pub fn rotations_of(rotation_vec: &Tensor) -> Result<Vec<UnitQuaternion<f64>>> {
    let r = Vec::<f32>::try_from(&rotation_vec.to_kind(Kind::Float).flatten(0, -1))?;
    Ok(r.chunks_exact(3).map(|r| rotation_from_vector([r[0], r[1], r[2]].map(f64::from))).collect())
}

/// One rigid map per pair as the factors of the row-vector form `x' = x · Rᵀ + t` on points `[B, N, 3]`:
/// `Rᵀ` as `[B, 3, 3]` and `t` as `[B, 1, 3]` (f32).
pub(crate) fn row_vector_maps(maps: &[Isometry3<f64>]) -> (Tensor, Tensor) {
    let b = maps.len() as i64;
    let mut rt = Vec::with_capacity(maps.len() * 9);
    let mut tr = Vec::with_capacity(maps.len() * 3);
    for m in maps {
        let r = m.rotation.to_rotation_matrix();
        for i in 0..3 {
            for j in 0..3 {
                rt.push(r[(j, i)] as f32);
            }
        }
        tr.extend(m.translation.vector.iter().map(|&x| x as f32));
    }
    (Tensor::from_slice(&rt).view([b, 3, 3]), Tensor::from_slice(&tr).view([b, 1, 3]))
}

/// Move the frame-i points of rows `[B, N, 6]` by one rigid map per pair (`p ← T·p`, `q` unchanged).
pub fn transform_prev(rows: &Tensor, maps: &[Isometry3<f64>]) -> Tensor {
    let (rt, tr) = row_vector_maps(maps);
    let p = rows.narrow(2, 0, 3).bmm(&rt) + tr;
    Tensor::cat(&[p, rows.narrow(2, 3, 3)], 2)
}

/// The weighted, IRLS-reweighted Kabsch solve of every pair's real top-k rows, the scores as prior weights. A
/// pair the solve cannot handle (fewer than three usable rows, a degenerate configuration) gets the identity.
fn geometry_priors(top: &TopK, cfg: &GeometryPriorConfig) -> Result<Vec<Isometry3<f64>>> {
    let rows = Vec::<f32>::try_from(&top.rows.to_kind(Kind::Float).flatten(0, -1))?;
    let mask = Vec::<f32>::try_from(&top.mask.to_kind(Kind::Float).flatten(0, -1))?;
    let scores = Vec::<f32>::try_from(&top.scores.to_kind(Kind::Float).flatten(0, -1))?;
    let k = mask.len() / top.rows.size()[0].max(1) as usize;
    let mut out = Vec::with_capacity(top.rows.size()[0] as usize);
    let (mut mkps, mut weights) = (Vec::with_capacity(k), Vec::with_capacity(k));
    for (b, m) in mask.chunks_exact(k.max(1)).enumerate() {
        mkps.clear();
        weights.clear();
        for (i, &mi) in m.iter().enumerate() {
            let j = b * k + i;
            if mi > 0.5 {
                let r = &rows[j * 6..j * 6 + 6];
                mkps.push([r[0], r[1], r[2], r[3], r[4], r[5]]);
                weights.push(scores[j].max(1e-3));
            }
        }
        let solved = lodo_register::irls_kabsch(&mkps, Some(&weights), cfg.kernel_m, cfg.iterations);
        out.push(solved.map(|r| r.next_from_prev).unwrap_or_else(|_| Isometry3::identity()));
    }
    Ok(out)
}

/// Read every tensor of a safetensors file, with errors naming the file.
pub fn read_tensors(path: &Path) -> Result<HashMap<String, Tensor>> {
    if !path.is_file() {
        return Err(ModelError::checkpoint(path, "file not found"));
    }
    let list = Tensor::read_safetensors(path)
        .map_err(|e| ModelError::checkpoint(path, format!("not a readable safetensors file ({e})")))?;
    Ok(list.into_iter().collect())
}

/// Every f32 tensor of safetensors bytes (e.g. weights embedded in a binary); errors name `origin`.
pub fn tensors_from_bytes(bytes: &[u8], origin: &Path) -> Result<HashMap<String, Tensor>> {
    let st = safetensors::SafeTensors::deserialize(bytes)
        .map_err(|e| ModelError::checkpoint(origin, format!("not a readable safetensors file ({e})")))?;
    let mut out = HashMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(ModelError::checkpoint(
                origin,
                format!("{name}: dtype {:?}, expected f32", view.dtype()),
            ));
        }
        let size: Vec<i64> = view.shape().iter().map(|&x| x as i64).collect();
        out.insert(name, Tensor::f_from_data_size(view.data(), &size, Kind::Float)?);
    }
    Ok(out)
}

/// Write named tensors to a safetensors file atomically (temp name + rename).
pub fn write_tensors(path: &Path, tensors: &[(String, Tensor)]) -> Result<()> {
    let mut tmp_name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    tmp_name.push(".tmp.safetensors");
    let tmp = path.with_file_name(tmp_name);
    Tensor::write_safetensors(tensors, &tmp)?;
    std::fs::rename(&tmp, path).map_err(|e| ModelError::io(path, e))
}

/// MKP rows `[B, N, 6]` reflected through the LiDAR's x–z plane (`y → −y` in both scans): the rows of the same
/// pair in the mirrored world.
pub fn mirror_image(rows: &Tensor) -> Tensor {
    rows * Tensor::from_slice(&[1.0f32, -1.0, 1.0, 1.0, -1.0, 1.0]).view([1, 1, 6]).to_kind(rows.kind())
}
