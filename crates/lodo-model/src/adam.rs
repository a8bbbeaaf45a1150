//! Adam (Kingma & Ba) over a var store, with state that can be saved and restored, so a resumed run continues
//! bit-identically (tch's built-in optimiser state cannot be serialised).

use std::collections::HashMap;

use tch::{Tensor, nn};

use crate::Result;

/// Adam with β1 = 0.9, β2 = 0.999, ε = 1e-8 (the paper's TensorFlow defaults).
pub struct Adam {
    names: Vec<String>,
    params: Vec<Tensor>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Steps taken.
    pub step: i64,
    /// Learning rate.
    pub lr: f64,
}

impl Adam {
    /// An optimiser over every trainable variable of `vs`.
    pub fn new(vs: &nn::VarStore, lr: f64) -> Self {
        let mut vars: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let m = vars.iter().map(|(_, t)| t.zeros_like()).collect();
        let v = vars.iter().map(|(_, t)| t.zeros_like()).collect();
        let (names, params) = vars.into_iter().unzip();
        Self { names, params, m, v, step: 0, lr }
    }

    /// Zero the gradients of the parameters.
    pub fn zero_grad(&mut self) {
        for p in &mut self.params {
            p.zero_grad();
        }
    }

    /// One update from the current gradients (parameters without a gradient are left alone).
    pub fn step(&mut self) {
        const B1: f64 = 0.9;
        const B2: f64 = 0.999;
        const EPS: f64 = 1e-8;
        self.step += 1;
        let bc1 = 1.0 - B1.powi(self.step as i32);
        let bc2 = 1.0 - B2.powi(self.step as i32);
        let lr = self.lr;
        tch::no_grad(|| {
            for ((p, m), v) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m.g_mul_scalar_(B1).g_add_(&(&g * (1.0 - B1)));
                let _ = v.g_mul_scalar_(B2).g_add_(&(&g * &g * (1.0 - B2)));
                let denom = (&*v / bc2).sqrt() + EPS;
                let _ = p.g_sub_(&((&*m / bc1) / denom * lr));
            }
        });
    }

    /// The moment tensors, named `prefix.m.NAME` and `prefix.v.NAME`.
    pub fn state_tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        for (i, n) in self.names.iter().enumerate() {
            out.push((format!("{prefix}.m.{n}"), self.m[i].shallow_clone()));
            out.push((format!("{prefix}.v.{n}"), self.v[i].shallow_clone()));
        }
        out
    }

    /// Restore moments saved by [`Adam::state_tensors`] and the step count.
    pub fn load_state(
        &mut self,
        tensors: &HashMap<String, Tensor>,
        prefix: &str,
        step: i64,
        path: &std::path::Path,
    ) -> Result<()> {
        tch::no_grad(|| -> Result<()> {
            for (i, n) in self.names.iter().enumerate() {
                for (which, dst) in [("m", &mut self.m[i]), ("v", &mut self.v[i])] {
                    let key = format!("{prefix}.{which}.{n}");
                    let src = tensors.get(&key).ok_or_else(|| {
                        crate::ModelError::checkpoint(path, format!("optimiser tensor {key} missing"))
                    })?;
                    if src.size() != dst.size() {
                        return Err(crate::ModelError::checkpoint(path, format!("{key}: shape mismatch")));
                    }
                    dst.f_copy_(src)?;
                }
            }
            Ok(())
        })?;
        self.step = step;
        Ok(())
    }
}
