//! Inference latency of the three networks per scan pair (one core) and training throughput (pairs/s).
//!
//! `cargo bench -p lodo-model` (with `eval "$(cargo xtask env)"`).

use criterion::{Criterion, criterion_group, criterion_main};
use lodo_model::data::{SyntheticSpec, synthetic_sequence};
use lodo_model::model::Networks;
use lodo_model::train::{Silent, TrainData, train};
use lodo_model::{LodoConfig, LodoNet};
use tch::Tensor;

fn inference(c: &mut Criterion) {
    tch::set_num_threads(1);
    // `fast` carries lodo's choices (the geometry prior's IRLS Kabsch solve included); `fast-no-prior` is the
    // same widths with the paper's plain regressors.
    for preset in ["fast", "paper", "fast-no-prior"] {
        let mut config = LodoConfig::preset(preset.trim_end_matches("-no-prior")).expect("preset");
        if preset.ends_with("-no-prior") {
            config.model.geometry_prior = None;
            config.model.translation_after_rotation = false;
        }
        tch::manual_seed(1);
        let nets = Networks::new(&config.model);
        let seq = synthetic_sequence(&SyntheticSpec { pairs: 1, rows: 1000, ..Default::default() });
        let rows = Tensor::from_slice(&seq.mkps).view([1, 1000, 6]);
        let mask = Tensor::from_slice(&seq.mask).view([1, 1000]).to_kind(tch::Kind::Float);
        c.bench_function(&format!("infer_pair_1000_mkps_{preset}_1thread"), |b| {
            b.iter(|| nets.predict_batch(&rows, &mask))
        });
    }
    // The whole `LodoNet::predict` of `lodo odometry --method lodonet` (input checks, motion out), plain and
    // averaged over the pair and its mirror image (the default with a mirror-trained model: a batch of two), and
    // with the selection averaged too (`--mirror-selection`: a second selection pass).
    tch::manual_seed(1);
    let config = LodoConfig::fast();
    let mut model = LodoNet::from_networks(Networks::new(&config.model), config);
    let seq = synthetic_sequence(&SyntheticSpec { pairs: 1, rows: 1000, ..Default::default() });
    let rows: Vec<[f32; 6]> = seq.mkps.chunks_exact(6).map(|r| r.try_into().expect("6 values")).collect();
    for (mirror, selection) in [(false, false), (true, false), (true, true)] {
        model.set_mirror_average(mirror);
        model.set_mirror_selection(selection);
        let name = match (mirror, selection) {
            (false, _) => "plain",
            (true, false) => "mirror_average",
            (true, true) => "mirror_average_and_selection",
        };
        c.bench_function(&format!("lodonet_predict_1000_mkps_fast_{name}_1thread"), |b| {
            b.iter(|| model.predict(&rows, None).expect("predict"))
        });
    }
}

fn training(c: &mut Criterion) {
    let mut group = c.benchmark_group("train_epoch");
    group.sample_size(10);
    let config = {
        let mut c = LodoConfig::fast();
        c.train.epochs = 1;
        c.train.max_minutes = None;
        c
    };
    let pairs = 64;
    let train_seq = synthetic_sequence(&SyntheticSpec { pairs, rows: 1000, seed: 1, ..Default::default() });
    let val_seq = synthetic_sequence(&SyntheticSpec { pairs: 8, rows: 1000, seed: 2, ..Default::default() });
    group.throughput(criterion::Throughput::Elements(pairs as u64));
    group.bench_function("fast_preset_64_pairs_of_1000_mkps_2threads", |b| {
        b.iter(|| {
            let dir = tempfile::tempdir().expect("tempdir");
            let data =
                TrainData { train: std::slice::from_ref(&train_seq), val: std::slice::from_ref(&val_seq) };
            train(dir.path(), &data, &config, &mut Silent).expect("train")
        })
    });
    group.finish();
}

criterion_group!(benches, inference, training);
criterion_main!(benches);
