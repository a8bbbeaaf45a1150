//! Property-based tests: random truncation or byte corruption of real fixtures never panics any reader (every
//! outcome is a cloud or a typed error).

mod common;

use std::path::Path;

use common::{XYZI, fixtures, point_cloud2_cdr, xyzi};
use lodo_pointcloud::{Bag, decode_point_cloud2, parse_pcd, parse_ply};
use proptest::prelude::*;

fn fixture(rel: &str) -> Vec<u8> {
    std::fs::read(fixtures().join(rel)).expect(rel)
}

/// A mutation of `bytes`: cut at `cut` (fraction) and overwrite `flips` bytes, positions as fractions.
fn mutate(bytes: &[u8], cut: Option<f64>, flips: &[(f64, u8)]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    if let Some(c) = cut {
        b.truncate((c * b.len() as f64) as usize);
    }
    for &(at, v) in flips {
        if !b.is_empty() {
            let k = ((at * b.len() as f64) as usize).min(b.len() - 1);
            b[k] = v;
        }
    }
    b
}

/// Mutations concentrated in the first 600 bytes (headers) as well as anywhere.
fn mutation() -> impl Strategy<Value = (Option<f64>, Vec<(f64, u8)>, bool)> {
    (
        proptest::option::of(0.0..1.0f64),
        proptest::collection::vec((0.0..1.0f64, any::<u8>()), 0..6),
        any::<bool>(),
    )
}

fn apply(bytes: &[u8], (cut, flips, header): &(Option<f64>, Vec<(f64, u8)>, bool)) -> Vec<u8> {
    if *header {
        let h = bytes.len().min(600);
        let mut head = mutate(&bytes[..h], None, flips);
        head.extend_from_slice(&bytes[h..]);
        mutate(&head, *cut, &[])
    } else {
        mutate(bytes, *cut, flips)
    }
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(48)
}

proptest! {
    // 48 cases each by default (fast); PROPTEST_CASES=N for a longer hunt.
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn pcd_never_panics(m in mutation(), which in 0usize..3) {
        let rel = ["pcd-ascii/000000.pcd", "pcd-binary/000000.pcd", "pcd-binary-compressed/000000.pcd"][which];
        let _ = parse_pcd(&apply(&fixture(rel), &m), Path::new(rel));
    }

    #[test]
    fn ply_never_panics(m in mutation(), ascii in any::<bool>()) {
        let rel = if ascii { "ply-ascii/000000.ply" } else { "ply-binary/000000.ply" };
        let _ = parse_ply(&apply(&fixture(rel), &m), Path::new(rel));
    }

    #[test]
    fn mcap_never_panics(m in mutation()) {
        let bytes = apply(&fixture("bag/points.mcap"), &m);
        if let Ok(bag) = Bag::from_bytes(&bytes, Path::new("points.mcap"), None) {
            for i in 0..bag.len() {
                let _ = bag.read(i);
            }
        }
    }

    #[test]
    fn point_cloud2_never_panics(m in mutation(), n in 0usize..4) {
        let points: Vec<Vec<u8>> = (0..n).map(|i| xyzi([i as f32, 1.0, 2.0, 0.5])).collect();
        let cdr = point_cloud2_cdr((1, 2), &XYZI, 16, &points);
        let _ = decode_point_cloud2(&apply(&cdr, &m), Path::new("b.mcap"), "/p", 0);
    }
}
