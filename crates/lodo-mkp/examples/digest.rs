//! Bit-exact digests of every front-end stage on the kitti-mini frames, to check that a speed change leaves the
//! outputs identical: `cargo run --release -p lodo-mkp --example digest -- [preset]` prints one hash per stage
//! (range image, completion, equalized image, ground labels, keypoints + descriptors, MKPs) over all frames.
//! Compare the output before and after a change; any difference names the first stage that changed.
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};

use lodo_kitti::Sequence;
use lodo_mkp::{FrameProcessor, FrontEndConfig, Preset, match_frames};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let preset: Preset = std::env::args().nth(1).unwrap_or_else(|| "default".into()).parse()?;
    let cfg = FrontEndConfig::preset(preset);
    let root = lodo_kitti::testdata::kitti_mini_dir().ok_or("kitti-mini not found")?;
    let mut proc = FrameProcessor::new(cfg)?;
    let names = ["range", "complete", "equalized", "ground", "features", "mkps"];
    let mut h: Vec<DefaultHasher> = names.iter().map(|_| DefaultHasher::new()).collect();
    for id in ["00", "04"] {
        let seq = Sequence::open(&root, id)?;
        let mut prev = None;
        for i in 0..seq.len() {
            let scan = seq.scan(i)?;
            let f = proc.process(&scan.points)?;
            let img = proc.range_image();
            img.range_m.iter().for_each(|x| x.to_bits().hash(&mut h[0]));
            img.index.hash(&mut h[0]);
            f.project.n_occluded.hash(&mut h[0]);
            f.project.n_out_of_fov.hash(&mut h[0]);
            f.project.n_out_of_range.hash(&mut h[0]);
            let c = proc.completed();
            c.range_m.iter().for_each(|x| x.to_bits().hash(&mut h[1]));
            c.filled.hash(&mut h[1]);
            c.source_pixel.hash(&mut h[1]);
            proc.equalized().hash(&mut h[2]);
            proc.ground().hash(&mut h[3]);
            f.n_ground_pixels.hash(&mut h[3]);
            for k in &f.features.keypoints {
                [k.x, k.y, k.size, k.angle, k.response].iter().for_each(|x| x.to_bits().hash(&mut h[4]));
            }
            f.features.descriptors.hash(&mut h[4]);
            f.keypoint_point.hash(&mut h[4]);
            f.keypoint_ground.hash(&mut h[4]);
            if let Some(p) = &prev {
                let r = match_frames(p, &f, &cfg)?;
                r.stats.matches.hash(&mut h[5]);
                r.stats.real_mkps.hash(&mut h[5]);
                if let Some(m) = r.mkps() {
                    m.rows.iter().flatten().for_each(|x| x.to_bits().hash(&mut h[5]));
                    for inf in &m.info {
                        (
                            inf.point_prev,
                            inf.point_next,
                            inf.descriptor_distance.to_bits(),
                            inf.ratio.to_bits(),
                        )
                            .hash(&mut h[5]);
                    }
                }
            }
            prev = Some(f);
        }
    }
    for (n, hh) in names.iter().zip(&h) {
        println!("{n:10} {:016x}", hh.finish());
    }
    Ok(())
}
