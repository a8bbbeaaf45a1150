//! Stop-gap MKP dataset writer until `lodo preprocess` lands: runs the lodo-mkp front end (default config) over a
//! KITTI-layout sequence with ground truth and writes `OUT/SEQ.safetensors` via `lodo_mkp::SequenceDataset`.
//!
//! `cargo run --release -p lodo-model --example make_mkp_dataset -- ROOT SEQ OUT [MAX_FRAMES]`

use std::path::PathBuf;
use std::time::Instant;

use lodo_kitti::{Scan, Sequence, next_from_prev};
use lodo_mkp::{FrontEnd, FrontEndConfig, SequenceDataset};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        return Err("usage: make_mkp_dataset ROOT SEQ OUT [MAX_FRAMES]".into());
    }
    let (root, id, out) = (PathBuf::from(&args[0]), &args[1], PathBuf::from(&args[2]));
    let seq = Sequence::open(&root, id)?;
    let frames = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(seq.len()).min(seq.len());
    let poses = seq.lidar_poses().ok_or("sequence has no ground-truth poses")?;
    let gt = next_from_prev(&poses[..frames]);
    let config = FrontEndConfig::default();
    let mut fe = FrontEnd::new(config)?;
    let mut ds = SequenceDataset::new(config.rows_per_pair, true);
    let mut scan = Scan::default();
    let t0 = Instant::now();
    for i in 0..frames {
        seq.scan_into(i, &mut scan)?;
        if let Some(pair) = fe.push(&scan.points)? {
            ds.push(&pair, Some(&gt[i - 1]))?;
        }
        if i % 50 == 0 {
            eprintln!(
                "{id}: frame {i}/{frames} ({:.1} frames/s)",
                (i + 1) as f64 / t0.elapsed().as_secs_f64()
            );
        }
    }
    std::fs::create_dir_all(&out)?;
    ds.metadata.insert("sequence".into(), id.clone());
    ds.write(&out.join(format!("{id}.safetensors")))?;
    eprintln!("{id}: {} pairs written in {:.0} s", ds.n_pairs(), t0.elapsed().as_secs_f64());
    Ok(())
}
