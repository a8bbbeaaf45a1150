//! The three networks, as `nn::ModuleT` structs.
//!
//! Input of every network: `[B, N, 7]` = the 6 encoded MKP numbers ([`encode_rows`]) and the mask (1 = real row,
//! 0 = filler) as the last channel. Filler rows never count: their features are zeroed before the max-pool (all
//! encoder features are ReLU outputs ≥ 0, so a zeroed row never wins the max), and the selection loss ignores them.

use tch::{Kind, Tensor, nn, nn::Module};

use crate::config::{InputConfig, PointNetWidths, Pooling, RegressorConfig, SelectionConfig};

/// Turn raw rows `[B, N, 6]` (f32, metres) and a mask `[B, N]` (any numeric kind) into network input
/// `[B, N, 7]` per [`InputConfig`].
pub fn encode_rows(rows: &Tensor, mask: &Tensor, input: &InputConfig) -> Tensor {
    let p = rows.narrow(2, 0, 3);
    let q = rows.narrow(2, 3, 3);
    let mask = mask.to_kind(Kind::Float).unsqueeze(-1);
    let second = if input.use_difference { (&q - &p) / input.diff_scale_m } else { q / input.point_scale_m };
    let first = p / input.point_scale_m;
    Tensor::cat(&[first * &mask, second * &mask, mask.shallow_clone()], 2)
}

fn split(xs: &Tensor) -> (Tensor, Tensor) {
    (xs.narrow(2, 0, 6), xs.narrow(2, 6, 1))
}

/// Global feature `[B, C]` (or `[B, 2C]` for max+mean) of the last encoder layer over real rows.
fn pool(last: &Tensor, mask: &Tensor, pooling: Pooling) -> Tensor {
    let max = last.amax([1i64].as_slice(), false);
    match pooling {
        Pooling::Max => max,
        Pooling::MaxMean => {
            let n = mask.sum_dim_intlist([1i64].as_slice(), false, Kind::Float).clamp_min(1.0);
            let mean = last.sum_dim_intlist([1i64].as_slice(), false, Kind::Float) / n;
            Tensor::cat(&[max, mean], 1)
        }
    }
}

fn pooled_width(w: &PointNetWidths) -> i64 {
    let last = w.encoder[w.encoder.len() - 1];
    match w.pooling {
        Pooling::Max => last,
        Pooling::MaxMean => 2 * last,
    }
}

fn mlp(path: &nn::Path, name: &str, input: i64, widths: &[i64]) -> Vec<nn::Linear> {
    let mut c = input;
    widths
        .iter()
        .enumerate()
        .map(|(i, &w)| {
            let l = nn::linear(path / format!("{name}{i}"), c, w, Default::default());
            c = w;
            l
        })
        .collect()
}

/// Shared per-MKP layers; returns every layer's output (ReLU'd, filler rows zeroed).
#[derive(Debug)]
struct Encoder {
    layers: Vec<nn::Linear>,
}

impl Encoder {
    fn forward(&self, x: &Tensor, mask: &Tensor) -> Vec<Tensor> {
        let mut h = x.shallow_clone();
        let mut out = Vec::with_capacity(self.layers.len());
        for l in &self.layers {
            h = l.forward(&h).relu() * mask;
            out.push(h.shallow_clone());
        }
        out
    }
}

/// MKP selection module: PointNet segmentation without T-Net. `forward_t` gives per-MKP logits `[B, N]`;
/// `sigmoid` of them is the score in [0, 1].
#[derive(Debug)]
pub struct SelectionNet {
    encoder: Encoder,
    local_layer: usize,
    /// First head layer, split: `W · [local, global] = W_l · local + W_g · global`, so the global part is
    /// computed once per pair instead of once per MKP (same function as the concatenation, fewer FLOPs).
    head_local: nn::Linear,
    head_global: nn::Linear,
    head: Vec<nn::Linear>,
    out: nn::Linear,
    dropout: f64,
    pooling: Pooling,
}

impl SelectionNet {
    /// Build under `path` with the given widths.
    pub fn new(path: &nn::Path, cfg: &SelectionConfig) -> Self {
        let w = &cfg.widths;
        let local_w = w.encoder[cfg.local_layer];
        let global_w = pooled_width(w);
        let h0 = w.head.first().copied().unwrap_or(1);
        let head_local = nn::linear(path / "head_local", local_w, h0, Default::default());
        let head_global = nn::linear(
            path / "head_global",
            global_w,
            h0,
            nn::LinearConfig { bias: false, ..Default::default() },
        );
        let head = mlp(path, "head", h0, w.head.get(1..).unwrap_or(&[]));
        let last = w.head.last().copied().unwrap_or(h0);
        Self {
            encoder: Encoder { layers: mlp(path, "enc", 6, &w.encoder) },
            local_layer: cfg.local_layer,
            head_local,
            head_global,
            head,
            out: nn::linear(path / "out", last, 1, Default::default()),
            dropout: w.dropout,
            pooling: w.pooling,
        }
    }
}

impl nn::ModuleT for SelectionNet {
    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        let (x, mask) = split(xs);
        let feats = self.encoder.forward(&x, &mask);
        let local = &feats[self.local_layer];
        let global = pool(&feats[feats.len() - 1], &mask, self.pooling);
        let mut z = (self.head_local.forward(local) + self.head_global.forward(&global).unsqueeze(1)).relu();
        for l in &self.head {
            z = l.forward(&z).relu();
        }
        self.out.forward(&z.dropout(self.dropout, train)).squeeze_dim(-1)
    }
}

/// Rotation or translation module: PointNet classification structure turned regressor, no T-Net. `forward_t`
/// gives `[B, 3]` in normalised units (multiply by [`RegressorConfig::output_scale`] for physical units).
#[derive(Debug)]
pub struct RegressorNet {
    encoder: Encoder,
    head: Vec<nn::Linear>,
    out: nn::Linear,
    dropout: f64,
    pooling: Pooling,
}

impl RegressorNet {
    /// Build under `path` with the given widths.
    pub fn new(path: &nn::Path, cfg: &RegressorConfig) -> Self {
        Self::with_widths(path, &cfg.widths)
    }
    /// Set the output layer's weights and bias to zero, so the module starts by predicting 0 (the identity
    /// correction of a geometry prior); the gradients of the output layer are not zero, so it still learns.
    pub fn zero_output(&mut self) {
        tch::no_grad(|| {
            let _ = self.out.ws.zero_();
            if let Some(b) = &mut self.out.bs {
                let _ = b.zero_();
            }
        });
    }

    fn with_widths(path: &nn::Path, w: &PointNetWidths) -> Self {
        let global_w = pooled_width(w);
        let head = mlp(path, "head", global_w, &w.head);
        let last = w.head.last().copied().unwrap_or(global_w);
        Self {
            encoder: Encoder { layers: mlp(path, "enc", 6, &w.encoder) },
            head,
            out: nn::linear(path / "out", last, 3, Default::default()),
            dropout: w.dropout,
            pooling: w.pooling,
        }
    }
}

impl nn::ModuleT for RegressorNet {
    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        let (x, mask) = split(xs);
        let feats = self.encoder.forward(&x, &mask);
        let mut z = pool(&feats[feats.len() - 1], &mask, self.pooling);
        for l in &self.head {
            z = l.forward(&z).relu();
        }
        self.out.forward(&z.dropout(self.dropout, train))
    }
}
