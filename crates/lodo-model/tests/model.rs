//! Tests of lodo-model on small synthetic MKP datasets written in the exact file format of `lodo preprocess`.
#![allow(clippy::unwrap_used)]

use std::collections::HashMap;

use approx::assert_relative_eq;
use lodo_model::config::MotionAugConfig;
use lodo_model::config::{GeometryPriorConfig, PointLossConfig, RotationLoss};
use lodo_model::data::{SyntheticSpec, load_sequence, load_sequences, synthetic_sequence, write_sequence};
use lodo_model::model::transform_prev;
use lodo_model::model::{Networks, read_tensors, write_tensors};
use lodo_model::nets::encode_rows;
use lodo_model::quat::{rotation_from_vector, vector_from_rotation};
use lodo_model::train::{
    Silent, TrainData, augment_mirror, augment_motion, geodesic_loss, l2_loss, point_loss, rotation_matrices,
    selection_loss, train,
};
use lodo_model::{LodoConfig, LodoNet, MkpFrontEnd, ModelError, MotionSource, Odometry};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use tch::{Kind, Tensor, nn::ModuleT};

/// libtorch's random generator is one per process, and `cargo test` runs the tests of this file on parallel
/// threads: every test that seeds or draws from it (initialising networks, training) holds this lock, or one
/// test's draws land in another's sequence and the determinism test fails at random.
static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn torch_rng() -> std::sync::MutexGuard<'static, ()> {
    // A test that panicked while holding the lock poisons it; the generator is reseeded by the next holder.
    TORCH_RNG.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn tiny() -> LodoConfig {
    let mut c = LodoConfig::preset("tiny").unwrap();
    c.train.threads = 1;
    c
}

/// The tiny preset with the paper's regressors instead of lodo's choices (`ModelConfig::lodo_choices` undone):
/// the whole motion regressed from the selected rows, the paper's output scales and yaw copies, no point loss.
fn tiny_paper_regressors() -> LodoConfig {
    let mut c = tiny();
    c.model.geometry_prior = None;
    c.model.translation_after_rotation = false;
    c.model.rotation.output_scale = 0.01;
    c.model.rotation.aug_ratio = Some(0.05);
    c.model.translation.output_scale = 1.0;
    c.train.point_loss = None;
    c
}

fn spec(pairs: usize, seed: u64) -> SyntheticSpec {
    SyntheticSpec { pairs, rows: 64, seed, ..Default::default() }
}

#[test]
fn dataset_file_round_trips_and_bad_files_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let seq = synthetic_sequence(&spec(5, 3));
    let path = dir.path().join("00.safetensors");
    write_sequence(&path, &seq).unwrap();
    let back = load_sequence(&path).unwrap();
    assert_eq!(back.len(), 5);
    assert_eq!(back.rows, 64);
    assert_eq!(back.mkps, seq.mkps);
    assert_eq!(back.mask, seq.mask);
    for (a, b) in back.next_from_prev.iter().zip(&seq.next_from_prev) {
        assert_relative_eq!(a.to_homogeneous(), b.to_homogeneous(), epsilon = 1e-12);
    }
    // Residuals agree with the motions (the file's own definition).
    for p in 0..back.len() {
        let rows = back.pair_mkps(p);
        for i in 0..back.rows {
            if back.pair_mask(p)[i] == 0 {
                continue;
            }
            let r = &rows[i * 6..i * 6 + 6];
            let pi = nalgebra::Point3::new(r[0], r[1], r[2]).cast::<f64>();
            let qi = nalgebra::Point3::new(r[3], r[4], r[5]).cast::<f64>();
            let res = (back.next_from_prev[p] * pi - qi).norm();
            assert!((res - f64::from(back.pair_residual_m(p)[i])).abs() < 1e-3);
        }
    }
    let loaded = load_sequences(dir.path(), &["00".to_string()]).unwrap();
    assert_eq!(loaded[0].name, "00");
    let err = load_sequences(dir.path(), &["07".to_string()]).unwrap_err();
    assert!(matches!(err, ModelError::MissingSequence { .. }), "{err}");

    // Wrong dtype for the mask: a clear error naming the tensor.
    let bad = dir.path().join("bad.safetensors");
    let t = vec![
        ("mkps".to_string(), Tensor::zeros([2, 4, 6], (Kind::Float, tch::Device::Cpu))),
        ("mask".to_string(), Tensor::zeros([2, 4], (Kind::Float, tch::Device::Cpu))),
        ("residual_m".to_string(), Tensor::zeros([2, 4], (Kind::Float, tch::Device::Cpu))),
        ("next_from_prev".to_string(), Tensor::eye(4, (Kind::Double, tch::Device::Cpu)).repeat([2, 1, 1])),
    ];
    write_tensors(&bad, &t).unwrap();
    let err = load_sequence(&bad).unwrap_err().to_string();
    assert!(err.contains("mask") && err.contains("dtype"), "{err}");
    std::fs::write(&bad, b"not safetensors").unwrap();
    assert!(matches!(load_sequence(&bad), Err(ModelError::Dataset { .. })));
}

#[test]
fn shapes_and_masks() {
    let _rng = torch_rng();
    let c = tiny();
    tch::manual_seed(0);
    let nets = Networks::new(&c.model);
    let seq = synthetic_sequence(&spec(3, 1));
    let rows = Tensor::from_slice(&seq.mkps).view([3, 64, 6]);
    let mask = Tensor::from_slice(&seq.mask).view([3, 64]).to_kind(Kind::Float);
    let x = encode_rows(&rows, &mask, &c.model.input);
    assert_eq!(x.size(), [3, 64, 7]);
    assert_eq!(nets.selection.forward_t(&x, false).size(), [3, 64]);
    assert_eq!(nets.rotation.forward_t(&x, false).size(), [3, 3]);
    assert_eq!(nets.translation.forward_t(&x, false).size(), [3, 3]);
    let (sel, sel_mask) = nets.select_top_k(&rows, &mask);
    assert_eq!(sel.size(), [3, 16, 6]);
    assert_eq!(sel_mask.size(), [3, 16]);
    // Filler rows are never selected while real rows remain.
    assert_eq!(sel_mask.sum(Kind::Float).double_value(&[]), 48.0);

    // Filler rows do not change any output, whatever their contents.
    let garbage = Tensor::randn([3, 64, 6], (Kind::Float, tch::Device::Cpu)) * 100.0;
    let keep = mask.unsqueeze(-1);
    let rows2 = &rows * &keep + garbage * (1.0 - &keep);
    let a = nets.predict_batch(&rows, &mask).unwrap();
    let b = nets.predict_batch(&rows2, &mask).unwrap();
    assert!(a.rotation_vec.equal(&b.rotation_vec));
    assert!(a.translation_m.equal(&b.translation_m));
    let sa = nets.scores(&rows, &mask, false) * &mask;
    let sb = nets.scores(&rows2, &mask, false) * &mask;
    assert!(sa.equal(&sb));

    // Filler rows do not count in the selection loss.
    let logits = Tensor::randn([3, 64], (Kind::Float, tch::Device::Cpu));
    let labels = Tensor::ones([3, 64], (Kind::Float, tch::Device::Cpu));
    let l1 = selection_loss(&logits, &labels, &mask);
    let logits2 = &logits * &mask + (1.0 - &mask) * -50.0;
    let l2 = selection_loss(&logits2, &labels, &mask);
    assert_relative_eq!(l1.double_value(&[]), l2.double_value(&[]), epsilon = 1e-6);
}

#[test]
fn gradients_reach_every_parameter() {
    let _rng = torch_rng();
    // The paper's regressors: with the geometry prior the output layers start at zero, so at the first step only
    // they get a gradient (the prior's own test checks that the correction starts at zero).
    let c = tiny_paper_regressors();
    tch::manual_seed(0);
    let nets = Networks::new(&c.model);
    let seq = synthetic_sequence(&spec(4, 2));
    let rows = Tensor::from_slice(&seq.mkps).view([4, 64, 6]);
    let mask = Tensor::from_slice(&seq.mask).view([4, 64]).to_kind(Kind::Float);
    let x = encode_rows(&rows, &mask, &c.model.input);
    let labels = Tensor::from_slice(&seq.residual_m).view([4, 64]).lt(0.3).to_kind(Kind::Float) * &mask;
    let sel = selection_loss(&nets.selection.forward_t(&x, true), &labels, &mask);
    let target = Tensor::ones([4, 3], (Kind::Float, tch::Device::Cpu));
    let rot = l2_loss(&nets.rotation.forward_t(&x, true), &target);
    let trans = l2_loss(&nets.translation.forward_t(&x, true), &target);
    (sel + rot + trans).backward();
    let weights = nets.named_weights();
    assert!(weights.len() > 10);
    for (name, t) in weights {
        let g = t.grad();
        assert!(g.defined(), "{name}: no gradient");
        assert!(g.abs().sum(Kind::Float).double_value(&[]) > 0.0, "{name}: zero gradient");
    }
}

fn write_dataset(dir: &std::path::Path) {
    for (name, seed, pairs) in [("00", 11, 48), ("01", 12, 16)] {
        write_sequence(&dir.join(format!("{name}.safetensors")), &synthetic_sequence(&spec(pairs, seed)))
            .unwrap();
    }
}

/// The two synthetic sequences of [`write_dataset`], written to a temporary folder and read back (the folder lives
/// as long as the returned guard).
fn dataset_on_disk() -> (tempfile::TempDir, Vec<lodo_model::data::MkpSequence>) {
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path());
    let seqs = load_sequences(dir.path(), &["00".into(), "01".into()]).unwrap();
    (dir, seqs)
}

#[test]
fn tiny_batch_can_be_overfit() {
    let _rng = torch_rng();
    let dir = tempfile::tempdir().unwrap();
    let seq = synthetic_sequence(&SyntheticSpec { pairs: 8, rows: 64, seed: 5, ..Default::default() });
    let setup = |mut c: LodoConfig| {
        c.train.epochs = 800;
        c.train.batch_size = 8;
        c.train.learning_rate = 3e-3;
        c.train.selection_subsample = None;
        c.model.rotation.aug_ratio = None;
        c.train.motion_aug = None;
        c.train.mirror = None;
        c
    };
    let data = TrainData { train: std::slice::from_ref(&seq), val: std::slice::from_ref(&seq) };
    // The paper's regressors learn the whole motion from scratch.
    let s = train(dir.path(), &data, &setup(tiny_paper_regressors()), &mut Silent).unwrap();
    let first = &s.history[0];
    let last = s.history.last().unwrap();
    eprintln!("paper regressors: first {first:?}\nlast {last:?}");
    assert!(last.train_selection < 0.5 * first.train_selection, "selection did not fit");
    assert!(last.val_translation < 0.05 * first.val_translation, "translation did not fit");
    assert!(last.val_rotation < 0.1 * first.val_rotation, "rotation did not fit");
    assert!(last.val_t_err_m < 0.1, "t_err {}", last.val_t_err_m);
    // lodo's regressors start at the geometric solve (already close on this clean data) and must still improve
    // on it: the correction is learned, not just passed through.
    let dir = tempfile::tempdir().unwrap();
    let s = train(dir.path(), &data, &setup(tiny()), &mut Silent).unwrap();
    let first = &s.history[0];
    let last = s.history.last().unwrap();
    eprintln!("geometry prior: first {first:?}\nlast {last:?}");
    assert!(last.train_selection < 0.5 * first.train_selection, "selection did not fit");
    assert!(
        last.val_t_err_m < 0.5 * first.val_t_err_m,
        "t_err {} from {}",
        last.val_t_err_m,
        first.val_t_err_m
    );
    assert!(
        last.val_r_err_deg < 0.5 * first.val_r_err_deg,
        "r_err {} from {}",
        last.val_r_err_deg,
        first.val_r_err_deg
    );
}

#[test]
fn training_is_deterministic_resumes_exactly_and_checkpoints_reload_bit_identically() {
    let _rng = torch_rng();
    let (_data_dir, seqs) = dataset_on_disk();
    let (tr, va) = seqs.split_at(1);
    let data = TrainData { train: tr, val: va };
    let mut c = tiny();
    c.train.epochs = 3;

    let a = tempfile::tempdir().unwrap();
    let sa = train(a.path(), &data, &c, &mut Silent).unwrap();
    assert_eq!(sa.history.len(), 3);
    // Interrupted after 1 epoch, then restarted with the same folder and a larger epoch count.
    let b = tempfile::tempdir().unwrap();
    let mut c1 = c.clone();
    c1.train.epochs = 1;
    train(b.path(), &data, &c1, &mut Silent).unwrap();
    let sb = train(b.path(), &data, &c, &mut Silent).unwrap();
    assert_eq!(sb.resumed_from, 1);
    assert_eq!(sb.epochs_run, 2);
    // (Records of epochs before the restart come back through state.json, so compare with a tolerance; the
    // weights below are compared bit for bit.)
    for (x, y) in sa.history.iter().zip(&sb.history) {
        assert_relative_eq!(x.train_selection, y.train_selection, max_relative = 1e-12);
        assert_relative_eq!(x.val_rotation, y.val_rotation, max_relative = 1e-12);
        assert_relative_eq!(x.val_translation, y.val_translation, max_relative = 1e-12);
    }
    let wa = read_tensors(&a.path().join("best.safetensors")).unwrap();
    let wb = read_tensors(&b.path().join("best.safetensors")).unwrap();
    assert_eq!(wa.len(), wb.len());
    for (k, t) in &wa {
        assert!(t.equal(&wb[k]), "{k} differs between the uninterrupted and the resumed run");
    }
    assert!(a.path().join("losses.csv").is_file());
    let csv = std::fs::read_to_string(a.path().join("losses.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4);

    // A different config in the same folder is refused.
    let mut c2 = c.clone();
    c2.seed = 99;
    let err = train(a.path(), &data, &c2, &mut Silent).unwrap_err();
    assert!(matches!(err, ModelError::ResumeMismatch { .. }), "{err}");

    // Reload: bit-identical outputs to the in-memory networks of the saved weights.
    let model = LodoNet::load(a.path()).unwrap();
    let again = LodoNet::load(a.path()).unwrap();
    let seq = &va[0];
    let rows: Vec<[f32; 6]> = seq.pair_mkps(0).chunks_exact(6).map(|r| r.try_into().unwrap()).collect();
    let mask: Vec<bool> = seq.pair_mask(0).iter().map(|&m| m != 0).collect();
    let m1 = model.predict(&rows, Some(&mask)).unwrap();
    let m2 = again.predict(&rows, Some(&mask)).unwrap();
    assert_eq!(m1.to_homogeneous(), m2.to_homogeneous());
    let mut fresh = Networks::new(&c.model);
    fresh.load_named(&wa, &a.path().join("best.safetensors")).unwrap();
    let r = Tensor::from_slice(seq.pair_mkps(0)).view([1, 64, 6]);
    let m = Tensor::from_slice(seq.pair_mask(0)).view([1, 64]).to_kind(Kind::Float);
    let p1 = fresh.predict_batch(&r, &m).unwrap();
    let p2 = model.networks().predict_batch(&r, &m).unwrap();
    assert!(p1.rotation_vec.equal(&p2.rotation_vec) && p1.translation_m.equal(&p2.translation_m));
}

#[test]
fn corrupt_or_mismatched_checkpoints_give_clear_errors() {
    let _rng = torch_rng();
    let dir = tempfile::tempdir().unwrap();
    let c = tiny();
    tch::manual_seed(0);
    let nets = Networks::new(&c.model);
    let path = dir.path().join("w.safetensors");
    nets.save_weights(&path).unwrap();

    // Other widths.
    let mut other = c.model.clone();
    other.rotation.widths.encoder = vec![8, 8, 8];
    let err = LodoNet::from_parts(LodoConfig { model: other, ..c.clone() }, &path).err().unwrap().to_string();
    assert!(err.contains("bad checkpoint") && err.contains("rotation."), "{err}");
    // Missing tensor.
    let mut t: HashMap<String, Tensor> = read_tensors(&path).unwrap();
    t.remove("translation.out.bias");
    let list: Vec<(String, Tensor)> = t.into_iter().collect();
    write_tensors(&path, &list).unwrap();
    let err = LodoNet::from_parts(c.clone(), &path).err().unwrap().to_string();
    assert!(err.contains("translation.out.bias") && err.contains("missing"), "{err}");
    // Corrupt bytes.
    std::fs::write(&path, b"\x10\x00\x00\x00\x00\x00\x00\x00{garbage").unwrap();
    let err = LodoNet::from_parts(c.clone(), &path).err().unwrap().to_string();
    assert!(err.contains("bad checkpoint"), "{err}");
    // Truncated real file.
    nets.save_weights(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    assert!(matches!(LodoNet::from_parts(c.clone(), &path), Err(ModelError::Checkpoint { .. })));
    // Missing run folder.
    assert!(LodoNet::load(&dir.path().join("nope")).is_err());
}

#[test]
fn quaternion_sign_convention_round_trips() {
    for (axis, angle) in [
        (Vector3::z(), 0.03),
        (Vector3::new(1.0, 2.0, -0.5), -0.2),
        (Vector3::x(), 3.0),
        (Vector3::new(-0.3, 0.1, 1.0), 1.2),
    ] {
        let r = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
        // Both signs of the quaternion give the same vector, with w >= 0.
        let neg = UnitQuaternion::new_unchecked(-r.into_inner());
        let v = vector_from_rotation(&r);
        assert_eq!(v, vector_from_rotation(&neg));
        let back = rotation_from_vector(v);
        assert!(back.w >= 0.0);
        assert_relative_eq!(back.angle_to(&r), 0.0, epsilon = 1e-9);
    }
    // Small rotations: v ≈ axis · angle / 2.
    let v = vector_from_rotation(&UnitQuaternion::from_euler_angles(0.0, 0.0, 0.02));
    assert_relative_eq!(v[2], 0.01, epsilon = 1e-6);
    // Too long vectors are clamped, not NaN.
    let q = rotation_from_vector([2.0, 0.0, 0.0]);
    assert!(q.w.is_finite());
}

/// A noise-free, outlier-free synthetic sequence (`q = T·p` exactly for every real row, 10 % filler rows) of 16
/// pairs × 50 rows, and its rows as a `[B, N, 6]` tensor.
fn exact_pairs(seed: u64) -> (lodo_model::data::MkpSequence, Tensor) {
    let seq = synthetic_sequence(&SyntheticSpec {
        pairs: 16,
        rows: 50,
        seed,
        outlier_fraction: 0.0,
        filler_fraction: 0.1,
        noise_m: 0.0,
    });
    let rows = Tensor::from_slice(&seq.mkps).view([seq.len() as i64, seq.rows as i64, 6]);
    (seq, rows)
}

#[test]
fn mirror_augmentation_labels_are_exact() {
    let (seq, rows) = exact_pairs(12);
    let (b, n) = (seq.len() as i64, seq.rows as i64);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let (aug, labels) = augment_mirror(&rows, &seq.next_from_prev, 0.5, &mut rng);
    assert_eq!(aug.size(), [b, n, 6]);
    let aug: Vec<f32> = Vec::try_from(aug.flatten(0, -1)).unwrap();
    let mut flipped = 0;
    let mut worst = 0.0f64;
    for (i, (label, old)) in labels.iter().zip(&seq.next_from_prev).enumerate() {
        let is_flipped = label != old;
        flipped += usize::from(is_flipped);
        if is_flipped {
            // Yaw and roll change sign, pitch and the forward / vertical translation stay.
            let (r0, p0, y0) = old.rotation.euler_angles();
            let (r1, p1, y1) = label.rotation.euler_angles();
            assert_relative_eq!(r1, -r0, epsilon = 1e-9);
            assert_relative_eq!(p1, p0, epsilon = 1e-9);
            assert_relative_eq!(y1, -y0, epsilon = 1e-9);
            assert_relative_eq!(label.translation.y, -old.translation.y, epsilon = 1e-12);
            assert_relative_eq!(label.translation.x, old.translation.x, epsilon = 1e-12);
        }
        for r in 0..seq.rows {
            if seq.pair_mask(i)[r] == 0 {
                continue;
            }
            let row = &aug[(i * seq.rows + r) * 6..][..6];
            let orig = &seq.pair_mkps(i)[r * 6..][..6];
            let sign = if is_flipped { -1.0 } else { 1.0 };
            assert_eq!([row[0], row[1], row[2]], [orig[0], sign * orig[1], orig[2]]);
            let p = Point3::new(f64::from(row[0]), f64::from(row[1]), f64::from(row[2]));
            let q = Point3::new(f64::from(row[3]), f64::from(row[4]), f64::from(row[5]));
            worst = worst.max((label * p - q).norm());
        }
    }
    assert!(worst < 1e-4, "mirrored label does not map p to q: worst residual {worst} m");
    assert!((3..=13).contains(&flipped), "{flipped} of 16 pairs mirrored at probability 0.5");
    // Fraction 0 leaves everything as it was.
    let (same, same_labels) = augment_mirror(&rows, &seq.next_from_prev, 0.0, &mut rng);
    assert_eq!(same_labels, seq.next_from_prev);
    assert!(same.allclose(&rows, 0.0, 1e-6, false));
    // Half the pairs in the fast preset, off in the paper's; set by --set, a bad probability refused.
    assert_eq!(LodoConfig::fast().train.mirror, Some(0.5));
    assert!(LodoConfig::paper().train.mirror.is_none());
    let mut c = LodoConfig::fast();
    c.set("mirror=0.25").unwrap();
    assert_eq!(c.train.mirror, Some(0.25));
    assert!(c.set("mirror=1.5").is_err());
    c.set("mirror=null").unwrap();
    assert!(c.train.mirror.is_none());
}

#[test]
fn motion_augmentation_labels_are_exact() {
    let (seq, rows) = exact_pairs(11);
    let (b, n) = (seq.len() as i64, seq.rows as i64);
    let cfg = MotionAugConfig { fraction: 1.0, ..Default::default() };
    let drawn =
        MotionAugConfig { keep_rotation: false, yaw_deg: 4.0, pitch_deg: 1.0, roll_deg: 1.0, ..cfg.clone() };
    let mut labels = Vec::new();
    for c in [&drawn, &cfg] {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (aug, new_labels) = augment_motion(&rows, &seq.next_from_prev, c, &mut rng);
        labels = new_labels;
        assert_eq!(aug.size(), [b, n, 6]);
        let aug: Vec<f32> = Vec::try_from(aug.flatten(0, -1)).unwrap();
        let mut worst = 0.0f64;
        for (i, (label, old)) in labels.iter().zip(&seq.next_from_prev).enumerate() {
            // A new motion in the configured ranges (sensor motion = label⁻¹), far from the original one.
            let sensor = label.inverse();
            assert!((0.0..=1.6).contains(&sensor.translation.x), "forward {}", sensor.translation.x);
            assert!(sensor.translation.y.abs() <= 0.1 && sensor.translation.z.abs() <= 0.05);
            // The rotation: drawn within the bounds, or the pair's own turned by at most the bounds (≤ their sum).
            let turned =
                if c.keep_rotation { label.rotation * old.rotation.inverse() } else { sensor.rotation };
            let bound = (c.yaw_deg + c.pitch_deg + c.roll_deg).to_radians();
            assert!(turned.angle() <= bound + 1e-9, "rotation {} > {bound}", turned.angle());
            assert!((label.translation.vector - old.translation.vector).norm() > 1e-3, "pair {i} not moved");
            for r in 0..seq.rows {
                if seq.pair_mask(i)[r] == 0 {
                    continue;
                }
                let row = &aug[(i * seq.rows + r) * 6..][..6];
                let orig = &seq.pair_mkps(i)[r * 6..][..6];
                assert_eq!(row[..3], orig[..3], "p must not change");
                let p = Point3::new(f64::from(row[0]), f64::from(row[1]), f64::from(row[2]));
                let q = Point3::new(f64::from(row[3]), f64::from(row[4]), f64::from(row[5]));
                worst = worst.max((label * p - q).norm());
            }
        }
        assert!(worst < 1e-4, "augmented label does not map p to q': worst residual {worst} m");
    }
    // Seeded: the same draw again; fraction 0 leaves everything as it was.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let (_, again) = augment_motion(&rows, &seq.next_from_prev, &cfg, &mut rng);
    assert_eq!(again, labels);
    let off = MotionAugConfig { fraction: 0.0, ..Default::default() };
    let (same, same_labels) = augment_motion(&rows, &seq.next_from_prev, &off, &mut rng);
    assert_eq!(same_labels, seq.next_from_prev);
    assert!(same.allclose(&rows, 0.0, 1e-6, false));
    // On by default in the fast preset, off in the paper preset, and switchable with --set.
    assert!(LodoConfig::fast().train.motion_aug.is_some());
    assert!(LodoConfig::paper().train.motion_aug.is_none());
    let mut c = LodoConfig::fast();
    c.set("motion_aug.fraction=0.25").unwrap();
    assert_eq!(c.train.motion_aug.as_ref().map(|a| a.fraction), Some(0.25));
    assert!(c.set("motion_aug.fraction=2").is_err());
    c.set("motion_aug=null").unwrap();
    assert!(c.train.motion_aug.is_none());
}

#[test]
fn config_set_and_presets() {
    let mut c = LodoConfig::fast();
    c.set("rotation.aug_ratio=0.04").unwrap();
    assert_eq!(c.model.rotation.aug_ratio, Some(0.04));
    c.set("rotation.aug_ratio=null").unwrap();
    assert_eq!(c.model.rotation.aug_ratio, None);
    c.set("selection.top_k=50").unwrap();
    assert_eq!(c.model.selection.top_k, 50);
    c.set("epochs=3").unwrap();
    assert_eq!(c.train.epochs, 3);
    assert!(c.set("selection.nope=1").is_err());
    assert!(c.set("rotation.aug_ratio=-1").is_err());
    let p = LodoConfig::paper();
    assert_eq!(p.model.selection.widths.encoder, [64, 64, 64, 128, 1024]);
    assert_eq!((p.train.batch_size, p.train.learning_rate), (128, 1e-4));
    let json = p.to_json();
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("c.json"), json).unwrap();
    assert_eq!(LodoConfig::from_file(&dir.path().join("c.json")).unwrap(), p);
}

struct FakeFrontEnd {
    seq: lodo_model::data::MkpSequence,
    next: usize,
}

impl MkpFrontEnd for FakeFrontEnd {
    fn push_scan(&mut self, _points: &[[f32; 4]]) -> Result<Option<Vec<[f32; 6]>>, String> {
        let i = self.next;
        self.next += 1;
        if i == 0 {
            return Ok(None);
        }
        let p = i - 1;
        if p == 1 {
            return Ok(Some(vec![])); // no usable MKPs
        }
        let rows = self.seq.pair_mkps(p).chunks_exact(6).zip(self.seq.pair_mask(p));
        Ok(Some(rows.filter(|(_, m)| **m != 0).map(|(r, _)| r.try_into().unwrap()).collect()))
    }
}

#[test]
fn streaming_odometry_counts_fallbacks() {
    let _rng = torch_rng();
    let c = tiny();
    tch::manual_seed(0);
    let model = LodoNet::from_networks(Networks::new(&c.model), c.clone());
    let fe = FakeFrontEnd { seq: synthetic_sequence(&spec(4, 9)), next: 0 };
    let mut odo = Odometry::new(fe, model);
    assert!(odo.push(&[]).unwrap().is_none());
    let a = odo.push(&[]).unwrap().unwrap();
    assert_eq!(a.source, MotionSource::Network);
    let b = odo.push(&[]).unwrap().unwrap();
    assert_eq!(b.source, MotionSource::ConstantVelocityFallback);
    assert_eq!(b.next_from_prev, a.next_from_prev);
    let _ = odo.push(&[]).unwrap().unwrap();
    assert_eq!((odo.pairs(), odo.fallbacks()), (3, 1));
}

#[test]
fn per_network_stopping_freezes_each_network_at_its_best_epoch_and_resumes_exactly() {
    let _rng = torch_rng();
    let (_data_dir, seqs) = dataset_on_disk();
    let (tr, va) = seqs.split_at(1);
    let data = TrainData { train: tr, val: va };
    let mut c = tiny();
    c.train.epochs = 40;
    c.train.patience = Some(2);
    let a = tempfile::tempdir().unwrap();
    let s = train(a.path(), &data, &c, &mut Silent).unwrap();
    let h = &s.history;
    // Each network's best epoch is the argmin of its own validation loss, and it was frozen `patience` epochs
    // later: from then on its training loss is reported as 0 (no step taken).
    for m in 0..3 {
        let best = s.module_best[m].unwrap();
        let frozen_at = (best + 2).min(h.len());
        let argmin =
            (1..=frozen_at).min_by(|&x, &y| h[x - 1].module_loss(m).total_cmp(&h[y - 1].module_loss(m)));
        assert_eq!(Some(best), argmin, "network {m}");
        let loss = |r: &lodo_model::train::EpochRecord| {
            [r.train_selection, r.train_rotation, r.train_translation][m]
        };
        if best + 2 < h.len() {
            assert!(h[best + 2..].iter().all(|r| loss(r) == 0.0), "network {m} trained after freezing");
        }
    }
    if s.epochs_run < 40 {
        assert!(s.stop_reason.contains("stopped improving"), "{}", s.stop_reason);
    }
    // The stored weights are each network at its own best epoch, and `best` judges exactly them.
    let model = LodoNet::load(a.path()).unwrap();
    let rec = lodo_model::train::evaluate(model.networks(), va, &c).unwrap();
    let best = s.best.as_ref().unwrap();
    assert_relative_eq!(rec.val_rotation, best.val_rotation, max_relative = 1e-9);
    assert_relative_eq!(rec.val_translation, best.val_translation, max_relative = 1e-9);
    // Resumed after 3 epochs: the same weights.
    let b = tempfile::tempdir().unwrap();
    let mut c3 = c.clone();
    c3.train.epochs = 3;
    train(b.path(), &data, &c3, &mut Silent).unwrap();
    train(b.path(), &data, &c, &mut Silent).unwrap();
    let (wa, wb) = (
        read_tensors(&a.path().join("best.safetensors")).unwrap(),
        read_tensors(&b.path().join("best.safetensors")).unwrap(),
    );
    for (k, t) in &wa {
        assert!(t.equal(&wb[k]), "{k} differs between the uninterrupted and the resumed run");
    }

    // The same model from embedded bytes, and the selection scores of a pair.
    let config = std::fs::read_to_string(a.path().join("config.json")).unwrap();
    let weights = std::fs::read(a.path().join("best.safetensors")).unwrap();
    let embedded = LodoNet::from_bytes(&config, &weights, std::path::Path::new("embedded")).unwrap();
    let seq = &va[0];
    let rows: Vec<[f32; 6]> = seq.pair_mkps(0).chunks_exact(6).map(|r| r.try_into().unwrap()).collect();
    let mask: Vec<bool> = seq.pair_mask(0).iter().map(|&m| m != 0).collect();
    assert_eq!(
        model.predict(&rows, Some(&mask)).unwrap().to_homogeneous(),
        embedded.predict(&rows, Some(&mask)).unwrap().to_homogeneous()
    );
    let scores = embedded.scores(&rows, Some(&mask)).unwrap();
    assert_eq!(scores.len(), rows.len());
    for (s, &m) in scores.iter().zip(&mask) {
        assert!(if m { (0.0..=1.0).contains(s) } else { *s == -1.0 }, "score {s} mask {m}");
    }
    match LodoNet::from_bytes(&config, b"not safetensors", std::path::Path::new("embedded")) {
        Ok(_) => panic!("garbage weights were accepted"),
        Err(err) => assert!(err.to_string().contains("embedded"), "{err}"),
    }
}

/// The tensor pieces of the network-side options: the frame-i transform, the differentiable rotation matrices,
/// the geodesic loss and the loss on transformed MKPs agree with nalgebra.
#[test]
fn geometry_helpers_agree_with_nalgebra() {
    let rots = [
        UnitQuaternion::from_euler_angles(0.01, -0.02, 0.04),
        UnitQuaternion::from_euler_angles(-0.003, 0.001, -0.05),
    ];
    let isos: Vec<nalgebra::Isometry3<f64>> = rots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(-1.2, 0.1 * i as f64, 0.02), *r)
        })
        .collect();
    let pts = [[10.0f32, -3.0, -1.5], [-20.0, 7.0, 0.5]];
    let mut rows = Vec::new();
    for _ in 0..2 {
        for p in pts {
            rows.extend([p[0], p[1], p[2], 1.0, 2.0, 3.0]);
        }
    }
    let rows_t = Tensor::from_slice(&rows).view([2, 2, 6]);
    let moved = Vec::<f32>::try_from(&transform_prev(&rows_t, &isos).flatten(0, -1)).unwrap();
    for (b, iso) in isos.iter().enumerate() {
        for (i, p) in pts.iter().enumerate() {
            let want = iso * Point3::new(p[0].into(), p[1].into(), p[2].into());
            let got = &moved[(b * 2 + i) * 6..(b * 2 + i) * 6 + 6];
            for k in 0..3 {
                assert_relative_eq!(f64::from(got[k]), want[k], epsilon = 1e-4);
            }
            assert_eq!(&got[3..], &[1.0, 2.0, 3.0], "q must not move");
        }
    }
    let vecs: Vec<f32> = rots.iter().flat_map(|r| vector_from_rotation(r).map(|x| x as f32)).collect();
    let v = Tensor::from_slice(&vecs).view([2, 3]);
    let m = Vec::<f32>::try_from(&rotation_matrices(&v).flatten(0, -1)).unwrap();
    for (b, r) in rots.iter().enumerate() {
        let want = r.to_rotation_matrix();
        for i in 0..3 {
            for j in 0..3 {
                assert_relative_eq!(f64::from(m[b * 9 + i * 3 + j]), want[(i, j)], epsilon = 1e-6);
            }
        }
    }
    // Geodesic loss: the mean angle between the two rotations of each pair.
    let other = [UnitQuaternion::identity(), UnitQuaternion::from_euler_angles(0.0, 0.0, -0.04)];
    let ovecs: Vec<f32> = other.iter().flat_map(|r| vector_from_rotation(r).map(|x| x as f32)).collect();
    let want = (rots[0].angle_to(&other[0]) + rots[1].angle_to(&other[1])) / 2.0;
    let got = geodesic_loss(&v, &Tensor::from_slice(&ovecs).view([2, 3])).double_value(&[]);
    assert_relative_eq!(got, want, max_relative = 1e-3);
    assert!(geodesic_loss(&v, &v).double_value(&[]) < 1e-5);
    // Loss on transformed MKPs: zero for rows with q = T·p, (d / scale)² for rows off by d.
    let mut exact = Vec::new();
    for (iso, r) in isos.iter().zip(&rots) {
        assert_eq!(iso.rotation, *r);
        for p in pts {
            let q = iso * Point3::new(p[0].into(), p[1].into(), p[2].into());
            exact.extend([p[0], p[1], p[2], q.x as f32, q.y as f32, q.z as f32 + 0.05]);
        }
    }
    let exact = Tensor::from_slice(&exact).view([2, 2, 6]);
    let t: Vec<f32> = isos.iter().flat_map(|i| i.translation.vector.iter().map(|&x| x as f32)).collect();
    let t = Tensor::from_slice(&t).view([2, 3]);
    let w = Tensor::ones([2, 2], (Kind::Float, tch::Device::Cpu));
    assert_relative_eq!(point_loss(&exact, &w, &v, &t, 0.1).double_value(&[]), 0.25, max_relative = 1e-2);
}

/// With a geometry prior the estimate is the correction times the weighted IRLS Kabsch solve: on noise-free rows
/// the solve alone is exact, and networks whose outputs are zeroed return it unchanged.
#[test]
fn geometry_prior_composes_the_correction_with_the_kabsch_solve() {
    let _rng = torch_rng();
    let mut c = tiny();
    c.model.geometry_prior = Some(GeometryPriorConfig::default());
    tch::manual_seed(3);
    let nets = Networks::new(&c.model);
    let seq = synthetic_sequence(&SyntheticSpec {
        pairs: 3,
        rows: 64,
        noise_m: 0.0,
        outlier_fraction: 0.0,
        ..spec(3, 4)
    });
    let rows = Tensor::from_slice(&seq.mkps).view([3, 64, 6]);
    let mask = Tensor::from_slice(&seq.mask).view([3, 64]).to_kind(Kind::Float);
    let pred = nets.predict_batch(&rows, &mask).unwrap();
    let prior = pred.prior.as_ref().unwrap();
    for (p, gt) in prior.iter().zip(&seq.next_from_prev) {
        let e = p.inverse() * gt;
        assert!(e.translation.vector.norm() < 1e-4 && e.rotation.angle() < 1e-5, "prior off: {e}");
    }
    // Untrained, the regressors' output layers are zero: the model is its geometric solve.
    for (m, p) in Networks::motions(&pred).unwrap().iter().zip(prior) {
        assert_eq!(m, p);
    }
    let zero = lodo_model::model::BatchPrediction {
        rotation_vec: pred.rotation_vec.zeros_like(),
        translation_m: pred.translation_m.zeros_like(),
        prior: pred.prior.clone(),
    };
    for (m, p) in Networks::motions(&zero).unwrap().iter().zip(prior) {
        assert_eq!(m, p);
    }
    // The full estimate is the networks' correction applied after the prior.
    let trained = Networks::new(&c.model);
    tch::no_grad(|| {
        for (_, mut t) in trained.named_weights() {
            let _ = t.f_add_(&(t.randn_like() * 0.1));
        }
    });
    let pred = trained.predict_batch(&rows, &mask).unwrap();
    let corrected = Networks::motions(&pred).unwrap();
    let its_prior = pred.prior.clone().unwrap();
    let plain = Networks::motions(&lodo_model::model::BatchPrediction { prior: None, ..pred }).unwrap();
    for ((m, d), p) in corrected.iter().zip(&plain).zip(&its_prior) {
        assert_relative_eq!(m.to_homogeneous(), (d * p).to_homogeneous(), epsilon = 1e-12);
    }
}

/// Every network-side option trains (finite losses, the translation learns) and a resumed run is exact.
#[test]
fn network_side_options_train_and_resume_exactly() {
    let _rng = torch_rng();
    let (_data_dir, seqs) = dataset_on_disk();
    let (tr, va) = seqs.split_at(1);
    let data = TrainData { train: tr, val: va };
    let mut c = tiny();
    c.train.epochs = 3;
    c.model.geometry_prior = Some(GeometryPriorConfig::default());
    c.model.translation_after_rotation = true;
    c.train.rotation_loss = RotationLoss::Geodesic;
    c.train.point_loss = Some(PointLossConfig::default());
    let a = tempfile::tempdir().unwrap();
    let sa = train(a.path(), &data, &c, &mut Silent).unwrap();
    for r in &sa.history {
        assert!(r.train_rotation.is_finite() && r.train_translation.is_finite() && r.val_t_err_m.is_finite());
    }
    let b = tempfile::tempdir().unwrap();
    let mut c1 = c.clone();
    c1.train.epochs = 1;
    train(b.path(), &data, &c1, &mut Silent).unwrap();
    train(b.path(), &data, &c, &mut Silent).unwrap();
    let wa = read_tensors(&a.path().join("best.safetensors")).unwrap();
    let wb = read_tensors(&b.path().join("best.safetensors")).unwrap();
    for (k, t) in &wa {
        assert!(t.equal(&wb[k]), "{k} differs between the uninterrupted and the resumed run");
    }
    // The options are stored in the run's config and come back with the model.
    let model = LodoNet::load(a.path()).unwrap();
    assert_eq!(model.config().model.geometry_prior, Some(GeometryPriorConfig::default()));
    assert!(model.config().model.translation_after_rotation);
    // A config.json written before these options existed still loads, with them off.
    let mut old: serde_json::Value = serde_json::from_str(&LodoConfig::fast().to_json()).unwrap();
    let obj = old["model"].as_object_mut().unwrap();
    obj.remove("geometry_prior");
    obj.remove("translation_after_rotation");
    let t = old["train"].as_object_mut().unwrap();
    t.remove("rotation_loss");
    t.remove("point_loss");
    let back: LodoConfig = serde_json::from_value(old).unwrap();
    let mut expected = LodoConfig::fast();
    expected.model.geometry_prior = None;
    expected.model.translation_after_rotation = false;
    expected.train.point_loss = None;
    assert_eq!(back, expected);
}

#[test]
fn a_config_written_before_slide_reference_slid_against_the_sensor() {
    let mut v = serde_json::to_value(lodo_model::config::InputConfig::default()).unwrap();
    assert_eq!(v["slide_reference"], "ground");
    v.as_object_mut().unwrap().remove("slide_reference");
    let old: lodo_model::config::InputConfig = serde_json::from_value(v).unwrap();
    assert_eq!(old.slide_reference, lodo_mkp::SlideReference::Sensor);
}

/// Networks of `c` with random weights (seeded), wrapped for inference.
fn random_model(c: LodoConfig, seed: i64) -> LodoNet {
    tch::manual_seed(seed);
    let nets = Networks::new(&c.model);
    tch::no_grad(|| {
        for (_, mut t) in nets.named_weights() {
            let _ = t.f_add_(&(t.randn_like() * 0.1));
        }
    });
    LodoNet::from_networks(nets, c)
}

/// One synthetic pair of 64 rows and its mirror image (`y → −y` in both scans).
struct MirrorPair {
    rows: Vec<[f32; 6]>,
    mirror: Vec<[f32; 6]>,
    mask: Vec<bool>,
}

impl MirrorPair {
    fn new(seq: &lodo_model::data::MkpSequence) -> Self {
        let rows: Vec<[f32; 6]> = seq.pair_mkps(0).chunks_exact(6).map(|r| r.try_into().unwrap()).collect();
        let mirror = rows.iter().map(|r| [r[0], -r[1], r[2], r[3], -r[4], r[5]]).collect();
        let mask = seq.pair_mask(0).iter().map(|&m| m != 0).collect();
        Self { rows, mirror, mask }
    }

    /// How far the mirror image's estimate, reflected back, is from the pair's: metres, radians.
    fn gap(&self, model: &LodoNet) -> (f64, f64) {
        let a = model.predict(&self.rows, Some(&self.mask)).unwrap();
        let b = lodo_model::train::mirrored(&model.predict(&self.mirror, Some(&self.mask)).unwrap());
        let e = a.inverse() * b;
        (e.translation.vector.norm(), e.rotation.angle())
    }
}

/// With the mirror average the regressors' answer is exactly mirror-equivariant (with every row selected and no
/// geometry prior, the mirror image's estimate is the estimate reflected) and the scores mirror-invariant,
/// whatever the weights; without it, random weights are not.
#[test]
fn the_mirror_average_makes_the_estimate_mirror_equivariant() {
    let _rng = torch_rng();
    let mut c = tiny();
    c.model.geometry_prior = None;
    c.model.selection.top_k = 64;
    let mut model = random_model(c, 11);
    assert!(!model.mirror_average(), "off by default");
    model.set_mirror_average(true);
    let seq = synthetic_sequence(&spec(1, 9));
    assert_eq!(seq.rows, 64);
    let pair = MirrorPair::new(&seq);
    let (t, r) = pair.gap(&model);
    assert!(t < 1e-6 && r < 1e-6, "mirror average not equivariant: {t} m, {r} rad");
    let (s, s_mirror) = (
        model.scores(&pair.rows, Some(&pair.mask)).unwrap(),
        model.scores(&pair.mirror, Some(&pair.mask)).unwrap(),
    );
    for (a, b) in s.iter().zip(&s_mirror) {
        assert!((a - b).abs() < 1e-6, "scores {a} and {b} of a row and its mirror image");
    }
    // The batch path agrees with the single-pair one.
    let batch = model
        .predict_tensor(
            &Tensor::from_slice(&seq.mkps).view([1, seq.rows as i64, 6]),
            &Tensor::from_slice(&seq.mask).view([1, seq.rows as i64]).to_kind(Kind::Float),
        )
        .unwrap();
    let single = model.predict(&pair.rows, Some(&pair.mask)).unwrap();
    assert_relative_eq!(batch[0].to_homogeneous(), single.to_homogeneous(), epsilon = 1e-6);
    // Off, the random networks are not equivariant (so the check above can fail).
    model.set_mirror_average(false);
    let (t, r) = pair.gap(&model);
    assert!(t > 1e-4 || r > 1e-5, "random networks happened to be equivariant: {t} m, {r} rad");
}

/// With a top k smaller than the pair, the regressors' mirror average alone leaves the selection free to pick
/// other rows in the mirror image; averaging the selection too (`set_mirror_selection`) makes the whole
/// estimate mirror-equivariant, geometry prior included.
#[test]
fn the_mirror_selection_makes_the_estimate_equivariant_when_the_selection_chooses() {
    let _rng = torch_rng();
    let mut c = tiny();
    c.model.selection.top_k = 16;
    let mut model = random_model(c, 12);
    assert!(!model.mirror_selection(), "off by default");
    model.set_mirror_average(true);
    let seq = synthetic_sequence(&spec(1, 9));
    assert!(seq.rows > 16);
    let pair = MirrorPair::new(&seq);
    let (t, r) = pair.gap(&model);
    assert!(t > 1e-4 || r > 1e-5, "the random selection happened to pick mirrored rows: {t} m, {r} rad");
    model.set_mirror_selection(true);
    let (t, r) = pair.gap(&model);
    assert!(t < 1e-5 && r < 1e-5, "not equivariant with the selection averaged: {t} m, {r} rad");
}
