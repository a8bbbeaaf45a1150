//! The hybrid (point-to-plane ICP, SIFT MKPs + RANSAC as a second guess where ICP is doubtful) on a KITTI
//! sequence through the `lodo` facade, each pair compared with the ground truth:
//!
//! ```sh
//! cargo run --release -p lodo --example hybrid_kitti_mini [-- KITTI_DIR [SEQUENCE]]   # default: kitti-mini 04
//! ```

mod common;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    common::main(lodo::Method::Hybrid)
}
