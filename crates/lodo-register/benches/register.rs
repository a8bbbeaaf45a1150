//! Criterion benches: scan preparation and point-to-plane ICP on a real pair (kitti-mini), RANSAC on synthetic
//! MKPs with 70 % outliers.

use criterion::{Criterion, criterion_group, criterion_main};
use lodo_register::{IcpConfig, PrepareConfig, PreparedScan, RansacConfig, ransac, register};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{RngExt, SeedableRng};

fn bench_icp(c: &mut Criterion) {
    let Some(dir) = lodo_kitti::testdata::kitti_mini_or_skip("bench icp") else { return };
    let Ok(seq) = lodo_kitti::Sequence::open(&dir, "04") else { return };
    let (Ok(s0), Ok(s1)) = (seq.scan(0), seq.scan(1)) else { return };
    let Some(gt) = seq.lidar_poses().map(|p| lodo_kitti::next_from_prev(&p)) else { return };
    let cfg = PrepareConfig::default();
    c.bench_function("prepare scan (KITTI 04/000000)", |b| b.iter(|| PreparedScan::new(s0.xyz(), &cfg)));
    let (Ok(a), Ok(p1)) = (PreparedScan::new(s0.xyz(), &cfg), PreparedScan::new(s1.xyz(), &cfg)) else {
        return;
    };
    let guess = Isometry3::translation(0.2, -0.1, 0.0) * gt[0];
    let icp = IcpConfig { max_correspondence_m: 0.6, kernel_m: 0.2, ..IcpConfig::default() };
    c.bench_function("po2pl ICP (KITTI 04 pair, 20 cm off)", |b| b.iter(|| register(&a, &p1, &guess, &icp)));
}

fn bench_ransac(c: &mut Criterion) {
    let truth = Isometry3::new(Vector3::new(1.0, 0.1, 0.0), Vector3::new(0.0, 0.0, 0.05));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let rows: Vec<[f32; 6]> = (0..1000)
        .map(|i| {
            let p = Point3::new(
                rng.random_range(-30.0..30.0),
                rng.random_range(-30.0..30.0),
                rng.random_range(-2.0..3.0),
            );
            let q = if i % 10 < 7 {
                Point3::new(
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-2.0..3.0),
                )
            } else {
                truth * p
            };
            [p.x as f32, p.y as f32, p.z as f32, q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    let cfg = RansacConfig::default();
    c.bench_function("RANSAC 1000 MKPs, 70% outliers", |b| b.iter(|| ransac(&rows, None, &cfg)));
}

criterion_group!(benches, bench_icp, bench_ransac);
criterion_main!(benches);
