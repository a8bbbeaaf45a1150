//! Integration tests of the sensor's motion: the default car is byte-identical to the simulator before platforms
//! existed.

use std::path::Path;

use lodo_sim::corpus::WorldRecipe;
use lodo_sim::{Route, SensorModel, SimConfig, Style, StyleChoice, build_world_varied, simulate_sequence};

/// FNV-1a over every file of a dataset root (relative names and bytes, in name order).
fn digest_dir(root: &Path) -> u64 {
    let mut files = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("read_dir") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                files.push(p);
            }
        }
    }
    files.sort();
    let mut h = Fnv::default();
    for p in files {
        h.eat(p.strip_prefix(root).expect("prefix").to_string_lossy().as_bytes());
        h.eat(&std::fs::read(&p).expect("read"));
    }
    h.0
}

struct Fnv(u64);
impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}
impl Fnv {
    fn eat(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
}

fn sim_digest(cfg: &SimConfig, seq: u32) -> u64 {
    let dir = tempfile::tempdir().expect("tmp");
    simulate_sequence(cfg, dir.path(), seq, &mut |_, _| {}).expect("sim");
    digest_dir(dir.path())
}

/// The digests of small default sequences, recorded with the simulator of commit f8cc4c8 (2026-12-23, before the
/// platforms): the car must not change by a byte. Update them only for a deliberate change of the simulator's
/// output, and say so in the commit.
#[test]
fn the_default_car_is_byte_identical_to_before_the_platforms() {
    let small = |frames: usize, seed: u64, style: Style| {
        let mut c = SimConfig::new(frames, seed);
        c.sensor = SensorModel::load("vlp16").expect("vlp16").reduced(1, 4);
        c.style = StyleChoice::Fixed(style);
        c
    };
    let mut got = Vec::new();
    got.push(sim_digest(&small(4, 42, Style::Urban), 0));
    got.push(sim_digest(&small(4, 7, Style::Highway), 2));
    let mut skew = small(3, 5, Style::Suburban);
    skew.motion_skew = true;
    got.push(sim_digest(&skew, 1));
    let mut kitti = small(3, 9, Style::Suburban);
    kitti.route = Route::KittiLike;
    got.push(sim_digest(&kitti, 0));
    // Poses of long drives (no rendering): the default worlds and a corpus recipe's varied world.
    let sensor = SensorModel::hdl64e();
    for (k, style) in [Style::Urban, Style::Suburban, Style::Highway].into_iter().enumerate() {
        let r = WorldRecipe::new(2026, k as u32, &sensor);
        for variation in [lodo_sim::WorldVariation::default(), r.variation] {
            let world =
                build_world_varied(style, r.world_seed, 1200, 0.1, &r.sensor, &variation).expect("world");
            let (times, poses) = lodo_sim::sequence_poses(&world, 1200, 0.1);
            let mut h = Fnv::default();
            for (t, p) in times.iter().zip(&poses) {
                h.eat(&t.to_le_bytes());
                for v in p.to_homogeneous().iter() {
                    h.eat(&v.to_le_bytes());
                }
            }
            h.eat(&world.agents.len().to_le_bytes());
            h.eat(&world.static_primitives().to_le_bytes());
            got.push(h.0);
        }
    }
    let want: [u64; 10] = [
        0x50d21a427109de83,
        0xfd75a56ae5536259,
        0x8c8e891df6581986,
        0x70ea1e24da31a396,
        0x3fc93d7788c2bef7,
        0x9e3a50f746959e98,
        0xc46e8ca776b3c195,
        0x45c5247f86ed8f96,
        0x7188580815b79eee,
        0x1b62ff26692b3e06,
    ];
    assert_eq!(got, want, "{got:#x?}");
}
