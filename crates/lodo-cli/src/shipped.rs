//! The LodoNet model shipped in the repository (`models/lodonet-sim`, made by `cargo xtask pretrain --install`),
//! embedded in the binary so that `lodo odometry --method lodonet` works on a fresh machine without training and
//! without knowing where the repository is. Its model card (`models/lodonet-sim/MODEL_CARD.md`) says how it was
//! trained and what it measures.

use std::path::Path;

/// Where the shipped model lives in the repository.
pub const DIR: &str = "models/lodonet-sim";
const CONFIG: &str = include_str!("../../../models/lodonet-sim/config.json");
const WEIGHTS: &[u8] = include_bytes!("../../../models/lodonet-sim/best.safetensors");

/// The shipped model.
pub fn load() -> lodo_model::Result<lodo_model::LodoNet> {
    lodo_model::LodoNet::from_bytes(CONFIG, WEIGHTS, Path::new("models/lodonet-sim (embedded in lodo)"))
}
