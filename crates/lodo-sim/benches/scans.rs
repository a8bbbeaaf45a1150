//! Ray-casting throughput: full HDL-64E sweeps per second in each world style (criterion reports elements/s =
//! scans/s). Run: `cargo bench -p lodo-sim --bench scans`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use lodo_sim::{RenderBuffers, RenderedScan, SensorModel, Style, SweepOptions, build_world, render_scan};

fn bench_scans(c: &mut Criterion) {
    let sensor = SensorModel::hdl64e();
    let mut group = c.benchmark_group("hdl64e_scan");
    group.throughput(Throughput::Elements(1));
    group.sample_size(20);
    for style in [Style::Urban, Style::Suburban, Style::Highway] {
        let frames = 300;
        let world = match build_world(style, 7, frames, 0.1, &sensor) {
            Ok(w) => w,
            Err(e) => panic!("world: {e}"),
        };
        let mut buf = RenderBuffers::default();
        let mut scan = RenderedScan::default();
        let mut frame = 0u64;
        group.bench_function(style.name(), |b| {
            b.iter(|| {
                // Walk through the sequence so the bench sees many places, not one.
                let t = (frame % frames as u64) as f64 * 0.1;
                let opts = SweepOptions { t_ref_s: t, motion_skew: true, noise_seed: 1, frame };
                render_scan(&world, &sensor, &opts, &mut buf, &mut scan);
                frame += 37;
                scan.points.len()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_scans);
criterion_main!(benches);
