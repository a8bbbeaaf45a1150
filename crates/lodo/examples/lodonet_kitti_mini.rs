//! LodoNet (SIFT MKPs + the selection, rotation and translation networks) with the model embedded in `lodo`
//! (trained on simulated data only) on a KITTI sequence through the facade, each pair compared with the ground
//! truth:
//!
//! ```sh
//! cargo run --release -p lodo --example lodonet_kitti_mini [-- KITTI_DIR [SEQUENCE]]  # default: kitti-mini 04
//! ```

mod common;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    common::main(lodo::Method::Lodonet)
}
