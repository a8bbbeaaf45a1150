//! The hybrid (SIFT MKPs + RANSAC as the guess of a short point-to-plane ICP) on a KITTI sequence through the
//! `lodo` facade, each pair compared with the ground truth:
//!
//! ```sh
//! cargo run --release -p lodo --example hybrid_kitti_mini [-- KITTI_DIR [SEQUENCE]]   # default: kitti-mini 04
//! ```

mod common;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    common::main(lodo::Method::Hybrid)
}
