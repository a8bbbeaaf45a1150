//! The three networks together: construction, top-k selection, prediction, checkpoints.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Isometry3, Translation3};
use tch::{Device, Kind, Tensor, nn, nn::ModuleT};

use crate::config::ModelConfig;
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
    /// Quaternion vector parts `[B, 3]` (w ≥ 0 convention).
    pub rotation_vec: Tensor,
    /// Translations `[B, 3]` in metres.
    pub translation_m: Tensor,
}

impl Networks {
    /// Fresh networks with random weights (seeded by the caller via `tch::manual_seed`).
    pub fn new(config: &ModelConfig) -> Self {
        let (selection_vs, rotation_vs, translation_vs) =
            (nn::VarStore::new(Device::Cpu), nn::VarStore::new(Device::Cpu), nn::VarStore::new(Device::Cpu));
        let selection = SelectionNet::new(&selection_vs.root(), &config.selection);
        let rotation = RegressorNet::new(&rotation_vs.root(), &config.rotation);
        let translation = RegressorNet::new(&translation_vs.root(), &config.translation);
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

    /// Top-k rows by score (`k = min(top_k, N)`): `(rows [B, k, 6], mask [B, k])`, without gradients.
    pub fn select_top_k(&self, rows: &Tensor, mask: &Tensor) -> (Tensor, Tensor) {
        tch::no_grad(|| {
            let n = rows.size()[1];
            let k = (self.config.selection.top_k as i64).min(n);
            let scores = self.scores(rows, mask, false);
            let (_, idx) = scores.topk(k, 1, true, true);
            let sel = rows.gather(1, &idx.unsqueeze(-1).expand([-1, -1, 6], false), false);
            let sel_mask = mask.to_kind(Kind::Float).gather(1, &idx, false);
            (sel, sel_mask)
        })
    }

    /// Rotation vector part and translation for already selected rows, in physical units.
    pub fn regress(&self, sel: &Tensor, sel_mask: &Tensor, train: bool) -> BatchPrediction {
        let x = self.encode(sel, sel_mask);
        BatchPrediction {
            rotation_vec: self.rotation.forward_t(&x, train) * self.config.rotation.output_scale,
            translation_m: self.translation.forward_t(&x, train) * self.config.translation.output_scale,
        }
    }

    /// Full inference on a batch: selection, top-k, rotation, translation (no gradients).
    pub fn predict_batch(&self, rows: &Tensor, mask: &Tensor) -> BatchPrediction {
        tch::no_grad(|| {
            let (sel, sel_mask) = self.select_top_k(rows, mask);
            self.regress(&sel, &sel_mask, false)
        })
    }

    /// Motions (`next_from_prev`) from a batch prediction.
    pub fn motions(pred: &BatchPrediction) -> Result<Vec<Isometry3<f64>>> {
        let r = Vec::<f32>::try_from(&pred.rotation_vec.to_kind(Kind::Float).flatten(0, -1))?;
        let t = Vec::<f32>::try_from(&pred.translation_m.to_kind(Kind::Float).flatten(0, -1))?;
        Ok(r.chunks_exact(3)
            .zip(t.chunks_exact(3))
            .map(|(r, t)| {
                let rot = rotation_from_vector([r[0], r[1], r[2]].map(f64::from));
                Isometry3::from_parts(Translation3::new(t[0].into(), t[1].into(), t[2].into()), rot)
            })
            .collect())
    }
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
