//! How fast a real HDL-64E scan is read (it should run at disk speed: the file is in the page cache here).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use lodo_kitti::{Scan, Sequence, testdata::kitti_mini_or_skip};

fn bench(c: &mut Criterion) {
    let Some(root) = kitti_mini_or_skip("read_scan bench") else { return };
    let Ok(seq) = Sequence::open(&root, "00") else { return };
    let Ok(path) = seq.scan_path(0) else { return };
    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let mut group = c.benchmark_group("kitti");
    group.throughput(Throughput::Bytes(bytes));
    let mut scan = Scan::default();
    group.bench_function("read_scan_into", |b| b.iter(|| seq.scan_into(0, &mut scan)));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
