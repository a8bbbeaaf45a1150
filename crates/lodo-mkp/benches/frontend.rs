//! Per-stage benchmarks of the front end on a real HDL-64E scan pair (kitti-mini 00, frames 0–1; skipped when
//! absent): projection, completion, equalization, ground segmentation, SIFT, window matching vs brute force, whole
//! frame.
//! `cargo bench -p lodo-mkp --bench frontend`

use criterion::{Criterion, criterion_group, criterion_main};
use lodo_depth::{Completed, DepthCompleter, DepthConfig, Equalizer};
use lodo_keypoints::{detect, match_brute_force, match_features};
use lodo_mkp::{FrameProcessor, FrontEndConfig, Preset, match_frames};
use lodo_range::RangeImage;

fn stages(c: &mut Criterion) {
    let Some(root) = lodo_kitti::testdata::kitti_mini_or_skip("frontend bench") else { return };
    let Ok(seq) = lodo_kitti::Sequence::open(&root, "00") else { return };
    let (Ok(s0), Ok(s1)) = (seq.scan(0), seq.scan(1)) else { return };
    lodo_keypoints::opencv_single_threaded();
    let cfg = FrontEndConfig::default();
    let mut img = RangeImage::new(cfg.range).expect("config");
    c.bench_function("project 64x1024", |b| b.iter(|| img.project(&s0.points).expect("project")));
    img.project(&s0.points).expect("project");
    let mut dc = DepthCompleter::new(DepthConfig::default()).expect("config");
    let mut done = Completed::default();
    c.bench_function("complete (EDT fill)", |b| b.iter(|| dc.complete(&img, &mut done).expect("fill")));
    let mut eq = Vec::new();
    let mut equalizer = Equalizer::new(cfg.hist_bins).expect("bins");
    c.bench_function("equalize 8-bit", |b| b.iter(|| equalizer.equalize(&done.range_m, &mut eq)));
    let ground_cfg = cfg.exclude_ground.segmentation().copied().unwrap_or_default();
    let mut ground = Vec::new();
    c.bench_function("ground segmentation", |b| {
        b.iter(|| lodo_range::segment_ground(&img, &s0.points, &ground_cfg, &mut ground).expect("ground"))
    });
    let mask: Vec<u8> = done.filled.iter().map(|&f| if f == 0 { 255 } else { 0 }).collect();
    for preset in [Preset::Default, Preset::Light] {
        let pc = FrontEndConfig::preset(preset);
        let mut g = c.benchmark_group(format!("{preset}"));
        g.sample_size(10);
        g.bench_function("sift", |b| b.iter(|| detect(&eq, 64, 1024, Some(&mask), &pc.sift).expect("sift")));
        let mut p = FrameProcessor::new(pc).expect("config");
        let f0 = p.process(&s0.points).expect("frame");
        let f1 = p.process(&s1.points).expect("frame");
        g.bench_function("match (window)", |b| {
            b.iter(|| match_features(&f0.features, &f1.features, &pc.matching).expect("match"))
        });
        g.bench_function("pair to MKPs", |b| b.iter(|| match_frames(&f0, &f1, &pc).expect("pair")));
        g.bench_function("whole frame", |b| b.iter(|| p.process(&s1.points).expect("frame")));
        if preset == Preset::Default {
            g.bench_function("match (brute force)", |b| {
                b.iter(|| match_brute_force(&f0.features, &f1.features, &pc.matching))
            });
        }
        g.finish();
    }
}

criterion_group!(benches, stages);
criterion_main!(benches);
