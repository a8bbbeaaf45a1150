//! Integration tests of the sensor's motion: the default car is byte-identical to the simulator before platforms
//! existed; every platform stays within its bounds, on the road, and reaches its large-motion regime; scan rates
//! and frame drops keep true times.

use std::path::Path;

use lodo_kitti::Sequence;
use lodo_sim::corpus::WorldRecipe;
use lodo_sim::geom::Ray;
use lodo_sim::material::class;
use lodo_sim::{
    FrameDrops, Platform, Route, SensorModel, SimConfig, SimError, Style, StyleChoice, World, WorldVariation,
    build_world_varied, simulate_sequence,
};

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

/// Per-scan motion of a drive, from its world poses at the scan times.
#[derive(Debug, Default)]
struct MotionFigures {
    max_step_m: f64,
    mean_step_m: f64,
    max_yaw_rate_deg_s: f64,
    mean_yaw_rate_deg_s: f64,
    max_roll_deg: f64,
    max_pitch_deg: f64,
    /// Lowest and highest sensor height above the terrain, metres.
    height_m: (f64, f64),
    /// Scans whose ground (straight below the sensor) is not road, or with static geometry within 0.4 m around
    /// the sensor.
    off_road: usize,
}

fn motion_figures(world: &World, frames: usize, period_s: f64) -> MotionFigures {
    let poses: Vec<_> = (0..frames).map(|k| world.world_from_lidar(k as f64 * period_s)).collect();
    let mut f = MotionFigures { height_m: (f64::INFINITY, 0.0), ..MotionFigures::default() };
    for w in poses.windows(2) {
        let step = (w[1].translation.vector - w[0].translation.vector).norm();
        let yaw = |p: &nalgebra::Isometry3<f64>| {
            let r = p.rotation.to_rotation_matrix();
            r[(1, 0)].atan2(r[(0, 0)])
        };
        let dyaw = (yaw(&w[1]) - yaw(&w[0]) + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        let rate = dyaw.abs().to_degrees() / period_s;
        f.max_step_m = f.max_step_m.max(step);
        f.mean_step_m += step / (frames - 1) as f64;
        f.max_yaw_rate_deg_s = f.max_yaw_rate_deg_s.max(rate);
        f.mean_yaw_rate_deg_s += rate / (frames - 1) as f64;
    }
    for p in &poses {
        let (roll, pitch, _) = p.rotation.euler_angles();
        f.max_roll_deg = f.max_roll_deg.max(roll.abs().to_degrees());
        f.max_pitch_deg = f.max_pitch_deg.max(pitch.abs().to_degrees());
        let o = p.translation.vector;
        let h = o.z - world.terrain.h(o.x, o.y);
        f.height_m = (f.height_m.0.min(h), f.height_m.1.max(h));
        let origin = [o.x, o.y, o.z];
        let down = world.bvh.nearest(&Ray { origin, dir: [0.0, 0.0, -1.0], key: 1 }, 10.0);
        let on_road = down.is_some_and(|d| (d.prim.label & 0xFFFF) as u16 == class::ROAD && d.hit.t > 1.0);
        let clear = (0..8).all(|k| {
            let a = k as f64 * std::f64::consts::FRAC_PI_4;
            world.bvh.nearest(&Ray { origin, dir: [a.cos(), a.sin(), 0.0], key: 2 }, 0.4).is_none()
        });
        if !(on_road && clear) {
            f.off_road += 1;
        }
    }
    f
}

fn platform_world(platform: Platform, style: Style, seed: u64, frames: usize, period_s: f64) -> World {
    let variation = WorldVariation { platform, ..WorldVariation::default() };
    build_world_varied(style, seed, frames, period_s, &SensorModel::hdl64e(), &variation).expect("world")
}

#[test]
fn each_platform_stays_within_its_bounds_on_the_road_and_reaches_large_motion() {
    let frames = 400;
    for platform in Platform::ALL {
        let mut best = MotionFigures::default();
        for (k, style) in [Style::Urban, Style::Suburban, Style::Highway].into_iter().enumerate() {
            let world = platform_world(platform, style, 30 + k as u64, frames, 0.1);
            let f = motion_figures(&world, frames, 0.1);
            let what = format!("{} {}: {f:?}", platform.name(), style.name());
            eprintln!("{what}");
            assert_eq!(world.ego.platform(), platform);
            assert!(f.max_step_m <= platform.max_speed_mps() * 0.1, "speed bound: {what}");
            assert!(f.max_yaw_rate_deg_s <= platform.max_yaw_rate_deg_s(), "yaw-rate bound: {what}");
            assert_eq!(f.off_road, 0, "on the road, clear of static geometry: {what}");
            best.max_step_m = best.max_step_m.max(f.max_step_m);
            best.max_yaw_rate_deg_s = best.max_yaw_rate_deg_s.max(f.max_yaw_rate_deg_s);
            match platform {
                Platform::Car => {
                    assert!(f.max_roll_deg < 6.0 && f.max_pitch_deg < 6.0, "{what}");
                }
                Platform::FastRoad if style == Style::Highway => {
                    assert!(f.max_step_m > 3.0, "fast on the open road: {what}");
                    assert!(f.mean_step_m > 2.0, "{what}");
                }
                Platform::Handheld => {
                    assert!(f.max_yaw_rate_deg_s > 45.0, "looks around: {what}");
                    assert!(f.max_roll_deg > 2.0 && f.max_pitch_deg > 2.0, "tilted by hand: {what}");
                    assert!(f.max_roll_deg < 15.0 && f.max_pitch_deg < 15.0, "{what}");
                    assert!(f.mean_step_m > 0.07 && f.mean_step_m < 0.2, "walking: {what}");
                    assert!(f.height_m.0 > 1.3 && f.height_m.1 < 1.75, "carried at ~1.5 m: {what}");
                }
                _ => {}
            }
        }
        match platform {
            Platform::Car => assert!(best.max_step_m < 1.6 && best.max_yaw_rate_deg_s < 45.0),
            Platform::FastRoad => assert!(best.max_step_m > 3.0),
            Platform::Aggressive => {
                assert!(best.max_yaw_rate_deg_s > 45.0, "sharp corners: {best:?}");
                assert!(best.max_step_m > 1.6, "faster than the car: {best:?}");
            }
            Platform::Handheld => assert!(best.max_step_m < 0.22),
        }
    }
}

#[test]
fn platforms_are_deterministic_and_parse() {
    for platform in [Platform::Aggressive, Platform::Handheld] {
        let a = platform_world(platform, Style::Suburban, 3, 100, 0.1);
        let b = platform_world(platform, Style::Suburban, 3, 100, 0.1);
        assert_eq!(lodo_sim::sequence_poses(&a, 100, 0.1), lodo_sim::sequence_poses(&b, 100, 0.1));
        assert_eq!(Platform::parse(platform.name()).expect("parse"), platform);
    }
    assert_eq!(Platform::parse_list("car, handheld").expect("list"), vec![Platform::Car, Platform::Handheld]);
    assert!(matches!(Platform::parse("unicycle"), Err(SimError::BadConfig(_))));
    // The KITTI-like route takes a platform too.
    let variation =
        WorldVariation { route: Route::KittiLike, platform: Platform::Handheld, ..Default::default() };
    let w = build_world_varied(Style::Urban, 4, 200, 0.1, &SensorModel::hdl64e(), &variation).expect("world");
    assert_eq!(motion_figures(&w, 200, 0.1).off_road, 0);
}

fn small_sim(frames: usize, seed: u64) -> SimConfig {
    let mut c = SimConfig::new(frames, seed);
    c.sensor = SensorModel::load("vlp16").expect("vlp16").reduced(1, 4);
    c.style = StyleChoice::Fixed(Style::Suburban);
    c.write_labels = false;
    c
}

#[test]
fn scan_rates_set_the_period_and_bad_rates_are_refused() {
    for hz in [5.0, 20.0] {
        let dir = tempfile::tempdir().expect("tmp");
        let mut cfg = small_sim(4, 1);
        cfg.platform = Platform::FastRoad;
        cfg.set_scan_rate_hz(hz).expect("rate");
        assert_eq!(cfg.run_sensor().sweep_s(), 1.0 / hz, "the sensor spins at the scan rate");
        simulate_sequence(&cfg, dir.path(), 0, &mut |_, _| {}).expect("sim");
        let seq = Sequence::open(dir.path(), "00").expect("open");
        let times = seq.times_s().expect("times");
        assert_eq!(times.len(), 4);
        for (i, t) in times.iter().enumerate() {
            assert!((t - i as f64 / hz).abs() < 1e-6, "{hz} Hz: {times:?}");
        }
        // The poses are the world's at those times: faster scans, shorter steps.
        let poses = seq.lidar_poses().expect("poses");
        let step = (poses[3].translation.vector - poses[2].translation.vector).norm();
        assert!(step > 0.0 && step <= Platform::FastRoad.max_speed_mps() / hz, "{step}");
    }
    let mut cfg = small_sim(2, 1);
    for hz in [4.9, 20.5, 0.0, f64::NAN] {
        assert!(matches!(cfg.set_scan_rate_hz(hz), Err(SimError::BadScanRate { .. })), "{hz}");
    }
    cfg.frame_period_s = 0.5;
    let dir = tempfile::tempdir().expect("tmp");
    assert!(matches!(
        simulate_sequence(&cfg, dir.path(), 0, &mut |_, _| {}),
        Err(SimError::BadScanRate { .. })
    ));
}

#[test]
fn dropped_frames_keep_true_times_and_poses_and_are_deterministic() {
    let mut cfg = small_sim(8, 11);
    cfg.platform = Platform::Handheld;
    cfg.drops = FrameDrops { rate: 0.3, ..FrameDrops::default() };
    let slots = lodo_sim::kept_slots(&cfg, 0).expect("slots");
    assert_eq!(slots.len(), 8);
    assert_eq!(slots[0], 0);
    let n_slots = *slots.last().expect("slots") as usize + 1;
    assert!(n_slots > 8, "some dropped: {slots:?}");
    let (a, b, full) = (
        tempfile::tempdir().expect("tmp"),
        tempfile::tempdir().expect("tmp"),
        tempfile::tempdir().expect("tmp"),
    );
    let summary = simulate_sequence(&cfg, a.path(), 0, &mut |_, _| {}).expect("sim");
    assert_eq!((summary.frames, summary.dropped), (8, n_slots - 8));
    simulate_sequence(&cfg, b.path(), 0, &mut |_, _| {}).expect("sim");
    assert_eq!(digest_dir(a.path()), digest_dir(b.path()), "deterministic");
    // The same run without drops over all the slots: the kept scans are its scans at their slots.
    let mut whole = cfg.clone();
    whole.drops = FrameDrops::default();
    whole.frames = n_slots;
    simulate_sequence(&whole, full.path(), 0, &mut |_, _| {}).expect("sim");
    let (sa, sf) =
        (Sequence::open(a.path(), "00").expect("open"), Sequence::open(full.path(), "00").expect("open"));
    let (ta, tf) = (sa.times_s().expect("times"), sf.times_s().expect("times"));
    let (pa, pf) = (sa.lidar_poses().expect("poses"), sf.lidar_poses().expect("poses"));
    let period = cfg.frame_period_s;
    for (i, &slot) in slots.iter().enumerate() {
        let slot = slot as usize;
        assert!((ta[i] - slot as f64 * period).abs() < 1e-9, "true time of slot {slot}: {ta:?}");
        assert_eq!(ta[i], tf[slot]);
        assert!((pa[i].translation.vector - pf[slot].translation.vector).norm() < 1e-9);
        assert_eq!(
            sa.scan(i).expect("scan").points,
            sf.scan(slot).expect("scan").points,
            "scan of slot {slot}"
        );
    }
    for w in ta.windows(2) {
        let gap = (w[1] - w[0]) / period;
        assert!((gap - gap.round()).abs() < 1e-6 && gap.round() >= 1.0, "gaps are whole periods: {ta:?}");
    }
    assert!(ta.windows(2).any(|w| (w[1] - w[0]) / period > 1.5), "a gap of two periods or more: {ta:?}");
    // Bursts drop runs; another seed drops other slots; bad rates are refused.
    cfg.drops = FrameDrops { rate: 0.0, burst_prob: 0.2, burst_len: (3, 3) };
    let burst = lodo_sim::kept_slots(&cfg, 0).expect("slots");
    assert!(burst.windows(2).any(|w| w[1] - w[0] == 4), "{burst:?}");
    assert!(burst.windows(2).all(|w| (w[1] - w[0] - 1) % 3 == 0), "{burst:?}");
    cfg.seed = 12;
    assert_ne!(lodo_sim::kept_slots(&cfg, 0).expect("slots"), burst);
    for rate in [1.0, -0.1, f64::NAN] {
        cfg.drops = FrameDrops { rate, ..FrameDrops::default() };
        let dir = tempfile::tempdir().expect("tmp");
        let err = simulate_sequence(&cfg, dir.path(), 0, &mut |_, _| {}).expect_err("bad rate");
        assert!(matches!(err, SimError::BadDropRate { .. }), "{err}");
    }
}
