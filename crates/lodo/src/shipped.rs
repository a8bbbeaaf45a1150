//! The LodoNet model shipped with this crate (`models/lodonet-sim` in its package, `crates/lodo/models/lodonet-sim`
//! in the repository; made by `cargo xtask pretrain --install`), embedded so that [`crate::Method::Lodonet`] and
//! [`crate::Method::LodonetKabsch`] work without training and without knowing where the repository is
//! ([`crate::ModelSource::Shipped`], the default). Its model card (`models/lodonet-sim/MODEL_CARD.md`) says how it
//! was trained and what it measures: simulated HDL-64E data only.

use std::path::Path;

/// Where the shipped model lives in the repository.
pub const DIR: &str = "crates/lodo/models/lodonet-sim";
const CONFIG: &str = include_str!("../models/lodonet-sim/config.json");
const WEIGHTS: &[u8] = include_bytes!("../models/lodonet-sim/best.safetensors");

/// How the embedded files are named in errors.
const ORIGIN: &str = "crates/lodo/models/lodonet-sim (embedded in lodo)";

/// The shipped model.
pub fn load() -> lodo_model::Result<lodo_model::LodoNet> {
    lodo_model::LodoNet::from_bytes(CONFIG, WEIGHTS, Path::new(ORIGIN))
}

/// The shipped model's configuration, without building its networks.
pub fn config() -> lodo_model::Result<lodo_model::LodoConfig> {
    Ok(lodo_model::LodoNet::run_config_from_json(CONFIG, Path::new(ORIGIN))?.config)
}
